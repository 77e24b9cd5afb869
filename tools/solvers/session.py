"""Stimulation sessions: a receding horizon over trains, on FMU state hand-over.

Why frames: a pulse slot of DingForceFatigue fires once (the FMU refuses to move a pulse that
has happened) and an instance holds nMax = 40 slots, so a session of hundreds of trains cannot
run in one instance. Each window of K trains therefore runs in its own frame (local t = 0)
of the same model with its states' start values exposed as parameters: a wrapper model
`DingForceFatigueFromState` (no equations, only `extends DingForceFatigue(A(start=A_start), ...)`),
generated from the Modelica package and compiled into build/fmus/session/. The hand-over
between frames copies the five states at the end of a train's rest (the Ca2+ transient of the
past pulses, exp(-rest/tau_c), is below 1e-13 there: the reader requires that rest).

Inside a window the FMU state is saved just before each pulse, so the derivative with
respect to an amplitude restores that state and runs only the rest of the window (central
differences, as in solvers/pulses.py); nothing is re-simulated from t = 0.

Per window: maximize A at the end of the window (least fatigue) subject to the hold task of
every train in it (F >= target at each check time), amplitudes in [0, 1], SLSQP. The first
train is applied, the state moves on, the next window starts warm from the previous one.
"""
from __future__ import annotations

import hashlib
import json
import shutil
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.optimize import minimize

from fatigue_opt import paths
from fatigue_opt.fmu_driver import FmuFile
from fatigue_opt.progress import Monitor
from fatigue_opt.session_problem import CHECK_LEAD, SessionProblem

STATES = ("CN", "F", "A", "Km", "tau1")
FATIGUE = ("A", "Km", "tau1")
WRAPPER = "DingForceFatigueFromState"
AMPLITUDE_STEP = 1e-6
MET_TOLERANCE = 1e-6  # relative: a train meets the task when min F >= target * (1 - this)
NO_PULSE = 1e-9  # an amplitude below this is no pulse: SLSQP leaves round-off (~1e-17) at the bound 0


# ----------------------------------------------------------------------------------------
# the model with settable start values


def start_parameter(state: str) -> str:
    return f"{state}_start"


def wrapper_source(base: FmuFile, rest: dict[str, float]) -> str:
    """Modelica text of the wrapper: start values of the states as parameters, the base
    model's tunable parameters still tunable (its vendor annotation names them)."""
    tunable = sorted({v.name.split("[")[0] for v in base.md.modelVariables if v.variability == "tunable"})
    lines = ["within MuscleFatigue;", f'model {WRAPPER} "DingForceFatigue started from a given state (generated '
                                         f'for sessions)"']
    for state in base.states:
        lines.append(f'  parameter Real {start_parameter(state)} = {float(rest[state])!r} "start value of {state}";')
    modifiers = ", ".join(f"{s}(start={start_parameter(s)})" for s in base.states)
    lines.append(f"  extends MuscleFatigue.DingForceFatigue({modifiers});")
    lines.append("  annotation(__FatigueOpt(tunable={" + ", ".join(f'"{t}"' for t in tunable) + "}));")
    lines.append(f"end {WRAPPER};")
    return "\n".join(lines) + "\n"


def rest_state(base: FmuFile, parameters: dict) -> dict[str, float]:
    """The base model's states at t = 0 (its start values) for these parameters."""
    instance = base.open("CS", 1e-10, 1.0, parameters, name="rest")
    try:
        return dict(zip(base.states, instance.get(*base.states)))
    finally:
        instance.close()


def session_fmu(fmu_dir: Path | None = None) -> Path:
    """The wrapper FMU (FMI 2.0), built once per version of the Modelica sources."""
    from fatigue_opt.build.build import build_fmu, source_digest
    from fatigue_opt.build.explicit import make_explicit
    from fatigue_opt.build.frontend import flatten_model, load_package

    fmu_dir = Path(fmu_dir or paths.fmu_dir())
    base = FmuFile(paths.fmu_path("DingForceFatigue", fmu_dir))
    try:
        source = wrapper_source(base, rest_state(base, {}))
    finally:
        base.close()
    out = fmu_dir / "session"
    target = out / "fmi2" / f"{WRAPPER}.fmu"
    digest = hashlib.sha256((source_digest(paths.MODELICA) + source).encode()).hexdigest()
    stamp = out / ".source-digest"
    if target.is_file() and stamp.is_file() and stamp.read_text() == digest:
        return target
    with tempfile.TemporaryDirectory(prefix="session_model_") as tmp:
        package = Path(tmp) / paths.MODELICA.name
        shutil.copytree(paths.MODELICA, package)
        (package / f"{WRAPPER}.mo").write_text(source)
        order = package / "package.order"
        order.write_text(order.read_text().rstrip("\n") + f"\n{WRAPPER}\n")
        flat = flatten_model(load_package(package), f"{paths.MODELICA.name}.{WRAPPER}")
        build_fmu(make_explicit(flat), WRAPPER, 2, out)
    stamp.write_text(digest)
    return target


