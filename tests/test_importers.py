"""Every FMU in the outside importers of ../shared/importers (issue 12): fmusim (C, 0.0.39),
fmusim-rs (0.8.0), the FMU Compliance Checker and OMSimulator, FMI 2.0 and 3.0, Model Exchange
and Co-Simulation where each importer supports it: every FMU that `fatigue-opt build` makes. Each
run must print no warning and give the expected numbers: the published ones for the seed models
(F(0.4 s) = 292.5694 N, a = 2286.342, c = 300), elsewhere an independent scipy integration of the
papers' equations (tests/reference_models.py, with the values of test_ding_family,
test_marion_models and test_models_veltink_xia), to 1e-6 relative; for the signal blocks the
stimulator's train and the PI law computed here. The stimulation-driven muscles get their Boolean
`pulse` input from a CSV file (fmusim, fmuCheck) or from Lua (OMSimulator), true for 0.5 ms at
each pulse time, on a 0.5 ms communication grid in Co-Simulation. Skipped, with the reason, where
../shared/importers/bin is absent or an importer cannot drive the case."""
from __future__ import annotations

import csv
import math
import os
import re
import subprocess
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import pytest
from fmpy import read_model_description
from scipy.integrate import solve_ivp

import reference_models as ref
import test_ding_family as ding_papers
import test_marion_models as marion_papers
import test_models_veltink_xia as effort_papers
from fatigue_opt.studies.published import BAKIR_TRAINS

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
    # variable -> (value, absolute tolerance), or a function giving them (an independent reference)
    expected: dict | Callable[[], dict]
    inputs: tuple = ()  # (time, {input: value}): piecewise constant, each row from its time on
    step: float | None = None  # communication step (s) where an input's change must be a communication point

    @property
    def id(self) -> str:
        return self.model if self.model not in _TWICE else f"{self.model}@{self.stop}s"

    def values(self) -> dict:
        if callable(self.expected):
            if self.expected not in _EXPECTED:  # by the reference itself: two cases of a model differ
                _EXPECTED[self.expected] = self.expected()
            return _EXPECTED[self.expected]
        return self.expected


_EXPECTED: dict[Callable, dict] = {}
RELATIVE = 1e-6  # of an independent reference's value: CVODE and the FMUs' own integrator at tolerance 1e-10
FORCE = (292.5694, 5e-5)  # N, F(0.4 s) on the seed train (Bakir et al., Table 1)
BAKIR = ref.BAKIR_TRAIN  # s, the default train of the parameter-train models (Bakir et al.'s initial train)
INDIRECT = BAKIR_TRAINS["indirect"][0]  # s, the Stimulator's default train (Bakir et al.'s optimum)
WIDTH = 0.0005  # s, how long the stimulation signal stays true after each pulse time
PULSE_STEP = 0.0005  # s, a communication grid holding every pulse time and its end


def pulse_signal(times, **held) -> tuple:
    """The Boolean `pulse` input true for WIDTH after each time, with the other inputs held."""
    rows = []
    for t in times:
        rows += [(t, {"pulse": True, **held}), (t + WIDTH, {"pulse": False, **held})]
    return tuple(rows)


def near(values: dict) -> dict:
    return {name: (value, RELATIVE * abs(value)) for name, value in values.items()}


def ding_family(params: str, gains=None, factors=None, leg: bool = False) -> Callable[[], dict]:
    """F (and the knee angle) at 0.4 s on the default train, by reference_models with the
    values of the papers' tests (test_ding_family, test_marion_models)."""
    def expected():
        p = getattr(ding_papers, params, None) or getattr(marion_papers, params)
        y = ref.pulse_muscle(BAKIR, gains or [1.0] * 8, 0.4, p, r0_km=p["r0_km"], factors=factors,
                             leg={**p, "F_load": 0.0} if leg else None)
        return near({"F": y[1], **({"theta": y[5]} if leg else {})})
    return expected


def width_factor(pd: float) -> float:
    p = ding_papers.DING2007
    return 1 - math.exp(-(pd - p["pd0"]) / p["pdt"])


def recruitment(intensity: float) -> float:
    p = ding_papers.HMED2018
    return p["ar"] * (math.tanh(p["bs"] * (intensity - p["Is"])) + p["cr"])


