"""Coupled systems (issue 12): the SSP 1.0 files of stimulator + muscle and controller + muscle
run in the Python master over fmpy and in OMSimulator, and give the results of the same
system compiled as one Modelica model (the monolithic reference, Examples.*).

Tolerances, from the communication step h (Jacobi master: outputs read at t_k, held over
[t_k, t_k + h)):

* Stimulator + muscle: the exchanged signals (pulse, eta) are piecewise constant and change
  only at the pulse times, which lie on the grid, so holding them over a step is exact; the
  muscle fires at the same instants with the same amplitudes as in the monolithic model. What
  remains is the integrators' error at tolerance 1e-10 (about 1e-10 * |F| per event segment):
  the bar is 1e-6 relative.
* Controller + muscle: the controller samples the force at its pulses t_k, but in
  co-simulation it sees F(t_k - h), the value handed over at the last communication point,
  instead of F(t_k). Each amplitude is then off by at most
      |d eta_k| <= (Kp + Ki*period*k) * h * max|F'|
  (the proportional term, and the error summed into E over the k earlier pulses), and to
  first order F(T) moves by at most sum_k |dF(T)/d eta_k| * |d eta_k|. The sensitivities
  dF(T)/d eta_k come from the parameter-train FMU (DingForceFatigue) at the monolithic
  reference's train. The error is O(h): halving h halves it, and the Richardson value
  2 F(h/2) - F(h) removes most of it.
* Controller + muscle + leg (Marion 2013): the force, the knee angle and its velocity are
  continuous signals, each held over a step, so every exchanged value is off by up to
  h*max|x'| and the error of the coupled run is e(h) = c*h + O(h^2). The tolerance follows from
  step halving: where the error is seen to be first order (e(h)/e(h/2) = r in [1.7, 2.3]),
  e(h) = (x(h) - x(h/2)) r/(r - 1), at most 2.43 |x(h) - x(h/2)|. The monolithic reference
  itself agrees with a scipy integration of the papers' equations with the same PI law
  (reference_models.pulse_muscle) to 1e-9.
"""
from __future__ import annotations

import io
import os
import re
import subprocess
import sys
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import simulate_fmu

from fatigue_opt.build.cosim import read_system, run_ssp
from fatigue_opt.build.ssp import SSD, SYSTEMS, write_ssp

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(os.environ.get("FATIGUE_OPT_IMPORTERS", ROOT.parent / "shared" / "importers")) / "bin"
T = 0.4
SYSTEM = {s.name: s for s in SYSTEMS}