# ----------------------------------------------------------------------------------------
# one window of trains in one frame


@dataclass
class WindowRun:
    checks: np.ndarray  # F at the check times, train by train (N)
    final: np.ndarray  # states at the end of the window
    train_ends: list  # states at the end of each train's rest


class Window:
    """K trains from a given state in one FMU frame: the check forces and final state as a
    function of the amplitudes, and their derivatives by checkpointed differences.

    `trains` lists (times, check_times) per train, train-local; train i starts at i * period.
    `start` is the state at t = 0 (None: the model's own start, for the base FMU)."""

    def __init__(self, fmu: FmuFile, problem: SessionProblem, trains: list, start: dict | None):
        self.file, self.problem = fmu, problem
        period = problem.period
        self.end = len(trains) * period
        self.times = np.concatenate([i * period + np.asarray(t, float) for i, (t, _) in enumerate(trains)])
        self.count = len(self.times)
        self.sizes = [len(t) for t, _ in trains]
        checks = [i * period + np.asarray(c, float) for i, (_, c) in enumerate(trains)]
        self.check_train = np.concatenate([[i] * len(c) for i, c in enumerate(checks)]).astype(int)
        capacity = sum(1 for name in fmu.variables if name.startswith("t_pulse["))
        if self.count > capacity:
            raise ValueError(f"a window of {self.count} pulses exceeds the FMU's {capacity} pulse slots")
        parameters = {**problem.parameters, "n": self.count,
                      **{f"t_pulse[{i + 1}]": float(t) for i, t in enumerate(self.times)},
                      **{f"t_pulse[{i + 1}]": self.end + 1.0 for i in range(self.count, capacity)}}
        if start is not None:
            parameters.update({start_parameter(s): float(start[s]) for s in STATES})
        self.cs = fmu.open("CS", problem.solver.tolerance, self.end, parameters, name="session")
        self.state_refs = self.cs.refs(list(STATES))
        self.force_ref = self.cs.refs(["F"])
        self.eta_refs = [self.cs.refs([f"eta[{i + 1}]"]) for i in range(self.count)]
        self.all_eta = self.cs.refs([f"eta[{i + 1}]" for i in range(self.count)])
        # stops: (time, pulse whose checkpoint this is or -1, check index or -1, train end or -1)
        stops = [(0.0 if i == 0 and t <= CHECK_LEAD else t - CHECK_LEAD, i, -1, -1) for i, t in enumerate(self.times)]
        stops += [(float(t), -1, k, -1) for k, t in enumerate(np.concatenate(checks))]
        stops += [((i + 1) * period, -1, -1, i) for i in range(len(trains))]
        self.stops = sorted(stops, key=lambda s: (s[0], -s[1]))
        self.pulse_stop = {s[1]: j for j, s in enumerate(self.stops) if s[1] >= 0}
        self.runs = 0

    def _run(self, amplitudes, from_pulse: int | None = None, base: WindowRun | None = None,
             checkpoints: list | None = None) -> WindowRun:
        cs = self.cs
        if from_pulse is None:
            cs.initialize()
            cs.set_real(self.all_eta, amplitudes)
            first, t = 0, 0.0
            checks, ends = np.empty(len(self.check_train)), []
        else:
            j = self.pulse_stop[from_pulse]
            state, t = checkpoints[from_pulse]
            cs.set_state(state)
            cs.set_real(self.eta_refs[from_pulse], [amplitudes[from_pulse]])
            first = j
            checks, ends = base.checks.copy(), list(base.train_ends)
        for j in range(first, len(self.stops)):
            at, pulse, check, train = self.stops[j]
            if at > t:
                cs.step(t, at - t)
                t = at
            if pulse >= 0 and checkpoints is not None and from_pulse is None:
                checkpoints.append((cs.get_state(), t))
            if check >= 0:
                checks[check] = cs.get_real(self.force_ref)[0]
            if train >= 0:
                state = cs.get_real(self.state_refs).copy()
                if train < len(ends):
                    ends[train] = state
                else:
                    ends.append(state)
        self.runs += 1
        return WindowRun(checks, cs.get_real(self.state_refs).copy(), ends)

    def evaluate(self, amplitudes) -> WindowRun:
        return self._run(np.asarray(amplitudes, float))

    def jacobian(self, amplitudes) -> tuple[WindowRun, np.ndarray, np.ndarray]:
        """The run, d(checks)/d(eta) (checks x pulses) and d(final state)/d(eta) (states x pulses)."""
        eta = np.asarray(amplitudes, float)
        checkpoints: list = []
        nominal = self._run(eta, checkpoints=checkpoints)
        d_checks = np.zeros((len(nominal.checks), self.count))
        d_final = np.zeros((len(STATES), self.count))
        try:
            for i in range(self.count):
                def at(value):
                    moved = eta.copy()
                    moved[i] = value
                    return self._run(moved, i, nominal, checkpoints)
                h = AMPLITUDE_STEP
                if eta[i] - h >= 0 and eta[i] + h <= 1:
                    up, down = at(eta[i] + h), at(eta[i] - h)
                    d_checks[:, i] = (up.checks - down.checks) / (2 * h)
                    d_final[:, i] = (up.final - down.final) / (2 * h)
                else:  # one-sided, second order, at a bound
                    sign = 1.0 if eta[i] + 2 * h <= 1 else -1.0
                    one, two = at(eta[i] + sign * h), at(eta[i] + 2 * sign * h)
                    d_checks[:, i] = sign * (-3 * nominal.checks + 4 * one.checks - two.checks) / (2 * h)
                    d_final[:, i] = sign * (-3 * nominal.final + 4 * one.final - two.final) / (2 * h)
        finally:
            for state, _ in checkpoints:
                self.cs.free_state(state)
        return nominal, d_checks, d_final

    def trajectory(self, amplitudes, samples_per_train: int = 400) -> dict[str, np.ndarray]:
        """F and the fatigue states on a grid over the window (pulse times and their left limits in it)."""
        from fatigue_opt.solvers.pulses import sample_times

        cs = self.cs
        cs.initialize()
        cs.set_real(self.all_eta, np.asarray(amplitudes, float))
        grid = sample_times(self.times, self.end, samples_per_train * len(self.sizes))
        refs = cs.refs(["F", "A", "Km", "tau1"])
        rows = [cs.get_real(refs).copy()]
        for a, b in zip(grid[:-1], grid[1:]):
            cs.step(a, b - a)
            rows.append(cs.get_real(refs).copy())
        values = np.array(rows)
        return {"time": grid, **{n: values[:, i] for i, n in enumerate(["F", "A", "Km", "tau1"])}}

    def close(self):
        self.cs.close()


