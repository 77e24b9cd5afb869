"""Communication steps at the extremes (issue 9): a step below the time resolution is a time
advance, a huge smooth step takes few internal steps, and a huge stiff step fails at once with
a message instead of grinding through a million internal steps."""
from __future__ import annotations

import time

import numpy as np
import pytest

import reference_models as ref
from fmi_harness import FMICallException, Harness

VERSIONS = pytest.mark.parametrize("version", [2, 3], ids=["fmi2", "fmi3"])
M0, F, R = 100.0, 0.0206, 0.0084  # ThreeCompartment's defaults


@VERSIONS
def test_a_subnormal_step_at_the_start_is_a_time_advance(fmu, version):
    """It used to shrink the initial step to 0 and loop a million times without advancing."""
    h = Harness(fmu("ThreeCompartment", version), "CS")
    h.init(stop=30.0)
    h.set_values(["B"], [1.0])
    started = time.perf_counter()
    h.step(0.0, 1e-320)
    assert time.perf_counter() - started < 0.1
    ma = h.get("MA")[0]
    assert ma == pytest.approx(1.0 * M0 * 1e-320, rel=1e-3)  # dMA/dt = B*M0 at the start
    h.step(1e-320, 1.0 - 1e-320)
    after = h.get("MA", "c")
    h.free()
    expected = ref.three_compartment([(0.0, 1.0)], 1.0, np.array([1.0]))[0]
    assert after[0] == pytest.approx(expected[0], rel=1e-8)
    assert after[1] == pytest.approx(1.0, rel=1e-12)  # c = integral of B


@VERSIONS
def test_a_step_below_the_resolution_of_the_current_time_leaves_the_state(fmu, version):
    h = Harness(fmu("DingForceFatigue", version), "CS")
    h.init(stop=0.4)
    h.step(0.0, 0.1)
    before = h.get("F", "CN", "A")
    h.step(0.1, 1e-320)  # 0.1 + 1e-320 == 0.1
    h.step(0.1, 1e-18)
    assert h.get("F", "CN", "A") == before
    h.step(0.1, 0.3)
    force = h.get("F")[0]
    h.free()
    assert force == pytest.approx(ref.ding(ref.BAKIR_TRAIN, [1.0] * 8, 0.4, np.array([0.4]))[0, 1], rel=1e-9)


@VERSIONS
def test_a_huge_smooth_step_reaches_the_steady_state_quickly(fmu, version):
    h = Harness(fmu("ThreeCompartment", version), "CS")
    h.init()
    h.set_values(["B"], [1.0])
    started = time.perf_counter()
    h.step(0.0, 1e6)
    elapsed = time.perf_counter() - started
    ma, mf = h.get("MA", "MF")
    h.free()
    # steady state of dMA = B*(M0 - MA - MF) - F*MA + R*MF = 0, dMF = F*MA - R*MF = 0
    assert ma == pytest.approx(M0 * R / (R + F), rel=1e-8)
    assert mf == pytest.approx(M0 * F / (R + F), rel=1e-8)
    assert elapsed < 1.0


@VERSIONS
def test_a_huge_stiff_step_fails_at_once_with_a_message(fmu, version):
    """CN decays with tau_c = 20 ms: DOPRI5 is stable only for h <= 3.3 tau_c, so 1e6 s would
    need 1.5e7 internal steps; it used to take 1e6 of them (seconds) before failing."""
    h = Harness(fmu("DingForceFatigue", version), "CS")
    h.init()
    started = time.perf_counter()
    with pytest.raises(FMICallException):
        h.step(0.0, 1e6)
    elapsed = time.perf_counter() - started
    message = h.last_error()
    h.free()
    assert "stiff" in message and "shorter communication steps" in message, message
    assert elapsed < 0.5, elapsed


@VERSIONS
def test_the_same_span_in_shorter_communication_steps_succeeds(fmu, version):
    """What the message advises works: 100 s of stiff decay in steps of 10 s."""
    h = Harness(fmu("DingForceFatigue", version), "CS")
    h.init()
    for k in range(10):
        h.step(10.0 * k, 10.0)
    force, a = h.get("F", "A")
    h.free()
    reference = ref.ding(ref.BAKIR_TRAIN, [1.0] * 8, 100.0, np.array([100.0]))[0]
    assert force == pytest.approx(reference[1], abs=1e-6)
    assert a == pytest.approx(reference[2], rel=1e-9)
