"""The pulse-train optimizer on the problems of Bakir et al."""
from __future__ import annotations

import threading

import numpy as np
import pytest

import reference_models as ref
from fatigue_opt import paths
from fatigue_opt.api import solve
from fatigue_opt.fmu_driver import FmuError
from fatigue_opt.problems import load_problem
from fatigue_opt.studies.published import BAKIR_BEST


def test_pulse_times_reach_the_best_published_force(bakir_run):
    data = bakir_run.results["pulse times"]
    times, amps = data["pulses"]["times"], data["pulses"]["amplitudes"]
    assert data["status"] == "converged" and amps == [1.0] * 8
    # re-simulated by the independent reference integration, not by the optimizer's FMU
    force = ref.ding(times, amps, 0.4, np.array([0.4]))[0, 1]
    assert force >= BAKIR_BEST
    assert force == pytest.approx(data["final_state"]["F"], rel=1e-8)


def test_returned_trains_respect_the_constraints(bakir_run):
    for name in ("pulse times", "pulse times and amplitudes", "times, fatigue-aware"):
        data = bakir_run.results[name]
        times = np.array(data["pulses"]["times"])
        gaps = np.diff(np.append(times, 0.4))
        assert times[0] == 0.0 and gaps.min() >= 0.010 - 1e-9, name
        assert all(0.0 <= a <= 1.0 for a in data["pulses"]["amplitudes"])


def test_full_amplitudes_are_optimal_for_the_initial_train(bakir_run):
    data = bakir_run.results["pulse amplitudes"]
    assert data["pulses"]["amplitudes"] == pytest.approx([1.0] * 8)
    assert round(data["objective"], 2) == 292.57


def test_times_and_amplitudes_together_reach_the_times_optimum(bakir_run):
    both, times = bakir_run.results["pulse times and amplitudes"], bakir_run.results["pulse times"]
    assert both["objective"] >= times["objective"] - 1e-6


def test_fatigue_aware_variant_trades_force_for_fatigue(bakir_run):
    fatigue, force = bakir_run.results["times, fatigue-aware"], bakir_run.results["pulse times"]
    assert fatigue["final_state"]["A"] > force["final_state"]["A"]  # less fatigue of A
    assert fatigue["final_state"]["F"] < force["final_state"]["F"]


def test_multistart_is_deterministic_and_reports_every_start(fmu_dir):
    problem = load_problem(paths.PROBLEMS / "bakir_times.toml")
    first, second = solve(problem, fmu_dir), solve(problem, fmu_dir)
    assert first.pulses == second.pulses and first.objective == second.objective
    assert len(first.solver["start_objectives"]) == problem.solver.starts


def _solve_on(processes: int, problem, fmu_dir, monkeypatch, monitor=None):
    from fatigue_opt.solvers import pulses

    monkeypatch.setattr(pulses, "start_workers", lambda starts: min(starts, processes))
    return solve(problem, fmu_dir, monitor)


def test_the_starts_on_two_processes_give_the_train_of_one(fmu_dir, monkeypatch):
    from fatigue_opt.progress import Monitor

    problem = load_problem(paths.PROBLEMS / "bakir_times.toml")
    heard = {1: [], 2: []}
    one, two = (_solve_on(k, problem, fmu_dir, monkeypatch, Monitor(on_iteration=lambda i, j, k=k: heard[k].append(j)))
                for k in (1, 2))
    assert one.solver["start_processes"] == 1 and two.solver["start_processes"] == 2
    # bit for bit: each start begins from the same state of the shooting, wherever it runs
    assert one.pulses == two.pulses and one.objective == two.objective and one.history == two.history
    for key in ("start_objectives", "iterations", "best_start", "fmu_evaluations"):
        assert one.solver[key] == two.solver[key], key
    # every iteration reaches the monitor (from two processes in the order they come)
    assert heard[1] == one.history and sorted(heard[2]) == sorted(two.history)


def _cpu_ticks(pid: int) -> int:
    """The CPU time a process has used, in clock ticks (utime + stime of /proc/PID/stat)."""
    fields = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()
    return int(fields[11]) + int(fields[12])


