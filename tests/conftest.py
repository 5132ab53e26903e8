"""Test-suite settings: tests marked ``cuda`` (pyproject's marker) run where a CUDA
device is present and are skipped elsewhere, so that ``pytest -m cuda`` on a GPU machine
runs every CUDA test and CI (no GPU) skips them."""

import pytest


def pytest_collection_modifyitems(config, items):
    cuda_tests = [item for item in items if "cuda" in item.keywords]
    if not cuda_tests:
        return
    from pistonnes.sweep.devices import cuda_count

    if cuda_count() == 0:
        skip = pytest.mark.skip(reason="no CUDA device on this machine")
        for item in cuda_tests:
            item.add_marker(skip)
