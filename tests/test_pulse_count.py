"""A cost per pulse ([objective_pulses.pulse_count]): J = F(T) - cost * n with the count n in a
range, solved by enumeration (each count's pulse times, then the best J(n)). The example
ding2003_pulse_count: every count solved, the chosen one the best row, reached by two starts to
1e-6 and certified; its train 1 % off refused, and a record claiming a better count refused."""
from __future__ import annotations

import copy
import dataclasses
import tomllib

import numpy as np
import pytest

from fatigue_opt import api, paths
from fatigue_opt.certify import certify_result
from fatigue_opt.problems import ProblemError, load_problem, problem_from_dict, problem_to_dict

EXAMPLE = paths.PROBLEMS / "ding2003_pulse_count.toml"


@pytest.fixture(scope="module")
def solved(fmu_dir):
    problem = load_problem(EXAMPLE)
    problem = dataclasses.replace(problem, solver=dataclasses.replace(problem.solver, starts=2))
    solution, data = api.solve_and_certify(problem, fmu_dir)
    return problem, solution, data


def test_the_table_reads_with_the_count_defaulting_to_the_largest_and_round_trips():
    problem = load_problem(EXAMPLE)
    assert (problem.counts, problem.pulse_cost, problem.count) == ((2, 8), 20.0, 8)
    assert problem.count_cost() == -160.0
    value, gradient = problem.charge_term({"amplitudes": [1.0] * 8})  # the count's price, nothing per amplitude
    assert value == -160.0 and not gradient["amplitudes"].any()
    at_five = problem_from_dict({**problem_to_dict(problem), "pulses": {**problem_to_dict(problem)["pulses"], "count": 5}})
    assert at_five.count == 5 and at_five.counts == (2, 8)
    assert problem_from_dict(problem_to_dict(problem), problem.source) == problem


def test_every_count_is_solved_and_the_best_is_kept(solved):
    problem, solution, data = solved
    rows = data["solver"]["counts"]
    assert [r["count"] for r in rows] == list(range(2, 9))
    assert all(r["status"] == "converged" for r in rows)
    best = max(rows, key=lambda r: r["objective"])
    assert data["problem"]["pulses"]["count"] == best["count"] == len(data["pulses"]["times"])
    for r in rows:  # J(n) = F(T) - cost * n, row by row
        assert r["objective"] == pytest.approx(r["F"] - 20.0 * r["count"], abs=1e-9)
    assert data["objective"] == pytest.approx(data["final_state"]["F"] - 20.0 * best["count"], abs=1e-9)
    # the price changes the answer: without it the most pulses give the most force
    assert max(rows, key=lambda r: r["F"])["count"] == 8 and best["count"] < 8


def test_the_chosen_count_is_reached_by_two_starts_and_certified(solved):
    problem, solution, data = solved
    starts = data["solver"]["start_objectives"]
    assert len(starts) == 2 and abs(starts[0] - starts[1]) <= 1e-6 * abs(solution.objective)
    assert data["certificate"]["verdict"] == "holds", data["certificate"]["conditions"]
    names = [c["name"] for c in data["certificate"]["conditions"] if c["verdict"] == "holds"]
    assert "pulse count the best of the counts solved" in names
    assert any(n.startswith("KKT stationarity") for n in names)


def test_a_train_one_percent_off_is_refused(solved, fmu_dir):
    problem, solution, data = solved
    chosen = problem_from_dict(data["problem"], "result")
    moved = np.array(data["pulses"]["times"])
    moved[1] *= 0.99  # pulse 2, 1 % earlier (its gaps are inactive)
    assert np.diff(moved).min() > chosen.min_interval
    _, off = api.solve_and_certify(chosen, fmu_dir, strategy=(moved, data["pulses"]["amplitudes"]))
    failed = [c["name"] for c in off["certificate"]["conditions"] if c["verdict"] == "fails"]
    assert off["certificate"]["verdict"] == "fails" and any(n.startswith("KKT stationarity") for n in failed), failed
    assert off["objective"] < solution.objective


def test_a_record_claiming_a_better_count_is_refused(solved, fmu_dir):
    problem, solution, data = solved
    tampered = copy.deepcopy(data)
    tampered.pop("certificate")
    other = next(r for r in tampered["solver"]["counts"] if r["count"] != data["problem"]["pulses"]["count"])
    other["objective"] = data["objective"] + 1.0  # N: a count said to do better than the one stored
    certificate = certify_result(tampered, fmu_dir)
    failed = [c["name"] for c in certificate["conditions"] if c["verdict"] == "fails"]
    assert certificate["verdict"] == "fails" and failed == ["pulse count the best of the counts solved"], failed


