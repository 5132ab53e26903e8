"""The Ray executor on a two-node cluster of one CPU each, started by this module on
loopback (in a network namespace of its own, tests/ray_cluster.py) and stopped by pid:
its dataset equals the local executor's value for value, a sweep moves between the two
executors by resuming, a chunk whose actor is killed runs again, and a sweep that loses
every actor ends with one line and a folder that resume completes. Ray missing, or an
address that does not answer, is one line, exit status 2, nothing written."""

from __future__ import annotations

import json
import os
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

import pistonnes
from pistonnes.cli import main as cli
from pistonnes.errors import DeviceError, ExecutorError, SweepCancelled, WorkersLost
from tests import processes
from tests.ray_cluster import LoopbackCluster, namespaces_available

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "configs" / "smoke.toml"
DRIVER_S = 240.0  # one driver's sweep, connection and actors included, on a busy machine

# 336 designs of 21 cycles in 6 chunks of 56: about half a second a chunk on one idle
# core, so that the actor given a chunk last is killed while it integrates it
FAULTS = """
[solver]
warmup_cycles = 1
max_warmup_cycles = 1
eval_cycles = 20

[sweep]
speed_rpm = [3000.0, 4000.0]
k_t = [20.0, 40.0, 65.0, 90.0, 110.0, 130.0]
c_t = [0.0, 0.005, 0.01, 0.015, 0.02, 0.025, 0.03]
mass_ratio = [0.05, 0.1, 0.125, 0.15]

[plots]
maps = [["k_t", "c_t"]]
"""
FAULT_CHUNK = 56
FAULT_CHUNKS = 6


@pytest.fixture(scope="module")
def cluster():
    why = namespaces_available()
    if why:
        pytest.skip(f"the Ray test cluster runs in a network namespace: {why}")
    c = LoopbackCluster(nodes=2, cpus=1)
    try:
        c.start()
        yield c
    finally:
        left = c.stop()
        assert left == [], f"Ray processes outlived the cluster's stop: {left}"


