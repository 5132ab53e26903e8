"""What the integrator kernel holds of one design (kernels/integrator.py): the Lane, its
state on the way through one launch (in registers), and the Carry, what crosses from one
launch to the next (in memory, one per design).

A lane is RUNNING while its launch has steps left, DONE once it reached the launch's last
step (the last state is the next launch's first: it goes on in the carry) and DIVERGED
once a state is non-finite or beyond DIVERGENCE_FACTOR clearances (kernels/step_acceptance.py).
"""

import warp as wp

from pistonnes.kernels.cache import built_once
from pistonnes.kernels.corrector import MAX_PREDICTOR, history_type
from pistonnes.kernels.metrics import structs as metrics_structs
from pistonnes.model.layout import Model

RUNNING, DONE, DIVERGED = 0, 1, 2  # Lane.state


def carry_struct(real, model: Model):
    """What a design of ``model`` (layout.Model; 2-DOF and one-pendulum designs carry
    the same) carries from one launch to the next:
    the state at the launch's first step (q [m, m, then the absorbers' rad], q_dot, q_dd),
    the previous steps' q_dd for the predictor (rows a_(n-1), a_(n-2), ...: as many as the
    predictor's order uses, up to MAX_PREDICTOR), the walls its skirt ends touch
    (metrics.Walls), and, when a cycle is integrated in several slices (Tuning.slices),
    the cycle's metrics so far (metrics.Cycle)."""
    return _carry_struct(real, model.shape)


@built_once
def _carry_struct(real, shape: Model):
    Vec = wp.types.vector(shape.dofs, real)
    cycle_structs = metrics_structs(real, shape)

    @wp.struct
    class Carry:
        q: Vec
        v: Vec
        acc: Vec
        history: history_type(real, MAX_PREDICTOR, shape.dofs)
        walls: cycle_structs.Walls
        cycle: cycle_structs.Cycle

    return Carry


@built_once
def lane_struct(real, shape: Model, order: int):
    """The Lane of the models sharing ``shape`` (layout.Model.shape) in floating-point type
    ``real``, for a predictor of ``order`` (the previous accelerations it keeps)."""
    Vec = wp.types.vector(shape.dofs, real)  # q, q_dot or q_dd: (e_t, e_b, then the absorbers')
    cycle_structs = metrics_structs(real, shape)

    @wp.struct
    class Lane:
        """One design on its way through a cycle: its state, the corrector's iterate and
        counters, and the cycle's metrics so far."""

        q: Vec  # at the last accepted step n [m, m, then rad]
        v: Vec  # [m/s, m/s, then rad/s]
        acc: Vec  # [m/s^2, m/s^2, then rad/s^2]
        previous: history_type(real, order, shape.dofs)  # the accelerations at steps n - 1, ..., n - order
        guess: Vec  # the corrector's iterate for step n + 1
        n: int
        n_end: int
        iterations: int  # force evaluations of step n + 1 so far
        evals: int
        maxiter_steps: int
        bracketed: int
        state: int  # RUNNING, DONE or DIVERGED
        walls: cycle_structs.Walls
        cycle: cycle_structs.Cycle

    return Lane