BASE = ('[model]\nname = "DingForceFatigue"\n[pulses]\nmin_interval = 0.01\n{pulses}\n[objective_pulses]\n'
        '[objective_pulses.pulse_count]\n{table}\n')


@pytest.mark.parametrize("pulses, table, key, expected", [
    ("", "cost = 0.0\ncounts = [2, 8]", "[objective_pulses.pulse_count] cost", "expected a positive cost per pulse"),
    ("", "cost = 1.0\ncounts = [3, 2]", "[objective_pulses.pulse_count] counts", "1 <= low <= high"),
    ("", "cost = 1.0\ncounts = [2.5, 4]", "[objective_pulses.pulse_count] counts", "integers"),
    ("", "cost = 1.0", "[objective_pulses.pulse_count] counts", "missing"),
    ("", "cost = 1.0\ncounts = [2, 41]", "[objective_pulses.pulse_count] counts", "infeasible: 41 pulses"),
    ("count = 9", "cost = 1.0\ncounts = [2, 8]", "[pulses] count", "expected a count in counts = [2, 8]"),
    ("times = [0.0, 0.1]", "cost = 1.0\ncounts = [2, 2]", "[pulses] times", "not with [objective_pulses.pulse_count]"),
    ("", "cost = 1.0\ncounts = [2, 8]\nn = 3", "[objective_pulses.pulse_count] n", "unknown key"),
])
def test_pulse_count_mistakes_name_the_key(pulses, table, key, expected):
    with pytest.raises(ProblemError) as error:
        problem_from_dict(tomllib.loads(BASE.format(pulses=pulses, table=table)), "t.toml")
    assert error.value.key == key and expected in str(error.value), str(error.value)


def test_the_report_lists_the_counts_solved(solved):
    from fatigue_opt.kinds.pulses import problem_rows

    _, _, data = solved
    rows = dict(problem_rows(data))
    assert rows["objective"] == "maximize F(T) − 20·n"
    n = data["problem"]["pulses"]["count"]
    assert rows["pulse count"].startswith(f"n = {n}, the best of n = 2..8 solved one by one (J per n: 2: ")
    assert f"{n}: {data['objective']:.6g}" in rows["pulse count"]


def test_a_record_without_its_counts_is_not_certified(solved, fmu_dir):
    from fatigue_opt.certify.conditions import CertificateError

    _, _, data = solved
    tampered = copy.deepcopy(data)
    tampered.pop("certificate")
    tampered["solver"]["counts"] = tampered["solver"]["counts"][:-1]  # count 8 left out
    with pytest.raises(CertificateError, match=r"solver.counts: expected one row per count 2..8"):
        certify_result(tampered, fmu_dir)


def test_a_cancelled_enumeration_is_refused_not_an_error(fmu_dir):
    """Cancelled after the first count: the solution of what was solved, and a certificate that
    fails (the solve did not finish, nor did the counts) instead of an error."""
    from fatigue_opt.progress import Monitor
    from fatigue_opt.results import solution_to_dict

    class StopAfterFirst(Monitor):
        def iteration(self, *args):
            super().iteration(*args)
            self.cancel()

    problem = dataclasses.replace(load_problem(EXAMPLE), solver=dataclasses.replace(load_problem(EXAMPLE).solver,
                                                                                      starts=1))
    solution = api.solve(problem, fmu_dir, monitor=StopAfterFirst())
    assert solution.status == "cancelled" and len(solution.solver["counts"]) == 1
    certificate = certify_result(solution_to_dict(solution), fmu_dir)
    failed = [c["name"] for c in certificate["conditions"] if c["verdict"] == "fails"]
    assert certificate["verdict"] == "fails" and "pulse count the best of the counts solved" in failed, failed


def _without_certificate(data: dict) -> dict:
    tampered = copy.deepcopy(data)
    tampered.pop("certificate", None)
    return tampered


def _failing(certificate: dict) -> list[str]:
    return [c["name"] for c in certificate["conditions"] if c["verdict"] == "fails"]


def test_every_count_s_train_is_checked_on_an_honest_record(solved):
    _, _, data = solved
    conditions = {c["name"]: c for c in data["certificate"]["conditions"]}
    assert conditions["every count solved"]["verdict"] == "holds"
    assert conditions["the other counts' trains feasible and stationary"]["verdict"] == "holds"
    assert all(len(r["pulses"]["times"]) == r["count"] for r in data["solver"]["counts"])