def optimize_window(window: Window, problem: SessionProblem, start_amplitudes) -> tuple[np.ndarray, dict]:
    """SLSQP on one window: max A(end) subject to F(check) >= target. Returns the amplitudes
    and a summary (success, message, iterations, constraint violation)."""
    target = problem.force
    a_index = STATES.index("A")
    cache: dict = {}

    def evaluate(z):
        key = z.tobytes()
        if key not in cache:
            cache.clear()
            cache[key] = window.jacobian(np.clip(z, 0.0, 1.0))
        return cache[key]

    scale = 1.0 / 1000.0  # A is ~3000 N/s
    result = minimize(lambda z: -evaluate(z)[0].final[a_index] * scale, np.asarray(start_amplitudes, float),
                      jac=lambda z: -evaluate(z)[2][a_index] * scale, method="SLSQP",
                      bounds=[(0.0, 1.0)] * window.count,
                      constraints=[{"type": "ineq", "fun": lambda z: (evaluate(z)[0].checks - target) / target,
                                    "jac": lambda z: evaluate(z)[1] / target}],
                      options={"maxiter": problem.solver.max_iterations, "ftol": 1e-12})
    eta = np.clip(result.x, 0.0, 1.0)
    eta[eta < NO_PULSE] = 0.0  # counted as a pulse given (summary, raster) otherwise
    run = window.evaluate(eta)
    violation = float(max(0.0, (target - run.checks.min()) / target))
    return eta, {"success": bool(result.success), "message": str(result.message), "iterations": int(result.nit),
                 "violation": violation, "objective": float(run.final[a_index])}


