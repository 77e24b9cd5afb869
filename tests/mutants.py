"""make mutants: plant small bugs one at a time and check that the tests catch each.

Each mutant is (file, exact old snippet, new snippet, the tests that must catch it). It is
applied in a temporary copy of the repository (the working tree is never touched); the named
tests run there with the copy imported as fatigue_opt (see importable), and the copy is discarded. A mutant is killed
when its tests fail, survives when they pass. The run fails (exit 1) when any mutant survives,
when a snippet is not found exactly once (a stale mutant), or when its tests cannot run.

First the unmutated copy must pass every test file the mutants use. The FMUs are built once
and shared (FATIGUE_OPT_FMUS) by every mutant outside fmu_build/ and modelica/; a mutant there
builds its own in its copy.

    python tests/mutants.py [--list] [--no-baseline] [WORD ...]   # only mutants whose name has a WORD
Not collected by pytest (no test_ prefix); not part of `make test`.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
IGNORE = shutil.ignore_patterns(".git", ".venv", "build", "out", "__pycache__", ".pytest_cache", "*.unzipped")
TIMEOUT = 1200  # s per mutant


@dataclass(frozen=True)
class Mutant:
    name: str
    file: str
    old: str
    new: str
    tests: tuple[str, ...]  # pytest arguments: files and -k expressions

    @property
    def rebuilds_fmus(self) -> bool:
        return self.file.startswith(("fmu_build/", "modelica/"))


def m(name, file, old, new, *tests) -> Mutant:
    return Mutant(name, file, old, new, tests)


PINNED = "tests/test_pinned_tables.py"
BINDING = "tests/test_certificate_binding.py"
METRICS = "tests/test_pinned_metrics.py"
TRUST = "tests/test_check_trust.py"
CONDITIONS = "tests/test_check_conditions.py"
SIDES = "tests/test_replay_sides.py"
STARTS = "tests/test_pulse_optimizer.py"

MUTANTS = [
    # -- the tables print the published values in the recomputed columns ----------------------
    m("thesis summary: published a, b, c, ratios in the recomputed columns", "tools/studies/reproduce.py",
      "cells += [_number(p[k]), _number(q[k])]", "cells += [_number(p[k]), _number(p[k])]",
      PINNED, "-k", "thesis_summary"),
    m("thesis PDF: published a, b, c in the recomputed columns", "tools/report/pdf.py",
      'for k in ("a", "b", "c") for v in (p[k], q[k])]', 'for k in ("a", "b", "c") for v in (p[k], p[k])]',
      PINNED, "-k", "thesis_report_prints"),
    m("thesis PDF: published ratios in the recomputed columns", "tools/report/pdf.py",
      'for k in ("a_over_b", "a_over_c", "a_over_bc") for v in (p[k], q[k])]',
      'for k in ("a_over_b", "a_over_c", "a_over_bc") for v in (p[k], p[k])]',
      PINNED, "-k", "thesis_report_prints"),
    m("Bakir summary: published F(T) in the recomputed column", "tools/studies/reproduce.py",
      "{_number(r['published_F'], 5)} | {r['F']:.4f} |", "{_number(r['published_F'], 5)} | {r['published_F'] or r['F']:.4f} |",
      PINNED, "-k", "bakir_summary"),
    m("Bakir PDF: published F(T) in the recomputed column", "tools/report/pdf.py",
      '_num(r["published_F"], 5), _num(r["F"], 7),', '_num(r["published_F"], 5), _num(r["published_F"] or r["F"], 7),',
      PINNED, "-k", "bakir_summary"),
    m("Bakir rows: F(T) is the objective (wrong for the weighted problem)", "tools/studies/reproduce.py",
      '"published_F": None, "F": data["final_state"]["F"],', '"published_F": None, "F": data["objective"],',
      PINNED, "-k", "bakir_row_forces"),
    # -- numbers behind the tables --------------------------------------------------------------
    m("published-strategy bound loses /T (reproduction table)", "tools/studies/reproduce.py",
      'published["c"] ** 2 / t_final)', 'published["c"] ** 2)', PINNED, "-k", "bound_of_j1"),
    m("J of the baseline from c instead of int B^2", "tools/studies/reproduce.py",
      'baseline["metrics"], baseline["final_state"]["e"])', 'baseline["metrics"], baseline["final_state"]["c"])',
      PINNED, "-k", "row_numbers and J1"),
    m("problem page: the baseline's metrics as this strategy's", "tools/report/pdf.py",
      'row = [METRIC_LABELS[key], _num(data["metrics"].get(key))]',
      'row = [METRIC_LABELS[key], _num((baseline or data)["metrics"].get(key))]', PINNED, "-k", "problem_pages"),
    m("MF's terminal weight with the wrong sign", "tools/solvers/effort.py",
      '"bP": -w["MF"]', '"bP": w["MF"]', PINNED, "-k", "row_numbers and J2"),
    m("a/(b c) 4 % off", "tools/solution.py",
      '"a_over_bc": a / (b * c) if', '"a_over_bc": 1.04 * a / (b * c) if', METRICS, "-k", "not stored"),
    m("a/b computed as a/c", "tools/solution.py",
      '"a_over_b": a / b if b else', '"a_over_b": a / c if b and c else', METRICS, "-k", "not stored"),
    m("thesis' trapezoid replaced by a left Riemann sum", "tools/solution.py",
      'effort_metrics(float(np.trapezoid(trajectory["MA"], t)), float(np.trapezoid(trajectory["MF"], t)), c)',
      'effort_metrics(float(np.sum(np.diff(t) * np.asarray(trajectory["MA"])[:-1])), '
      'float(np.sum(np.diff(t) * np.asarray(trajectory["MF"])[:-1])), c)', METRICS, "-k", "not stored"),
    # -- optimizers ---------------------------------------------------------------------------
    m("interpulse constraint at half the minimum interval", "tools/solvers/pulses.py",
      "return np.diff(times) - gap", "return np.diff(times) - gap / 2", BINDING, "-k", "minimum_interval_is_certified"),
    m("upper bound on B ignored by the optimizer", "tools/solvers/effort.py",
      "None if problem.upper is None else upper)] * n", "None)] * n", BINDING, "-k", "binding_upper_bound_is_certified"),
    # -- command line -------------------------------------------------------------------------
    m("check always exits 0", "tools/cli.py",
      'return EXIT_OK if certificate["verdict"] == "holds" else EXIT_FAILED', "return EXIT_OK",
      BINDING, "-k", "tampered"),
    # -- FMU runtime and models (each builds its own FMUs) ----------------------------------------
    m("FMU: NaN check on inputs only (not on parameters)", "fmu_build/runtime/fmu_core.c",
      'if (!isfinite(x)) return core_fail(inst, ST_ERROR, "%s: value %g for %s is not finite"',
      'if (v->kind == VK_INPUT && !isfinite(x)) return core_fail(inst, ST_ERROR, "%s: value %g for %s is not finite"',
      "tests/test_pinned_fmu_nan.py"),
    m("FMU: Model Exchange states not checked for NaN", "fmu_build/runtime/fmu_core.c",
      "        if (!isfinite(x[i]))\n            return core_fail(inst, ST_ERROR, \"SetContinuousStates",
      "        if (0 && !isfinite(x[i]))\n            return core_fail(inst, ST_ERROR, \"SetContinuousStates",
      "tests/test_pinned_fmu_nan.py", "-k", "states_and_time"),
    m("FMU: a pulse that fired can be moved (issue 9)", "fmu_build/runtime/fmu_core.c",
      "    if (!(t > inst->start_time) || m->nr == 0 || memcmp(", "    if (1 || memcmp(",
      "tests/test_fmu_trust_values.py", "-k", "fired_pulse_cannot_be_moved"),
    m("FMU: a deserialized state's checksum not compared (issue 9)", "fmu_build/runtime/fmu_state.c",
      "if (st->checksum != checksum(st, size))", "if (0 && st->checksum != checksum(st, size))",
      "tests/test_fmu_trust_state.py", "-k", "flipped_byte"),
    m("ThreeCompartment: fatigue rate F 1 % off", "modelica/MuscleFatigue/ThreeCompartment.mo",
      'Types.Rate F(min=0) = 0.0206', 'Types.Rate F(min=0) = 0.020806',
      "tests/test_published_baselines.py", "-k", "constant_effort"),
    m("Ding: tau2*beta dropped from the force decay (seen by the second front end)",
      "modelica/MuscleFatigue/DingForceFatigue.mo",
      "der(F) = A*beta - F/(tau1 + tau2*beta);", "der(F) = A*beta - F/(tau1 + tau2);",
      "tests/test_frontend_rumoca.py", "-k", "sanity_force"),
    # -- the certificate's optimality conditions (tools/certify) ---------------------------------
    m("certificate: objective compared with itself (effort)", "tools/certify/replay.py",
      'conditions = [compare_objective(J, data["objective"], tolerance),',
      'conditions = [compare_objective(J, J, tolerance),', BINDING, "-k", "tampered and upper"),
    m("certificate: objective compared with itself (pulses)", "tools/certify/replay.py",
      'return [compare_objective(J, data["objective"], tolerance),',
      'return [compare_objective(J, J, tolerance),', BINDING, "-k", "tampered and gap"),
    m("certificate: effort tolerance widened 100x", "tools/certify/effort.py",
      "EFFORT_TOLERANCE = 1e-5", "EFFORT_TOLERANCE = 1e-3", BINDING, "-k", "effort_perturbation_ladder"),
    m("certificate: pulse tolerance widened 100x", "tools/certify/pulses.py",
      "PULSE_TOLERANCE = 1e-5", "PULSE_TOLERANCE = 1e-3", BINDING, "-k", "pulse_perturbation_ladder"),
    m("certificate: KKT multipliers with the wrong sign", "tools/certify/pulses.py",
      "mu, *_ = np.linalg.lstsq(A, -grad, rcond=None)", "mu, *_ = np.linalg.lstsq(A, grad, rcond=None)",
      BINDING, "-k", "minimum_interval_is_certified"),
    m("certificate: interpulse constraint gradients with the wrong sign (the bug fixed in 141063c)",
      "tools/certify/pulses.py",
      "            A[i, col] += 1.0  # times[i + 1] ends gap i\n        if i >= 1:\n"
      "            A[i - 1, col] -= 1.0  # times[i] starts it",
      "            A[i, col] -= 1.0  # times[i + 1] ends gap i\n        if i >= 1:\n"
      "            A[i - 1, col] += 1.0  # times[i] starts it", BINDING, "-k", "minimum_interval_is_certified"),
    m("certificate: negative multipliers accepted", "tools/certify/pulses.py",
      "max(0.0, -float(np.min(multipliers)))", "max(0.0, float(np.min(multipliers)))",
      BINDING, "-k", "minimum_interval_is_certified"),
    m("certificate: upper-bound residual with the wrong sign", "tools/certify/effort.py",
      "residual[at_upper] = np.maximum(0.0, -mean[at_upper])", "residual[at_upper] = np.maximum(0.0, mean[at_upper])",
      BINDING, "-k", "binding_upper_bound_is_certified"),
    m("certificate: lower-bound residual with the wrong sign", "tools/certify/effort.py",
      "residual[at_lower] = np.maximum(0.0, mean[at_lower])", "residual[at_lower] = np.maximum(0.0, -mean[at_lower])",
      "tests/test_adjoint.py", "-k", "certifies_every_thesis_optimum and J3"),
    m("certificate: published-strategy bound loses /T", "tools/certify/effort.py",
      'wb * m["c"] ** 2 / problem.t_final', 'wb * m["c"] ** 2', PINNED, "-k", "bound_of_j1"),
    m("certificate: pulse jump term with the wrong sign", "tools/certify/pulses.py",
      "jumps[j] = float(lam @ (f_before - f_after))", "jumps[j] = float(lam @ (f_after - f_before))",
      BINDING, "-k", "minimum_interval_is_certified"),
    m("certificate: one long interval integrated backward without checkpoints", "tools/certify/symbolic.py",
      "m = max(1, int(np.ceil((b - a) * rate / CHECKPOINT_STIFFNESS)))", "m = 1",
      CONDITIONS, "-k", "one_interval_gradient"),
    # -- the certificate's trust checks (issue 9): provenance, feasibility, replay ----------------
    m("check: an unfinished solve certified (status not checked)", "tools/certify/provenance.py",
      "0.0 if status in FINISHED else 1.0, 0.0)", "0.0, 0.0)", TRUST, "-k", "tampered_effort"),
    m("check: the FMU's SHA-256 not compared", "tools/certify/provenance.py",
      "matches = actual == recorded.lower()", "matches = actual is not None", TRUST, "-k", "tampered_effort"),
    m("check: the FMU taken from the path the result names", "tools/certify/provenance.py",
      "path = paths.fmu_path(model, fmu_dir)",
      'path = Path(solver["fmu"]) if isinstance(solver, dict) and "fmu" in solver else paths.fmu_path(model, fmu_dir)',
      TRUST, "-k", "never_opens"),
    m("check: effort bounds not checked", "tools/certify/feasibility.py",
      'max(0.0, float(violation[worst])), BOUND_TOLERANCE, "1/s")]', '0.0, BOUND_TOLERANCE, "1/s")]',
      TRUST, "-k", "lower_bound"),
    m("check: the effort a problem fixes not checked", "tools/certify/feasibility.py",
      "if problem.fixed is not None:", "if False:", TRUST, "-k", "effort_other_than_the_fixed"),
    m("check: interpulse gaps off by the tolerance", "tools/certify/feasibility.py",
      "max(0.0, gap - float(gaps[worst])), TIME_TOLERANCE", "max(0.0, gap - TIME_TOLERANCE - float(gaps[worst])), "
      "TIME_TOLERANCE", TRUST, "-k", "gap_short"),
    m("check: the last gap (to T) not a constraint", "tools/certify/feasibility.py",
      "gaps = np.diff(np.append(times, T))", "gaps = np.diff(times)", TRUST, "-k", "last_gap"),
    m("check: t_1 = 0 not checked", "tools/certify/feasibility.py",
      '(t_1 = {times[0]:.6g} s)", abs(float(times[0]))', '(t_1 = {times[0]:.6g} s)", 0.0', TRUST, "-k", "first_pulse"),
    m("check: the pulse times a problem fixes not checked", "tools/certify/feasibility.py",
      'if "times" not in problem.optimize:', "if False:", TRUST, "-k", "pulse_times_other_than_the_fixed"),
    m("check: values above the model's declared max accepted", "tools/certify/feasibility.py",
      "bad = np.flatnonzero((array < low) | (array > high))", "bad = np.flatnonzero(array < low)",
      TRUST, "-k", "broken_results"),
    m("check: optimality conditions run on an infeasible strategy", "tools/certify/__init__.py",
      'if verdict(feasibility) == "fails":', "if False:", TRUST, "-k", "lower_bound"),
    m("check: output agreement tolerance widened 100x", "tools/certify/replay.py",
      "AGREEMENT_PER_TOLERANCE = 1e3", "AGREEMENT_PER_TOLERANCE = 1e5", TRUST, "-k", "tampered_effort"),
    m("check: trajectory not compared", "tools/certify/replay.py",
      'if name == "time":\n            continue', "if True:\n            continue", TRUST, "-k", "tampered_effort"),
    m("check: metrics not compared", "tools/certify/replay.py",
      'if "metrics" in data:', "if False:", TRUST, "-k", "tampered_effort"),
    m("check: an algebraic variable's left side taken as its right", "tools/certify/replay.py",
      "for side in (self.left, self.right))", "for side in (self.right, self.right))", SIDES),
    m("check: an input's left side taken as its right", "tools/certify/replay.py",
      "return np.stack([u[self.left], u[self.right]], axis=1)", "return np.stack([u[self.right], u[self.right]], axis=1)",
      SIDES),
    m("check: the sample at t = 0 given the first segment on its left", "tools/certify/replay.py",
      "np.where(segment == 0, last + 1, segment - 1)", "np.where(segment == 0, 0, segment - 1)", SIDES),
    m("check: a sample on an edge given the segment before it on its right", "tools/certify/replay.py",
      "self.right = np.where(at_end, segment + 1, segment)", "self.right = np.where(at_end, segment, segment)", SIDES),
    # -- Cancel in a multi-start on several processes --------------------------------------------
    m("starts: a child's messages read until its pipe is empty, Cancel unheard meanwhile", "tools/solvers/pulses.py",
      "for _ in range(HEARD_AT_ONCE):\n            if monitor.cancelled or not receive.poll():",
      "while True:\n            if not receive.poll():", STARTS, "-k", "sends_faster"),
    m("starts: Cancel drops the finished starts of a child not yet heard of", "tools/solvers/pulses.py",
      "                what_is_left(receive)", "                pass", STARTS, "-k", "keeps_a_start"),
    m("starts: a child's failure heard after the Cancel raised, what the run kept lost", "tools/solvers/pulses.py",
      'late_failures.append(f"a start process failed (heard after the Cancel): {message[1]!r}")',
      "take_in(message)", STARTS, "-k", "heard_after"),
]


def apply(mutant: Mutant, copy: Path) -> str | None:
    """Plant the mutant in the copy; the reason it cannot be planted, if any."""
    path = copy / mutant.file
    if not path.is_file():
        return f"{mutant.file} does not exist"
    text = path.read_text()
    count = text.count(mutant.old)
    if count != 1:
        return f"the old snippet occurs {count} times in {mutant.file} (expected once): stale mutant"
    path.write_text(text.replace(mutant.old, mutant.new))
    return None


def shared_fmus(directory: Path) -> Path:
    """The FMUs of the unmutated sources, built once."""
    code = "import sys; from fatigue_opt.build.build import build_package; from fatigue_opt import paths; " \
           "build_package(paths.MODELICA, sys.argv[1])"
    subprocess.run([sys.executable, "-c", code, str(directory)], cwd=ROOT, check=True)
    return directory


def importable(copy: Path) -> Path:
    """A directory that, first on PYTHONPATH, makes the copy's sources the fatigue_opt package
    (as pyproject.toml's package-dir maps them), ahead of the checkout's editable install."""
    (copy / "tools" / "gui").symlink_to(copy / "gui")
    (copy / "tools" / "build").symlink_to(copy / "fmu_build")
    path = copy / ".import"
    path.mkdir()
    (path / "fatigue_opt").symlink_to(copy / "tools")
    return path


def pytest_in_copy(scratch: Path, fmus: Path | None, arguments: list[str], mutant: Mutant | None = None):
    """Run pytest in a fresh copy of the repository (with the mutant planted, if any)."""
    copy = scratch / "repo"
    shutil.rmtree(copy, ignore_errors=True)
    shutil.copytree(ROOT, copy, ignore=IGNORE)
    try:
        problem = apply(mutant, copy) if mutant else None
        if problem:
            return None, problem
        env = {**os.environ, "PYTHONPATH": str(importable(copy)), "QT_QPA_PLATFORM": "offscreen"}
        env.pop("FATIGUE_OPT_FMUS", None)
        if fmus is not None:
            env["FATIGUE_OPT_FMUS"] = str(fmus)
        command = [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", *arguments]
        try:
            return subprocess.run(command, cwd=copy, env=env, capture_output=True, text=True, timeout=TIMEOUT), None
        except subprocess.TimeoutExpired:
            return None, f"tests still running after {TIMEOUT} s"
    finally:
        shutil.rmtree(copy, ignore_errors=True)


def baseline(chosen: list[Mutant], scratch: Path, fmus: Path) -> bool:
    """Without a mutant, every test file the chosen mutants use must pass (else a 'kill' could
    be a broken test)."""
    files = sorted({t for mu in chosen for t in mu.tests if t.endswith(".py")})
    print(f"unmutated: {' '.join(files)}", flush=True)
    done, problem = pytest_in_copy(scratch, fmus, files)
    lines = [line for line in (done.stdout if done else "").splitlines() if line.strip()]
    print(f"{'':22s}{problem or lines[-1]}", flush=True)
    return done is not None and done.returncode == 0


def run(mutant: Mutant, scratch: Path, fmus: Path) -> tuple[str, str, float]:
    """(killed | survived | error, detail, seconds) of one mutant."""
    started = time.perf_counter()
    done, problem = pytest_in_copy(scratch, None if mutant.rebuilds_fmus else fmus, list(mutant.tests), mutant)
    seconds = time.perf_counter() - started
    if problem:
        return "error", problem, seconds
    lines = [line for line in done.stdout.splitlines() if line.strip()]
    summary = lines[-1] if lines else done.stderr.strip()[-200:]
    if done.returncode == 0:
        return "survived", summary, seconds
    if done.returncode == 1:  # a failed test, or a fixture the mutant broke
        caught = next((line for line in lines if line.startswith(("FAILED", "ERROR"))), summary)
        return "killed", caught[:160], seconds
    return "error", f"pytest exit {done.returncode}: {summary}", seconds


def main(argv: list[str]) -> int:
    words = [a for a in argv if not a.startswith("--")]
    chosen = [mu for mu in MUTANTS if not words or any(w.lower() in mu.name.lower() for w in words)]
    if "--list" in argv:
        for mu in chosen:
            print(f"{mu.name}  [{mu.file}]  {' '.join(mu.tests)}")
        return 0
    outcomes = []
    with tempfile.TemporaryDirectory(prefix="mutants_") as tmp:
        scratch = Path(tmp)
        fmus = shared_fmus(scratch / "fmus")
        if "--no-baseline" not in argv and not baseline(chosen, scratch, fmus):
            print("the tests fail without a mutant: fix them first")
            return 2
        for k, mutant in enumerate(chosen, start=1):
            verdict, detail, seconds = run(mutant, scratch, fmus)
            outcomes.append(verdict)
            print(f"[{k:2d}/{len(chosen)}] {verdict.upper():8s} {seconds:6.1f} s  {mutant.name}\n"
                  f"{'':22s}{detail}", flush=True)
    killed = outcomes.count("killed")
    print(f"\n{killed} of {len(outcomes)} mutants killed, {outcomes.count('survived')} survived, "
          f"{outcomes.count('error')} could not be run")
    return 0 if killed == len(outcomes) else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
