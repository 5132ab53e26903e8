"""``pistonnes optimize``: robust absorber design by CMA-ES or NSGA-II over scenarios.

Each generation, the method asks for a population of designs; the evaluator integrates the
whole population at every scenario as one chunk (pistonnes.optimize.evaluate), the robust
objectives reduce each design's rows over its scenarios (pistonnes.analysis.objectives), and the method
is told them. Every evaluation is written as it lands, one Parquet file per generation
(atomically), with the objectives of every design.

With ``[optimize.reference]`` (a design of any number of absorbers: the best single
pendulum against two, say), the reference is evaluated on the same scenarios and the
same fresh cycles as the pick's reported number (replicate 2), and the pick minus the
reference is given with the standard error of that paired difference
(pistonnes.analysis.objectives.reduce_difference), for the objective and the mean, worst case and
share significantly better of its metric.

A maximum over noisy estimates is biased upward: the design that looked best was, in part,
lucky. So at the end the ``reevaluate`` best candidates (for several objectives, the
noisy Pareto set, thinned to that many) are evaluated again on fresh cycles twice
(replicates 1 and 2: independent realisations of the cycles, and of the baselines). The
final pick is the best by replicate 1; its reported value is replicate 2's, which its
choice did not see, so that number is unbiased; both are written with their standard
errors, and their agreement is a check of those errors.

Folder::

    DIR/optimize.json                       the config, the spec, progress, wall times
    DIR/evaluations/generation-NNNN.parquet every design x scenario row of a generation
    DIR/evaluations/reevaluation-R.parquet  the candidates' rows, replicate R = 1, 2
    DIR/designs.parquet                     every design's objectives, generation by generation
    DIR/candidates.parquet                  the candidates: noisy, replicate 1, replicate 2
    DIR/reference.parquet                   [optimize.reference]'s rows, replicate 2
    DIR/plots/convergence.png, pareto.png   figures
    DIR/summary.txt                         what was printed
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from pistonnes.analysis.objectives import reduce_scenarios
from pistonnes.config import Config
from pistonnes.errors import OutputError
from pistonnes.io.atomic import replacing
from pistonnes.io.parquet import write_frame
from pistonnes.optimize.engines import make_engine
from pistonnes.optimize.evaluate import ScenarioEvaluator, objective_arrays, scenario_base_ok
from pistonnes.optimize.spec import OptimizeSpec
from pistonnes.solver.provenance import run_provenance

MANIFEST = "optimize.json"


@dataclass
class OptimizeResult:
    out: Path
    spec: OptimizeSpec
    designs: pd.DataFrame  # every design's objectives, all generations
    candidates: pd.DataFrame  # the re-evaluated candidates
    best: dict  # single objective: the final pick; several: {}
    evaluations: int  # design x scenario integrations, re-evaluations included
    search_evaluations: int  # those of the search alone
    baseline_runs: int
    wall_s: float
    device: str
    summary: str = ""
    excluded_scenarios: int = 0
    files: list = field(default_factory=list)
    reference: dict = field(default_factory=dict)  # [optimize.reference] against the pick: reference_rows()


def score(frame: pd.DataFrame, spec: OptimizeSpec, ev: ScenarioEvaluator, seed: int) -> pd.DataFrame:
    """Per design: each objective's value, se, se_noise, feasible, failed share."""
    shape = ev.shape
    base_ok = scenario_base_ok(frame, shape)
    random = ev.grid.scenarios is not None
    out = {}
    for j, obj in enumerate(spec.objectives):
        valid = base_ok if obj.metric.startswith("dV_") else np.ones(shape, bool)
        v, se, ok, valid = objective_arrays(frame, obj.metric, shape, valid)
        r = reduce_scenarios(obj, v, se, ok, valid, random=random, seed=seed + 7919 * j)
        out[obj.name] = r.value
        out[obj.name + "_se"] = r.se
        out[obj.name + "_se_noise"] = r.se_noise
        out[obj.name + "_feasible"] = r.feasible
        out[obj.name + "_failed_share"] = r.failed_share
    df = pd.DataFrame(out)
    df["feasible"] = np.logical_and.reduce([df[o.name + "_feasible"] for o in spec.objectives])
    df.attrs["excluded_scenarios"] = int((~base_ok).sum())
    return df


