"""A serialized FMU state comes from outside: DeserializeFMUState checks its size, version,
model, checksum and the range of every field before the instance may use it (issue 9)."""
from __future__ import annotations

import ctypes
import shutil
import struct
import subprocess

import pytest

from fmi_harness import FMICallException, Harness

# The layout of a serialized state (fmu_state.c), as an attacker who read the sources sees it:
# magic u32, version u32, model hash u64, value count u64, checksum u64,
# mode, parameters_dirty, k1_valid, stop_time_defined (i32 each),
# time, start_time, stop_time, tolerance, h (f64 each), then the values.
CHECKSUM, MODE, TIME, TOLERANCE, STEP, VALUES = 24, 32, 48, 72, 80, 88
FNV_OFFSET, FNV_PRIME = 1469598103934665603, 1099511628211


def fnv1a(data: bytes) -> int:
    h = FNV_OFFSET
    for byte in data:
        h = ((h ^ byte) * FNV_PRIME) % 2**64
    return h


def reseal(blob: bytearray) -> bytearray:
    """Write a matching checksum, so that only the range checks stand in the way."""
    blob[CHECKSUM:CHECKSUM + 8] = struct.pack("<Q", fnv1a(bytes(blob[:CHECKSUM] + blob[CHECKSUM + 8:])))
    return blob


def _calls(h: Harness):
    f = h.fmu
    if h.version == 2:
        return f.getFMUstate, f.freeFMUstate, f.serializeFMUstate, f.fmi2DeSerializeFMUstate
    return f.getFMUState, f.freeFMUState, f.serializeFMUState, f.fmi3DeserializeFMUState


def serialized(h: Harness) -> bytearray:
    get, free, serialize, _ = _calls(h)
    state = get()
    blob = bytearray(serialize(state))
    free(state)
    return blob


def deserialize(h: Harness, blob: bytes):
    _, _, _, raw = _calls(h)
    cell = ctypes.c_char if h.version == 2 else ctypes.c_ubyte
    buffer = ctypes.cast((cell * len(blob)).from_buffer_copy(bytes(blob)), ctypes.POINTER(cell))
    state = ctypes.c_void_p()
    raw(h.fmu.component, buffer, len(blob), ctypes.byref(state))
    return state


@pytest.fixture(params=[2, 3], ids=["fmi2", "fmi3"])
def ding(fmu, request):
    h = Harness(fmu("DingForceFatigue", request.param), "CS")
    h.init(stop=0.4)
    h.step(0.0, 0.12)
    yield h
    h.free()


def expect_refused(h: Harness, blob: bytes, *words: str):
    with pytest.raises(FMICallException):
        deserialize(h, blob)
    message = h.last_error()
    assert "DeserializeFMUState" in message
    for word in words:
        assert word in message, f"{word!r} not in {message!r}"


def test_a_genuine_state_passes_the_checks(ding):
    state = deserialize(ding, serialized(ding))
    (ding.fmu.setFMUstate if ding.version == 2 else ding.fmu.setFMUState)(state)
    ding.step(0.12, 0.28)
    assert ding.get("F")[0] == pytest.approx(292.5694, abs=1e-3)


def test_a_flipped_byte_is_caught_by_the_checksum(ding):
    blob = serialized(ding)
    blob[VALUES + 8 * 3] ^= 0x01  # a state value: still a finite number
    expect_refused(ding, blob, "corrupt", "checksum")


@pytest.mark.parametrize("mode", [-1, 0, 3, 1 << 6, 1 << 7, 1 << 20])
def test_an_invalid_mode_is_refused_even_with_a_matching_checksum(ding, mode):
    blob = serialized(ding)
    blob[MODE:MODE + 4] = struct.pack("<i", mode)
    expect_refused(ding, reseal(blob), "invalid mode")


@pytest.mark.parametrize("tolerance", [-1.0, 0.0, 1.0, float("nan"), float("inf")])
def test_an_invalid_tolerance_is_refused_even_with_a_matching_checksum(ding, tolerance):
    blob = serialized(ding)
    blob[TOLERANCE:TOLERANCE + 8] = struct.pack("<d", tolerance)
    expect_refused(ding, reseal(blob), "tolerance")


@pytest.mark.parametrize("offset, value, words", [
    (TIME, -1.0, ("invalid times",)),
    (STEP, -0.5, ("step size",)),
    (VALUES + 8 * 2, float("nan"), ("not finite",)),
])
def test_invalid_times_steps_and_values_are_refused(ding, offset, value, words):
    blob = serialized(ding)
    blob[offset:offset + 8] = struct.pack("<d", value)
    expect_refused(ding, reseal(blob), *words)


def test_a_parameter_outside_its_range_is_refused(ding):
    """The pulse count n (first parameter, after time and the 5 states) set to 41 > nMax."""
    blob = serialized(ding)
    at = VALUES + 8 * (1 + 5)
    assert struct.unpack("<d", blob[at:at + 8])[0] == 8.0  # n = 8 where the layout says
    blob[at:at + 8] = struct.pack("<d", 41.0)
    expect_refused(ding, reseal(blob), "n = 41", "outside its range")


def test_an_event_time_that_does_not_follow_from_the_parameters_is_refused(ding):
    blob = serialized(ding)
    values = struct.unpack(f"<{(len(blob) - VALUES) // 8}d", blob[VALUES:])
    tau = len(values) - 5 - 2 - 40  # the 40 event times, then the frozen work's (te, valid), then k1
    assert values[tau + 2] == pytest.approx(0.10)  # the third pulse
    at = VALUES + 8 * (tau + 2)
    blob[at:at + 8] = struct.pack("<d", 0.3)
    expect_refused(ding, reseal(blob), "event time 0.3")


