"""Non-finite values are refused everywhere a master can pass them, not only on inputs in
Co-Simulation: parameters (fixed before initialization, tunable during a run), Model Exchange
inputs, states and time. Each refusal returns an error and names the variable."""
from __future__ import annotations

import ctypes
import math

import pytest

from fmi_harness import Harness, expect_error



@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("value", [math.nan, math.inf])
def test_non_finite_fixed_parameter_before_initialization_is_refused(fmu, version, value):
    h = Harness(fmu("ThreeCompartment", version), "CS")
    expect_error(h, lambda: h.set_values(["F"], [value]), "F", "not finite")
    h.free()


@pytest.mark.parametrize("version", [2, 3])
def test_non_finite_tunable_parameter_during_a_run_is_refused(fmu, version):
    h = Harness(fmu("DingForceFatigue", version), "CS")
    h.init(stop=0.4)
    h.step(0.0, 0.1)
    expect_error(h, lambda: h.set_values(["t_pulse[6]"], [math.nan]), "t_pulse[6]", "not finite")
    h.free()


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("value", [math.nan, -math.inf])
def test_non_finite_input_of_a_model_exchange_instance_is_refused(fmu, version, value):
    h = Harness(fmu("ThreeCompartment", version), "ME")
    h.init(stop=30.0)
    expect_error(h, lambda: h.set_values(["B"], [value]), "B", "not finite")
    h.free()


def test_non_finite_states_and_time_of_a_model_exchange_instance_are_refused(fmu):
    h = Harness(fmu("ThreeCompartment", 2), "ME")
    h.init(stop=30.0)
    h.fmu.enterContinuousTimeMode()
    expect_error(h, lambda: h.fmu.setTime(math.nan), "SetTime", "not finite")
    h.free()
    h = Harness(fmu("ThreeCompartment", 2), "ME")
    h.init(stop=30.0)
    h.fmu.enterContinuousTimeMode()
    count = len(h.md.derivatives)
    states = (ctypes.c_double * count)(math.nan, *[0.0] * (count - 1))
    expect_error(h, lambda: h.fmu.setContinuousStates(states, count), "SetContinuousStates", "not finite")
    h.free()