# ----------------------------------------------------------------------------------------
# the session


@dataclass
class TrainResult:
    index: int
    start_time: float  # s, session time of the train's first pulse
    times: list  # s, train-local
    amplitudes: list
    checks: list  # N, F at the check times
    met: bool
    start_state: dict
    end_state: dict  # after the rest
    window: int  # trains in the window that chose it
    solver: dict = field(default_factory=dict)
    wall_time: float = 0.0

    def to_dict(self) -> dict:
        return dict(self.__dict__)


def met(checks, target: float) -> bool:
    return bool(np.min(checks) >= target * (1 - MET_TOLERANCE))


def receding_horizon(problem: SessionProblem, fmu: FmuFile, start: dict, monitor: Monitor | None = None,
                     done: list | None = None, on_train=None) -> list[TrainResult]:
    """Trains chosen by the receding horizon from `start` (or continued after `done`)."""
    monitor = monitor or Monitor()
    results = list(done or [])
    state = dict(results[-1].end_state) if results else dict(start)
    m = problem.count
    widest = problem.ahead(problem.trains) * m
    guess = np.ones(widest)
    if results:  # continue warm from the window that chose the last train done
        guess = _next_guess(np.array(results[-1].solver.get("window_amplitudes", results[-1].amplitudes)), m, widest)
    for index in range(len(results), problem.trains):
        if monitor.cancelled:
            break
        began = time.perf_counter()
        k = problem.ahead(problem.trains - index)
        z0 = np.concatenate([guess[m:], np.tile(guess[-m:], 1)])[: k * m] if index else guess[: k * m]
        if len(z0) < k * m:
            z0 = np.concatenate([z0, np.ones(k * m - len(z0))])
        # full amplitudes give the most force (the fatigue they add within one train is second
        # order): if they miss the task, no window can meet it, and SLSQP is not asked
        reach = _apply(problem, fmu, state, np.ones(m))
        if not met(reach.checks, problem.force):
            eta, info, k = np.ones(len(z0)), {"success": False, "message": "not optimized", "iterations": 0,
                                              "violation": float((problem.force - reach.checks.min()) / problem.force)}, 1
            if problem.out_of_reach == "rest":
                eta[:m] = 0.0
                info["note"] = "the task is out of reach from this state: the train is skipped (no pulse) to recover"
            else:
                info["note"] = "the task is out of reach from this state: full amplitudes applied"
        else:
            eta, info = _window_solve(problem, fmu, state, k, z0)
        if info["violation"] > MET_TOLERANCE and k > 1:  # a later train may make the window infeasible
            eta1, info1 = _window_solve(problem, fmu, state, 1, z0[:m])
            info1["window_note"] = f"the {k}-train window ended infeasible ({info['message']}); solved with 1 train"
            eta, info, k = np.concatenate([eta1, eta[m:]]), info1, 1
        if info["violation"] > MET_TOLERANCE and "note" not in info:  # SLSQP missed: full amplitude
            eta = np.concatenate([np.ones(m), eta[m:]])
            info["note"] = "the task is out of reach from this state: full amplitudes applied"
        info["window_amplitudes"] = eta.tolist()
        applied = _apply(problem, fmu, state, eta[:m])
        result = TrainResult(index=index, start_time=index * problem.period, times=list(problem.times),
                             amplitudes=eta[:m].tolist(), checks=applied.checks.tolist(),
                             met=met(applied.checks, problem.force), start_state=dict(state),
                             end_state=dict(zip(STATES, applied.train_ends[0].tolist())), window=k, solver=info,
                             wall_time=time.perf_counter() - began)
        results.append(result)
        state = result.end_state
        guess = _next_guess(eta, m, widest)
        monitor.iteration(f"{problem.name} train {index + 1}/{problem.trains} ({'meets' if result.met else 'misses'} "
                          f"the task, least F {min(result.checks):.6g} N, {result.wall_time:.2f} s)", index + 1,
                          result.end_state["A"], "N/s (A after the rest)")
        if on_train:
            on_train(results)
    return results


