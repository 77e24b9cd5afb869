"""`fatigue-opt check DIR/session.json`: a saved session re-verified without trusting its numbers.

From the model's start values (the Modelica source, not the file), every train is integrated
again on the certificate's path (certify.session.replay: CasADi + CVODES, not the FMU), and the
state handed to the next train is the recomputed one. Against that chain:
- the hand-over: each train's stored start state is the recomputed end of the previous one
  (train 1: the model's rest state); its stored end state and forces at the check times are
  what its pulses give from there; its pulse times are the problem's grid;
- the task: every train meets it, or the file says it was out of reach and full amplitudes
  miss it from the recomputed state;
- the look-ahead: the window that chose each train has as many trains as the problem prescribes
  (problem.ahead of the trains left; one for a train out of reach, where no window is solved);
- optimality: the window that chose each train is certified again (certify_window: KKT on the
  adjoint path) from the recomputed state;
- the baselines: the clinician's trains (amplitude 1), one per train of the problem (a baseline
  is stored only once it has run the whole session), replayed the same way;
- the summary: recomputed from the trains.
Each failing condition names the first train and the quantity that differs."""
from __future__ import annotations

import math
from dataclasses import fields
from pathlib import Path

import numpy as np

from fatigue_opt import paths
from fatigue_opt.certify.conditions import CertificateError, condition, verdict
from fatigue_opt.certify.session import REPLAY_TOLERANCE, certify_window, replay, rest_state
from fatigue_opt.certify.symbolic import symbolic_model
from fatigue_opt.problems import SolverOptions
from fatigue_opt.session_problem import MIN_REST, SessionProblem
from fatigue_opt.solvers.session import FORMAT, baseline_trains, check_times_for, fingerprint, met, summary, \
    train_from_dict

GRID_TOLERANCE = 1e-12  # s: a stored pulse time against the problem's grid
UNITS = {"CN": "1", "F": "N", "A": "N/s", "Km": "1", "tau1": "s"}
TRAIN_KEYS = ("index", "times", "amplitudes", "checks", "met", "start_state", "end_state", "window", "solver")


def is_session(data) -> bool:
    return isinstance(data, dict) and data.get("format") == FORMAT


def saved_problem(data: dict, source: str) -> SessionProblem:
    """The SessionProblem the file stores (CertificateError if it cannot be one)."""
    stored = data.get("problem")
    names = {f.name for f in fields(SessionProblem)} - {"source"}
    if not isinstance(stored, dict) or not names <= set(stored):
        raise CertificateError(f"{source}: problem: expected the session problem's fields "
                               f"{', '.join(sorted(names))}; is this a fatigue-opt session file?")
    try:
        values = {n: stored[n] for n in names}
        values.update(times=tuple(float(t) for t in stored["times"]), window=tuple(stored["window"]),
                      optimize=tuple(stored["optimize"]), solver=SolverOptions(**stored["solver"]))
        problem = SessionProblem(**values, source=source)
        counts = (problem.trains, problem.trains_ahead)  # the baselines and windows are held to them
        if not (problem.rest >= MIN_REST and problem.count >= 1 and 0 <= problem.window[0] < problem.window[1]
                and all(isinstance(n, int) and not isinstance(n, bool) for n in counts)
                and problem.trains >= 1 and problem.trains_ahead >= 0):
            raise ValueError(f"rest {problem.rest} s (at least {MIN_REST} s), {problem.count} pulses, "
                             f"window {problem.window}, trains {problem.trains!r} (an integer >= 1), "
                             f"trains_ahead {problem.trains_ahead!r} (an integer >= 0)")
    except (TypeError, ValueError, KeyError) as exc:
        raise CertificateError(f"{source}: problem: not a session problem ({str(exc)[:200]})") from None
    return problem


def _state(value, where: str, names) -> np.ndarray:
    if not isinstance(value, dict) or set(value) != set(names):
        raise CertificateError(f"{where}: expected the states {', '.join(names)}, got {str(value)[:120]}")
    return np.array([_number(value[n], f"{where}.{n}") for n in names])