def test_an_invalid_flag_of_the_frozen_work_is_refused(ding):
    """The last entry of the data block (before the 5 values of k1) says whether the frozen work
    (fmu_build/frozen.py) was valid: 0 or 1."""
    blob = serialized(ding)
    at = len(blob) - 8 * (5 + 1)
    assert struct.unpack("<d", blob[at:at + 8])[0] == 1.0  # valid after the step to 0.12
    blob[at:at + 8] = struct.pack("<d", 0.5)
    expect_refused(ding, reseal(blob), "invalid flag")


def test_another_version_is_refused(ding):
    blob = serialized(ding)
    blob[4:8] = struct.pack("<I", 1)
    expect_refused(ding, reseal(blob), "version 1")


def test_a_co_simulation_state_is_refused_by_a_model_exchange_instance(fmu):
    cs = Harness(fmu("DingForceFatigue", 2), "CS", name="cs")
    cs.init(stop=0.4)
    cs.step(0.0, 0.1)
    blob = serialized(cs)
    cs.free()
    me = Harness(fmu("DingForceFatigue", 2), "ME", name="me")
    me.init(stop=0.4)
    expect_refused(me, blob, "invalid mode")
    me.free()


def test_a_truncated_state_is_refused(ding):
    expect_refused(ding, serialized(ding)[:-8], "bytes given")


STATE_ROUND_TRIP_C = r"""
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
typedef void *C;
typedef struct { void (*logger)(void *, const char *, int, const char *, const char *, ...);
                 void *(*alloc)(size_t, size_t); void (*free)(void *); void *step; void *env; } Callbacks;
static void quiet(void *e, const char *i, int s, const char *c, const char *m, ...) {}
#define F(name, ret, args) ret(*name) args = (ret(*) args)dlsym(lib, #name)
int main(int argc, char **argv) {
    void *lib = dlopen(argv[1], RTLD_NOW);
    Callbacks cb = {quiet, calloc, free, NULL, NULL};
    F(fmi2Instantiate, C, (const char *, int, const char *, const char *, const Callbacks *, int, int));
    F(fmi2SetupExperiment, int, (C, int, double, double, int, double));
    F(fmi2EnterInitializationMode, int, (C));
    F(fmi2ExitInitializationMode, int, (C));
    F(fmi2DoStep, int, (C, double, double, int));
    F(fmi2Reset, int, (C));
    F(fmi2SetReal, int, (C, const unsigned *, size_t, const double *));
    F(fmi2GetFMUstate, int, (C, void **));
    F(fmi2SetFMUstate, int, (C, void *));
    F(fmi2FreeFMUstate, int, (C, void **));
    F(fmi2SerializedFMUstateSize, int, (C, void *, size_t *));
    F(fmi2SerializeFMUstate, int, (C, void *, char *, size_t));
    F(fmi2DeSerializeFMUstate, int, (C, const char *, size_t, void **));
    F(fmi2FreeInstance, void, (C));
    unsigned vr = (unsigned)atoi(argv[3]);
    double late = 0.3;
    void *state = NULL, *copy = NULL, *bad = NULL;
    size_t size;
    char *blob;
    int failures = 0;
    C c = fmi2Instantiate("valgrind", 1, argv[2], "file:///tmp/", &cb, 0, 0);
    fmi2SetupExperiment(c, 1, 1e-10, 0.0, 1, 0.4);
    fmi2EnterInitializationMode(c);
    fmi2ExitInitializationMode(c);
    failures += fmi2DoStep(c, 0.0, 0.12, 1) != 0;
    failures += fmi2GetFMUstate(c, &state) != 0;
    fmi2SerializedFMUstateSize(c, state, &size);
    blob = malloc(size);
    failures += fmi2SerializeFMUstate(c, state, blob, size) != 0;
    failures += fmi2DeSerializeFMUstate(c, blob, size, &copy) != 0;     /* a new state */
    failures += fmi2DeSerializeFMUstate(c, blob, size, &copy) != 0;     /* into the existing one */
    blob[size - 1] ^= 1;
    failures += fmi2DeSerializeFMUstate(c, blob, size, &bad) != 3;      /* corrupt: refused */
    failures += bad != NULL;
    failures += fmi2SetFMUstate(c, copy) != 0;
    failures += fmi2SetReal(c, &vr, 1, &late) != 3;                     /* a fired pulse: refused */
    failures += fmi2SetFMUstate(c, state) != 0;
    failures += fmi2DoStep(c, 0.12, 0.28, 1) != 0;
    fmi2FreeFMUstate(c, &state);
    fmi2FreeFMUstate(c, &copy);
    free(blob);
    fmi2FreeInstance(c);
    dlclose(lib);
    printf("failures %d\n", failures);
    return failures != 0;
}
"""


@pytest.mark.skipif(shutil.which("valgrind") is None, reason="valgrind is not installed")
def test_states_and_refusals_are_clean_under_valgrind(fmu, tmp_path):
    from test_c_master import _binary

    so, guid, vr = _binary(fmu("DingForceFatigue", 2))
    source = tmp_path / "states.c"
    source.write_text(STATE_ROUND_TRIP_C)
    exe = tmp_path / "states"
    subprocess.run(["cc", "-std=c99", "-Wall", "-Wno-unused-parameter", "-o", str(exe), str(source), "-ldl"],
                   check=True)
    done = subprocess.run(["valgrind", "--leak-check=full", "--errors-for-leak-kinds=definite,indirect",
                           "--error-exitcode=3", "-q", str(exe), str(so), guid, str(vr["t_pulse[2]"])],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stdout + done.stderr
    assert done.stdout.strip() == "failures 0"
