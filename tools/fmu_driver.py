"""The optimizer's access to an FMU: fmpy's low-level FMI 2.0 classes, opened once and reused.

An FmuInstance is one Co-Simulation or Model Exchange instance. Arrays passed to the FMU are
allocated once; every failing call raises FmuError with the message the FMU logged. A closed
instance is kept for the next open of the same FMU (FmuFile.open), unless a call failed on it.
"""
from __future__ import annotations

import hashlib
import itertools
import os
import pickle
import threading
import zipfile
from collections import OrderedDict
from ctypes import POINTER, byref, c_double, c_int, c_size_t, c_uint, c_void_p, cast
from functools import lru_cache
from pathlib import Path

import fmpy
import numpy as np
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Model, FMU2Slave, calloc, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, fmi2EventInfo, fmi2FMUstate, free)
from fmpy.logging import addLoggerProxy

from fatigue_opt import paths


ADDRESSED = ("fmi2DoStep", "fmi2GetReal", "fmi2SetReal", "fmi2SetTime", "fmi2SetContinuousStates",
             "fmi2GetDirectionalDerivative")

# fmpy's native logger proxy (it formats the variadic message) keeps one global target: the
# logger of the last instance it was given. So every instance gets this one logger, and its
# messages are routed back to it by the componentEnvironment it was instantiated with.
_MESSAGES: dict[int, list[str]] = {}
_ENVIRONMENTS = itertools.count(1)  # 0 would arrive as None


def _route_message(env, instance, status, category, message):
    messages = _MESSAGES.get(env)
    if status >= 1 and messages is not None:
        messages.append(message.decode(errors="replace"))


_ROUTE_MESSAGE = fmi2CallbackLoggerTYPE(_route_message)


def _raw_functions(dll):
    """Typed ctypes handles of the library fmpy loaded (same instance pointers)."""
    class Raw:
        pass

    raw = Raw()
    specs = {
        "do_step": ("fmi2DoStep", [c_void_p, c_double, c_double, c_int]),
        "get_real": ("fmi2GetReal", [c_void_p, POINTER(c_uint), c_size_t, c_void_p]),
        "set_real": ("fmi2SetReal", [c_void_p, POINTER(c_uint), c_size_t, POINTER(c_double)]),
        "set_time": ("fmi2SetTime", [c_void_p, c_double]),
        "set_integer": ("fmi2SetInteger", [c_void_p, POINTER(c_uint), c_size_t, POINTER(c_int)]),
        "reset": ("fmi2Reset", [c_void_p]),
        "setup_experiment": ("fmi2SetupExperiment", [c_void_p, c_int, c_double, c_double, c_int, c_double]),
        "enter_initialization": ("fmi2EnterInitializationMode", [c_void_p]),
        "exit_initialization": ("fmi2ExitInitializationMode", [c_void_p]),
    }
    for attribute, (name, argtypes) in specs.items():
        function = getattr(dll, name)
        function.argtypes, function.restype = argtypes, c_int
        setattr(raw, attribute, function)
    return raw


class ParameterLayout:
    """A fixed tuple of parameter names whose values travel as one float array in this order:
    for a loop that sets the same parameters at every run (a pulse train), where a dict would
    be built and read name by name each time. FmuInstance.initialize_values and the pulse
    adjoint's parameter vector find their positions once per tuple of names."""

    __slots__ = ("names",)

    def __init__(self, names):
        self.names = tuple(names)


class FmuError(RuntimeError):
    """An FMU call failed; the message is the FMU's own."""


