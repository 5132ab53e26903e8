"""The engine drive of one operating point on the solver's time grid (MODEL.md §3).

An operating point is everything the drive depends on: engine geometry, pressure model,
speed model and mean speed, the reciprocating mass m_pis + m_pin (it loads the flywheel)
and the pin offset C_p (it tilts the rod). Its :class:`Drive` is computed once and
shared by every design there, baseline included: the absorber does not change theta(t).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pistonnes.config import Config, Engine, Pressure, Speed
from pistonnes.drive.angle_grid import theta_grid, theta_grid_deg
from pistonnes.drive.crank_speed import (
    CrankSpeed,
    constant_speed,
    flywheel_speed,
    harmonic_speed,
    rpm_to_rad_s,
    trace_speed,
)
from pistonnes.drive.kinematics import crank_kinematics, piston_area
from pistonnes.drive.pressure import BAR, trace_pressure, wiebe_pressure

Traces = dict  # {speed_rpm: (theta_deg [deg], values)}: pressure in Pa, crank speed in rad/s


@dataclass(frozen=True)
class OperatingPoint:
    """The inputs of one drive: engine, pressure, speed, m_rec = m_pis + m_pin [kg], C_p [m]."""

    engine: Engine
    pressure: Pressure
    speed: Speed
    m_rec: float
    pin_offset: float
    pressure_traces: Traces | None = field(default=None, compare=False, hash=False)
    speed_traces: Traces | None = field(default=None, compare=False, hash=False)

    @classmethod
    def from_config(
        cls, cfg: Config, pressure_traces: Traces | None = None, speed_traces: Traces | None = None
    ) -> OperatingPoint:
        return cls(
            engine=cfg.engine,
            pressure=cfg.pressure,
            speed=cfg.speed,
            m_rec=cfg.piston.m_pis + cfg.piston.m_pin,
            pin_offset=cfg.piston.C_p,
            pressure_traces=pressure_traces,
            speed_traces=speed_traces,
        )


@dataclass(frozen=True)
class Drive:
    """Per-step drive [n_steps + 1] on t_n = n dt, and the cycle boundaries.

    t [s], theta [rad] (unwrapped, from -2 pi), omega = theta_dot [rad/s],
    alpha = theta_ddot [rad/s^2], ydd = pin axial acceleration [m/s^2], tan_phi [-],
    p [Pa] cylinder pressure, F_G = (p - p_cc) pi B^2/4 [N], g [m/s^2].
    cycle_start[k] is the first step of cycle k (theta >= -360 + 720 k deg); the last
    entry is the step that ends the run.
    """

    dt: float
    period: float
    g: float
    t: np.ndarray
    theta: np.ndarray
    omega: np.ndarray
    alpha: np.ndarray
    ydd: np.ndarray
    tan_phi: np.ndarray
    p: np.ndarray
    F_G: np.ndarray
    cycle_start: np.ndarray

    @property
    def n_steps(self) -> int:
        return int(self.cycle_start[-1])

    def kernel_table(self) -> np.ndarray:
        """[n_steps + 1, 3]: (ydd + g [m/s^2], tan_phi [-], F_G [N]), as the kernels read it."""
        return np.stack([self.ydd + self.g, self.tan_phi, self.F_G], axis=1)


def crank_speed_of(op: OperatingPoint, gas_force: np.ndarray) -> CrankSpeed:
    omega_mean = float(rpm_to_rad_s(op.speed.speed_rpm))
    model = op.speed.model
    if model == "constant":
        return constant_speed(omega_mean)
    if model == "harmonic":
        return harmonic_speed(op.speed, omega_mean)
    if model == "trace":
        return trace_speed(op.speed_traces, op.speed.speed_rpm)
    kin = _grid_kinematics(op)
    return flywheel_speed(omega_mean, op.speed.flywheel_inertia, op.m_rec, gas_force, kin.y1, kin.y2)


def _grid_kinematics(op: OperatingPoint):
    e = op.engine
    return crank_kinematics(theta_grid(), 0.5 * e.stroke, e.conrod, e.crank_offset, op.pin_offset)


def pressure_of(op: OperatingPoint) -> np.ndarray:
    """p(theta) [Pa] on the crank-angle grid."""
    if op.pressure.model == "trace":
        return trace_pressure(op.pressure_traces, op.speed.speed_rpm)
    return wiebe_pressure(op.engine, op.pressure, op.pin_offset)


def _theta_of_time(tau: np.ndarray, speed: CrankSpeed) -> np.ndarray:
    """theta [rad] at times tau in [0, period] within one cycle: inverse of
    t(theta) = int dtheta/omega, by cubic Hermite interpolation (dtheta/dt = omega)."""
    th = theta_grid()
    inv = 1.0 / speed.omega
    t_nodes = np.concatenate([[0.0], np.cumsum(0.5 * (inv[1:] + inv[:-1]) * np.diff(th))])
    j = np.clip(np.searchsorted(t_nodes, tau, side="right") - 1, 0, len(th) - 2)
    h = t_nodes[j + 1] - t_nodes[j]
    s = (tau - t_nodes[j]) / h
    h00 = (1 + 2 * s) * (1 - s) ** 2
    h10 = s * (1 - s) ** 2
    h01 = s**2 * (3 - 2 * s)
    h11 = s**2 * (s - 1)
    return h00 * th[j] + h10 * h * speed.omega[j] + h01 * th[j + 1] + h11 * h * speed.omega[j + 1]


def build_drive(op: OperatingPoint, dt: float, n_cycles: int) -> Drive:
    """Drive tables for ``n_cycles`` cycles of 720 deg from theta = -360 deg, at step dt [s]."""
    e = op.engine
    area = piston_area(e.bore)
    p_grid = pressure_of(op)
    p_cc = op.pressure.p_crankcase_bar * BAR
    speed = crank_speed_of(op, (p_grid - p_cc) * area)
    period = speed.period

    # cycle k starts at t = k T: its first step is the first n with n dt >= k T
    starts = np.ceil(np.arange(n_cycles + 1) * period / dt - 1e-9).astype(np.int64)
    n_steps = int(starts[-1])
    t = np.arange(n_steps + 1) * dt
    cycle = np.floor(t / period + 1e-12)
    tau = np.clip(t - cycle * period, 0.0, period)
    if op.speed.model == "constant":
        theta_in = -2.0 * np.pi + speed.omega[0] * tau
    else:
        theta_in = _theta_of_time(tau, speed)
    theta = theta_in + 4.0 * np.pi * cycle

    theta_deg_in = np.rad2deg(theta_in)
    grid_deg = theta_grid_deg()
    omega = np.interp(theta_deg_in, grid_deg, speed.omega)
    alpha = np.interp(theta_deg_in, grid_deg, speed.alpha)
    kin = crank_kinematics(theta, 0.5 * e.stroke, e.conrod, e.crank_offset, op.pin_offset)
    p = np.interp(theta_deg_in, grid_deg, p_grid)
    return Drive(
        dt=dt,
        period=period,
        g=e.g,
        t=t,
        theta=theta,
        omega=omega,
        alpha=alpha,
        ydd=kin.y2 * omega**2 + kin.y1 * alpha,
        tan_phi=kin.tan_phi,
        p=p,
        F_G=(p - p_cc) * area,
        cycle_start=starts,
    )
