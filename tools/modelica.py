"""The project's Modelica models as flat CasADi models, read once per process (for the
independent symbolic path of the certificate, the parameter tables of reports, and what
problem files may set), and read again when a source file changes. What pymoca and the
compiler's front end make of them is also kept on disk (paths.cache_dir), keyed by the hash of
the sources, the front end, pymoca and CasADi: a new process loads it instead of parsing.

A model says what it offers in its vendor annotation (`__FatigueOpt`): the continuous inputs
a problem may hold piecewise constant (`controls`), a pulse train (`pulseCount`, `pulseTimes`,
`pulseQuantities` as "problem name=Modelica array"), and the outputs an objective may weight
(`objectives`). Bounds, units and descriptions are the Modelica declarations' own.
`declaration(model)` turns that into the one mapping the solvers, the certificate, the reports
and the desktop form read; nothing else writes a model's variable names down.
"""
from __future__ import annotations

import contextlib
import hashlib
import pickle
import re
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from fatigue_opt import paths


@dataclass(frozen=True)
class Parameter:
    """A parameter that a problem file may set, with the bounds its declaration gives."""

    name: str
    integer: bool
    unit: str
    min: float | None
    max: float | None
    description: str = ""
    start: float | None = None


@dataclass(frozen=True)
class Variable:
    """A scalar variable of the model as declared: unit, description, bounds."""

    name: str
    role: str  # parameter, input, state, algebraic
    unit: str
    description: str
    min: float | None
    max: float | None
    start: float | None
    display_unit: str | None = None
    quantity: str | None = None


# The library's quantities counted in percent (Types.MotorUnits: percent is no Modelica unit,
# so their unit is "1", and their running integrals' "s"): the unit a reader is shown.
PERCENT_QUANTITIES = {"MotorUnits": "%", "MotorUnitTime": "%·s"}


@dataclass(frozen=True)
class Quantity:
    """A per-pulse quantity: its problem-file name (amplitudes, widths, intensities) and the
    Modelica array of nMax entries that holds it, with that array's unit, bounds and start."""

    name: str
    array: str
    unit: str
    min: float | None
    max: float | None
    description: str
    start: float  # the start value of the array's first entry: what a problem omitting it gets

    def element(self, index: int) -> str:
        """The variable of pulse `index` (from 0)."""
        return f"{self.array}[{index + 1}]"


@dataclass(frozen=True)
class PulseTrain:
    """A model's pulse train: the count parameter, the time array and the per-pulse quantities."""

    count: str  # Integer parameter: how many entries are in use
    times: str  # array of pulse times, s
    capacity: int  # nMax: entries the arrays hold (structural)
    capacity_name: str
    quantities: dict[str, Quantity]  # problem-file name -> quantity, in declaration order

    def time(self, index: int) -> str:
        return f"{self.times}[{index + 1}]"

    def arrays(self) -> set[str]:
        return {self.count, self.times, *(q.array for q in self.quantities.values())}


@dataclass(frozen=True)
class Declaration:
    """What a model declares: what a problem on it may set, control and weight."""

    model: str
    file: str  # the .mo file, for messages
    parameters: dict[str, Parameter]  # settable and not tunable (the tunable ones are controls)
    structural: dict[str, float]  # parameters fixed when the FMU is built, such as nMax
    variables: dict[str, Variable] = None  # every scalar variable by name
    states: tuple = ()
    outputs: tuple = ()
    controls: tuple = ()  # continuous inputs a problem may hold piecewise constant
    pulse: PulseTrain | None = None
    objectives: tuple = ()  # outputs an objective may weight

    @property
    def kind(self) -> str | None:
        """The problem kind the model offers: "pulses" (a pulse train), "effort" (a
        piecewise-constant input), or None (a model with no declared offer)."""
        if self.pulse is not None:
            return "pulses"
        return "effort" if self.controls else None

    def unit(self, name: str) -> str:
        """The declared unit of variable `name` (an array element falls back on its array)."""
        variable = self.variables.get(name) or self.variables.get(f"{name}[1]")
        return variable.unit if variable else ""

    def shown_unit(self, name: str) -> str:
        """The unit a reader is shown for variable `name`: % (%·s) for the library's motor-unit
        quantities declared in 1 (s), else the declared unit."""
        variable = self.variables.get(name) or self.variables.get(f"{name}[1]")
        if variable is None:
            return ""
        return PERCENT_QUANTITIES.get(variable.quantity, variable.unit)

    def description(self, name: str) -> str:
        variable = self.variables.get(name) or self.variables.get(f"{name}[1]")
        return variable.description if variable else ""


