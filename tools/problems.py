"""Problem files (TOML): typed problems, validated at the boundary.

Two kinds of problem, one per model:
- EffortProblem on a model declaring a control: the control piecewise constant on N
  intervals (bounds: the Modelica min/max unless [control] gives them). On ThreeCompartment,
  brain effort B(t), maximize int (wA*MA^pA - wF*MF^pF - wB*B^2) dt; on the other models
  maximize sum w_k x_k(T) over their declared running integrals (negative w: a penalty);
  or simulate a constant control.
- PulseProblem on DingForceFatigue: a train of n pulses (times and/or amplitudes as
  controls), maximize a weighted sum of the states at the end of the train, F(T) by default.

Every mistake in a file gives one short ProblemError naming the file, the key and what was
expected. What a model offers (its parameters, their bounds, its capacity nMax) is read from
its Modelica source; the sizes a problem may have are the limits below.
"""
from __future__ import annotations

import math
import reprlib
import tomllib
from dataclasses import asdict, dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

EFFORT_MODEL = "ThreeCompartment"  # the default model of an EffortProblem
PULSE_MODEL = "DingForceFatigue"  # the default model of a PulseProblem
# Parameters the schema sets itself, from another key (the tunable pulse train is [pulses]).
SCHEMA_PARAMETERS = {EFFORT_MODEL: {"pA": "[objective] exponents", "pF": "[objective] exponents"}}
TIMES = "times"  # the pulse times in [pulses] optimize; the other names are the model's pulse quantities


def models() -> tuple[str, ...]:
    """The models a problem may name: those whose Modelica source declares what they offer."""
    from fatigue_opt.modelica import offering_models

    return offering_models()


def models_of_kind(kind: str) -> tuple[str, ...]:
    from fatigue_opt.modelica import declaration

    return tuple(m for m in models() if declaration(m).kind == kind)


def effort_weights(model: str = EFFORT_MODEL) -> tuple[str, ...]:
    """The weights of an effort objective. On ThreeCompartment (the thesis' schema): the declared
    objectives (integrated, with an exponent) and the square of each control ("B2"). On any other
    model: the declared objectives that are states, weighted at t = T (its running integrals)."""
    from fatigue_opt.modelica import declaration

    declared = declaration(model)
    if model not in SCHEMA_PARAMETERS:  # a Mayer objective: weights on the running integrals at T
        return tuple(o for o in declared.objectives if o in declared.states)
    return (*declared.objectives, *(f"{c}2" for c in declared.controls))


def pulse_controls(model: str = PULSE_MODEL) -> tuple[str, ...]:
    """What [pulses] optimize may list on `model`: the times and each declared pulse quantity."""
    from fatigue_opt.modelica import declaration

    return (TIMES, *declaration(model).pulse.quantities)


# Limits: far above what a study needs, low enough that a typo cannot fill the memory or run
# for days (each is said in the error that enforces it).
MAX_FILE_BYTES = 1_000_000  # a problem file is a few hundred bytes
MAX_LIST_LENGTH = 1_000  # items of any list (pulse lists are bounded by nMax anyway)
MAX_INTERVALS = 10_000  # effort intervals: the thesis uses 300
MAX_HORIZON = 86_400.0  # s, one day: the fatigue time constants are minutes
MAX_STARTS = 1_000
MAX_ITERATIONS = 1_000_000
MAX_SHOWN = 60  # characters of a value quoted in an error
MAX_MESSAGE = 400  # characters of an error message
GAP_TOLERANCE = 1e-12  # s: a gap this close to min_interval (or a train this close to T) is feasible


_SHORT = reprlib.Repr()
_SHORT.maxlevel, _SHORT.maxlist, _SHORT.maxdict = 2, 6, 4
_SHORT.maxstring = _SHORT.maxother = _SHORT.maxlong = MAX_SHOWN


def shown(value) -> str:
    """A value as an error quotes it: its repr, shortened (also the repr of nested lists)."""
    short = _SHORT.repr(value)
    return short if len(short) <= MAX_SHOWN else short[:MAX_SHOWN - 3] + "..."


class ProblemError(ValueError):
    """A problem file or problem definition that cannot be solved as written."""

    def __init__(self, source: str, key: str, message: str):
        self.source, self.key = source, key
        if len(message) > MAX_MESSAGE:
            message = message[:MAX_MESSAGE - 3] + "..."
        super().__init__(f"{source}: {key}: {message}" if key else f"{source}: {message}")


