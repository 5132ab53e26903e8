"""Section (d) of docs/robust_design.md, the seed's proposed study (issue 21): two
pendulums against the best single pendulum, rendered from a finished ``pistonnes
optimize`` folder of configs/two_pendulums*.toml (its ``[optimize.reference]`` is the
single pendulum)::

    pistonnes optimize configs/two_pendulums_cpu.toml --out results/two-pendulums-cpu
    python -m pistonnes.studies.robust.two_pendulums results/two-pendulums-cpu

prints the section (markdown). ``pistonnes robust-study`` keeps it when it rewrites the
report (report.carried_sections): the study runs on its own, by ``pistonnes optimize``.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

from pistonnes.config import config_from_dict, field_spec
from pistonnes.errors import OutputError

HEADING = "## (d) Two pendulums against the best single one (the seed's proposed study)"
ROWS = (
    ("CVaR 25 %", "cvar0.25:dV_severity_top"),
    ("mean", "mean:dV_severity_top"),
    ("worst scenario", "worst:dV_severity_top"),
    ("share significantly better", "p_significant:dV_severity_top"),
)
FULL_CONFIG = "configs/two_pendulums.toml"
ORDER_RPM = 3600.0  # the middle of 3000-4200 rpm, for the pendulums' spring-alone orders


def _pm(v: float, se: float, scale: float = 1.0, places: int = 1) -> str:
    if not (math.isfinite(v) and math.isfinite(se)):
        return "no value"
    return f"{scale * v:+.{places}f} ± {scale * se:.{places}f} %"


def spring_order(k_l: float, mass_ratio: float, L_t: float, piston_mass: float, rpm: float = ORDER_RPM) -> float:
    """The engine order of a pendulum's natural frequency on its linear spring alone,
    sqrt(k_l / (m_t L_t^2)) / (2 pi) over the crank frequency rpm / 60, m_t = mass_ratio
    times the piston and pin's mass [kg]; k_l [N m/rad], L_t [m]. The axial acceleration
    of the pin (a restoring moment m_t L_t (ydd + g) gamma that changes through the
    cycle) and the cubic spring come on top."""
    m_t = mass_ratio * piston_mass
    return math.sqrt(max(k_l, 0.0) / (m_t * L_t**2)) / (2.0 * math.pi) / (rpm / 60.0)


def section_lines(folder: str | Path, command: str) -> list[str]:
    """The section's lines from the optimize folder's optimize.json."""
    folder = Path(folder)
    try:
        manifest = json.loads((folder / "optimize.json").read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise OutputError(
            f"{str(folder)!r} holds no finished optimisation ({exc.__class__.__name__}); expected a pistonnes optimize folder",
            str(folder),
        ) from None
    if not manifest.get("complete") or not manifest.get("reference") or not manifest.get("best"):
        raise OutputError(
            f"{str(folder)!r}: the optimisation is unfinished, found no feasible design or has no [optimize.reference]; "
            "expected a finished run of configs/two_pendulums*.toml",
            str(folder),
        )
    cfg = config_from_dict(manifest["config"])
    opt = manifest["optimize"]
    best, ref = manifest["best"], manifest["reference"]
    red = ref["reductions"]
    scen = opt["scenarios"]
    speeds = scen.get("speed_rpm", [])
    n_pistons = scen.get("n", 1)
    s = cfg.solver
    piston_mass = cfg.piston.m_pis + cfg.piston.m_pin
    d = best["design"]
    single = ref["absorbers"]
    pendulums, orders = [], []
    for j, a in enumerate(cfg.absorbers, start=1):
        k_t, k_l, c_t = (d.get(f"{k}_{j}", getattr(a, k)) for k in ("k_t", "k_l", "c_t"))
        order = spring_order(k_l, a.mass_ratio, a.L_t, piston_mass)
        orders.append(order)
        pendulums.append(
            f"pendulum {j}: μ = {a.mass_ratio:g}, L_t = {1e3 * a.L_t:.1f} mm, k_t = {k_t:.1f} N m/rad³, "
            f"k_l = {k_l:.2f} N m/rad (spring alone: engine order {order:.2f} at {ORDER_RPM:.0f} rpm), c_t = {c_t:.4f} N m s/rad"
        )
    total = sum(a.mass_ratio for a in cfg.absorbers)
    variables = _variables_text(_flat_variables(opt["variables"]))
    per_design = manifest["search_evaluations"] // max(1, opt["generations"] * opt["population"])
    lines = [
        f"Two pendulums on the pin, μ = {' + '.join(f'{a.mass_ratio:g}' for a in cfg.absorbers)} = {total:g}, the mass "
        f"of the best single pendulum of (b) (μ = {single['mass_ratio']:g}), both at its length L_t = "
        f"{1e3 * single['L_t']:.1f} mm, each tuned freely: CMA-ES over {variables} (the linear spring k_l sets a natural "
        f"frequency, hence an engine order, of its own; the equal split of the mass is fixed), "
        f"{opt['generations']} generations of {opt['population']}, each design at {per_design} scenarios: speeds "
        f"{', '.join(f'{v:g}' for v in speeds)} rpm × {n_pistons} pistons sampled uniformly in Table 1's seven piston "
        f"ranges (seed {scen.get('seed')}: the pistons of (b)). Objective: {best['objective']}, maximised. "
        f"Solver: {s.warmup_cycles}-{s.max_warmup_cycles} warm-up and {s.eval_cycles} evaluation cycles. "
        f"{manifest['search_evaluations']:,} evaluations searching, {manifest['evaluations'] - manifest['search_evaluations']:,} "
        f"re-evaluating and for the reference; {manifest.get('wall_s', math.nan):.0f} s on {manifest['device']}.",
        "",
        "**The pick** (re-evaluated twice on fresh cycles, chosen by the first): " + "; ".join(pendulums) + ".",
        "",
        f"Against {ref['name']}, on the same scenarios, fresh cycles (replicate {ref['replicate']}, the pick's reported "
        "one) and the same 2-DOF baselines"
        + ("" if ref["baselines_shared"] else " (NOT the same baselines: see the note)")
        + ", ± 1 se (cycles' noise and the sampling of pistons); the difference is paired over the scenarios "
        "(pistonnes.analysis.objectives.reduce_difference):",
        "",
        "| | two pendulums (the pick) | the best single pendulum | two − one (paired) |",
        "|---|---|---|---|",
    ]
    for label, key in ROWS:
        x = red.get(key)
        if x is None:
            continue
        share = key.startswith("p_significant")
        scale, places = (100.0, 0) if share else (1.0, 1)
        cells = [_pm(x[k], x[k + "_se"], scale, places) for k in ("pick", "reference", "difference")]
        if share:  # a share has no sign; its difference has
            cells[:2] = [c.lstrip("+") for c in cells[:2]]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    n_s = per_design
    lines.append(f"| scenarios not ok | {ref['not_ok']['pick']} of {n_s} | {ref['not_ok']['reference']} of {n_s} | |")
    lines += [
        "",
        _answer(red["cvar0.25:dV_severity_top"], red["mean:dV_severity_top"], orders),
        "",
        f"What limits it: {opt['generations'] * opt['population']} designs searched for {len(_flat_variables(opt['variables']))} "
        "variables (a short CMA-ES run: a better two-pendulum design may exist that it did not reach), the mass split "
        "equal and the lengths fixed, and the single pendulum taken as (b) reports it (rounded to three digits), "
        "not searched again here.",
        "",
        "Commands (this size):",
        "",
    ]
    lines += ["```", command, f"python -m pistonnes.studies.robust.two_pendulums {folder.as_posix()}", "```", ""]
    lines += [
        "Full size, for a GPU (7 speeds × 32 pistons, 20 evaluation cycles, 30 generations of 32: 215,040 "
        "evaluations searching; not run here):",
        "",
        "```",
        f"pistonnes optimize {FULL_CONFIG} --device cuda --out results/two-pendulums",
        f'python -m pistonnes.studies.robust.two_pendulums results/two-pendulums "pistonnes optimize {FULL_CONFIG} --device cuda --out results/two-pendulums"',
        "```",
    ]
    return lines


def _flat_variables(raw: dict) -> dict:
    from pistonnes.config.sweep import flatten_axes

    return flatten_axes(raw)


def _verdict(x: dict) -> str:
    d, se = x["difference"], x["difference_se"]
    if not (math.isfinite(d) and math.isfinite(se)):
        return "has no value"
    if abs(d) < 2 * se:
        return f"does not tell them apart ({d:+.1f} ± {se:.1f} %, within 2 se)"
    return f"{'favours the two pendulums' if d > 0 else 'favours the single pendulum'} ({d:+.1f} ± {se:.1f} %, beyond 2 se)"


def _answer(cvar: dict, mean: dict, orders: list[float]) -> str:
    listed = " and ".join(f"{o:.2f}" for o in orders)
    spread = max(orders) - min(orders)
    tuned = (
        f"The search put the pendulums' linear springs at engine orders {listed} (spring alone, {ORDER_RPM:.0f} rpm): "
        + ("about the same order, not different ones." if spread < 0.25 else "different orders.")
    )
    return (
        f"**The answer at this size**: the paired difference of the objective {_verdict(cvar)}; that of the mean "
        f"{_verdict(mean)}. {tuned} The pick is a maximum over noisy estimates taken by the search on these pistons, "
        "and so was (b)'s single pendulum (the same pistons, seed 23); both numbers here are from cycles neither "
        "search saw."
    )


def _variables_text(variables: dict) -> str:
    """``k_t 0-110, k_l 0-30, c_t 0-0.045 for each pendulum`` where every pendulum has
    the same bounds, else each variable with its own."""
    per: dict[str, set] = {}
    for name, v in variables.items():
        parts = name.split(".")
        key = parts[-1]
        per.setdefault(key, set()).add((len(parts) == 3, v["start"], v["stop"]))
    if all(len(b) == 1 and next(iter(b))[0] for b in per.values()):
        ordered = sorted(
            per,
            key=lambda k: (
                ("k_t", "k_l", "c_t", "L_t", "mass_ratio").index(k)
                if k in ("k_t", "k_l", "c_t", "L_t", "mass_ratio")
                else 9
            ),
        )
        cells = [
            f"{k} {next(iter(per[k]))[1]:g}-{next(iter(per[k]))[2]:g} {field_spec('absorber.' + k)['unit']}".replace(
                "^3", "³"
            )
            for k in ordered
        ]
        return ", ".join(cells) + " for each pendulum"
    return ", ".join(f"{k} {v['start']:g}-{v['stop']:g}" for k, v in variables.items())


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) not in (1, 2):
        print("usage: python -m pistonnes.studies.robust.two_pendulums OPTIMIZE_DIR [COMMAND]", file=sys.stderr)
        return 2
    command = argv[1] if len(argv) == 2 else f"pistonnes optimize configs/two_pendulums_cpu.toml --out {argv[0]}"
    try:
        lines = section_lines(argv[0], command)
    except OutputError as exc:
        print(f"pistonnes: error: {exc}", file=sys.stderr)
        return 2
    print("\n".join([HEADING, "", *lines]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