@pytest.fixture(scope="module")
def graft(solved, fmu_dir):
    """An outside review's forgery: the optimum at 5 pulses (worse than the best count) stored
    under the whole problem, with the honest record of the other counts."""
    problem, _, data = solved
    at_five = dataclasses.replace(problem, count=5, counts=(5, 5))
    _, five = api.solve_and_certify(at_five, fmu_dir, certify=False)
    assert five["objective"] < data["objective"] - 1.0
    forged = _without_certificate(five)
    forged["problem"] = copy.deepcopy(data["problem"])
    forged["problem"]["pulses"]["count"] = 5
    forged["solver"]["counts"] = copy.deepcopy(data["solver"]["counts"])
    next(r for r in forged["solver"]["counts"] if r["count"] == 5)["objective"] = five["objective"]
    return forged


def test_other_counts_marked_failed_are_not_a_pass(graft, fmu_dir):
    forged = copy.deepcopy(graft)
    for row in forged["solver"]["counts"]:
        if row["count"] != 5:
            row["status"] = "failed"
    certificate = certify_result(forged, fmu_dir)
    assert certificate["verdict"] == "fails" and _failing(certificate) == ["every count solved"], _failing(certificate)


def test_other_counts_with_lowered_objectives_are_refused(graft, fmu_dir):
    forged = copy.deepcopy(graft)
    for row in forged["solver"]["counts"]:
        if row["count"] != 5:
            row["objective"] = min(row["objective"], forged["objective"] - 1.0)
    certificate = certify_result(forged, fmu_dir)
    assert certificate["verdict"] == "fails" and "pulse count the best of the counts solved" in _failing(certificate)


def test_the_graft_as_it_stands_is_refused(graft, fmu_dir):
    certificate = certify_result(graft, fmu_dir)
    assert certificate["verdict"] == "fails" and _failing(certificate) == ["pulse count the best of the counts solved"]


def test_another_count_s_train_that_is_not_stationary_is_refused(solved, fmu_dir):
    """A worse train stored, with its own J, for the best count's neighbour: its J is honest
    and below the chosen one's, but it is no optimum at its count."""
    problem, _, data = solved
    tampered = _without_certificate(data)
    row = next(r for r in tampered["solver"]["counts"] if r["count"] == data["problem"]["pulses"]["count"] - 1)
    at_m = dataclasses.replace(problem, count=row["count"])
    even = at_m.start_times()
    _, evaluated = api.solve_and_certify(at_m, fmu_dir, certify=False, strategy=(even, [1.0] * row["count"]))
    row["pulses"] = {"times": even, "amplitudes": [1.0] * row["count"]}
    row["objective"] = evaluated["objective"]
    assert row["objective"] < data["objective"]
    certificate = certify_result(tampered, fmu_dir)
    assert _failing(certificate) == ["the other counts' trains feasible and stationary"], _failing(certificate)


def test_a_row_without_its_train_is_not_certified(solved, fmu_dir):
    from fatigue_opt.certify.conditions import CertificateError

    _, _, data = solved
    tampered = _without_certificate(data)
    del next(r for r in tampered["solver"]["counts"] if r["count"] == 2)["pulses"]
    with pytest.raises(CertificateError, match=r"solver.counts, count 2: a pulse result needs pulses.times"):
        certify_result(tampered, fmu_dir)


def test_the_chosen_count_s_row_holds_the_result_s_train(solved, fmu_dir):
    from fatigue_opt.certify.conditions import CertificateError

    _, _, data = solved
    n = data["problem"]["pulses"]["count"]
    tampered = _without_certificate(data)
    row = next(r for r in tampered["solver"]["counts"] if r["count"] == n)
    row["pulses"]["times"] = row["pulses"]["times"][:2]  # an outside review's: a 2-pulse train in the chosen row
    with pytest.raises(CertificateError, match=rf"solver.counts, count {n}: 2 pulse times for count = {n}"):
        certify_result(tampered, fmu_dir)
    row["pulses"]["times"] = list(np.array(data["pulses"]["times"]) * 0.999)
    assert _failing(certify_result(tampered, fmu_dir)) == ["the other counts' trains feasible and stationary"]


def test_a_row_s_price_per_pulse_and_status_are_checked(solved, fmu_dir):
    from fatigue_opt.certify.conditions import CertificateError

    _, _, data = solved
    tampered = _without_certificate(data)
    tampered["solver"]["counts"][0]["pulse_cost"] = 0.0
    assert _failing(certify_result(tampered, fmu_dir)) == ["the other counts' trains feasible and stationary"]
    tampered = _without_certificate(data)
    tampered["solver"]["counts"][0]["status"] = "bogus"
    with pytest.raises(CertificateError, match="solver.counts, count 2: status is 'bogus'"):
        certify_result(tampered, fmu_dir)