@dataclass(frozen=True)
class SolverOptions:
    """The [solver] table: integrator tolerance (relative), iteration limit, multi-start count
    and seed."""

    tolerance: float = 1e-10  # relative tolerance of the FMU's integrator
    max_iterations: int = 1000
    starts: int = 6  # multi-start count (pulse problems)
    seed: int = 0  # of the random starts: the same input gives the same output


@dataclass(frozen=True)
class EffortProblem:
    """A sustained-force problem on ThreeCompartment (the [control] and [objective] tables): brain
    effort B in 1/s, piecewise constant on `intervals` intervals over [0, t_final] s, maximizing
    int (wA*MA^pA - wF*MF^pF - wB*B^2) dt with `weights` {"MA", "MF", "B2"} and `exponents`.
    On another model (XiaFreyLaw, VeltinkRiener) the control is the model's declared one, in its
    unit, `weights` name its declared state objectives, J = sum w * x(T), and `exponents` is {}."""

    name: str
    title: str = ""
    t_final: float = 30.0  # s
    intervals: int = 300
    lower: float | None = 0.0  # 1/s; None: no bound (the thesis' setting)
    upper: float | None = None
    weights: dict = field(default_factory=lambda: {"MA": 1.0, "MF": 0.0, "B2": 1.0})
    exponents: dict = field(default_factory=lambda: {"MA": 1.0, "MF": 1.0})
    fixed: float | None = None  # 1/s: simulate this constant effort instead of optimizing
    initial: float = 0.0  # 1/s, the optimizer's starting guess
    parameters: dict = field(default_factory=dict)  # model parameter overrides
    published: str | None = None  # row of the thesis' tables to compare with
    solver: SolverOptions = field(default_factory=SolverOptions)
    source: str = "<problem>"
    model: str = EFFORT_MODEL

    @property
    def kind(self) -> str:
        """"effort"."""
        return "effort"

    @property
    def optimizes(self) -> bool:
        """False when a fixed effort is simulated."""
        return self.fixed is None

    def interval_edges(self) -> list[float]:
        """The N + 1 edges of the intervals of B, s."""
        return [self.t_final * k / self.intervals for k in range(self.intervals + 1)]


@dataclass(frozen=True)
class Tracking:
    """Force tracking (the [objective_pulses.tracking] table): J gets
    -weight * int_{t0}^{t1} (x(t) - target(t))^2 dt for the declared state `output`, with the
    target piecewise linear through (times, values) (a constant target: two equal values).
    Units: weight in 1/(unit of x)^2/s, times in s, values in the unit of x."""

    output: str = "F"
    weight: float = 1.0
    times: tuple = (0.0, 0.4)  # s: the window is [times[0], times[-1]]
    values: tuple = (0.0, 0.0)

    def target(self, t):
        """The target at t (s), linear between the breakpoints."""
        import numpy as np

        return np.interp(t, self.times, self.values)

    def segment(self, a: float, b: float) -> tuple[float, float, float]:
        """(weight, c0, c1) on [a, b] (inside one piece of the target): the running reward there is
        -weight * (x - c0 - c1*t)^2; weight 0 outside the window."""
        mid = 0.5 * (a + b)
        if not self.times[0] <= mid <= self.times[-1]:
            return 0.0, 0.0, 0.0
        k = max(0, min(len(self.times) - 2, sum(1 for t in self.times if t <= mid) - 1))
        (t0, t1), (v0, v1) = self.times[k:k + 2], self.values[k:k + 2]
        slope = (v1 - v0) / (t1 - t0)
        return self.weight, v0 - slope * t0, slope


