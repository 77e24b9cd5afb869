"""`fatigue-opt check` attacked on the problem kinds added after the seed models: trains with
free widths (Ding 2007) and free intensities (Ben Hmed 2018). Each honest result is solved
once; every test tampers with a copy and asks the command line for its verdict: exit 1 naming
the failed condition for a wrong result, exit 2 with one line for a broken file, 0 only for
the honest optimum."""
from __future__ import annotations

import copy
import json

import pytest

from fatigue_opt import paths
from fatigue_opt.api import solve_to
from fatigue_opt.cli import main
from fatigue_opt.problems import load_problem

PROBLEMS = {"widths": "ding2007_times_widths.toml", "intensities": "hmed2018_times_intensities.toml"}


@pytest.fixture(scope="module", params=sorted(PROBLEMS))
def solved(request, fmu_dir, tmp_path_factory) -> tuple[str, dict]:
    """(quantity, the honest result without its certificate)."""
    name = request.param
    data = solve_to(load_problem(paths.PROBLEMS / PROBLEMS[name]), tmp_path_factory.mktemp(name), fmu_dir)[1]
    data.pop("certificate", None)
    return name, data


def check(data: dict, tmp_path, fmu_dir, capsys) -> tuple[int, list[str], str]:
    """(exit code, names of the failed conditions, stderr) of `fatigue-opt check` on `data`."""
    path = tmp_path / "result.json"
    path.write_text(json.dumps(data), encoding="utf-8")
    capsys.readouterr()
    code = main(["--fmu-dir", str(fmu_dir), "check", str(path), "--no-write"])
    out, err = capsys.readouterr()
    failed = [line.split("] ", 1)[1].split(": residual")[0] for line in out.splitlines() if "[FAIL]" in line]
    assert "Traceback" not in err, err
    return code, failed, err


def wrong(solved, tmp_path, fmu_dir, capsys, tamper) -> list[str]:
    """The failed conditions of a tampered copy, which must exit 1."""
    name, honest = solved
    data = copy.deepcopy(honest)
    tamper(name, data)
    code, failed, err = check(data, tmp_path, fmu_dir, capsys)
    assert code == 1 and failed, (code, failed, err)
    return failed


