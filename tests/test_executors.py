"""Executors: every registered one gives the same dataset, value for value; the registry
refuses unknown names and options in one line; jobs and results cross processes whole.

The executors of this machine run here; ``ray`` needs a cluster, which
tests/test_ray_executor.py starts on loopback, and is checked there the same way."""

import pickle
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import pistonnes
from pistonnes.errors import ExecutorError
from pistonnes.model.layout import ONE_PENDULUM
from pistonnes.sweep.executors import EXECUTORS, Executor, Job, create_executor, executor_class, executor_names

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "configs" / "smoke.toml"
CLUSTER_EXECUTORS = {"ray"}  # tested on a cluster of their own (tests/test_ray_executor.py)
HERE = [name for name in executor_names() if name not in CLUSTER_EXECUTORS]


def dataset(out: Path) -> tuple[pd.DataFrame, pd.DataFrame]:
    base = pd.read_parquet(out / "baselines.parquet").sort_values("op_id").reset_index(drop=True)
    return pistonnes.read_sweep(out), base


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The smoke sweep (36 designs) on the default executor, one thread, 36 designs a chunk."""
    out = tmp_path_factory.mktemp("reference") / "out"
    pistonnes.run_sweep(SMOKE, out, device="cpu", chunk_size=36, workers=1)
    return dataset(out)


@pytest.mark.parametrize("name", HERE)
@pytest.mark.parametrize("workers", [1, 2])
def test_every_registered_executor_gives_the_same_dataset(reference, tmp_path, name, workers):
    """Each design is integrated on its own, so neither where its chunk ran (a thread, a
    worker process), nor how many workers shared the chunks, nor the chunking, changes
    a value: designs and baselines equal the reference bit for bit."""
    out = tmp_path / "out"
    result = pistonnes.run_sweep(SMOKE, out, device="cpu", chunk_size=5, workers=workers, executor=name)
    assert result.chunks_run == 8
    assert result.device.startswith("cpu (") and str(workers) in result.device
    designs, base = dataset(out)
    pd.testing.assert_frame_equal(designs, reference[0], check_exact=True)
    pd.testing.assert_frame_equal(base, reference[1], check_exact=True)
    meta = designs.attrs["metadata"]
    assert meta["device"] == result.device


@pytest.mark.cuda
@pytest.mark.parametrize("name", HERE)
def test_every_registered_executor_gives_the_same_dataset_on_cuda(tmp_path, name):
    """The same on the GPU (every CUDA device, a workspace reused chunk after chunk):
    each executor's dataset in chunks of 7 equals the local executor's in one chunk."""
    pistonnes.run_sweep(SMOKE, tmp_path / "one", device="cuda", chunk_size=36)
    out = tmp_path / name
    result = pistonnes.run_sweep(SMOKE, out, device="cuda", chunk_size=7, executor=name)
    assert result.device.startswith("cuda:0") and result.chunks_run == 6
    for got, want in zip(dataset(out), dataset(tmp_path / "one"), strict=True):
        pd.testing.assert_frame_equal(got, want, check_exact=True)


def test_an_unknown_executor_or_option_is_a_one_line_error(tmp_path):
    with pytest.raises(ExecutorError) as err:
        pistonnes.run_sweep(SMOKE, tmp_path / "out", device="cpu", executor="cluster")
    assert (
        str(err.value) == "executor = 'cluster': not a registered executor; expected one of 'local', 'processes', 'ray'"
    )
    assert not (tmp_path / "out").exists(), "refused before the folder is touched"
    with pytest.raises(ExecutorError) as err:
        pistonnes.run_sweep(
            SMOKE, tmp_path / "out", device="cpu", executor="processes", executor_options={"address": "x"}
        )
    assert str(err.value) == "executor 'processes' option 'address': not an option of this executor; expected none"
    assert not (tmp_path / "out").exists()
    with pytest.raises(ExecutorError, match="expected a registered executor's name or an Executor instance"):
        pistonnes.run_sweep(SMOKE, tmp_path / "out", device="cpu", executor=object())


def test_the_registry_names_a_class_per_executor_that_meets_the_protocol():
    """One registry entry per executor, each a class built from the factory's arguments
    whose instances are Executors (submit, close, description, workers)."""
    from pistonnes.kernels import Tuning

    assert set(EXECUTORS) == {"local", "processes", "ray"}
    for name in EXECUTORS:
        if name in CLUSTER_EXECUTORS:  # its instance joins a cluster (tests/test_ray_executor.py)
            cls = executor_class(name)
            assert callable(cls.submit) and callable(cls.close) and "address" in cls.OPTIONS
            continue
        ex = create_executor(name, devices=["cpu"], workers=2, capacity=8, precision="float64", tuning=Tuning())
        try:
            assert isinstance(ex, Executor) and ex.workers == 2 and ex.description.startswith("cpu (2 ")
        finally:
            ex.close()


def test_a_job_and_its_result_survive_pickling_unchanged():
    """What the processes executor (and a cluster's) sends between processes."""
    from pistonnes.solver.runner import Batch
    from pistonnes.sweep.executors.local import run_job

    from .helpers import engine_drive, params_array, params_dict, solver

    job = Job(
        Batch(
            params_array(params_dict(), params_dict(k_t=20.0)), np.zeros(2, dtype=np.int64), (engine_drive(n_cycles=1),)
        ),
        solver(warmup_cycles=0, eval_cycles=1),
        ONE_PENDULUM,
    )
    back = pickle.loads(pickle.dumps(job))
    assert back.solver == job.solver and back.model == ONE_PENDULUM
    np.testing.assert_array_equal(back.batch.params, job.batch.params)
    np.testing.assert_array_equal(back.batch.drives[0].kernel_table(), job.batch.drives[0].kernel_table())
    here = run_job(job, "cpu", pistonnes.Tuning())
    there = pickle.loads(pickle.dumps(run_job(back, "cpu", pistonnes.Tuning())))
    np.testing.assert_array_equal(there.stats, here.stats)
    np.testing.assert_array_equal(there.flags, here.flags)