def controller_eta(F: float) -> dict:
    """ForceController's amplitude after its 16 pulses with the force input held at F."""
    gain = ref.pi_amplitudes(0.025, 150.0, 0.5, 0.002, 0.01)  # its defaults
    return {"eta": ([gain(k, [0.0, F]) for k in range(16)][-1], 1e-12)}


def closed_loop(leg: bool) -> dict:
    p = {**(marion_papers.MARION2013 if leg else ref.DING)}
    y = ref.pulse_muscle([0.025 * k for k in range(16)], ref.pi_amplitudes(0.025, 150.0, 0.5, 0.002, 0.01), 0.4, p,
                         r0_km=p.get("r0_km") if leg else None, leg={**p, "F_load": 0.0} if leg else None)
    return near({"muscle.F": y[1], **({"leg.theta": y[5]} if leg else {})})


def knee_leg(F: float, stop: float) -> dict:
    """The shank under a constant force F (N), from the article's equation in degrees."""
    p, deg = marion_papers.MARION2013, math.pi / 180
    sol = solve_ivp(lambda t, y: [y[1], p["L_I_deg"] * (p["FM"] * math.cos(y[0] * deg) - F)], (0, stop), [90.0, 0.0],
                    method="DOP853", rtol=1e-12, atol=1e-12)
    return near({"theta": sol.y[0, -1] * deg, "omega": sol.y[1, -1] * deg})


def constant_input(rhs, value: float, y0: list, stop: float, names: list[str]) -> dict:
    (y, _), = effort_papers.piecewise(rhs, [(0.0, value)], y0, stop, np.array([stop]))
    return near(dict(zip(names, y)))


def stimulator_at(t: float) -> dict:
    on = any(ti <= t < ti + WIDTH for ti in INDIRECT)
    return {"pulse": (float(on), 0.0), "eta": (float(on), 0.0)}


CASES = [
    Case("DingForceFatigue", 0.4, {"F": FORCE}),
    Case("BakirInitialTrain", 0.4, {"muscle.F": FORCE}),
    Case("ConstantEffort", 30.0, {"muscle.a": (2286.342, 5e-4), "muscle.c": (300.0, 5e-4)}),
    Case("ThreeCompartment", 30.0, {"a": (2286.342, 5e-4), "c": (300.0, 5e-4)}, inputs=((0.0, {"B": 10.0}),)),
    Case("Ding2007", 0.4, ding_family("DING2007", factors=[width_factor(0.0003)] * 8)),
    Case("Hmed2018", 0.4, ding_family("HMED2018", gains=[recruitment(50.0)] * 8)),
    Case("Marion2009", 0.4, ding_family("MARION2009")),  # at 90 deg: angle factor 1
    Case("Marion2013", 0.4, ding_family("MARION2013", leg=True)),
    Case("Marion2013PulseWidth", 0.4, ding_family("MARION2013", leg=True,
                                                  factors=[width_factor(0.0003)] * 8)),
    Case("DingStimulated", 0.4, {"F": FORCE}, pulse_signal(BAKIR, eta=1.0), PULSE_STEP),
    Case("Ding2007Stimulated", 0.4, ding_family("DING2007", factors=[width_factor(0.0003)] * 8),
         pulse_signal(BAKIR, eta=1.0, pd=0.0003), PULSE_STEP),
    Case("Hmed2018Stimulated", 0.4, ding_family("HMED2018", gains=[recruitment(50.0)] * 8),
         pulse_signal(BAKIR, eta=1.0, intensity=50.0), PULSE_STEP),
    # the leg held at 90 deg and at rest: angle factor 1, no velocity term
    Case("Marion2013Stimulated", 0.4, ding_family("MARION2013"),
         pulse_signal(BAKIR, eta=1.0, theta=math.pi / 2, omega=0.0), PULSE_STEP),
    Case("KneeLeg", 0.4, lambda: knee_leg(100.0, 0.4), inputs=((0.0, {"F": 100.0}),)),
    Case("VeltinkRiener", 10.0, lambda: constant_input(effort_papers.veltink_rhs, 0.04, [0, 1, 0, 0, 0], 10.0,
                                                       ["a", "mu", "intF"]), inputs=((0.0, {"I": 0.04}),)),
    Case("XiaFreyLaw", 10.0, lambda: constant_input(effort_papers.xia_rhs, 30.0, [0, 0, 100, 0, 0, 0, 0], 10.0,
                                                    ["MA", "MF", "MR"]), inputs=((0.0, {"TL": 30.0}),)),
    Case("Stimulator", 0.3572, lambda: stimulator_at(0.3572), step=0.0001),  # inside the last pulse (357 ms)
    Case("Stimulator", 0.3578, lambda: stimulator_at(0.3578), step=0.0001),  # after it
    Case("ForceController", 0.4, lambda: controller_eta(100.0), inputs=((0.0, {"F": 100.0}),)),
    Case("StimulatedOptimalTrain", 0.4,
         lambda: near({"muscle.F": ref.ding(INDIRECT, [1.0] * 8, 0.4, np.array([0.4]))[0, 1]})),
    Case("ClosedLoopForce", 0.4, lambda: closed_loop(leg=False)),
    Case("ClosedLoopLeg", 0.4, lambda: closed_loop(leg=True)),
]
_TWICE = {"Stimulator"}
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
    return {name: _number(value) for name, value in zip(header, rows[-1])}