def drive(cluster: LoopbackCluster, config, out: Path, chunk: int, *flags: str, env: dict | None = None) -> dict:
    """Run tests/ray_driver.py in the cluster's namespace; its JSON report."""
    proc = cluster.run(
        [sys.executable, "-m", "tests.ray_driver", str(config), str(out), str(chunk), *flags],
        DRIVER_S,
        env={"RAY_TEST_ADDRESS": cluster.address, **(env or {})},
        cwd=ROOT,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    report = json.loads(proc.stdout.strip().splitlines()[-1])
    assert report["left_behind"] == [], "the driver left processes running"
    return report


def dataset(out: Path):
    base = pd.read_parquet(out / "baselines.parquet").sort_values("op_id").reset_index(drop=True)
    return pistonnes.read_sweep(out), base


def assert_same(out: Path, reference) -> None:
    for got, want in zip(dataset(out), reference, strict=True):
        pd.testing.assert_frame_equal(got, want, check_exact=True)


def assert_each_chunk_once(out: Path, n_chunks: int) -> None:
    """The manifest lists every chunk, each with its own files, and designs/ holds
    exactly those: no chunk lost, none written twice, no stray file."""
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["complete"] and sorted(map(int, manifest["chunks"])) == list(range(n_chunks))
    listed = [f for c in manifest["chunks"].values() for f in c["files"]]
    assert len(listed) == len(set(listed))
    assert sorted(p.name for p in (out / "designs").iterdir()) == sorted(Path(f).name for f in listed)


@pytest.fixture(scope="module")
def smoke_reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("smoke") / "out"
    pistonnes.run_sweep(SMOKE, out, device="cpu", chunk_size=36, workers=1)
    return dataset(out)


@pytest.fixture(scope="module")
def faults(tmp_path_factory):
    """The fault config and its dataset on the local executor, uninterrupted."""
    folder = tmp_path_factory.mktemp("faults")
    config = folder / "faults.toml"
    config.write_text(FAULTS)
    pistonnes.run_sweep(config, folder / "out", device="cpu", chunk_size=FAULT_CHUNK)
    return config, dataset(folder / "out")


def test_a_sweep_on_two_nodes_equals_the_local_executors(cluster, smoke_reference, tmp_path):
    """By name, joining RAY_ADDRESS: one one-CPU actor on each node, eight chunks, and
    the designs and baselines equal the local executor's bit for bit."""
    out = tmp_path / "out"
    report = drive(cluster, SMOKE, out, 5, "--by-name", env={"RAY_ADDRESS": cluster.address})
    assert report["device"] == "cpu (2 Ray actors of 1 CPU on 2 nodes)"
    assert report["chunks_run"] == 8
    assert_same(out, smoke_reference)
    assert dataset(out)[0].attrs["metadata"]["device"] == report["device"]


def test_a_sweep_started_locally_resumes_on_ray_and_the_other_way_round(cluster, smoke_reference, tmp_path):
    """Cancelled after three chunks on one executor, resumed on the other (the command
    line's --executor ray --address for the first): the dataset of one uninterrupted run."""
    import threading

    first = tmp_path / "local-then-ray"
    cancel = threading.Event()
    with pytest.raises(SweepCancelled):
        pistonnes.run_sweep(
            SMOKE,
            first,
            device="cpu",
            chunk_size=5,
            cancel=cancel,
            progress=lambda p: p.chunks_done >= 3 and cancel.set(),
        )
    args = ["sweep", str(SMOKE), "--out", str(first), "--resume", "--device", "cpu", "--quiet"]
    proc = cluster.run(
        [sys.executable, "-m", "pistonnes", *args, "--executor", "ray", "--address", cluster.address], DRIVER_S
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert_same(first, smoke_reference)
    assert_each_chunk_once(first, 8)
    assert json.loads((first / "manifest.json").read_text())["device"] == "cpu (2 Ray actors of 1 CPU on 2 nodes)"

    second = tmp_path / "ray-then-local"
    report = drive(cluster, SMOKE, second, 5, "--cancel-after", "3")
    assert report["error_type"] == "SweepCancelled"
    result = pistonnes.run_sweep(SMOKE, second, device="cpu", chunk_size=5, resume=True)
    assert 3 <= result.chunks_skipped < 8 and result.chunks_run == 8 - result.chunks_skipped
    assert_same(second, smoke_reference)
    assert_each_chunk_once(second, 8)


@pytest.mark.parametrize("kill", ["ray.kill", "sigkill"])
def test_a_chunk_whose_actor_is_killed_runs_again_and_the_dataset_is_unchanged(cluster, faults, tmp_path, kill):
    """The actor that last started a chunk is killed while it integrates it (for good
    with ray.kill; its worker process with SIGKILL, which Ray restarts): that chunk runs
    again, every chunk is written once, and the dataset equals the uninterrupted one."""
    config, reference = faults
    out = tmp_path / "out"
    report = drive(cluster, config, out, FAULT_CHUNK, "--kill", kill)
    assert [k["busy"] for k in report["killed"]] == [True], report
    assert report["reruns"] >= 1, report
    assert report["chunks_run"] == FAULT_CHUNKS
    if kill == "ray.kill":
        assert report["actors_lost"] == 1 and len(report["pids_after"]) == 1
        # the survivor kept one workspace for every chunk it ran (its own and the rerun)
        (survivor,) = report["actors_after"]
        assert survivor["chunks"] >= 3 and survivor["workspaces"] == 1, survivor
    else:  # restarted: a new process in the same actor (asked of the actors themselves: the
        # executor learns a restarted actor's pid from a probe that may still be out when
        # the other actor has finished the sweep)
        assert report["actors_lost"] == 0 and len(report["pids_after"]) == 2
        running = [a["pid"] for a in report["actors_after"]]
        assert len(running) == 2 and report["killed"][0]["pid"] not in running, report
    assert_same(out, reference)
    assert_each_chunk_once(out, FAULT_CHUNKS)
    assert_faults_recorded(out, report)


def assert_faults_recorded(out: Path, report: dict) -> None:
    """The executor's counts of the killed actor, as the sweep's result, the manifest and
    the dataset's metadata give them (no node was lost: the cluster's two are alive)."""
    faults = report["faults"]
    assert (faults["reruns"], faults["actors_lost"], faults["nodes_lost"]) == (
        report["reruns"],
        report["actors_lost"],
        0,
    ), report
    assert len(faults["lost_actors"]) == report["actors_lost"] and faults["lost_nodes"] == []
    assert json.loads((out / "manifest.json").read_text())["executor_faults"] == faults
    assert pistonnes.read_sweep(out).attrs["metadata"]["executor_faults"] == faults


def test_with_every_actor_lost_the_sweep_ends_in_one_line_and_resume_completes_it(cluster, faults, tmp_path):
    config, reference = faults
    out = tmp_path / "out"
    report = drive(cluster, config, out, FAULT_CHUNK, "--kill", "all")
    assert report["error_type"] == "WorkersLost", report
    assert report["error"] == (
        "executor 'ray': every Ray actor was lost (2 of 2, restarts used up); the chunks completed are kept: "
        "expected live workers, then resume=True to complete the sweep"
    )
    manifest = json.loads((out / "manifest.json").read_text())
    assert not manifest["complete"] and 1 <= len(manifest["chunks"]) < FAULT_CHUNKS
    result = pistonnes.run_sweep(config, out, device="cpu", resume=True)
    assert result.chunks_skipped == len(manifest["chunks"])
    assert_same(out, reference)
    assert_each_chunk_once(out, FAULT_CHUNKS)


KEEP_S = 5.0  # the kept actors' idle time before they end themselves


def test_kept_actors_serve_the_next_sweep_warm_and_end_themselves_once_idle(cluster, smoke_reference, tmp_path):
    """keep_s (--keep-actors): the second sweep takes over the first one's actors, the
    same processes with their kernels and workspaces (no new process, no new workspace);
    both datasets equal the local executor's; and the actors end themselves, for good,
    once idle for keep_s, so the cluster's CPUs are free again (the module's other tests
    need them)."""
    first = drive(cluster, SMOKE, tmp_path / "a", 5, "--keep", str(KEEP_S))
    second = drive(cluster, SMOKE, tmp_path / "b", 5, "--keep", str(KEEP_S))
    pids = sorted(first["pids_after"])
    assert len(pids) == 2 and sorted(second["pids_before"]) == sorted(second["pids_after"]) == pids
    done = {a["pid"]: a for a in first["actors_after"]}
    for actor in second["actors_after"]:
        assert actor["workspaces"] == done[actor["pid"]]["workspaces"] == 1, (actor, done)  # made once
    ran = sum(a["chunks"] for a in second["actors_after"]) - sum(a["chunks"] for a in first["actors_after"])
    n_ops = len(pd.read_parquet(tmp_path / "b" / "baselines.parquet"))
    assert ran == second["chunks_run"] + -(-n_ops // 5), (first, second)  # its designs' and baselines' chunks
    assert_same(tmp_path / "a", smoke_reference)
    assert_same(tmp_path / "b", smoke_reference)
    kept = [p for p in map(processes.read, pids) if p is not None]
    assert processes.wait_gone(kept, KEEP_S + 30.0) == [], "a kept actor outlived keep_s idle"


def test_without_an_address_the_executor_starts_a_local_ray_instance_and_ends_it(cluster, smoke_reference, tmp_path):
    """No address and no RAY_ADDRESS: a Ray instance of this machine's cores, started
    for the sweep and gone when it returns (the driver checks by pid)."""
    out = tmp_path / "out"
    report = drive(cluster, SMOKE, out, 5, "--by-name")
    assert report["device"].startswith("cpu (") and report["device"].endswith("Ray actors of 1 CPU on 1 node)")
    assert_same(out, smoke_reference)


def test_a_killed_sweep_takes_its_own_ray_instance_with_it(cluster, faults, tmp_path):
    """SIGKILL of `pistonnes sweep --executor ray` that started its own Ray instance: the
    GCS, the raylet and the actors' worker processes (all below it) end with it."""
    config, _ = faults
    args = ["sweep", str(config), "--out", str(tmp_path / "out"), "--device", "cpu", "--executor", "ray", "--quiet"]
    proc = cluster.popen([sys.executable, "-m", "pistonnes", *args], cwd=ROOT)
    below: list = []
    try:
        deadline = time.monotonic() + DRIVER_S
        while time.monotonic() < deadline and proc.poll() is None:
            below = processes.descendants(proc.pid)
            if sum("_ChunkWorker.run" in p.cmdline for p in below) >= 1:  # an actor integrates a chunk
                break
            time.sleep(0.05)
        else:
            raise AssertionError(f"no actor ran a chunk (rc {proc.poll()}): {proc.communicate()[1][-2000:]}")
        assert any("raylet" in p.cmdline for p in below) and any("gcs_server" in p.cmdline for p in below)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=60)
        assert processes.wait_gone(below, 30.0) == [], "Ray processes outlived the killed sweep"
    finally:
        proc.kill()
        proc.communicate()
        for p in below:
            if processes.alive(p):
                os.kill(p.pid, signal.SIGKILL)


def _chunk_workers(cluster: LoopbackCluster) -> list:
    return [p for p in cluster.inside() if "_ChunkWorker" in p.cmdline]


def test_the_sweep_service_runs_each_job_on_the_cluster(cluster, smoke_reference, tmp_path):
    """``pistonnes serve --executor ray --address HEAD`` (in the cluster's namespace,
    where its loopback port is its own): each job joins the cluster, runs on one actor
    of each node, gives the local executor's dataset, and ends its actors; the second
    job joins again. SIGTERM ends the server and everything below it."""
    pytest.importorskip("fastapi", reason="the service extra is not installed (pip install -e '.[service]')")
    pytest.importorskip("uvicorn", reason="the service extra is not installed (pip install -e '.[service]')")
    from tests.service_helpers import START_S, STOP_S, make_token, smoke

    root = tmp_path / "svc"
    token = make_token(root, "alice")
    config = tmp_path / "smoke.toml"
    config.write_text(smoke())
    url = "http://127.0.0.1:8765"
    serve = ["serve", "--root", str(root), "--executor", "ray", "--address", cluster.address]
    server = cluster.popen([sys.executable, "-m", "pistonnes", *serve], cwd=ROOT)
    below: list = []
    try:
        health = f"import urllib.request as u; u.urlopen('{url}/api/health', timeout=2)"
        deadline = time.monotonic() + START_S
        while cluster.run([sys.executable, "-c", health], 30).returncode != 0:
            assert server.poll() is None and time.monotonic() < deadline, "pistonnes serve did not answer"
            time.sleep(0.2)
        for _ in range(2):
            proc = cluster.run(
                [sys.executable, "-m", "pistonnes", "submit", str(config), "--server", url, "--wait"],
                DRIVER_S,
                env={"PISTONNES_TOKEN": token},
                cwd=ROOT,
            )
            assert proc.returncode == 0, proc.stderr[-3000:]
            job = re.search(r"job ([0-9a-f]{16}) succeeded: 36 designs \((\d+) ok", proc.stdout)
            folder = root / "jobs" / job.group(1)
            assert int(job.group(2)) == (pistonnes.read_sweep(folder)["status"] == "ok").sum()
            assert_same(folder, smoke_reference)
            manifest = json.loads((folder / "manifest.json").read_text())
            assert_each_chunk_once(folder, len(manifest["chunks"]))  # and no chunk written twice
            assert manifest["device"] == "cpu (2 Ray actors of 1 CPU on 2 nodes)"
            assert processes.wait_gone(_chunk_workers(cluster), 30.0) == [], "a job's actors outlived it"
    finally:
        below = processes.descendants(server.pid)
        server.send_signal(signal.SIGTERM)
        try:
            server.wait(timeout=STOP_S)
        except subprocess.TimeoutExpired:
            server.kill()
        _, err = server.communicate()
    assert server.returncode in (0, -signal.SIGTERM), err[-3000:]
    assert processes.wait_gone(below, 10.0) == [], "processes outlived the server"


def test_the_command_line_words_a_lost_cluster_with_its_flag():
    assert cli.cli_message(WorkersLost("ray", "every Ray actor was lost (2 of 2, restarts used up)"), "sweep") == (
        "executor 'ray': every Ray actor was lost (2 of 2, restarts used up); the chunks completed are kept: "
        "expected live workers, then --resume to complete the sweep"
    )


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.parametrize(
    "extra, message",
    [
        (
            ["--address", "127.0.0.1:PORT"],
            "pistonnes: error: executor 'ray' address = '127.0.0.1:PORT': no Ray cluster answers there (Connection refused); expected the HOST:PORT of a running cluster's head",
        ),
        (
            ["--address", "head-node"],
            "pistonnes: error: executor 'ray' address = 'head-node': expected HOST:PORT of a Ray cluster's head (ray start --head prints it)",
        ),
        (
            ["--address", "127.0.0.1:1", "--executor", "local"],
            "pistonnes: error: executor 'local' option 'address': not an option of this executor; expected none",
        ),
    ],
    ids=["nothing-answers", "no-port", "not-ray"],
)
def test_an_address_that_does_not_answer_is_one_line_exit_2_and_nothing_written(tmp_path, capsys, extra, message):
    address = f"127.0.0.1:{_free_port()}"
    extra = [a.replace("127.0.0.1:PORT", address) for a in extra]
    out = tmp_path / "out"
    rc = cli.main(["sweep", str(SMOKE), "--out", str(out), "--device", "cpu", "--executor", "ray", *extra])
    assert rc == 2
    assert capsys.readouterr().err == message.replace("127.0.0.1:PORT", address) + "\n"
    assert not out.exists()


def test_ray_not_installed_is_one_line_exit_2_and_nothing_written(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray raises ImportError
    out = tmp_path / "out"
    rc = cli.main(["sweep", str(SMOKE), "--out", str(out), "--device", "cpu", "--executor", "ray"])
    assert rc == 2
    err = capsys.readouterr().err
    assert err.startswith("pistonnes: error: executor 'ray': Ray is not installed here (") and err.count("\n") == 1
    assert err.endswith("; expected pip install -e '.[ray]' (requirements.lock pins it)\n")
    assert not out.exists()


def test_the_default_executor_needs_no_ray(tmp_path, monkeypatch, smoke_reference):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray raises ImportError
    out = tmp_path / "out"
    pistonnes.run_sweep(SMOKE, out, device="cpu", chunk_size=36, draw_plots=lambda folder: None)
    assert_same(out, smoke_reference)


@pytest.mark.parametrize("key, value", [("actor_cpus", 0), ("max_restarts", -1), ("actor_cpus", "2")])
def test_a_bad_executor_option_is_one_line_before_the_folder_is_touched(tmp_path, key, value):
    with pytest.raises(ExecutorError) as err:
        pistonnes.run_sweep(SMOKE, tmp_path / "out", device="cpu", executor="ray", executor_options={key: value})
    minimum = 1 if key == "actor_cpus" else 0
    assert str(err.value) == f"executor 'ray' option {key} = {value!r}: expected an integer >= {minimum}"
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("value", [-1.0, "5", float("inf")])
def test_a_bad_keep_time_is_one_line_before_the_folder_is_touched(tmp_path, value):
    with pytest.raises(ExecutorError) as err:
        pistonnes.run_sweep(SMOKE, tmp_path / "out", device="cpu", executor="ray", executor_options={"keep_s": value})
    assert str(err.value) == f"executor 'ray' option keep_s = {value!r}: expected a number of seconds >= 0"
    assert not (tmp_path / "out").exists()


def test_a_ray_sweep_takes_one_gpu_per_actor_from_the_cluster_not_a_numbered_one_here(tmp_path):
    """The driver does not look for GPUs on its own machine (it may have none): 'cuda'
    means an actor per GPU of the cluster, and a numbered GPU is refused, in one line,
    before anything is written, since Ray gives each actor its own."""
    with pytest.raises(DeviceError) as err:
        pistonnes.run_sweep(SMOKE, tmp_path / "out", device="cuda:1", executor="ray")
    assert str(err.value) == (
        "device = 'cuda:1': with executor 'ray' each worker is given a GPU of its own by the cluster; "
        "expected 'cuda', 'cpu' or 'auto'"
    )
    assert not (tmp_path / "out").exists()


def test_a_remote_executors_device_kind_is_taken_as_asked_or_from_this_machine_for_auto():
    """'cpu' and 'cuda' stand as asked (no GPU is looked for here), 'auto' is this
    machine's kind (the CPU: CI has no GPU), anything else one line naming it."""
    from pistonnes.solver.devices import cuda_count, remote_devices

    assert remote_devices("cpu", "ray") == ["cpu"] and remote_devices("cuda", "ray") == ["cuda"]
    assert remote_devices("auto", "ray") == (["cuda"] if cuda_count() else ["cpu"])
    with pytest.raises(DeviceError) as err:
        remote_devices("gpu", "ray")
    assert str(err.value) == "device = 'gpu': expected 'auto', 'cpu', 'cuda' or 'cuda:N'"


def test_gpu_actors_are_asked_of_the_cluster_even_from_a_driver_without_a_gpu(cluster, tmp_path):
    """--device cuda on a CPU-only driver: the sweep is not refused for this machine's
    lack of a GPU; the cluster is asked for GPU actors, and says it has none."""
    report = drive(
        cluster, SMOKE, tmp_path / "out", 5, "--by-name", "--device", "cuda", env={"RAY_ADDRESS": cluster.address}
    )
    assert report["error_type"] == "ExecutorError", report
    assert report["error"].startswith(
        "executor 'ray': 1 actor(s) of GPU each do not fit the cluster (2 node(s), 0 GPUs in all)"
    )


@pytest.mark.cuda
def test_one_gpu_actor_gives_the_local_executors_dataset_on_cuda(cluster, tmp_path):
    """A local Ray instance on the GPU machine (in the namespace): one actor of one GPU,
    which sees that GPU alone as cuda:0, gives the local executor's dataset."""
    pistonnes.run_sweep(SMOKE, tmp_path / "local", device="cuda", chunk_size=7)
    out = tmp_path / "ray"
    report = drive(cluster, SMOKE, out, 7, "--by-name", "--device", "cuda")
    assert report["device"].startswith("cuda (1 Ray actor of 1 GPU on 1 node: "), report
    assert_same(out, dataset(tmp_path / "local"))
