"""Stimulation sessions: the reader, the state hand-over between frames, the receding horizon
against the all-at-once optimum, the baselines, and a run continued after Ctrl-C."""
from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from fatigue_opt import paths
from fatigue_opt.fmu_driver import FmuFile
from fatigue_opt.problems import ProblemError
from fatigue_opt.progress import Monitor
from fatigue_opt.session_problem import session_from_dict
from fatigue_opt.solvers import session as S

SHORT = {"meta": {"name": "short"}, "model": {"name": "DingForceFatigue"},
         "session": {"trains": 3, "on": 0.4, "rest": 1.0},
         "pulses": {"frequency": 10.0}, "task": {"force": 60.0, "window": [0.25, 0.4]},
         "horizon": {"trains_ahead": 0}}


def problem(**changes):
    data = json.loads(json.dumps(SHORT))
    for table, values in changes.items():
        data[table].update(values)
    return session_from_dict(data, "short.toml")


@pytest.fixture(scope="module")
def fmus(fmu_dir):
    wrapper, base = FmuFile(S.session_fmu(fmu_dir)), FmuFile(paths.fmu_path("DingForceFatigue", fmu_dir))
    yield wrapper, base, S.rest_state(base, {})
    wrapper.close()
    base.close()


def ding_reference(times, amplitudes, t_end):
    """Ding et al. (2003) integrated by scipy between pulses (eqs. written here), states at t_end."""
    tau_c, R0, A_rest, Km_rest, tau1_rest, tau2, tau_fat = 0.020, 1.143, 3009.0, 0.103, 0.050957, 0.1244, 127.0
    aA, aKm, atau1 = -0.4, 1.9e-5, 2.1e-5
    times, amplitudes = np.asarray(times), np.asarray(amplitudes)
    R = np.ones(len(times))
    R[1:] = 1 + (R0 - 1) * np.exp(-np.diff(times) / tau_c)

    def rhs(t, x):
        CN, F, A, Km, tau1 = x
        fired = times <= t
        Es = np.sum(amplitudes[fired] * R[fired] * np.exp(-(t - times[fired]) / tau_c)) / tau_c
        beta = CN / (Km + CN)
        return [Es - CN / tau_c, A * beta - F / (tau1 + tau2 * beta), -(A - A_rest) / tau_fat + aA * F,
                -(Km - Km_rest) / tau_fat + aKm * F, -(tau1 - tau1_rest) / tau_fat + atau1 * F]

    x = np.array([0.0, 0.0, A_rest, Km_rest, tau1_rest])
    edges = list(times) + [t_end]
    for a, b in zip(edges[:-1], edges[1:]):
        x = solve_ivp(rhs, (a, b), x, method="DOP853", rtol=1e-12, atol=1e-12).y[:, -1]
    return x


def test_reader_names_file_and_key():
    with pytest.raises(ProblemError, match=r"short.toml: \[session\] rest: expected a rest of at least"):
        problem(session={"rest": 0.1})
    with pytest.raises(ProblemError, match=r"short.toml: \[horizon\] trains_ahead: 3 trains of 25 pulses exceed nMax"):
        problem(pulses={"frequency": 62.5})
    with pytest.raises(ProblemError, match=r"\[task\] window: expected \[start, end\]"):
        problem(task={"window": [0.3, 0.5]})
    with pytest.raises(ProblemError, match=r"\[session\] trains: expected exactly one of trains"):
        problem(session={"duration": 10.0})
    with pytest.raises(ProblemError, match=r"\[pulses\] colour: unknown key"):
        problem(pulses={"colour": 1})
    p = problem()
    assert p.times == (0.0, 0.1, 0.2, 0.30000000000000004) and p.period == 1.4
    assert session_from_dict({**SHORT, "session": {"duration": 16.1, "on": 0.4, "duty": 0.25}}).trains == 10