def _number(text: str) -> float:
    word = text.strip().lower()  # some importers write a Boolean output as true/false
    return {"true": 1.0, "false": 0.0}[word] if word in ("true", "false") else float(text)


def input_file(case: Case, directory: Path, words: bool = False) -> Path | None:
    """The inputs as a CSV file, a row at each change and one at the stop time; Booleans as 1/0,
    or with `words` as true/false (fmusim-rs reads only these for FMI 3.0)."""
    if not case.inputs:
        return None
    names = list(case.inputs[0][1])
    rows = list(case.inputs) + [(case.stop, case.inputs[-1][1])]
    path = directory / "input.csv"
    path.write_text("time," + ",".join(names) + "\n" + "".join(
        f"{t!r}," + ",".join(_literal(values[n], words) for n in names) + "\n" for t, values in rows))
    return path


def _literal(value, words: bool) -> str:
    if isinstance(value, bool):
        return str(value).lower() if words else str(int(value))
    return repr(float(value))


def interval(case: Case) -> list:
    """An output interval on the communication grid of the inputs (fmusim's CS step)."""
    return ["--output-interval", case.step] if case.step else []


def no_warning(output: str):
    """fmusim and fmusim-rs print a line for each FMU message of status Warning or worse."""
    bad = [line for line in output.splitlines() if re.search(r"warning|error|fail", line, re.IGNORECASE)]
    assert not bad, "\n".join(bad[:10])


def fmusim(path: Path, case: Case, kind: str, tmp: Path, solver: str = "cvode", extra: tuple = ()) -> dict[str, float]:
    out = tmp / "out.csv"
    command = [BIN / "fmusim", "--interface-type", kind, "--tolerance", TOLERANCE, "--stop-time", case.stop,
               "--output-file", out, *interval(case), *(["--solver", solver] if kind == "me" else []), *extra]
    for name in case.values():
        command += ["--output-variable", name]
    if (inputs := input_file(case, tmp, words=True)) is not None:
        command += ["--input-file", inputs]
    no_warning(run(command + [path], tmp))
    return last_row(out)


def fmusim_rs(path: Path, case: Case, kind: str, tmp: Path) -> dict[str, float]:
    out = tmp / "out.csv"
    command = [BIN / "fmusim-rs", "simulate", "--interface-type", kind, "--tolerance", TOLERANCE, "--set-tolerance",
               "--stop-time", case.stop, "--output-file", out, *interval(case)]
    for name in case.values():
        command += ["--output-variable", name]
    if (inputs := input_file(case, tmp, words=True)) is not None:
        command += ["--input-file", inputs]
    no_warning(run(command + [path], tmp))
    no_warning(run([BIN / "fmusim-rs", "validate", path], tmp))
    return last_row(out)


def fmu_check(path: Path, case: Case, kind: str, tmp: Path, step: float | None = None) -> dict[str, float]:
    out = tmp / "out.csv"
    command = [BIN / "fmuCheck", "-k", kind, "-l", 3, "-f", "-s", case.stop, "-o", out]
    step = step or case.step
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
    for name, (value, _) in case.values().items():
        if abs(coarse[name] - value) > 1e-3:  # c*h well above the rounding of the published value
            assert (coarse[name] - value) / (fine[name] - value) == pytest.approx(2.0, rel=0.1), name
    return {name: 2 * fine[name] - coarse[name] for name in case.values()}


