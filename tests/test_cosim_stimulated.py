"""Stimulation as a signal (issue 12): DingStimulated, driven by the Stimulator FMU or by a
pulse signal, reproduces the parameter-train DingForceFatigue FMU.

The reference is the parameter-train FMU itself, an independent formulation: a sum over all
pulses in the right-hand side there, discrete states updated at each rising edge here. Both
integrate the same ODE with the same tolerance between the same events, so they agree far
below 1e-6 relative; the bar is the issue's 1e-6. In Co-Simulation a pulse fires at the
communication point where `pulse` rises, so the trains tested are those of Bakir et al. on
the 1 ms grid (the communication step) and the step is 1 ms.
"""
from __future__ import annotations

import numpy as np
import pytest
from fmpy import simulate_fmu

from fatigue_opt.build.cosim import run_ssp
from fatigue_opt.build.ssp import SYSTEMS, write_ssp
from fatigue_opt.studies.published import BAKIR_TRAINS

STEP = 1e-3  # s, communication step; the trains below lie on its grid
T = 0.4
N_MAX = 40
GRID_TRAINS = ["initial", "Bocop (direct)", "indirect"]  # the indirect one is the seed paper's optimum


def on_grid(times) -> bool:
    return all(abs(t / STEP - round(t / STEP)) < 1e-9 for t in times)


def parameter_train_force(fmu_dir, times, version=2) -> float:
    padded = list(times) + [1e3] * (N_MAX - len(times))
    starts = {f"t_pulse[{i + 1}]": t for i, t in enumerate(padded)}
    starts["n"] = len(times)
    result = simulate_fmu(str(fmu_dir / f"fmi{version}" / "DingForceFatigue.fmu"), stop_time=T, output_interval=STEP,
                          start_values=starts, output=["F"], relative_tolerance=1e-10)
    return float(result["F"][-1])


@pytest.fixture(scope="module")
def stimulator_muscle(fmu_dir, tmp_path_factory):
    system = next(s for s in SYSTEMS if s.name == "StimulatorMuscle")
    return write_ssp(system, fmu_dir, tmp_path_factory.mktemp("ssp"))


def test_the_trains_lie_on_the_communication_grid():
    assert all(on_grid(BAKIR_TRAINS[name][0]) for name in GRID_TRAINS)


@pytest.mark.parametrize("train", GRID_TRAINS)
def test_stimulator_fmu_driving_the_stimulated_muscle_reproduces_the_parameter_train(fmu_dir, stimulator_muscle,
                                                                                      train):
    times = BAKIR_TRAINS[train][0]
    parameters = {f"stimulator.t_pulse[{i + 1}]": t for i, t in enumerate(times)}
    coupled = run_ssp(stimulator_muscle, STEP, parameters=parameters, record=["muscle.F", "muscle.pulses"])
    reference = parameter_train_force(fmu_dir, times)
    assert coupled["muscle.pulses"][-1] == len(times)
    assert coupled["muscle.F"][-1] == pytest.approx(reference, abs=1e-6)  # N; and so also 1e-6 relative
    if train == "indirect":  # the seed paper's optimum: 337.8 N by its indirect method
        assert coupled["muscle.F"][-1] == pytest.approx(BAKIR_TRAINS[train][1], abs=0.1)


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("kind", ["ModelExchange", "CoSimulation"])
def test_a_pulse_signal_drives_the_stimulated_muscle_in_me_and_cs(fmu_dir, version, kind):
    """In ME a pulse fires at the event where the importer changes the input, in CS at the
    communication point; amplitudes below 1 are sampled at the edge."""
    times = BAKIR_TRAINS["indirect"][0]
    amplitudes = [1.0, 0.5, 0.9, 0.3, 1.0, 0.7, 0.2, 0.8]
    rows = [(0.0, True, amplitudes[0])]
    for t, eta, next_t in zip(times, amplitudes, times[1:] + [T]):
        rows += [(t, True, eta), (t + STEP / 2, False, eta)]
    rows = sorted(set(rows[1:]) | {rows[0]})
    signal = np.array(rows, dtype=[("time", float), ("pulse", bool), ("eta", float)])
    result = simulate_fmu(str(fmu_dir / f"fmi{version}" / "DingStimulated.fmu"), fmi_type=kind, stop_time=T,
                          output_interval=STEP, input=signal, output=["F", "pulses"], relative_tolerance=1e-10)
    padded = list(times) + [1e3] * (N_MAX - len(times))
    starts = {f"t_pulse[{i + 1}]": t for i, t in enumerate(padded)}
    starts.update({f"eta[{i + 1}]": a for i, a in enumerate(amplitudes)})
    reference = simulate_fmu(str(fmu_dir / f"fmi{version}" / "DingForceFatigue.fmu"), stop_time=T,
                             output_interval=STEP, start_values=starts, output=["F"], relative_tolerance=1e-10)
    assert result["pulses"][-1] == len(times)
    assert result["F"][-1] == pytest.approx(reference["F"][-1], rel=1e-6, abs=0)


