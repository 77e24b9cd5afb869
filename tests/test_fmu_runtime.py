"""The FMU quality bar of DESIGN.md: events, tolerance, instances, resources, logging, derivatives."""
from __future__ import annotations

from ctypes import POINTER, c_double

import numpy as np
import pytest
from fmpy.fmi2 import fmi2EventInfo

import reference_models as ref
from fmi_harness import Harness


def _force_after(h: Harness, steps: list[float]) -> float:
    t = 0.0
    for step in steps:
        h.step(t, step)
        t += step
    return h.get("F")[0]


@pytest.mark.parametrize("version", [2, 3])
def test_pulse_times_become_exact_time_events(fmu, version):
    """One communication step over the whole train, or 400 steps, give the reference force."""
    exact = ref.ding(ref.BAKIR_TRAIN, [1.0] * 8, 0.4, np.array([0.4]))[0, 1]
    results = []
    for steps in ([0.4], [0.001] * 400, [0.037] * 10 + [0.03]):
        h = Harness(fmu("DingForceFatigue", version), "CS")
        h.init(tolerance=1e-10, stop=0.4)
        results.append(_force_after(h, steps))
        h.free()
    for force in results:
        assert force == pytest.approx(exact, rel=1e-9)


def test_model_exchange_announces_every_pulse_as_the_next_event_time(fmu):
    h = Harness(fmu("DingForceFatigue", 2), "ME")
    h.init(tolerance=1e-10, stop=0.4)
    info = fmi2EventInfo()
    announced = []
    for _ in range(9):
        h.fmu.fmi2NewDiscreteStates(h.fmu.component, info)
        if not info.nextEventTimeDefined:
            break
        announced.append(info.nextEventTime)
        h.fmu.enterContinuousTimeMode()
        h.fmu.setTime(info.nextEventTime)
        h.fmu.enterEventMode()
    h.free()
    # the unused pulse slots lie beyond the stop time (not 32 events at the last pulse)
    assert [t for t in announced if t <= 0.4] == ref.BAKIR_TRAIN[1:]
    assert all(t > 0.4 for t in announced[8:])


@pytest.mark.parametrize("version", [2, 3])
def test_the_tolerance_given_at_setup_drives_the_embedded_integrator(fmu, version):
    exact = ref.ding(ref.BAKIR_TRAIN, [1.0] * 8, 0.4, np.array([0.4]))[0, 1]
    tolerances, errors = (1e-3, 1e-6, 1e-10), []
    for tolerance in tolerances:
        h = Harness(fmu("DingForceFatigue", version), "CS")
        h.init(tolerance=tolerance, stop=0.4)
        errors.append(abs(_force_after(h, [0.4]) - exact) / exact)
        h.free()
    # the global error follows the local tolerance: smaller with it, within a factor 10 of it
    assert errors[0] > errors[1] > errors[2], errors
    assert all(e < 10 * t for e, t in zip(errors, tolerances)), errors


@pytest.mark.parametrize("version", [2, 3])
def test_instances_are_independent(fmu, version):
    path = fmu("ThreeCompartment", version)
    solo = {}
    for effort in (10.0, 2.0):
        h = Harness(path, "CS")
        h.init(stop=30.0)
        h.set_values(["B"], [effort])
        for k in range(30):
            h.step(float(k), 1.0)
        solo[effort] = h.get("MA", "MF", "a")
        h.free()
    a, b = Harness(path, "CS", name="a"), Harness(path, "CS", name="b")
    a.init(stop=30.0)
    b.init(stop=30.0)
    a.set_values(["B"], [10.0])
    b.set_values(["B"], [2.0])
    for k in range(30):  # interleaved steps
        a.step(float(k), 1.0)
        b.step(float(k), 1.0)
    assert a.get("MA", "MF", "a") == solo[10.0] and b.get("MA", "MF", "a") == solo[2.0]
    a.free()
    b.free()


@pytest.mark.parametrize("uri,path", [
    ("file:///tmp/my%20resources/", "/tmp/my resources/"),
    ("file:/tmp/my resources/", "/tmp/my resources/"),
    ("file:///tmp/plain/", "/tmp/plain/"),
])
def test_resource_uris_are_decoded_and_copied(fmu, uri, path):
    h = Harness(fmu("ThreeCompartment", 2), "CS", resources=uri)
    assert any(m == f"resources at '{path}'" for _, _, m in h.messages), h.messages
    h.free()


def test_fmi3_resource_path_is_copied(fmu):
    h = Harness(fmu("ThreeCompartment", 3), "CS")
    assert any(m.startswith("resources at '") for _, _, m in h.messages), h.messages
    h.free()


def test_without_logging_errors_are_still_reported(fmu):
    h = Harness(fmu("ThreeCompartment", 2), "CS", logging_on=False)
    assert h.messages == []  # no information messages
    h.init(stop=30.0)
    with pytest.raises(Exception):
        h.step(0.0, -1.0)
    assert "step size" in h.last_error()
    h.free()


def test_the_fmu_never_writes_to_stdout(fmu, capfd):
    for version in (2, 3):
        h = Harness(fmu("DingForceFatigue", version), "CS")
        h.init(stop=0.4)
        for bad in (lambda: h.step(0.0, -1.0), lambda: h.step(0.0, 0.1)):
            with pytest.raises(Exception):
                bad()
        h.free()
    out, _ = capfd.readouterr()
    assert out == ""


@pytest.mark.parametrize("version", [2, 3])
def test_directional_derivatives_match_finite_differences(fmu, version):
    h = Harness(fmu("DingForceFatigue", version), "ME")
    h.init(tolerance=1e-10, stop=0.4)
    states = ["CN", "F", "A", "Km", "tau1"]
    derivatives = [f"der({s})" for s in states]
    x = np.array([0.4, 150.0, 3000.0, 0.104, 0.051])
    h.fmu.enterContinuousTimeMode()
    get_derivatives = h.fmu.getDerivatives if version == 2 else h.fmu.getContinuousStateDerivatives
    buffer, out = np.zeros(5), np.zeros(5)

    def f(state):
        buffer[:] = state
        h.fmu.setContinuousStates(buffer.ctypes.data_as(POINTER(c_double)), 5)
        get_derivatives(out.ctypes.data_as(POINTER(c_double)), 5)
        return out.copy()

    f0 = f(x)
    unknowns = [h.vr[d] for d in derivatives]
    for k, s in enumerate(states):
        f(x)
        seed = [1.0]
        exact = np.array(h.fmu.getDirectionalDerivative(unknowns, [h.vr[s]], seed))
        step = 1e-6 * max(abs(x[k]), 1e-3)
        plus, minus = x.copy(), x.copy()
        plus[k] += step
        minus[k] -= step
        fd = (f(plus) - f(minus)) / (2 * step)
        assert np.allclose(exact, fd, rtol=1e-6, atol=1e-6 * np.abs(f0).max()), (s, exact, fd)
    if version == 3:
        f(x)
        jac = np.array([h.fmu.getDirectionalDerivative(unknowns, [h.vr[s]], [1.0]) for s in states]).T
        adjoint = np.array([h.fmu.getAdjointDerivative(unknowns, [h.vr[s] for s in states], list(row))
                            for row in np.eye(5)])
        assert np.allclose(adjoint, jac, rtol=1e-12, atol=1e-12)
    h.free()
