"""Figures of one finished run, 2-DOF and 3-DOF overlaid (after the seed's figs. 5, 9, 15-19).

``draw_run_figures`` reads the run's ``history`` and ``drive`` tables (SI units, crank
angle ``theta_deg`` unwrapped from -360 deg, 720 deg per cycle) and writes six PNGs,
and a seventh, ``cycles.png``, from its per-cycle table where given (``cycles``).
Crank-angle axes show the last evaluation cycle as -360..360 deg (firing TDC at 0), or
the last three cycles as 0..2160 deg. Spectra use every evaluation cycle. Each model has
its own evaluation window: its warm-up lasts until it is stationary (``warmup_used`` in
the run's metrics), so the 2-DOF and 3-DOF windows may start at different cycles.
A run of n pendulums (``4dof``, ... : [[absorber]] tables, layout.pendulums(n)) is drawn
as the 3-DOF one is, each pendulum's curve (its angle, its spectrum, its hysteresis
panel, its peak angle per cycle) in a colour of its own.

Figures are built with matplotlib's object API (``Figure``, rendered by Agg) rather than
pyplot, so no global figure registry holds them: each is freed once saved, and the
caller's pyplot backend is left alone. NaN samples show as gaps, never as zeros.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from pistonnes.analysis.spectra import amplitude_spectrum
from pistonnes.io.atomic import save_figure
from pistonnes.model.contacts import DEFAULT_CONTACT
from pistonnes.model.layout import pendulums

CYCLE_DEG = 720.0  # one four-stroke cycle [deg]
START_DEG = -360.0  # crank angle at the start of the run [deg]
MAX_ORDER = 8.0  # highest engine order shown [-]
UM, MRAD = 1.0e6, 1.0e3  # m -> µm, rad -> mrad
STYLE = {
    "2dof": {"label": "2-DOF (no absorber)", "color": "tab:blue", "lw": 1.6, "alpha": 0.9},
    "3dof": {"label": "3-DOF (pendulum absorber)", "color": "tab:red", "lw": 1.0, "alpha": 0.85},
}
BASELINE = "2dof"  # a model name starts with its degrees of freedom (layout.Model.name)
# pendulum j's colour in a run of several (layout.MAX_ABSORBERS of them at most)
PENDULUM_COLOURS = ("tab:red", "tab:orange", "tab:purple", "tab:brown", "tab:pink", "tab:olive", "tab:cyan", "tab:gray")


def _dofs(model: str) -> str:
    """A model's name without the tags of a contact law or absorber type other than
    the defaults (``2dof_linear`` -> ``2dof``)."""
    return model.split("_")[0]


def _is_baseline(model: str) -> bool:
    return _dofs(model) == BASELINE


def _style(model: str) -> dict:
    """The curves' style of a model: STYLE's, the 3-DOF one's for n pendulums (``4dof``)."""
    if _dofs(model) in STYLE:
        return STYLE[_dofs(model)]
    dofs = int(model.split("dof")[0])
    return STYLE["3dof"] | {"label": f"{dofs}-DOF ({dofs - 2} pendulum absorbers)"}


def _absorber_model(models) -> str | None:
    """The run's model with its absorbers (``3dof``, ``4dof`` ...), None for the 2-DOF alone."""
    return next((m for m in models if not _is_baseline(m)), None)


def _absorbers(config: dict) -> list[dict]:
    """The config's absorbers: its [absorber] table, or each of its [[absorber]] tables."""
    absorber = config.get("absorber", {})
    return list(absorber) if isinstance(absorber, list) else [absorber]


def _pendulum_curves(config: dict, base: str) -> list[tuple[int, str, dict]]:
    """Per pendulum j (1..n): j, the column ``base`` of its (``gamma``; ``gamma_1`` ...
    with several: layout.Model.column) and the style changes of its curve (none for one
    pendulum: the 3-DOF style; a colour and ``pendulum j`` for several)."""
    n = len(_absorbers(config))
    model = pendulums(n)
    if n == 1:
        return [(1, model.column(base, 1), {})]
    return [
        (j, model.column(base, j), {"color": PENDULUM_COLOURS[j - 1], "label": f"pendulum {j}"})
        for j in range(1, n + 1)
    ]


