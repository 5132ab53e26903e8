"""The engine drive (MODEL.md §3): kinematics, pressure, crank-speed models, step grid."""

import dataclasses

import numpy as np
import pytest

from pistonnes.config import Config
from pistonnes.drive.angle_grid import lagrange_weights, theta_grid_deg
from pistonnes.drive.kinematics import crank_kinematics
from pistonnes.drive.pressure import interpolate_traces, wiebe_pressure
from pistonnes.drive.tables import OperatingPoint, build_drive
from pistonnes.errors import ConfigError


def with_speed(**changes):
    cfg = Config()
    return dataclasses.replace(cfg, speed=dataclasses.replace(cfg.speed, **changes))


def test_kinematic_derivatives_match_finite_differences_with_offsets():
    """y' and y'' of MODEL.md §3 are the crank-angle derivatives of y, with crank and
    pin offsets, and tan(phi) is the rod's slope (r sin theta - d + C_p) / l."""
    r, l, d, cp = 0.031, 0.105, 0.004, 0.0015
    th = np.linspace(-2 * np.pi, 2 * np.pi, 2001)
    k = crank_kinematics(th, r, l, d, cp)
    h = 1e-5
    kp, km = crank_kinematics(th + h, r, l, d, cp), crank_kinematics(th - h, r, l, d, cp)
    np.testing.assert_allclose(k.y1, (kp.y - km.y) / (2 * h), atol=1e-9)
    np.testing.assert_allclose(k.y2, (kp.y1 - km.y1) / (2 * h), atol=1e-8)
    s = (r * np.sin(th) - d + cp) / l
    np.testing.assert_allclose(k.tan_phi, s / np.sqrt(1 - s * s), rtol=1e-12)


def test_wiebe_pressure_peaks_near_54_bar_16_deg_after_firing_tdc():
    """MODEL.md §3: the default single-zone Wiebe cycle peaks near 54 bar about 16 deg
    after firing TDC, and the table is periodic over the 720 deg cycle."""
    cfg = Config()
    p = wiebe_pressure(cfg.engine, cfg.pressure, 0.0)
    deg = theta_grid_deg()
    assert p.max() / 1e5 == pytest.approx(54.0, abs=1.5)
    assert deg[p.argmax()] == pytest.approx(16.0, abs=2.0)
    assert p[0] == pytest.approx(p[-1], rel=1e-12)
    assert np.all(p > 0.9e5)


@pytest.mark.parametrize("model", ["flywheel", "constant", "harmonic"])
def test_crank_speed_has_the_mean_speed_over_time(model):
    """Whatever the model, a cycle of 720 deg lasts 4 pi / omega_mean: the time mean of
    the crank speed is the mean engine speed; theta(t) on the step grid is consistent
    with omega and omega with alpha."""
    extra = dict(orders=(0.5, 1.0), amplitudes=(0.05, 0.03), phases_deg=(10.0, -40.0)) if model == "harmonic" else {}
    cfg = with_speed(model=model, speed_rpm=3200.0, **extra)
    drive = build_drive(OperatingPoint.from_config(cfg), 5e-6, 2)
    omega_mean = 3200.0 * 2 * np.pi / 60
    assert drive.period == pytest.approx(4 * np.pi / omega_mean, rel=1e-12)
    k1 = drive.cycle_start[1]
    assert drive.t[k1] >= drive.period - 1e-15 and drive.t[k1 - 1] < drive.period
    assert np.rad2deg(drive.theta[k1]) == pytest.approx(360.0, abs=0.2)
    dtheta = np.gradient(drive.theta, drive.dt)[1:-1]
    np.testing.assert_allclose(dtheta, drive.omega[1:-1], rtol=1e-5)
    domega = np.gradient(drive.omega, drive.dt)[1:-1]
    assert np.abs(domega - drive.alpha[1:-1]).max() < 1e-3 * max(np.abs(drive.alpha).max(), 1.0) + 1.0
    if model == "constant":
        np.testing.assert_allclose(drive.omega, omega_mean, rtol=1e-14)
        assert np.all(drive.alpha == 0.0)
    else:
        assert drive.omega.max() > 1.02 * omega_mean  # a real ripple


def test_flywheel_speed_rises_in_expansion():
    """The gas torque accelerates the crank through the expansion stroke (0 to 180 deg)
    and the load slows it through compression: the speed peaks after firing TDC."""
    drive = build_drive(OperatingPoint.from_config(Config()), 5e-6, 1)
    deg = np.rad2deg(drive.theta)
    assert 0.0 < deg[drive.omega.argmax()] < 180.0
    assert -180.0 < deg[drive.omega.argmin()] < 60.0


def test_piston_acceleration_is_second_derivative_of_its_position():
    """ydd on the step grid is d2y/dt2 of the pin height y(theta(t))."""
    cfg = Config()
    drive = build_drive(OperatingPoint.from_config(cfg), 2e-6, 1)
    e = cfg.engine
    y = crank_kinematics(drive.theta, e.stroke / 2, e.conrod, e.crank_offset, 0.0).y
    ydd = (y[2:] - 2 * y[1:-1] + y[:-2]) / drive.dt**2
    assert np.abs(ydd - drive.ydd[1:-1]).max() < 1e-3 * np.abs(drive.ydd).max()


def test_lagrange_interpolation_across_speed():
    """A quantity quadratic in mean speed is reproduced exactly between three traces;
    one trace cannot serve another speed, and no speed outside the traces is served."""
    th = np.linspace(-360, 355, 144)
    shape = 1 + 0.5 * np.cos(np.deg2rad(th))
    traces = {s: (th, shape * (1 + 1e-4 * s + 1e-8 * s * s)) for s in (3000.0, 3600.0, 4200.0)}
    got = interpolate_traces(traces, 3900.0, "[pressure] trace")
    want = np.interp(theta_grid_deg(), np.append(th, 360.0), np.append(shape, shape[0])) * (
        1 + 1e-4 * 3900 + 1e-8 * 3900**2
    )
    np.testing.assert_allclose(got, want, rtol=1e-12)
    np.testing.assert_allclose(lagrange_weights(3600.0, [3000.0, 3600.0, 4200.0]), [0, 1, 0], atol=1e-15)
    with pytest.raises(ConfigError, match="single mean speed"):
        interpolate_traces({3000.0: traces[3000.0]}, 3500.0, "[pressure] trace")
    with pytest.raises(ConfigError, match="outside the measured speeds"):
        interpolate_traces(traces, 5000.0, "[pressure] trace")
