"""Session-wide settings and checks.

- Tests marked ``cuda`` (pyproject's marker) run where a CUDA device is present and are
  skipped elsewhere, so that ``pytest -m cuda`` on a GPU machine runs every CUDA test and
  CI (no GPU) skips them.
- No process may outlive the test suite: at the end of the session, no process started
  during it may still run as a child of this pytest process or in its process group
  (where a killed command's orphans stay). A test that starts a process in its own
  session checks and stops it by its pid itself (tests/test_processes.py).
"""

import sys

import pytest

from tests import processes


def pytest_collection_modifyitems(config, items):
    cuda_tests = [item for item in items if "cuda" in item.keywords]
    if not cuda_tests:
        return
    from pistonnes.sweep.devices import cuda_count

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
