"""python -m bench.sweep: the sweep on Dask against a plain loop of the same solves.

One study (J1 of the thesis with the weight on effort swept, warm starts on) is run, in each of
--repeat rounds:
1. as a plain loop in this process: solve_and_certify of every point, warm-started from the
   same parent as in the sweep, the result files written (the work without Dask);
2. with `fatigue-opt sweep` on a new LocalCluster of 1 worker, then of 2 workers, each into a
   new directory (so nothing is skipped).
Every process solves the base problem once before its timer (warm_up: this one before the
first loop, each worker in the cluster's start-up): a process's first solve pays its lazy
imports and first parses, once per process, in a loop and in a sweep alike; the start-up column
shows it with the cluster's start. Prints medians over the rounds of points per second, the
speed-up of 2 workers over 1, and the overhead per point of the sweep with 1 worker against the
loop of the same round, in wall time and in CPU time (this process, where the client and the
LocalCluster's scheduler run, plus the worker processes): on a machine shared with other work
the wall times swing with the load, the CPU times less. The load average is printed with them.
"""
from __future__ import annotations

import argparse
import importlib
import json
import os
import shutil
import statistics
import tempfile
import time
from pathlib import Path

from fatigue_opt import paths
from fatigue_opt.api import ensure_fmus, solve_and_certify
from fatigue_opt.results import write_result
from fatigue_opt.sweep.run import open_client, run_study
from fatigue_opt.sweep.study import load_study, neighbours
from fatigue_opt.sweep.worker import resample


WARM = ("fatigue_opt.api", "fatigue_opt.problems", "fatigue_opt.results", "fatigue_opt.sweep.worker",
        "fatigue_opt.sweep.plugin")


def warm_up(problem, fmu_dir: Path):
    """A process's first solve: its lazy imports, the FMU's unzip, the certificate's parse (paid
    once per process, by the loop's process and by every worker alike)."""
    for module in WARM:
        importlib.import_module(module)
    solve_and_certify(problem, fmu_dir)


def study_file(folder: Path, points: int, intervals: int) -> Path:
    (folder / "j1.toml").write_text((paths.PROBLEMS / "j1.toml").read_text()
                                    .replace("intervals = 300", f"intervals = {intervals}"))
    path = folder / "study.toml"
    path.write_text(f'[study]\nname = "bench"\nproblem = "j1.toml"\n[vary."objective.weights.B2"]\n'
                    f'low = 0.25\nhigh = 4.0\ncount = {points}\nscale = "log"\n')
    return path


def plain_loop(study, fmu_dir: Path, out: Path) -> tuple[float, float, float]:
    """(wall s, CPU s, s inside solve_and_certify) of the loop."""
    started, cpu, solving = time.perf_counter(), time.process_time(), 0.0
    parents = neighbours(study)
    controls = {}
    by_index = {p.index: p for p in study.points}
    for index, parent in parents.items():  # the sweep's order and warm starts
        point = by_index[index]
        start = resample(controls[parent], point.problem) if parent is not None else None
        solve_started = time.perf_counter()
        _, data = solve_and_certify(point.problem, fmu_dir, start=start)
        solving += time.perf_counter() - solve_started
        controls[index] = {"name": point.problem.name, "control": data["control"]}
        write_result(data, out / point.hash[:16])
    return time.perf_counter() - started, time.process_time() - cpu, solving


def solving_time(out: Path) -> float:
    """s the workers spent in solve_point, from the points' rows."""
    return sum(json.loads(row.read_text())["time"] for row in out.glob("points/*/row.json"))


def _worker_cpu(client) -> float:
    return sum(client.run(time.process_time).values())


def timed_sweep(study, fmu_dir: Path, out: Path, workers: int) -> dict:
    """Start-up (cluster and the workers' first solve), wall and CPU s (client and workers; the
    workers alone) of one sweep on a new LocalCluster."""
    started = time.perf_counter()
    client, cluster = open_client(None, workers)
    client.wait_for_workers(workers)
    client.run(warm_up, study.base, fmu_dir)
    start_up = time.perf_counter() - started
    try:
        started, cpu, worker_cpu = time.perf_counter(), time.process_time(), _worker_cpu(client)
        run = run_study(study, out, fmu_dir, client=client, say=lambda s: None)
        elapsed = time.perf_counter() - started
        worker_cpu = _worker_cpu(client) - worker_cpu
        cpu = time.process_time() - cpu + worker_cpu
        assert run.done == len(study.points), run.failures
    finally:
        client.close()
        cluster.close()
    return {"start_up_s": start_up, "wall_s": elapsed, "cpu_s": cpu, "worker_cpu_s": worker_cpu,
            "solving_s": solving_time(out)}