def evaluation_windows(metrics: pd.DataFrame) -> dict[str, tuple[int, int]]:
    """Per model, (first evaluation cycle, evaluation cycles) from a run's metrics table
    (its ``model``, ``warmup_used`` and ``cycles`` columns); cycles count from 0. A model
    without a finished window (a failed run) is left out: it gets the config's."""
    rows = zip(metrics["model"], metrics["warmup_used"], metrics["cycles"], strict=True)
    return {m: (int(w), int(n)) for m, w, n in rows if np.isfinite(w) and np.isfinite(n) and n > 0}


def draw_run_figures(
    history: pd.DataFrame,
    drive: pd.DataFrame,
    config: dict,
    out_dir: Path,
    windows: dict[str, tuple[int, int]] | None = None,
    cycles: pd.DataFrame | None = None,
) -> list[Path]:
    """Write the run's figures into ``out_dir`` (created) and return their paths.

    ``history``: the long per-model table of a run (``model`` "2dof"/"3dof", states in m,
    rad, m/s, m/s², corner loads in N); ``drive``: the operating point's drive table
    (``p`` Pa, ``omega`` rad/s, ``ydd`` m/s², ``F_G`` N); ``config``: the resolved config
    as a dict (the ``config`` entry of the Parquet metadata); ``windows``: per model, its
    evaluation window (``evaluation_windows`` of the run's metrics; default: the config's
    ``warmup_cycles`` and ``eval_cycles`` for each); ``cycles``: the run's per-cycle
    table (solver.single.cycle_frame: ``model``, ``cycle``, ``window``, the metrics,
    ``locked``), drawn as ``cycles.png`` where given. The absorber model's rows are
    ``3dof``, or for n pendulums ``4dof`` ... with each pendulum's columns numbered
    (``gamma_1`` ...; the config's [[absorber]] tables say how many). Without them the
    2-DOF run is drawn alone and ``hysteresis.png`` is not written.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    models = {m: g.sort_values("t") for m, g in history.groupby("model", observed=True)}
    models = dict(sorted(models.items(), key=lambda item: not _is_baseline(item[0])))  # the 2-DOF first
    absorber = _absorber_model(models)
    default = (int(config["solver"]["warmup_cycles"]), int(config["solver"]["eval_cycles"]))
    windows = {m: (windows or {}).get(m, default) for m in models}
    last = max(first + n for first, n in windows.values())  # the drive is periodic: any run's last cycle
    figures = {
        "eccentricities.png": _eccentricities(models, config, windows),
        "accelerations.png": _accelerations(models, windows),
        "motion.png": _motion(models, config, windows),
        "spectra.png": _spectra(models, config, windows),
        "drive.png": _drive(drive, config, last, absorber),
    }
    if absorber is not None:
        figures["hysteresis.png"] = _hysteresis(models[absorber], config, windows[absorber])
    if cycles is not None:
        figures["cycles.png"] = _cycles_figure(cycles, config)
    paths = []
    for name, fig in figures.items():
        paths.append(save_figure(fig, out_dir / name))
    return paths


# --- selecting and deriving signals -------------------------------------------------


def _select(df: pd.DataFrame, first: int, n: int) -> tuple[pd.DataFrame, float]:
    """Rows of cycles ``first`` .. ``first + n - 1`` (0-based) and their start angle [deg]."""
    lo = START_DEG + CYCLE_DEG * first
    theta = df["theta_deg"].to_numpy()
    rows = df[(theta >= lo) & (theta < lo + CYCLE_DEG * n)]
    if rows.empty:
        raise ValueError(f"the table has no samples in cycles {first}..{first + n - 1} (from {lo:g} deg)")
    return rows, lo


def _last_cycle(df: pd.DataFrame, total: int) -> tuple[pd.DataFrame, np.ndarray]:
    """The last evaluation cycle's rows and their crank angle on -360..360 deg."""
    rows, lo = _select(df, total - 1, 1)
    return rows, rows["theta_deg"].to_numpy() - lo + START_DEG


def _pin(df: pd.DataFrame, piston: dict) -> np.ndarray:
    """Pin eccentricity e_pin = (1 - a/L) e_t + (a/L) e_b [m]."""
    s = piston["a"] / piston["L"]
    return (1.0 - s) * df["e_t"].to_numpy() + s * df["e_b"].to_numpy()


# --- figure helpers -----------------------------------------------------------------


