"""Equations of motion of the piston with its absorbers, as Warp functions.

MODEL.md §4, for a model (layout.Model) of n absorbers on the pin: generalised
coordinates q = (e_t, e_b, q_1 .. q_n) [m, m, then the absorbers' own: pendulum angles
gamma_j, rad]; the 2-DOF piston is rows 1-2 with no absorber (its state keeps one unused
component, always zero). Everything is built per floating-point type ``real``
(wp.float64 or wp.float32) and model by :func:`build`; the contact law and the absorber
type are the modules kernels/models.py picks for the model (contact_hertz.py,
absorber_pendulum.py: their protocols are kernels/plugins.py's), chosen when the kernel
is built.

Rows 1-2 are the piston's (lateral balance of piston, pin and absorbers; moments on the
piston about the pin); the absorbers add their terms to both right sides and a row
each. The piston block [[m11, m12], [m21, m22]] depends on the design only (through the
absorbers' total mass), so its inverse K is computed once per design; the absorber
module eliminates its rows in closed form (absorber_pendulum.py gives the formulas) and
returns the corrected f1, and then (e_t_dd, e_b_dd) = K (f1, f2).
"""

from dataclasses import dataclass

import warp as wp

from pistonnes.kernels import models
from pistonnes.kernels.cache import built_once
from pistonnes.kernels.plugins import AbsorberFunctions, ContactFunctions, WarpFunction, WarpStruct, WarpType
from pistonnes.kernels.trig import build as build_trig
from pistonnes.model.layout import Model


@built_once
def design_struct(real, shape: Model):
    """The per-design constants of the models sharing ``shape`` (layout.Model.shape)."""
    law = models.contact_functions(real, shape)
    own = models.absorber_type(shape).structs(real, shape.slots)

    @wp.struct
    class Design:
        """Per-design constants of the equations of motion, SI. Constants that only the
        metrics need stay in the parameter row and are read where they are used."""

        M_r: real  # m_pis + m_pin + the absorbers' masses [kg]
        inv_L: real  # 1 / skirt length [1/m]
        a: real  # skirt top to pin [m]
        arm_b: real  # pin to skirt bottom, L - a [m]
        clearance: real  # [m]
        contact: law.Constants  # the contact law's
        k11: real  # inverse of the piston block [1/kg, 1/(kg m)]
        k12: real
        k21: real
        k22: real
        u1: real  # pin row of that inverse
        u2: real
        absorber: own.Constants  # the absorbers', one component each
        C_p: real  # pin offset [m]
        ms_g: real  # (C_g - C_p) m_pis [kg m], for M_s

    return Design


@dataclass(frozen=True)
class EquationsOfMotion:
    """The equations of motion of one model in one precision, as Warp objects: the
    model, the drive row's type ``vec3`` and the state's ``state`` (model.dofs
    components), the Design struct, the contact law's and the absorbers' functions
    (kernels/plugins.py), trig's SinCosPoly, sincos_poly and sincos, and the two
    functions below, load_design and accelerations."""

    model: Model
    vec3: WarpType
    state: WarpType
    Design: WarpStruct
    contact: ContactFunctions
    absorber: AbsorberFunctions
    SinCosPoly: WarpStruct
    sincos_poly: WarpFunction
    sincos: WarpFunction
    load_design: WarpFunction
    accelerations: WarpFunction


