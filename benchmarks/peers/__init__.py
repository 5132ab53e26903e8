"""Benchmark peers: what a user would otherwise write.

Faithful, idiomatic implementations of MODEL.md §4-5 (3-DOF piston with its pendulum
absorber, Hertz contacts, Newmark average acceleration with pistonnes' fixed-point
corrector) and of pistonnes' per-step metric work, in NumPy (:mod:`.numpy_peer`),
Numba (:mod:`.numba_peer`) and JAX (:mod:`.jax_peer`). Each integrates N designs in
lockstep over one drive table and exposes

    run(params, drive_table, dt, tol, atol, max_iter, n_steps, record=False) -> dict

with keys q, qd [N, 3] (final state), metrics [N, len(common.METRIC_NAMES)], evals (total
force evaluations, summed over designs), maxiter_steps [N], diverged [N] and, with
record=True, traj [N, n_steps + 1, 3] (e_t, e_b, gamma at every step).

:mod:`.common` prepares the shared inputs and times a peer; :mod:`.check` compares a
peer's trajectories and metrics with pistonnes'.
"""