@dataclass(frozen=True)
class PulseProblem:
    """A pulse-train problem on DingForceFatigue (the [pulses] and [objective_pulses] tables):
    `count` pulses in [0, t_final] s at least `min_interval` s apart, with times (s) and/or
    amplitudes (in [0, 1]) optimized, maximizing sum(w * state(T)) (F(T) in N by default)."""

    name: str
    title: str = ""
    t_final: float = 0.4  # s
    count: int = 8
    min_interval: float = 0.010  # s, also between the last pulse and the end of the train
    optimize: tuple = ("times",)
    times: tuple | None = None  # s: the starting (or fixed) train; None: evenly spread
    amplitudes: tuple | None = None  # starting (or fixed) amplitudes; None: all 1
    weights: dict = field(default_factory=lambda: {"F": 1.0})  # maximize sum(w * state(T))
    parameters: dict = field(default_factory=dict)
    published: str | None = None
    solver: SolverOptions = field(default_factory=SolverOptions)
    source: str = "<problem>"
    model: str = PULSE_MODEL
    # the model's other pulse quantities (widths, intensities, ...): name -> starting (or fixed)
    # values, one per pulse; an omitted one starts at its Modelica start value
    quantities: dict = field(default_factory=dict)
    bounds: dict = field(default_factory=dict)  # quantity -> (low, high); omitted: the Modelica min/max
    tracking: Tracking | None = None  # a least-squares tracking term of J (running, over a window)
    charge: float = 0.0  # weight of the total charge in J (-charge * sum_i prod_q q_i), 1/(charge unit)
    # a cost per pulse ([objective_pulses.pulse_count]): J -= pulse_cost * count, the count chosen
    # by solving each count in `counts` = (low, high) (count is the one chosen, or high)
    pulse_cost: float = 0.0
    counts: tuple | None = None

    @property
    def kind(self) -> str:
        """"pulses"."""
        return "pulses"

    @property
    def optimizes(self) -> bool:
        """False when the train is only simulated (optimize = [])."""
        return bool(self.optimize)

    def start_times(self) -> list[float]:
        """The starting (or fixed) pulse times, s: `times`, or evenly spread over [0, t_final)."""
        if self.times is not None:
            return list(self.times)
        return [self.t_final * i / self.count for i in range(self.count)]

    def start_amplitudes(self) -> list[float]:
        """The starting (or fixed) amplitudes in [0, 1]: `amplitudes`, or all 1."""
        return list(self.amplitudes) if self.amplitudes is not None else [1.0] * self.count

    def start_values(self, quantity) -> list[float]:
        """The starting (or fixed) values of a pulse quantity (a modelica.Quantity)."""
        if quantity.name == "amplitudes":
            given = self.amplitudes
        else:
            given = self.quantities.get(quantity.name)
        return list(given) if given is not None else [quantity.start] * self.count

    def charge_term(self, values: dict) -> tuple[float, dict]:
        """-charge * the total charge of a train (and -pulse_cost * count, count_cost), and its
        gradient per quantity. The charge of a
        pulse is the product of the quantities the model declares (amplitude x width on Ding2007,
        amplitude x intensity on Hmed2018, the amplitude on Ding 2003: what the model does not
        declare is fixed by the protocol); `values`: name -> one value per pulse."""
        import numpy as np

        names = self._quantity_names
        if not self.charge:
            return self.count_cost(), {name: np.zeros(self.count) for name in names}
        columns = np.array([np.asarray(values[name], float) for name in names])
        gradient = {name: -self.charge * np.prod(np.delete(columns, k, axis=0), axis=0) for k, name in enumerate(names)}
        return float(-self.charge * np.prod(columns, axis=0).sum()) + self.count_cost(), gradient

    @cached_property
    def _quantity_names(self) -> tuple[str, ...]:
        """The model's pulse quantities, read once: charge_term runs at every evaluation, and
        each read of the declaration stats the Modelica sources."""
        from fatigue_opt.modelica import declaration

        return tuple(declaration(self.model).pulse.quantities)

    def count_cost(self) -> float:
        """-pulse_cost * count: the price of the pulses themselves (0 without a pulse_count table),
        constant for a given count; charge_term's value includes it."""
        return -self.pulse_cost * self.count if self.pulse_cost else 0.0

    def charge_unit(self) -> str:
        """The unit of a pulse's charge: the product of its declared quantities' units."""
        from fatigue_opt.modelica import declaration

        units = [q.unit for q in declaration(self.model).pulse.quantities.values() if q.unit not in ("", "1")]
        return "*".join(units) or "1"

    def quantity_bounds(self, quantity) -> tuple[float, float]:
        """The bounds of a pulse quantity: the problem's, else the Modelica min/max."""
        if quantity.name in self.bounds:
            return tuple(self.bounds[quantity.name])
        return (quantity.min, quantity.max)


Problem = EffortProblem | PulseProblem


# ----------------------------------------------------------------------------------------
# reading