def _metadata(cfg: Config, spec: OptimizeSpec, ev: ScenarioEvaluator) -> dict:
    config_hash = cfg.hash(ignore=("solver.device", "solver.history_stride"))
    extra = dict(optimize=spec.to_dict(), versions=_versions(spec.method))
    return run_provenance(cfg, config_hash, ev.description, ev.tuning_meta, **extra)


def _versions(method: str) -> dict:
    from importlib import metadata

    out = {}
    for name in ("cmaes", "optuna", "numpy"):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def _objective_units(spec: OptimizeSpec) -> dict:
    units = {}
    for o in spec.objectives:
        for suffix in ("", "_se", "_se_noise"):
            units[o.name + suffix] = o.unit
        units[o.name + "_failed_share"] = "1"
    return units


def _dominated(values: np.ndarray) -> np.ndarray:
    """values [n, m] to maximise: True where another row is at least as good everywhere
    and better somewhere."""
    n = len(values)
    out = np.zeros(n, dtype=bool)
    for i in range(n):
        better = np.all(values >= values[i], axis=1) & np.any(values > values[i], axis=1)
        out[i] = better.any()
    return out


def signed(df: pd.DataFrame, spec: OptimizeSpec, suffix: str = "") -> np.ndarray:
    """Objective values as columns to maximise."""
    return np.column_stack(
        [(1 if o.sense == "max" else -1) * df[o.name + suffix].to_numpy(float) for o in spec.objectives]
    )


def pick_candidates(designs: pd.DataFrame, spec: OptimizeSpec) -> pd.DataFrame:
    """The designs to re-evaluate: the best ``reevaluate`` by the noisy objective (one
    objective), or the noisy Pareto set thinned evenly along the first objective."""
    columns = [v.column for v in spec.variables]
    feasible = designs[designs["feasible"]].drop_duplicates(subset=columns)
    if feasible.empty:
        return feasible
    values = signed(feasible, spec)
    if len(spec.objectives) == 1:
        order = np.argsort(-values[:, 0], kind="stable")
        return feasible.iloc[order[: spec.reevaluate]]
    front = feasible[~_dominated(values)]
    front = front.iloc[np.argsort(-signed(front, spec)[:, 0], kind="stable")]
    if len(front) > spec.reevaluate:
        keep = np.unique(np.round(np.linspace(0, len(front) - 1, spec.reevaluate)).astype(int))
        front = front.iloc[keep]
    return front


def _write_manifest(out: Path, data: dict) -> None:
    with replacing(out / MANIFEST) as tmp:
        tmp.write_text(json.dumps(data, indent=1, sort_keys=True, default=str) + "\n")


def run_optimize(
    cfg: Config,
    spec: OptimizeSpec,
    out: str | Path,
    *,
    device: str | None = None,
    tuning=None,
    workers: int | None = None,
    log=print,
    draw_plots: bool = True,
) -> OptimizeResult:
    """Optimise ``spec`` (parse_optimize) for ``cfg`` into folder ``out`` (see the module doc)."""
    t0 = time.perf_counter()
    out = Path(out)
    scen_cfg = spec.scenario_config(cfg)
    if (out / MANIFEST).exists() or (out / "evaluations").exists():
        raise OutputError(
            f"{str(out)!r} holds an optimisation already; expected an empty or new folder (results are never overwritten)",
            str(out),
        )
    ev = ScenarioEvaluator(scen_cfg, [v.name for v in spec.variables], device=device, tuning=tuning, workers=workers)
    try:
        return _optimize(
            cfg, scen_cfg, spec, ev, out, log, draw_plots, t0, dict(device=device, tuning=tuning, workers=workers)
        )
    finally:
        ev.close()


REFERENCE_REPLICATE = 2  # the fresh cycles of the pick's reported number
REFERENCE_SEED = 4049


