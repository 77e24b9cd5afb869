"""Sweeps on a real Dask cluster: a `dask scheduler` and two `dask worker` processes on
127.0.0.1, driven through `fatigue-opt sweep --scheduler`; identical to the local run, and
complete when a worker is killed in the middle of the study."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from fatigue_opt import paths

BIN = Path(sys.executable).parent
COMPARED = ["index", "objective.weights.B2", "horizon.t_final", "J", "status", "verdict", "a", "b", "c",
            "final_e", "final_MA", "iterations", "warm_start"]


def study_file(tmp_path: Path, intervals: int = 20) -> Path:
    (tmp_path / "j1_small.toml").write_text(
        (paths.PROBLEMS / "j1.toml").read_text().replace("intervals = 300", f"intervals = {intervals}"))
    path = tmp_path / "study.toml"
    path.write_text('[study]\nname = "dask_test"\nproblem = "j1_small.toml"\n'
                    '[vary."objective.weights.B2"]\nlow = 0.5\nhigh = 2.0\ncount = 6\nscale = "log"\n'
                    '[vary."horizon.t_final"]\nvalues = [20.0, 30.0]\n')
    return path


class Cluster:
    """A scheduler and workers as separate processes (each in its own process group)."""

    def __init__(self, folder: Path, workers: int):
        self.folder, self.processes = folder, []
        self.scheduler_file = folder / "scheduler.json"
        self._start("scheduler", [str(BIN / "dask"), "scheduler", "--host", "127.0.0.1", "--port", "0",
                                  "--no-dashboard", "--scheduler-file", str(self.scheduler_file)])
        deadline = time.monotonic() + 60
        while not self.scheduler_file.is_file():
            assert time.monotonic() < deadline, self.log("scheduler")
            time.sleep(0.2)
        time.sleep(0.2)
        self.address = json.loads(self.scheduler_file.read_text())["address"]
        self.workers = [self._start(f"worker{k}", [str(BIN / "dask"), "worker", self.address, "--host", "127.0.0.1",
                                                   "--nthreads", "1", "--no-dashboard", "--no-nanny",
                                                   "--name", f"worker{k}"])
                        for k in range(workers)]
        from distributed import Client

        with Client(self.address, timeout="30s") as client:
            client.wait_for_workers(workers, timeout=60)
            self.addresses = {w["name"]: a for a, w in client.scheduler_info(n_workers=-1)["workers"].items()}

    def _start(self, name: str, command: list[str]):
        log = open(self.folder / f"{name}.log", "w")
        # each worker caches the FMU in its own directory: nothing shared between "machines"
        env = {**os.environ, "FATIGUE_OPT_WORKER_CACHE": str(self.folder / f"{name}-cache")}
        process = subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT, start_new_session=True, env=env)
        self.processes.append(process)
        return process

    def log(self, name: str) -> str:
        return (self.folder / f"{name}.log").read_text()

    def kill(self, process):
        os.killpg(process.pid, signal.SIGKILL)
        process.wait()

    def close(self):
        for process in reversed(self.processes):
            if process.poll() is None:
                os.killpg(process.pid, signal.SIGTERM)
        for process in self.processes:
            try:
                process.wait(timeout=5)
            except subprocess.TimeoutExpired:
                os.killpg(process.pid, signal.SIGKILL)
                process.wait()


@pytest.fixture
def cluster(tmp_path):
    folder = tmp_path / "cluster"
    folder.mkdir()
    cluster = Cluster(folder, workers=2)
    yield cluster
    cluster.close()


def sweep(*args, **kwargs) -> subprocess.CompletedProcess | subprocess.Popen:
    command = [str(BIN / "fatigue-opt"), *map(str, args)]
    return subprocess.run(command, capture_output=True, text=True, timeout=600, **kwargs)


@pytest.fixture(scope="module")
def local_table(tmp_path_factory, fmu_dir):
    tmp = tmp_path_factory.mktemp("local")
    done = sweep("--fmu-dir", fmu_dir, "sweep", study_file(tmp), "--out", tmp / "out", "--workers", "2")
    assert done.returncode == 0, done.stderr
    return pd.read_parquet(tmp / "out" / "table.parquet")


def test_scheduler_and_two_workers_give_the_local_results(tmp_path, fmu_dir, cluster, local_table):
    done = sweep("--fmu-dir", fmu_dir, "sweep", study_file(tmp_path), "--out", tmp_path / "out",
                 "--scheduler", cluster.address)
    assert done.returncode == 0, done.stdout + done.stderr
    remote = pd.read_parquet(tmp_path / "out" / "table.parquet")
    assert len(remote) == 12 and (remote["verdict"] == "holds").all()
    # solved on this cluster's workers; which worker takes which point is the scheduler's choice
    # (on a loaded machine one worker may finish each point before the other asks: seen in a run)
    assert set(remote["worker"]) <= set(cluster.addresses.values())
    pd.testing.assert_frame_equal(remote[COMPARED], local_table[COMPARED], check_exact=True)
    for k in range(2):  # each worker wrote the FMU it was sent into its own cache
        assert list((cluster.folder / f"worker{k}-cache").glob("*/fmi2/ThreeCompartment.fmu"))


def test_a_killed_worker_loses_no_point(tmp_path, fmu_dir, cluster, local_table):
    out = tmp_path / "out"
    process = subprocess.Popen([str(BIN / "fatigue-opt"), "--fmu-dir", str(fmu_dir), "sweep", str(study_file(tmp_path)),
                                "--out", str(out), "--scheduler", cluster.address],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 300
    while len(list(out.glob("points/*/row.json"))) < 3:  # some points are done: kill a worker mid-study
        assert process.poll() is None and time.monotonic() < deadline, process.communicate()
        time.sleep(0.05)
    cluster.kill(cluster.workers[0])
    stdout, stderr = process.communicate(timeout=600)
    assert process.returncode == 0, stdout + stderr
    table = pd.read_parquet(out / "table.parquet")
    assert len(table) == 12 and (table["verdict"] == "holds").all()
    killed = cluster.addresses["worker0"]
    assert (table["worker"] == killed).sum() < 12  # the survivor finished the study
    pd.testing.assert_frame_equal(table[COMPARED], local_table[COMPARED], check_exact=True)


def test_ctrl_c_keeps_the_finished_points_and_a_rerun_finishes(tmp_path, fmu_dir):
    out = tmp_path / "out"
    study = study_file(tmp_path, intervals=40)
    process = subprocess.Popen([str(BIN / "fatigue-opt"), "--fmu-dir", str(fmu_dir), "sweep", str(study),
                                "--out", str(out), "--workers", "1"],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 300
    while len(list(out.glob("points/*/row.json"))) < 2:
        assert process.poll() is None and time.monotonic() < deadline, process.communicate()
        time.sleep(0.05)
    process.send_signal(signal.SIGINT)
    stdout, stderr = process.communicate(timeout=120)
    assert process.returncode == 130, stdout + stderr
    kept = pd.read_parquet(out / "table.parquet")
    assert 2 <= len(kept) < 12 and (kept["verdict"] == "holds").all()
    done = sweep("--fmu-dir", fmu_dir, "sweep", study, "--out", out, "--workers", "1")
    assert done.returncode == 0 and f"{len(kept)} points done already (skipped)" in done.stdout
    assert len(pd.read_parquet(out / "table.parquet")) == 12
