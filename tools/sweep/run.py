"""Run a study on Dask: a LocalCluster on this machine by default, or an existing scheduler.

Layout of the output directory:
- study.toml: the study file as run; study.json: its points and criteria (sweep.directory);
  points/HASH/: result.json, trajectory.csv and row.json
  of each finished point (HASH = the point's problem hash), or error.json of a failed one;
- table.parquet and table.csv: one row per point (fatigue_opt.sweep.table).

A point is written as soon as it comes back, as a whole or not at all (results.write_files),
so Ctrl-C, a killed worker or a killed client lose nothing finished; a rerun skips the points
whose result is there (built with the same FMU) and solves the rest, failed ones included.
"""
from __future__ import annotations

import hashlib
import json
import os
import signal
import threading
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from fatigue_opt import paths
from fatigue_opt.problems import problem_to_dict
from fatigue_opt.results import check_directory, trajectory_csv, write_atomic, write_files
from fatigue_opt.sweep.directory import write_description
from fatigue_opt.sweep.progress import SweepProgress
from fatigue_opt.sweep.study import Study, neighbours
from fatigue_opt.sweep.table import row_of, write_table
from fatigue_opt.sweep.worker import control_of, solve_point, sources_digest

POINTS = "points"
# Our own LocalCluster has no dashboard, so nobody reads what Dask samples for one, and its
# periodic work competes with the solves for the GIL and the cores (idle, 1 worker: 5.5 % of a
# core in this process and 3.2 % in the worker with Dask's defaults, 0.8 % and 0.5 % with these).
QUIET_CLUSTER = {
    "distributed.worker.profile.enabled": False,  # the statistical profiler: a GIL grab every 10 ms
    "distributed.admin.tick.interval": "1s",  # the event loop's health check (20 ms); it warns after 3 s
    "distributed.admin.system-monitor.interval": "5s",  # the dashboard's CPU/memory/disk samples (500 ms)
    "distributed.worker.memory.monitor-interval": "1s",  # the memory limit's check (100 ms)
}


@dataclass
class SweepRun:
    """What a run did: counts of points, and whether it was interrupted."""

    total: int
    skipped: int = 0
    done: int = 0
    failed: int = 0
    interrupted: bool = False
    wall_time: float = 0.0
    workers: int = 0
    failures: list = field(default_factory=list)


def point_dir(out: Path, point) -> Path:
    return Path(out) / POINTS / point.hash[:16]


def finished_points(study: Study, out: Path, fmu_sha256: str) -> dict[int, dict]:
    """index -> row of the points already solved with this FMU."""
    rows = {}
    for point in study.points:
        row_file = point_dir(out, point) / "row.json"
        if (point_dir(out, point) / "result.json").is_file() and row_file.is_file():
            try:
                row = json.loads(row_file.read_text(encoding="utf-8"))
            except (OSError, ValueError):
                continue  # unreadable: solve it again
            if row.get("hash") == point.hash and row.get("fmu_sha256") == fmu_sha256:
                rows[point.index] = row
    return rows


def _stored_control(out: Path, point) -> dict | None:
    data = json.loads((point_dir(out, point) / "result.json").read_text(encoding="utf-8"))
    return {"name": data["problem"]["meta"]["name"], "control": data["control"]} if "control" in data else None


def open_client(scheduler: str | None, workers: int | None):
    """A Dask client: to `scheduler`, or to a new LocalCluster of one single-threaded worker
    process per core (the FMU solves hold the GIL)."""
    import dask
    from distributed import Client, LocalCluster

    if scheduler:
        return Client(scheduler, timeout="30s"), None
    with dask.config.set(QUIET_CLUSTER):
        cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1, processes=True,
                               dashboard_address=None, silence_logs=40)
    return Client(cluster), cluster


