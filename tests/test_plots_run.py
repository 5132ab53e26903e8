"""The run figures are written from a synthetic history and drive (no simulator run)."""

import numpy as np
import pandas as pd
import pytest
from matplotlib.image import imread

from pistonnes.io.plots_run import draw_run_figures
from pistonnes.spectra import amplitude_spectrum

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
