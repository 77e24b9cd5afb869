"""Each FMU, in Model Exchange and Co-Simulation, FMI 2.0 and 3.0, against a reference
integration of the same equations written independently in reference_models.py."""
from __future__ import annotations

import numpy as np
import pytest
from fmpy import simulate_fmu

import reference_models as ref
from fmi_harness import Harness

RELATIVE = 1e-6  # of each output's largest magnitude over the run
EFFORT = [(0.0, 10.0), (5.0, 2.0), (12.0, 0.0), (20.0, 6.5), (26.0, 0.5)]  # (start, B in 1/s)
THREE_OUTPUTS = ["MA", "MF", "a", "b", "c", "e"]
DING_OUTPUTS = ["CN", "F", "A", "Km", "tau1", "Es"]
TRAIN = ([0.0, 0.021, 0.065, 0.090, 0.230], [1.0, 0.4, 0.8, 1.0, 0.25])  # times (s), amplitudes


def assert_close(actual: np.ndarray, reference: np.ndarray, names: list[str]):
    for k, name in enumerate(names):
        scale = np.max(np.abs(reference[:, k])) or 1.0
        error = np.max(np.abs(actual[:, k] - reference[:, k])) / scale
        assert error <= RELATIVE, f"{name}: relative deviation {error:.2e} from the reference integration"


def effort_at(t: float) -> float:
    return [b for start, b in EFFORT if start <= t][-1]


def three_compartment_cs(path, samples) -> np.ndarray:
    h = Harness(path, "CS")
    h.init(tolerance=1e-10, stop=30.0)
    rows = [h.get(*THREE_OUTPUTS)]
    for t0, t1 in zip(samples[:-1], samples[1:]):
        h.set_values(["B"], [effort_at(t0)])
        h.step(t0, t1 - t0)
        rows.append(h.get(*THREE_OUTPUTS))
    h.free()
    return np.array(rows)


def three_compartment_me(path, samples) -> np.ndarray:
    steps = []
    for (start, b), end in zip(EFFORT, [p[0] for p in EFFORT[1:]] + [30.0]):
        steps += [(start, b), (end, b)]
    signal = np.array(steps, dtype=[("time", float), ("B", float)])
    result = simulate_fmu(str(path), fmi_type="ModelExchange", input=signal, relative_tolerance=1e-11,
                          stop_time=30.0, output_interval=samples[1] - samples[0], output=THREE_OUTPUTS)
    return _at(result, samples, THREE_OUTPUTS)


def _at(result, samples, names) -> np.ndarray:
    """Rows of an fmpy result at the sample times (the last row where a time repeats at an event)."""
    times = result["time"]
    rows = []
    for t in samples:
        k = np.flatnonzero(np.isclose(times, t, rtol=0, atol=1e-9))
        assert len(k), f"no output at t = {t}"
        rows.append([result[n][k[-1]] for n in names])
    return np.array(rows)


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("kind", ["CS", "ME"])
def test_three_compartment_matches_reference_integration(fmu, version, kind):
    samples = np.round(np.arange(0.0, 30.0 + 1e-9, 0.25), 10)
    path = fmu("ThreeCompartment", version)
    actual = three_compartment_cs(path, samples) if kind == "CS" else three_compartment_me(path, samples)
    reference = ref.three_compartment(EFFORT, 30.0, samples)
    assert_close(actual, reference, THREE_OUTPUTS)


def ding_cs(path, samples, times, amplitudes) -> np.ndarray:
    h = Harness(path, "CS")
    h.setup_and_init(tolerance=1e-10, stop=0.4)
    _set_train(h, times, amplitudes)
    h.fmu.exitInitializationMode()
    rows = [h.get(*DING_OUTPUTS)]
    for t0, t1 in zip(samples[:-1], samples[1:]):
        h.step(t0, t1 - t0)
        rows.append(h.get(*DING_OUTPUTS))
    h.free()
    return np.array(rows)


def _set_train(h: Harness, times, amplitudes):
    n = len(times)
    h.set_values([f"t_pulse[{i + 1}]" for i in range(n)] + [f"eta[{i + 1}]" for i in range(n)],
                 list(times) + list(amplitudes))
    (h.fmu.setInteger if h.version == 2 else h.fmu.setInt32)([h.vr["n"]], [n])


def ding_me(path, samples, times, amplitudes) -> np.ndarray:
    n = len(times)
    start = {"n": n, **{f"t_pulse[{i + 1}]": t for i, t in enumerate(times)},
             **{f"eta[{i + 1}]": a for i, a in enumerate(amplitudes)}}
    result = simulate_fmu(str(path), fmi_type="ModelExchange", start_values=start, relative_tolerance=1e-11,
                          stop_time=0.4, output_interval=samples[1] - samples[0], output=DING_OUTPUTS)
    return _at(result, samples, DING_OUTPUTS)


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("kind", ["CS", "ME"])
@pytest.mark.parametrize("train", ["bakir", "irregular"])
def test_ding_matches_reference_integration(fmu, version, kind, train):
    # a grid that never falls on a pulse: the integrator must find the pulses itself
    samples = np.round(np.arange(0.0, 0.4 + 1e-12, 0.0008), 10)
    times, amplitudes = (ref.BAKIR_TRAIN, [1.0] * 8) if train == "bakir" else TRAIN
    path = fmu("DingForceFatigue", version)
    run = ding_cs if kind == "CS" else ding_me
    actual = run(path, samples, times, amplitudes)
    reference = ref.ding(times, amplitudes, 0.4, samples)
    assert_close(actual, reference, DING_OUTPUTS)


@pytest.mark.parametrize("version", [2, 3])
def test_model_exchange_and_co_simulation_agree(fmu, version):
    samples = np.round(np.arange(0.0, 0.4 + 1e-12, 0.0008), 10)
    path = fmu("DingForceFatigue", version)
    cs = ding_cs(path, samples, *TRAIN)
    me = ding_me(path, samples, *TRAIN)
    assert_close(me, cs, DING_OUTPUTS)
