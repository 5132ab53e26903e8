"""The benchmark peers (benchmarks/peers) integrate the same algorithm as pistonnes.

Over a short horizon (1200 steps, 6 ms) the response has not yet amplified rounding
differences, so the peers' own arithmetic (Cramer's rule) stays within 1e-6 clearances
of pistonnes (about 1e-11 here). benchmarks/peers/check.py explains why longer horizons
are compared with the rounding floor instead.

Every peer named here is installed by the README's test command (numba and JAX on the
CPU, the [test] extra): a missing one fails, it is not skipped.
"""

import importlib

import numpy as np
import pytest

from benchmarks.peers.check import BOUND, check_peer
from benchmarks.peers.common import METRIC_NAMES, PREDICTOR_WEIGHTS, inputs, peer, time_peer
from pistonnes.config import Solver
from pistonnes.kernels.corrector import predictor_weights
from pistonnes.kernels.series import COUNT_METRICS

N_DESIGNS, N_STEPS = 4, 1200
COUNTS = [j for j, name in enumerate(METRIC_NAMES) if name in COUNT_METRICS]  # the metrics table's counts
PEERS = ["numpy", "numba", "jax"]


def _peer(name):
    """The peer's name, once its library imports (an ImportError fails the test)."""
    importlib.import_module(name)
    return name


def test_peers_start_the_corrector_as_pistonnes_does():
    """The peers' predictor is pistonnes' default, so that a benchmark compares
    the same algorithm, with the same corrector iterations a step."""
    assert PREDICTOR_WEIGHTS == predictor_weights(Solver().predictor)


@pytest.mark.parametrize("name", PEERS)
def test_peer_follows_pistonnes(name):
    dev, r = check_peer(_peer(name), N_DESIGNS, N_STEPS, details=True)
    assert r["finite"]
    assert dev < BOUND, f"{name} deviates by {dev:.3g} clearances"
    assert r["peak_e_over_c"] > 1.0, "the skirt really hit the walls"
    assert max(r["metrics_rel"].values()) < 1e-6, r["metrics_rel"]


@pytest.mark.parametrize("name", PEERS)
def test_time_peer(name):
    kw = inputs(8, 50)
    t = time_peer(_peer(name), **kw, repeats=1)
    assert set(t) == {"compile_s", "run_s", "system_steps_per_s", "iterations_per_step"}
    assert t["run_s"] > 0 and 1.0 <= t["iterations_per_step"] <= kw["max_iter"]


def test_peers_agree_on_metrics():
    """Counts equal, continuous metrics within 1e-9 between the peers themselves."""
    kw = inputs(6, 800, tol=1e-8)
    out = {name: peer(_peer(name)).run(**kw) for name in PEERS}
    ref = out["numpy"]["metrics"]
    for o in out.values():
        np.testing.assert_array_equal(o["metrics"][:, COUNTS], ref[:, COUNTS])
        np.testing.assert_allclose(o["metrics"], ref, rtol=1e-9, atol=0)
        np.testing.assert_allclose(o["q"], out["numpy"]["q"], rtol=1e-9, atol=1e-15)
