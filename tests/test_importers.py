"""Every FMU in the outside importers of ../shared/importers (issue 12): fmusim (C, 0.0.39),
fmusim-rs (0.8.0), the FMU Compliance Checker and OMSimulator, FMI 2.0 and 3.0, Model Exchange
and Co-Simulation where each importer supports it. Each run must give the published numbers and
print no warning. Skipped, with the reason, where ../shared/importers/bin is absent."""
from __future__ import annotations

import csv
import os
import re
import subprocess
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

import reference_models as ref

ROOT = Path(__file__).resolve().parents[1]
# beside the repository, as in CI's fresh clone; FATIGUE_OPT_IMPORTERS names another place (a git worktree)
BIN = Path(os.environ.get("FATIGUE_OPT_IMPORTERS", ROOT.parent / "shared" / "importers")) / "bin"
pytestmark = pytest.mark.skipif(not BIN.is_dir(), reason=f"the third-party importers are not on this machine "
                                f"(no {BIN}: ../shared/importers/bin beside the repository)")
TOLERANCE = 1e-10  # the FMUs' DefaultExperiment; fmusim's own default (1e-4) would hide nothing but accuracy
TIMEOUT = 300


@dataclass(frozen=True)
class Case:
    model: str
    stop: float
    expected: dict  # variable -> (value, absolute tolerance): the published digits
    effort: float | None = None  # constant input B, for the model that has an input


FORCE = (292.5694, 5e-5)  # N, F(0.4 s) on the seed train (Bakir et al., Table 1)
CASES = [
    Case("DingForceFatigue", 0.4, {"F": FORCE}),
    Case("BakirInitialTrain", 0.4, {"muscle.F": FORCE}),
    Case("ConstantEffort", 30.0, {"muscle.a": (2286.342, 5e-4), "muscle.c": (300.0, 5e-4)}),
    Case("ThreeCompartment", 30.0, {"a": (2286.342, 5e-4), "c": (300.0, 5e-4)}, effort=10.0),
]
# (importer, FMI version, interface) -> why the importer cannot run it
UNSUPPORTED = {
    ("fmusim-rs", 3, "me"): "fmusim-rs 0.8.0 cannot instantiate any FMI 3.0 Model Exchange FMU (a bug in fmi-rs, "
                            "also with the Reference FMUs)",
    ("fmuCheck", 3, "me"): "the FMU Compliance Checker reads FMI 1.0 and 2.0 only",
    ("fmuCheck", 3, "cs"): "the FMU Compliance Checker reads FMI 1.0 and 2.0 only",
    ("OMSimulator", 3, "me"): "OMSimulator does not import FMI 3.0 Model Exchange",
}
IMPORTERS = ["fmusim", "fmusim-rs", "fmuCheck", "OMSimulator"]


def run(command: list, cwd: Path) -> str:
    done = subprocess.run([str(c) for c in command], cwd=cwd, capture_output=True, text=True, timeout=TIMEOUT)
    output = done.stdout + done.stderr
    assert done.returncode == 0, f"{command[0]} failed ({done.returncode}):\n{output[-3000:]}"
    return output


def last_row(path: Path) -> dict[str, float]:
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    header = [h.strip().strip('"') for h in rows[0]]
    return {name: float(value) for name, value in zip(header, rows[-1])}


def input_file(case: Case, directory: Path) -> Path | None:
    if case.effort is None:
        return None
    path = directory / "input.csv"
    path.write_text(f"time,B\n0,{case.effort}\n{case.stop},{case.effort}\n")
    return path


def no_warning(output: str):
    """fmusim and fmusim-rs print a line for each FMU message of status Warning or worse."""
    bad = [line for line in output.splitlines() if re.search(r"warning|error|fail", line, re.IGNORECASE)]
    assert not bad, "\n".join(bad[:10])


def fmusim(path: Path, case: Case, kind: str, tmp: Path, solver: str = "cvode") -> dict[str, float]:
    out = tmp / "out.csv"
    command = [BIN / "fmusim", "--interface-type", kind, "--tolerance", TOLERANCE, "--stop-time", case.stop,
               "--output-file", out, *(["--solver", solver] if kind == "me" else [])]
    for name in case.expected:
        command += ["--output-variable", name]
    if (inputs := input_file(case, tmp)) is not None:
        command += ["--input-file", inputs]
    no_warning(run(command + [path], tmp))
    return last_row(out)