def om_simulator(path: Path, case: Case, kind: str, tmp: Path, at: float | None = None,
                 change: tuple[str, float] | None = None) -> dict[str, float]:
    """A Lua script, as OMSimulator's users write it; with `change`, a parameter set at t = `at`.
    The inputs are set from Lua at their times (oms_stepUntil, then oms_set...)."""
    types = variable_types(path)
    lines = [f'oms_setTempDirectory("{tmp}")', 'oms_newModel("model")',
             f'oms_addSystem("model.root", {"oms_system_sc" if kind == "me" else "oms_system_wc"})',
             f'oms_addSubModel("model.root.fmu", "{path}")', 'oms_setResultFile("model", "")',
             f'oms_setStopTime("model", {case.stop!r})', f'oms_setTolerance("model", {TOLERANCE!r})']
    if case.step:  # its default step (1 ms) would pass over a pulse's end
        lines.append(f'oms_setFixedStepSize("model.root", {case.step!r})' if kind == "cs" else
                     f'oms_setVariableStepSize("model.root", 1e-6, 1e-12, {case.step!r})')
    rows = list(case.inputs)
    if rows:
        lines += oms_set(rows.pop(0)[1], types)
    lines += ['oms_instantiate("model")', 'oms_initialize("model")']
    for t, values in rows:
        lines += [f'oms_stepUntil("model", {t!r})', *oms_set(values, types)]
    if change is not None:
        lines += [f'oms_stepUntil("model", {at!r})', f'oms_setReal("model.root.fmu.{change[0]}", {change[1]!r})']
    lines.append(f'oms_stepUntil("model", {case.stop!r})')
    for name in case.values():
        getter = {"Boolean": "oms_getBoolean({})", "Integer": "oms_getInteger({})"}.get(  # Lua: a Boolean as 0/1
            types[name], "oms_getReal({})").format(f'"model.root.fmu.{name}"')
        lines.append(f'print("value {name} = " .. string.format("%.17g", {getter}))')
    lines += ['oms_terminate("model")', 'oms_delete("model")']
    script = tmp / "run.lua"
    script.write_text("\n".join(lines) + "\n")
    output = run([BIN / "OMSimulator", f"--mode={kind}", script], tmp)
    values = {m.group(1): float(m.group(2)) for m in re.finditer(r"value (\S+) = (\S+)", output)}
    assert set(values) == set(case.values()), output[-2000:]
    # OMSimulator prints each message as "warning: ..." or "error: ..." (and a count when there are any)
    assert not re.search(r"^error:|[1-9][0-9]* errors$", output, re.MULTILINE), output[-3000:]
    warnings = re.findall(r"^warning:.*$", output, re.MULTILINE)
    if change is not None and kind == "me":  # the FMU says that the change waits for the next event
        assert warnings and all("Continuous-Time Mode" in w for w in warnings), output[-3000:]
    else:
        assert not warnings and not re.search(r"[1-9][0-9]* warnings$", output, re.MULTILINE), output[-3000:]
    return values


def variable_types(path: Path) -> dict[str, str]:
    kinds = {"Float64": "Real", "Int32": "Integer"}
    return {v.name: kinds.get(v.type, v.type) for v in read_model_description(str(path)).modelVariables}


def oms_set(values: dict, types: dict) -> list[str]:
    setter = {"Boolean": "oms_setBoolean", "Integer": "oms_setInteger"}
    return [f'{setter.get(types[name], "oms_setReal")}("model.root.fmu.{name}", '
            f'{str(value).lower() if types[name] == "Boolean" else repr(float(value))})' for name, value in values.items()]


def simulate(importer: str, path: Path, case: Case, kind: str, tmp: Path) -> dict[str, float]:
    if importer == "fmusim":
        return fmusim(path, case, kind, tmp)
    if importer == "fmusim-rs":
        return fmusim_rs(path, case, kind, tmp)
    if importer == "fmuCheck":
        return fmu_check_euler(path, case, tmp) if kind == "me" else fmu_check(path, case, kind, tmp)
    return om_simulator(path, case, kind, tmp)