def _figure(nrows: int, title: str) -> tuple[Figure, list]:
    """A titled figure of ``nrows`` stacked panels sharing x; constrained layout keeps labels apart."""
    fig = Figure(figsize=(9, 6), dpi=130, layout="constrained")
    axes = list(fig.subplots(nrows, 1, sharex=True, squeeze=False)[:, 0])
    fig.suptitle(title)
    for ax in axes:
        ax.grid(alpha=0.3)
    return fig, axes


def _crank_axis(ax, lo: float, hi: float, step: float, label: str = "crank angle θ [deg]") -> None:
    ax.set_xlim(lo, hi)
    ax.set_xticks(np.arange(lo, hi + 0.5 * step, step))
    ax.set_xlabel(label)


def _plot(ax, x: np.ndarray, y: np.ndarray, model: str, **changes) -> None:
    ax.plot(x, y, **(_style(model) | changes))


def _pendulum_legend(ax, config: dict) -> None:
    """A legend naming each pendulum's curve on ``ax``, where the run has several."""
    if len(_absorbers(config)) > 1:
        ax.legend(loc="upper right", fontsize=8, framealpha=0.85)


def _legend(ax) -> None:
    """The figure's legend, in one row above the top panel ``ax``, from its curves."""
    ncol = len(ax.get_legend_handles_labels()[0])
    ax.legend(loc="lower center", bbox_to_anchor=(0.5, 1.0), ncol=ncol, fontsize=8, frameon=False)


def _log_scale(ax, decades: float = 5.0) -> None:
    """Log y axis from the smallest to the largest finite value plotted, at most
    ``decades`` below the largest (a round-off floor is cut, no empty decade is shown)."""
    ax.set_yscale("log")
    values = np.concatenate([line.get_ydata() for line in ax.lines]) if ax.lines else np.array([])
    values = values[np.isfinite(values) & (values > 0)]
    if values.size:
        top = values.max()
        ax.set_ylim(max(values.min(), top * 10.0**-decades) / 1.5, top * 1.5)


def _cycles(n: int) -> str:
    return f"{n} evaluation cycle" + ("" if n == 1 else "s")


def _no_absorber(ax) -> None:
    ax.set_yticks([])
    ax.text(0.5, 0.5, "no absorber in this run", ha="center", va="center", transform=ax.transAxes)


# --- the figures ----------------------------------------------------------------------


def _eccentricities(models: dict, config: dict, windows: dict) -> Figure:
    """Skirt-top and skirt-bottom eccentricities [µm] over the last cycle (seed fig. 17)."""
    c = config["piston"]["clearance"] * UM
    fig, axes = _figure(2, "Skirt eccentricities, last evaluation cycle (+ toward thrust side)")
    for ax, col, name in zip(axes, ("e_t", "e_b"), ("skirt top $e_t$", "skirt bottom $e_b$"), strict=True):
        for model, df in models.items():
            rows, x = _last_cycle(df, sum(windows[model]))
            _plot(ax, x, rows[col].to_numpy() * UM, model)
        ax.axhline(c, color="k", ls="--", lw=0.9, label=f"clearance ±{c:g} µm")
        ax.axhline(-c, color="k", ls="--", lw=0.9)
        drawn = np.concatenate([np.asarray(line.get_ydata(), dtype=float) for line in ax.lines])
        reach = max(c, float(np.abs(drawn[np.isfinite(drawn)]).max(initial=0.0)))  # gaps stay gaps
        edge = 1.08 * reach
        ax.set_ylim(-edge, edge)
        for lo, hi in ((c, edge), (-edge, -c)):
            ax.axhspan(lo, hi, color="0.5", alpha=0.12, lw=0)
        ax.set_ylabel(f"{name} [µm]")
    _legend(axes[0])
    _crank_axis(axes[-1], -360, 360, 90)
    law = config["piston"].get("contact", DEFAULT_CONTACT)
    k_H = config["piston"].get("k_H")
    stiffness = f" (k_H = {k_H:.3g} N/m^1.5)" if k_H else ""
    penetration = "Hertzian penetration" if law == DEFAULT_CONTACT else f"penetration (contact law {law!r})"
    fig.supxlabel(
        f"Beyond the clearance lines (shaded): {penetration}. The skirt-liner contact is compliant"
        f"{stiffness}, so under the side force the skirt presses into the wall; it does not leave the bore.",
        fontsize=8,
        color="0.25",
        wrap=True,
    )
    return fig


