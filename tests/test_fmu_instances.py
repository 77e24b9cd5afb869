"""FmuFile.open and FmuInstance: an instance closed in good order is reused by the next open (it
saves fmpy's wrapping of the FMI functions) and starts as a new one would; one an FMI call
failed on is freed; a train's parameters given as one array set what the dict would."""
from __future__ import annotations

import numpy as np
import pytest

from fatigue_opt import fmu_driver
from fatigue_opt.fmu_driver import FmuError, FmuFile, ParameterLayout

T = 0.4  # s


@pytest.fixture
def ding(fmu):
    return FmuFile(fmu("DingForceFatigue", 2))


def _parameters(file: FmuFile) -> list[str]:
    return [name for name, v in file.variables.items() if v.causality == "parameter" and v.type == "Real"]


def _run(instance) -> np.ndarray:
    instance.step(0.0, T)
    return instance.get(*instance.file.states)


def test_a_closed_instance_is_reused_and_starts_as_a_new_one(ding):
    names = _parameters(ding)
    fresh = fmu_driver.FmuInstance(ding, "CS", 1e-10, T, {}, "fresh")  # never pooled: its own name
    defaults, expected = fresh.get(*names), _run(fresh)

    first = ding.open("CS", 1e-10, T, {"tau_c": 0.03, "A_rest": 2.0}, name="reuse")
    changed, component = _run(first), first.c
    first.close()
    again = ding.open("CS", 1e-10, T, {}, name="reuse")
    assert again.c == component  # the FMU instance is reused ...
    assert np.array_equal(again.get(*names), defaults)  # ... with every parameter back at its start value
    assert np.array_equal(_run(again), expected) and not np.array_equal(changed, expected)
    again.close()
    fresh.close()


def test_an_instance_an_fmi_call_failed_on_is_freed_not_reused(ding):
    broken = ding.open("CS", 1e-10, T, {}, name="failing")
    with pytest.raises(FmuError, match="DoStep: the step starts at t = 1"):
        broken.step(1.0, 0.1)
    broken.close()
    assert all(kept is not broken for kept in fmu_driver._IDLE.get((ding.directory, "CS", "failing"), []))
    other = ding.open("CS", 1e-10, T, {}, name="failing")
    assert other.messages == []
    other.close()


def test_a_second_close_does_not_give_the_instance_to_two_openers(ding):
    instance = ding.open("CS", 1e-10, T, {}, name="twice")
    instance.close()
    instance.close()
    a, b = ding.open("CS", 1e-10, T, {}, name="twice"), ding.open("CS", 1e-10, T, {}, name="twice")
    assert a.c != b.c
    a.close()
    b.close()


def test_a_stale_close_after_the_instance_was_handed_over_does_nothing(ding):
    """(From an outside review.) A's owner closes, B opens and gets A's FMU instance, A's owner
    closes again: B keeps it, a third opener gets another, and A fails loudly if used."""
    a = ding.open("CS", 1e-10, T, {}, name="stale")
    a.close()
    b = ding.open("CS", 1e-10, T, {"tau_c": 0.03}, name="stale")
    a.close()
    c = ding.open("CS", 1e-10, T, {}, name="stale")
    assert b.c != c.c and b.get("tau_c")[0] == 0.03
    with pytest.raises(AttributeError):
        a.step(0.0, T)
    b.close()
    c.close()


def test_at_most_idle_per_key_instances_are_kept(ding):
    opened = [ding.open("CS", 1e-10, T, {}, name="many") for _ in range(fmu_driver.IDLE_PER_KEY + 2)]
    for instance in opened:
        instance.close()
    kept = fmu_driver._IDLE[(ding.directory, "CS", "many")]
    assert [instance.c for instance in kept] == [instance.c for instance in opened[:fmu_driver.IDLE_PER_KEY]]


def test_a_train_as_one_array_sets_what_the_dict_does(ding):
    """initialize_values against initialize(dict): the same states after a run, bit for bit,
    with the Integer count among the values; a count that is no number fails as in the dict."""
    train = {"n": 5, **{f"t_pulse[{i + 1}]": 0.013 + 0.07 * i for i in range(5)},
             **{f"eta[{i + 1}]": 0.5 + 0.1 * i for i in range(5)}, "tau_c": 0.025}
    by_dict = ding.open("CS", 1e-10, T, {}, name="dict")
    by_dict.initialize(train)
    by_array = ding.open("CS", 1e-10, T, {}, name="array")
    by_array.initialize_values(ParameterLayout(train), np.array(list(train.values()), dtype=float))
    assert by_array.get("tau_c")[0] == 0.025
    assert np.array_equal(_run(by_array), _run(by_dict))
    with pytest.raises(ValueError, match="cannot convert float NaN to integer"):
        by_array.initialize_values(ParameterLayout(train), np.array([np.nan, *list(train.values())[1:]]))
    by_dict.close()
    by_array.close()


def test_a_reused_instance_takes_the_logger_back_from_another_fmpy_instance(ding):
    """fmpy's logger proxy has one global target: the logger of the last instance that set it.
    An fmpy instance with its own logger (a user's, here the conformance harness), made and
    freed between a close and the next open, must not keep it: the reused instance's error
    message reaches it (without the fix its message was lost, or the process crashed calling
    the freed logger)."""
    from fmi_harness import Harness

    instance = ding.open("CS", 1e-10, T, {}, name="logger")
    component = instance.c
    instance.close()
    other = Harness(ding.path, "CS")
    other.free()
    del other
    again = ding.open("CS", 1e-10, T, {}, name="logger")
    assert again.c == component
    with pytest.raises(FmuError, match="DoStep: the step starts at t = 1 but the last one ended at t = 0"):
        again.step(1.0, 0.1)
    again.close()