class _Reader:
    """Typed access to one table of a TOML document, recording the keys it used."""

    def __init__(self, source: str, data: dict, path: str):
        self.source, self.data, self.path = source, data, path
        self.used: set[str] = set()

    def key(self, name: str) -> str:
        name = name if len(name) <= MAX_SHOWN else shown(name)
        return f"[{self.path}] {name}" if self.path else name

    def fail(self, name: str, message: str):
        raise ProblemError(self.source, self.key(name), message)

    def get(self, name: str, kind: str, default: Any = None, required: bool = False):
        self.used.add(name)
        if name not in self.data:
            if required:
                self.fail(name, f"missing; expected {kind}")
            return default
        value = self.data[name]
        checks = {
            "number": lambda v: isinstance(v, (int, float)) and not isinstance(v, bool),
            "integer": lambda v: isinstance(v, int) and not isinstance(v, bool),
            "string": lambda v: isinstance(v, str),
            "list of strings": lambda v: isinstance(v, list) and all(isinstance(x, str) for x in v),
            "list of numbers": lambda v: isinstance(v, list) and all(
                isinstance(x, (int, float)) and not isinstance(x, bool) for x in v),
            "table": lambda v: isinstance(v, dict),
        }
        if isinstance(value, list) and len(value) > MAX_LIST_LENGTH:
            self.fail(name, f"expected at most {MAX_LIST_LENGTH} items, got {len(value)}")
        if not checks[kind](value):
            self.fail(name, f"expected {kind}, got {shown(value)}")
        if kind == "number":
            if not _finite(value):
                self.fail(name, f"expected a finite number, got {shown(value)}")
            value = float(value)
        if kind == "list of numbers":
            bad = next((k for k, x in enumerate(value) if not _finite(x)), None)
            if bad is not None:
                self.fail(name, f"expected finite numbers, got {shown(value[bad])} at index {bad}")
            value = [float(x) for x in value]
        return value

    def table(self, name: str) -> "_Reader":
        data = self.get(name, "table", default={})
        return _Reader(self.source, data, f"{self.path}.{name}" if self.path else name)

    def weights(self, name: str, allowed: tuple, default: dict) -> dict:
        table = self.table(name)
        for key in table.data:
            if key not in allowed:
                table.fail(key, f"unknown name; expected one of {', '.join(allowed)}")
            table.get(key, "number")
        return {**default, **{k: float(v) for k, v in table.data.items()}} if table.data else dict(default)

    def finish(self):
        unknown = sorted(set(self.data) - self.used)
        if unknown:
            allowed = ", ".join(sorted(self.used)) or "none"
            self.fail(unknown[0], f"unknown key (allowed here: {allowed})")


def _finite(x) -> bool:
    """A finite number that is no bool (huge TOML integers do not fit a float)."""
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        return False
    try:
        return math.isfinite(float(x))
    except OverflowError:
        return False