def _number(value, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise CertificateError(f"{where}: expected a finite number, got {str(value)[:60]}")
    return float(value)


def _numbers(value, count: int, where: str) -> np.ndarray:
    if not isinstance(value, list) or len(value) != count:
        raise CertificateError(f"{where}: expected a list of {count} numbers, got {str(value)[:120]}")
    return np.array([_number(v, f"{where}[{i}]") for i, v in enumerate(value)])


class _Worst:
    """The largest residual of one quantity over the trains, with the words that name it."""

    def __init__(self):
        self.residual, self.where = 0.0, "none"

    def add(self, residual: float, where: str):
        if residual > self.residual or (not math.isfinite(residual)):
            self.residual, self.where = residual, where


def _chain(sm, problem: SessionProblem, trains: list, times_of, label: str):
    """Replay `trains` (stored dicts) from the rest state, each from the recomputed end of the
    previous. Returns per train (recomputed start, states at the check times, end) and the
    stored arrays, after checking their shapes."""
    names = sm.states
    x = rest_state(sm, problem)
    chain = []
    for k, train in enumerate(trains):
        where = f"{label} train {k + 1}"
        if not isinstance(train, dict) or any(key not in train for key in TRAIN_KEYS):
            raise CertificateError(f"{where}: expected a train with {', '.join(TRAIN_KEYS)}")
        if train["index"] != k:
            raise CertificateError(f"{where}: index is {str(train['index'])[:20]}, expected {k}")
        times = _numbers(train["times"], len(times_of(k)), f"{where}: times")
        eta = _numbers(train["amplitudes"], len(times), f"{where}: amplitudes")
        if np.any(np.diff(times) < 0) or times[0] < 0:
            raise CertificateError(f"{where}: times: expected nondecreasing times >= 0 s")
        stored = {"start": _state(train["start_state"], f"{where}: start_state", names),
                  "end": _state(train["end_state"], f"{where}: end_state", names),
                  "times": times, "amplitudes": eta}
        at = check_times_for(problem, times_of(k))
        stored["checks"] = _numbers(train["checks"], len(at), f"{where}: checks")
        states = replay(sm, problem, times, np.clip(eta, 0.0, 1.0), x, at + [problem.period])
        chain.append({"start": x, "checks": states[:-1], "end": states[-1], "at": at, "stored": stored})
        x = states[-1]
    return chain


def _reproduced(sm, problem, chains: dict[str, list], scale: np.ndarray, grids: dict) -> list[dict]:
    """Grid, hand-over, end states and forces of every chain against the stored numbers."""
    grid, hand, end, force, flags = _Worst(), _Worst(), _Worst(), _Worst(), _Worst()
    F = sm.states.index("F")
    for label, chain in chains.items():
        for k, c in enumerate(chain):
            s, where = c["stored"], f"{label} train {k + 1}"
            moved = np.abs(s["times"] - grids[label](k))
            j = int(np.argmax(moved))
            grid.add(float(moved[j]), f"{where}: pulse {j + 1} at {s['times'][j]:.9g} s, the grid puts it at "
                                      f"{grids[label](k)[j]:.9g} s")
            for key, worst, what in (("start", hand, "start state (the state handed over)"),
                                     ("end", end, "end state (after the rest)")):
                diff = np.abs(s[key] - c[key]) / scale
                i = int(np.argmax(diff))
                worst.add(float(diff[i]), f"{where}: {what} {sm.states[i]} stored {s[key][i]:.9g} "
                                          f"{UNITS.get(sm.states[i], '')}, recomputed {c[key][i]:.9g} "
                                          f"{UNITS.get(sm.states[i], '')}")
            diff = np.abs(s["checks"] - c["checks"][:, F]) / scale[F]
            i = int(np.argmax(diff))
            force.add(float(diff[i]), f"{where}: F at t = {c['at'][i]:.6g} s stored {s['checks'][i]:.9g} N, "
                                      f"recomputed {c['checks'][i, F]:.9g} N")
    return [condition("pulse times on the problem's grid", grid.where, grid.residual, GRID_TOLERANCE, "s"),
            condition("hand-over: each train starts where the previous one ended",
                      f"largest difference relative to the state's range over the session: {hand.where}",
                      hand.residual, REPLAY_TOLERANCE, "relative"),
            condition("stored end states reproduced",
                      f"largest difference relative to the state's range over the session: {end.where}",
                      end.residual, REPLAY_TOLERANCE, "relative"),
            condition("stored forces reproduced", f"largest difference relative to the range of F: {force.where}",
                      force.residual, REPLAY_TOLERANCE, "relative")]


def _task(sm, problem, trains: list, chain: list) -> list[dict]:
    """Each train meets the task (its `met` flag true), or is out of reach: full amplitudes miss
    it from the recomputed state and the train is what out_of_reach says (all 1 or all 0)."""
    F, target = sm.states.index("F"), problem.force
    flag, task = _Worst(), _Worst()
    for k, (train, c) in enumerate(zip(trains, chain)):
        recomputed = met(c["checks"][:, F], target)
        if bool(train["met"]) != recomputed:
            flag.add(1.0, f"train {k + 1}: met is {train['met']}, the recomputed forces say {recomputed} "
                          f"(least F {c['checks'][:, F].min():.9g} N, target {target:g} N)")
        if recomputed:
            continue
        full = replay(sm, problem, problem.times, np.ones(problem.count), c["start"], problem.check_times())[:, F]
        policy = 1.0 if problem.out_of_reach == "full" else 0.0
        shortfall = (target - c["checks"][:, F].min()) / target
        if met(full, target):
            task.add(shortfall, f"train {k + 1} misses the task (least F {c['checks'][:, F].min():.9g} N < "
                                f"{target:g} N) although full amplitudes meet it from its state")
        elif np.any(c["stored"]["amplitudes"] != policy):
            task.add(shortfall, f"train {k + 1}: out of reach, so expected every amplitude {policy:g} "
                                f"(out_of_reach = {problem.out_of_reach}), got {c['stored']['amplitudes'].tolist()}")
    return [condition("met flags agree with the recomputed forces", flag.where, flag.residual, 0.0),
            condition("every train meets the task or it is out of reach", task.where, task.residual, 0.0,
                      "relative")]


def _look_ahead(sm, problem, trains: list, chain: list) -> dict:
    """Each train's window against the problem's look-ahead (a file relabelled to another
    trains_ahead, its fingerprint recomputed, has certifiable windows of the old one); a train
    out of reach (recomputed) had none: one train. The solver's fall-back to one train when
    the prescribed window ended infeasible fails too: that infeasibility is not certified, so
    its note would excuse any relabelled window."""
    wrong = _Worst()
    for k, (train, c) in enumerate(zip(trains, chain)):
        size, where = train["window"], f"session train {k + 1}: window"
        if not isinstance(size, int) or isinstance(size, bool):
            raise CertificateError(f"{where}: expected a count of trains, got {str(size)[:20]}")
        left = problem.trains - k
        if met(c["checks"][:, sm.states.index("F")], problem.force):
            expected, why = problem.ahead(left), (f"problem.trains_ahead = {problem.trains_ahead}"
                                                  f"{' (all)' if problem.trains_ahead == 0 else ''}, "
                                                  f"{left} trains left")
        else:
            expected, why = 1, "out of reach: no window is solved"
        if size != expected:
            note = train["solver"].get("window_note") if isinstance(train["solver"], dict) else None
            wrong.add(1.0, f"{where} {size}, expected {expected} train{'s' * (expected != 1)} ({why})"
                           + (f"; solver.window_note: {str(note)[:120]}" if note else ""))
    return condition("each train chosen by a window of the problem's look-ahead", wrong.where, wrong.residual, 0.0)


def _optimality(sm, problem, trains: list, chain: list, fmu) -> tuple[list[dict], list[dict]]:
    """The certificate of the window that chose each optimized train, from the recomputed state."""
    failed, certificates = _Worst(), []
    m = problem.count
    for k, (train, c) in enumerate(zip(trains, chain)):
        solver, where = train["solver"], f"train {k + 1}"
        if not isinstance(solver, dict):
            raise CertificateError(f"{where}: solver: expected an object")
        if not met(c["checks"][:, sm.states.index("F")], problem.force):  # out of reach: see _task
            certificates.append({"train": k + 1, "verdict": "not run", "reason": solver.get("note", "task missed")})
            continue
        if "note" in solver:  # the optimizer missed and full amplitudes were applied: not an optimum
            failed.add(1.0, f"{where}: not optimized ({solver['note'][:120]})")
            continue
        size = train["window"]  # the problem's look-ahead (_look_ahead holds)
        planned = _numbers(solver.get("window_amplitudes"), size * m, f"{where}: solver.window_amplitudes")
        if np.any(planned[:m] != c["stored"]["amplitudes"]):
            failed.add(1.0, f"{where}: the window's first train is not the applied train")
            continue
        A_end = _number(solver.get("objective"), f"{where}: solver.objective") if size > 1 else \
            train["end_state"]["A"]
        start = dict(zip(sm.states, c["start"]))
        certificate = certify_window(problem, start, planned, size, train["checks"], A_end, fmu, k + 1)
        certificates.append(certificate)
        bad = [x["name"] for x in certificate["conditions"] if x["verdict"] == "fails"]
        if bad:
            failed.add(1.0 + len(bad), f"{where} (chosen in a {size}-train window): {'; '.join(bad)}")
    return [condition("each optimized train certified on its window (KKT on the adjoint path, from the "
                      "recomputed state)", failed.where, failed.residual, 0.0)], certificates


def _summaries(problem, runs: dict) -> dict:
    """The stored summaries of the session and each baseline against those of their trains."""
    different = []
    for label, (trains, stored) in runs.items():
        try:
            recomputed = summary([train_from_dict(t) for t in trains], problem)
        except TypeError as exc:
            raise CertificateError(f"{label}: trains: not a session's trains ({exc})") from None
        different += [f"{label} {k}" for k in sorted(recomputed)
                      if not isinstance(stored, dict) or stored.get(k) != recomputed[k]]
    return condition("summaries recomputed from the trains",
                     f"differ: {', '.join(different)}" if different else "every summary is its trains'",
                     float(len(different)), 0.0)


def _identity(data: dict, fmu_dir: Path | None, source: str):
    """Both FMUs the session ran are this project's builds (by SHA-256); the wrapper's file if so."""
    from fatigue_opt.fmu_driver import sha256
    from fatigue_opt.solvers.session import session_fmu

    recorded = data.get("fmu")
    if not isinstance(recorded, dict) or not all(isinstance(recorded.get(k), str)
                                                 for k in ("wrapper_sha256", "base_sha256")):
        raise CertificateError(f"{source}: fmu: expected wrapper_sha256 and base_sha256 as strings")
    base = paths.fmu_path("DingForceFatigue", fmu_dir)
    wrapper = session_fmu(fmu_dir) if base.is_file() else None
    found = {"base_sha256": sha256(base) if base.is_file() else None,
             "wrapper_sha256": sha256(wrapper) if wrapper else None}
    wrong = [k for k in found if found[k] != recorded[k].lower()]
    return condition("FMUs are builds of this project",
                     f"SHA-256 not this project's build: {', '.join(wrong)}" if wrong else
                     "the wrapper and base FMU are this project's builds", float(len(wrong)), 0.0), \
        (None if wrong else wrapper)


def certify_session(data: dict, fmu_dir: Path | None = None, source: str = "session.json") -> dict:
    """The certificate of a session file's data; CertificateError if it cannot be checked."""
    try:
        return _certify(data, fmu_dir, source)
    except RuntimeError as exc:  # CasADi and CVODES report failures so
        last = next((line.strip() for line in reversed(str(exc).splitlines()) if line.strip()), type(exc).__name__)
        raise CertificateError(f"{source}: a train cannot be simulated: {last.split(': ', 1)[-1][:300]}") from None


def _certify(data: dict, fmu_dir: Path | None, source: str) -> dict:
    from fatigue_opt.fmu_driver import FmuFile

    problem = saved_problem(data, source)
    sm = symbolic_model(problem.model)
    trains = data.get("trains")
    if not isinstance(trains, list) or len(trains) > problem.trains:
        raise CertificateError(f"{source}: trains: expected a list of at most {problem.trains} trains")
    status = data.get("status")
    conditions = [condition("the session finished", f"status {status!r}: only 'complete' with all "
                            f"{problem.trains} trains can be certified",
                            0.0 if status == "complete" and len(trains) == problem.trains else 1.0, 0.0),
                  condition("the problem is the one fingerprinted", "SHA-256 of the stored problem",
                            0.0 if data.get("fingerprint") == fingerprint(problem) else 1.0, 0.0)]
    identity, wrapper = _identity(data, fmu_dir, source)
    conditions.append(identity)
    stored_baselines = data.get("baselines")
    if not isinstance(stored_baselines, dict):
        raise CertificateError(f"{source}: baselines: expected an object")
    expected = baseline_trains(problem)
    chains, grids = {"session": _chain(sm, problem, trains, lambda k: problem.times, "session")}, \
        {"session": lambda k: np.array(problem.times)}
    for name, baseline in stored_baselines.items():
        if name not in expected or not isinstance(baseline, dict) or "trains" not in baseline:
            raise CertificateError(f"{source}: baselines: {name[:60]!r} is not one of {', '.join(expected)}")
        times = np.array(expected[name])
        if not isinstance(baseline["trains"], list):
            raise CertificateError(f"{source}: baselines[{name!r}].trains: expected a list of trains")
        # a baseline of another length (another run's) still replays, and its summary inflates
        # or hides the fatigue the session saves against it
        conditions.append(condition(f"baseline {name}: one train per train of the problem",
                                    f"baselines[{name!r}].trains holds {len(baseline['trains'])} trains, expected "
                                    f"problem.trains = {problem.trains}", abs(len(baseline["trains"]) - problem.trains),
                                    0.0))
        chains[name] = _chain(sm, problem, baseline["trains"], lambda k, t=times: t, name)
        grids[name] = lambda k, t=times: t
        ones = all(np.all(c["stored"]["amplitudes"] == 1.0) for c in chains[name])
        conditions.append(condition(f"baseline {name}: amplitudes 1", "every pulse of a baseline at full amplitude",
                                    0.0 if ones else 1.0, 0.0))
    # a state's range over the session: what a difference in it is relative to
    every = [x for chain in chains.values() for c in chain for x in (c["start"], c["end"], *c["checks"])]
    scale = np.maximum(np.max(np.abs(every), axis=0), 1e-300) if every else np.ones(len(sm.states))
    conditions += _reproduced(sm, problem, chains, scale, grids)
    session = chains["session"]
    conditions += _task(sm, problem, trains, session)
    conditions.append(_look_ahead(sm, problem, trains, session))
    conditions.append(_summaries(problem, {"session": (trains, data.get("summary")),
                                           **{name: (b["trains"], b.get("summary")) for name, b in
                                              stored_baselines.items()}}))
    certificates = []
    if verdict(conditions) == "holds":  # optimality means nothing for numbers the trains do not give
        fmu = FmuFile(wrapper) if wrapper else None
        try:
            optimality, certificates = _optimality(sm, problem, trains, session, fmu)
        finally:
            if fmu:
                fmu.close()
        conditions += optimality
    return {"model": f"{sm.name} (session of {len(trains)} trains)", "objective": float(session[-1]["end"][
        sm.states.index("A")]) if session else None, "verdict": verdict(conditions), "conditions": conditions,
        "trains": certificates}
