"""The run figures are written from a synthetic history and drive (no simulator run)."""

import numpy as np
import pandas as pd
import pytest
from matplotlib.image import imread

from pistonnes.analysis.spectra import amplitude_spectrum
from pistonnes.plots import run as plots_run
from pistonnes.plots.run import draw_run_figures

ALL = ["eccentricities.png", "accelerations.png", "motion.png", "spectra.png", "drive.png", "hysteresis.png"]
CONFIG = {
    "engine": {"g": 9.81},
    "speed": {"speed_rpm": 3500.0},
    "piston": {"clearance": 18e-6, "L": 0.04, "a": 0.022, "m_pis": 0.30, "m_pin": 0.06},
    "absorber": {"k_t": 65.0, "k_l": 0.0, "c_t": 0.01, "mass_ratio": 0.125},
    "solver": {"warmup_cycles": 1, "eval_cycles": 1},
}


def synthetic(samples_per_cycle: int = 300, cycles: int = 2) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Sinusoidal history (both models) and drive over ``cycles`` cycles from -360 deg."""
    theta = -360.0 + 720.0 * np.arange(samples_per_cycle * cycles + 1) / samples_per_cycle
    x = np.radians(theta)
    omega = 2.0 * np.pi * 3500.0 / 60.0
    t = (theta + 360.0) / np.degrees(omega)
    frames = []
    for model, gain in (("2dof", 1.0), ("3dof", 0.8)):
        e_t = gain * 20e-6 * np.sin(x)
        e_b = gain * 15e-6 * np.sin(x + 0.5)
        gamma = 0.3 * np.sin(0.5 * x) if model == "3dof" else np.full_like(x, np.nan)
        frames.append(
            pd.DataFrame(
                {
                    "model": model,
                    "t": t,
                    "theta_deg": theta,
                    "e_t": e_t,
                    "e_b": e_b,
                    "beta": (e_t - e_b) / 0.04,
                    "gamma": gamma,
                    "e_t_d": omega * gain * 20e-6 * np.cos(x),
                    "e_b_d": omega * gain * 15e-6 * np.cos(x + 0.5),
                    "gamma_d": 0.15 * omega * np.cos(0.5 * x) if model == "3dof" else np.nan,
                    "e_t_dd": -(omega**2) * e_t,
                    "e_b_dd": -(omega**2) * e_b,
                    "gamma_dd": -0.25 * omega**2 * gamma,
                    "W_tT": 0.0,
                    "W_tA": 0.0,
                    "W_bT": 0.0,
                    "W_bA": 0.0,
                    "iterations": 2,
                }
            )
        )
    drive = pd.DataFrame(
        {
            "t": t,
            "theta_deg": theta,
            "omega": omega * (1.0 + 0.05 * np.sin(x)),
            "alpha": 0.0,
            "ydd": -(omega**2) * 0.031 * np.cos(x),
            "tan_phi": 0.3 * np.sin(x),
            "p": 1e5 + 50e5 * np.exp(-(((np.mod(theta + 360.0, 720.0) - 375.0) / 30.0) ** 2)),
            "F_G": 1000.0 * np.exp(-((x / 0.5) ** 2)),
        }
    )
    return pd.concat(frames, ignore_index=True), drive


def assert_png_drawn(path):
    assert path.exists() and path.stat().st_size > 10_000, path
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert imread(path).var() > 0, f"{path.name} is blank"


def test_all_six_figures_are_drawn(tmp_path):
    history, drive = synthetic()
    paths = draw_run_figures(history, drive, CONFIG, tmp_path / "plots")
    assert sorted(p.name for p in paths) == sorted(ALL)
    for name in ALL:
        assert_png_drawn(tmp_path / "plots" / name)


def test_two_dof_alone_has_no_hysteresis(tmp_path):
    history, drive = synthetic()
    paths = draw_run_figures(history[history["model"] == "2dof"], drive, CONFIG, tmp_path)
    assert sorted(p.name for p in paths) == sorted(ALL[:-1])
    for name in ALL[:-1]:
        assert_png_drawn(tmp_path / name)
    assert not (tmp_path / "hysteresis.png").exists()


def test_spectrum_reads_amplitude_at_its_engine_order():
    theta = np.linspace(-360.0, 1080.0, 5001)  # 4 crank revolutions, uneven against the grid
    order, amplitude = amplitude_spectrum(theta, 3.0 * np.sin(np.radians(1.5 * theta)) + 7.0, -360.0, 1080.0)
    assert order[np.argmax(amplitude)] == pytest.approx(1.5)
    assert amplitude.max() == pytest.approx(3.0, rel=1e-3)


def models_of(history):
    return {m: g.sort_values("t") for m, g in history.groupby("model")}


def test_eccentricities_say_that_beyond_the_clearance_is_hertzian_penetration():
    """The skirt runs past ±c under load (a compliant Hertzian contact): the figure
    shades that band and says so."""
    history, _ = synthetic()
    fig = plots_run._eccentricities(models_of(history), CONFIG, {"2dof": (1, 1), "3dof": (1, 1)})
    assert "Hertzian penetration" in fig._supxlabel.get_text()
    for ax in fig.axes:
        (lo, hi) = ax.get_ylim()
        spans = sorted((p.get_y(), p.get_y() + p.get_height()) for p in ax.patches)
        c = CONFIG["piston"]["clearance"] * 1e6
        assert spans == [pytest.approx((lo, -c)), pytest.approx((c, hi))]
        assert hi > 20.0 * 0.8 and lo < -15.0 * 0.8  # the synthetic eccentricities are inside the frame


def test_the_hysteresis_legend_defines_r():
    history, _ = synthetic()
    fig = plots_run._hysteresis(models_of(history)["3dof"], CONFIG, (1, 1))
    legend = fig.axes[0].get_legend()
    labels = [t.get_text() for t in legend.get_texts()]
    assert any("r" in label for label in labels)
    assert "r = γ − β" in legend.get_title().get_text()
    assert "r = γ − β" in fig.axes[0].get_xlabel()


def test_spectra_show_no_empty_decade_and_give_the_frequency_in_hz():
    history, _ = synthetic()
    fig = plots_run._spectra(models_of(history), CONFIG, {"2dof": (1, 1), "3dof": (1, 1)})
    panels = [ax for ax in fig.axes if ax.get_yscale() == "log"]
    assert len(panels) == 3
    for ax in panels:
        y = np.concatenate([line.get_ydata() for line in ax.lines])
        y = y[np.isfinite(y) & (y > 0)]
        lo, hi = ax.get_ylim()
        assert lo >= max(y.min(), y.max() * 1e-5) / 10 and hi <= y.max() * 10  # no decade without data
    hz = CONFIG["speed"]["speed_rpm"] / 60.0
    assert f"{hz:.1f} Hz" in panels[-1].get_xlabel()
    (top,) = [c for c in fig.axes[0].child_axes if "Hz" in c.get_xlabel()]
    forward = top._functions[0]
    assert forward(1.0) == pytest.approx(hz) and forward(2.0) == pytest.approx(2 * hz)


def test_a_log_axis_ends_at_the_data_not_decades_below_it():
    """Amplitudes over two decades get an axis of about two decades; a round-off
    floor far below the peak is cut at five decades."""
    from matplotlib.figure import Figure

    ax = Figure().subplots()
    ax.plot([1, 2, 3], [1e-2, 1.0, 0.3])
    plots_run._log_scale(ax)
    lo, hi = ax.get_ylim()
    assert 1e-2 / 2 <= lo < 1e-2 and 1.0 < hi <= 2.0
    ax.lines[0].set_ydata([1e-16, 1.0, 0.3])
    plots_run._log_scale(ax)
    assert ax.get_ylim()[0] == pytest.approx(1e-5 / 1.5)


def test_each_model_is_read_over_its_own_evaluation_window():
    """A run's warm-up lasts until each model is stationary, so the 2-DOF and 3-DOF
    evaluation windows start at different cycles: a start-up transient at order 1 that
    the 2-DOF model still shows in its cycles 0-1 and no longer in 2-3 (order 2 only)
    must be absent from its spectrum when its window is (2, 2)."""
    history, _ = synthetic(cycles=4)
    two = history["model"] == "2dof"
    theta = np.radians(history.loc[two, "theta_deg"].to_numpy())
    transient = np.where(theta < np.radians(-360.0 + 2 * 720.0), 50e-6 * np.sin(theta), 0.0)
    history.loc[two, "e_t"] = 5e-6 * np.sin(2 * theta) + transient
    history.loc[two, "e_b"] = 5e-6 * np.sin(2 * theta) + transient
    metrics = pd.DataFrame({"model": ["2dof", "3dof"], "warmup_used": [2, 1], "cycles": [2, 3]})
    windows = plots_run.evaluation_windows(metrics)
    assert windows == {"2dof": (2, 2), "3dof": (1, 3)}
    fig = plots_run._spectra(models_of(history), CONFIG, windows)
    line = fig.axes[0].lines[0]  # translation, 2-DOF (drawn first)
    order, amplitude = line.get_xdata(), line.get_ydata()
    assert order[np.argmax(amplitude)] == pytest.approx(2.0)
    assert amplitude[np.argmin(np.abs(order - 1.0))] < 1e-3 * amplitude.max(), "the transient's order 1 is left out"
    failed = pd.DataFrame({"model": ["2dof"], "warmup_used": [np.nan], "cycles": [0]})
    assert plots_run.evaluation_windows(failed) == {}, "a failed run has no window of its own"


def synthetic_cycles(n: int = 20, lock_at: int = 8) -> pd.DataFrame:
    """Per-cycle rows of both models: the 3-DOF pendulum's peak angle grows and then
    repeats from ``lock_at`` on, as a captured pendulum's does; its evaluation window
    is its last 5 cycles, the 2-DOF model's cycles 3-7."""
    cycle = np.arange(n)
    peak = np.where(cycle < lock_at, 0.05 * (cycle + 1), 0.45)
    frames = []
    for model, window in (("2dof", (cycle >= 3) & (cycle < 8)), ("3dof", cycle >= n - 5)):
        frames.append(
            pd.DataFrame(
                {
                    "model": model,
                    "cycle": cycle,
                    "window": window,
                    "severity_top": 12000.0
                    + 500.0 * np.sin(cycle)
                    - (800.0 * (cycle >= lock_at) if model == "3dof" else 0.0),
                    "gamma_peak": peak if model == "3dof" else np.nan,
                    "locked": (cycle >= lock_at + 2) if model == "3dof" else np.zeros(n, dtype=bool),
                }
            )
        )
    return pd.concat(frames, ignore_index=True)


