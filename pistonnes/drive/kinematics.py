"""Slider-crank kinematics with crank and pin offsets (MODEL.md §3).

Angles in rad, lengths in m. ``theta`` is the crank angle, 0 at firing TDC.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pistonnes.drive import exact_math


@dataclass(frozen=True)
class CrankKinematics:
    """Pin position and its crank-angle derivatives at crank angles ``theta`` [rad].

    y [m]: pin height above the crank centre; y1 = dy/dtheta [m/rad];
    y2 = d2y/dtheta2 [m/rad^2]; tan_phi [-]: tangent of the rod angle phi.
    """

    y: np.ndarray
    y1: np.ndarray
    y2: np.ndarray
    tan_phi: np.ndarray


def crank_kinematics(
    theta, crank_radius: float, conrod: float, crank_offset: float, pin_offset: float
) -> CrankKinematics:
    """MODEL.md §3: sin phi = (r sin theta - d + C_p)/l, y = r cos theta + l cos phi,
    y' = -r sin theta - r cos theta tan phi,
    y'' = -r cos theta + r sin theta tan phi - r^2 cos^2 theta / (l cos^3 phi)."""
    r, l = crank_radius, conrod
    theta = np.asarray(theta, dtype=np.float64)
    st, ct = exact_math.sincos(theta)  # host-independent bits (exact_math's docstring)
    sin_phi = (r * st - crank_offset + pin_offset) / l
    cos_phi = np.sqrt(1.0 - sin_phi**2)
    tan_phi = sin_phi / cos_phi
    y = r * ct + l * cos_phi
    y1 = -r * st - r * ct * tan_phi
    y2 = -r * ct + r * st * tan_phi - r * r * ct**2 / (l * (cos_phi * cos_phi * cos_phi))
    return CrankKinematics(y=y, y1=y1, y2=y2, tan_phi=tan_phi)


def piston_area(bore: float) -> float:
    """Crown area pi B^2 / 4 [m^2]."""
    return 0.25 * np.pi * (bore * bore)