def fmusim_rs(path: Path, case: Case, kind: str, tmp: Path) -> dict[str, float]:
    out = tmp / "out.csv"
    command = [BIN / "fmusim-rs", "simulate", "--interface-type", kind, "--tolerance", TOLERANCE, "--set-tolerance",
               "--stop-time", case.stop, "--output-file", out]
    for name in case.expected:
        command += ["--output-variable", name]
    if (inputs := input_file(case, tmp)) is not None:
        command += ["--input-file", inputs]
    no_warning(run(command + [path], tmp))
    no_warning(run([BIN / "fmusim-rs", "validate", path], tmp))
    return last_row(out)


def fmu_check(path: Path, case: Case, kind: str, tmp: Path, step: float | None = None) -> dict[str, float]:
    out = tmp / "out.csv"
    command = [BIN / "fmuCheck", "-k", kind, "-l", 3, "-f", "-s", case.stop, "-o", out]
    if step is not None:
        command += ["-h", step]
    if (inputs := input_file(case, tmp)) is not None:
        command += ["-i", inputs]
    output = run(command + [path], tmp)
    assert re.search(r"FMU reported:\s+0 warning\(s\) and error\(s\)", output), output[-2000:]
    assert re.search(r"Checker reported:\s+0 Warning\(s\)\s+0 Error\(s\)", output), output[-2000:]
    return last_row(out)


def fmu_check_euler(path: Path, case: Case, tmp: Path) -> dict[str, float]:
    """fmuCheck's ME mode is explicit Euler with a fixed step h: its error is c*h + O(h^2), so two
    runs (h, h/2) must show first order and their Richardson extrapolation 2 F(h/2) - F(h) has
    an error O(h^2) (below the published digits for these steps)."""
    h = case.stop / 40000
    coarse, fine = fmu_check(path, case, "me", tmp, h), fmu_check(path, case, "me", tmp, h / 2)
    for name, (value, _) in case.expected.items():
        if abs(coarse[name] - value) > 1e-3:  # c*h well above the rounding of the published value
            assert (coarse[name] - value) / (fine[name] - value) == pytest.approx(2.0, rel=0.1), name
    return {name: 2 * fine[name] - coarse[name] for name in case.expected}


def om_simulator(path: Path, case: Case, kind: str, tmp: Path, at: float | None = None,
                 change: tuple[str, float] | None = None) -> dict[str, float]:
    """A Lua script, as OMSimulator's users write it; with `change`, a parameter set at t = `at`."""
    lines = [f'oms_setTempDirectory("{tmp}")', 'oms_newModel("model")',
             f'oms_addSystem("model.root", {"oms_system_sc" if kind == "me" else "oms_system_wc"})',
             f'oms_addSubModel("model.root.fmu", "{path}")', 'oms_setResultFile("model", "")',
             f'oms_setStopTime("model", {case.stop!r})', f'oms_setTolerance("model", {TOLERANCE!r})']
    if case.effort is not None:
        lines.append(f'oms_setReal("model.root.fmu.B", {case.effort!r})')
    lines += ['oms_instantiate("model")', 'oms_initialize("model")']
    if change is not None:
        lines += [f'oms_stepUntil("model", {at!r})', f'oms_setReal("model.root.fmu.{change[0]}", {change[1]!r})']
    lines.append(f'oms_stepUntil("model", {case.stop!r})')
    for name in case.expected:
        lines.append(f'print("value {name} = " .. string.format("%.17g", oms_getReal("model.root.fmu.{name}")))')
    lines += ['oms_terminate("model")', 'oms_delete("model")']
    script = tmp / "run.lua"
    script.write_text("\n".join(lines) + "\n")
    output = run([BIN / "OMSimulator", f"--mode={kind}", script], tmp)
    values = {m.group(1): float(m.group(2)) for m in re.finditer(r"value (\S+) = (\S+)", output)}
    assert set(values) == set(case.expected), output[-2000:]
    # OMSimulator prints each message as "warning: ..." or "error: ..." (and a count when there are any)
    assert not re.search(r"^error:|[1-9][0-9]* errors$", output, re.MULTILINE), output[-3000:]
    warnings = re.findall(r"^warning:.*$", output, re.MULTILINE)
    if change is not None and kind == "me":  # the FMU says that the change waits for the next event
        assert warnings and all("Continuous-Time Mode" in w for w in warnings), output[-3000:]
    else:
        assert not warnings and not re.search(r"[1-9][0-9]* warnings$", output, re.MULTILINE), output[-3000:]
    return values


