"""A row of the integrator's recorded history (``history`` [n, n_records,
model.n_history], float64; written only by a kernel built with ``record``, every
``stride`` steps: tests and ``pistonnes run``). Its columns are the model's
(layout.Model.history_columns, model.H)."""

import warp as wp

from pistonnes.kernels.cache import built_once
from pistonnes.model.layout import Model

f64 = wp.float64


@built_once
def build(real, model: Model):
    """write_history for ``model``'s states in floating-point type ``real``."""
    Vec = wp.types.vector(model.dofs, real)  # q, q_dot or q_dd: (e_t, e_b, then the absorbers')
    dofs = model.dofs
    STATE_COLUMNS = tuple(model.history_columns(j) for j in range(dofs))  # (q, v, acc) of each coordinate
    column = model.H  # the history row's column of each quantity

    @wp.func
    def write_history(
        history: wp.array3d(dtype=f64),
        i: int,
        rec: int,
        q: Vec,
        v: Vec,
        acc: Vec,
        W_t: real,
        W_b: real,
        iterations: int,
    ):
        """Row ``rec`` of design i: the state q [m, m, then rad], v [m/s, m/s, then
        rad/s], acc [m/s^2, m/s^2, then rad/s^2], each skirt end's load W_t, W_b [N] in
        the column of the wall it presses (thrust where e > 0, anti-thrust otherwise)
        and the corrector's ``iterations`` of the step."""
        for j in range(wp.static(dofs)):
            history[i, rec, wp.static(STATE_COLUMNS[j][0])] = f64(q[j])
            history[i, rec, wp.static(STATE_COLUMNS[j][1])] = f64(v[j])
            history[i, rec, wp.static(STATE_COLUMNS[j][2])] = f64(acc[j])
        zero = f64(0.0)
        history[i, rec, wp.static(column["W_tT"])] = wp.where(q[0] > real(0.0), f64(W_t), zero)
        history[i, rec, wp.static(column["W_tA"])] = wp.where(q[0] > real(0.0), zero, f64(W_t))
        history[i, rec, wp.static(column["W_bT"])] = wp.where(q[1] > real(0.0), f64(W_b), zero)
        history[i, rec, wp.static(column["W_bA"])] = wp.where(q[1] > real(0.0), zero, f64(W_b))
        history[i, rec, wp.static(column["iterations"])] = f64(iterations)

    return write_history