def test_with_a_per_cycle_table_a_seventh_figure_shows_it(tmp_path):
    history, drive = synthetic()
    paths = draw_run_figures(history, drive, CONFIG, tmp_path, cycles=synthetic_cycles())
    assert sorted(p.name for p in paths) == sorted([*ALL, "cycles.png"])
    assert_png_drawn(tmp_path / "cycles.png")


def test_the_cycles_figure_shades_the_locked_cycles_and_marks_each_window():
    """Severity of both models and the pendulum's peak angle per cycle; one shaded band
    over the locked cycles (10..19, from half a cycle before to half after) on each
    panel; filled markers are a model's window cycles, open ones its warm-up."""
    cycles = synthetic_cycles()
    fig = plots_run._cycles_figure(cycles)
    severity, angle = fig.axes[:2]
    for ax in (severity, angle):
        (band,) = ax.patches
        assert (band.get_x(), band.get_x() + band.get_width()) == (pytest.approx(9.5), pytest.approx(19.5))
    filled = [line for line in angle.lines if line.get_marker() == "o" and line.get_markerfacecolor() != "white"]
    (shown,) = [line for line in filled if len(line.get_xdata())]
    np.testing.assert_array_equal(shown.get_xdata(), np.arange(15, 20))
    np.testing.assert_allclose(shown.get_ydata(), np.degrees(0.45))
    assert "locked" in " ".join(t.get_text() for t in fig.legends + severity.get_legend().get_texts())