def _next_guess(eta: np.ndarray, m: int, widest: int) -> np.ndarray:
    """The window's amplitudes padded to the widest window by repeating its last train."""
    return eta if len(eta) >= widest else np.concatenate([eta, np.tile(eta[-m:], (widest - len(eta)) // m)])


def _window_solve(problem, fmu, state, k, z0):
    window = Window(fmu, problem, [(problem.times, problem.check_times())] * k, state)
    try:
        return optimize_window(window, problem, z0)
    finally:
        window.close()


def _apply(problem, fmu, state, amplitudes, times=None, checks=None) -> WindowRun:
    times = problem.times if times is None else times
    window = Window(fmu, problem, [(times, problem.check_times() if checks is None else checks)], state)
    try:
        return window.evaluate(amplitudes)
    finally:
        window.close()


def direct(problem: SessionProblem, base: FmuFile) -> tuple[np.ndarray, dict, WindowRun]:
    """All trains at once in one instance of the base model from t = 0 (no hand-over): the
    full-horizon optimum the receding horizon with K = all must reproduce."""
    window = Window(base, problem, [(problem.times, problem.check_times())] * problem.trains, None)
    try:
        eta, info = optimize_window(window, problem, np.ones(window.count))
        return eta, info, window.evaluate(eta)
    finally:
        window.close()


# ----------------------------------------------------------------------------------------
# baselines a clinician knows


def baseline_trains(problem: SessionProblem) -> dict[str, list[float]]:
    """Train-local pulse times (all amplitudes 1): constant 33 Hz, 33 Hz after a 5 ms doublet,
    and Bakir et al.'s best published train (Bocop, 8 pulses in 0.4 s) repeated every 0.4 s."""
    from fatigue_opt.studies.published import BAKIR_TRAINS

    on = problem.on
    constant = [j / 33.0 for j in range(int(np.floor(on * 33.0 - 1e-9)) + 1)]
    doublet = [0.0] + [0.005 + j / 33.0 for j in range(int(np.floor((on - 0.005) * 33.0 - 1e-9)) + 1)]
    bakir = BAKIR_TRAINS["Bocop (direct)"][0]
    repeated = [r * 0.4 + t for r in range(int(np.ceil(on / 0.4))) for t in bakir if r * 0.4 + t < on]
    return {"constant 33 Hz": constant, "33 Hz with initial doublet": doublet,
            "Bakir et al. optimal train repeated": repeated}


def check_times_for(problem: SessionProblem, times) -> list[float]:
    start, end = problem.window
    return [t - CHECK_LEAD for t in times if start <= t - CHECK_LEAD and t < end] + [end]


def run_fixed(problem: SessionProblem, fmu: FmuFile, start: dict, times, monitor: Monitor | None = None,
              label: str = "baseline") -> list[TrainResult]:
    """The session with the same train (amplitudes 1) every time."""
    monitor = monitor or Monitor()
    checks = check_times_for(problem, times)
    state, results = dict(start), []
    for index in range(problem.trains):
        if monitor.cancelled:
            break
        began = time.perf_counter()
        run = _apply(problem, fmu, state, np.ones(len(times)), times, checks)
        results.append(TrainResult(index=index, start_time=index * problem.period, times=list(times),
                                   amplitudes=[1.0] * len(times), checks=run.checks.tolist(),
                                   met=met(run.checks, problem.force), start_state=dict(state),
                                   end_state=dict(zip(STATES, run.train_ends[0].tolist())), window=1,
                                   wall_time=time.perf_counter() - began))
        state = results[-1].end_state
    return results


def summary(results: list[TrainResult], problem: SessionProblem) -> dict:
    """Trains meeting the task, pulses given (amplitude > 0), sum of amplitudes, final fatigue."""
    if not results:
        return {}
    end = results[-1].end_state
    return {"trains": len(results), "trains_met": int(sum(r.met for r in results)),
            "pulses": int(sum(np.count_nonzero(np.asarray(r.amplitudes) > 0) for r in results)),
            "amplitude_sum": float(sum(sum(r.amplitudes) for r in results)),
            "final_state": end, "A_loss": float(results[0].start_state["A"] - end["A"]),
            "first_miss": next((r.index + 1 for r in results if not r.met), None)}


def fingerprint(problem: SessionProblem) -> str:
    """What a saved session must match to be continued."""
    from dataclasses import asdict

    data = {k: v for k, v in asdict(problem).items() if k != "source"}
    return hashlib.sha256(json.dumps(data, sort_keys=True, default=str).encode()).hexdigest()


def train_from_dict(data: dict) -> TrainResult:
    return TrainResult(**data)


# ----------------------------------------------------------------------------------------
# a session run with its files: written train by train, continued by a rerun

FORMAT = "fatigue-opt session"


def _problem_dict(problem: SessionProblem) -> dict:
    from dataclasses import asdict

    return {**asdict(problem), "period": problem.period, "check_times": problem.check_times()}


def load_saved(out: Path, problem: SessionProblem) -> dict | None:
    """The saved session in `out` if it is of this problem (else None: it starts anew)."""
    path = Path(out) / "session.json"
    if not path.is_file():
        return None
    data = json.loads(path.read_text())
    if data.get("format") != FORMAT or data.get("fingerprint") != fingerprint(problem):
        return None
    return data


def solve_session_to(problem: SessionProblem, out: Path, fmu_dir: Path | None = None,
                     monitor: Monitor | None = None, say=lambda s: None, certify: bool = False) -> dict:
    """Baselines, then the receding horizon train by train; DIR/session.json is rewritten
    atomically after each train, so Ctrl-C keeps the trains done and a rerun continues."""
    from fatigue_opt.fmu_driver import sha256
    from fatigue_opt.results import _plain, versions, write_files

    monitor = monitor or Monitor()
    out = Path(out)
    base_path = paths.fmu_path("DingForceFatigue", fmu_dir)
    wrapper_path = session_fmu(fmu_dir)
    saved = load_saved(out, problem)
    fmu, base = FmuFile(wrapper_path), FmuFile(base_path)
    try:
        start = rest_state(base, problem.parameters)
        data = saved or {"format": FORMAT, "fingerprint": fingerprint(problem), "problem": _problem_dict(problem),
                         "fmu": {"wrapper": str(wrapper_path), "wrapper_sha256": sha256(wrapper_path),
                                 "base": str(base_path), "base_sha256": sha256(base_path)},
                         "versions": versions(), "start_state": start, "baselines": {}, "trains": [],
                         "status": "running"}
        if saved:
            say(f"continuing {out / 'session.json'}: {len(saved['trains'])} of {problem.trains} trains done")

        def write():
            data["summary"] = summary([train_from_dict(t) for t in data["trains"]], problem)
            write_files(out, {"session.json": json.dumps(_plain(data), indent=1)})

        for name, times in baseline_trains(problem).items():
            if name in data["baselines"] or monitor.cancelled:
                continue
            began = time.perf_counter()
            trains = run_fixed(problem, fmu, start, times, monitor)
            if len(trains) < problem.trains:
                break
            data["baselines"][name] = {"times": times, "trains": [t.to_dict() for t in trains],
                                       "summary": summary(trains, problem), "wall_time": time.perf_counter() - began}
            say(f"baseline {name}: {data['baselines'][name]['summary']['trains_met']}/{problem.trains} trains meet "
                f"the task, A at the end {trains[-1].end_state['A']:.6g} N/s")
        write()
        began = time.perf_counter()

        def on_train(results):
            if certify:  # the adjoint module's conditions on the window that chose the train
                from fatigue_opt.certify.session import certify_train

                last = results[-1]
                last.solver["certificate"] = (certify_train(problem, last.to_dict(), fmu) if last.window == 1 else
                                              {"verdict": "not run", "reason": f"chosen in a {last.window}-train "
                                                                               f"window; certified are 1-train windows"})
                say(f"train {last.index + 1}: certificate {last.solver['certificate']['verdict']}")
            data["trains"] = [r.to_dict() for r in results]
            data["wall_time_trains"] = data.get("wall_time_trains", 0.0) + results[-1].wall_time
            write()

        done = [train_from_dict(t) for t in data["trains"]]
        results = receding_horizon(problem, fmu, start, monitor, done, on_train)
        data["status"] = "complete" if len(results) == problem.trains else "cancelled"
        data["wall_time_last_run"] = time.perf_counter() - began
        write()
        return data
    finally:
        fmu.close()
        base.close()
