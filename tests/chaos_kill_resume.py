"""Kill a sweep with SIGKILL at random moments and resume it, again and again.

Each trial starts a fresh sweep into its own folder, kills it at a moment drawn
uniformly over the time an uninterrupted run takes (start-up and kernel compilation
included: every third trial uses an empty Warp kernel cache, so its first kills land
during compilation), then resumes and possibly kills again, until a run completes. Every
trial is killed at least once (a first run that outlives its kill time is discarded and
started again with half the delay). The
final dataset must equal the uninterrupted run's, value for value. All the while a
reader thread lists and reads every Parquet file in the folder with pyarrow and queries
the whole dataset with DuckDB: it must never meet a partial or corrupt file.

    python -m tests.chaos_kill_resume --trials 20 [--seed 1]
"""

from __future__ import annotations

import argparse
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import pandas as pd
import pyarrow.parquet as pq

ROOT = Path(__file__).resolve().parents[1]

CONFIG = """\
[solver]
warmup_cycles = 1
eval_cycles = {cycles}

[sweep]
speed_rpm = [3000.0, 4000.0]
k_t = [20.0, 65.0, 110.0]
c_t = [0.0, 0.01, 0.02]
mass_ratio = [1e-3, 0.125]
"""


def sweep_cmd(cfg: Path, out: Path, resume: bool, chunk: int) -> list[str]:
    cmd = [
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
        str(chunk),
        "--workers",
        "1",
        "--quiet",
    ]
    return cmd + (["--resume"] if resume else [])


class Reader(threading.Thread):
    """Reads everything in a results folder until stopped; records what failed."""

    def __init__(self, folder: Path):
        super().__init__(daemon=True)
        self.folder = folder
        self.stop = threading.Event()
        self.reads = 0
        self.failures: list[str] = []

    def run(self):
        import duckdb

        con = duckdb.connect()
        while not self.stop.is_set():
            # an unfinished sweep's chunks are in designs.unfinished/, renamed designs/ at the end
            unfinished = self.folder / "designs.unfinished"
            designs = self.folder / "designs" if (self.folder / "designs").exists() else unfinished
            files = sorted(designs.glob("*.parquet")) if designs.exists() else []
            for f in files + [self.folder / "baselines.parquet"]:
                try:
                    pq.read_table(f)
                    self.reads += 1
                except FileNotFoundError:
                    pass  # not there yet, or an orphan removed by a resume: not a partial file
                except Exception as exc:  # noqa: BLE001 - any other failure is what we look for
                    self.failures.append(f"pyarrow {f.name}: {exc}")
            if files:
                try:
                    con.execute(
                        f"SELECT count(*), sum(severity_top) FROM read_parquet('{designs}/*.parquet')"
                    ).fetchall()
                    self.reads += 1
                except Exception as exc:  # noqa: BLE001
                    if (
                        "No files found" not in str(exc)
                        and "does not exist" not in str(exc)
                        and "No such file" not in str(exc)
                    ):
                        self.failures.append(f"duckdb: {exc}")
            manifest = self.folder / "manifest.json"
            if manifest.exists():
                try:
                    json.loads(manifest.read_text())
                except FileNotFoundError:
                    pass
                except Exception as exc:  # noqa: BLE001
                    self.failures.append(f"manifest: {exc}")
            time.sleep(0.005)


def dataset(out: Path) -> tuple[pd.DataFrame, pd.DataFrame]:
    designs = pd.read_parquet(out / "designs").sort_values("design_id").reset_index(drop=True)
    base = pd.read_parquet(out / "baselines.parquet").sort_values("op_id").reset_index(drop=True)
    return designs, base


def run_trials(trials: int, seed: int, cycles: int = 6, chunk: int = 2, work: Path | None = None, log=print) -> dict:
    """The trials in ``work`` (the caller's: left as it is), or in a pistonnes-chaos-*
    folder of the temporary directory, removed at the end, whether they pass or fail."""
    if work is not None:
        return _run_trials(trials, seed, cycles, chunk, Path(work), log)
    made = Path(tempfile.mkdtemp(prefix="pistonnes-chaos-"))
    try:
        return _run_trials(trials, seed, cycles, chunk, made, log)
    finally:
        shutil.rmtree(made, ignore_errors=True)


def _run_trials(trials: int, seed: int, cycles: int, chunk: int, work: Path, log) -> dict:
    rng = random.Random(seed)
    work.mkdir(parents=True, exist_ok=True)
    cfg = work / "chaos.toml"
    cfg.write_text(CONFIG.format(cycles=cycles))
    ref = work / "reference"
    t0 = time.perf_counter()
    subprocess.run(sweep_cmd(cfg, ref, False, 7), check=True)
    duration = time.perf_counter() - t0
    want = dataset(ref)
    summary = dict(trials=0, kills=0, matched=0, reads=0, reader_failures=[], reference_s=duration)
    for trial in range(trials):
        out = work / f"trial-{trial:02d}"
        env = dict(os.environ)
        if trial % 3 == 0:
            env["WARP_CACHE_PATH"] = str(work / f"cache-{trial:02d}")  # empty: compile again
        reader = Reader(out)
        reader.start()
        kills, resume = 0, False
        first_delay = rng.uniform(0.0, 1.3 * duration)
        while True:
            errors = work / "stderr.txt"
            with open(errors, "w") as err_file:
                proc = subprocess.Popen(
                    sweep_cmd(cfg, out, resume, chunk), env=env, stdout=subprocess.DEVNULL, stderr=err_file
                )
            # every trial is killed at least once: a first run that finishes before its
            # kill is started again from nothing, with half the delay; later kills land
            # with probability 1/2
            delay = first_delay if kills == 0 else (rng.uniform(0.0, 1.3 * duration) if rng.random() < 0.5 else None)
            try:
                proc.wait(timeout=delay)
            except subprocess.TimeoutExpired:
                proc.send_signal(signal.SIGKILL)
                proc.wait()
                kills += 1
                resume = (out / "manifest.json").exists()
                continue
            err = errors.read_text()
            if proc.returncode != 0:
                reader.stop.set()
                raise AssertionError(f"trial {trial}: sweep failed after {kills} kill(s): {err}")
            if kills == 0:
                shutil.rmtree(out, ignore_errors=True)
                first_delay *= 0.5
                continue
            break
        reader.stop.set()
        reader.join()
        got = dataset(out)
        pd.testing.assert_frame_equal(got[0], want[0], check_exact=True)
        pd.testing.assert_frame_equal(got[1], want[1], check_exact=True)
        summary["trials"] += 1
        summary["kills"] += kills
        summary["matched"] += 1
        summary["reads"] += reader.reads
        summary["reader_failures"] += reader.failures
        log(
            f"trial {trial:2d}: {kills} kill(s), dataset matches the uninterrupted run, {reader.reads} reads, {len(reader.failures)} reader failures"
        )
        shutil.rmtree(out, ignore_errors=True)
    return summary


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=20)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--cycles", type=int, default=6)
    args = ap.parse_args(argv)
    s = run_trials(args.trials, args.seed, args.cycles)
    print(
        f"\n{s['trials']} trials, {s['kills']} SIGKILLs, {s['matched']} datasets equal to the uninterrupted run, "
        f"{s['reads']} concurrent reads, {len(s['reader_failures'])} reader failures (uninterrupted run {s['reference_s']:.1f} s)"
    )
    for f in s["reader_failures"][:10]:
        print("  ", f)
    return 0 if not s["reader_failures"] and s["matched"] == s["trials"] else 1


if __name__ == "__main__":
    sys.exit(main())
