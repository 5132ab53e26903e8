"""Run the studies behind docs/reproduction.md: the seed's figures 10-19 and the open
questions (configs/paper/*.toml), each into its own results folder.

``reduced`` keeps four values of each axis and three evaluation cycles (one for the
single-cycle study): the CI size, which checks the machinery, not the physics.

**Replicate sets.** The studies run once per replicate set (replicate_set): set j (1, 2,
...) with ``[solver] start_seed`` = j and ``replicates`` = k >= 2 starts per design (the
config's k, at least MIN_REPLICATES: with one start MODEL.md's centred start is used
whatever start_seed says, and every set would be the same; the reduced size uses
REDUCED_REPLICATES), into ``studies/set-<j>/``. The single run of figs. 15-19 integrates
one trajectory with its time histories: set j's starts from that set's first start
(the start replicate 0 of its sweeps take). The single-cycle map of question 1 is, as
the seed's, one start's one cycle: set j's replicate 0 (noise_one_cycle's rows).
SETS (full) and SETS_REDUCED are ``pistonnes reproduce``'s default number of sets.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from pistonnes.config import Config
from pistonnes.config.sweep import AxisSpec, SweepSpec
from pistonnes.errors import PistonnesError
from pistonnes.io.config import load_config
from pistonnes.io.dataset import read_sweep
from pistonnes.solver.single import drive_frame, history_frame, run_single
from pistonnes.solver.starts import replicate_initial
from pistonnes.sweep.scan import run_sweep

SWEEPS = (
    "fig10",
    "fig11",
    "fig12_14",
    "noise_one_cycle",
    "robust",
    "cubic",
    "remedy_crank_offset",
    "remedy_pin_offset",
    "remedy_clearance",
)
SINGLE = "fig15_19"
ONE_CYCLE = "noise_one_cycle"  # judged, as the seed's maps, on one start's one cycle

SETS = 3  # replicate sets of a full-size reproduction (pistonnes reproduce --sets)
SETS_REDUCED = 2  # of the reduced (CI) size
MIN_REPLICATES = 2  # starts per design in a set: with one, start_seed changes nothing
REDUCED_REPLICATES = 2


def config_dir() -> Path:
    here = Path(__file__).resolve().parents[3] / "configs" / "paper"
    if not here.is_dir():
        raise PistonnesError(
            f"{str(here)!r} not found: pistonnes reproduce runs from a source checkout, which holds configs/paper/"
        )
    return here


REDUCED_AT = (0.0, 0.2, 0.55, 1.0)  # where along each axis the reduced size keeps a value


def _reduce_axis(axis: AxisSpec) -> list[float]:
    """Four values of an axis, at fixed fractions of its length (c_t = 0.01 survives
    on the seed's 0-0.045 grid, as do values above 0.02)."""
    values = [float(v) for v in axis.values()]
    keep = sorted({round(f * (len(values) - 1)) for f in REDUCED_AT})
    return [values[k] for k in keep]


def reduce_config(cfg: Config) -> Config:
    """The CI size: four values per axis, a fixed warm-up of 1 cycle (three evaluation
    cycles are too few to check stationarity) and 3 evaluation cycles (1 kept)."""
    sweep = cfg.sweep.with_axes(**{a.key: _reduce_axis(a) for a in cfg.sweep.axes if not a.sampled})
    cycles = 1 if cfg.solver.eval_cycles == 1 else 3
    solver = dataclasses.replace(cfg.solver, warmup_cycles=1, max_warmup_cycles=1, eval_cycles=cycles)
    return dataclasses.replace(cfg, solver=solver).with_sweep(sweep)


def replicate_set(cfg: Config, index: int, reduced: bool) -> Config:
    """Replicate set ``index`` (0, 1, ...; shown as set index + 1) of a study's config:
    ``[solver] start_seed`` = index + 1 and ``replicates`` = REDUCED_REPLICATES at the
    reduced size, else the config's, at least MIN_REPLICATES (module doc)."""
    k = REDUCED_REPLICATES if reduced else max(cfg.solver.replicates, MIN_REPLICATES)
    return cfg.replace(**{"solver.replicates": k, "solver.start_seed": index + 1})


def study_config(name: str, reduced: bool, index: int = 0) -> Config:
    """A study's config (configs/paper/<name>.toml) at its size, in replicate set ``index``."""
    cfg = load_config(config_dir() / f"{name}.toml")
    return replicate_set(reduce_config(cfg) if reduced else cfg, index, reduced)


def first_start(cfg: Config) -> np.ndarray:
    """[6] the first of the starts ``[solver] start_seed`` draws (e_t, e_b, gamma [m, m,
    rad], at rest): replicate 0 of a sweep of that seed starts here (solver.starts)."""
    s = cfg.solver
    return replicate_initial(np.array([cfg.piston.clearance]), None, 1, s.start_seed, 0, s.start_angle, False)[0]


def one_start(folder: Path, designs: pd.DataFrame) -> pd.DataFrame:
    """A sweep's designs table with replicate 0's own metrics and improvements (over its
    baseline's replicate 0) in place of the means over the replicates: one start's
    values, as one trajectory gives them; the designs themselves where the sweep ran one
    start."""
    if not (folder / "replicates").is_dir():
        return designs
    rows = pd.read_parquet(folder / "replicates")
    rows = rows[rows["replicate"] == 0].set_index("design_id").reindex(designs["design_id"])
    out = designs.copy()
    for column in rows.columns:
        if column in out.columns and column != "op_id":
            out[column] = rows[column].set_axis(out.index)
    return out


@dataclass
class StudyResults:
    """Per study: its designs and baselines tables; the single run's tables."""

    designs: dict[str, pd.DataFrame] = field(default_factory=dict)
    baselines: dict[str, pd.DataFrame] = field(default_factory=dict)
    configs: dict[str, Config] = field(default_factory=dict)
    single: object = None  # SingleRun of fig15_19
    history: pd.DataFrame | None = None
    drive: pd.DataFrame | None = None
    wall_s: dict[str, float] = field(default_factory=dict)
    device: str = ""
    index: int = 0  # the replicate set (0: set 1)


def _read(folder: Path) -> tuple[pd.DataFrame, pd.DataFrame]:
    return read_sweep(folder), pd.read_parquet(folder / "baselines.parquet")


def linear_config(cubic: pd.DataFrame, base: Config) -> Config:
    """Linear springs matched to the cubic ones: k_l r = k_t r^3 at the relative angle r
    of peak moment (rel_angle_peak, averaged over speed), same mass and damping."""
    ok = cubic[cubic["status"] == "ok"]
    r_peak = ok.groupby("k_t")["rel_angle_peak"].mean()
    k_l = sorted(float(k * r**2) for k, r in r_peak.items())
    speeds = sorted(float(s) for s in cubic["speed_rpm"].unique())
    cfg = Config().replace(
        **{
            "absorber.k_t": 0.0,
            "absorber.c_t": base.absorber.c_t,
            "solver.warmup_cycles": base.solver.warmup_cycles,
            "solver.eval_cycles": base.solver.eval_cycles,
            "solver.replicates": base.solver.replicates,
            "solver.start_seed": base.solver.start_seed,
        }
    )
    return cfg.with_sweep(SweepSpec.parse({"speed_rpm": speeds, "k_l": k_l}))


def set_folder(out: Path, index: int) -> Path:
    """Where replicate set ``index``'s studies go."""
    return out / "studies" / f"set-{index + 1}"


def run_studies(
    out: Path, device: str | None = None, reduced: bool = False, log=print, tuning=None, index: int = 0
) -> StudyResults:
    """Every study of replicate set ``index`` into out/studies/set-<index + 1>/<name>/
    (kept where complete, resumed where unfinished); ``tuning`` as for run_sweep (speed
    only)."""
    import time

    res = StudyResults(index=index)
    studies = set_folder(out, index)
    cfg = study_config(SINGLE, reduced, index)
    t0 = time.perf_counter()
    res.single = run_single(cfg, device=device, stride=1, tuning=tuning, initial=first_start(cfg))
    res.history, res.drive = history_frame(res.single), drive_frame(res.single.drive)
    res.configs[SINGLE] = cfg
    res.wall_s[SINGLE] = time.perf_counter() - t0
    res.device = res.single.device
    log(f"  {SINGLE}: single design, {res.wall_s[SINGLE]:.1f} s")
    for name in SWEEPS:
        cfg = study_config(name, reduced, index)
        t0 = time.perf_counter()
        r = run_sweep(cfg, studies / name, device=device, tuning=tuning, resume=True)
        res.designs[name], res.baselines[name] = _read(studies / name)
        if name == ONE_CYCLE:
            res.designs[name] = one_start(studies / name, res.designs[name])
        res.configs[name] = cfg
        res.wall_s[name] = time.perf_counter() - t0
        log(f"  {name}: {r.n_designs} designs, {res.wall_s[name]:.1f} s")
    cfg = linear_config(res.designs["cubic"], res.configs["cubic"])
    t0 = time.perf_counter()
    run_sweep(cfg, studies / "linear", device=device, tuning=tuning, resume=True)
    res.designs["linear"], res.baselines["linear"] = _read(studies / "linear")
    res.configs["linear"] = cfg
    res.wall_s["linear"] = time.perf_counter() - t0
    log(f"  linear: {len(res.designs['linear'])} designs, {res.wall_s['linear']:.1f} s")
    return res