def reference_rows(spec: OptimizeSpec, ev: ScenarioEvaluator, pick_rows: pd.DataFrame, options: dict):
    """[optimize.reference] evaluated on the evaluator's scenarios at replicate 2, and
    set against the pick's rows of that replicate: (its rows, a dict per reduction of
    the pick's and the reference's value ± se and the paired difference ± se)."""
    from pistonnes.analysis.objectives import Objective, reduce_difference

    ref = spec.reference
    rev = ScenarioEvaluator(spec.scenario_config(ref.config), [], **options)
    try:
        rows = rev.evaluate({}, replicate=REFERENCE_REPLICATE)
        ev.evaluations += rev.evaluations
        ev.baseline_runs += rev.baseline_runs
    finally:
        rev.close()
    pick = pick_rows.assign(design=0).sort_values("scenario_id").reset_index(drop=True)
    mine = rows.assign(design=1).sort_values("scenario_id").reset_index(drop=True)
    shared = bool(np.array_equal(pick["base_severity_top"], mine["base_severity_top"], equal_nan=True))
    both = pd.concat([pick, mine], ignore_index=True)
    o = spec.objectives[0]
    texts = [o.name] + [f"{r}:{o.metric}" for r in ("mean", "worst") if f"{r}:{o.metric}" != o.name]
    if o.metric.startswith("dV_"):
        texts.append(f"p_significant:{o.metric}")
    base_ok = scenario_base_ok(both, ev.shape)
    random = ev.grid.scenarios is not None
    out = {"name": ref.name, "absorbers": ref.config.to_dict()["absorber"], "replicate": REFERENCE_REPLICATE}
    out["baselines_shared"] = shared
    out["reductions"] = {}
    out["not_ok"] = {
        "pick": int((pick["status"].astype(str) != "ok").sum()),
        "reference": int((mine["status"].astype(str) != "ok").sum()),
    }
    for j, text in enumerate(texts):
        obj = Objective.parse(text)
        valid = base_ok if obj.metric.startswith("dV_") else np.ones(ev.shape, bool)
        v, se, ok, valid = objective_arrays(both, obj.metric, ev.shape, valid)
        r = reduce_scenarios(obj, v, se, ok, valid, random=random, seed=REFERENCE_SEED + j)
        d = reduce_difference(obj, v, se, ok, valid, random=random, seed=REFERENCE_SEED + j)
        out["reductions"][text] = {
            "pick": float(r.value[0]),
            "pick_se": float(r.se[0]),
            "reference": float(r.value[1]),
            "reference_se": float(r.se[1]),
            "difference": d.value,
            "difference_se": d.se,
            "difference_se_noise": d.se_noise,
            "unit": obj.unit,
        }
    return rows, out


