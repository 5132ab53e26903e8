"""Evaluate the equations of motion at given states, outside the time loop.

For validation (MODEL.md §7 item 1) and for checking peers: q_dd = M^-1 f at arbitrary
states, drive values and designs, with the same Warp functions the integrator uses.
"""

import warp as wp

from pistonnes.kernels.cache import built_once
from pistonnes.kernels.eom import build as build_eom
from pistonnes.kernels.tuning import cpu_compiler_flags
from pistonnes.model.layout import Model


def acceleration_kernel(real, model: Model):
    """Kernel for ``model`` (layout.Model): params [n,
    len(model.params)], state [n, 2 model.dofs] (q, q_dot), drive [n] of (ydd + g,
    tan_phi, F_G) -> out [n, model.dofs + 2] of (q_dd [m/s^2, m/s^2, then the absorbers'
    rad/s^2], W_top, W_bottom [N]); poly: trig's sincos_poly()."""
    return _acceleration_kernel(real, model)


@built_once
def _acceleration_kernel(real, model: Model):
    eom = build_eom(real, model)
    dofs = model.dofs
    cpu_options = {"cpu_compiler_flags": cpu_compiler_flags()}  # the named target, as the integrator's

    @wp.kernel(module="unique", enable_backward=False, module_options=cpu_options)
    def probe(
        params: wp.array2d(dtype=real),
        state: wp.array2d(dtype=real),
        drive: wp.array(dtype=eom.vec3),
        out: wp.array2d(dtype=real),
        poly: eom.SinCosPoly,
    ):
        i = wp.tid()
        d = eom.load_design(params, i)
        q = eom.state()
        v = eom.state()
        for j in range(wp.static(dofs)):
            q[j] = state[i, j]
            v[j] = state[i, wp.static(dofs) + j]
        acc, W_t, W_b, sines = eom.accelerations(q, v, drive[i], d, poly)
        for j in range(wp.static(dofs)):
            out[i, j] = acc[j]
        out[i, wp.static(dofs)] = W_t
        out[i, wp.static(dofs + 1)] = W_b

    return probe
