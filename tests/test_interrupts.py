"""SIGINT and SIGTERM end a real `pistonnes sweep` process with one line saying how many
chunks were kept and the exact command that continues it, exit status 130 or 143; that
command completes the dataset of an uninterrupted run; a second signal stops it at once;
a signal while the maps are drawn ends the drawing workers too. Every process is started
by the test, in a session of its own, and ended by its pid."""

import json
import os
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from tests import processes

ROOT = Path(__file__).resolve().parents[1]
WAIT_S = 300.0  # for a sweep to reach the state a test waits for, on a busy machine

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads processes from /proc")


def slow_config(tmp_path: Path, cycles: int = 40) -> Path:
    cfg = tmp_path / "slow.toml"
    cfg.write_text((ROOT / "configs" / "smoke.toml").read_text().replace("eval_cycles = 2", f"eval_cycles = {cycles}"))
    return cfg


def start(args: list[str], cwd: Path) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "pistonnes", *args],
        cwd=cwd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )


def chunks_in(out: Path) -> int:
    try:
        return len(json.loads((out / "manifest.json").read_text())["chunks"])
    except (FileNotFoundError, json.JSONDecodeError, KeyError):
        return -1


def wait_for(proc: subprocess.Popen, ready, what: str) -> None:
    deadline = time.monotonic() + WAIT_S
    while time.monotonic() < deadline and proc.poll() is None:
        if ready():
            return
        time.sleep(0.02)
    raise AssertionError(
        f"{what} did not happen (rc {proc.poll()}): {proc.stderr.read()[-2000:] if proc.poll() is not None else ''}"
    )


def ended(proc: subprocess.Popen, below) -> tuple[int, str]:
    """Wait for ``proc`` (bounded); return its status and stderr; its processes must be gone."""
    _, err = proc.communicate(timeout=WAIT_S)
    left = processes.wait_gone(below, 10.0)
    assert left == [], f"still running after the sweep ended: {left}"
    return proc.returncode, err


def stop(proc: subprocess.Popen, below=()) -> None:
    """Kill, by pid, whatever is still running (so that no failure leaks a process)."""
    if proc.poll() is None:
        proc.kill()
    proc.communicate()
    for p in below:
        if processes.alive(p):
            os.kill(p.pid, signal.SIGKILL)


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory) -> Path:
    """The dataset of slow_config run to the end without a signal."""
    folder = tmp_path_factory.mktemp("uninterrupted")
    slow_config(folder)
    run = subprocess.run(
        [
            sys.executable,
            "-m",
            "pistonnes",
            "sweep",
            "slow.toml",
            "--out",
            "full",
            "--device",
            "cpu",
            "--quiet",
            "--no-plots",
        ],
        cwd=folder,
        capture_output=True,
        text=True,
        timeout=WAIT_S,
    )
    assert run.returncode == 0, run.stderr
    return folder / "full"