def _optimize(cfg, scen_cfg, spec, ev, out, log, draw_plots, t0, options) -> OptimizeResult:
    out.mkdir(parents=True, exist_ok=True)
    meta = _metadata(scen_cfg, spec, ev)
    units = {**ev.units(), **_objective_units(spec)}
    engine = make_engine(spec)
    columns = [v.column for v in spec.variables]
    manifest = {
        "config": meta["config"],
        "optimize": spec.to_dict(),
        "generations_done": 0,
        "complete": False,
        "device": ev.description,
    }
    _write_manifest(out, manifest)
    log(
        f"pistonnes optimize: {spec.method}, {spec.generations} generations of {spec.population} designs x "
        f"{ev.n_scenarios} scenarios on {ev.description}"
    )
    all_designs = []
    excluded = 0
    for g in range(spec.generations):
        x = engine.ask()
        frame = ev.evaluate({v.name: x[:, j] for j, v in enumerate(spec.variables)}, replicate=0)
        frame.insert(0, "generation", g)
        scores = score(frame, spec, ev, seed=spec.seed * 1000 + g)
        excluded = scores.attrs["excluded_scenarios"]
        engine.tell(np.column_stack([scores[o.name] for o in spec.objectives]), scores["feasible"].to_numpy())
        designs = pd.concat(
            [
                pd.DataFrame(
                    {"generation": g, "design": np.arange(len(x)), **{c: x[:, j] for j, c in enumerate(columns)}}
                ),
                scores,
            ],
            axis=1,
        )
        all_designs.append(designs)
        write_frame(frame, out / "evaluations" / f"generation-{g:04d}.parquet", meta, units)
        write_frame(pd.concat(all_designs, ignore_index=True), out / "designs.parquet", meta, units)
        manifest.update(generations_done=g + 1, evaluations=ev.evaluations, baseline_runs=ev.baseline_runs)
        _write_manifest(out, manifest)
        log(f"  generation {g + 1}/{spec.generations}: {_generation_line(scores, spec)}")
    designs = pd.concat(all_designs, ignore_index=True)
    search_evaluations = ev.evaluations
    reference: dict = {}
    candidates = pick_candidates(designs, spec).reset_index(drop=True)
    best: dict = {}
    if len(candidates):
        cand = candidates[["generation", "design", *columns]].copy()
        values = {v.name: candidates[v.column].to_numpy(float) for v in spec.variables}
        reevaluated = {}
        for r in (1, 2):
            frame = reevaluated[r] = ev.evaluate(values, replicate=r)
            write_frame(frame, out / "evaluations" / f"reevaluation-{r}.parquet", meta, units)
            s = score(frame, spec, ev, seed=spec.seed * 1000 + 500 + r)
            for c in s.columns:
                cand[f"r{r}_{c}"] = s[c].to_numpy()
        for o in spec.objectives:
            for suffix in ("", "_se", "_se_noise"):
                cand["noisy_" + o.name + suffix] = candidates[o.name + suffix].to_numpy()
        candidates = cand
        if len(spec.objectives) == 1:
            o = spec.objectives[0]
            r1 = (1 if o.sense == "max" else -1) * candidates[f"r1_{o.name}"].to_numpy(float)
            if np.isfinite(r1).any():
                k = int(np.nanargmax(np.where(np.isfinite(r1), r1, -np.inf)))
                row = candidates.iloc[k]
                best = {
                    "design": {c: float(row[c]) for c in columns},
                    "objective": o.name,
                    "noisy": float(row["noisy_" + o.name]),
                    "noisy_se": float(row["noisy_" + o.name + "_se"]),
                    "r1": float(row[f"r1_{o.name}"]),
                    "r1_se": float(row[f"r1_{o.name}_se"]),
                    "value": float(row[f"r2_{o.name}"]),
                    "se": float(row[f"r2_{o.name}_se"]),
                    "se_noise": float(row[f"r2_{o.name}_se_noise"]),
                }
                if spec.reference is not None:
                    second = reevaluated[REFERENCE_REPLICATE]
                    ref_frame, reference = reference_rows(spec, ev, second[second["design"] == k], options)
                    write_frame(ref_frame, out / "reference.parquet", meta, units)
        write_frame(candidates, out / "candidates.parquet", meta, {**units, **_candidate_units(spec)})
    wall = time.perf_counter() - t0
    result = OptimizeResult(
        out=out,
        spec=spec,
        designs=designs,
        candidates=candidates,
        best=best,
        evaluations=ev.evaluations,
        search_evaluations=search_evaluations,
        baseline_runs=ev.baseline_runs,
        wall_s=wall,
        device=ev.description,
        excluded_scenarios=int(excluded),
        reference=reference,
    )
    if draw_plots:
        from pistonnes.plots.optimize import draw_optimize_figures

        result.files = draw_optimize_figures(result, out / "plots")
    result.summary = summary_text(result)
    with replacing(out / "summary.txt") as tmp:
        tmp.write_text(result.summary + "\n")
    manifest.update(
        complete=True,
        evaluations=ev.evaluations,
        search_evaluations=search_evaluations,
        baseline_runs=ev.baseline_runs,
        wall_s=wall,
        best=best,
        reference=reference,
    )
    _write_manifest(out, manifest)
    return result