class DeclarationError(ValueError):
    """A model's __FatigueOpt annotation names what the model does not have."""


def flat_model(model: str):
    """fmu_build's flat model of the package model whose short name is `model`."""
    return _flat_model(model, _sources_stamp())


def explicit_model(model: str):
    """fmu_build's explicit form (make_explicit) of the flat model, cached like it."""
    return _explicit_model(model, _sources_stamp())


def declaration(model: str) -> Declaration:
    """What `model` offers, as the FMU compiler sees it (settable, tunable, structural, declared)."""
    return _declaration(model, _sources_stamp())


def offering_models() -> tuple[str, ...]:
    """Short names of the package's models that declare a problem kind, in package order."""
    return _offering_models(_sources_stamp())


def _sources_stamp() -> tuple:
    return _stamp(sorted(paths.MODELICA.rglob("*.mo")))


def _stamp(files) -> tuple:
    """(name, modification time, size) of each file: what the caches below are keyed by."""
    return tuple((str(p), (st := p.stat()).st_mtime_ns, st.st_size) for p in files)


@lru_cache(maxsize=2)
def _package(stamp: tuple):
    from fatigue_opt.build.frontend import load_package

    return load_package(paths.MODELICA)


@lru_cache(maxsize=16)
def _flat_model(model: str, stamp: tuple):
    """The flat model: pymoca's parse costs half a second, its pickle a few milliseconds."""
    import casadi as ca

    return _cached("flat", model, lambda: _parse(model, stamp), ca.global_pickle_context, ca.global_unpickle_context)


@lru_cache(maxsize=16)
def _explicit_model(model: str, stamp: tuple):
    import casadi as ca

    from fatigue_opt.build.explicit import make_explicit

    return _cached("explicit", model, lambda: make_explicit(_flat_model(model, stamp)), ca.global_pickle_context,
                   ca.global_unpickle_context)


def _cached(kind: str, model: str, make, pickling=contextlib.nullcontext, unpickling=contextlib.nullcontext):
    """make(), kept in the disk cache while neither the sources nor the front end change."""
    cached = paths.cache_dir() / f"{kind}-{model}-{source_key(model)}.pickle"
    if cached.is_file():
        try:
            with unpickling():
                return pickle.loads(cached.read_bytes())
        except Exception:  # a damaged or foreign cache entry: make it again
            pass
    value = make()
    with pickling():
        paths.replace_bytes(cached, pickle.dumps(value))
    return value


def _parse(model: str, stamp: tuple):
    from fatigue_opt.build.frontend import flatten_model

    package = _package(stamp)
    full = next((m for m in package.models if m.split(".")[-1] == model), None)
    if full is None:
        raise KeyError(f"the Modelica package has no model {model}")
    return flatten_model(package, full)


def source_key(model: str) -> str:
    """Hash of what the model's symbolic form depends on: the sources, the compiler's front
    end, pymoca and CasADi (the key of every cache entry made from the model)."""
    import fatigue_opt.build as build

    return _source_key(model, _sources_stamp() + _stamp(sorted(Path(build.__file__).parent.glob("*.py"))))


@lru_cache(maxsize=32)
def _source_key(model: str, stamp: tuple) -> str:
    """source_key, read and hashed once per state of the files (their names, times and sizes)."""
    from importlib.metadata import version

    digest = hashlib.sha256(f"{model} {version('pymoca')} {version('casadi')}".encode())
    for name, _, _ in stamp:
        path = Path(name)
        digest.update(path.name.encode() + path.read_bytes())
    return digest.hexdigest()[:20]


