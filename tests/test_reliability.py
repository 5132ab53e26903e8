"""Reliability: a failed write, two sweeps into one folder, repeatability, kills at random
moments, failed designs inside a sweep, and no NaN ever becoming a number."""

import errno
import json
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from pistonnes.cli.main import main
from pistonnes.io.config import load_config, load_config_text
from pistonnes.io.dataset import SweepFolder
from pistonnes.sweep.scan import run_sweep

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "configs" / "smoke.toml"


def designs(out: Path) -> pd.DataFrame:
    return pd.read_parquet(out / "designs").sort_values("design_id").reset_index(drop=True)


def test_a_failed_write_ends_in_a_clear_error_and_a_resumable_state(tmp_path, monkeypatch, capsys):
    """The disk fills up at the third chunk: the run stops with one line naming the folder
    and the cause, the manifest lists exactly the two chunks whose files are complete,
    and --resume, with room again, gives the uninterrupted run's dataset."""
    cfg = load_config(SMOKE)
    full = tmp_path / "full"
    run_sweep(cfg, full, device="cpu", chunk_size=6, workers=1)
    real_write = SweepFolder.write_chunk
    calls = {"n": 0}

    def full_disk(self, k, table, kind="designs"):
        calls["n"] += kind == "designs"  # a chunk writes its replicates' table, then its designs'
        if calls["n"] == 3:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real_write(self, k, table, kind)

    monkeypatch.setattr(SweepFolder, "write_chunk", full_disk)
    out = tmp_path / "out"
    rc = main(
        ["sweep", str(SMOKE), "--out", str(out), "--device", "cpu", "--chunk-size", "6", "--workers", "1", "--quiet"]
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1
    assert "No space left on device" in err[0] and str(out) in err[0] and "--resume" in err[0]
    manifest = json.loads((out / "manifest.json").read_text())
    assert sorted(manifest["chunks"]) == ["0", "1"] and not manifest["complete"]
    listed = {f for c in manifest["chunks"].values() for f in c["files"]}
    assert {f.name for f in (out / "designs.unfinished").iterdir()} == listed and not (out / "designs").exists()
    replicates = {f for c in manifest["chunks"].values() for f in c.get("replicate_files", [])}
    assert replicates and replicates <= {f.name for f in (out / "replicates.unfinished").iterdir()}
    monkeypatch.setattr(SweepFolder, "write_chunk", real_write)
    assert main(["sweep", str(SMOKE), "--out", str(out), "--device", "cpu", "--resume", "--quiet"]) == 0
    pd.testing.assert_frame_equal(designs(out), designs(full))


def slow_config(tmp_path) -> Path:
    cfg = tmp_path / "slow.toml"
    cfg.write_text(SMOKE.read_text().replace("eval_cycles = 2", "eval_cycles = 40"))
    return cfg


def test_a_second_sweep_into_a_busy_folder_refuses_and_a_dead_one_holds_no_lock(tmp_path):
    cfg = slow_config(tmp_path)
    out = tmp_path / "out"
    first = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "pistonnes",
            "sweep",
            str(cfg),
            "--out",
            str(out),
            "--device",
            "cpu",
            "--chunk-size",
            "1",
            "--workers",
            "1",
            "--quiet",
        ]
    )
    deadline = time.time() + 120
    while time.time() < deadline and not (out / "manifest.json").exists():
        time.sleep(0.02)
    second = subprocess.run(
        [sys.executable, "-m", "pistonnes", "sweep", str(cfg), "--out", str(out), "--device", "cpu", "--resume"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert second.returncode == 2
    assert re.search(r"in use by a running pistonnes sweep \(pid \d+\)", second.stderr), second.stderr
    first.send_signal(signal.SIGKILL)
    first.wait()
    third = subprocess.run(
        [
            sys.executable,
            "-m",
            "pistonnes",
            "sweep",
            str(cfg),
            "--out",
            str(out),
            "--device",
            "cpu",
            "--resume",
            "--quiet",
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert third.returncode == 0, third.stderr
    assert len(designs(out)) == 36


def test_same_values_run_after_run_whatever_the_chunk_size_and_workers(tmp_path):
    """Every design is integrated on its own, so neither the chunking nor the number of
    worker processes changes a single value."""
    cfg = load_config(SMOKE)
    runs = [(36, 1), (5, 2), (1, 1), (36, 1)]
    frames = []
    for k, (chunk, workers) in enumerate(runs):
        out = tmp_path / f"run{k}"
        run_sweep(cfg, out, device="cpu", chunk_size=chunk, workers=workers)
        frames.append(designs(out))
    for f in frames[1:]:
        pd.testing.assert_frame_equal(f, frames[0], check_exact=True)
    base = [pd.read_parquet(tmp_path / f"run{k}" / "baselines.parquet") for k in range(len(runs))]
    for b in base[1:]:
        pd.testing.assert_frame_equal(b, base[0], check_exact=True)


def test_kill_and_resume_at_random_moments_reduced(tmp_path):
    """The chaos script at reduced size: random SIGKILLs (one trial during kernel
    compilation), resumed each time, datasets equal to the uninterrupted run, and no
    reader (pyarrow, DuckDB) ever meets a partial file. The full 20-trial run:
    python -m tests.chaos_kill_resume --trials 20. Its folders are in tmp_path."""
    from tests.chaos_kill_resume import run_trials  # its reader uses DuckDB, of the [test] extra

    summary = run_trials(trials=2, seed=5, cycles=4, work=tmp_path / "chaos")
    assert summary["matched"] == summary["trials"] == 2
    assert summary["kills"] >= summary["trials"] and summary["reads"] > 100
    assert summary["reader_failures"] == []


@pytest.mark.parametrize("reference", ["fails", "succeeds"])
def test_the_chaos_script_removes_the_temporary_folder_it_made(tmp_path, monkeypatch, reference):
    """Without a ``work`` folder the chaos script makes a pistonnes-chaos-* one in the
    temporary directory and removes it at the end, whether its reference sweep fails or
    its trials pass (the test suite used to leave one behind a run); a ``work`` folder
    given is the caller's and stays."""
    import tempfile

    import tests.chaos_kill_resume as chaos

    made = []

    def sweep(cmd, check):
        made.append(Path(cmd[cmd.index("--out") + 1]).parent)
        if reference == "fails":
            raise subprocess.CalledProcessError(1, cmd)

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    monkeypatch.setattr(chaos.subprocess, "run", sweep)
    monkeypatch.setattr(chaos, "dataset", lambda out: (pd.DataFrame(), pd.DataFrame()))
    if reference == "fails":
        with pytest.raises(subprocess.CalledProcessError):
            chaos.run_trials(trials=0, seed=1)
    else:
        assert chaos.run_trials(trials=0, seed=1)["trials"] == 0
        chaos.run_trials(trials=0, seed=1, work=tmp_path / "given")
        assert (tmp_path / "given" / "chaos.toml").exists(), "a work folder given is the caller's"
    assert made[0].name.startswith("pistonnes-chaos-") and made[0].parent == tmp_path
    assert list(tmp_path.glob("pistonnes-chaos-*")) == [], "the folder it made is gone"


def test_a_sweep_with_failing_designs_completes_flags_and_counts_them(tmp_path, capsys):
    """An absurdly stiff linear spring (1e13 N m/rad) defeats the corrector: those
    designs come out flagged, with null metrics and improvements, the sweep completes,
    its summary counts them, and the maps mask them."""
    cfg = tmp_path / "failing.toml"
    cfg.write_text(
        "[solver]\nwarmup_cycles = 1\neval_cycles = 2\n[sweep]\nk_l = [0.0, 1e13]\nc_t = [0.005, 0.01, 0.02]\n[plots]\nmaps = [['k_l', 'c_t']]\n"
    )
    out = tmp_path / "out"
    assert main(["sweep", str(cfg), "--out", str(out), "--device", "cpu", "--workers", "1"]) == 0
    summary = capsys.readouterr().out
    df = designs(out)
    bad = df[df["k_l"] == 1e13]
    assert (bad["status"] == "diverged").all() and (df[df["k_l"] == 0.0]["status"] == "ok").all()
    assert "3 diverged" in summary and "3 ok" in summary
    table = pq.read_table(out / "designs")
    for name in ("severity_top", "energy", "dV_severity_top", "dV_energy", "dV_energy_significant"):
        values = np.array(table.column(name).to_pylist(), dtype=object)[table.column("k_l").to_numpy() == 1e13]
        assert all(v is None for v in values), name
    assert list((out / "plots").glob("*.png"))


FORBIDDEN = [
    r"nan_to_num",
    r"\.fillna\(",
    r"nan\s*=\s*0",
    r"np\.nanmean",
    r"np\.nansum",
    r"np\.nanmax",
    r"np\.nanmin",
    r"isnan\([^)]*\)\s*,\s*0",
]


def test_no_code_path_turns_a_nan_into_a_number():
    """A search of the package: nothing replaces NaN by a number (nan_to_num, fillna,
    nan-ignoring reductions, where(isnan, 0)). Float NaN reaches Parquet as null
    (checked with diverged designs in test_metrics and above)."""
    hits = []
    for path in (ROOT / "pistonnes").rglob("*.py"):
        for number, line in enumerate(path.read_text().splitlines(), 1):
            for pattern in FORBIDDEN:
                if re.search(pattern, line):
                    hits.append(f"{path.relative_to(ROOT)}:{number}: {line.strip()}")
    assert hits == []
    from pistonnes.io.parquet import to_arrow

    t = to_arrow(pd.DataFrame({"x": [1.0, np.nan, np.inf]}))
    assert t.column("x").to_pylist() == [1.0, None, None]


def test_the_limit_on_designs_has_an_explicit_override():
    with pytest.raises(Exception, match="raise it explicitly"):
        run_sweep(
            load_config_text(
                "[sweep]\nk_t = {start = 1.0, stop = 2.0, num = 5000}\nc_t = {start = 0.0, stop = 1.0, num = 5000}\n"
            ),
            "/tmp/never-written",
            device="cpu",
        )
    assert not Path("/tmp/never-written").exists()