def _reference_lines(r: OptimizeResult) -> list[str]:
    ref = r.reference
    lines = [
        f"  the pick against {ref['name']} on the same scenarios and fresh cycles (replicate {ref['replicate']}), ± 1 se:"
    ]
    for text, x in ref["reductions"].items():
        unit = x["unit"]
        if text.startswith("p_significant"):
            cells = [_pm(100 * x[k], 100 * x[k + "_se"], "%") for k in ("pick", "reference", "difference")]
        else:
            cells = [_pm(x[k], x[k + "_se"], unit) for k in ("pick", "reference", "difference")]
        lines.append(f"    {text}: pick {cells[0]}, reference {cells[1]}, pick - reference {cells[2]} (paired)")
    counts = ref["not_ok"]
    lines.append(
        f"    scenarios not ok: pick {counts['pick']}, reference {counts['reference']} of {r.search_evaluations // max(1, r.spec.generations * r.spec.population)}"
    )
    if not ref["baselines_shared"]:
        lines.append("    (the two evaluations' baselines differ: the difference's error then holds their noise twice)")
    return lines


def _candidate_units(spec: OptimizeSpec) -> dict:
    units = {}
    for o in spec.objectives:
        for prefix in ("noisy_", "r1_", "r2_"):
            for suffix in ("", "_se", "_se_noise"):
                units[prefix + o.name + suffix] = o.unit
    return units


def _generation_line(scores: pd.DataFrame, spec: OptimizeSpec) -> str:
    feasible = scores[scores["feasible"]]
    parts = [f"{len(feasible)}/{len(scores)} feasible"]
    for o in spec.objectives:
        if len(feasible):
            v = feasible[o.name].to_numpy(float)
            best = v.max() if o.sense == "max" else v.min()
            parts.append(f"best {o.name} {best:+.2f} (noisy)")
    return ", ".join(parts)


def _pm(v: float, se: float, unit: str) -> str:
    if not np.isfinite(v):
        return "no value"
    u = " %" if unit == "%" else (f" {unit}" if unit not in ("1", "") else "")
    return f"{v:+.2f} ± {se:.2f}{u}"


def summary_text(r: OptimizeResult) -> str:
    spec = r.spec
    s_count = r.search_evaluations // max(1, spec.generations * spec.population)
    lines = [
        f"pistonnes optimize: {spec.method}, {spec.generations} generations x {spec.population} designs x "
        f"{s_count} scenarios on {r.device} in {r.wall_s:.1f} s",
        f"  evaluations (design x scenario integrations): {r.search_evaluations:,} searching + "
        f"{r.evaluations - r.search_evaluations:,} re-evaluating; 2-DOF baselines: {r.baseline_runs:,}",
    ]
    if r.excluded_scenarios:
        lines.append(f"  {r.excluded_scenarios} scenario(s) left out: their 2-DOF baseline is not ok")
    if r.candidates.empty:
        lines.append("  no feasible design was found (every one failed in some scenario)")
        return "\n".join(lines)
    if r.best:
        b = r.best
        o = spec.objectives[0]
        design = ", ".join(f"{k} = {v:.4g}" for k, v in b["design"].items())
        lines += [
            f"  best design ({o.name}, ± 1 se): {design}",
            f"    re-evaluated on fresh cycles: {_pm(b['value'], b['se'], o.unit)}"
            + (f" (noise alone ± {b['se_noise']:.2f})" if abs(b["se"] - b["se_noise"]) > 1e-12 else ""),
            f"    as the search saw it: {_pm(b['noisy'], b['noisy_se'], o.unit)} (a maximum over noisy estimates: biased upward)",
        ]
    lines.append(f"  candidates re-evaluated ({len(r.candidates)}): noisy | replicate 1 | replicate 2")
    for _, row in r.candidates.iterrows():
        design = ", ".join(f"{v.column} = {row[v.column]:.4g}" for v in spec.variables)
        cells = []
        for o in spec.objectives:
            cells.append(
                f"{o.name} {_pm(row['noisy_' + o.name], row['noisy_' + o.name + '_se'], o.unit)} | "
                f"{_pm(row['r1_' + o.name], row['r1_' + o.name + '_se'], o.unit)} | "
                f"{_pm(row['r2_' + o.name], row['r2_' + o.name + '_se'], o.unit)}"
            )
        lines.append(f"    {design}: " + "; ".join(cells))
    if r.reference:
        lines += _reference_lines(r)
    extra = ", reference.parquet" if r.reference else ""
    lines.append(f"  files: {r.out}/ (evaluations/, designs.parquet, candidates.parquet{extra}, plots/)")
    return "\n".join(lines)