def broken(solved, tmp_path, fmu_dir, capsys, tamper) -> str:
    """The one-line message of a tampered copy, which must exit 2."""
    name, honest = solved
    data = copy.deepcopy(honest)
    tamper(name, data)
    code, failed, err = check(data, tmp_path, fmu_dir, capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1, (code, failed, err)
    return err


def test_the_honest_optimum_certifies(solved, tmp_path, fmu_dir, capsys):
    name, data = solved
    low, high = data["problem"]["pulses"]["bounds"][name]
    assert all(v >= high - 1e-12 * (high - low) for v in data["pulses"][name]), \
        "the attacks below assume the optimum at the quantity's upper bound"
    code, failed, err = check(data, tmp_path, fmu_dir, capsys)
    assert code == 0 and not failed, (failed, err)


def test_a_quantity_moved_one_percent_inside_its_bounds_is_not_reproduced(solved, tmp_path, fmu_dir, capsys):
    def tamper(name, data):
        data["pulses"][name][3] *= 0.99

    failed = wrong(solved, tmp_path, fmu_dir, capsys, tamper)
    # the stored numbers are those of the untampered train; and at 0.99 x the upper bound the
    # gradient (> 0) is not zero inside the box
    assert {"objective reproduced", "final state reproduced", "trajectory reproduced"} <= set(failed), failed
    assert any(f.endswith(")") and f.startswith(solved[0] + " conditions") for f in failed), failed


def test_a_quantity_moved_one_percent_above_the_problem_bound_is_infeasible(solved, tmp_path, fmu_dir, capsys):
    # 101 mA is inside the model's domain (max 130 mA), outside the problem's [20, 100]
    name = solved[0]
    if name == "widths":
        pytest.skip("widths: 1 % above 600 us leaves the model's own domain (next test)")

    def tamper(name, data):
        data["pulses"][name][3] *= 1.01

    assert wrong(solved, tmp_path, fmu_dir, capsys, tamper) == [f"pulse {name} within the bounds"]


def test_a_quantity_outside_the_models_domain_is_a_broken_file(solved, tmp_path, fmu_dir, capsys):
    def tamper(name, data):
        data["pulses"][name][3] = {"widths": 0.000606, "intensities": 131.0}[name]

    err = broken(solved, tmp_path, fmu_dir, capsys, tamper)
    assert "[4] = " in err and "outside the domain" in err, err  # Modelica's 1-based index


def test_a_quantity_below_the_problem_bound_is_infeasible(solved, tmp_path, fmu_dir, capsys):
    def tamper(name, data):
        data["pulses"][name][5] = data["problem"]["pulses"]["bounds"][name][0] * 0.9

    assert wrong(solved, tmp_path, fmu_dir, capsys, tamper) == [f"pulse {solved[0]} within the bounds"]


@pytest.mark.parametrize("length", [7, 9, 0])
def test_a_quantity_array_of_the_wrong_length_is_a_broken_file(solved, tmp_path, fmu_dir, capsys, length):
    def tamper(name, data):
        data["pulses"][name] = (data["pulses"][name] * 2)[:length]

    assert f"{length} pulse {solved[0]} for count = 8" in broken(solved, tmp_path, fmu_dir, capsys, tamper)


def test_a_missing_quantity_is_a_broken_file(solved, tmp_path, fmu_dir, capsys):
    def tamper(name, data):
        del data["pulses"][name]

    assert f"pulses.{solved[0]}" in broken(solved, tmp_path, fmu_dir, capsys, tamper)


def test_a_quantity_the_model_does_not_declare_in_the_result_is_a_broken_file(solved, tmp_path, fmu_dir, capsys):
    # an extra per-pulse array would be read by no certificate: it is a claim nobody checks
    other = {"widths": "intensities", "intensities": "widths"}

    def tamper(name, data):
        data["pulses"][other[name]] = [1.0] * 8

    assert other[solved[0]] in broken(solved, tmp_path, fmu_dir, capsys, tamper)


def test_optimizing_a_quantity_the_model_does_not_declare_is_a_broken_file(solved, tmp_path, fmu_dir, capsys):
    other = {"widths": "intensities", "intensities": "widths"}

    def tamper(name, data):
        data["problem"]["pulses"]["optimize"].append(other[name])

    assert other[solved[0]] in broken(solved, tmp_path, fmu_dir, capsys, tamper)


def test_the_objective_moved_is_not_reproduced(solved, tmp_path, fmu_dir, capsys):
    def tamper(name, data):
        data["objective"] *= 1.001

    assert wrong(solved, tmp_path, fmu_dir, capsys, tamper) == ["objective reproduced"]


def test_the_final_state_moved_is_not_reproduced(solved, tmp_path, fmu_dir, capsys):
    def tamper(name, data):
        data["final_state"]["A"] *= 1.001

    assert wrong(solved, tmp_path, fmu_dir, capsys, tamper) == ["final state reproduced"]


def test_a_trajectory_sample_moved_is_not_reproduced(solved, tmp_path, fmu_dir, capsys):
    def tamper(name, data):
        column = data["trajectory"]["F"]
        column[len(column) // 2] += 0.01 * max(column)

    assert wrong(solved, tmp_path, fmu_dir, capsys, tamper) == ["trajectory reproduced"]


def test_two_pulses_swapped_with_their_quantities_break_the_models_assert(solved, tmp_path, fmu_dir, capsys):
    def tamper(name, data):
        pulses = data["pulses"]
        for key in ("times", name):
            pulses[key][2], pulses[key][5] = pulses[key][5], pulses[key][2]

    assert "assert" in broken(solved, tmp_path, fmu_dir, capsys, tamper)


def test_times_and_quantity_arrays_swapped(solved, tmp_path, fmu_dir, capsys):
    name, honest = solved
    data = copy.deepcopy(honest)
    data["pulses"]["times"], data["pulses"][name] = data["pulses"][name], data["pulses"]["times"]
    code, failed, err = check(data, tmp_path, fmu_dir, capsys)
    # widths of 0 to 0.37 s leave the domain (max 600 us); times of 100 ms from t = 100 s leave [0, T]
    assert code in (1, 2) and (code == 2 or "first pulse at t = 0" in failed), (code, failed, err)


def test_a_fixed_amplitude_moved_is_infeasible(solved, tmp_path, fmu_dir, capsys):
    def tamper(name, data):
        data["pulses"]["amplitudes"][4] = 0.99

    assert wrong(solved, tmp_path, fmu_dir, capsys, tamper) == ["pulse amplitudes as the problem fixes them"]


def test_a_problem_with_wider_bounds_written_in_afterwards_is_not_optimal(solved, tmp_path, fmu_dir, capsys):
    name, honest = solved
    data = copy.deepcopy(honest)
    if name == "widths":  # 600 us is the model's max: a wider box is not a problem of this model
        data["problem"]["pulses"]["bounds"][name][1] = 0.0007
        code, failed, err = check(data, tmp_path, fmu_dir, capsys)
        assert code == 2 and "0.0006" in err, (code, failed, err)
        return
    # the optimum sits at the old upper bound, 100 mA; inside [20, 130] the gradient there is > 0
    data["problem"]["pulses"]["bounds"][name][1] = 130.0
    code, failed, err = check(data, tmp_path, fmu_dir, capsys)
    assert code == 1 and failed == ["intensities conditions (bounds [20, 130] mA)"], (code, failed, err)


def test_a_larger_min_interval_written_in_afterwards_is_infeasible(solved, tmp_path, fmu_dir, capsys):
    def tamper(name, data):
        data["problem"]["pulses"]["min_interval"] = 0.02

    assert wrong(solved, tmp_path, fmu_dir, capsys, tamper) == ["interpulse gaps >= min_interval"]


def test_a_model_parameter_written_into_the_problem_afterwards_is_not_reproduced(solved, tmp_path, fmu_dir, capsys):
    # the width offset pd0 (Ding 2007) or the recruitment steepness bs (Ben Hmed 2018) changed
    def tamper(name, data):
        data["problem"]["model"]["parameters"] = {"widths": {"pd0": 0.0001}, "intensities": {"bs": 0.03}}[name]

    failed = wrong(solved, tmp_path, fmu_dir, capsys, tamper)
    assert {"objective reproduced", "final state reproduced", "trajectory reproduced"} <= set(failed), failed


def test_the_objective_weights_changed_afterwards_are_refused(solved, tmp_path, fmu_dir, capsys):
    def tamper(name, data):
        data["problem"]["objective_pulses"] = {"maximize": "weighted", "weights": {"F": 1.0, "A": 0.001}}

    assert "objective reproduced" in wrong(solved, tmp_path, fmu_dir, capsys, tamper)


def test_only_the_results_model_changed_is_a_broken_file(solved, tmp_path, fmu_dir, capsys):
    def tamper(name, data):
        data["model"] = "DingForceFatigue"

    assert "DingForceFatigue" in broken(solved, tmp_path, fmu_dir, capsys, tamper)


@pytest.mark.parametrize("model", ["DingForceFatigue", "Ding2007", "Hmed2018", "Marion2013PulseWidth"])
def test_the_model_changed_to_another_ding_family_model(solved, tmp_path, fmu_dir, capsys, model):
    name, honest = solved
    if model == honest["model"]:
        pytest.skip("the result's own model")
    data = copy.deepcopy(honest)
    data["model"] = data["problem"]["model"]["name"] = model
    code, failed, err = check(data, tmp_path, fmu_dir, capsys)
    # a model that does not declare the quantity cannot hold the problem (broken); one that
    # does (Marion2013PulseWidth's widths) was not the FMU that solved it (wrong)
    assert code == 2 or (code == 1 and "FMU is a build of this project" in failed), (code, failed, err)


# ----------------------------------------------------------------------------------------
# sweep points: each point's result.json is a single solve's, certified by the same check


def test_every_sweep_point_is_certified_by_check_as_a_single_solve(fmu_dir, tmp_path, capsys):
    study = tmp_path / "ding_tf.toml"
    study.write_text(f'[study]\nname = "ding_tf"\nproblem = "{paths.PROBLEMS / PROBLEMS["widths"]}"\n'
                     'sample = "grid"\npareto = ["final_F:max", "final_A:max"]\n\n'
                     '[vary."horizon.t_final"]\nvalues = [0.3, 0.4]\n', encoding="utf-8")
    out = tmp_path / "sweep"
    assert main(["--fmu-dir", str(fmu_dir), "sweep", str(study), "--out", str(out), "--workers", "1"]) == 0
    results = sorted(out.glob("points/*/result.json"))
    assert len(results) == 2
    finals = set()
    for path in results:
        data = json.loads(path.read_text(encoding="utf-8"))
        finals.add(data["problem"]["horizon"]["t_final"])
        capsys.readouterr()
        code = main(["--fmu-dir", str(fmu_dir), "check", str(path), "--no-write"])
        out_text = capsys.readouterr().out
        assert code == 0 and "[FAIL]" not in out_text, out_text
        # and a point tampered with is refused as a single solve would be
        data.pop("certificate", None)
        data["pulses"]["widths"][0] *= 0.99
        code, failed, _ = check(data, tmp_path, fmu_dir, capsys)
        assert code == 1 and "objective reproduced" in failed, failed
    assert finals == {0.3, 0.4}


# ----------------------------------------------------------------------------------------
# sessions: `fatigue-opt check DIR/session.json` replays every train from the model's rest
# state on the certificate's path (certify.session_file); the train certificate alone
# (certify.session) sees one train


@pytest.fixture(scope="module")
def session(fmu_dir, tmp_path_factory):
    from fatigue_opt.session_problem import load_session
    from fatigue_opt.solvers.session import solve_session_to

    problem = load_session(paths.PROBLEMS / "sessions" / "session_short.toml")
    out = tmp_path_factory.mktemp("session")
    data = solve_session_to(problem, out, fmu_dir, certify=True)
    return problem, data, out


def check_session(data: dict, tmp_path, fmu_dir, capsys) -> tuple[int, list[str], str, str]:
    """(exit code, names of the failed conditions, stdout, stderr) of `fatigue-opt check` on a
    session file holding `data`."""
    path = tmp_path / "session.json"
    path.write_text(json.dumps(data), encoding="utf-8")
    capsys.readouterr()
    code = main(["--fmu-dir", str(fmu_dir), "check", str(path), "--no-write"])
    out, err = capsys.readouterr()
    assert "Traceback" not in err, err
    return code, [line.split("] ", 1)[1].split(": residual")[0] for line in out.splitlines() if "[FAIL]" in line], \
        out, err


def test_a_session_file_without_a_train_state_is_broken(session, fmu_dir, tmp_path, capsys):
    data = copy.deepcopy(session[1])
    del data["trains"][1]["end_state"]
    code, _, _, err = check_session(data, tmp_path, fmu_dir, capsys)
    assert code == 2 and "session train 2: expected a train with" in err and len(err.splitlines()) == 1, err


def test_a_session_pulse_time_moved_is_rejected_by_train_and_pulse(session, fmu_dir, tmp_path, capsys):
    data = copy.deepcopy(session[1])
    data["trains"][2]["times"][3] += 1e-3  # 1 ms late
    code, failed, out, _ = check_session(data, tmp_path, fmu_dir, capsys)
    assert code == 1 and "pulse times on the problem's grid" in failed, out
    assert "session train 3: pulse 4 at 0.151 s, the grid puts it at 0.15 s" in out, out


def test_a_session_state_value_altered_is_rejected_by_train_and_state(session, fmu_dir, tmp_path, capsys):
    data = copy.deepcopy(session[1])
    data["trains"][3]["start_state"]["A"] *= 1.001  # the state handed to train 4, 0.1 % stronger
    code, failed, out, _ = check_session(data, tmp_path, fmu_dir, capsys)
    assert code == 1 and failed == ["hand-over: each train starts where the previous one ended"], out
    assert "session train 4: start state (the state handed over) A stored" in out, out


def test_a_session_force_value_altered_is_rejected_by_train_and_time(session, fmu_dir, tmp_path, capsys):
    problem, data, _ = session
    data = copy.deepcopy(data)
    data["trains"][1]["checks"][0] += 0.5  # N
    code, failed, out, _ = check_session(data, tmp_path, fmu_dir, capsys)
    assert code == 1 and failed == ["stored forces reproduced"], out
    assert f"session train 2: F at t = {problem.check_times()[0]:.6g} s stored" in out, out


def test_a_baseline_force_altered_is_rejected_by_baseline_and_train(session, fmu_dir, tmp_path, capsys):
    data = copy.deepcopy(session[1])
    data["baselines"]["constant 33 Hz"]["trains"][4]["checks"][-1] *= 1.01
    code, failed, out, _ = check_session(data, tmp_path, fmu_dir, capsys)
    assert code == 1 and failed == ["stored forces reproduced"], out
    assert "constant 33 Hz train 5: F at t = 0.4 s" in out, out


def certified_train(session) -> dict:
    """The last train (K = 0: chosen by a one-train window, so certified), as stored."""
    problem, data, _ = session
    train = data["trains"][-1]
    assert train["window"] == 1 and train["solver"]["certificate"]["verdict"] == "holds"
    return copy.deepcopy(train)


def failed_conditions(certificate: dict) -> list[str]:
    return [c["name"] for c in certificate["conditions"] if c["verdict"] == "fails"]


def test_the_stored_session_train_certifies_again(session):
    from fatigue_opt.certify.session import certify_train

    assert certify_train(session[0], certified_train(session))["verdict"] == "holds"


def test_a_session_train_with_an_amplitude_moved_is_refused(session):
    from fatigue_opt.certify.session import certify_train

    train = certified_train(session)
    k = max(range(len(train["amplitudes"])), key=lambda i: train["amplitudes"][i])
    train["amplitudes"][k] *= 0.99  # the strongest pulse 1 % weaker
    failed = failed_conditions(certify_train(session[0], train))
    assert "stored forces and A reproduced on the symbolic path" in failed, failed


def test_a_session_train_with_its_start_state_altered_is_refused(session):
    from fatigue_opt.certify.session import certify_train

    train = certified_train(session)
    train["start_state"]["A"] *= 1.01
    failed = failed_conditions(certify_train(session[0], train))
    assert "stored forces and A reproduced on the symbolic path" in failed, failed


@pytest.mark.parametrize("amplitude", [-0.2, 1.3])
def test_a_session_train_with_an_amplitude_outside_its_domain_is_refused_by_name(session, amplitude):
    # before the domain condition these failed only through the replay and the KKT (which took
    # eta = 1.3 as at its upper bound); eta_1 = -0.2 on another session's train crashed CVODES
    from fatigue_opt.certify.session import certify_train

    train = certified_train(session)
    train["amplitudes"][0] = amplitude
    certificate = certify_train(session[0], train)
    assert certificate["verdict"] == "fails" and "amplitudes within [0, 1]" in failed_conditions(certificate)


def test_a_broken_hand_over_between_session_trains_is_detected(session, fmu_dir, tmp_path, capsys):
    # the saved numbers agree with each other (train 4 ends where train 5 starts): only an
    # integration of train 4 that does not trust them finds that Km is not what its pulses give
    data = copy.deepcopy(session[1])
    trains = data["trains"]
    trains[-2]["end_state"]["Km"] *= 1.5
    trains[-1]["start_state"]["Km"] = trains[-2]["end_state"]["Km"]
    code, failed, out, _ = check_session(data, tmp_path, fmu_dir, capsys)
    assert code == 1 and "hand-over: each train starts where the previous one ended" in failed, out
    assert "stored end states reproduced" in failed, out
    assert "session train 5: start state (the state handed over) Km stored" in out, out
