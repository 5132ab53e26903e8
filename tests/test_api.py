"""The public API (``import pistonnes``): configs from a path, TOML text or a dict; a
sweep driven, watched and cancelled from Python; its dataset read back with units and
config; typed errors; and the README's "From Python" section, executed."""

import pickle
import re
import subprocess
import sys
import threading
import warnings
from pathlib import Path

import pandas as pd
import pytest

import pistonnes
from pistonnes.errors import (
    ConfigError,
    ConfigMismatch,
    DeviceKindMismatch,
    NotASweep,
    SweepCancelled,
    UnfinishedSweep,
    WriteFailed,
)

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "configs" / "smoke.toml"
TINY = {
    "solver": {"warmup_cycles": 1, "eval_cycles": 2},
    "sweep": {"speed_rpm": [3000.0, 4000.0], "k_t": [20.0, 65.0, 110.0], "c_t": [0.0, 0.02]},
}


def test_a_config_reads_the_same_from_a_path_toml_text_and_a_dict():
    from_path = pistonnes.load_config(SMOKE)
    from_text = pistonnes.load_config(SMOKE.read_text())
    from_dict = pistonnes.load_config(from_path.to_dict())
    assert from_path == from_text == from_dict
    assert from_path.sweep.size() == 36 and [a.column for a in from_path.sweep.axes] == [
        "speed_rpm",
        "k_t",
        "c_t",
        "mass_ratio",
    ]
    assert pistonnes.load_config(str(SMOKE)) == from_path
    assert pistonnes.load_config(from_path) is from_path


def test_a_bad_plots_section_in_toml_text_fails_at_load_with_its_line():
    with pytest.raises(ConfigError) as err:
        pistonnes.load_config("[sweep]\nk_t = [20.0, 40.0]\nc_t = [0.0, 0.01]\n[plots]\nmaps = [['k_t', 'zz']]\n")
    assert str(err.value) == (
        "<config text>:5: [plots] maps = [['k_t', 'zz']]: 'zz' is not a swept axis; expected two of k_t, c_t"
    )


