"""The studies behind docs/robust_design.md (``pistonnes robust-study``), as configs:

(a) Sobol indices over Table 1's eight ranges at the indicative design (k_t 65, c_t 0.01,
    3500 rpm): a ``mode = "sobol"`` sweep;
(b) the robust design over speed and Table 1's uncertain piston: ``pistonnes optimize``
    (CMA-ES, CVaR of the severity improvement), then the pick and the default design
    re-evaluated on the same scenarios;
(c) the seed's claims 4-6 for sampled pistons inside Table 1: the seed's figure 10-14
    sweeps crossed with piston scenarios, at least two starts per design; the best
    design a claim's rule picks is chosen on the sweep and judged on ``claim_fresh``
    fresh sets of starts (robust_study.report, "The rule of (c)").

Table 1 gives m_pis + m_pin 0.25-0.4 kg: with the default pin (0.06 kg) the piston is
0.19-0.34 kg. ``reduced`` is the CI size (a minute or two on 2 CPU cores): it checks the
machinery, not the physics.
"""

from __future__ import annotations

from dataclasses import dataclass

from pistonnes.config import Config
from pistonnes.io.config import load_config
from pistonnes.studies.reproduction.studies import MIN_REPLICATES

# Table 1 of the seed (SI); L_t is the pendulum's, the other seven the piston's
TABLE1 = {
    "m_pis": (0.19, 0.34),
    "I_pis": (1.5e-4, 3e-4),
    "a": (0.015, 0.03),
    "b": (0.008, 0.02),
    "L": (0.03, 0.05),
    "L_t": (0.04, 0.06),
    "k_H": (6.0e10, 8.0e10),
    "zeta_H": (0.005, 0.02),
}
PISTON = {k: v for k, v in TABLE1.items() if k != "L_t"}


@dataclass(frozen=True)
class Size:
    sobol_n: int
    opt_population: int
    opt_generations: int
    opt_speeds: tuple[float, ...]
    opt_pistons: int
    claim_pistons: int
    claim_values: int | None  # values per axis of the claim maps (None: the seed's grids)
    solver: str  # [solver] TOML of the Sobol and optimisation studies
    claim_solver: str  # of the claim maps (the reproduction's 20 cycles)
    claim_fresh: int = 3  # fresh sets of starts each claim map's pick is judged on


FULL = Size(64, 12, 8, (3000.0, 3400.0, 3800.0, 4200.0), 8, 16, None, "", "eval_cycles = 20\n", 3)
FIXED = "warmup_cycles = 1\nmax_warmup_cycles = 1\neval_cycles = 3\n"
REDUCED = Size(4, 4, 2, (3000.0, 4200.0), 2, 3, 4, FIXED, FIXED + "replicates = 2\n", 2)


def _ranges(params: dict, distribution: bool) -> str:
    lines = []
    for k, (lo, hi) in params.items():
        d = 'distribution = "uniform", ' if distribution else ""
        lines.append(f"{k} = {{ {d}start = {lo!r}, stop = {hi!r} }}")
    return "\n".join(lines) + "\n"


def sobol_config(size: Size) -> Config:
    return load_config(
        "[speed]\nspeed_rpm = 3500.0\n[absorber]\nk_t = 65.0\nc_t = 0.01\n"
        f"[solver]\n{size.solver}"
        f'[sweep]\nmode = "sobol"\nn = {size.sobol_n}\nseed = 19\n' + _ranges(TABLE1, False)
    )


def optimize_text(size: Size) -> str:
    speeds = ", ".join(f"{s:.1f}" for s in size.opt_speeds)
    return (
        f"[solver]\n{size.solver}"
        '[optimize]\nmethod = "cmaes"\nobjectives = ["cvar0.25:dV_severity_top"]\n'
        f"generations = {size.opt_generations}\npopulation = {size.opt_population}\nseed = 19\nreevaluate = 4\n"
        "[optimize.variables]\nk_t = { start = 10.0, stop = 110.0 }\nc_t = { start = 0.0, stop = 0.045 }\n"
        "L_t = { start = 0.04, stop = 0.06 }\n"
        f"[optimize.scenarios]\nspeed_rpm = [{speeds}]\nn = {size.opt_pistons}\nseed = 23\n" + _ranges(PISTON, True)
    )


def _claim_axis(start: float, stop: float, step: float, values: int | None) -> str:
    if values is None:
        return f"{{ start = {start!r}, stop = {stop!r}, step = {step!r} }}"
    import numpy as np

    full = np.arange(start, stop + step / 2, step)
    keep = sorted({round(f * (len(full) - 1)) for f in (0.0, 0.2, 0.55, 1.0)})
    return "[" + ", ".join(f"{full[k]:.6g}" for k in keep) + "]"


def claim_configs(size: Size) -> dict[str, Config]:
    """The seed's figure sweeps (configs/paper/fig10, fig11, fig12_14) crossed with
    ``claim_pistons`` pistons sampled uniformly inside Table 1 (L_t at the seed's 0.05 m),
    each design from the default ``[solver] replicates`` starts, at least MIN_REPLICATES
    (the reproduction's rule; the reduced size sets 2)."""
    k_t = _claim_axis(10.0, 110.0, 10.0, size.claim_values)
    c_t = _claim_axis(0.0, 0.045, 0.005, size.claim_values)
    speed = _claim_axis(3000.0, 4200.0, 200.0, size.claim_values)
    pistons = f"[sweep.scenarios]\nn = {size.claim_pistons}\nseed = 29\n" + _ranges(PISTON, True)
    head = f"[solver]\n{size.claim_solver}"
    texts = {
        "fig12_14": head + f"[speed]\nspeed_rpm = 3500.0\n[sweep]\nk_t = {k_t}\nc_t = {c_t}\n" + pistons,
        "fig10": head + f"[absorber]\nc_t = 0.01\n[sweep]\nspeed_rpm = {speed}\nk_t = {k_t}\n" + pistons,
        "fig11": head + f"[absorber]\nk_t = 40.0\n[sweep]\nspeed_rpm = {speed}\nc_t = {c_t}\n" + pistons,
    }
    out = {}
    for name, text in texts.items():
        cfg = load_config(text)
        out[name] = cfg.replace(**{"solver.replicates": max(cfg.solver.replicates, MIN_REPLICATES)})
    return out