@built_once
def build(real, model: Model) -> EquationsOfMotion:
    """The equations of motion of ``model`` in floating-point type ``real``."""
    trig = build_trig(real)
    contact_law = models.contact_functions(real, model)
    absorbers = models.absorber_type(model).build(real, model)
    Design = design_struct(real, model.shape)
    vec3 = wp.types.vector(3, real)  # a drive row: (ydd + g [m/s^2], tan_phi, F_G [N])
    state = wp.types.vector(model.dofs, real)
    column = model.P  # the design row's column of each parameter
    one = real(1.0)

    @wp.func
    def load_design(params: wp.array2d(dtype=real), i: int) -> Design:
        """Constants of design i (its row of params, model.params)."""
        d = Design()
        m_pis = params[i, wp.static(column["m_pis"])]
        m_pin = params[i, wp.static(column["m_pin"])]
        I_pis = params[i, wp.static(column["I_pis"])]
        a = params[i, wp.static(column["a"])]
        b = params[i, wp.static(column["b"])]
        L = params[i, wp.static(column["L"])]
        masses = absorbers.masses(params, i, m_pis + m_pin)
        m_t = absorbers.total_mass(masses)
        d.M_r = m_pis + m_pin + m_t
        d.inv_L = one / L
        d.a = a
        d.arm_b = L - a
        d.clearance = params[i, wp.static(column["clearance"])]
        d.contact = contact_law.constants(params, i, m_pis + m_pin)
        # MODEL.md §4 rows 1-2, the piston block
        m11 = m_pis * (one - b / L) + (m_pin + m_t) * (one - a / L)
        m12 = m_pis * b / L + (m_pin + m_t) * a / L
        m21 = I_pis / L + m_pis * (a - b) * (one - b / L)
        m22 = -I_pis / L + m_pis * (a - b) * b / L
        det = m11 * m22 - m12 * m21
        d.k11 = m22 / det
        d.k12 = -m12 / det
        d.k21 = -m21 / det
        d.k22 = m11 / det
        d.u1 = (one - a / L) * d.k11 + (a / L) * d.k21
        d.u2 = (one - a / L) * d.k12 + (a / L) * d.k22
        d.absorber = absorbers.constants(params, i, masses, d.u1)
        d.C_p = params[i, wp.static(column["C_p"])]
        d.ms_g = (params[i, wp.static(column["C_g"])] - d.C_p) * m_pis
        return d

    @wp.func
    def accelerations(q: state, v: state, drive: vec3, d: Design, p: trig.SinCosPoly):
        """q_dd [m/s^2, m/s^2, then the absorbers' (rad/s^2)] at state q, v; drive = (ydd
        + g [m/s^2], tan_phi, F_G [N]); p: trig's sincos_poly(). Returns (q_dd, W_top
        [N], W_bottom [N], the absorbers' sines for their bore check)."""
        A_y = drive[0]
        tan_phi = drive[1]
        F_G = drive[2]
        W_t, F_t, dd_t = contact_law.load(q[0], v[0], d.clearance, d.contact)
        W_b, F_b, dd_b = contact_law.load(q[1], v[1], d.clearance, d.contact)
        # MODEL.md §4: f1 = (F_G + M_r (ydd + g)) tan_phi + [absorbers] + F_t + F_b,
        # f2 = M_H + [absorbers' M_t] + M_s, M_s = -C_p F_G + (C_g - C_p) m_pis (ydd + g)
        f1 = (F_G + d.M_r * A_y) * tan_phi
        f2 = d.a * F_t - d.arm_b * F_b
        f1, f2, rows = absorbers.forces(q, v, tan_phi, f1, f2, d.inv_L, d.absorber, p)
        f1 = f1 + F_t + F_b
        f2 = f2 - d.C_p * F_G + d.ms_g * A_y
        f1, own = absorbers.eliminate(f1, f2, A_y, tan_phi, d.u1, d.u2, rows, d.absorber)
        acc = state()
        acc[0] = d.k11 * f1 + d.k12 * f2
        acc[1] = d.k21 * f1 + d.k22 * f2
        for j in range(wp.static(model.slots)):
            acc[2 + j] = own[j]
        return acc, W_t, W_b, rows.s

    return EquationsOfMotion(
        model=model,
        vec3=vec3,
        state=state,
        Design=Design,
        contact=contact_law,
        absorber=absorbers,
        SinCosPoly=trig.SinCosPoly,
        sincos_poly=trig.sincos_poly,
        sincos=trig.sincos,
        load_design=load_design,
        accelerations=accelerations,
    )
