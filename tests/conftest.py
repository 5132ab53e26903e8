"""Session-wide settings and checks.

- Tests marked ``cuda`` (pyproject's marker) run where a CUDA device is present and are
  skipped elsewhere, so that ``pytest -m cuda`` on a GPU machine runs every CUDA test and
  CI (no GPU) skips them.
- Tests marked ``statistical`` check a statistic of chaotic trajectories (a calibration,
  a mean within its standard error) with bounds built for a false-alarm probability of at
  most 1e-3, on any realisation. They draw their starts, or their random numbers, from
  ``START_SEED`` (the environment's ``PISTONNES_TEST_START_SEED``, default 1; one start a
  trajectory with tests/helpers.drawn_starts, the replicates' with helpers.replicated), and
  ``.ci/run`` runs them again under two other seeds: a test that passes only on one
  realisation fails there.
- No process may outlive the test suite: at the end of the session, no process started
  during it may still run as a child of this pytest process or in its process group
  (where a killed command's orphans stay). A test that starts a process in its own
  session checks and stops it by its pid itself (tests/test_processes.py).
"""

import os
import sys

import pytest

from tests import processes

START_SEED = int(os.environ.get("PISTONNES_TEST_START_SEED", "1"))  # [solver] start_seed of the statistical tests


@pytest.fixture(scope="session")
def start_seed() -> int:
    """The statistical tests' start seed (PISTONNES_TEST_START_SEED, default 1)."""
    return START_SEED


def pytest_collection_modifyitems(config, items):
    cuda_tests = [item for item in items if "cuda" in item.keywords]
    if not cuda_tests:
        return
    from pistonnes.solver.devices import cuda_count

    if cuda_count() == 0:
        skip = pytest.mark.skip(reason="no CUDA device on this machine")
        for item in cuda_tests:
            item.add_marker(skip)


@pytest.fixture(scope="session", autouse=True)
def no_process_outlives_the_suite():
    if not sys.platform.startswith("linux"):  # /proc is how the check sees processes
        yield
        return
    before = processes.ours()
    yield
    left = processes.left_behind(before)
    if left:
        names = "; ".join(f"pid {p.pid} ({p.cmdline[:120]})" for p in left)
        pytest.fail(f"{len(left)} process(es) started by the test suite are still running: {names}", pytrace=False)