def run_study(study: Study, out: Path, fmu_dir: Path | None = None, scheduler: str | None = None,
              workers: int | None = None, say: Callable[[str], None] = print, client=None) -> SweepRun:
    """Solve every point of `study` not yet in `out`; returns what was done. `client`: an open
    Dask client to use (else one is opened, see open_client, and closed at the end)."""
    out = Path(out)
    check_directory(out, f"--out {out}")
    out.mkdir(parents=True, exist_ok=True)
    write_atomic(out / "study.toml", study.text)
    write_description(study, out, point_dir)
    fmu_dir = Path(fmu_dir or paths.fmu_dir())
    fmu_file = paths.fmu_path(study.base.model, fmu_dir)
    content = fmu_file.read_bytes()
    sha = hashlib.sha256(content).hexdigest()
    done = finished_points(study, out, sha)
    run = SweepRun(total=len(study.points), skipped=len(done))
    todo = [p for p in study.points if p.index not in done]
    parents = neighbours(study)
    by_index = {p.index: p for p in study.points}
    command = f"fatigue-opt sweep {study.source}"
    started = time.perf_counter()
    progress = SweepProgress(study.name, len(todo), say, skipped=len(done))
    if not todo:
        write_table(study, out)
        say(f"{study.name}: all {run.total} points are done already")
        return run
    own = client is None
    cluster = None
    if own:
        client, cluster = open_client(scheduler, workers)
    futures = {}
    plugin = None
    try:
        run.workers = len(client.scheduler_info(n_workers=-1)["workers"])
        from fatigue_opt.sweep.plugin import FMUPlugin

        # a token per run in the plugin's name (removed at the end: two runs on one cluster do not
        # unregister each other's) and in every task's key (a rerun on one client never meets a
        # key that the previous run is still releasing)
        token = uuid.uuid4().hex[:8]
        name = f"fatigue-opt-fmu-{sha[:16]}-{token}"
        client.register_plugin(FMUPlugin(study.base.model, content, sha), name=name)
        plugin = name
        digest = sources_digest()
        needed = {parent for index, parent in parents.items() if parent is not None and index not in done}
        shipped = {}  # index -> future or dict of what a child needs of its parent
        for index in parents:  # coarse to fine: every parent before its children
            point = by_index[index]
            if index in done:
                if index in needed:
                    shipped[index] = _stored_control(out, point)
                continue
            parent = parents[index]
            future = client.submit(solve_point, problem_to_dict(point.problem), point.problem.source, digest, sha,
                                   shipped.get(parent) if parent is not None else None, command,
                                   key=f"point-{point.hash[:24]}-{index}-{token}", pure=False)
            futures[future] = point
            if index in needed:
                shipped[index] = client.submit(control_of, future, key=f"control-{point.hash[:24]}-{index}-{token}",
                                               pure=False)
        for future in _completed(list(futures)):
            point = futures.pop(future)
            try:
                record = future.result()
            except Exception as exc:  # the task itself failed: e.g. KilledWorker, a worker without fatigue-opt
                record = {"ok": False, "error": f"{type(exc).__name__}: {exc}"[:500], "worker": "unknown",
                          "time": 0.0, "warm_start": None}
            _write_point(out, point, record, sha, study)
            if record["ok"]:
                run.done += 1
            else:
                run.failed += 1
                run.failures.append((point.index, record["error"]))
            progress.update(ok=record["ok"])
    except KeyboardInterrupt:
        run.interrupted = True
        say(f"interrupted: {run.done + run.failed} points of this run are written; a rerun finishes the rest")
    finally:
        for future in futures:
            future.cancel()
        if plugin is not None:
            _unregister(client, plugin)
        if own:
            client.close()
            if cluster is not None:
                cluster.close()
        run.wall_time = time.perf_counter() - started
        write_table(study, out)
    progress.finish()
    return run


def _unregister(client, name: str):
    try:
        client.unregister_worker_plugin(name)
    except Exception:  # a lost scheduler or worker: nothing to clean up there
        pass


def _completed(futures: list):
    """The futures as they finish. Ctrl-C only sets a flag here, turned into KeyboardInterrupt
    between batches: raised inside distributed's as_completed it can strike while that holds
    its condition's lock ("cannot release un-acquired lock") instead of stopping cleanly."""
    from distributed import as_completed

    pressed = threading.Event()
    main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGINT, lambda signum, frame: pressed.set()) if main else None
    try:
        pending = as_completed(futures)
        while not pending.is_empty():
            if pressed.is_set():
                raise KeyboardInterrupt
            batch = pending.next_batch(block=False)
            if not batch:
                time.sleep(0.05)
            yield from batch
    finally:
        if main:
            signal.signal(signal.SIGINT, previous)


def _write_point(out: Path, point, record: dict, fmu_sha256: str, study: Study):
    directory = point_dir(out, point)
    row = row_of(point, record, fmu_sha256, study)
    if record["ok"]:
        data = record["data"]
        files = {"trajectory.csv": trajectory_csv(data), "result.json": json.dumps(data, indent=1, allow_nan=False)}
        if directory.is_dir():
            (directory / "error.json").unlink(missing_ok=True)
    else:
        files = {"error.json": json.dumps({"error": record["error"], "worker": record["worker"]}, indent=1)}
    files["row.json"] = json.dumps(row, indent=1, allow_nan=False)  # last: it marks the point done
    write_files(directory, files)
