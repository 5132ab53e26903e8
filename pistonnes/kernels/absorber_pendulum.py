"""Pendulums on the piston pin (MODEL.md §4; docs/model.md, "n pendulums"), as Warp
functions built for a model of n of them (layout.Model; the loops over the pendulums
are unrolled at build time, so one pendulum costs what the seed's 3-DOF model cost).

Pendulum j (1 .. n), of mass m_j = mu_j (m_pis + m_pin) at the end of a massless link
of length L_j from the pin, at angle gamma_j (the same sense as the piston's tilt
beta), is held to the piston by the moment M_j = k_t,j (gamma_j - beta)^3 + k_l,j
(gamma_j - beta) + c_t,j (gamma_j_dot - beta_dot). Its row of the equations of motion
and its terms in rows 1-2 are MODEL.md's for one pendulum, one per pendulum:

    row 1 (lateral):  ... - sum_j m_j L_j cs_j gamma_j_dd = ... + sum_j m_j L_j gamma_j_dot^2 (c_j tan_phi - s_j)
    row 2 (moments):  ... = ... + sum_j M_j
    row 2 + j:        -m_j L_j c_j e_pin_dd + m_j L_j^2 gamma_j_dd = f_j = -m_j L_j (ydd + g) s_j - M_j

with s_j, c_j = sin, cos gamma_j, cs_j = c_j + s_j tan_phi, e_pin_dd = (1 - a/L) e_t_dd
+ (a/L) e_b_dd. The pendulums couple to one another only through the pin: the mass
matrix is an arrowhead (the piston's 2x2 block, one row and column per pendulum), and
its pendulum rows are eliminated in closed form (``eliminate``). With u = (u1, u2) the
pin's row of the piston block's inverse K, P0 = u1 f1 + u2 f2, g_j = f_j / (m_j L_j),
w_j = m_j u1 cs_j and D = 1 - sum_j w_j c_j:

    gamma_j_dd = (g_j + c_j P0 + sum_{k != j} w_k (c_j g_k - c_k g_j)) / (L_j D)
    (e_t_dd, e_b_dd) = K (f1 + sum_j m_j L_j cs_j gamma_j_dd, f2)

For n = 1 the sum over k is empty and this is the seed model's elimination, operation
for operation. What the module offers eom.py and metrics.py is kernels/plugins.py's
AbsorberKernel: structs(real, slots) and build(real, model), below; its registry entry
is pistonnes.model.absorbers.PENDULUM.
"""

import dataclasses

import warp as wp

from pistonnes.kernels.cache import built_once
from pistonnes.kernels.plugins import AbsorberFunctions, AbsorberStructs
from pistonnes.kernels.trig import build as build_trig

f32 = wp.float32


@built_once
def structs(real, slots: int) -> AbsorberStructs:
    """The structs of ``slots`` pendulum places (shared by the models with that many
    places, the 2-DOF baseline's unused one included)."""
    vec = wp.types.vector(slots, real)
    vec32 = wp.types.vector(slots, f32)

    @wp.struct
    class Constants:
        """Per-design constants, one component per pendulum, SI."""

        mL: vec  # m_j L_j [kg m]
        inv_mL: vec  # 1 / (m_j L_j) [1/(kg m)]
        L_t: vec  # pendulum length [m]
        mu1: vec  # m_j u1 [-]
        k_t: vec  # [N m/rad^3]
        k_l: vec  # [N m/rad]
        c_t: vec  # [N m s/rad]

    @wp.struct
    class Rows:
        """What ``forces`` leaves for ``eliminate``: each pendulum's sin and cos of its
        angle [-] and its spring and damper moment M_j [N m]."""

        s: vec
        c: vec
        M: vec

    @wp.struct
    class Peaks:
        """A cycle's pendulum metrics: max |gamma_j|, max |gamma_j - beta| [rad]
        (float32, a selection rounded once) and the largest distance of any pendulum
        mass from the cylinder axis [m]."""

        gamma_peak: vec32
        rel_angle_peak: vec32
        excursion: f32

    return AbsorberStructs(vec=vec, vec32=vec32, Constants=Constants, Rows=Rows, Peaks=Peaks)