def _accelerations(models: dict, windows: dict) -> Figure:
    """Skirt-top and skirt-bottom lateral accelerations [m/s²], last three cycles (seed fig. 16)."""
    n = min(3, *(count for _, count in windows.values()))
    fig, axes = _figure(2, f"Skirt lateral accelerations, last {n} cycles")
    for ax, col, name in zip(
        axes, ("e_t_dd", "e_b_dd"), ("skirt top $\\ddot e_t$", "skirt bottom $\\ddot e_b$"), strict=True
    ):
        peaks = []
        for model, df in models.items():
            rows, lo = _select(df, sum(windows[model]) - n, n)
            values = rows[col].to_numpy()
            _plot(ax, rows["theta_deg"].to_numpy() - lo, values, model, lw=0.6, alpha=0.7)
            peaks.append(f"{model[0]}-DOF: {np.max(np.abs(values)):.0f}")
        ax.text(
            0.99,
            0.03,
            "max |ë| [m/s²]  " + ",  ".join(peaks),
            ha="right",
            va="bottom",
            fontsize=8,
            transform=ax.transAxes,
            bbox={"facecolor": "white", "alpha": 0.8, "lw": 0},
        )
        ax.set_ylabel(f"{name} [m/s²]")
    _legend(axes[0])
    _crank_axis(axes[-1], 0, CYCLE_DEG * n, 180, "crank angle from the start of the three cycles [deg]")
    return fig


def _motion(models: dict, config: dict, windows: dict) -> Figure:
    """Pin translation [µm], piston tilt [mrad], pendulum angle [deg], last cycle (seed fig. 18)."""
    piston = config["piston"]
    fig, axes = _figure(3, "Piston secondary motion and pendulum angle, last evaluation cycle")
    for model, df in models.items():
        rows, x = _last_cycle(df, sum(windows[model]))
        _plot(axes[0], x, _pin(rows, piston) * UM, model)
        _plot(axes[1], x, rows["beta"].to_numpy() * MRAD, model)
        if not _is_baseline(model):
            for _, column, changes in _pendulum_curves(config, "gamma"):
                _plot(axes[2], x, np.degrees(rows[column].to_numpy(dtype=float)), model, **changes)
    axes[0].set_ylabel("translation $e_{pin}$ [µm]")
    axes[1].set_ylabel("tilt β [mrad]")
    axes[2].set_ylabel("pendulum γ [deg]")
    if _absorber_model(models) is None:
        _no_absorber(axes[2])
    else:
        _pendulum_legend(axes[2], config)
    _legend(axes[0])
    _crank_axis(axes[-1], -360, 360, 90)
    return fig


def _hysteresis(df: pd.DataFrame, config: dict, window: tuple[int, int]) -> Figure:
    """Absorber moment [N m] against the relative angle γ - β [rad], evaluation cycles
    (seed fig. 15): a panel per pendulum, each with its own spring and damper."""
    absorbers, L = _absorbers(config), config["piston"]["L"]
    n = len(absorbers)
    rows, _ = _select(df, *window)
    what = "3-DOF" if n == 1 else f"{2 + n}-DOF, {n} pendulums"
    fig, axes = _figure(n, f"Pendulum absorber hysteresis, {_cycles(window[1])} ({what})")
    beta_d = (rows["e_t_d"].to_numpy() - rows["e_b_d"].to_numpy()) / L
    for ax, ab, (j, gamma, _), (_, gamma_d, _) in zip(
        axes, absorbers, _pendulum_curves(config, "gamma"), _pendulum_curves(config, "gamma_d"), strict=True
    ):
        r = rows[gamma].to_numpy(dtype=float) - rows["beta"].to_numpy()
        r_d = rows[gamma_d].to_numpy(dtype=float) - beta_d
        stiffness = ab["k_t"] * r**3 + ab["k_l"] * r
        damping = ab["c_t"] * r_d
        ax.plot(r, stiffness + damping, color="tab:red", lw=0.7, alpha=0.6, label="total $M_t$")
        ax.plot(r, damping, color="tab:green", lw=0.5, alpha=0.6, label="damping $c_t\\,\\dot r$")
        order = np.argsort(r)
        ax.plot(r[order], stiffness[order], color="k", lw=1.4, label="stiffness $k_t r^3 + k_l r$")
        ax.set_ylabel("moment [N m]" if n == 1 else f"pendulum {j}: moment [N m]")
    axes[-1].set_xlabel("relative angle r = γ − β [rad]")
    axes[0].legend(
        loc="upper left", fontsize=8, title="r = γ − β: pendulum angle relative to the piston", title_fontsize=8
    )
    return fig


