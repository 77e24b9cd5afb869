"""Saving, restoring and serializing the FMU state gives repeatable continuations."""
from __future__ import annotations

import numpy as np
import pytest

from fmi_harness import Harness

SAVE_AT = 0.12  # s, between two pulses of the Bakir train


def _continue(h: Harness, t0: float, t1: float, step: float) -> np.ndarray:
    rows, t = [], t0
    while t < t1 - 1e-12:
        h.step(t, step)
        t += step
        rows.append(h.get("CN", "F", "A", "Km", "tau1", "Es"))
    return np.array(rows)


def _state_calls(h: Harness):
    f = h.fmu
    if h.version == 2:
        return f.getFMUstate, f.setFMUstate, f.freeFMUstate, f.serializeFMUstate, f.deSerializeFMUstate
    return f.getFMUState, f.setFMUState, f.freeFMUState, f.serializeFMUState, f.deserializeFMUState


@pytest.mark.parametrize("version", [2, 3])
def test_restored_state_repeats_the_continuation_exactly(fmu, version):
    h = Harness(fmu("DingForceFatigue", version), "CS")
    h.init(tolerance=1e-10, stop=0.4)
    _continue(h, 0.0, SAVE_AT, 0.01)
    get, set_, free, _, _ = _state_calls(h)
    state = get()
    first = _continue(h, SAVE_AT, 0.4, 0.01)
    set_(state)
    second = _continue(h, SAVE_AT, 0.4, 0.01)
    set_(state)
    third = _continue(h, SAVE_AT, 0.4, 0.01)
    free(state)
    h.free()
    assert np.array_equal(first, second) and np.array_equal(first, third)
    assert first[-1, 1] == pytest.approx(292.5694, abs=1e-3)


@pytest.mark.parametrize("version", [2, 3])
def test_serialized_state_continues_in_another_instance(fmu, version):
    path = fmu("DingForceFatigue", version)
    a = Harness(path, "CS", name="a")
    a.init(tolerance=1e-10, stop=0.4)
    _continue(a, 0.0, SAVE_AT, 0.01)
    get, _, free, serialize, _ = _state_calls(a)
    state = get()
    blob = serialize(state)
    free(state)
    expected = _continue(a, SAVE_AT, 0.4, 0.01)

    b = Harness(path, "CS", name="b")
    b.init(tolerance=1e-10, stop=0.4)
    _, set_b, free_b, _, deserialize_b = _state_calls(b)
    restored = deserialize_b(blob)
    set_b(restored)
    free_b(restored)
    assert np.array_equal(_continue(b, SAVE_AT, 0.4, 0.01), expected)
    a.free()
    b.free()


@pytest.mark.parametrize("version", [2, 3])
def test_a_tunable_pulse_changed_after_restoring_acts_from_then_on(fmu, version):
    """The optimizer's use of states: rewind to before a pulse, move it, continue."""
    path = fmu("DingForceFatigue", version)
    h = Harness(path, "CS")
    h.init(tolerance=1e-10, stop=0.4)
    _continue(h, 0.0, SAVE_AT, 0.01)
    get, set_, free, _, _ = _state_calls(h)
    state = get()
    set_(state)
    h.set_values(["t_pulse[4]"], [0.16])  # was 0.15
    moved = _continue(h, SAVE_AT, 0.4, 0.01)[-1, 1]
    free(state)
    h.free()

    fresh = Harness(path, "CS")
    fresh.setup_and_init(tolerance=1e-10, stop=0.4)
    fresh.set_values(["t_pulse[4]"], [0.16])
    fresh.fmu.exitInitializationMode()
    direct = _continue(fresh, 0.0, 0.4, 0.01)[-1, 1]
    fresh.free()
    # the step sequences differ after the moved pulse: agreement to the integration tolerance
    assert moved == pytest.approx(direct, rel=1e-9)
