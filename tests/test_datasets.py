"""A sweep folder as readers find it: an unfinished sweep has no ``designs/`` folder, so
plain pandas, polars and DuckDB readers notice instead of reading a partial table;
``[plots]`` is not part of the results (a resume or rerun with another one is accepted
and redraws); ``pistonnes plot`` draws any map and slice of a finished dataset."""

import json
import shutil
import threading
import warnings
from pathlib import Path

import duckdb
import pandas as pd
import polars as pl
import pytest

import pistonnes
from pistonnes.analysis.best import best_from_folder
from pistonnes.cli.main import main
from pistonnes.errors import SweepCancelled, SweepUnfinished

TINY = """\
[solver]
warmup_cycles = 1
max_warmup_cycles = 1
eval_cycles = 2

[sweep]
speed_rpm = [3000.0, 4000.0]
k_t = [20.0, 65.0, 110.0]
c_t = [0.0, 0.02]
"""
PLOTS_A = '[plots]\nmaps = [["k_t", "c_t"]]\nmetrics = ["energy"]\n'
PLOTS_B = '[plots]\nmaps = [["k_t", "speed_rpm"]]\nslice = { c_t = 0.02 }\nmetrics = ["severity_top"]\n'


def cancelled_after(out: Path, chunks: int, config: str = TINY) -> SweepCancelled:
    """Run ``config`` into ``out`` in chunks of 2 designs and cancel it once ``chunks``
    design chunks are recorded."""
    cancel = threading.Event()

    def progress(p):
        if p.phase == "designs" and p.chunks_done >= chunks:
            cancel.set()

    with pytest.raises(SweepCancelled) as err:
        pistonnes.run_sweep(config, out, device="cpu", chunk_size=2, workers=1, progress=progress, cancel=cancel)
    return err.value


def one_error_line(capsys) -> str:
    lines = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("pistonnes: error: "), lines
    return lines[0]


def test_an_unfinished_sweep_has_no_designs_folder_so_plain_readers_notice(tmp_path, capsys):
    out = tmp_path / "out"
    stopped = cancelled_after(out, 1)
    assert 1 <= stopped.chunks_done < stopped.chunks_total == 6
    assert not (out / "designs").exists() and (out / "designs.unfinished").is_dir()
    with pytest.raises(FileNotFoundError):
        pd.read_parquet(out / "designs")
    with pytest.raises(duckdb.IOException, match="No files found"):
        duckdb.sql(f"SELECT count(*) FROM read_parquet('{out}/designs/*.parquet')").fetchall()
    with pytest.raises(pl.exceptions.ComputeError, match="expanded paths were empty"):
        pl.scan_parquet(str(out / "designs" / "*.parquet")).collect()
    # read_sweep reads what is there, and says it is partial
    with pytest.warns(pistonnes.PartialSweepWarning, match=rf"\({stopped.chunks_done} of 6 chunks\)"):
        partial = pistonnes.read_sweep(out)
    assert len(partial) == 2 * stopped.chunks_done
    # the questions for a finished sweep are refused in one line
    for command in (["plot", str(out)], ["best", str(out)], ["analyze", "sobol", str(out), "--metric", "energy"]):
        assert main(command) == 2
        line = one_error_line(capsys)
        assert f"holds an unfinished sweep ({stopped.chunks_done} of 6 chunks): expected a finished one" in line
    assert not (out / "plots").exists()
    with pytest.raises(SweepUnfinished):
        best_from_folder(out)

    pistonnes.run_sweep(TINY, out, device="cpu", resume=True)
    assert (out / "designs").is_dir() and not (out / "designs.unfinished").exists()
    assert len(pd.read_parquet(out / "designs")) == 12
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert len(pistonnes.read_sweep(out)) == 12


def test_an_unfinished_sweep_whose_chunks_an_older_run_left_in_designs_resumes_to_the_full_dataset(tmp_path):
    """Before this layout an unfinished sweep's chunks were in designs/: a resume moves
    them to designs.unfinished/ and completes the same dataset as an uninterrupted run."""
    full = tmp_path / "full"
    pistonnes.run_sweep(TINY, full, device="cpu", chunk_size=2, workers=1)
    out = tmp_path / "old"
    cancelled_after(out, 2)
    (out / "designs.unfinished").rename(out / "designs")
    with pytest.warns(pistonnes.PartialSweepWarning):
        assert len(pistonnes.read_sweep(out)) >= 4
    result = pistonnes.run_sweep(TINY, out, device="cpu", resume=True)
    assert result.chunks_skipped >= 2 and not (out / "designs.unfinished").exists()
    pd.testing.assert_frame_equal(pistonnes.read_sweep(out), pistonnes.read_sweep(full), check_exact=True)


