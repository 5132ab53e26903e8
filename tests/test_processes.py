"""No process outlives the command that started it: the map-drawing workers of
`pistonnes plot` and `pistonnes sweep` end with their parent whether it is interrupted
(SIGINT), terminated (SIGTERM) or killed (SIGKILL), checked by process id; and the
suite's own leak check (tests/conftest.py) sees a process left running."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from pistonnes.plots.sweep import draw_from_folder
from pistonnes.solver.host import available_cores
from tests import processes
from tests.test_plots_sweep import config, designs, write_dataset

ROOT = Path(__file__).resolve().parents[1]
SPAWNED = "multiprocessing.spawn"  # in the command line of a spawned worker
# `python -m pistonnes ARGS` as a terminal starts it: Ctrl-C's default disposition, even
# where this suite runs as a background job of a non-interactive shell (which starts it
# with SIGINT ignored, a disposition its children inherit)
AS_FROM_A_SHELL = (
    "import runpy, signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
    "signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT}); "
    "sys.argv[0] = 'pistonnes'; runpy.run_module('pistonnes', run_name='__main__', alter_sys=True)"
)
WAIT_S = 120.0  # for a command to reach its drawing phase (imports, a sweep) on a busy machine
GONE_S = 10.0  # for the workers to end once their parent has

pytestmark = [
    pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads processes from /proc"),
    pytest.mark.skipif(available_cores() < 2, reason="with one core the maps are drawn in-process: no worker"),
]


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    """A synthetic sweep folder of twelve speeds: fourteen figures, drawn by a pool for
    several seconds, so that a signal sent as its workers appear finds it drawing."""
    folder = tmp_path_factory.mktemp("dataset")
    write_dataset(folder, designs(speeds=[3000.0 + 100.0 * k for k in range(12)]), config())
    return folder


def start(args: list[str]) -> subprocess.Popen:
    """A pistonnes command in a session of its own, so that a signal reaches it alone."""
    return subprocess.Popen(
        [sys.executable, "-c", AS_FROM_A_SHELL, *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )


def workers_of(proc: subprocess.Popen, n: int) -> list[processes.Proc]:
    """Wait until ``proc`` has ``n`` spawned workers; return every process below it."""
    deadline = time.monotonic() + WAIT_S
    while time.monotonic() < deadline and proc.poll() is None:
        below = processes.descendants(proc.pid)
        if sum(SPAWNED in p.cmdline for p in below) >= n:
            return below
        time.sleep(0.02)
    raise AssertionError(f"no {n} drawing workers appeared (rc {proc.poll()}): {proc.stderr.read()[-2000:]}")


def stop_all(procs) -> None:
    """Kill, by pid, whatever of ``procs`` is still running (so no failure leaks them)."""
    for p in procs:
        if processes.alive(p):
            os.kill(p.pid, signal.SIGKILL)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL, signal.SIGINT], ids=["SIGTERM", "SIGKILL", "SIGINT"])
def test_map_workers_end_with_pistonnes_plot_however_it_ends(dataset, sig):
    proc = start(["plot", str(dataset)])
    below = []
    try:
        below = workers_of(proc, 2)
        os.kill(proc.pid, sig)
        out, err = proc.communicate(timeout=60)
        expected = {signal.SIGTERM: -signal.SIGTERM, signal.SIGKILL: -signal.SIGKILL, signal.SIGINT: 130}[sig]
        assert proc.returncode == expected, f"rc {proc.returncode}; stdout {out[-500:]!r}; stderr {err[-1500:]!r}"
        left = processes.wait_gone(below, GONE_S)
        assert left == [], f"still running after the parent ended: {left}"
    finally:
        proc.kill()
        proc.wait()
        stop_all(below)


def test_map_workers_end_when_a_sweep_is_killed_while_drawing(tmp_path):
    """The case of the issue: SIGKILL of `pistonnes sweep` while its workers draw."""
    cfg = tmp_path / "four_speeds.toml"
    cfg.write_text(
        (ROOT / "configs" / "smoke.toml")
        .read_text()
        .replace("speed_rpm = [3000.0, 4000.0]", "speed_rpm = [3000.0, 3300.0, 3600.0, 4000.0]")
    )
    proc = start(["sweep", str(cfg), "--out", str(tmp_path / "out"), "--device", "cpu"])
    below = []
    try:
        deadline = time.monotonic() + WAIT_S  # drawing: the workers (started ahead) and the dataset complete
        while not (tmp_path / "out" / "designs").is_dir() and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.02)
        below = workers_of(proc, 2)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=60)
        left = processes.wait_gone(below, GONE_S)
        assert left == [], f"still running after the sweep was killed: {left}"
    finally:
        proc.kill()
        proc.wait()
        stop_all(below)


@pytest.mark.parametrize("sig, status", [(signal.SIGINT, 130), (signal.SIGTERM, 143)], ids=["SIGINT", "SIGTERM"])
def test_drawing_workers_started_ahead_end_with_a_sweep_stopped_before_its_maps(tmp_path, sig, status):
    """Where the kernels leave a core free, the drawing workers start as the integration
    begins (plots.drawing_pool), so that they are ready when the dataset is complete; a sweep stopped while its kernels run
    ends them with itself, with its usual exit status and no traceback."""
    cfg = tmp_path / "slow.toml"
    cfg.write_text(
        (ROOT / "configs" / "smoke.toml")
        .read_text()
        .replace("eval_cycles = 2", "eval_cycles = 40")
        .replace("speed_rpm = [3000.0, 4000.0]", "speed_rpm = [3000.0, 3300.0, 3600.0, 4000.0]")
    )
    # one CPU worker leaves a core free: the drawing workers start ahead, as on a GPU
    proc = start(["sweep", str(cfg), "--out", str(tmp_path / "out"), "--device", "cpu", "--workers", "1"])
    below = []
    try:
        below = workers_of(proc, 2)
        assert not (tmp_path / "out" / "designs").exists(), "the workers appeared only once the dataset was complete"
        os.kill(proc.pid, sig)
        out, err = proc.communicate(timeout=120)
        assert proc.returncode == status, f"rc {proc.returncode}; stderr {err[-1500:]!r}"
        assert "Traceback" not in err and "continue with: pistonnes sweep" in err
        left = processes.wait_gone(below, GONE_S)
        assert left == [], f"still running after the sweep stopped: {left}"
    finally:
        proc.kill()
        proc.wait()
        stop_all(below)


def test_cpu_worker_processes_end_when_a_sweep_is_killed(tmp_path):
    """`--executor processes` integrates in spawned workers: they end with a killed sweep too."""
    cfg = tmp_path / "slow.toml"
    cfg.write_text((ROOT / "configs" / "smoke.toml").read_text().replace("eval_cycles = 2", "eval_cycles = 40"))
    proc = start(
        [
            "sweep",
            str(cfg),
            "--out",
            str(tmp_path / "out"),
            "--device",
            "cpu",
            "--executor",
            "processes",
            "--workers",
            "2",
        ]
    )
    below = []
    try:
        below = workers_of(proc, 2)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=60)
        left = processes.wait_gone(below, GONE_S)
        assert left == [], f"still running after the sweep was killed: {left}"
    finally:
        proc.kill()
        proc.wait()
        stop_all(below)


def test_figures_drawn_by_worker_processes_are_those_drawn_in_process(dataset, tmp_path):
    """The command line draws a sweep's figures in one process per core: the same files,
    byte for byte, as drawing them one after another here."""
    copy = tmp_path / "copy"
    copy.mkdir()
    (copy / "designs").symlink_to(dataset / "designs")
    proc = start(["plot", str(copy)])
    out, err = proc.communicate(timeout=600)
    assert proc.returncode == 0, err
    here = draw_from_folder(dataset, workers=1).paths
    assert len(here) == 14 and f"{len(here)} figure(s)" in out
    for path in here:
        assert (copy / "plots" / path.name).read_bytes() == path.read_bytes(), path.name


def test_the_suites_leak_check_sees_a_process_left_running():
    before = processes.ours()
    child = subprocess.Popen(["sleep", "60"])
    try:
        left = processes.left_behind(before, timeout_s=0.5)
        assert [p.pid for p in left] == [child.pid]
    finally:
        child.kill()
        child.wait()
    assert processes.left_behind(before, timeout_s=5.0) == []