def _spectra(models: dict, config: dict, windows: dict) -> Figure:
    """Amplitude spectra of e_pin [µm], β [mrad], γ [deg] against engine order (seed figs. 5, 19)."""
    piston = config["piston"]
    counts = sorted({n for _, n in windows.values()})
    fig, axes = _figure(
        3, f"Amplitude spectra over {_cycles(counts[0]) if len(counts) == 1 else 'the evaluation cycles'}"
    )
    for model, df in models.items():
        rows, lo = _select(df, *windows[model])
        hi = lo + CYCLE_DEG * windows[model][1]
        theta = rows["theta_deg"].to_numpy()
        signals = [(axes[0], _pin(rows, piston) * UM, {}), (axes[1], rows["beta"].to_numpy() * MRAD, {})]
        if not _is_baseline(model):
            for _, column, changes in _pendulum_curves(config, "gamma"):
                signals.append((axes[2], np.degrees(rows[column].to_numpy(dtype=float)), changes))
        for ax, values, changes in signals:
            order, amplitude = amplitude_spectrum(theta, values, lo, hi)
            keep = (order > 0) & (order <= MAX_ORDER)
            _plot(ax, order[keep], amplitude[keep], model, **changes)
    for ax, name in zip(axes, ("translation $e_{pin}$ [µm]", "tilt β [mrad]", "pendulum γ [deg]"), strict=True):
        _log_scale(ax)
        ax.set_ylabel(name)
        ax.set_xticks(np.arange(0, MAX_ORDER + 0.25, 0.5), minor=True)
        ax.grid(which="minor", axis="x", alpha=0.3)
    if _absorber_model(models) is None:
        _no_absorber(axes[2])
    else:
        _pendulum_legend(axes[2], config)
    axes[0].legend(loc="upper right", ncol=2, fontsize=8, framealpha=0.85)  # the top edge holds the Hz axis
    axes[-1].set_xlim(0, MAX_ORDER)
    hz = config["speed"]["speed_rpm"] / 60.0  # order 1: once per crank revolution [Hz]
    axes[-1].set_xlabel(f"engine order [-] (order 1 = once per crank revolution = {hz:.1f} Hz at the mean speed)")
    top = axes[0].secondary_xaxis("top", functions=(lambda k: k * hz, lambda f: f / hz))
    top.set_xlabel(f"frequency at {config['speed']['speed_rpm']:g} rpm [Hz]", fontsize=8)
    top.tick_params(labelsize=8)
    return fig


def _drive(drive: pd.DataFrame, config: dict, total: int, absorber: str | None) -> Figure:
    """Cylinder pressure [bar], crank speed [rpm], piston side force [N], last cycle (seed fig. 9).

    The side force of gas and reciprocating inertia, F_side = (F_G + m (ÿ + g)) tan φ, is
    drawn with m = m_pis + m_pin (2-DOF) and, where the run has an absorber model
    (``absorber``: its name, ``3dof`` ...), with the pendulums' masses lumped in,
    m = (1 + Σ μ_j)(m_pis + m_pin) (swing terms left out).
    """
    piston, g = config["piston"], config["engine"]["g"]
    rows, x = _last_cycle(drive.sort_values("t"), total)
    m_rec = piston["m_pis"] + piston["m_pin"]
    fig, axes = _figure(
        3, f"Engine drive (shared by both models), {config['speed']['speed_rpm']:g} rpm mean, last cycle"
    )
    axes[0].plot(x, rows["p"].to_numpy() / 1.0e5, color="k", lw=1.2)
    axes[1].plot(x, rows["omega"].to_numpy() * 60.0 / (2.0 * np.pi), color="k", lw=1.2)
    inertia = rows["ydd"].to_numpy() + g
    masses = {BASELINE: m_rec}
    if absorber is not None:
        masses[absorber] = m_rec * (1.0 + sum(ab["mass_ratio"] for ab in _absorbers(config)))
    for model, m in masses.items():
        side = (rows["F_G"].to_numpy() + m * inertia) * rows["tan_phi"].to_numpy()
        _plot(axes[2], x, side, model, label=f"{_style(model)['label']}: m = {m * 1e3:.0f} g")
    axes[0].set_ylabel("cylinder pressure p [bar]")
    axes[1].set_ylabel("crank speed [rpm]")
    axes[2].set_ylabel("side force $F_{side}$ [N]")
    axes[2].legend(
        loc="upper right", fontsize=8, title="$F_{side} = (F_G + m(\\ddot y + g)) \\tan φ$", title_fontsize=8
    )
    _crank_axis(axes[-1], -360, 360, 90)
    return fig