def test_locked_runs_are_shaded_one_band_each():
    from matplotlib.figure import Figure

    ax = Figure().subplots()
    plots_run.mark_locked(ax, np.arange(10), np.array([0, 1, 1, 0, 0, 1, 0, 1, 1, 1], dtype=bool))
    spans = sorted((p.get_x(), p.get_x() + p.get_width()) for p in ax.patches)
    assert spans == [(0.5, 2.5), (4.5, 5.5), (6.5, 9.5)]


TWO = CONFIG | {
    "absorber": [
        {"k_t": 65.0, "k_l": 0.0, "c_t": 0.01, "mass_ratio": 0.0625},
        {"k_t": 20.0, "k_l": 3.0, "c_t": 0.02, "mass_ratio": 0.0625},
    ]
}


def two_pendulums(history: pd.DataFrame) -> pd.DataFrame:
    """``history`` as a run of two pendulums (``4dof``, pendulum j's columns ``gamma_j``,
    ``gamma_d_j``, ``gamma_dd_j``): pendulum 1 swings at engine order 0.5 as the 3-DOF
    one does, pendulum 2 at order 1.5 with amplitude 0.2 rad."""
    out = history.replace({"model": {"3dof": "4dof"}})
    out = out.rename(columns={"gamma": "gamma_1", "gamma_d": "gamma_d_1", "gamma_dd": "gamma_dd_1"})
    x = np.radians(out["theta_deg"].to_numpy())
    omega = 2.0 * np.pi * 3500.0 / 60.0
    absorber = out["model"] == "4dof"
    out["gamma_2"] = np.where(absorber, 0.2 * np.sin(1.5 * x), np.nan)
    out["gamma_d_2"] = np.where(absorber, 0.3 * omega * np.cos(1.5 * x), np.nan)
    out["gamma_dd_2"] = np.where(absorber, -0.45 * omega**2 * np.sin(1.5 * x), np.nan)
    return out


