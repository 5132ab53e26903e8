"""Evaluate the equations of motion at given states, outside the time loop.

For validation (MODEL.md §7 item 1) and for checking peers: q_dd = M^-1 f at arbitrary
states, drive values and designs, with the same Warp functions the integrator uses.
"""

import warp as wp

from . import eom
from .cache import built_once


@built_once
def acceleration_kernel(real, with_absorber: bool):
    """Kernel: params [n, P], state [n, 6] (q, q_dot), drive [n] of (ydd + g, tan_phi,
    F_G) -> out [n, 5] of (e_t_dd, e_b_dd, gamma_dd [m/s^2, m/s^2, rad/s^2], W_top,
    W_bottom [N]); poly: eom's sincos_poly()."""
    E = eom.build(real)
    vec3 = E.vec3
    absorber = 1 if with_absorber else 0
    accelerations = E.accelerations_3dof if with_absorber else E.accelerations_2dof

    @wp.kernel(module="unique", enable_backward=False)
    def probe(
        params: wp.array2d(dtype=real),
        state: wp.array2d(dtype=real),
        drive: wp.array(dtype=vec3),
        out: wp.array2d(dtype=real),
        poly: E.SinCosPoly,
    ):
        i = wp.tid()
        d = E.load_design(params, i, absorber)
        q = vec3(state[i, 0], state[i, 1], state[i, 2])
        v = vec3(state[i, 3], state[i, 4], state[i, 5])
        acc, W_t, W_b, sin_g = accelerations(q, v, drive[i], d, poly)
        out[i, 0] = acc[0]
        out[i, 1] = acc[1]
        out[i, 2] = acc[2]
        out[i, 3] = W_t
        out[i, 4] = W_b

    return probe