@lru_cache(maxsize=2)
def _offering_models(stamp: tuple) -> tuple[str, ...]:
    return _cached("offering", "package", lambda: _find_offering_models(stamp))


def _find_offering_models(stamp: tuple) -> tuple[str, ...]:
    from fatigue_opt.build.frontend import VENDOR_ANNOTATION, _lookup_class, annotation_value

    package = _package(stamp)
    names = []
    for full in package.models:
        cls = _lookup_class(package.tree, full)
        vendor = annotation_value(cls.annotation).get(VENDOR_ANNOTATION, {}) if cls is not None else {}
        if isinstance(vendor, dict) and (vendor.get("controls") or vendor.get("pulseTimes")):
            names.append(full.split(".")[-1])
    return tuple(names)


def _names(value) -> list[str]:
    """An annotation's set of strings: pymoca gives one string alone, several as a list."""
    if value is None:
        return []
    return [value] if isinstance(value, str) else [str(v) for v in value]


@lru_cache(maxsize=16)
def _declaration(model: str, stamp: tuple) -> Declaration:
    return _cached("declaration-2", model, lambda: _declare(model, stamp))  # 2: with the variables' quantity


def _declare(model: str, stamp: tuple) -> Declaration:
    flat = _flat_model(model, stamp)
    explicit = _explicit_model(model, stamp)
    parameters = {p.name: Parameter(p.name, p.integer, p.unit or "", p.min, p.max, p.description, p.start)
                  for p in explicit.parameters if not p.tunable}
    structural = {p.name: p.start for p in explicit.constants}
    variables = {v.name: Variable(v.name, v.role, v.unit or "", v.description, v.min, v.max, v.start, v.display_unit,
                                  v.quantity) for v in flat.variables}
    vendor = flat.vendor

    def fail(key: str, message: str):
        raise DeclarationError(f"{flat.file}: __FatigueOpt {key}: {message}")

    def scalar(key: str, name: str, roles: tuple) -> str:
        if name not in variables or variables[name].role not in roles:
            fail(key, f"{model} has no {' or '.join(roles)} {name!r}")
        return name

    def array(key: str, name: str) -> str:
        if f"{name}[1]" not in variables:
            fail(key, f"{model} has no array parameter {name!r}")
        return name

    controls = tuple(scalar("controls", c, ("input",)) for c in _names(vendor.get("controls")))
    outputs = tuple(v.name for v in flat.variables if v.output)
    objectives = tuple(scalar("objectives", o, ("state", "algebraic", "input")) for o in _names(vendor.get("objectives")))
    pulse = None
    if vendor.get("pulseTimes"):
        count = scalar("pulseCount", str(vendor.get("pulseCount", "")), ("parameter",))
        times = array("pulseTimes", str(vendor["pulseTimes"]))
        quantities = {}
        for entry in _names(vendor.get("pulseQuantities")):
            match = re.fullmatch(r"\s*(\w+)\s*=\s*(\w+)\s*", entry)
            if not match:
                fail("pulseQuantities", f"expected \"problem name=Modelica array\", got {entry!r}")
            name, array_name = match.groups()
            first = variables[array("pulseQuantities", array_name) + "[1]"]
            quantities[name] = Quantity(name, array_name, first.unit, first.min, first.max, first.description,
                                        first.start if first.start is not None else 0.0)
        capacity_name = next((p for p in structural if f"{times}[{int(structural[p])}]" in variables
                              and f"{times}[{int(structural[p]) + 1}]" not in variables), None)
        if capacity_name is None:
            fail("pulseTimes", f"the size of {times} is no structural parameter (nMax) of {model}")
        pulse = PulseTrain(count, times, int(structural[capacity_name]), capacity_name, quantities)
    states = tuple(v.name for v in explicit.states)
    return Declaration(model, flat.file, parameters, structural, variables, states, outputs, controls, pulse,
                       objectives)