def test_plots_is_not_part_of_the_results_so_a_resume_with_another_is_accepted(tmp_path):
    from pistonnes.sweep.scan import sweep_hash

    a, b = pistonnes.load_config(TINY + PLOTS_A), pistonnes.load_config(TINY + PLOTS_B)
    assert a != b and sweep_hash(a) == sweep_hash(b) == sweep_hash(pistonnes.load_config(TINY))
    assert a.hash() != b.hash(), "the whole config's hash (pistonnes run's) still holds [plots]"
    out = tmp_path / "out"
    cancelled_after(out, 1, TINY + PLOTS_A)
    result = pistonnes.run_sweep(TINY + PLOTS_B, out, device="cpu", resume=True)
    assert result.chunks_skipped >= 1 and result.chunks_run + result.chunks_skipped == 6
    manifest = json.loads((out / "manifest.json").read_text())
    assert "plots" not in manifest["config"] and manifest["plots"] == b.plots.to_dict()
    assert pistonnes.read_sweep(out).attrs["config"]["plots"] == b.plots.to_dict()


def test_a_manifest_that_stored_plots_in_its_config_is_still_taken_up(tmp_path):
    """Manifests written before [plots] left the results' config hold it there: a resume
    with another [plots] is accepted all the same."""
    out = tmp_path / "out"
    cancelled_after(out, 1, TINY + PLOTS_A)
    manifest = json.loads((out / "manifest.json").read_text())
    manifest["config"]["plots"] = pistonnes.load_config(TINY + PLOTS_A).plots.to_dict()
    del manifest["plots"]
    (out / "manifest.json").write_text(json.dumps(manifest))
    result = pistonnes.run_sweep(TINY + PLOTS_B, out, device="cpu", resume=True)
    assert result.chunks_run + result.chunks_skipped == 6


def test_a_finished_dataset_rerun_with_another_plots_section_redraws_its_maps(tmp_path, capsys):
    out = tmp_path / "out"
    (tmp_path / "a.toml").write_text(TINY + PLOTS_A)
    (tmp_path / "b.toml").write_text(TINY + PLOTS_B)
    sweep = ["sweep", "--out", str(out), "--device", "cpu", "--workers", "1"]
    assert main([*sweep, str(tmp_path / "a.toml")]) == 0
    assert sorted(p.name for p in (out / "plots").iterdir()) == [
        "map_k_t-c_t_at_speed_rpm-3000.png",
        "map_k_t-c_t_at_speed_rpm-4000.png",
    ]
    shutil.rmtree(out / "plots")
    assert main([*sweep, str(tmp_path / "b.toml")]) == 0
    printed = capsys.readouterr().out
    assert "already holds this config's complete results" in printed and "plots redrawn" in printed
    assert sorted(p.name for p in (out / "plots").iterdir()) == ["map_k_t-speed_rpm_at_c_t-0.02.png"]
    # pistonnes plot draws what the last run's [plots] asks for
    shutil.rmtree(out / "plots")
    assert main(["plot", str(out), "--quiet"]) == 0
    assert sorted(p.name for p in (out / "plots").iterdir()) == ["map_k_t-speed_rpm_at_c_t-0.02.png"]


def test_pistonnes_plot_draws_the_map_slice_and_metric_asked_for(tmp_path, capsys):
    out = tmp_path / "out"
    pistonnes.run_sweep(TINY, out, device="cpu")
    assert main(["plot", str(out), "--x", "c_t", "--y", "k_t", "--slice", "speed_rpm=3900", "--metric", "energy"]) == 0
    assert capsys.readouterr().out.strip() == (
        f"pistonnes plot: 1 figure(s) in {out}/plots/: map_c_t-k_t_at_speed_rpm-4000.png"
    )
    assert [p.name for p in (out / "plots").iterdir()] == ["map_c_t-k_t_at_speed_rpm-4000.png"]
    for argv, words in [
        (["--x", "k_t"], "--x without --y: expected both"),
        (["--x", "k_t", "--y", "zz"], "--y zz: not a swept axis of this dataset; expected one of speed_rpm, k_t, c_t"),
        (["--x", "k_t", "--y", "k_t"], "expected two different axes"),
        (["--slice", "c_t"], "--slice c_t: expected AXIS=VALUE"),
        (["--slice", "c_t=much"], "--slice c_t=much: expected a finite number in the unit of c_t"),
        (["--slice", "zz=1"], "zz is not a swept axis"),
        (["--slice", "c_t=5"], "outside the swept values of c_t"),
    ]:
        assert main(["plot", str(out), *argv]) == 2
        assert words in one_error_line(capsys), argv
    assert len(list((out / "plots").iterdir())) == 1, "nothing more drawn"