def load_problem(path: str | Path) -> Problem:
    """Read and validate a problem file (TOML); ProblemError names the file, the key and what
    was expected."""
    path = Path(path)
    try:
        if path.is_file() and path.stat().st_size > MAX_FILE_BYTES:
            raise ProblemError(str(path), "", f"expected a problem file of at most {MAX_FILE_BYTES} bytes, "
                                              f"got {path.stat().st_size}")
        if path.exists() and not path.is_file():
            raise ProblemError(str(path), "", "expected a problem file, got a directory or device")
        raw = path.read_bytes()
    except OSError as exc:
        raise ProblemError(str(path), "", f"cannot read the file: {exc.strerror}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ProblemError(str(path), "", f"expected UTF-8 text, got byte 0x{raw[exc.start]:02x} at offset "
                                          f"{exc.start}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ProblemError(str(path), "", f"invalid TOML: {exc}") from None
    except RecursionError:
        raise ProblemError(str(path), "", "expected a problem file, got arrays or tables nested too deeply "
                                          "to read") from None
    return problem_from_dict(data, str(path), default_name=path.stem)


def problem_from_dict(data: dict, source: str = "<problem>", default_name: str = "problem") -> Problem:
    """Validate a problem document (a parsed TOML file) into a problem; `source` names it in errors."""
    root = _Reader(source, data, "")
    meta = root.table("meta")
    name = meta.get("name", "string", default_name)
    title = meta.get("title", "string", "")
    published = meta.get("published", "string", None)
    meta.finish()
    model = root.table("model")
    model_name = model.get("name", "string", required=True)
    if model_name not in models():
        model.fail("name", f"expected one of {', '.join(models())}, got {shown(model_name)}")
    params = _parameters(model.table("parameters"), model_name)
    model.finish()
    horizon = root.table("horizon")
    solver_table = root.table("solver")
    solver = SolverOptions(
        tolerance=solver_table.get("tolerance", "number", SolverOptions.tolerance),
        max_iterations=solver_table.get("max_iterations", "integer", SolverOptions.max_iterations),
        starts=solver_table.get("starts", "integer", SolverOptions.starts),
        seed=solver_table.get("seed", "integer", SolverOptions.seed))
    solver_table.finish()
    if not 0.0 < solver.tolerance < 1e-2:
        solver_table.fail("tolerance", f"expected a number in (0, 0.01), got {shown(solver.tolerance)}")
    for key, most in (("max_iterations", MAX_ITERATIONS), ("starts", MAX_STARTS)):
        if not 1 <= getattr(solver, key) <= most:
            solver_table.fail(key, f"expected an integer from 1 to {most}, got {shown(getattr(solver, key))}")
    if solver.seed < 0:
        solver_table.fail("seed", f"expected a non-negative integer, got {shown(solver.seed)}")
    common = dict(name=name, title=title, published=published, parameters=params, solver=solver, source=source,
                  model=model_name)
    from fatigue_opt.kinds import kind_of

    problem = kind_of(model_name).parse(root, horizon, common)
    horizon.finish()
    root.finish()
    return problem


def _parameters(table: _Reader, model: str) -> dict:
    """Overrides of the model's parameters: names and bounds as its Modelica source declares them."""
    from fatigue_opt.modelica import declaration

    declared = declaration(model)
    schema = SCHEMA_PARAMETERS.get(model, {})
    allowed = [name for name in declared.parameters if name not in schema]
    where = Path(declared.file).name
    values = {}
    for name in list(table.data):
        if name in schema:
            table.fail(name, f"is set by {schema[name]}, not here")
        if name not in allowed:
            table.fail(name, f"expected a parameter of {model} ({', '.join(allowed)}), got {shown(name)}")
        parameter = declared.parameters[name]
        value = table.get(name, "integer" if parameter.integer else "number")
        if parameter.min is not None and value < parameter.min:
            table.fail(name, f"expected a value >= {parameter.min:g} (the min declared in {where}), got {shown(value)}")
        if parameter.max is not None and value > parameter.max:
            table.fail(name, f"expected a value <= {parameter.max:g} (the max declared in {where}), got {shown(value)}")
        values[name] = value
    table.finish()
    return values


def _horizon(horizon: _Reader, default: float) -> float:
    t_final = horizon.get("t_final", "number", default)
    if not 0 < t_final <= MAX_HORIZON:
        horizon.fail("t_final", f"expected a positive horizon of at most {MAX_HORIZON:g} s, got {shown(t_final)}")
    return t_final


def effort_tables(root: _Reader, horizon: _Reader, common: dict) -> EffortProblem:
    """The tables of an effort problem: [control] and [objective]."""
    from fatigue_opt.modelica import declaration

    t_final = _horizon(horizon, 30.0)
    control = root.table("control")
    declared = declaration(common["model"])
    variable = declared.variables[declared.controls[0]]
    intervals = control.get("intervals", "integer", 300)
    lower = control.get("lower", "number", variable.min)  # omitted: the Modelica min (none: no bound)
    upper = control.get("upper", "number", variable.max)
    fixed = control.get("fixed", "number", None)
    initial = control.get("initial", "number", 0.0)
    control.finish()
    objective = root.table("objective")
    model = common["model"]
    names = effort_weights(model)
    weights = objective.weights("weights", names, {k: 0.0 for k in names})
    integrated = declared.objectives if model in SCHEMA_PARAMETERS else ()  # exponents: the thesis' schema only
    exponents = objective.weights("exponents", integrated, {k: 1.0 for k in integrated})
    objective.finish()
    for table in ("pulses", "objective_pulses"):
        if table in root.data:
            root.fail(table, f"is for {', '.join(models_of_kind('pulses'))}; this problem is on {model}")
    if intervals < 1:
        control.fail("intervals", f"expected a positive number of intervals, got {shown(intervals)}")
    if intervals > MAX_INTERVALS:
        control.fail("intervals", f"expected at most {MAX_INTERVALS} intervals, got {shown(intervals)}")
    where = Path(declared.file).name
    if variable.min is not None and lower is not None and lower < variable.min:
        control.fail("lower", f"expected a value >= {variable.min:g} (the min of {variable.name} in {where}), "
                              f"got {shown(lower)}")
    if variable.max is not None and upper is not None and upper > variable.max:
        control.fail("upper", f"expected a value <= {variable.max:g} (the max of {variable.name} in {where}), "
                              f"got {shown(upper)}")
    if lower is not None and upper is not None and upper < lower:
        control.fail("upper", f"expected upper >= lower ({shown(lower)}), got {shown(upper)}")
    if fixed is not None and ((lower is not None and fixed < lower) or (upper is not None and fixed > upper)):
        control.fail("fixed", f"expected a value within the bounds [{lower}, {upper}], got {shown(fixed)}")
    for key, value in exponents.items():
        if value <= 0:
            objective.table("exponents").fail(key, f"expected a positive exponent, got {shown(value)}")
    problem = EffortProblem(t_final=t_final, intervals=intervals, lower=lower, upper=upper, weights=weights,
                            exponents=exponents, fixed=fixed, initial=initial, **common)
    if not any(weights.values()) and fixed is None:
        objective.fail("weights", "all weights are zero: there is nothing to optimize")
    return problem


def pulse_tables(root: _Reader, horizon: _Reader, common: dict) -> PulseProblem:
    """The tables of a pulse problem: [pulses] (with [pulses.bounds]) and [objective_pulses]."""
    from fatigue_opt.modelica import declaration

    model = common["model"]
    declared = declaration(model)
    train = declared.pulse
    t_final = _horizon(horizon, 0.4)
    pulses = root.table("pulses")
    count_given = "count" in pulses.data
    count = pulses.get("count", "integer", 8)
    min_interval = pulses.get("min_interval", "number", 0.010)
    optimize = pulses.get("optimize", "list of strings", [TIMES])
    times = pulses.get("times", "list of numbers", None)
    given = {name: pulses.get(name, "list of numbers", None) for name in train.quantities}
    bounds_table = pulses.table("bounds")
    bounds = {}
    for name in list(bounds_table.data):
        if name not in train.quantities:
            bounds_table.fail(name, f"expected a pulse quantity of {model} ({', '.join(train.quantities)}), "
                                    f"got {shown(name)}")
        bounds[name] = bounds_table.get(name, "list of numbers")
    bounds_table.finish()
    pulses.finish()
    objective = root.table("objective_pulses")
    maximize = objective.get("maximize", "string", "F_final")
    weights = objective.weights("weights", declared.objectives, {})
    tracking = _tracking(objective.table("tracking"), declared, t_final) if "tracking" in objective.data else None
    charge = 0.0
    if "charge" in objective.data:  # [objective_pulses.charge] weight: J -= weight * total charge
        charge_table = objective.table("charge")
        charge = charge_table.get("weight", "number", required=True)
        charge_table.finish()
        if not charge > 0:
            charge_table.fail("weight", f"expected a positive weight, got {shown(charge)}")
    pulse_cost, counts = 0.0, None
    if "pulse_count" in objective.data:  # [objective_pulses.pulse_count]: J -= cost * n, n in counts
        count_table = objective.table("pulse_count")
        pulse_cost = count_table.get("cost", "number", required=True)
        counts = count_table.get("counts", "list of numbers", required=True)
        count_table.finish()
        if not pulse_cost > 0:
            count_table.fail("cost", f"expected a positive cost per pulse, got {shown(pulse_cost)}")
        if len(counts) != 2 or not all(c == int(c) for c in counts) or not 1 <= counts[0] <= counts[1]:
            count_table.fail("counts", f"expected [low, high], integers with 1 <= low <= high, got {shown(counts)}")
        counts = (int(counts[0]), int(counts[1]))
        if not count_given:
            count = counts[1]
        elif not counts[0] <= count <= counts[1]:
            pulses.fail("count", f"expected a count in counts = [{counts[0]}, {counts[1]}] (the one solved), "
                                 f"got {shown(count)}")
        for name in ("times", *train.quantities):
            if (times if name == "times" else given[name]) is not None:
                pulses.fail(name, "not with [objective_pulses.pulse_count]: each count starts from its even "
                                  "train and the Modelica start values")
    objective.finish()
    for table in ("control", "objective"):
        if table in root.data:
            root.fail(table, f"is for {', '.join(models_of_kind('effort'))}; this problem is on {model}")
    if maximize not in ("F_final", "weighted"):
        objective.fail("maximize", f"expected \"F_final\" or \"weighted\", got {shown(maximize)}")
    if maximize == "F_final":
        if weights:
            objective.fail("weights", "only with maximize = \"weighted\"")
        weights = {"F": 1.0}
    elif not weights and tracking is None and not charge:  # (a pulse cost alone has its optimum at the fewest)
        objective.fail("weights", f"missing; maximize = \"weighted\" needs weights on {', '.join(declared.objectives)} "
                                  "or a [objective_pulses.tracking] or [objective_pulses.charge] table")
    if count < 1:
        pulses.fail("count", f"expected at least one pulse, got {shown(count)}")
    if not min_interval > 0:
        pulses.fail("min_interval", f"expected a positive minimum interpulse in s, got {shown(min_interval)}")
    allowed = pulse_controls(model)
    listed = " and/or ".join(f"\"{a}\"" for a in allowed)
    for item in optimize:
        if item not in allowed:
            pulses.fail("optimize", f"expected a list of {listed}, got {shown(item)}")
    if len(set(optimize)) < len(optimize):
        pulses.fail("optimize", f"expected each of {listed} at most once, got {shown(optimize)}")
    largest = counts[1] if counts else count
    if largest * min_interval > t_final + GAP_TOLERANCE:
        if counts:
            count_table.fail("counts", f"infeasible: {largest} pulses at least {min_interval} s apart (also before "
                                       f"the end) need {largest * min_interval:.6g} s > t_final = {t_final} s")
        pulses.fail("count", f"infeasible: {count} pulses at least {min_interval} s apart (also before the end) "
                             f"need {count * min_interval:.6g} s > t_final = {t_final} s")
    if largest > train.capacity:
        if counts:
            count_table.fail("counts", f"expected at most {train.capacity_name} = {train.capacity} pulses, got "
                                       f"{shown(largest)}")
        pulses.fail("count", f"expected at most {train.capacity_name} = {train.capacity} pulses (the capacity "
                             f"declared in {Path(declared.file).name}), got {shown(count)}")
    if times is not None:
        if len(times) != count:
            pulses.fail("times", f"expected {count} times (count), got {len(times)}")
        if times[0] != 0.0:
            pulses.fail("times", f"the first pulse is at t = 0, got {shown(times[0])}")
        gaps = [b - a for a, b in zip(times, times[1:] + [t_final])]
        if min(gaps) < min_interval - GAP_TOLERANCE:
            k = gaps.index(min(gaps))
            pulses.fail("times", f"pulses {k + 1} and {k + 2 if k + 1 < count else 'the end'} are {min(gaps):.6g} s "
                                 f"apart, less than min_interval = {min_interval} s")
    where = Path(declared.file).name
    for name, quantity in train.quantities.items():
        low, high = quantity.min, quantity.max
        if name in bounds:
            pair = bounds[name]
            if len(pair) != 2 or not pair[0] <= pair[1]:
                bounds_table.fail(name, f"expected [low, high] with low <= high, got {shown(pair)}")
            if (low is not None and pair[0] < low) or (high is not None and pair[1] > high):
                bounds_table.fail(name, f"expected bounds within [{_shown_bound(low)}, {_shown_bound(high)}] (the "
                                        f"min/max declared in {where}), got {shown(pair)}")
            low, high = pair
        elif name in optimize and (low is None or high is None):
            pulses.fail("optimize", f"{name} has no declared min/max in {where}: give [pulses.bounds] {name}")
        values = given[name]
        if values is not None:
            if len(values) != count:
                pulses.fail(name, f"expected {count} {name} (count), got {len(values)}")
            if (low is not None and min(values) < low) or (high is not None and max(values) > high):
                pulses.fail(name, f"expected {name} in [{_shown_bound(low)}, {_shown_bound(high)}], got {shown(values)}")
    amplitudes = given.pop("amplitudes", None)
    others = {name: tuple(v) for name, v in given.items() if v is not None}
    return PulseProblem(t_final=t_final, count=count, min_interval=min_interval, optimize=tuple(optimize),
                        times=tuple(times) if times is not None else None,
                        amplitudes=tuple(amplitudes) if amplitudes is not None else None,
                        weights=weights, quantities=others, tracking=tracking, charge=charge,
                        pulse_cost=pulse_cost, counts=counts,
                        bounds={k: tuple(v) for k, v in bounds.items()}, **common)


def _tracking(table: _Reader, declared, t_final: float) -> Tracking:
    """[objective_pulses.tracking]: output, weight, and either target with window = [t0, t1], or
    target_times with target_values (a piecewise-linear curve; its range is the window)."""
    states = [o for o in declared.objectives if o in declared.states]
    output = table.get("output", "string", "F")
    weight = table.get("weight", "number", required=True)
    target = table.get("target", "number", None)
    window = table.get("window", "list of numbers", None)
    times = table.get("target_times", "list of numbers", None)
    values = table.get("target_values", "list of numbers", None)
    table.finish()
    if output not in states:
        table.fail("output", f"expected a declared state objective ({', '.join(states)}), got {shown(output)}")
    if not weight > 0:
        table.fail("weight", f"expected a positive weight (per {declared.variables[output].unit or '1'}^2 s), "
                             f"got {shown(weight)}")
    if (target is None) == (times is None):
        table.fail("target", "expected either target (with window) or target_times and target_values")
    if target is not None:
        if values is not None:
            table.fail("target_values", "only with target_times, not with target")
        if window is None or len(window) != 2:
            table.fail("window", f"expected [t0, t1] in s with target, got {shown(window)}")
        times, values = list(window), [target, target]
    else:
        if window is not None:
            table.fail("window", "only with target; a target curve's window is the range of target_times")
        if values is None or len(values) != len(times):
            table.fail("target_values", f"expected {len(times)} values (one per target_times), got {shown(values)}")
    if len(times) < 2 or any(b <= a for a, b in zip(times, times[1:])):
        table.fail("target_times" if target is None else "window",
                   f"expected at least two increasing times in s, got {shown(times)}")
    if times[0] < 0 or times[-1] > t_final:
        table.fail("target_times" if target is None else "window",
                   f"expected times within [0, t_final = {t_final:g}] s, got {shown(times)}")
    return Tracking(output=output, weight=weight, times=tuple(times), values=tuple(values))


def _shown_bound(value) -> str:
    return "unbounded" if value is None else f"{value:g}"


# ----------------------------------------------------------------------------------------
# writing


def problem_to_dict(problem: Problem) -> dict:
    """The problem as the TOML document that load_problem reads back to an equal problem."""
    doc: dict[str, Any] = {"meta": {"name": problem.name}}
    if problem.title:
        doc["meta"]["title"] = problem.title
    if problem.published:
        doc["meta"]["published"] = problem.published
    doc["model"] = {"name": problem.model}
    if problem.parameters:
        doc["model"]["parameters"] = dict(problem.parameters)
    doc["horizon"] = {"t_final": problem.t_final}
    from fatigue_opt.kinds import kind_named

    doc.update(kind_named(problem.kind).to_dict(problem))
    defaults = SolverOptions()
    solver = {k: v for k, v in asdict(problem.solver).items() if getattr(defaults, k) != v}
    if solver:
        doc["solver"] = solver
    return doc


def dumps_toml(doc: dict) -> str:
    """TOML for the documents of problem_to_dict (tables of scalars, lists and inline tables)."""
    lines: list[str] = []

    def value(v) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, (int, float)):
            return repr(v)
        if isinstance(v, str):
            return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
        if isinstance(v, (list, tuple)):
            return "[" + ", ".join(value(x) for x in v) + "]"
        if isinstance(v, dict):
            return "{ " + ", ".join(f"{k} = {value(x)}" for k, x in v.items()) + " }"
        raise TypeError(v)

    def table(name: str, content: dict):
        scalars = {k: v for k, v in content.items() if not (isinstance(v, dict) and k == "parameters")}
        lines.append(f"[{name}]")
        lines.extend(f"{k} = {value(v)}" for k, v in scalars.items())
        lines.append("")
        if "parameters" in content and isinstance(content["parameters"], dict):
            table(f"{name}.parameters", content["parameters"])

    for name, content in doc.items():
        table(name, content)
    return "\n".join(lines)


def save_problem(problem: Problem, path: str | Path):
    """Write `problem` as a TOML file that load_problem reads back to an equal problem."""
    path = Path(path)
    partial = path.with_suffix(path.suffix + ".partial")
    partial.write_text(dumps_toml(problem_to_dict(problem)), encoding="utf-8")
    partial.replace(path)