def test_the_start_process_is_kept_for_the_next_multi_starts_and_each_gives_the_train_of_one(fmu_dir, monkeypatch):
    """The start process forked at the first multi-start runs starts of the next ones: of the
    same problem on its copy of the first shooting, of another problem (another count) on a
    shooting it opens itself; every solve gives the train of one process."""
    from dataclasses import replace

    from fatigue_opt.solvers import pulses

    problem = load_problem(paths.PROBLEMS / "bakir_times.toml")
    other = replace(problem, count=6, t_final=0.3, times=None)
    alone = {name: _solve_on(1, p, fmu_dir, monkeypatch) for name, p in (("8", problem), ("6", other))}
    pid, ticks = None, 0
    for name, p in (("8", problem), ("8", problem), ("6", other), ("8", problem)):
        two = _solve_on(2, p, fmu_dir, monkeypatch)
        assert two.solver["start_processes"] == 2
        assert two.pulses == alone[name].pulses and two.objective == alone[name].objective
        assert two.history == alone[name].history and two.solver["fmu_evaluations"] == alone[name].solver[
            "fmu_evaluations"]
        (kept,) = pulses._Kept.processes
        assert kept.process.is_alive() and kept.process.pid == (pid or kept.process.pid)
        pid, before, ticks = kept.process.pid, ticks, _cpu_ticks(kept.process.pid)
        assert ticks > before  # it ran starts of this solve (each takes 15-50 ms of CPU)


def test_a_multi_start_while_another_thread_s_has_the_start_processes_runs_on_this_one(fmu_dir, monkeypatch):
    from fatigue_opt.solvers import pulses

    problem = load_problem(paths.PROBLEMS / "bakir_times.toml")
    alone = _solve_on(1, problem, fmu_dir, monkeypatch)
    taken, release = threading.Event(), threading.Event()

    def another_multi_start():  # holds them as a multi-start of that thread would
        with pulses._Kept.lock:
            taken.set()
            release.wait(60)

    other = threading.Thread(target=another_multi_start)
    other.start()
    try:
        taken.wait(60)
        here = _solve_on(2, problem, fmu_dir, monkeypatch)
    finally:
        release.set()
        other.join()
    assert here.solver["start_processes"] == 1 and not pulses._Kept.processes
    assert here.pulses == alone.pulses and here.objective == alone.objective and here.history == alone.history


def test_a_solve_inside_a_progress_callback_runs_on_its_own_process_and_both_are_right(fmu_dir, monkeypatch):
    """The inner multi-start must not take the start processes the outer one is using."""
    from dataclasses import replace

    from fatigue_opt.progress import Monitor

    problem = load_problem(paths.PROBLEMS / "bakir_times.toml")
    six = replace(problem, count=6, t_final=0.3, times=None)
    alone, alone_six = _solve_on(1, problem, fmu_dir, monkeypatch), _solve_on(1, six, fmu_dir, monkeypatch)
    inner = []

    def solve_once(i, j):
        if i == 3 and not inner:
            inner.append(solve(six, fmu_dir))

    outer = _solve_on(2, problem, fmu_dir, monkeypatch, Monitor(on_iteration=solve_once))
    assert inner[0].solver["start_processes"] == 1 and outer.solver["start_processes"] == 2
    assert inner[0].pulses == alone_six.pulses and inner[0].objective == alone_six.objective
    assert outer.pulses == alone.pulses and outer.objective == alone.objective and outer.history == alone.history


def _objective_in_a_forked_child(problem, fmu_dir) -> float:
    return solve(problem, fmu_dir).objective


def test_a_process_forked_from_one_that_keeps_start_processes_solves_on_its_own(fmu_dir, monkeypatch):
    """A user's fork child inherits the record of its parent's start processes, not the processes."""
    import concurrent.futures
    import multiprocessing

    problem = load_problem(paths.PROBLEMS / "bakir_times.toml")
    kept = _solve_on(2, problem, fmu_dir, monkeypatch)
    with concurrent.futures.ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("fork")) as pool:
        assert pool.submit(_objective_in_a_forked_child, problem, fmu_dir).result(timeout=300) == kept.objective


