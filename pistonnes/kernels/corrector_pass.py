"""One pass of the integrator's time loop for one lane (kernels/lane.py): the Newmark
average acceleration candidate for step n + 1 from the corrector's iterate, one force
evaluation there, one corrector iteration (kernels/corrector.py) and, once the corrector
has converged or given up, the step's acceptance (kernels/step_acceptance.py).

    q_{n+1} = q_n + h v_n + h^2/4 (a_n + a_{n+1}),  v_{n+1} = v_n + h/2 (a_n + a_{n+1})
"""

import warp as wp

from pistonnes.kernels.cache import built_once
from pistonnes.kernels.corrector import build as build_corrector
from pistonnes.kernels.eom import build as build_eom
from pistonnes.kernels.lane import lane_struct
from pistonnes.kernels.step_acceptance import build as build_accept_step
from pistonnes.model.layout import Model

f64 = wp.float64


@built_once
def build(real, model: Model, record: bool, accept: str, order: int):
    """corrector_pass for ``model`` in floating-point type ``real``, the acceptance
    ``accept`` (Tuning.accept: "branch" or "select") and a predictor of ``order``;
    ``record``: whether its accepted steps write the history's rows."""
    eom = build_eom(real, model)
    corrector = build_corrector(real, order, model.dofs)
    accept_step = build_accept_step(real, model, record, accept, order)
    Lane = lane_struct(real, model.shape, order)
    Vec = eom.state  # q, q_dot or q_dd: (e_t, e_b, then the absorbers')
    vec3 = eom.vec3

    @wp.func(inline=True)
    def corrector_pass(
        lane: Lane,
        i: int,
        d: eom.Design,
        op: int,
        params: wp.array2d(dtype=real),
        drive: wp.array2d(dtype=vec3),
        dt: real,
        tol: real,
        atol: real,
        max_iter: int,
        bracket: wp.array2d(dtype=Vec),
        history: wp.array3d(dtype=f64),
        stride: int,
        poly: eom.SinCosPoly,
    ) -> Lane:
        """One force evaluation of the lane's next step (design i, constants d, at drive
        row op's step n + 1: (ydd + g [m/s^2], tan_phi, F_G [N]), the step dt [s]), and
        the step's acceptance when the corrector has converged (every component of the
        iterate [m/s^2, m/s^2, then rad/s^2] changed by less than tol |a| + atol) or given
        up (max_iter evaluations); bracket[i]: the corrector's bracket of a stalled step."""
        s = lane
        h = dt
        h_half = real(0.5) * h
        h2_quarter = real(0.25) * h * h
        guess = s.guess
        q1 = s.q + h * s.v + h2_quarter * (s.acc + guess)
        v1 = s.v + h_half * (s.acc + guess)
        new, W_t, W_b, sin_g = eom.accelerations(q1, v1, drive[op, s.n + 1], d, poly)
        s.iterations = s.iterations + 1
        guess, converged = corrector.correct(guess, new, s.iterations, i, bracket, tol, atol)
        s.guess = guess
        take = converged != 0 or s.iterations >= max_iter
        if wp.static(accept == "select"):
            # one straight path for the warp: the taken step is computed at every pass
            # and kept by selects where it is taken (no divergent accept branch)
            return accept_step(s, i, d, params, dt, converged, take, q1, v1, W_t, W_b, sin_g, history, stride)
        if not take:
            return s
        return accept_step(s, i, d, params, dt, converged, True, q1, v1, W_t, W_b, sin_g, history, stride)

    return corrector_pass