@pytest.mark.parametrize("sig, status", [(signal.SIGINT, 130), (signal.SIGTERM, 143)], ids=["SIGINT", "SIGTERM"])
def test_a_signal_stops_the_sweep_between_chunks_and_says_how_to_continue_it(tmp_path, uninterrupted, sig, status):
    slow_config(tmp_path)
    args = ["sweep", "slow.toml", "--out", "results/x", "--device", "cpu", "--chunk-size", "2", "--workers", "1"]
    out = tmp_path / "results" / "x"
    proc = start(args, tmp_path)
    below = []
    try:
        wait_for(proc, lambda: chunks_in(out) >= 2, "two chunks recorded")
        below = processes.descendants(proc.pid)
        os.kill(proc.pid, sig)
        rc, err = ended(proc, below)
    finally:
        stop(proc, below)
    kept = chunks_in(out)
    lines = err.splitlines()
    assert rc == status, err
    command = "pistonnes sweep slow.toml --out results/x --device cpu --chunk-size 2 --workers 1 --resume"
    assert lines[-1] == f"pistonnes: interrupted: {kept} of 18 chunks kept in results/x; continue with: {command}"
    assert not any(ln.startswith("pistonnes: ") for ln in lines[:-1]), "one line"
    assert "Traceback" not in err
    assert 2 <= kept < 18 and not (out / "designs").exists()

    # the command it names completes the dataset of an uninterrupted run
    resumed = subprocess.run(
        [sys.executable, "-m", *shlex.split(lines[-1].split("continue with: ")[1]), "--quiet", "--no-plots"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=WAIT_S,
    )
    assert resumed.returncode == 0, resumed.stderr
    a = pd.read_parquet(out / "designs").sort_values("design_id").reset_index(drop=True)
    b = pd.read_parquet(uninterrupted / "designs").sort_values("design_id").reset_index(drop=True)
    pd.testing.assert_frame_equal(a, b)


def test_a_second_signal_stops_the_sweep_at_once(tmp_path):
    """Chunks of 4 designs at 100 cycles each take seconds: a second signal right after
    the first does not wait for the chunks in flight, and the folder stays resumable."""
    slow_config(tmp_path, cycles=100)
    out = tmp_path / "out"
    proc = start(["sweep", "slow.toml", "--out", "out", "--device", "cpu", "--chunk-size", "4"], tmp_path)
    below = []
    try:
        wait_for(proc, lambda: chunks_in(out) >= 1, "a chunk recorded")
        below = processes.descendants(proc.pid)
        os.kill(proc.pid, signal.SIGTERM)
        time.sleep(0.05)
        os.kill(proc.pid, signal.SIGINT)
        rc, err = ended(proc, below)
    finally:
        stop(proc, below)
    kept = chunks_in(out)
    assert rc == 130, err
    assert err.splitlines()[-1] == (
        f"pistonnes: interrupted again, stopped at once: {kept} of 9 chunks kept in out; continue with: "
        "pistonnes sweep slow.toml --out out --device cpu --chunk-size 4 --resume"
    )
    resumed = start(
        ["sweep", "slow.toml", "--out", "out", "--device", "cpu", "--resume", "--no-plots", "--quiet"], tmp_path
    )
    try:
        rc, err = ended(resumed, [])
    finally:
        stop(resumed)
    assert rc == 0, err
    assert len(pd.read_parquet(out / "designs")) == 36


def test_a_signal_while_the_maps_are_drawn_ends_the_drawing_workers_and_says_the_dataset_is_complete(tmp_path):
    cfg = tmp_path / "four_speeds.toml"
    cfg.write_text(
        (ROOT / "configs" / "smoke.toml")
        .read_text()
        .replace("speed_rpm = [3000.0, 4000.0]", "speed_rpm = [3000.0, 3300.0, 3600.0, 4000.0]")
    )
    proc = start(["sweep", "four_speeds.toml", "--out", "out", "--device", "cpu"], tmp_path)
    below = []
    try:
        # the drawing workers start with the integration (plots.drawing_pool): the maps
        # phase is when they are there and the dataset is complete (designs/ published)
        wait_for(
            proc,
            lambda: (
                (tmp_path / "out" / "designs").is_dir()
                and sum("multiprocessing.spawn" in p.cmdline for p in processes.descendants(proc.pid)) >= 2
            ),
            "two drawing workers and the dataset complete",
        )
        below = processes.descendants(proc.pid)
        os.kill(proc.pid, signal.SIGTERM)
        rc, err = ended(proc, below)
    finally:
        stop(proc, below)
    assert rc == 143, err
    assert err.splitlines()[-1] == (
        "pistonnes: interrupted: the dataset in out is complete; draw its maps with: pistonnes plot out"
    )
    assert len(pd.read_parquet(tmp_path / "out" / "designs")) == 72


def catches(pid: int, sig: int) -> bool:
    """Whether process ``pid`` has a handler for ``sig`` (its SigCgt mask in /proc)."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    mask = next(int(ln.split()[1], 16) for ln in status.splitlines() if ln.startswith("SigCgt:"))
    return bool(mask & (1 << (sig - 1)))


def test_a_signal_before_the_chunks_begin_ends_the_sweep_in_one_line(tmp_path):
    """Early (importing numpy and Warp, compiling kernels): the main thread is
    interrupted at once. Sent as soon as the command handles SIGTERM (before that the
    interpreter is still starting); where it lands then depends on the machine's speed:
    whichever it is, one line, 143, and what it says is what the folder holds."""
    slow_config(tmp_path)
    proc = start(["sweep", "slow.toml", "--out", "out", "--device", "cpu"], tmp_path)
    try:
        wait_for(proc, lambda: catches(proc.pid, signal.SIGTERM), "a SIGTERM handler")
        os.kill(proc.pid, signal.SIGTERM)
        rc, err = ended(proc, [])
    finally:
        stop(proc)
    lines = [ln for ln in err.splitlines() if ln.startswith("pistonnes: ")]
    assert rc == 143 and len(lines) == 1, err
    if "nothing" in lines[0]:
        assert lines[0] in (
            "pistonnes: interrupted: the sweep had not begun; nothing written",
            "pistonnes: interrupted: the sweep had not begun; nothing kept in out",
        )
        assert not (tmp_path / "out" / "manifest.json").exists()
    else:
        assert lines[0].startswith(f"pistonnes: interrupted: {chunks_in(tmp_path / 'out')} of 18 chunks kept in out")