def test_a_problem_holding_an_array_is_run_by_the_start_processes(fmu_dir, monkeypatch):
    from dataclasses import replace

    problem = load_problem(paths.PROBLEMS / "bakir_times.toml")
    problem = replace(problem, times=np.array(problem.times))  # the starting train, as an array
    alone = _solve_on(1, problem, fmu_dir, monkeypatch)
    for _ in range(2):  # on the first shooting's copy, then on its own (the problem is another object)
        two = _solve_on(2, problem, fmu_dir, monkeypatch)
        assert two.pulses == alone.pulses and two.objective == alone.objective and two.history == alone.history


def test_a_start_process_leaves_its_starts_to_this_one_when_the_fmu_file_changed_after_this_one_opened_it(
        fmu_dir, monkeypatch, tmp_path):
    """As when a rebuild in another terminal replaces the FMU while a solve runs: the start
    process would open another file than this process's."""
    import os
    import shutil
    import zipfile
    from dataclasses import replace

    from fatigue_opt.solvers import pulses

    path = tmp_path / "fmus" / "fmi2" / "DingForceFatigue.fmu"
    path.parent.mkdir(parents=True)
    shutil.copy(fmu_dir / "fmi2" / "DingForceFatigue.fmu", path)
    rebuilt = tmp_path / "rebuilt.fmu"  # another file (the same model, for the test's comparison)
    shutil.copy(path, rebuilt)
    with zipfile.ZipFile(rebuilt, "a") as archive:
        archive.writestr("documentation/build.txt", "another build")
    ran = tmp_path / "pids of the starts"
    real_start = pulses._one_start

    def start(*args):
        with open(ran, "a") as f:
            f.write(f"{os.getpid()}\n")
        return real_start(*args)

    monkeypatch.setattr(pulses, "_one_start", start)  # before the fork: the start process has it too
    problem = load_problem(paths.PROBLEMS / "bakir_times.toml")
    six = replace(problem, count=6, t_final=0.3, times=None)
    alone = _solve_on(1, six, tmp_path / "fmus", monkeypatch)
    _solve_on(2, problem, tmp_path / "fmus", monkeypatch)
    (kept,) = pulses._Kept.processes
    real_open = pulses.PulseSteps.open

    def open_then_replaced(self, file, problem):
        shooting = real_open(self, file, problem)
        shutil.copy(rebuilt, path)
        return shooting

    monkeypatch.setattr(pulses.PulseSteps, "open", open_then_replaced)
    ran.write_text("")
    two = _solve_on(2, six, tmp_path / "fmus", monkeypatch)
    assert ran.read_text().split() == [str(os.getpid())] * len(two.solver["start_objectives"])
    assert kept.process.is_alive()
    assert two.pulses == alone.pulses and two.objective == alone.objective and two.history == alone.history


def test_blas_stays_on_one_thread_while_start_processes_are_kept_whatever_other_threads_hold(fmu_dir, monkeypatch):
    """Another thread's limit spanning the first multi-start: nested threadpoolctl limits took it
    for the original, lifted the limit while the processes were kept and left one thread after."""
    from threadpoolctl import threadpool_info

    from fatigue_opt.solvers import pulses
    from fatigue_opt.solvers.blas import one_blas_thread

    def blas_threads():
        return [pool["num_threads"] for pool in threadpool_info() if pool["user_api"] == "blas"]

    before = blas_threads()
    with one_blas_thread():  # as another thread's solve would
        _solve_on(2, load_problem(paths.PROBLEMS / "bakir_times.toml"), fmu_dir, monkeypatch)
    assert pulses._Kept.processes and set(blas_threads()) == {1}
    pulses.end_start_processes()
    assert blas_threads() == before


