"""Warp's "could not find the NVIDIA CUDA driver" warning is held back where no CUDA
device was asked for (a CPU run on a machine without one), and nothing else Warp prints
is; asked for CUDA, the warning shows."""

import ctypes
import os
import subprocess
import sys
from pathlib import Path

import pytest

from pistonnes.solver.devices import DRIVER_WARNING, init_warp

ROOT = Path(__file__).resolve().parents[1]
WARNING_LINE = DRIVER_WARNING + ". GPU execution will not be available.\n"


def fake_init():
    """What Warp's C library does at init on a machine without a driver, and another line."""
    os.write(2, WARNING_LINE.encode())
    os.write(2, b"Warp CUDA error: something else\n")


def test_the_driver_warning_alone_is_held_back_for_a_cpu_or_auto_run(capfd):
    for requested in ("cpu", "auto"):
        init_warp(requested, init=fake_init)
        assert capfd.readouterr().err == "Warp CUDA error: something else\n", requested
    init_warp("cuda", init=fake_init)
    assert capfd.readouterr().err == WARNING_LINE + "Warp CUDA error: something else\n"


def no_cuda_driver() -> bool:
    for name in ("libcuda.so", "libcuda.so.1"):
        try:
            ctypes.CDLL(name)
            return False
        except OSError:
            pass
    return True


@pytest.mark.skipif(not no_cuda_driver(), reason="this machine has a CUDA driver: Warp does not warn")
def test_a_cpu_sweep_on_a_machine_without_a_driver_prints_no_warning_unless_cuda_is_asked_for(tmp_path):
    def pistonnes(*args):
        return subprocess.run(
            [sys.executable, "-m", "pistonnes", *args], capture_output=True, text=True, timeout=600, cwd=tmp_path
        )

    config = str(ROOT / "configs" / "smoke.toml")
    for device in ("cpu", "auto"):
        proc = pistonnes("sweep", config, "--out", f"out-{device}", "--device", device, "--quiet", "--no-plots")
        assert proc.returncode == 0 and proc.stderr == "", (device, proc.stderr)
    # worker processes initialise Warp too
    proc = pistonnes(
        "sweep", config, "--out", "out-processes", "--device", "cpu", "--executor", "processes", "--workers", "2",
        "--no-plots",
    )  # fmt: skip
    assert proc.returncode == 0 and DRIVER_WARNING not in proc.stderr, proc.stderr
    asked = pistonnes("run", "--device", "cuda", "--out", "out-run")
    assert asked.returncode == 2 and DRIVER_WARNING in asked.stderr
    assert asked.stderr.splitlines()[-1].startswith("pistonnes: error: device = 'cuda': no CUDA device")
