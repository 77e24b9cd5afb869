"""`fatigue-opt check`: a result is certified only if it is the problem's, feasible, reproduced
and satisfies the necessary conditions of optimality.

In this order, on a path independent of the FMU and of the optimizer (the Modelica source
through pymoca and CasADi, integrated by CVODES; see symbolic.py):
1. provenance.py: the solve finished; the result's FMU is this project's build (by SHA-256).
2. feasibility.py: every constraint of the stored problem holds for the stored strategy.
3. replay.py: the strategy simulated again gives every stored number, in its declared unit.
4. effort.py / pulses.py: Pontryagin-type necessary conditions (costate, KKT).
An infeasible strategy gets no optimality conditions: they mean nothing off the feasible set.

Broken or wrong. A file is broken (CertificateError, exit 2 with one line) when it cannot
describe a result of this project: unreadable, missing or mistyped keys, shapes that do not fit
the problem (interval or pulse count), values outside the domain the Modelica source declares
(min/max, asserts on parameters: amplitudes in [0, 1], times >= 0 and not decreasing), or a
strategy the integrator cannot simulate (B = 1e300). A well-formed result is wrong (verdict
fails, exit 1) when a condition fails: a violated constraint of the problem (bounds, fixed
values, t_1 = 0, gaps), a stored number the strategy does not give or in another unit than
the declared one, an unfinished solve, an FMU that is not this project's build, or a failed
optimality condition.

A certificate read from a file is a claim: what shows one (reports, the API, the desktop tool)
computes it again first (trust.py).
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from fatigue_opt.results import check_result, read_json, result_problem, write_atomic
from fatigue_opt.certify.conditions import CertificateError, verdict
from fatigue_opt.certify.provenance import project_fmu, status_condition
from fatigue_opt.certify.symbolic import symbolic_model
from fatigue_opt.certify.trust import Fresh
from fatigue_opt.kinds import kind_named

__all__ = ["CertificateError", "certify_file", "certify_result", "format_certificate"]


def certify_result(data: dict, fmu_dir: Path | None = None, source: str = "result") -> dict:
    """The certificate of a checked result (load_result's data), marked as made in this process
    (certify.trust); CertificateError if broken."""
    try:
        problem = result_problem(data)
    except ValueError as exc:
        raise CertificateError(str(exc)) from None
    sm = symbolic_model(problem.model)
    try:
        return Fresh(_certify(sm, problem, data, fmu_dir, source), of=data)
    except RuntimeError as exc:  # CasADi and CVODES report failures so, and so does the FMU driver
        # CasADi's last line names the solver's return code; the ones before it are call sites
        last = next((line.strip() for line in reversed(str(exc).splitlines()) if line.strip()), type(exc).__name__)
        raise CertificateError(f"{source}: the strategy cannot be simulated: {last.split(': ', 1)[-1][:300]}") \
            from None


def _certify(sm, problem, data: dict, fmu_dir: Path | None, source: str) -> dict:
    kind = kind_named(problem.kind)
    conditions = [status_condition(data["status"], source)]
    identity, fmu_path = project_fmu(problem.model, data["solver"], fmu_dir, source)
    conditions.append(identity)
    feasibility, strategy = kind.feasibility(sm, problem, data, source)
    conditions += feasibility
    certificate = {"model": sm.name, "objective": None}
    if verdict(feasibility) == "fails":
        certificate["method"] = "the strategy violates the problem's constraints: optimality not checked"
    else:
        optimality, details = kind.optimality(sm, problem, data, strategy, fmu_path, source)
        conditions += optimality
        certificate.update(details)
    certificate["verdict"] = verdict(conditions)
    certificate["conditions"] = conditions
    if certificate["objective"] is not None:
        published = kind.published(problem, certificate["objective"], certificate["verdict"], data["status"],
                                   strategy)
        if published:
            certificate["published"] = published
    return certificate


def certify_file(path: str | Path, write: bool = True, fmu_dir: Path | None = None) -> dict:
    """Check a result file or a session file (certify.session_file); with `write`, add the
    certificate to it (atomically)."""
    from fatigue_opt.certify.session_file import certify_session, is_session

    data = read_json(path)
    if is_session(data):
        certificate = certify_session(data, fmu_dir, str(path))
    else:
        check_result(data, str(path))
        certificate = certify_result(data, fmu_dir, str(path))
    if write:
        data["certificate"] = certificate
        write_atomic(Path(path), json.dumps(data, indent=1, allow_nan=False, default=_plain_number))
    return certificate


def _plain_number(value):
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    raise TypeError(type(value))


def format_certificate(certificate: dict) -> str:
    lines = [f"necessary conditions ({certificate['model']}): {certificate['verdict'].upper()}"]
    for c in certificate["conditions"]:
        mark = {"holds": "ok  ", "fails": "FAIL", "info": "info"}[c["verdict"]]
        bound = f" (tolerance {c['tolerance']:.1e})" if c["verdict"] != "info" else ""
        lines.append(f"  [{mark}] {c['name']}: residual {c['residual']:.3e}{bound}")
        if c["verdict"] == "fails":
            lines.append(f"         {c['description']}")
    published = certificate.get("published")
    if published:
        lines.append(f"  published: {published['strategy']}: "
                     f"{'could be optimal' if published['could_be_optimal'] else 'cannot be optimal'}: "
                     f"{published['reason']}")
    return "\n".join(lines)
