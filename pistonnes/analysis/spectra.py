"""Amplitude spectra of crank-angle signals against engine order (seed figs. 5, 19)."""

from __future__ import annotations

import numpy as np

SPECTRUM_STEP_DEG = 0.25  # uniform crank-angle grid for the spectra [deg]


def resample(theta_deg: np.ndarray, values: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """``values`` on the uniform crank-angle grid lo, lo + SPECTRUM_STEP_DEG, ... < hi [deg]."""
    grid = lo + SPECTRUM_STEP_DEG * np.arange(round((hi - lo) / SPECTRUM_STEP_DEG))
    return np.interp(grid, theta_deg, values)


def amplitude_spectrum(
    theta_deg: np.ndarray, values: np.ndarray, lo: float, hi: float
) -> tuple[np.ndarray, np.ndarray]:
    """Single-sided amplitude spectrum of ``values`` over crank angles [lo, hi) deg.

    Resampled on a uniform crank-angle grid (the crank speed fluctuates), mean removed,
    periodic Hann window, amplitude-corrected so that a sinusoid of amplitude A on a bin
    reads A (same unit as ``values``). Returns (engine order [-], amplitude): bin j is
    order j / N_rev with N_rev = (hi - lo) / 360 crank revolutions.
    """
    y = resample(theta_deg, values, lo, hi)
    n = y.size
    window = 0.5 * (1.0 - np.cos(2.0 * np.pi * np.arange(n) / n))
    amplitude = 2.0 * np.abs(np.fft.rfft((y - y.mean()) * window)) / window.sum()
    return np.arange(amplitude.size) / ((hi - lo) / 360.0), amplitude