def test_importing_the_sweep_layer_imports_no_matplotlib():
    """The sweep layer validates [plots] with pistonnes.config.plots, not the drawing
    module: a service that runs sweeps need not load matplotlib."""
    code = (
        "import sys, pistonnes, pistonnes.sweep.scan, pistonnes.sweep.executors.local, "
        "pistonnes.sweep.executors.processes, pistonnes.config.plots, pistonnes.io.config\n"
        "pistonnes.load_config(sys.argv[1]); pistonnes.run_sweep; pistonnes.read_sweep\n"
        "print(sorted(m for m in sys.modules if m.split('.')[0] == 'matplotlib'))"
    )
    proc = subprocess.run([sys.executable, "-c", code, str(SMOKE)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[]"


def test_run_sweep_reports_progress_and_read_sweep_gives_units_and_config(tmp_path):
    seen = []
    result = pistonnes.run_sweep(TINY, tmp_path / "out", device="cpu", chunk_size=4, workers=1, progress=seen.append)
    assert isinstance(result, pistonnes.SweepResult) and result.n_designs == 12 and result.chunks_run == 3
    phases = [p.phase for p in seen]
    assert phases[0] == "baselines" and "designs" in phases and set(phases) == {"baselines", "designs"}
    designs = [p for p in seen if p.phase == "designs"]
    assert [p.chunks_done for p in designs] == [0, 1, 2, 3] and [p.designs_done for p in designs] == [0, 4, 8, 12]
    last = seen[-1]
    assert (last.designs_total, last.chunks_total, last.baselines_done, last.baselines_total) == (12, 3, 2, 2)
    assert last.eta_s == 0.0 and last.fraction == 1.0 and sum(last.status_counts.values()) == 12
    assert all(b.elapsed_s >= a.elapsed_s for a, b in zip(seen, seen[1:], strict=False))
    assert result.status_counts == last.status_counts

    df = pistonnes.read_sweep(tmp_path / "out")
    assert list(df["design_id"]) == list(range(12))
    assert df.attrs["units"]["k_t"] == "N m/rad^3" and df.attrs["units"]["severity_top"] == "m/s^2"
    assert pistonnes.load_config(df.attrs["config"]) == pistonnes.load_config(TINY)
    assert df.attrs["metadata"]["precision"] == "float64" and "tuning" in df.attrs["metadata"]
    plain = pd.read_parquet(tmp_path / "out" / "designs").sort_values("design_id").reset_index(drop=True)
    pd.testing.assert_frame_equal(df, plain, check_exact=True)


def test_read_sweep_refuses_a_folder_that_is_not_a_sweep_and_warns_on_a_partial_one(tmp_path):
    (tmp_path / "plain").mkdir()
    with pytest.raises(NotASweep) as err:
        pistonnes.read_sweep(tmp_path / "plain")
    assert "manifest.json" in str(err.value) and "\n" not in str(err.value)
    with pytest.raises(NotASweep, match="is not a folder"):
        pistonnes.read_sweep(tmp_path / "nowhere")

    cancel = threading.Event()

    def stop_after_one_chunk(p):
        if p.chunks_done >= 1:
            cancel.set()

    out = tmp_path / "partial"
    with pytest.raises(SweepCancelled):
        pistonnes.run_sweep(
            TINY, out, device="cpu", chunk_size=4, workers=1, progress=stop_after_one_chunk, cancel=cancel
        )
    with pytest.warns(
        pistonnes.PartialSweepWarning, match=r"unfinished sweep \(\d of 3 chunks\): its table is partial"
    ):
        df = pistonnes.read_sweep(out)
    assert 4 <= len(df) < 12 and df["design_id"].is_monotonic_increasing


def cancelling_at(k: int):
    """A progress callback that sets its event once k design chunks are recorded."""
    event = threading.Event()

    def progress(p):
        if p.phase == "designs" and p.chunks_done >= k:
            event.set()

    return event, progress


class CountingExecutor:
    """The local executor, counting the jobs submitted after the cancel event was set."""

    def __init__(self, event: threading.Event, workers: int = 2):
        from pistonnes.kernels import Tuning
        from pistonnes.sweep.executors import create_executor

        self.inner = create_executor(
            "local", devices=["cpu"], workers=workers, capacity=4, precision="float64", tuning=Tuning()
        )
        self.event, self.workers, self.description = event, workers, self.inner.description
        self.after_cancel = 0
        self.closed = False

    def submit(self, job):
        self.after_cancel += self.event.is_set()
        return self.inner.submit(job)

    def close(self, cancel=False):
        self.closed = True
        self.inner.close(cancel)


def test_cancel_stops_between_chunks_leaves_a_resumable_folder_and_resume_completes_it(tmp_path):
    """Cancelled after the second of 12 chunks: no chunk starts once the event is set,
    those in flight (twice the workers at most) finish and are recorded, SweepCancelled
    says how far it got, the manifest agrees; resuming completes the dataset, equal value
    for value to an uninterrupted run's with another chunk size. An Executor instance
    given to run_sweep is the caller's: left open."""
    full = tmp_path / "full"
    pistonnes.run_sweep(TINY, full, device="cpu", chunk_size=5, workers=2)

    event, progress = cancelling_at(2)
    runner = CountingExecutor(event)
    out = tmp_path / "out"
    with pytest.raises(SweepCancelled) as err:
        pistonnes.run_sweep(TINY, out, device="cpu", chunk_size=1, executor=runner, progress=progress, cancel=event)
    assert runner.after_cancel == 0 and not runner.closed
    runner.close()
    exc = err.value
    assert exc.out == str(out) and exc.chunks_total == 12
    assert 2 <= exc.chunks_done <= 2 + 2 * runner.workers
    import json

    manifest = json.loads((out / "manifest.json").read_text())
    assert not manifest["complete"] and len(manifest["chunks"]) == exc.chunks_done
    listed = {f for c in manifest["chunks"].values() for f in c["files"]}
    assert {f.name for f in (out / "designs.unfinished").iterdir()} == listed and not (out / "designs").exists()
    with pytest.raises(UnfinishedSweep, match=r"expected resume=True to continue it"):
        pistonnes.run_sweep(TINY, out, device="cpu")
    resumed = pistonnes.run_sweep(TINY, out, device="cpu", resume=True)
    assert resumed.chunks_skipped == exc.chunks_done and resumed.chunks_run == 12 - exc.chunks_done
    pd.testing.assert_frame_equal(pistonnes.read_sweep(out), pistonnes.read_sweep(full), check_exact=True)


def test_a_cancel_before_the_first_chunk_starts_nothing(tmp_path):
    event = threading.Event()
    event.set()
    with pytest.raises(SweepCancelled) as err:
        pistonnes.run_sweep(TINY, tmp_path / "out", device="cpu", cancel=event)
    assert err.value.chunks_done == 0
    assert not (tmp_path / "out" / "baselines.parquet").exists()


def test_a_cancel_as_the_last_chunk_lands_leaves_the_sweep_finished_not_unfinished(tmp_path):
    """A cancel set as the last of 3 chunks is recorded (a Ctrl-C then): every chunk is
    kept, so the sweep is written as complete (designs/ published, the manifest complete,
    ``best`` answers, a rerun finds it done), although the cancel still ends run_sweep
    with SweepCancelled and the maps are not drawn; it used to be left "3 of 3 chunks"
    unfinished, which ``best`` refuses."""
    from pistonnes.analysis.best import best_from_folder

    full = tmp_path / "full"
    pistonnes.run_sweep(TINY, full, device="cpu", chunk_size=4, workers=1)
    event, progress = cancelling_at(3)
    out, drawn = tmp_path / "out", []
    with pytest.raises(SweepCancelled) as err:
        pistonnes.run_sweep(
            TINY, out, device="cpu", chunk_size=4, workers=1, progress=progress, cancel=event, draw_plots=drawn.append
        )
    assert event.is_set() and drawn == []
    assert err.value.chunks_done == err.value.chunks_total == 3 and "complete" in str(err.value)
    import json

    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["complete"] and len(manifest["chunks"]) == manifest["n_chunks"] == 3
    assert (out / "designs").is_dir() and not (out / "designs.unfinished").exists()
    with warnings.catch_warnings():
        warnings.simplefilter("error", pistonnes.PartialSweepWarning)
        pd.testing.assert_frame_equal(pistonnes.read_sweep(out), pistonnes.read_sweep(full), check_exact=True)
    assert len(best_from_folder(out).best), "pistonnes best answers for the finished sweep"
    assert pistonnes.run_sweep(TINY, out, device="cpu").already_complete


def started(tmp_path, config=TINY, **kw) -> Path:
    """A sweep folder holding an unfinished sweep of ``config`` (cancelled at once)."""
    out = tmp_path / "out"
    event = threading.Event()
    event.set()
    with pytest.raises(SweepCancelled):
        pistonnes.run_sweep(config, out, device="cpu", cancel=event, **kw)
    return out


def with_changes(config: dict, **sections) -> dict:
    return {**config, **{s: {**config.get(s, {}), **kv} for s, kv in sections.items()}}


@pytest.mark.parametrize(
    "changes, message",
    [
        (
            {"solver": {"predictor": 2}},
            "holds results computed with [solver] predictor = 4; this config has 2: expected the same setting, or another folder",
        ),
        (
            {"solver": {"eval_cycles": 3, "tol": 1e-4}},
            "holds results computed with [solver] tol = 0.001, [solver] eval_cycles = 2; this config has [solver] tol = 0.0001, [solver] eval_cycles = 3: expected the same settings, or another folder",
        ),
        (
            {"sweep": {"c_t": [0.0, 0.01]}},
            "holds results computed with [sweep] c_t = [0.0, 0.02]; this config has [0.0, 0.01]: expected the same setting, or another folder",
        ),
    ],
    ids=["predictor", "two settings", "an axis"],
)
def test_resuming_with_other_settings_is_refused_naming_them(tmp_path, changes, message):
    out = started(tmp_path)
    before = sorted(p.name for p in out.rglob("*"))
    with pytest.raises(ConfigMismatch) as err:
        pistonnes.run_sweep(with_changes(TINY, **changes), out, device="cpu", resume=True)
    assert str(err.value) == f"{str(out)!r} {message}"
    assert sorted(p.name for p in out.rglob("*")) == before, "nothing touched"


def test_the_command_line_words_the_refusal_with_its_flags(tmp_path, capsys):
    from pistonnes.cli.main import main

    out = started(tmp_path)
    cfg = tmp_path / "other.toml"
    cfg.write_text(
        "[solver]\nwarmup_cycles = 1\neval_cycles = 2\npredictor = 2\n[sweep]\nspeed_rpm = [3000.0, 4000.0]\nk_t = [20.0, 65.0, 110.0]\nc_t = [0.0, 0.02]\n"
    )
    assert main(["sweep", str(cfg), "--out", str(out), "--device", "cpu", "--resume", "--quiet"]) == 2
    assert capsys.readouterr().err.strip() == (
        f"pistonnes: error: --out {str(out)!r} holds results computed with [solver] predictor = 4; this config has 2: expected the same setting, or another --out"
    )


def test_a_resume_on_another_kind_of_device_is_refused(tmp_path):
    import json

    out = started(tmp_path)
    manifest = json.loads((out / "manifest.json").read_text())
    manifest["device_kind"] = "cuda"  # as a GPU machine would have left it
    (out / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(DeviceKindMismatch, match=r"was started on cuda; this run is on cpu: expected device 'cuda'"):
        pistonnes.run_sweep(TINY, out, device="cpu", resume=True)


def test_a_resume_with_another_chunk_size_is_refused_and_the_same_or_none_is_honoured(tmp_path, capsys):
    """A resumed sweep keeps its chunking (its files are per chunk): an explicit other
    chunk size is refused, naming both, never silently ignored."""
    from pistonnes.cli.main import main
    from pistonnes.errors import ChunkSizeMismatch

    out = started(tmp_path, chunk_size=4)
    before = sorted(p.name for p in out.rglob("*"))
    with pytest.raises(ChunkSizeMismatch) as err:
        pistonnes.run_sweep(TINY, out, device="cpu", resume=True, chunk_size=5)
    assert str(err.value) == (
        f"chunk_size = 5: {str(out)!r} was started with chunks of 4 designs, and a resumed sweep keeps its chunking; expected chunk_size=4 or None"
    )
    assert sorted(p.name for p in out.rglob("*")) == before, "nothing touched"
    cfg = tmp_path / "tiny.toml"
    cfg.write_text(
        "[solver]\nwarmup_cycles = 1\neval_cycles = 2\n[sweep]\nspeed_rpm = [3000.0, 4000.0]\nk_t = [20.0, 65.0, 110.0]\nc_t = [0.0, 0.02]\n"
    )
    argv = ["sweep", str(cfg), "--out", str(out), "--device", "cpu", "--resume", "--quiet"]
    assert main([*argv, "--chunk-size", "3"]) == 2
    assert capsys.readouterr().err.strip() == (
        f"pistonnes: error: --chunk-size 3: --out {str(out)!r} was started with chunks of 4 designs, and a resumed sweep keeps its chunking; expected --chunk-size 4 or none"
    )
    assert main([*argv, "--chunk-size", "4"]) == 0
    assert pistonnes.run_sweep(TINY, out, device="cpu").chunks_skipped == 3


def test_values_from_python_are_named_as_toml_writes_them_never_as_numpy_reprs():
    import numpy as np

    with pytest.raises(ConfigError) as err:
        pistonnes.load_config({"absorber": {"c_t": np.float64(-0.05)}})
    assert str(err.value) == "[absorber] c_t = -0.05: expected a number >= 0 (N m s/rad)"
    with pytest.raises(ConfigError) as err:
        pistonnes.load_config({"sweep": {"c_t": np.array([-0.05, 0.01])}})
    assert "[sweep] c_t: value -0.05 is not admissible" in str(err.value) and "np." not in str(err.value)
    with pytest.raises(ConfigError) as err:
        pistonnes.load_config({"sweep": {"mode": "random", "k_t": {"start": 1.0, "stop": np.float32(0.5)}}})
    assert "n = the number of samples" in str(err.value) and "None" not in str(err.value)
    with pytest.raises(ConfigError) as err:
        pistonnes.load_config({"sweep": {"k_t": {"start": 2.0, "stop": np.float64(1.0), "step": 0.5}}})
    assert str(err.value) == "[sweep] k_t = {start = 2.0, stop = 1.0, step = 0.5}: expected step > 0 and stop >= start"
    cfg = pistonnes.load_config(
        {"sweep": {"k_t": np.linspace(10.0, 20.0, 3), "c_t": {"start": 0.0, "stop": 0.02, "num": 3.0}}}
    )
    assert cfg.sweep.size() == 9 and cfg.sweep.axis("c_t").num == 3


def test_typed_errors_keep_their_message_and_fields_through_pickle():
    """A worker process or a service may send an error on: it arrives whole."""
    for exc in (
        ConfigMismatch("out", [("[solver] predictor", "4", "2")], ("a", "b")),
        SweepCancelled("out", 2, 6),
        WriteFailed("out", "No space left on device", 3),
        ConfigError("[piston] m_pis = -1.0: expected a number > 0 (kg)", key="piston.m_pis"),
    ):
        back = pickle.loads(pickle.dumps(exc))
        assert type(back) is type(exc) and str(back) == str(exc) and vars(back) == vars(exc)


def readme_python_block() -> str:
    text = (ROOT / "README.md").read_text()
    section = re.search(r"^## From Python\n(.*?)(?=^## )", text, re.S | re.M)
    assert section, "README.md has a 'From Python' section"
    blocks = re.findall(r"```python\n(.*?)```", section.group(1), re.S)
    assert len(blocks) == 1
    return blocks[0]


def test_the_readme_from_python_section_runs(tmp_path, monkeypatch):
    """The section's code, run as written (from a fresh folder, configs/ beside it)."""
    (tmp_path / "configs").symlink_to(ROOT / "configs")
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a complete sweep reads without a warning
        exec(compile(readme_python_block(), "README.md", "exec"), namespace)
    df, result = namespace["df"], namespace["result"]
    assert len(df) == result.n_designs == 36 and df.attrs["units"]["speed_rpm"] == "rpm"
    assert (tmp_path / "results" / "smoke" / "manifest.json").exists()


@pytest.mark.parametrize("device", ["cuda:x", "cuda:", "cuda:-1", "cuda:1x", "CUDA", "gpu"])
def test_run_sweep_refuses_a_bad_device_name_in_one_line_before_a_file_is_written(tmp_path, device):
    """The library takes the device as the command line does: a name that is none of
    'auto', 'cpu', 'cuda' and 'cuda:N' is a DeviceError naming it and what is expected
    (not Python's int() parsing error), and no folder is made."""
    from pistonnes.errors import DeviceError

    out = tmp_path / "sweep"
    with pytest.raises(DeviceError) as err:
        pistonnes.run_sweep(SMOKE, out, device=device)
    assert str(err.value) == f"device = {device!r}: expected 'auto', 'cpu', 'cuda' or 'cuda:N'"
    assert "\n" not in str(err.value) and not out.exists()