def cannot(importer: str, kind: str, case: Case) -> str | None:
    """Why an importer cannot drive this case's inputs, measured on the FMUs."""
    if importer == "OMSimulator" and kind == "me" and any("pulse" in values for _, values in case.inputs[1:]):
        # FMI 2.0 lets a discrete input change only in Event Mode, but a Lua oms_setBoolean between
        # oms_stepUntil calls of an oms_system_sc reaches the FMU in Continuous-Time Mode; the FMU
        # asks for Event Mode at the next fmi2CompletedIntegratorStep (enterEventMode = true, as
        # fmpy shows), and OMSimulator 3.0 never enters it: 1 pulse of 8, F(0.4 s) = 0.52 N. Driven
        # by the Stimulator FMU in the same system every pulse fires (tests/test_ssp_systems.py).
        return ("OMSimulator's Model Exchange system sets a Lua Boolean input in Continuous-Time Mode and does not "
                "enter the Event Mode the FMU then requests")
    return None


def _combinations():
    for importer in IMPORTERS:
        for version in (2, 3):
            for kind in ("me", "cs"):
                for case in CASES:
                    why = UNSUPPORTED.get((importer, version, kind)) or cannot(importer, kind, case)
                    marks = [pytest.mark.skip(reason=why)] if why else []
                    yield pytest.param(importer, version, kind, case, marks=marks,
                                       id=f"{importer}-fmi{version}-{kind}-{case.id}")


@pytest.mark.parametrize("importer, version, kind, case", list(_combinations()))
def test_every_fmu_gives_the_published_numbers_in_every_importer_without_a_warning(fmu, tmp_path, importer,
                                                                                     version, kind, case):
    # fmusim's CVODE (me) restarts only on valuesOfContinuousStatesChanged: 267.9 N before issue 12
    values = simulate(importer, fmu(case.model, version), case, kind, tmp_path)
    for name, (value, tolerance) in case.values().items():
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


@pytest.mark.parametrize("leading_row", [True, False], ids=["row-at-0", "first-row-at-pulse"])
def test_fmusim_me_sets_a_csv_boolean_at_its_row_time_in_event_mode(fmu, tmp_path, leading_row):
    """Where fmusim's ME mode applies a CSV Boolean: it stops its CVODE at the row's time
    (fmi2SetTime(t)), enters Event Mode and sets the input there, so each pulse fires at its own
    time, also off its 1 ms output grid. Before the first row it holds the first row's value from
    the start time: a file whose first row is a pulse at 0.3 ms fires that pulse at t = 0."""
    path = fmu("DingStimulated", 2)
    times = [t + 0.0003 for t in BAKIR]  # off the output grid
    fired = times if leading_row else [0.0, *times[1:]]
    inputs = (((0.0, {"pulse": False, "eta": 1.0}),) if leading_row else ()) + pulse_signal(times, eta=1.0)
    case = Case("DingStimulated", 0.4, near({"F": ref.ding(fired, [1.0] * 8, 0.4, np.array([0.4]))[0, 1]}), inputs,
                step=0.001)
    calls = tmp_path / "calls.txt"
    values = fmusim(path, case, "me", tmp_path, extra=("--log-fmi-calls", "--fmi-log-file", calls))
    vr = next(v.valueReference for v in read_model_description(str(path)).modelVariables if v.name == "pulse")
    now, previous, rises = 0.0, "", []  # (time, the call before) of each fmi2SetBoolean(pulse = true)
    for line in calls.read_text().splitlines():
        if m := re.match(r"fmi2SetTime\(time=(\S+)\)", line):
            now = float(m.group(1))
        if line.startswith(f"fmi2SetBoolean(vr={{{vr}}}, nvr=1, value={{1}})"):
            rises.append((now, previous))
        previous = line.split("(")[0]
    assert [t for t, _ in rises] == pytest.approx(fired, abs=1e-15)
    # in Event Mode: right after fmi2EnterEventMode (the first one, at t = 0, in Initialization Mode)
    assert all(call == "fmi2EnterEventMode" for _, call in rises[1:]), rises
    assert values["F"] == pytest.approx(case.values()["F"][0], abs=case.values()["F"][1])