def test_hand_over_gives_the_trajectory_of_one_run_from_t0(fmus):
    """Trains applied frame by frame (states handed over) = all trains in one instance from
    t = 0 to 1e-9, and both = scipy on Ding's equations to 1e-7."""
    wrapper, base, start = fmus
    p = problem(session={"trains": 4})
    rng = np.random.default_rng(1)
    amplitudes = rng.uniform(0.3, 1.0, (4, p.count))
    one = S.Window(base, p, [(p.times, p.check_times())] * 4, None)
    whole = one.evaluate(amplitudes.ravel())
    one.close()
    state = start
    for k in range(4):
        run = S._apply(p, wrapper, state, amplitudes[k])
        state = dict(zip(S.STATES, run.train_ends[0]))
        np.testing.assert_allclose(run.train_ends[0], whole.train_ends[k], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(run.checks, whole.checks[k * len(run.checks):(k + 1) * len(run.checks)],
                                   rtol=1e-9)
    times = np.concatenate([k * p.period + np.array(p.times) for k in range(4)])
    reference = ding_reference(times, amplitudes.ravel(), 4 * p.period)
    np.testing.assert_allclose(whole.final, reference, rtol=1e-7, atol=1e-9)


def test_receding_horizon_with_all_trains_equals_the_direct_optimum(fmus):
    wrapper, base, start = fmus
    p = problem()
    eta, info, run = S.direct(p, base)
    assert info["success"] and info["violation"] < 1e-9
    full = S.receding_horizon(p, wrapper, start)
    np.testing.assert_allclose(np.concatenate([t.amplitudes for t in full]), eta, atol=1e-6)
    assert abs(full[-1].end_state["A"] - run.final[2]) <= 1e-6 * run.final[2]
    assert all(t.met for t in full)
    # one train ahead: feasible too, and it loses fatigue against the full horizon (reported)
    short = S.receding_horizon(problem(horizon={"trains_ahead": 1}), wrapper, start)
    loss = full[-1].end_state["A"] - short[-1].end_state["A"]
    print(f"A at the end: K = all {full[-1].end_state['A']:.9g}, K = 1 {short[-1].end_state['A']:.9g}, "
          f"loss {loss:.3g} N/s")
    assert all(t.met for t in short) and loss >= -1e-6
    # SLSQP's round-off at the bound 0 is no pulse given: each amplitude is 0 or a real one
    assert all(a == 0.0 or a >= S.NO_PULSE for t in full + short for a in t.amplitudes)


def test_optimized_session_beats_every_baseline(fmus):
    """12 s of 0.5 s on / 0.7 s off (10 trains): the task in at least as many trains as every
    baseline, with less fatigue (A lost) than each. (The 2- and 10-minute sessions of 1 s on /
    1 s off are the measured runs of tools/problems/sessions/session_2min.toml and session_10min.toml.)"""
    wrapper, base, start = fmus
    p = session_from_dict({"model": {"name": "DingForceFatigue"}, "session": {"duration": 12.0, "on": 0.5, "rest": 0.7},
                           "pulses": {"frequency": 12.5}, "task": {"force": 100.0, "window": [0.2, 0.5]}}, "long.toml")
    optimized = S.summary(S.receding_horizon(p, wrapper, start), p)
    for name, times in S.baseline_trains(p).items():
        baseline = S.summary(S.run_fixed(p, wrapper, start, times), p)
        print(f"{name}: {baseline['trains_met']}/{p.trains} met, A lost {baseline['A_loss']:.6g}; optimized "
              f"{optimized['trains_met']}/{p.trains}, A lost {optimized['A_loss']:.6g}")
        assert optimized["trains_met"] >= baseline["trains_met"]
        assert optimized["A_loss"] < baseline["A_loss"]
    assert optimized["trains_met"] == p.trains


def test_interrupted_session_continues_where_it_stopped(tmp_path, fmus, fmu_dir):
    p = problem(horizon={"trains_ahead": 1})
    monitor = Monitor(on_iteration=lambda i, value: monitor.cancel() if i == 1 else None)
    first = S.solve_session_to(p, tmp_path / "run", fmu_dir, monitor=monitor)
    assert first["status"] == "cancelled" and len(first["trains"]) == 1
    saved = json.loads((tmp_path / "run" / "session.json").read_text())
    assert len(saved["trains"]) == 1 and set(saved["baselines"]) == set(S.baseline_trains(p))
    resumed = S.solve_session_to(p, tmp_path / "run", fmu_dir)
    fresh = S.solve_session_to(p, tmp_path / "fresh", fmu_dir)
    assert resumed["status"] == fresh["status"] == "complete"
    assert [t["amplitudes"] for t in resumed["trains"]] == [t["amplitudes"] for t in fresh["trains"]]
    assert resumed["trains"][-1]["end_state"] == fresh["trains"][-1]["end_state"]


def test_each_applied_train_is_certified_on_its_window(fmus):
    """The adjoint module's own path (Modelica -> CasADi -> CVODES, from the train's start
    state) certifies every train of a K = 1 session; a 1 % change of one amplitude is rejected."""
    from fatigue_opt.certify.session import certify_train

    wrapper, _, start = fmus
    p = problem(horizon={"trains_ahead": 1})
    trains = S.receding_horizon(p, wrapper, start)
    for train in trains:
        certificate = certify_train(p, train.to_dict(), wrapper)
        assert certificate["verdict"] == "holds", certificate["conditions"]
        assert train.start_state["A"] < start["A"] or train.index == 0  # later trains start fatigued
    moved = trains[1].to_dict()
    moved["amplitudes"] = list(moved["amplitudes"])
    moved["amplitudes"][2] *= 1.01
    run = S._apply(p, wrapper, moved["start_state"], moved["amplitudes"])
    moved["checks"], moved["end_state"] = run.checks.tolist(), dict(zip(S.STATES, run.train_ends[0].tolist()))
    certificate = certify_train(p, moved, wrapper)
    failed = {c["name"] for c in certificate["conditions"] if c["verdict"] == "fails"}
    assert certificate["verdict"] == "fails" and failed == {"KKT stationarity with multipliers >= 0"}


def test_session_command_refuses_a_bad_file_with_exit_2(tmp_path, capsys):
    from fatigue_opt.cli import main

    bad = tmp_path / "bad.toml"
    bad.write_text('[model]\nname = "DingForceFatigue"\n[session]\non = 1.0\nrest = 1.0\ntrains = 2\n'
                   '[pulses]\nfrequency = 12.5\n[task]\nforce = -3.0\n')
    assert main(["session", str(bad), "--out", str(tmp_path / "out")]) == 2
    assert "bad.toml: [task] force: expected a positive force target in N, got -3.0" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_resting_the_trains_out_of_reach_keeps_more_trains_on_task(fmus):
    """A target near the most force the muscle gives: once even full amplitudes miss it,
    skipping the train (out_of_reach = "rest") lets the muscle recover, and a later train
    meets the task again; stimulating at full amplitude (the default) never does."""
    wrapper, _, start = fmus
    runs = {}
    for policy in ("full", "rest"):
        p = problem(session={"trains": 10, "rest": 8.0}, horizon={"trains_ahead": 1},
                    task={"force": 176.0, "out_of_reach": policy})
        runs[policy] = S.receding_horizon(p, wrapper, start)
    full, rest = ([t.met for t in runs[k]] for k in ("full", "rest"))
    assert sum(rest) > sum(full) and not any(full[full.index(False):])
    for train in runs["rest"]:
        if not train.met:
            assert train.amplitudes == [0.0] * p.count
            assert not S.met(S._apply(p, wrapper, train.start_state, np.ones(p.count)).checks, p.force)


def test_check_certifies_a_saved_session_and_each_window_that_chose_a_train(tmp_path, fmu_dir, capsys):
    """`fatigue-opt check DIR/session.json` on an honest K = all session: every train replayed
    from the rest state and each window (3, 2, 1 trains) certified; a planned, not applied,
    amplitude of the first window moved by 1 % is refused by that window's certificate."""
    from fatigue_opt.cli import main

    p = problem()
    S.solve_session_to(p, tmp_path / "run", fmu_dir)
    path = tmp_path / "run" / "session.json"
    capsys.readouterr()
    assert main(["--fmu-dir", str(fmu_dir), "check", str(path)]) == 0, capsys.readouterr()
    data = json.loads(path.read_text())
    assert data["certificate"]["verdict"] == "holds"
    assert [c["verdict"] for c in data["certificate"]["trains"]] == ["holds"] * 3
    assert [t["window"] for t in data["trains"]] == [3, 2, 1]
    planned = data["trains"][0]["solver"]["window_amplitudes"]
    k = p.count + int(np.argmax(planned[p.count:]))  # the strongest pulse of the second train
    planned[k] *= 0.99
    path.write_text(json.dumps(data))
    capsys.readouterr()
    assert main(["--fmu-dir", str(fmu_dir), "check", str(path), "--no-write"]) == 1
    assert "train 1 (chosen in a 3-train window): stored forces and A reproduced" in capsys.readouterr().out
