"""`fatigue-opt check DIR/session.json` binds what the replay alone does not: each baseline has
one train per train of the problem (a longer run's baselines replay just as well and inflate
the fatigue the session saves against them), and each train's window has the look-ahead the
problem prescribes (a session relabelled to another trains_ahead, its fingerprint recomputed,
has windows that certify). From real runs of a short session, K = 1 and K = all."""
from __future__ import annotations

import copy
import dataclasses

import pytest

from fatigue_opt.session_problem import session_from_dict
from fatigue_opt.solvers import session as S
from test_attack_new_kinds import check_session as check

SHORT = {"meta": {"name": "short"}, "model": {"name": "DingForceFatigue"},
         "session": {"trains": 3, "on": 0.4, "rest": 1.0},
         "pulses": {"frequency": 10.0}, "task": {"force": 60.0, "window": [0.25, 0.4]}}


def problem(trains: int, ahead: int):
    data = copy.deepcopy(SHORT)
    data["session"]["trains"], data["horizon"] = trains, {"trains_ahead": ahead}
    return session_from_dict(data, "short.toml")


@pytest.fixture(scope="module")
def runs(fmu_dir, tmp_path_factory):
    """{K: (problem, session.json data)} of the 3-train session, and the baselines of the same
    session run for 5 trains."""
    out = tmp_path_factory.mktemp("binding")
    sessions = {k: (problem(3, k), S.solve_session_to(problem(3, k), out / f"k{k}", fmu_dir)) for k in (1, 0)}
    longer = S.solve_session_to(problem(5, 1), out / "long", fmu_dir)
    return sessions, longer["baselines"]


def relabelled(p, data: dict, ahead) -> dict:
    """`data` claiming trains_ahead = `ahead`, its fingerprint recomputed (sess_relabel.py)."""
    data = copy.deepcopy(data)
    data["problem"]["trains_ahead"] = ahead
    data["fingerprint"] = S.fingerprint(dataclasses.replace(p, trains_ahead=ahead))
    return data


@pytest.mark.parametrize("k", [1, 0])
def test_the_honest_sessions_hold(runs, k, fmu_dir, tmp_path, capsys):
    p, data = runs[0][k]
    assert [t["window"] for t in data["trains"]] == [p.ahead(p.trains - i) for i in range(p.trains)]
    code, failed, out, _ = check(data, tmp_path, fmu_dir, capsys)
    assert code == 0 and not failed, out


def test_the_baselines_of_a_longer_run_are_refused(runs, fmu_dir, tmp_path, capsys):
    """The 5-train run's baselines, summaries and all, in the 3-train file: every number
    replays, and their A lost is larger than the 3 trains' (the saving it inflates)."""
    (_, data), longer = runs[0][1], runs[1]
    data = copy.deepcopy(data)
    honest = data["baselines"]["constant 33 Hz"]["summary"]["A_loss"]
    data["baselines"] = copy.deepcopy(longer)
    assert data["baselines"]["constant 33 Hz"]["summary"]["A_loss"] > 1.2 * honest
    code, failed, out, _ = check(data, tmp_path, fmu_dir, capsys)
    assert code == 1 and failed == [f"baseline {name}: one train per train of the problem"
                                    for name in S.baseline_trains(runs[0][1][0])], out
    assert "baselines['constant 33 Hz'].trains holds 5 trains, expected problem.trains = 3" in out, out


def test_a_baseline_cut_short_is_refused(runs, fmu_dir, tmp_path, capsys):
    """A baseline without its last train (and its summary recomputed): it hides fatigue."""
    p, data = runs[0][1]
    data = copy.deepcopy(data)
    baseline = data["baselines"]["33 Hz with initial doublet"]
    del baseline["trains"][-1]
    baseline["summary"] = S.summary([S.train_from_dict(t) for t in baseline["trains"]], p)
    code, failed, out, _ = check(data, tmp_path, fmu_dir, capsys)
    assert code == 1 and failed == ["baseline 33 Hz with initial doublet: one train per train of the problem"], out
    assert "baselines['33 Hz with initial doublet'].trains holds 2 trains, expected problem.trains = 3" in out, out


@pytest.mark.parametrize("k, ahead, where", [
    (1, 2, "session train 1: window 1, expected 2 trains (problem.trains_ahead = 2, 3 trains left)"),
    (1, 0, "session train 1: window 1, expected 3 trains (problem.trains_ahead = 0 (all), 3 trains left)"),
    (0, 1, "session train 1: window 3, expected 1 train (problem.trains_ahead = 1, 3 trains left)")])
def test_a_session_relabelled_to_another_look_ahead_is_refused(runs, k, ahead, where, fmu_dir, tmp_path, capsys):
    p, data = runs[0][k]
    code, failed, out, _ = check(relabelled(p, data, ahead), tmp_path, fmu_dir, capsys)
    assert code == 1 and failed == ["each train chosen by a window of the problem's look-ahead"], out
    assert where in out, out


def test_a_fall_back_note_does_not_excuse_a_relabelled_window(runs, fmu_dir, tmp_path, capsys):
    """K = 1 relabelled K = all, each train dressed as the solver's fall-back to one train
    (its note, the planned amplitudes of the wider window): that window's infeasibility is not
    certified, so the note is no excuse."""
    p, data = runs[0][1]
    data = relabelled(p, data, 0)
    for i, train in enumerate(data["trains"]):
        left = p.trains - i
        train["solver"]["window_note"] = f"the {left}-train window ended infeasible (forged); solved with 1 train"
        train["solver"]["window_amplitudes"] = train["amplitudes"] * left
    code, failed, out, _ = check(data, tmp_path, fmu_dir, capsys)
    assert code == 1 and failed == ["each train chosen by a window of the problem's look-ahead"], out
    assert "session train 1: window 1, expected 3 trains" in out and "solver.window_note: the 3-train" in out, out


@pytest.mark.parametrize("ahead", ["1", True, -1, 1.0])
def test_a_look_ahead_that_is_not_a_count_is_a_broken_file(runs, ahead, fmu_dir, tmp_path, capsys):
    p, data = runs[0][1]
    code, _, _, err = check(relabelled(p, data, ahead), tmp_path, fmu_dir, capsys)
    assert code == 2 and "problem: not a session problem" in err and "trains_ahead" in err, err


def test_the_solvers_fall_back_to_one_train_is_refused_naming_its_note(fmu_dir, tmp_path, capsys):
    """An honest K = 2 session whose last train is out of reach: the window of trains 5 and 6
    ends infeasible and train 5 is solved alone (solver.window_note). That infeasibility is
    not certified, so the file fails, and says why (it was a broken file, exit 2, before)."""
    data = copy.deepcopy(SHORT)
    data["session"].update(trains=6, rest=8.0)
    data["task"].update(force=176.0, out_of_reach="rest")
    data["horizon"] = {"trains_ahead": 2}
    run = S.solve_session_to(session_from_dict(data, "reach.toml"), tmp_path / "run", fmu_dir)
    assert [t["window"] for t in run["trains"]] == [2, 2, 2, 2, 1, 1] and not run["trains"][-1]["met"]
    code, failed, out, _ = check(run, tmp_path, fmu_dir, capsys)
    assert code == 1 and failed == ["each train chosen by a window of the problem's look-ahead"], out
    assert ("session train 5: window 1, expected 2 trains (problem.trains_ahead = 2, 2 trains left); "
            "solver.window_note: the 2-train window ended infeasible") in out, out
