"""Run the studies behind docs/reproduction.md: the seed's figures 10-19 and the open
questions (configs/paper/*.toml), each into its own results folder.

``reduced`` keeps four values of each axis and three evaluation cycles (one for the
single-cycle study): the CI size, which checks the machinery, not the physics.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from ..config import Config
from ..errors import PistonnesError
from ..io.config import load_config
from ..io.dataset import read_sweep
from ..sweep.scan import run_sweep
from ..sweep.single import drive_frame, history_frame, run_single
from ..sweep.spec import AxisSpec, SweepSpec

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


def config_dir() -> Path:
    here = Path(__file__).resolve().parents[2] / "configs" / "paper"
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


def study_config(name: str, reduced: bool) -> Config:
    cfg = load_config(config_dir() / f"{name}.toml")
    return reduce_config(cfg) if reduced else cfg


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
        }
    )
    return cfg.with_sweep(SweepSpec.parse({"speed_rpm": speeds, "k_l": k_l}))


def run_studies(out: Path, device: str | None = None, reduced: bool = False, log=print, tuning=None) -> StudyResults:
    """Every study into out/studies/<name>/ (kept where complete, resumed where
    unfinished); ``tuning`` as for
    run_sweep (speed only)."""
    import time

    res = StudyResults()
    studies = out / "studies"
    cfg = study_config(SINGLE, reduced)
    t0 = time.perf_counter()
    res.single = run_single(cfg, device=device, stride=1, tuning=tuning)
    res.history, res.drive = history_frame(res.single), drive_frame(res.single.drive)
    res.configs[SINGLE] = cfg
    res.wall_s[SINGLE] = time.perf_counter() - t0
    res.device = res.single.device
    log(f"  {SINGLE}: single design, {res.wall_s[SINGLE]:.1f} s")
    for name in SWEEPS:
        cfg = study_config(name, reduced)
        t0 = time.perf_counter()
        r = run_sweep(cfg, studies / name, device=device, tuning=tuning, resume=True)
        res.designs[name], res.baselines[name] = _read(studies / name)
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
