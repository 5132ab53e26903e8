"""The lock rule (kernels/lock.py) on made-up peak-angle series: what it calls NES capture."""

import numpy as np
import pytest

from pistonnes.kernels.lock import LOCK_FLOOR, LOCK_RUN, LOCK_TOLERANCE, locked_cycles


def test_an_orbit_of_one_or_two_cycles_is_locked_from_its_third_or_fourth_cycle():
    """A peak angle that repeats every cycle is locked once LOCK_RUN cycles have repeated;
    one that alternates between two values (a two-cycle orbit) once two cycles have each
    repeated the one two before."""
    one = locked_cycles(np.full(8, 0.5))
    assert one.tolist() == [False] * (LOCK_RUN - 1) + [True] * (8 - LOCK_RUN + 1)
    two = locked_cycles(np.tile([0.4, 0.6], 4))
    assert two.tolist() == [False] * LOCK_RUN + [True] * (8 - LOCK_RUN)


@pytest.mark.statistical
def test_irregular_swings_small_forced_responses_and_a_piston_alone_are_not_locked(start_seed):
    """Peaks scattering by 10 % from cycle to cycle (an unlocked pendulum) look locked by
    chance in about 0.15 % of cycles (two near-repeats in a row, at either period): over
    40,000 cycles fewer than 0.4 % (the expected 60 +- 8 cycles, bound 19 standard
    deviations away). A steady response below LOCK_FLOOR (a heavily damped pendulum), the
    2-DOF piston's zeros and a change just beyond LOCK_TOLERANCE a cycle: never."""
    rng = np.random.default_rng(start_seed)
    assert locked_cycles(0.5 * (1 + 0.1 * rng.standard_normal(40_000))).mean() < 0.004
    assert not locked_cycles(np.full(20, 0.5 * LOCK_FLOOR)).any()
    assert not locked_cycles(np.zeros(20)).any()
    drift = 0.5 * (1 + 1.5 * LOCK_TOLERANCE) ** np.arange(10)
    assert not locked_cycles(drift).any()


def test_every_pendulum_must_repeat():
    """With two pendulums a cycle is locked only where both are."""
    a = np.full(10, 0.5)
    b = 0.5 * (1 + 0.1 * np.random.default_rng(1).standard_normal(10))
    assert locked_cycles(np.column_stack([a, a])).any()
    assert not locked_cycles(np.column_stack([a, b])).any()
