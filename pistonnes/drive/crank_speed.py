"""Crank speed theta_dot(theta) [rad/s] and acceleration theta_ddot(theta) [rad/s^2] over
one cycle, on the crank-angle grid (MODEL.md §3).

Every model is periodic over 720 deg and scaled so that its *time* mean is the mean
engine speed: the cycle lasts 4 pi / omega_mean exactly.

``flywheel``: 1/2 J_eff(theta) theta_dot^2 = E_0 + int (T_gas - T_mean) dtheta, with
  J_eff = J + m_rec y'^2, T_gas = -F_G y'; E_0 solved for the cycle time.
``constant``: theta_dot = omega_mean.
``harmonic``: theta_dot = s (1 + sum_k A_k cos(k theta + psi_k)), s set by the cycle time.
``trace``: measured theta_dot(theta) per mean speed, Lagrange-interpolated across speed,
  smoothed by trigonometric interpolation, scaled to the exact mean speed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pistonnes.config import Speed
from pistonnes.drive import exact_math
from pistonnes.drive.angle_grid import NODES, interpolate_traces, theta_grid
from pistonnes.errors import ConfigError


@dataclass(frozen=True)
class CrankSpeed:
    """theta_dot [rad/s] and theta_ddot [rad/s^2] on the grid; period [s] of one cycle."""

    omega: np.ndarray
    alpha: np.ndarray
    period: float


def rpm_to_rad_s(rpm):
    return np.asarray(rpm, dtype=np.float64) * (2.0 * np.pi / 60.0)


def _cycle_time(omega: np.ndarray) -> float:
    """Time [s] for one cycle: the integral of dtheta/theta_dot, trapezoidal on the grid."""
    return float(np.trapezoid(1.0 / omega, theta_grid()))


def constant_speed(omega_mean: float) -> CrankSpeed:
    omega = np.full(NODES, omega_mean)
    return CrankSpeed(omega=omega, alpha=np.zeros(NODES), period=4.0 * np.pi / omega_mean)


def harmonic_speed(speed: Speed, omega_mean: float) -> CrankSpeed:
    th = theta_grid()
    shape = np.ones(NODES)
    dshape = np.zeros(NODES)
    for k, amp, ph in zip(speed.orders, speed.amplitudes, np.deg2rad(speed.phases_deg), strict=True):
        s, c = exact_math.sincos(k * th + ph)
        shape += amp * c
        dshape -= amp * k * s
    scale = omega_mean * _cycle_time(shape) / (4.0 * np.pi)
    omega = scale * shape
    return CrankSpeed(omega=omega, alpha=omega * scale * dshape, period=4.0 * np.pi / omega_mean)


def flywheel_speed(
    omega_mean: float, inertia: float, m_rec: float, gas_force: np.ndarray, y1: np.ndarray, y2: np.ndarray
) -> CrankSpeed:
    """1-DOF crank train driven by the gas torque against a constant load torque.

    gas_force: F_G [N] on the grid; y1 [m/rad], y2 [m/rad^2]: pin kinematics on the grid.
    """
    th = theta_grid()
    torque = -gas_force * y1
    excess = torque - np.trapezoid(torque, th) / (4.0 * np.pi)
    # work of the excess torque from the start of the cycle [J]
    work = np.concatenate([[0.0], np.cumsum(0.5 * (excess[1:] + excess[:-1]) * np.diff(th))])
    j_eff = inertia + m_rec * y1**2

    def omega_of(e0):
        return np.sqrt(2.0 * (e0 + work) / j_eff)

    # the cycle time falls as E_0 rises: bisect between a slow and a fast crank
    target = 4.0 * np.pi / omega_mean
    lo = -work.min() * (1.0 + 1e-12) + 1e-12
    hi = max(lo, 0.0) + 0.5 * j_eff.max() * (omega_mean * omega_mean) * 4.0 + 1.0
    while _cycle_time(omega_of(hi)) > target:
        hi *= 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if _cycle_time(omega_of(mid)) > target:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-14 * hi:
            break
    omega = omega_of(0.5 * (lo + hi))
    dj = 2.0 * m_rec * y1 * y2
    alpha = (excess - 0.5 * omega**2 * dj) / j_eff
    return CrankSpeed(omega=omega, alpha=alpha, period=target)


def trace_speed(traces: dict[float, tuple[np.ndarray, np.ndarray]], speed_rpm: float) -> CrankSpeed:
    """Measured speed traces {speed_rpm: (theta_deg, omega [rad/s])}."""
    omega_mean = float(rpm_to_rad_s(speed_rpm))
    raw = interpolate_traces(traces, speed_rpm, "[speed] trace")
    # trigonometric interpolation: a smooth periodic omega(theta) and its derivative
    n = NODES - 1
    spec = np.fft.rfft(raw[:-1])
    k = np.arange(len(spec))
    keep = k <= 360  # orders up to 180: finer than any measured crank-speed ripple
    spec = np.where(keep, spec, 0.0)
    shape = np.fft.irfft(spec, n)
    dshape = np.fft.irfft(spec * (1j * k / 2.0), n)  # d/dtheta: mode k has k/2 cycles per rad
    shape = np.append(shape, shape[0])
    dshape = np.append(dshape, dshape[0])
    if shape.min() <= 0:
        raise ConfigError(
            f"[speed] trace: the interpolated crank speed at {speed_rpm:g} rpm is not positive everywhere; expected omega > 0",
            key="speed.trace",
        )
    scale = omega_mean * _cycle_time(shape) / (4.0 * np.pi)
    omega = scale * shape
    return CrankSpeed(omega=omega, alpha=omega * scale * dshape, period=4.0 * np.pi / omega_mean)
