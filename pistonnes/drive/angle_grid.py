"""The fine crank-angle grid on which the drive's functions of theta are tabulated.

One four-stroke cycle, theta from -360 deg to +360 deg inclusive, at ``STEP_DEG``. Tables
on it are periodic: the last node repeats the first.
"""

from __future__ import annotations

import numpy as np

from pistonnes.errors import ConfigError

STEP_DEG = 0.05
NODES = int(round(720.0 / STEP_DEG)) + 1


def theta_grid_deg() -> np.ndarray:
    """Nodes [deg] from -360 to 360 inclusive."""
    return np.linspace(-360.0, 360.0, NODES)


def theta_grid() -> np.ndarray:
    """Nodes [rad] from -2 pi to 2 pi inclusive."""
    return np.deg2rad(theta_grid_deg())


def wrap_deg(theta_deg):
    """Crank angle [deg] folded into [-360, 360)."""
    return (np.asarray(theta_deg, dtype=np.float64) + 360.0) % 720.0 - 360.0


def periodic_interp(theta_deg, table: np.ndarray) -> np.ndarray:
    """Linear interpolation of a grid table at any crank angle [deg], periodic in 720 deg."""
    x = wrap_deg(theta_deg)
    return np.interp(x, theta_grid_deg(), table)


def resample_periodic(theta_deg: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Samples over one 720 deg cycle (any start, increasing angle) onto the grid,
    linearly and periodically."""
    x = wrap_deg(theta_deg)
    order = np.argsort(x, kind="stable")
    x, v = x[order], values[order]
    # close the period on both sides so that np.interp sees no edge
    xp = np.concatenate([x[-1:] - 720.0, x, x[:1] + 720.0])
    vp = np.concatenate([v[-1:], v, v[:1]])
    return np.interp(theta_grid_deg(), xp, vp)


def lagrange_weights(x: float, nodes) -> np.ndarray:
    """Weights l_j(x) of the Lagrange polynomial through ``nodes`` (seed: across mean speed)."""
    nodes = np.asarray(nodes, dtype=np.float64)
    w = np.ones(len(nodes))
    for j, xj in enumerate(nodes):
        for m, xm in enumerate(nodes):
            if m != j:
                w[j] *= (x - xm) / (xj - xm)
    return w


def interpolate_traces(traces: dict[float, tuple[np.ndarray, np.ndarray]], speed_rpm: float, what: str) -> np.ndarray:
    """Resample each trace onto the grid and combine them with Lagrange weights in speed.

    The requested speed must be one of the measured speeds or lie between them: a
    polynomial in speed is not extrapolated."""
    exact = check_trace_speed(traces, speed_rpm, what)
    if exact is not None:
        return resample_periodic(*traces[exact])
    speeds = sorted(traces)
    w = lagrange_weights(speed_rpm, speeds)
    return sum(wj * resample_periodic(*traces[s]) for wj, s in zip(w, speeds, strict=True))


def check_trace_speed(traces: dict, speed_rpm: float, what: str) -> float | None:
    """Refuse a mean speed the traces cannot serve; returns the trace speed it equals,
    if any (then no interpolation is needed)."""
    speeds = sorted(traces)
    for s in speeds:
        if abs(s - speed_rpm) <= 1e-9 * max(1.0, abs(s)):
            return s
    if len(speeds) < 2:
        raise ConfigError(
            f"{what}: speed_rpm = {speed_rpm:g} needs interpolation across mean speed, but the trace has a single mean speed "
            f"({speeds[0]:g} rpm); expected traces at two or more speeds or speed_rpm = {speeds[0]:g}",
            key="speed.speed_rpm",
        )
    if not speeds[0] <= speed_rpm <= speeds[-1]:
        raise ConfigError(
            f"{what}: speed_rpm = {speed_rpm:g} is outside the measured speeds {speeds[0]:g}-{speeds[-1]:g} rpm; "
            "expected a speed inside that range (no extrapolation)",
            key="speed.speed_rpm",
        )
    return None