def test_a_run_of_two_pendulums_draws_every_figure_with_each_pendulum(tmp_path):
    """A two-pendulum run's figures are the one-pendulum run's files, and those drawn
    per pendulum show each one: its angle (motion), its spectrum, peaking at its own
    engine order (0.5 and 1.5), a hysteresis panel of its own spring (k_t,j r³ +
    k_l,j r) and its peak angle per cycle (issue 29 item 7)."""
    history, drive = synthetic()
    history = two_pendulums(history)
    cycles = synthetic_cycles().replace({"model": {"3dof": "4dof"}}).rename(columns={"gamma_peak": "gamma_peak_1"})
    cycles["gamma_peak_2"] = 0.5 * cycles["gamma_peak_1"]
    paths = draw_run_figures(history, drive, TWO, tmp_path, cycles=cycles)
    assert sorted(p.name for p in paths) == sorted([*ALL, "cycles.png"])
    for path in paths:
        assert_png_drawn(path)
    models, windows = models_of(history), {"2dof": (1, 1), "4dof": (1, 1)}
    labels = lambda ax: [line.get_label() for line in ax.lines if line.get_label().startswith("pendulum")]  # noqa: E731
    angle = plots_run._motion(models, TWO, windows).axes[2]
    assert labels(angle) == ["pendulum 1", "pendulum 2"]
    np.testing.assert_allclose([np.nanmax(line.get_ydata()) for line in angle.lines], np.degrees([0.3, 0.2]), rtol=0.02)
    spectra = plots_run._spectra(models, TWO, windows).axes[2]
    assert labels(spectra) == ["pendulum 1", "pendulum 2"]
    assert [line.get_xdata()[np.argmax(line.get_ydata())] for line in spectra.lines] == pytest.approx([0.5, 1.5])
    panels = plots_run._hysteresis(models["4dof"], TWO, (1, 1)).axes
    assert len(panels) == 2
    for ax, absorber in zip(panels, TWO["absorber"], strict=True):
        (spring,) = [line for line in ax.lines if line.get_label().startswith("stiffness")]
        r, moment = spring.get_xdata(), spring.get_ydata()
        np.testing.assert_allclose(moment, absorber["k_t"] * r**3 + absorber["k_l"] * r)
    peaks = plots_run._cycles_figure(cycles, TWO).axes[1]
    assert labels(peaks) == ["pendulum 1", "pendulum 2"]