def test_the_stimulated_model_has_no_pulse_arrays(fmu_dir):
    """One evaluation costs O(1) exponentials: the pulse train lives in three discrete states."""
    from fmpy import read_model_description

    md = read_model_description(str(fmu_dir / "fmi2" / "DingStimulated.fmu"))
    names = {v.name for v in md.modelVariables}
    assert {"S", "SR", "t_last", "pulses"} <= names and not any("[" in n for n in names)


NEW_MODELS = ["DingStimulated", "Stimulator", "ForceController", "StimulatedOptimalTrain", "ClosedLoopForce",
              "Marion2013Stimulated", "KneeLeg", "ClosedLoopLeg"]


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("identifier", NEW_MODELS)
def test_the_stimulation_fmus_pass_fmpy_validation(fmu_dir, identifier, version):
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(fmu_dir / f"fmi{version}" / f"{identifier}.fmu")) == []


def test_the_closed_loop_fmu_is_clean_under_valgrind(fmu, tmp_path):
    """The event iteration of two when-equations at every pulse: no invalid access, no leak."""
    import subprocess

    from test_c_master import MASTER_SOURCE, _binary, _valgrind

    _valgrind()
    master = tmp_path / "fmi2_cosim_master"
    subprocess.run(["cc", "-std=c99", "-Wall", "-o", str(master), str(MASTER_SOURCE), "-ldl"], check=True)
    so, guid, vr = _binary(fmu("ClosedLoopForce", 2))
    done = subprocess.run(["valgrind", "--leak-check=full", "--errors-for-leak-kinds=definite,indirect",
                           "--error-exitcode=3", "-q", str(master), str(so), guid, "file:///tmp/", "0.4", "0.001",
                           str(vr["muscle.F"])], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    fmpy_value = simulate_fmu(str(fmu("ClosedLoopForce", 2)), stop_time=T, output_interval=1e-3,
                              output=["muscle.F"], relative_tolerance=1e-10)["muscle.F"][-1]
    assert float(done.stdout.split()[-1]) == pytest.approx(fmpy_value, rel=1e-9)  # the same FMU in fmpy


@pytest.mark.parametrize("pattern, settings, expected", [
    (1, {"period": 0.03}, [0.03 * k for k in range(8)]),
    (2, {"period": 0.05, "doubletInterval": 0.005}, [0.05 * (k // 2) + 0.005 * (k % 2) for k in range(8)]),
    (3, {"period": 0.01, "burstPulses": 3, "burstPeriod": 0.1}, [0.1 * (k // 3) + 0.01 * (k % 3) for k in range(8)]),
    (4, {}, BAKIR_TRAINS["indirect"][0]),
])
def test_the_stimulator_patterns_rise_at_their_pulse_times(fmu_dir, pattern, settings, expected):
    result = simulate_fmu(str(fmu_dir / "fmi2" / "Stimulator.fmu"), stop_time=T, output_interval=STEP,
                          start_values={"pattern": pattern, "startTime": 0.0, **settings}, output=["pulse", "eta"])
    pulse = result["pulse"].astype(bool)
    rising = result["time"][1:][pulse[1:] & ~pulse[:-1]]
    rising = np.concatenate([result["time"][:1][pulse[:1]], rising])
    assert rising == pytest.approx(expected, abs=1e-12)
    assert np.all(result["eta"][pulse] == 1.0) and np.all(result["eta"][~pulse] == 0.0)