def test_the_process_keeping_start_processes_runs_blas_on_one_thread_until_it_ends_them(fmu_dir, monkeypatch):
    from threadpoolctl import threadpool_info

    from fatigue_opt.solvers import pulses

    def blas_threads():
        return [pool["num_threads"] for pool in threadpool_info() if pool["user_api"] == "blas"]

    before = blas_threads()
    _solve_on(2, load_problem(paths.PROBLEMS / "bakir_times.toml"), fmu_dir, monkeypatch)
    assert pulses._Kept.processes and set(blas_threads()) == {1}
    pulses.end_start_processes()
    assert blas_threads() == before and not pulses._Kept.processes


def test_cancel_ends_the_start_processes_and_keeps_the_finished_starts(fmu_dir, monkeypatch):
    import multiprocessing

    from fatigue_opt.progress import Monitor

    problem = load_problem(paths.PROBLEMS / "bakir_times.toml")
    monitor = Monitor(on_iteration=lambda i, j: i >= 40 and monitor.cancel())  # two starts take about 28
    cancelled = _solve_on(2, problem, fmu_dir, monkeypatch, monitor)
    assert cancelled.status == "cancelled"
    assert cancelled.solver["starts_finished"] < problem.solver.starts
    assert multiprocessing.active_children() == []
    # what it kept is a finished start's train, simulated again to its J
    again = solve(problem, fmu_dir, strategy=(cancelled.pulses["times"], cancelled.pulses["amplitudes"]))
    assert again.objective == pytest.approx(cancelled.objective, rel=1e-12)


def test_cancel_is_heard_while_a_start_process_sends_faster_than_the_monitor_hears(fmu_dir, monkeypatch):
    """A monitor that takes 5 ms an iteration (the desktop tool's, while its window draws)
    against a child that sends one every 1-2 ms: reading the child's messages until its pipe
    was empty kept this process there, Cancel unheard, until the child had run every start."""
    import multiprocessing
    import time

    from fatigue_opt.progress import Monitor

    def slow(i, j):
        time.sleep(0.005)
        if i >= 3:
            monitor.cancel()

    monitor = Monitor(on_iteration=slow)
    problem = load_problem(paths.PROBLEMS / "bakir_times.toml")
    cancelled = _solve_on(2, problem, fmu_dir, monkeypatch, monitor)
    assert cancelled.status == "cancelled"
    assert cancelled.solver["starts_finished"] < problem.solver.starts
    assert multiprocessing.active_children() == []


def _in_the_child(monkeypatch, action):
    """Each start a forked child takes first runs `action()`, while this process is in its own."""
    import os

    from fatigue_opt.solvers import pulses

    real, parent = pulses._one_start, os.getpid()

    def start(*args):
        if os.getpid() != parent:
            action()
        return real(*args)

    monkeypatch.setattr(pulses, "_one_start", start)


def _wait_for(condition, seconds: float = 30.0):
    """Until condition() holds, or for `seconds` (the test's assertions then say what failed)."""
    import time

    deadline = time.monotonic() + seconds
    while not condition() and time.monotonic() < deadline:
        time.sleep(0.01)


def test_cancel_keeps_a_start_a_process_finished_before_this_one_heard_of_it(fmu_dir, monkeypatch, tmp_path):
    """The child finishes one start and waits before its next; this process cancels at its own
    first iteration, once the child's result is in the pipe, unread: it is kept with this
    process's own start, and the child ends."""
    import multiprocessing
    import time

    from fatigue_opt.progress import Monitor

    sent, taken = tmp_path / "the child has sent its first start", []

    def wait_before_the_second_start():
        taken.append(1)  # (in the child's memory)
        if len(taken) == 2:
            sent.touch()
            time.sleep(60)

    def cancel_once_sent(i, j):
        _wait_for(sent.exists)
        monitor.cancel()

    _in_the_child(monkeypatch, wait_before_the_second_start)
    monitor = Monitor(on_iteration=cancel_once_sent)
    problem = load_problem(paths.PROBLEMS / "bakir_times.toml")
    cancelled = _solve_on(2, problem, fmu_dir, monkeypatch, monitor)
    assert sent.exists()
    assert cancelled.status == "cancelled" and cancelled.solver["starts_finished"] == 2
    assert cancelled.objective == max(cancelled.solver["start_objectives"])
    assert multiprocessing.active_children() == []