def mark_locked(ax, cycle: np.ndarray, locked: np.ndarray, label: str | None = "locked cycles (NES capture)") -> None:
    """Shade each run of locked cycles (kernels/lock.py) of ``cycle`` [-] on ``ax``, one
    band per run from half a cycle before its first to half a cycle after its last, so
    that a single locked cycle shows as well as a long capture."""
    cycle, locked = np.asarray(cycle), np.asarray(locked, dtype=bool)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], locked.astype(np.int8), [0]])))
    for k, (start, stop) in enumerate(zip(edges[::2], edges[1::2], strict=True)):
        ax.axvspan(
            cycle[start] - 0.5,
            cycle[stop - 1] + 0.5,
            color="tab:green",
            alpha=0.15,
            lw=0,
            label=label if k == 0 else None,
        )


def _cycles_figure(cycles: pd.DataFrame, config: dict | None = None) -> Figure:
    """Per engine cycle, warm-up included: the skirt-top severity [m/s²] of both models
    and each pendulum's peak angle [deg] (``config``'s absorbers say how many; one
    without it); each model's evaluation window marked by filled markers (open ones
    before it), the cycles in which every pendulum was locked into a periodic orbit
    (NES capture, kernels/lock.py) shaded on both panels."""
    config = config or {}
    whose = "the pendulum's peak angle" if len(_absorbers(config)) == 1 else "each pendulum's peak angle"
    fig, axes = _figure(2, f"Per engine cycle: skirt-top severity and {whose}")
    rows = {m: g.sort_values("cycle") for m, g in cycles.groupby("model", observed=True)}
    rows = dict(sorted(rows.items(), key=lambda item: not _is_baseline(item[0])))  # the 2-DOF first
    absorber = _absorber_model(rows)
    locked = rows.get(absorber)
    for ax in axes:
        if locked is not None and locked["locked"].any():
            mark_locked(ax, locked["cycle"].to_numpy(), locked["locked"].to_numpy(), "locked: NES capture")
    for model, g in rows.items():
        n = g["cycle"].to_numpy()
        inside = g["window"].to_numpy(dtype=bool)
        panels = [(axes[0], g["severity_top"].to_numpy(dtype=float), {})]
        if not _is_baseline(model):
            for _, column, changes in _pendulum_curves(config, "gamma_peak"):
                panels.append((axes[1], np.degrees(g[column].to_numpy(dtype=float)), changes))
        for ax, y, changes in panels:
            style = _style(model) | changes
            ax.plot(n, y, "-", color=style["color"], lw=0.8, alpha=0.6, label=style["label"])
            ax.plot(n[inside], y[inside], "o", color=style["color"], ms=3.5)
            ax.plot(n[~inside], y[~inside], "o", color=style["color"], mfc="white", ms=3.5)
    axes[0].set_ylabel("severity top $S_t$ [m/s²]")
    axes[1].set_ylabel("peak pendulum angle [deg]")
    if locked is None:
        _no_absorber(axes[1])
    else:
        _pendulum_legend(axes[1], config)
    _legend(axes[0])
    last = int(cycles["cycle"].max()) if len(cycles) else 0
    axes[-1].set_xlim(-0.5, last + 0.5)
    axes[-1].set_xlabel("engine cycle from the start (720° each)")
    fig.supxlabel(
        "Filled markers: the model's evaluation window; open: its warm-up. Shaded: locked cycles, in which the "
        "pendulum's per-cycle peak angle repeats itself (kernels/lock.py): it has locked into a periodic orbit with "
        "the engine, the NES's capture.",
        fontsize=8,
        color="0.25",
        wrap=True,
    )
    return fig