def simulate(importer: str, path: Path, case: Case, kind: str, tmp: Path) -> dict[str, float]:
    if importer == "fmusim":
        return fmusim(path, case, kind, tmp)
    if importer == "fmusim-rs":
        return fmusim_rs(path, case, kind, tmp)
    if importer == "fmuCheck":
        return fmu_check_euler(path, case, tmp) if kind == "me" else fmu_check(path, case, kind, tmp)
    return om_simulator(path, case, kind, tmp)


def _combinations():
    for importer in IMPORTERS:
        for version in (2, 3):
            for kind in ("me", "cs"):
                for case in CASES:
                    why = UNSUPPORTED.get((importer, version, kind))
                    marks = [pytest.mark.skip(reason=why)] if why else []
                    yield pytest.param(importer, version, kind, case, marks=marks,
                                       id=f"{importer}-fmi{version}-{kind}-{case.model}")


@pytest.mark.parametrize("importer, version, kind, case", list(_combinations()))
def test_every_fmu_gives_the_published_numbers_in_every_importer_without_a_warning(fmu, tmp_path, importer,
                                                                                     version, kind, case):
    # fmusim's CVODE (me) restarts only on valuesOfContinuousStatesChanged: 267.9 N before issue 12
    values = simulate(importer, fmu(case.model, version), case, kind, tmp_path)
    for name, (value, tolerance) in case.expected.items():
        assert values[name] == pytest.approx(value, abs=tolerance), name


def test_omsimulator_moves_a_coming_pulse_mid_run_in_model_exchange_and_gets_its_force(fmu, tmp_path):
    # OMSimulator sets the parameter while the FMU is in Continuous-Time Mode (refused before issue 12)
    case = Case("DingForceFatigue", 0.4, {"F": FORCE})
    values = om_simulator(fmu("DingForceFatigue", 2), case, "me", tmp_path, at=0.3, change=("t_pulse[8]", 0.36))
    expected = ref.ding(ref.BAKIR_TRAIN[:7] + [0.36], [1.0] * 8, 0.4, np.array([0.4]))[0, 1]
    assert values["F"] == pytest.approx(expected, rel=1e-7)


@pytest.mark.parametrize("version", [2, 3], ids=["fmi2", "fmi3"])
def test_omsimulator_moves_a_coming_pulse_mid_run_in_co_simulation(fmu, tmp_path, version):
    case = Case("DingForceFatigue", 0.4, {"F": FORCE})
    values = om_simulator(fmu("DingForceFatigue", version), case, "cs", tmp_path, at=0.3,
                          change=("t_pulse[8]", 0.36))
    expected = ref.ding(ref.BAKIR_TRAIN[:7] + [0.36], [1.0] * 8, 0.4, np.array([0.4]))[0, 1]
    assert values["F"] == pytest.approx(expected, rel=1e-7)


@pytest.mark.parametrize("kind", ["me", "cs"])
def test_fmusim_rs_resumes_from_a_saved_fmu_state_and_fires_the_remaining_pulses(fmu, tmp_path, kind):
    # fmusim-rs 0.8.0 does not re-enter Event Mode after an ME state restore: F = 51.6 N before issue 12
    path, state = fmu("DingForceFatigue", 2), tmp_path / "state.bin"
    first, second = tmp_path / "first.csv", tmp_path / "second.csv"
    common = [BIN / "fmusim-rs", "simulate", "--interface-type", kind, "--tolerance", TOLERANCE, "--set-tolerance"]
    no_warning(run(common + ["--stop-time", 0.2, "--final-fmu-state-file", state, "--output-file", first, path],
                   tmp_path))
    no_warning(run(common + ["--start-time", 0.2, "--stop-time", 0.4, "--initial-fmu-state-file", state,
                             "--output-file", second, path], tmp_path))
    assert last_row(second)["F"] == pytest.approx(FORCE[0], abs=FORCE[1])