def test_a_start_process_s_failure_heard_after_a_cancel_is_on_record_not_raised(fmu_dir, monkeypatch):
    """The child finishes one start, fails in its next and ends; this process cancels at its own
    first iteration, before it has read any of that: the run ends cancelled with the two starts
    it kept, the failure among its failed starts (raised, it would lose what the run kept)."""
    import multiprocessing

    from fatigue_opt.progress import Monitor

    taken = []

    def fail_in_the_second_start():
        taken.append(1)  # (in the child's memory)
        if len(taken) == 2:
            raise ValueError("the second start went wrong")

    def cancel_once_the_child_has_ended(i, j):
        _wait_for(lambda: not multiprocessing.active_children())
        monitor.cancel()

    _in_the_child(monkeypatch, fail_in_the_second_start)
    monitor = Monitor(on_iteration=cancel_once_the_child_has_ended)
    cancelled = _solve_on(2, load_problem(paths.PROBLEMS / "bakir_times.toml"), fmu_dir, monkeypatch, monitor)
    assert cancelled.status == "cancelled" and cancelled.solver["starts_finished"] == 2
    (failure,) = cancelled.solver["failed_starts"]
    assert "heard after the Cancel" in failure and "the second start went wrong" in failure


class _HoldsALock(Exception):
    """An exception that cannot travel between processes: a lock does not pickle. (One whose
    __init__ does not match its args can, where tblib's pickling is installed, as distributed
    installs it for the exception classes defined by then.)"""

    def __init__(self, text):
        super().__init__(text)
        self.lock = threading.Lock()


@pytest.mark.parametrize("error, raised, text", [
    (lambda: ValueError("start went wrong"), ValueError, "start went wrong"),
    # what this process's own start would take for its own failure: it must not
    (lambda: FmuError("the child's FMU refused"), FmuError, "the child's FMU refused"),
    (lambda: _HoldsALock("held"), RuntimeError, r"a start process failed: _HoldsALock\('held'\)"),
])
def test_an_error_in_a_start_process_reaches_the_caller_as_it_is_and_leaves_no_process(fmu_dir, monkeypatch, error,
                                                                                        raised, text):
    import multiprocessing

    def fail():
        raise error()

    _in_the_child(monkeypatch, fail)
    with pytest.raises(raised, match=text):
        _solve_on(2, load_problem(paths.PROBLEMS / "bakir_times.toml"), fmu_dir, monkeypatch)
    assert multiprocessing.active_children() == []


def test_a_start_process_that_dies_is_an_error_not_a_missing_start(fmu_dir, monkeypatch):
    import multiprocessing
    import os

    _in_the_child(monkeypatch, lambda: os._exit(3))  # as if the system had killed the child in its first start
    with pytest.raises(RuntimeError, match=r"a start process ended without its start's result \(exit codes \[3\]\)"):
        _solve_on(2, load_problem(paths.PROBLEMS / "bakir_times.toml"), fmu_dir, monkeypatch)
    assert multiprocessing.active_children() == []


def test_cancel_ends_a_start_process_in_the_middle_of_its_start(fmu_dir, monkeypatch):
    import multiprocessing
    import time

    from fatigue_opt.progress import Monitor

    _in_the_child(monkeypatch, lambda: time.sleep(60))  # it would hold the cancel up a minute if it were awaited
    monitor = Monitor(on_iteration=lambda i, j: monitor.cancel())
    started = time.monotonic()
    cancelled = _solve_on(2, load_problem(paths.PROBLEMS / "bakir_times.toml"), fmu_dir, monkeypatch, monitor)
    assert time.monotonic() - started < 30
    # kept: this process's start, stopped at its first iteration (the child's never came)
    assert cancelled.status == "cancelled" and cancelled.solver["starts_finished"] == 1
    assert multiprocessing.active_children() == []