@built_once
def build(real, model) -> AbsorberFunctions:
    """The pendulums' functions for ``model`` (layout.Model: n = model.absorbers
    pendulums in model.slots places) in floating-point type ``real``."""
    n = model.absorbers
    pendulum_structs = structs(real, model.slots)
    trig = build_trig(real)
    vec, Constants, Rows, Peaks = (
        pendulum_structs.vec,
        pendulum_structs.Constants,
        pendulum_structs.Rows,
        pendulum_structs.Peaks,
    )
    state = wp.types.vector(model.dofs, real)  # q = (e_t, e_b, gamma_1 .. gamma_slots)
    zero = real(0.0)
    one = real(1.0)
    columns = [model.absorber_params(j + 1) for j in range(model.slots)]
    MASS_RATIO = tuple(c["mass_ratio"] for c in columns)
    LENGTH = tuple(c["L_t"] for c in columns)
    K_T = tuple(c["k_t"] for c in columns)
    K_L = tuple(c["k_l"] for c in columns)
    C_T = tuple(c["c_t"] for c in columns)
    GAMMA_PEAK = tuple(model.series_column(model.column("gamma_peak", j + 1)) for j in range(model.slots))
    REL_PEAK = tuple(model.series_column(model.column("rel_angle_peak", j + 1)) for j in range(model.slots))
    EXCURSION = model.series_column("excursion")

    @wp.func
    def masses(params: wp.array2d(dtype=real), i: int, m_eq: real) -> vec:
        """m_j = mu_j m_eq [kg] of design i, m_eq = m_pis + m_pin; zero in unused places."""
        m = vec()
        for j in range(wp.static(n)):
            m[j] = params[i, wp.static(MASS_RATIO[j])] * m_eq
        return m

    @wp.func
    def total_mass(m: vec) -> real:
        """sum_j m_j [kg] (zero without pendulums)."""
        total = zero
        if wp.static(n > 0):
            total = m[0]
            for j in range(wp.static(n - 1)):
                total = total + m[j + 1]
        return total

    @wp.func
    def constants(params: wp.array2d(dtype=real), i: int, m: vec, u1: real) -> Constants:
        """Design i's constants, from the masses m [kg] and u1 [1/kg], the pin's
        coefficient of f1 in the inverse of the piston block."""
        c = Constants()
        L_t = vec()
        mL = vec()
        inv_mL = vec()
        mu1 = vec()
        k_t = vec()
        k_l = vec()
        c_t = vec()
        for j in range(wp.static(n)):
            L_t[j] = params[i, wp.static(LENGTH[j])]
            mL[j] = m[j] * L_t[j]
            inv_mL[j] = one / mL[j]
            mu1[j] = m[j] * u1
            k_t[j] = params[i, wp.static(K_T[j])]
            k_l[j] = params[i, wp.static(K_L[j])]
            c_t[j] = params[i, wp.static(C_T[j])]
        c.mL = mL
        c.inv_mL = inv_mL
        c.L_t = L_t
        c.mu1 = mu1
        c.k_t = k_t
        c.k_l = k_l
        c.c_t = c_t
        return c

    @wp.func
    def forces(q: state, v: state, tan_phi: real, f1: real, f2: real, inv_L: real, c: Constants, p: trig.SinCosPoly):
        """The pendulums' terms added to the right sides of rows 1 (f1 [N]) and 2 (f2
        [N m]) at state q, v (q[2 + j] = gamma_j [rad]); returns (f1, f2, Rows)."""
        s = vec()
        co = vec()
        M = vec()
        for j in range(wp.static(n)):
            gamma = q[2 + j]
            sg, cg = trig.sincos(gamma, p)
            rel = gamma - (q[0] - q[1]) * inv_L
            rel_d = v[2 + j] - (v[0] - v[1]) * inv_L
            # MODEL.md §4: M_t = k_t (gamma - beta)^3 + k_l (gamma - beta) + c_t (gamma_d - beta_d)
            M[j] = (c.k_t[j] * rel * rel + c.k_l[j]) * rel + c.c_t[j] * rel_d
            s[j] = sg
            co[j] = cg
        for j in range(wp.static(n)):
            f1 = f1 + c.mL[j] * v[2 + j] * v[2 + j] * (co[j] * tan_phi - s[j])
        for j in range(wp.static(n)):
            f2 = f2 + M[j]
        r = Rows()
        r.s = s
        r.c = co
        r.M = M
        return f1, f2, r

    @wp.func
    def eliminate(f1: real, f2: real, A: real, tan_phi: real, u1: real, u2: real, r: Rows, c: Constants):
        """The pendulum rows eliminated (module docstring): returns (f1 - sum_j m1j
        gamma_j_dd [N], the pendulums' gamma_j_dd [rad/s^2]). A = ydd + g [m/s^2]; f1,
        f2 the right sides of rows 1 and 2 with every term."""
        acc = vec()
        if wp.static(n > 0):
            cs = vec()
            g = vec()
            for j in range(wp.static(n)):
                f3 = -c.mL[j] * A * r.s[j] - r.M[j]
                cs[j] = r.c[j] + r.s[j] * tan_phi
                g[j] = f3 * c.inv_mL[j]
            pin = u1 * f1 + u2 * f2
            D = one
            for j in range(wp.static(n)):
                D = D - c.mu1[j] * r.c[j] * cs[j]
            for j in range(wp.static(n)):
                num = g[j] + r.c[j] * pin
                for k in range(wp.static(n)):
                    if wp.static(k != j):
                        num = num + c.mu1[k] * cs[k] * (r.c[j] * g[k] - g[j] * r.c[k])
                acc[j] = num / (c.L_t[j] * D)
            for j in range(wp.static(n)):
                f1 = f1 + c.mL[j] * cs[j] * acc[j]  # f1 - m1j gamma_j_dd, m1j = -m_j L_j cs_j
        return f1, acc

    @wp.func
    def new_peaks() -> Peaks:
        pk = Peaks()
        pk.gamma_peak = pendulum_structs.vec32()
        pk.rel_angle_peak = pendulum_structs.vec32()
        pk.excursion = f32(0.0)
        return pk

    @wp.func
    def record(
        pk: Peaks,
        e_t: real,
        e_b: real,
        q: state,
        sines: vec,
        inv_L: real,
        a: real,
        C_p: real,
        c: Constants,
    ) -> Peaks:
        """The state at one step folded into the cycle's pendulum metrics: skirt ends
        e_t, e_b [m], angles q[2 + j] and their sines; inv_L [1/m], a, C_p [m]."""
        out = pk
        if wp.static(n > 0):
            beta = (e_t - e_b) * inv_L
            e_pin = e_t + a * inv_L * (e_b - e_t)
            gp = out.gamma_peak
            rp = out.rel_angle_peak
            excursion = out.excursion
            for j in range(wp.static(n)):
                gamma = q[2 + j]
                gp[j] = wp.max(gp[j], f32(wp.abs(gamma)))
                rp[j] = wp.max(rp[j], f32(wp.abs(gamma - beta)))
                excursion = wp.max(excursion, f32(wp.abs(e_pin + C_p - c.L_t[j] * sines[j])))
            out.gamma_peak = gp
            out.rel_angle_peak = rp
            out.excursion = excursion
        return out

    @wp.func
    def write(series: wp.array3d(dtype=f32), i: int, k: int, pk: Peaks):
        """A cycle's pendulum metrics into series[i, k] at the model's columns."""
        for j in range(wp.static(model.slots)):
            series[i, k, wp.static(GAMMA_PEAK[j])] = pk.gamma_peak[j]
            series[i, k, wp.static(REL_PEAK[j])] = pk.rel_angle_peak[j]
        series[i, k, wp.static(EXCURSION)] = pk.excursion

    return AbsorberFunctions(
        **{f.name: getattr(pendulum_structs, f.name) for f in dataclasses.fields(AbsorberStructs)},
        masses=masses,
        total_mass=total_mass,
        constants=constants,
        forces=forces,
        eliminate=eliminate,
        new_peaks=new_peaks,
        record=record,
        write=write,
    )