@pytest.fixture(scope="module")
def ssp_files(fmu_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("ssp")
    return {s.name: write_ssp(s, fmu_dir, out) for s in SYSTEMS}


def monolithic(fmu_dir, system, version=2, names=("muscle.F",)):
    return simulate_fmu(str(fmu_dir / f"fmi{version}" / f"{system.monolithic}.fmu"), stop_time=T,
                        output_interval=system.step, output=list(names), relative_tolerance=1e-10)


def test_the_ssp_files_hold_a_system_structure_and_the_fmus(ssp_files, fmu_dir, tmp_path):
    for name, path in ssp_files.items():
        system = SYSTEM[name]
        with zipfile.ZipFile(path) as archive:
            names = set(archive.namelist())
            ssd = archive.read("SystemStructure.ssd").decode()
        assert names == {"SystemStructure.ssd"} | {f"resources/{i}.fmu" for i in system.components.values()}
        root = ET.fromstring(ssd)
        assert root.tag == f"{{{SSD}}}SystemStructureDescription" and root.get("version") == "1.0"
        components, connections, experiment = read_system(ssd)
        assert dict(components) == {c: f"resources/{i}.fmu" for c, i in system.components.items()}
        assert connections == list(system.connections) and float(experiment["stopTime"]) == T
        again = write_ssp(system, fmu_dir, tmp_path)
        assert again.read_bytes() == path.read_bytes()  # deterministic, as the FMUs


def test_the_build_command_writes_the_ssp_files(fmu_dir, ssp_files):
    """`fatigue-opt build --ssp` on an up-to-date build: the same bytes as write_ssp."""
    done = subprocess.run([sys.executable, "-m", "fatigue_opt.cli", "build", "--out", str(fmu_dir), "--ssp"],
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    for name, path in ssp_files.items():
        assert (fmu_dir / "ssp" / f"{name}.ssp").read_bytes() == path.read_bytes()


def test_stimulator_and_muscle_in_the_fmpy_master_match_the_monolithic_model(ssp_files, fmu_dir):
    system = SYSTEM["StimulatorMuscle"]
    coupled = run_ssp(ssp_files[system.name], system.step, record=["muscle.F"])
    for version in (2, 3):
        reference = monolithic(fmu_dir, system, version)
        assert coupled["muscle.F"][-1] == pytest.approx(reference["muscle.F"][-1], rel=1e-6, abs=0)
        # the whole trajectory, at every communication point
        assert np.max(np.abs(coupled["muscle.F"] - reference["muscle.F"])) <= 1e-6 * np.max(reference["muscle.F"])


@pytest.fixture(scope="module")
def controller_bound(fmu_dir):
    """The first-order bound of the module docstring for h = the system's step, and the reference."""
    system = SYSTEM["ControllerMuscle"]
    reference = monolithic(fmu_dir, system, names=("muscle.F", "controller.eta", "muscle.pulses"))
    period, n, kp, ki = 0.025, 16, 0.002, 0.01  # ForceController's defaults
    times = [k * period for k in range(n)]
    grid = np.round(np.array(times) / system.step).astype(int)
    etas = reference["controller.eta"][grid]  # the amplitude fired at t_k (after its event)
    assert reference["muscle.pulses"][-1] == n

    def parameter_train(amplitudes) -> float:
        starts = {"n": n, **{f"t_pulse[{i + 1}]": t for i, t in enumerate(times + [1e3] * (40 - n))},
                  **{f"eta[{i + 1}]": a for i, a in enumerate(amplitudes)}}
        return float(simulate_fmu(str(fmu_dir / "fmi2" / "DingForceFatigue.fmu"), stop_time=T,
                                  output_interval=system.step, start_values=starts, output=["F"],
                                  relative_tolerance=1e-10)["F"][-1])

    # the closed loop is the muscle driven by these amplitudes: the parameter train agrees
    assert parameter_train(etas) == pytest.approx(reference["muscle.F"][-1], rel=1e-6)
    delta = 1e-4
    sensitivities = []
    for k in range(n):
        up, down = etas.copy(), etas.copy()
        up[k] += delta
        down[k] -= delta
        sensitivities.append((parameter_train(up) - parameter_train(down)) / (2 * delta))
    slope = np.max(np.abs(np.diff(reference["muscle.F"]))) / system.step
    d_eta = [(kp + ki * period * k) * system.step * slope for k in range(n)]
    bound = float(np.sum(np.abs(sensitivities) * d_eta))
    return reference["muscle.F"][-1], bound


def test_controller_and_muscle_in_the_fmpy_master_converge_to_the_monolithic_model(ssp_files, controller_bound):
    system = SYSTEM["ControllerMuscle"]
    reference, bound = controller_bound
    coarse = run_ssp(ssp_files[system.name], system.step, record=["muscle.F", "muscle.pulses"])
    fine = run_ssp(ssp_files[system.name], system.step / 2, record=["muscle.F"])
    error, error_fine = coarse["muscle.F"][-1] - reference, fine["muscle.F"][-1] - reference
    assert coarse["muscle.pulses"][-1] == 16
    assert abs(error) <= bound, (error, bound)
    assert error / error_fine == pytest.approx(2.0, rel=0.15)  # first order in h
    assert abs(2 * fine["muscle.F"][-1] - coarse["muscle.F"][-1] - reference) < abs(error) / 10


LEG = ("muscle.F", "leg.theta")


@pytest.fixture(scope="module")
def leg_runs(ssp_files, fmu_dir):
    """The leg system at h and h/2 in the fmpy master, and its monolithic reference."""
    system = SYSTEM["ControllerMuscleLeg"]
    runs = {h: run_ssp(ssp_files[system.name], h, record=[*LEG, "muscle.pulses"]) for h in (system.step, system.step / 2)}
    return system, runs, monolithic(fmu_dir, system, names=LEG)


def test_the_monolithic_leg_system_is_the_papers_closed_loop(leg_runs):
    import reference_models as ref
    import test_marion_models as marion

    _, _, reference = leg_runs
    p = marion.MARION2013
    y = ref.pulse_muscle([0.025 * k for k in range(16)], ref.pi_amplitudes(0.025, 150.0, 0.5, 0.002, 0.01), T, p,
                         r0_km=p["r0_km"], leg={**p, "F_load": 0.0})  # ForceController's defaults
    assert reference["muscle.F"][-1] == pytest.approx(y[1], rel=1e-9)
    assert reference["leg.theta"][-1] == pytest.approx(y[5], rel=1e-9)


def step_halving_tolerance(coarse: float, fine: float, reference: float) -> float:
    """The bound on a first-order error from the step-halving difference: with e(h) = c*h + O(h^2)
    and a halving ratio r = e(h)/e(h/2) seen in [1.7, 2.3], e(h) = (x(h) - x(h/2)) r/(r - 1),
    at most 1.7/0.7 = 2.43 times the difference."""
    error, error_fine = coarse - reference, fine - reference
    assert 1.7 <= error / error_fine <= 2.3, (error, error_fine)  # first order in h
    return 1.7 / 0.7 * abs(coarse - fine)


def test_controller_muscle_and_leg_in_the_fmpy_master_converge_to_the_monolithic_model(leg_runs):
    system, runs, reference = leg_runs
    coarse, fine = runs[system.step], runs[system.step / 2]
    assert coarse["muscle.pulses"][-1] == 16
    for name in LEG:
        tolerance = step_halving_tolerance(coarse[name][-1], fine[name][-1], reference[name][-1])
        error = coarse[name][-1] - reference[name][-1]
        assert abs(error) <= tolerance, (name, error, tolerance)
        richardson = 2 * fine[name][-1] - coarse[name][-1]
        assert abs(richardson - reference[name][-1]) < abs(error) / 5, name


# ---------------------------------------------------------------------------------------
# OMSimulator

def om_simulator(ssp: Path, tmp: Path, names: list[str]) -> dict[str, float]:
    """Import the .ssp as OMSimulator's users do (Lua), simulate with its step, read the values."""
    lines = [f'oms_setTempDirectory("{tmp}")', f'model = oms_importFile("{ssp}")', 'oms_setResultFile(model, "")',
             "oms_instantiate(model)", "oms_initialize(model)", "oms_simulate(model)"]
    for name in names:
        lines.append(f'print("value {name} = " .. string.format("%.17g", oms_getReal(model .. ".root.{name}")))')
    lines += ["oms_terminate(model)", "oms_delete(model)"]
    script = tmp / "run.lua"
    script.write_text("\n".join(lines) + "\n")
    done = subprocess.run([str(BIN / "OMSimulator"), str(script)], cwd=tmp, capture_output=True, text=True,
                          timeout=300)
    output = done.stdout + done.stderr
    assert done.returncode == 0, output[-3000:]
    assert not re.search(r"^error:|[1-9][0-9]* errors$", output, re.MULTILINE), output[-3000:]
    # the one warning allowed is about the installation: its copy of the SSP schema is missing
    warnings = [w for w in re.findall(r"^warning:.*$", output, re.MULTILINE) if "could not load the ssd schema" not in w]
    assert not warnings, output[-3000:]
    return {m.group(1): float(m.group(2)) for m in re.finditer(r"value (\S+) = (\S+)", output)}


needs_oms = pytest.mark.skipif(not (BIN / "OMSimulator").is_file(), reason=f"OMSimulator is not on this machine "
                               f"(no {BIN}/OMSimulator: ../shared/importers/bin beside the repository)")


@needs_oms
@pytest.mark.parametrize("name", ["StimulatorMuscle", "ControllerMuscle", "ControllerMuscleLeg"])
def test_the_ssp_files_run_in_omsimulator_like_the_fmpy_master(ssp_files, fmu_dir, tmp_path, name, controller_bound,
                                                              leg_runs):
    system = SYSTEM[name]
    names = list(LEG) if name == "ControllerMuscleLeg" else ["muscle.F"]
    oms = om_simulator(ssp_files[name], tmp_path, names)
    ours = run_ssp(ssp_files[name], system.step, record=names)
    reference = monolithic(fmu_dir, system, names=names)
    for variable in names:
        # the same fixed-step Jacobi algorithm on the same FMUs: the same numbers
        assert oms[variable] == pytest.approx(ours[variable][-1], rel=1e-9)
        if name == "StimulatorMuscle":
            tolerance = 1e-6 * reference[variable][-1]
        elif name == "ControllerMuscle":
            tolerance = controller_bound[1]
        else:
            runs = leg_runs[1]
            tolerance = step_halving_tolerance(runs[system.step][variable][-1], runs[system.step / 2][variable][-1],
                                               reference[variable][-1])
        assert abs(oms[variable] - reference[variable][-1]) <= tolerance


@needs_oms
def test_stimulator_and_muscle_in_omsimulator_model_exchange(fmu_dir, tmp_path):
    """OMSimulator's strongly coupled system (its CVODE over both ME FMUs): the stimulator's time
    events reach the muscle in the same Event Mode, so every pulse fires at its time."""
    system = SYSTEM["StimulatorMuscle"]
    lines = [f'oms_setTempDirectory("{tmp_path}")', 'oms_newModel("model")', 'oms_addSystem("model.root", oms_system_sc)']
    lines += [f'oms_addSubModel("model.root.{c}", "{fmu_dir / "fmi2" / (i + ".fmu")}")'
              for c, i in system.components.items()]
    lines += [f'oms_addConnection("model.root.{a}.{o}", "model.root.{b}.{i}")' for a, o, b, i in system.connections]
    lines += ['oms_setResultFile("model", "")', f'oms_setStopTime("model", {T!r})', 'oms_setTolerance("model", 1e-10)',
              'oms_instantiate("model")', 'oms_initialize("model")', 'oms_simulate("model")',
              'print("value F = " .. string.format("%.17g", oms_getReal("model.root.muscle.F")))',
              'print("value pulses = " .. oms_getInteger("model.root.muscle.pulses"))',
              'oms_terminate("model")', 'oms_delete("model")']
    script = tmp_path / "me.lua"
    script.write_text("\n".join(lines) + "\n")
    done = subprocess.run([str(BIN / "OMSimulator"), "--mode=me", str(script)], cwd=tmp_path, capture_output=True,
                          text=True, timeout=300)
    output = done.stdout + done.stderr
    assert done.returncode == 0 and not re.search(r"^(error|warning):", output, re.MULTILINE), output[-3000:]
    values = {m.group(1): float(m.group(2)) for m in re.finditer(r"value (\S+) = (\S+)", output)}
    assert values["pulses"] == 8
    assert values["F"] == pytest.approx(monolithic(fmu_dir, system)["muscle.F"][-1], rel=1e-6)


@pytest.mark.skipif(not (BIN / "fmusim").is_file(), reason=f"fmusim is not on this machine (no {BIN}/fmusim)")
@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("kind", ["cs", "me"])
@pytest.mark.parametrize("name", ["StimulatorMuscle", "ControllerMuscle"])
def test_the_monolithic_references_run_in_fmusim(fmu_dir, tmp_path, name, kind, version):
    """The when-equations of the monolithic models in the Modelica Association's reference master
    (its CVODE in ME, which restarts only where the FMU reports a discontinuity)."""
    system = SYSTEM[name]
    out = tmp_path / "out.csv"
    done = subprocess.run([str(BIN / "fmusim"), "--interface-type", kind, "--solver", "cvode", "--tolerance", "1e-10",
                           "--output-interval", repr(system.step), "--output-variable", "muscle.F",
                           "--output-variable", "muscle.pulses", "--output-file", str(out),
                           str(fmu_dir / f"fmi{version}" / f"{system.monolithic}.fmu")],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0 and not (done.stdout + done.stderr).strip(), done.stdout + done.stderr
    last = out.read_text().strip().splitlines()[-1].split(",")
    reference = monolithic(fmu_dir, system, version, names=("muscle.F", "muscle.pulses"))
    assert float(last[0]) == pytest.approx(T) and int(float(last[2])) == reference["muscle.pulses"][-1]
    # CS: the same embedded integrator; ME: CVODE at tolerance 1e-10
    assert float(last[1]) == pytest.approx(reference["muscle.F"][-1], rel=1e-6 if kind == "me" else 1e-12)


def _om_model_exchange_run(fmu_dir: Path, tmp: Path, system, max_step: float) -> np.ndarray:
    """OMSimulator's strongly coupled system over the ME FMUs with its maximum step size, every
    point (steps and both sides of each event) in a result file."""
    lines = [f'oms_setTempDirectory("{tmp}")', 'oms_newModel("model")', 'oms_addSystem("model.root", oms_system_sc)']
    lines += [f'oms_addSubModel("model.root.{c}", "{fmu_dir / "fmi2" / (i + ".fmu")}")'
              for c, i in system.components.items()]
    lines += [f'oms_addConnection("model.root.{a}.{o}", "model.root.{b}.{i}")' for a, o, b, i in system.connections]
    lines += [f'oms_setResultFile("model", "{tmp / "result.csv"}", 1)', f'oms_setStopTime("model", {T!r})',
              'oms_setTolerance("model", 1e-10)', f'oms_setVariableStepSize("model.root", 1e-6, 1e-12, {max_step!r})',
              'oms_instantiate("model")', 'oms_initialize("model")', 'oms_simulate("model")',
              'oms_terminate("model")', 'oms_delete("model")']
    script = tmp / "me.lua"
    script.write_text("\n".join(lines) + "\n")
    done = subprocess.run([str(BIN / "OMSimulator"), "--mode=me", str(script)], cwd=tmp, capture_output=True,
                          text=True, timeout=300)
    output = done.stdout + done.stderr
    assert done.returncode == 0 and not re.search(r"^(error|warning):", output, re.MULTILINE), output[-3000:]
    return np.genfromtxt(tmp / "result.csv", delimiter=",", names=True, deletechars="")


@needs_oms
@pytest.mark.parametrize("max_step", [1e-3, 5e-4])
def test_omsimulator_model_exchange_hands_the_controller_the_force_of_its_last_step(ssp_files, fmu_dir, tmp_path,
                                                                                    max_step):
    """Why OMSimulator's Model Exchange run of controller + muscle gives the co-simulation value
    (221.7195 N at 1 ms) and not the monolithic one (221.8505 N): its system sets the
    controller's Real input F from the muscle's output only at its step points (at most
    `max_step` apart) and after an event's fmi2NewDiscreteStates, so at the pulse event t_k the
    controller samples F(t_k - max_step), exactly what a fixed-step co-simulation with h =
    max_step hands over. The FMUs take what they are given: the F the controller used, read
    back from its sum E, is the value of its input just before the event."""
    system = SYSTEM["ControllerMuscle"]
    r = _om_model_exchange_run(fmu_dir, tmp_path, system, max_step)
    t, E = r["time"], r["model.root.controller.E"]
    F_in, F = r["model.root.controller.F"], r["model.root.muscle.F"]
    period, F_ref = 0.025, 150.0  # ForceController's defaults
    for k in range(1, 16):
        tk = k * period
        before, after = np.where(t < tk - 1e-12)[0][-1], np.where(t <= tk + 1e-12)[0][-1]
        used = F_ref - (E[after] - E[before]) / period
        assert used == pytest.approx(F_in[before], rel=1e-9)  # the input as it stood before the event
        assert used == pytest.approx(np.interp(tk - max_step, t, F), rel=1e-8)  # = F(t_k - max_step)
        # not F(t_k), which the monolithic model uses (they differ by F' max_step, >= 0.08 N here)
        assert abs(used - np.interp(tk - 1e-12, t, F)) > 1e3 * 1e-9 * abs(used)
    coupled = run_ssp(ssp_files[system.name], max_step, record=["muscle.F"])
    assert F[-1] == pytest.approx(coupled["muscle.F"][-1], rel=1e-7)


@pytest.fixture(scope="module")
def ssp_files_fmi3(fmu_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("ssp3")
    return {s.name: write_ssp(s, fmu_dir, out, version=3) for s in SYSTEMS}


@pytest.mark.parametrize("name", ["StimulatorMuscle", "ControllerMuscle", "ControllerMuscleLeg"])
def test_the_fmpy_master_runs_the_fmi3_systems_like_the_fmi2_ones(ssp_files, ssp_files_fmi3, name):
    """The same runtime behind both interfaces and the same algorithm: the same numbers."""
    system = SYSTEM[name]
    with zipfile.ZipFile(ssp_files_fmi3[name]) as archive:
        fmus = [n for n in archive.namelist() if n.endswith(".fmu")]
        for n in fmus:
            with zipfile.ZipFile(io.BytesIO(archive.read(n))) as fmu:
                assert b'fmiVersion="3.0"' in fmu.read("modelDescription.xml"), n
    assert len(fmus) == len(system.components)
    fmi3 = run_ssp(ssp_files_fmi3[name], system.step, record=["muscle.F"])
    fmi2 = run_ssp(ssp_files[name], system.step, record=["muscle.F"])
    assert np.max(np.abs(fmi3["muscle.F"] - fmi2["muscle.F"])) <= 1e-12 * np.max(np.abs(fmi2["muscle.F"]))


@needs_oms
def test_omsimulator_couples_the_fmi3_fmus_like_the_fmpy_master(fmu_dir, tmp_path):
    """OMSimulator 2.x cannot import the FMI 3.0 variant of the .ssp ("[addConnection] Connector
    stimulator.pulse not found": its SSP import does not find the connectors of FMI 3.0 FMUs),
    so the same system is built in Lua (oms_addSubModel, oms_addConnection), as for FMI 2.0."""
    system = SYSTEM["StimulatorMuscle"]
    lines = [f'oms_setTempDirectory("{tmp_path}")', 'oms_newModel("model")', 'oms_addSystem("model.root", oms_system_wc)']
    lines += [f'oms_addSubModel("model.root.{c}", "{fmu_dir / "fmi3" / (i + ".fmu")}")'
              for c, i in system.components.items()]
    lines += [f'oms_addConnection("model.root.{a}.{o}", "model.root.{b}.{i}")' for a, o, b, i in system.connections]
    lines += ['oms_setResultFile("model", "")', f'oms_setStopTime("model", {T!r})', 'oms_setTolerance("model", 1e-10)',
              f'oms_setFixedStepSize("model.root", {system.step!r})', 'oms_instantiate("model")',
              'oms_initialize("model")', 'oms_simulate("model")',
              'print("value F = " .. string.format("%.17g", oms_getReal("model.root.muscle.F")))',
              'oms_terminate("model")', 'oms_delete("model")']
    script = tmp_path / "fmi3.lua"
    script.write_text("\n".join(lines) + "\n")
    done = subprocess.run([str(BIN / "OMSimulator"), str(script)], cwd=tmp_path, capture_output=True, text=True,
                          timeout=300)
    output = done.stdout + done.stderr
    assert done.returncode == 0 and not re.search(r"^(error|warning):", output, re.MULTILINE), output[-3000:]
    value = float(re.search(r"value F = (\S+)", output).group(1))
    with tempfile.TemporaryDirectory() as out:
        ours = run_ssp(write_ssp(system, fmu_dir, Path(out), version=3), system.step, record=["muscle.F"])
    assert value == pytest.approx(ours["muscle.F"][-1], rel=1e-9)