def one_round(study, fmu_dir: Path, tmp: Path) -> dict:
    loop, loop_cpu, loop_solving = plain_loop(study, fmu_dir, tmp / "loop")
    row = {"loop": {"wall_s": loop, "cpu_s": loop_cpu, "solving_s": loop_solving}}
    for workers in (1, 2):
        row[f"sweep{workers}"] = timed_sweep(study, fmu_dir, tmp / f"sweep{workers}", workers)
    shutil.rmtree(tmp)
    return row


def main(argv=None):
    parser = argparse.ArgumentParser(prog="python -m bench.sweep", description=__doc__)
    parser.add_argument("--points", type=int, default=24)
    parser.add_argument("--intervals", type=int, default=300)
    parser.add_argument("--repeat", type=int, default=3, help="rounds of loop, 1 and 2 workers; medians are printed")
    args = parser.parse_args(argv)
    fmu_dir = ensure_fmus()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        study = load_study(study_file(tmp, args.points, args.intervals))
        warm_up(study.base, fmu_dir)
        rounds = [one_round(study, fmu_dir, tmp / f"round{k}") for k in range(args.repeat)]
    n = len(study.points)

    def med(run, key):
        return statistics.median(r[run][key] for r in rounds)

    def overheads(key):
        return [(r["sweep1"][key] - r["loop"][key]) / r["loop"][key] for r in rounds]

    print(f"\nSweep of J1 over {n} weights (N = {args.intervals}), solved and certified; {os.cpu_count()} cores, "
          f"load average {os.getloadavg()[0]:.1f}; medians of {args.repeat} rounds")
    print("| run | start-up s | solving s (wall) | CPU s | points/s | speed-up |")
    print("|---|---|---|---|---|---|")
    print(f"| plain loop of solve_and_certify | – | {med('loop', 'wall_s'):.2f} | {med('loop', 'cpu_s'):.2f} | "
          f"{n / med('loop', 'wall_s'):.3f} | – |")
    for workers in (1, 2):
        run = f"sweep{workers}"
        print(f"| sweep, {workers} worker{'s' if workers > 1 else ''} | {med(run, 'start_up_s'):.2f} | "
              f"{med(run, 'wall_s'):.2f} | {med(run, 'cpu_s'):.2f} | {n / med(run, 'wall_s'):.3f} | "
              f"{med('sweep1', 'wall_s') / med(run, 'wall_s'):.2f} |")
    for what, key in (("wall", "wall_s"), ("CPU", "cpu_s")):
        each = overheads(key)
        print(f"overhead per point, {what} time (1 worker against the loop, each round): "
              f"{100 * statistics.median(each):.1f} % (rounds: {', '.join(f'{100 * x:.1f}' for x in each)} %) of a "
              f"point's {med('loop', key) / n * 1e3:.0f} ms (goal: under 10 %)")
    print(f"where it goes (1 worker, medians): solving in the worker {med('sweep1', 'solving_s') / n * 1e3:.0f} ms a "
          f"point against {med('loop', 'solving_s') / n * 1e3:.0f} ms in the loop; the rest of the sweep's wall time "
          f"{(med('sweep1', 'wall_s') - med('sweep1', 'solving_s')) / n * 1e3:.0f} ms a point, of the loop's "
          f"{(med('loop', 'wall_s') - med('loop', 'solving_s')) / n * 1e3:.0f} ms (its files); CPU: the workers "
          f"{med('sweep1', 'worker_cpu_s') / n * 1e3:.0f} ms a point, this process (client, scheduler, files) "
          f"{(med('sweep1', 'cpu_s') - med('sweep1', 'worker_cpu_s')) / n * 1e3:.0f} ms")
    print(json.dumps({"points": n, "intervals": args.intervals, "rounds": rounds}))


if __name__ == "__main__":
    main()
