"""Model Exchange as outside importers drive it (issue 12), through fmpy's FMI calls: a pulse
restarts the importer's integrator, a tunable parameter set in Continuous-Time Mode acts at the
next event (which the FMU asks for), and after a state restore the FMU asks for the event that
announces the next pulse. The same habits in the real importers: test_importers.py."""
from __future__ import annotations

import numpy as np
import pytest
from fmpy import simulate_fmu
from fmpy.fmi2 import fmi2EventInfo

import reference_models as ref
from fmi_harness import FMICallException, Harness

VERSIONS = pytest.mark.parametrize("version", [2, 3], ids=["fmi2", "fmi3"])
WARNING = 1


def update(h: Harness) -> tuple[bool, bool, float]:
    """One event iteration: (valuesOfContinuousStatesChanged, nextEventTimeDefined, nextEventTime)."""
    if h.version == 2:
        info = fmi2EventInfo()
        h.fmu.fmi2NewDiscreteStates(h.fmu.component, info)
        return bool(info.valuesOfContinuousStatesChanged), bool(info.nextEventTimeDefined), info.nextEventTime
    _, _, _, changed, defined, nxt = h.fmu.updateDiscreteStates()
    return bool(changed), bool(defined), nxt


def enter_event_mode_asked(h: Harness) -> bool:
    return bool(h.fmu.completedIntegratorStep(True)[0])


def start_model_exchange(path) -> Harness:
    h = Harness(path, "ME")
    h.init(tolerance=1e-10, stop=0.4)
    update(h)
    h.fmu.enterContinuousTimeMode()
    return h


@VERSIONS
def test_a_pulse_event_tells_the_importer_to_restart_its_integrator(fmu, version):
    # fmusim's CVODE restarts only on valuesOfContinuousStatesChanged; without it F(0.4 s) = 267.9 N
    h = start_model_exchange(fmu("DingForceFatigue", version))
    h.fmu.setTime(0.05)
    assert enter_event_mode_asked(h)  # the importer stepped onto the pulse at 0.05
    h.fmu.enterEventMode()
    assert update(h) == (True, True, 0.1)
    assert update(h) == (False, True, 0.1)  # a second iteration at the same time changes nothing
    h.free()


def _simulate_with_change_at(path, at: float, name: str, value: float) -> float:
    """fmpy's Model Exchange loop, with `name` set to `value` once the step reaching `at` finished."""
    h = Harness(path, "ME")  # its logger records the messages (fmpy's logger proxy is global)
    done = []

    def step_finished(time, recorder):
        if time >= at - 1e-12 and not done:
            h.set_values([name], [value])
            done.append(time)
        return True

    result = simulate_fmu(str(h.dir), model_description=h.md, fmu_instance=h.fmu, fmi_type="ModelExchange",
                          stop_time=0.4, output_interval=0.001, relative_tolerance=1e-10, output=["F"],
                          step_finished=step_finished)
    assert done, "the change was never made"
    assert [m for status, _, m in h.messages if status == WARNING and "Continuous-Time Mode" in m]
    assert not h.errors()
    return float(result["F"][-1])


@VERSIONS
def test_a_pulse_moved_in_continuous_time_mode_fires_at_its_new_time(fmu, version):
    # OMSimulator sets tunable parameters between its integrator steps, in Continuous-Time Mode
    force = _simulate_with_change_at(fmu("DingForceFatigue", version), 0.3, "t_pulse[8]", 0.36)
    train = ref.BAKIR_TRAIN[:7] + [0.36]
    expected = ref.ding(train, [1.0] * 8, 0.4, np.array([0.4]))[0, 1]
    assert force == pytest.approx(expected, rel=1e-7)
    assert abs(force - 292.5694288) > 1.0  # the change did act


@VERSIONS
def test_a_change_in_continuous_time_mode_is_a_warning_and_acts_at_the_next_event(fmu, version):
    h = start_model_exchange(fmu("DingForceFatigue", version))
    h.fmu.setTime(0.3)
    h.fmu.enterEventMode()
    update(h)
    h.fmu.enterContinuousTimeMode()
    assert not enter_event_mode_asked(h)
    h.set_values(["t_pulse[8]"], [0.36])
    warnings = [m for status, _, m in h.messages if status == WARNING]
    assert warnings and "Continuous-Time Mode" in warnings[-1] and "next event" in warnings[-1]
    assert h.get("t_pulse[8]") == [0.36]
    assert enter_event_mode_asked(h)  # the FMU asks for the event that applies the change
    h.fmu.enterEventMode()
    assert update(h)[1:] == (True, 0.35)
    h.fmu.enterContinuousTimeMode()
    h.fmu.setTime(0.35)
    h.fmu.enterEventMode()
    assert update(h)[1:] == (True, 0.36)  # the eighth pulse at its new time
    h.free()


@VERSIONS
def test_a_fired_pulse_stays_refused_in_continuous_time_mode(fmu, version):
    h = start_model_exchange(fmu("DingForceFatigue", version))
    h.fmu.setTime(0.12)
    h.fmu.enterEventMode()
    update(h)
    h.fmu.enterContinuousTimeMode()
    with pytest.raises(FMICallException):
        h.set_values(["eta[1]"], [0.3])
    assert "eta[1]" in h.last_error() and "already happened" in h.last_error()
    h.free()


@VERSIONS
def test_after_a_state_restore_the_next_step_asks_for_the_event_that_announces_the_next_pulse(fmu, version):
    # fmusim 0.8.0 restores an ME state and goes on integrating without Event Mode: F = 51.6 N
    h = start_model_exchange(fmu("DingForceFatigue", version))
    h.fmu.setTime(0.2)
    h.fmu.enterEventMode()
    update(h)
    h.fmu.enterContinuousTimeMode()
    get_state = h.fmu.getFMUstate if version == 2 else h.fmu.getFMUState
    set_state = h.fmu.setFMUstate if version == 2 else h.fmu.setFMUState
    state = get_state()
    h.fmu.setTime(0.25)
    assert not enter_event_mode_asked(h)
    set_state(state)
    assert enter_event_mode_asked(h)
    h.fmu.enterEventMode()
    assert update(h)[1:] == (True, 0.3)
    h.fmu.enterContinuousTimeMode()
    assert not enter_event_mode_asked(h)  # asked once
    h.free()


@VERSIONS
def test_model_exchange_needs_the_completed_integrator_step_where_it_may_ask_for_an_event(fmu, version):
    # fmpy reads FMI 2's completedIntegratorStepNotNeeded into needsCompletedIntegratorStep
    md = Harness(fmu("DingForceFatigue", version), "ME", instantiate=False).md
    assert md.modelExchange.needsCompletedIntegratorStep is True
