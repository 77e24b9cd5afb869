"""Raw FMI access through fmpy's low-level classes, recording what the FMU logs."""
from __future__ import annotations

import zipfile
from ctypes import byref
from pathlib import Path

from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Model, FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
from fmpy.fmi3 import FMU3Model, FMU3Slave
from fmpy.logging import addLoggerProxy
from fmpy.fmi2 import calloc, free

__all__ = ["Harness", "FMICallException", "expect_error", "unzip"]

_UNZIPPED: dict[Path, Path] = {}


def unzip(path: Path, into: Path | None = None) -> Path:
    path = Path(path)
    if into is None and path in _UNZIPPED:
        return _UNZIPPED[path]
    target = into or path.with_suffix(".unzipped")
    with zipfile.ZipFile(path) as z:
        z.extractall(target)
    if into is None:
        _UNZIPPED[path] = target
    return target


class Harness:
    """One FMU instance (FMI 2 or 3, ME or CS) and the messages it logged."""

    def __init__(self, path: Path, kind: str = "CS", name: str = "test", logging_on: bool = True,
                 token: str | None = None, resources: str | None = None, instantiate: bool = True):
        self.path = Path(path)
        self.dir = unzip(self.path)
        self.md = read_model_description(str(self.dir))
        self.version = int(self.md.fmiVersion[0])
        self.kind = kind
        self.messages: list[tuple[int, str, str]] = []
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        identifier = (self.md.coSimulation if kind == "CS" else self.md.modelExchange).modelIdentifier
        token = token if token is not None else (self.md.guid if self.version == 2 else self.md.instantiationToken)
        cls = {(2, "CS"): FMU2Slave, (2, "ME"): FMU2Model, (3, "CS"): FMU3Slave, (3, "ME"): FMU3Model}[
            (self.version, kind)]
        self.fmu = cls(guid=token, unzipDirectory=str(self.dir), modelIdentifier=identifier, instanceName=name)
        self.resources = resources
        if instantiate:
            self.instantiate(logging_on)

    def _log2(self, env, instance, status, category, message):
        self.messages.append((status, category.decode(), message.decode()))

    def _log3(self, env, status, category, message):
        self.messages.append((status, category.decode(), message.decode()))

    def instantiate(self, logging_on: bool = True):
        if self.version == 2:
            callbacks = fmi2CallbackFunctions()
            callbacks.logger = fmi2CallbackLoggerTYPE(self._log2)
            callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
            callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
            addLoggerProxy(byref(callbacks))
            self._callbacks = callbacks
            if self.resources is not None:
                f = self.fmu
                f.callbacks = callbacks
                f.component = f.fmi2Instantiate(f.instanceName.encode(), 0 if self.kind == "ME" else 1,
                                                f.guid.encode(), self.resources.encode(), byref(callbacks), 0,
                                                1 if logging_on else 0)
                if not f.component:
                    raise RuntimeError("instantiation failed")
            else:
                self.fmu.instantiate(callbacks=callbacks, loggingOn=logging_on)
        else:
            self.fmu.instantiate(loggingOn=logging_on, logMessage=self._log3)

    def errors(self) -> list[str]:
        return [m for status, _, m in self.messages if status >= 3]

    def last_error(self) -> str:
        errors = self.errors()
        return errors[-1] if errors else ""

    # uniform helpers over FMI 2 and 3 ------------------------------------------------------

    def setup_and_init(self, tolerance=1e-10, start=0.0, stop=None):
        if self.version == 2:
            self.fmu.setupExperiment(tolerance=tolerance, startTime=start, stopTime=stop)
            self.fmu.enterInitializationMode()
        else:
            self.fmu.enterInitializationMode(tolerance=tolerance, startTime=start, stopTime=stop)

    def init(self, tolerance=1e-10, start=0.0, stop=None):
        self.setup_and_init(tolerance, start, stop)
        self.fmu.exitInitializationMode()

    def set_values(self, names: list[str], values: list[float]):
        vrs = [self.vr[n] for n in names]
        (self.fmu.setReal if self.version == 2 else self.fmu.setFloat64)(vrs, [float(v) for v in values])

    def get(self, *names: str) -> list[float]:
        vrs = [self.vr[n] for n in names]
        return (self.fmu.getReal if self.version == 2 else self.fmu.getFloat64)(vrs)

    def step(self, t: float, h: float):
        self.fmu.doStep(t, h)

    def free(self):
        self.fmu.freeInstance()


def expect_error(h: "Harness", call, *words: str) -> str:
    """The FMU refuses `call` with status error or worse, and its logged message has `words`."""
    import pytest

    with pytest.raises(FMICallException) as info:
        call()
    assert info.value.status >= 3
    message = h.last_error()
    for word in words:
        assert word in message, f"{word!r} not in {message!r}"
    return message