def sha256(path: str | Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


@lru_cache(maxsize=16)
def _unpacked(digest: str):
    """A loader of the FMU of this SHA-256: its directory, unpacked once into the cache
    (paths.cache_dir), and its parsed model description (pickled there too)."""
    directory = paths.cache_dir() / f"fmu-{digest[:24]}-fmpy{fmpy.__version__}"

    @lru_cache(maxsize=1)
    def load(path: Path):
        def fill(scratch: Path):
            with zipfile.ZipFile(path) as archive:
                archive.extractall(scratch)
            (scratch / "md.pickle").write_bytes(pickle.dumps(read_model_description(str(scratch))))

        paths.build_once(directory, "md.pickle", fill)
        return str(directory), pickle.loads((directory / "md.pickle").read_bytes())

    return load


class FmuFile:
    """An FMI 2.0 FMU unpacked once (per content, into the cache), with its variables by name."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        if not self.path.is_file():
            raise FmuError(f"{self.path}: no such FMU (run `fatigue-opt build`)")
        self.sha256 = sha256(self.path)
        self._dir, self.md = _unpacked(self.sha256)(self.path)
        if not self.md.fmiVersion.startswith("2."):
            raise FmuError(f"{self.path}: the optimizer drives FMI 2.0 FMUs, this one is FMI {self.md.fmiVersion}")
        self.variables = {v.name: v for v in self.md.modelVariables}
        self.states = [d.variable.derivative.name for d in self.md.derivatives]
        self.derivatives = [d.variable.name for d in self.md.derivatives]

    def vr(self, name: str) -> int:
        try:
            return self.variables[name].valueReference
        except KeyError:
            raise FmuError(f"{self.path.name} has no variable {name!r}") from None

    def unit(self, name: str) -> str:
        return self.variables[name].unit or ""

    def depends_on(self, known: str) -> bool:
        """Does any state derivative depend on `known` (ModelStructure)?"""
        target = self.variables[known]
        return any(target in (d.dependencies or []) for d in self.md.derivatives)

    def open(self, kind: str = "CS", tolerance: float = 1e-10, stop_time: float | None = None,
             parameters: dict | None = None, name: str = "optimizer") -> "FmuInstance":
        """An instance of this FMU, started at t = 0 with the parameters: one closed in good
        order before (its fmi2Reset and the parameters make it as a new one), else a new one."""
        with _IDLE_LOCK:
            idle = _IDLE.get((self.directory, kind, name))
            closed = idle.pop() if idle else None
        if closed is None:
            return FmuInstance(self, kind, tolerance, stop_time, parameters or {}, name)
        instance = closed.handed_over()
        instance.reopen(self, tolerance, stop_time, parameters or {})
        return instance

    def close(self):
        """Nothing to free: the unpacked FMU stays in the cache for the next FmuFile."""

    @property
    def directory(self) -> str:
        return self._dir


# Instances closed in good order, by (unpacked FMU, kind, instance name), for the next open:
# fmpy's wrapping of the FMI functions alone takes about 1.2 ms per instance, a few % of a
# solve. The keys used last are kept; an instance beyond IDLE_PER_KEY or IDLE_KEYS is freed.
_IDLE: OrderedDict[tuple, list["FmuInstance"]] = OrderedDict()
_IDLE_LOCK = threading.Lock()
IDLE_PER_KEY, IDLE_KEYS = 2, 8


def _new_idle_lock_in_a_forked_child():  # another thread may have held it at the fork
    global _IDLE_LOCK
    _IDLE_LOCK = threading.Lock()


os.register_at_fork(after_in_child=_new_idle_lock_in_a_forked_child)


class FmuInstance:
    def __init__(self, file: FmuFile, kind: str, tolerance: float, stop_time: float | None, parameters: dict,
                 name: str):
        self.file, self.kind, self.name, self.failed, self.in_use = file, kind, name, False, True
        self.messages: list[str] = []
        cls = FMU2Slave if kind == "CS" else FMU2Model
        interface = file.md.coSimulation if kind == "CS" else file.md.modelExchange
        self.fmu = cls(guid=file.md.guid, unzipDirectory=file.directory, modelIdentifier=interface.modelIdentifier,
                       instanceName=name)
        self._environment = next(_ENVIRONMENTS)
        _MESSAGES[self._environment] = self.messages
        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = _ROUTE_MESSAGE
        self._callbacks.componentEnvironment = self._environment
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        addLoggerProxy(byref(self._callbacks))
        try:
            self._call(lambda: self.fmu.instantiate(callbacks=self._callbacks))
        except FmuError:
            _MESSAGES.pop(self._environment, None)
            raise
        self.c = self.fmu.component
        self._raw = _raw_functions(self.fmu.dll)
        # for loops in C (fatigue_opt.solvers.fmi_loops): the library's own FMI 2.0 functions
        self.address = {name: cast(getattr(self.fmu.dll, name), c_void_p).value for name in ADDRESSED}
        self.tolerance, self.stop_time, self.parameters = tolerance, stop_time, dict(parameters)
        self._assignments, self._buffers = {}, {}
        self.initialize()

    def handed_over(self) -> "FmuInstance":
        """A new FmuInstance object that owns this closed one's FMU instance; this object is left
        empty, so that a stale reference fails loudly and its close does nothing (it cannot give
        the new owner's instance to a third)."""
        new = object.__new__(FmuInstance)
        new.__dict__.update(self.__dict__)
        self.__dict__.clear()
        self.in_use = False
        return new

    def reopen(self, file: FmuFile, tolerance: float, stop_time: float | None, parameters: dict):
        """Started again, as FmuFile.open would start a new instance."""
        self.file, self.failed, self.in_use = file, False, True
        self.messages.clear()
        # another fmpy instance (a user's, a test harness's) may have taken the logger proxy since
        self._callbacks.logger = _ROUTE_MESSAGE
        addLoggerProxy(byref(self._callbacks))
        self.tolerance, self.stop_time, self.parameters = tolerance, stop_time, dict(parameters)
        try:
            self.initialize()
        except BaseException:
            self.close()
            raise

    def _call(self, call):
        try:
            return call()
        except FMICallException as exc:
            self.failed = True
            detail = self.messages[-1] if self.messages else str(exc)
            raise FmuError(f"{self.file.path.name}: {detail}") from None
        except Exception as exc:  # fmpy raises plain exceptions for a failed instantiation
            self.failed = True
            detail = self.messages[-1] if self.messages else str(exc)
            raise FmuError(f"{self.file.path.name}: {detail}") from None

    def initialize(self, parameters: dict | None = None):
        """(Re)start at t = 0 with the given parameter values."""
        params = self.parameters if parameters is None else parameters
        real_refs, real_names, int_refs, int_names = self._assignment(tuple(params))
        self._start(real_refs, (c_double * len(real_names))(*[float(params[k]) for k in real_names]),
                    int_refs, (c_int * len(int_names))(*[int(params[k]) for k in int_names]))

    def initialize_values(self, layout: ParameterLayout, values: np.ndarray):
        """initialize() with the parameter values as one float array in the layout's order."""
        if layout.names not in self._buffers:
            self._buffers[layout.names] = self._buffered(layout.names)
        real_refs, real, real_view, real_at, int_refs, integer, int_at = self._buffers[layout.names]
        real_view[...] = values[real_at]
        integer[:] = [int(v) for v in values[int_at]]  # as initialize() converts them (a count)
        self._start(real_refs, real, int_refs, integer)

    def _buffered(self, names: tuple[str, ...]):
        """For the Real and then the Integer parameters among `names`: their value references, a
        buffer the FMU reads their values from (for the Reals with a numpy view of it) and their
        places in `names`."""
        real_refs, real_names, int_refs, int_names = self._assignment(names)
        at = {name: i for i, name in enumerate(names)}
        real = (c_double * len(real_names))()
        return (real_refs, real, np.ctypeslib.as_array(real) if real_names else np.zeros(0),
                np.array([at[n] for n in real_names], dtype=np.intp),
                int_refs, (c_int * len(int_names))(), np.array([at[n] for n in int_names], dtype=np.intp))

    def _start(self, real_refs, real_values, int_refs, int_values):
        raw, c = self._raw, self.c
        self.check(raw.reset(c), "fmi2Reset")
        self.check(raw.setup_experiment(c, self.tolerance is not None, self.tolerance or 0.0, 0.0,
                                        self.stop_time is not None, self.stop_time or 0.0), "fmi2SetupExperiment")
        if len(real_refs):
            self.check(raw.set_real(c, real_refs, len(real_refs), real_values), "fmi2SetReal")
        if len(int_refs):
            self.check(raw.set_integer(c, int_refs, len(int_refs), int_values), "fmi2SetInteger")
        self.check(raw.enter_initialization(c), "fmi2EnterInitializationMode")
        self.check(raw.exit_initialization(c), "fmi2ExitInitializationMode")
        if self.kind == "ME":
            info = fmi2EventInfo()
            self._call(lambda: self.fmu.fmi2NewDiscreteStates(self.c, byref(info)))
            self._call(self.fmu.enterContinuousTimeMode)

    def _assignment(self, names: tuple[str, ...]):
        """The value references of the Real and the Integer parameters among `names`, and those
        names: the same names at every initialize of a train, so they are looked up once."""
        if names not in self._assignments:
            refs = [self.file.vr(name) for name in names]  # an unknown name fails here, with its name
            kinds = [self.file.variables[name].type for name in names]
            real = [(r, n) for r, n, k in zip(refs, names, kinds) if k == "Real"]
            integer = [(r, n) for r, n, k in zip(refs, names, kinds) if k == "Integer"]
            self._assignments[names] = ((c_uint * len(real))(*[r for r, _ in real]), [n for _, n in real],
                                        (c_uint * len(integer))(*[r for r, _ in integer]), [n for _, n in integer])
        return self._assignments[names]

    # fast paths: the hot loops call the library directly, with arrays allocated once ----

    def check(self, status: int, function: str):
        if status > 1:
            self.failed = True
            detail = self.messages[-1] if self.messages else f"{function} returned status {status}"
            raise FmuError(f"{self.file.path.name}: {detail}")

    def refs(self, names: list[str]):
        """A value-reference array for repeated get/set calls."""
        return (c_uint * len(names))(*[self.file.vr(n) for n in names])

    def set_real(self, refs, values):
        buffer = (c_double * len(refs))(*values)
        self.check(self._raw.set_real(self.c, refs, len(refs), buffer), "fmi2SetReal")

    def get_real(self, refs, out: np.ndarray | None = None) -> np.ndarray:
        out = np.empty(len(refs)) if out is None else out
        self.check(self._raw.get_real(self.c, refs, len(refs), out.ctypes.data), "fmi2GetReal")
        return out

    def step(self, t: float, h: float):
        self.check(self._raw.do_step(self.c, t, h, 1), "fmi2DoStep")

    def get(self, *names: str) -> np.ndarray:
        return self.get_real(self.refs(list(names)))

    def get_state(self):
        state = fmi2FMUstate()
        self._call(lambda: self.fmu.fmi2GetFMUstate(self.c, byref(state)))
        return state

    def set_state(self, state):
        self._call(lambda: self.fmu.fmi2SetFMUstate(self.c, state))

    def free_state(self, state):
        self._call(lambda: self.fmu.fmi2FreeFMUstate(self.c, byref(state)))

    def set_time(self, t: float):
        """Model Exchange: the time of the next evaluations."""
        self.check(self._raw.set_time(self.c, t), "fmi2SetTime")

    def close(self):
        """Kept for the next FmuFile.open of this FMU, kind and name (up to IDLE_PER_KEY of them),
        unless an FMI call failed on it (the FMU may be unusable then): then freed."""
        freed = [self]
        with _IDLE_LOCK:  # two threads closing one instance: one of them closes it
            if not self.in_use:  # closed before, or handed over to another open since
                return
            self.in_use = False
            if not self.failed:
                key = (self.file.directory, self.kind, self.name)
                idle = _IDLE.setdefault(key, [])
                _IDLE.move_to_end(key)
                if len(idle) < IDLE_PER_KEY:
                    idle.append(self)
                    freed = []
                while len(_IDLE) > IDLE_KEYS:
                    freed += _IDLE.popitem(last=False)[1]
        for instance in freed:
            instance._free()

    def _free(self):
        try:
            self.fmu.fmi2FreeInstance(self.c)
        finally:
            self.fmu.freeLibrary()
            _MESSAGES.pop(self._environment, None)
