"""The Hertz contact law at the skirt corners (MODEL.md §4), as Warp functions.

A skirt end at lateral position e [m] presses the wall it leans on once past the
clearance c: delta = |e| - c > 0 (at most one of its two corners can be), and the load
is W = max(0, k_H delta^1.5 + c_H(delta) delta_dot), c_H(delta) = 2 zeta_H
sqrt(1.5 k_H delta^(1/2) m_eq), m_eq = m_pis + m_pin. Its parameters are its registry
entry's (pistonnes.model.contacts.HERTZ: k_H [N/m^1.5], zeta_H [-]); what the module
offers is kernels/plugins.py's ContactLawKernel.
"""

import warp as wp

from pistonnes.kernels.cache import built_once
from pistonnes.kernels.plugins import ContactFunctions


@built_once
def build(real, columns: tuple) -> ContactFunctions:
    """The law in floating-point type ``real``; ``columns``: those of k_H and zeta_H in
    the design row."""
    zero = real(0.0)
    one = real(1.0)
    col_k_H, col_zeta_H = columns

    @wp.struct
    class Constants:
        k_H: real  # [N/m^1.5]
        c_H0: real  # contact damping c_H = c_H0 delta^(1/4) [N s/m^1.25]

    @wp.func
    def constants(params: wp.array2d(dtype=real), i: int, m_eq: real) -> Constants:
        """Design i's constants; m_eq [kg] the mass the contact damping is scaled with."""
        c = Constants()
        c.k_H = params[i, wp.static(col_k_H)]
        # MODEL.md §4: c_H(delta) = 2 zeta_H sqrt(1.5 k_H delta^(1/2) m_eq), m_eq = m_pis + m_pin
        c.c_H0 = real(2.0) * params[i, wp.static(col_zeta_H)] * wp.sqrt(real(1.5) * c.k_H * m_eq)
        return c

    @wp.func
    def load(e: real, e_d: real, clearance: real, c: Constants):
        """Load W >= 0 [N] on the wall that skirt end e [m] presses: W = max(0, k_H
        delta^1.5 + c_H(delta) delta_dot), delta = |e| - clearance. Also the lateral
        force on the piston [N] and the penetration rate delta_dot [m/s]."""
        delta = wp.abs(e) - clearance
        W = zero
        F = zero
        delta_d = zero
        if delta > zero:
            side = one
            if e < zero:
                side = -one
            delta_d = side * e_d
            root = wp.sqrt(delta)
            W = wp.max(c.k_H * delta * root + c.c_H0 * wp.sqrt(root) * delta_d, zero)
            F = -side * W
        return W, F, delta_d

    return ContactFunctions(Constants=Constants, constants=constants, load=load)
