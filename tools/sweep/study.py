"""Study files (TOML): a base problem file and what varies, read strictly into a list of points.

```toml
[study]
name = "j1_effort_weight"        # optional, default the file's stem
problem = "../../problems/j1.toml"  # the base problem, relative to this file
sample = "grid"                  # grid | random | lhs | population
points = 50                      # random, lhs, population: how many points
seed = 0                         # random, lhs, population: the same seed, the same points
warm_start = true                # start each effort solve from a neighbouring optimum
pareto = ["a:max", "c:min"]      # the criteria of the front: table columns, each :max or :min

[vary."objective.weights.B2"]    # a key of the problem file, dotted
low = 0.25                       # grid: count values from low to high (or values = [...]);
high = 4.0                       # random/lhs: uniform in [low, high]
count = 50
scale = "log"                    # linear (default) or log

[vary."model.parameters.F"]      # population: drawn from a stated distribution
distribution = "loguniform"      # uniform, loguniform {low, high}; normal {mean, sd}; lognormal {median, sigma}
low = 0.00058
high = 0.00589
```

A grid is the Cartesian product of its axes. Every point is a complete problem, built through
fatigue_opt.problems (so its values are validated as a problem file's are); model parameter
names and the bounds of ranges are checked against the model's Modelica declaration. Every
mistake is one ProblemError naming the file, the key and what was expected.
"""
from __future__ import annotations

import hashlib
import itertools
import json
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy import stats
from scipy.stats import qmc

from fatigue_opt.problems import (MAX_FILE_BYTES, MAX_HORIZON, MAX_INTERVALS, SCHEMA_PARAMETERS, Problem, ProblemError,
                                  _Reader, effort_weights, load_problem, problem_from_dict, problem_to_dict, shown)

SAMPLES = ("grid", "random", "lhs", "population")
DISTRIBUTIONS = {"uniform": ("low", "high"), "loguniform": ("low", "high"), "normal": ("mean", "sd"),
                 "lognormal": ("median", "sigma")}
MAX_POINTS = 100_000  # a study of more points is a typo (a day of one machine at ~1 point/s)
# Keys of a problem file a study may vary, per model, and whether their values are integers.
FIXED_KEYS = {"effort": {"horizon.t_final": False, "control.intervals": True, "control.upper": False,
                             "control.initial": False},
              "pulses": {"horizon.t_final": False, "pulses.count": True, "pulses.min_interval": False}}


@dataclass(frozen=True)
class Axis:
    """One varied key: its values on a grid, or how a sample draws them."""

    key: str  # dotted key of the problem file, e.g. "model.parameters.F"
    integer: bool
    values: tuple | None = None  # grid
    low: float | None = None
    high: float | None = None
    scale: str = "linear"
    distribution: str | None = None  # population
    arguments: tuple = ()


@dataclass(frozen=True)
class Point:
    index: int
    values: dict  # varied key -> value
    problem: Problem

    @property
    def hash(self) -> str:
        return problem_hash(self.problem)


@dataclass(frozen=True)
class Study:
    name: str
    source: str  # the study file
    text: str  # its content, kept with the results
    base: Problem
    sample: str
    axes: tuple
    points: tuple
    seed: int
    warm_start: bool
    pareto: tuple  # (column, "max" | "min")

    @property
    def keys(self) -> list[str]:
        return [axis.key for axis in self.axes]


def problem_hash(problem: Problem) -> str:
    """SHA-256 of what the problem asks (its document without [meta]): a point's identity."""
    doc = {k: v for k, v in problem_to_dict(problem).items() if k != "meta"}
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()


def load_study(path: str | Path) -> Study:
    path = Path(path)
    source = str(path)
    try:
        if path.is_file() and path.stat().st_size > MAX_FILE_BYTES:
            raise ProblemError(source, "", f"expected a study file of at most {MAX_FILE_BYTES} bytes")
        text = path.read_bytes().decode("utf-8")
    except OSError as exc:
        raise ProblemError(source, "", f"cannot read the file: {exc.strerror}") from None
    except UnicodeDecodeError as exc:
        raise ProblemError(source, "", f"expected UTF-8 text, got byte 0x{exc.object[exc.start]:02x} at offset "
                                       f"{exc.start}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ProblemError(source, "", f"invalid TOML: {exc}") from None
    return study_from_dict(data, source, text, path.parent, path.stem)


def study_from_dict(data: dict, source: str, text: str = "", folder: Path = Path("."),
                    default_name: str = "study") -> Study:
    root = _Reader(source, data, "")
    head = root.table("study")
    name = head.get("name", "string", default_name)
    problem_file = head.get("problem", "string", required=True)
    sample = head.get("sample", "string", "grid")
    if sample not in SAMPLES:
        head.fail("sample", f"expected one of {', '.join(SAMPLES)}, got {shown(sample)}")
    count = head.get("points", "integer", None, required=sample != "grid")
    if sample == "grid" and count is not None:
        head.fail("points", "a grid has the points of its axes (count or values); points is for the samples")
    if count is not None and not 1 <= count <= MAX_POINTS:
        head.fail("points", f"expected an integer from 1 to {MAX_POINTS}, got {shown(count)}")
    seed = head.get("seed", "integer", 0)
    if seed < 0:
        head.fail("seed", f"expected a non-negative integer, got {shown(seed)}")
    warm_start = _flag(head)
    criteria = head.get("pareto", "list of strings", None)
    head.finish()
    path = (folder / problem_file) if not Path(problem_file).is_absolute() else Path(problem_file)
    if not path.is_file():
        head.fail("problem", f"expected a problem file, {path} is none")
    base = load_problem(path)
    vary = root.table("vary")
    if not vary.data:
        root.fail("vary", "missing; expected at least one [vary.\"KEY\"] table")
    axes = tuple(_axis(vary, key, base, sample) for key in list(vary.data))
    vary.finish()
    root.finish()
    values = _values(axes, sample, count, seed, head)
    if len(values) > MAX_POINTS:
        head.fail("sample", f"the grid has {len(values)} points, expected at most {MAX_POINTS}")
    points = tuple(_point(k, v, base, name, source) for k, v in enumerate(values))
    pareto = _criteria(criteria, base, head)
    return Study(name=name, source=source, text=text, base=base, sample=sample, axes=axes, points=points,
                 seed=seed, warm_start=warm_start, pareto=pareto)


def _flag(head: _Reader) -> bool:
    head.used.add("warm_start")
    value = head.data.get("warm_start", True)
    if not isinstance(value, bool):
        head.fail("warm_start", f"expected true or false, got {shown(value)}")
    return value


def _allowed_keys(base: Problem) -> dict[str, tuple[bool, float | None, float | None]]:
    """The problem keys a study may vary on `base`'s model: integer?, declared min, max."""
    from fatigue_opt.modelica import declaration

    keys = {key: (integer, None, None) for key, integer in FIXED_KEYS[base.kind].items()}
    keys["horizon.t_final"] = (False, 0.0, MAX_HORIZON)
    objectives = declaration(base.model).objectives
    if base.kind == "effort":
        keys["control.intervals"] = (True, 1, MAX_INTERVALS)
        keys.update({f"objective.weights.{w}": (False, None, None) for w in effort_weights(base.model)})
        keys.update({f"objective.exponents.{e}": (False, 0.0, None) for e in objectives})
    else:
        keys.update({f"objective_pulses.weights.{s}": (False, None, None) for s in objectives})
    schema = SCHEMA_PARAMETERS.get(base.model, {})
    for parameter in declaration(base.model).parameters.values():
        if parameter.name not in schema:
            keys[f"model.parameters.{parameter.name}"] = (parameter.integer, parameter.min, parameter.max)
    return keys


def _axis(vary: _Reader, key: str, base: Problem, sample: str) -> Axis:
    allowed = _allowed_keys(base)
    if key not in allowed:
        vary.fail(key, f"expected a key of a {base.model} problem a study can vary "
                       f"({', '.join(sorted(allowed))}), got {shown(key)}")
    integer, least, most = allowed[key]
    table = vary.table(key)

    def bounded(name: str, value: float):
        if least is not None and value < least:
            table.fail(name, f"expected a value >= {least:g} (the lower bound of {key}), got {shown(value)}")
        if most is not None and value > most:
            table.fail(name, f"expected a value <= {most:g} (the upper bound of {key}), got {shown(value)}")
        if integer and value != int(value):
            table.fail(name, f"{key} takes integers, got {shown(value)}")

    if sample == "population":
        distribution = table.get("distribution", "string", required=True)
        if distribution not in DISTRIBUTIONS:
            table.fail("distribution", f"expected one of {', '.join(DISTRIBUTIONS)}, got {shown(distribution)}")
        arguments = tuple(table.get(a, "number", required=True) for a in DISTRIBUTIONS[distribution])
        table.finish()
        if distribution in ("uniform", "loguniform"):
            for a, v in zip(DISTRIBUTIONS[distribution], arguments):
                bounded(a, v)
            if not arguments[0] < arguments[1]:
                table.fail("high", f"expected high > low = {arguments[0]:g}, got {shown(arguments[1])}")
            if distribution == "loguniform" and arguments[0] <= 0:
                table.fail("low", f"a loguniform distribution needs low > 0, got {shown(arguments[0])}")
        elif distribution == "normal":
            bounded("mean", arguments[0])
            if arguments[1] <= 0:
                table.fail("sd", f"expected a positive standard deviation, got {shown(arguments[1])}")
        else:
            bounded("median", arguments[0])
            if arguments[0] <= 0 or arguments[1] <= 0:
                table.fail("median" if arguments[0] <= 0 else "sigma",
                           f"a lognormal distribution needs median > 0 and sigma > 0, got {shown(arguments)}")
        return Axis(key, integer, distribution=distribution, arguments=arguments, low=least, high=most)
    scale = table.get("scale", "string", "linear")
    if scale not in ("linear", "log"):
        table.fail("scale", f"expected \"linear\" or \"log\", got {shown(scale)}")
    if sample == "grid" and "values" in table.data:
        values = table.get("values", "list of numbers")
        table.finish()
        if not values:
            table.fail("values", "expected at least one value")
        for v in values:
            bounded("values", v)
        return Axis(key, integer, values=tuple(int(v) if integer else v for v in values), scale=scale)
    low = table.get("low", "number", required=True)
    high = table.get("high", "number", required=True)
    count = table.get("count", "integer", None, required=sample == "grid")
    table.finish()
    if sample != "grid" and count is not None:
        table.fail("count", "a sample draws [study] points values; count is for a grid")
    bounded("low", low)
    bounded("high", high)
    if not low < high:
        table.fail("high", f"expected high > low = {low:g}, got {shown(high)}")
    if scale == "log" and low <= 0:
        table.fail("low", f"a log scale needs low > 0, got {shown(low)}")
    if sample == "grid":
        if not 1 <= count <= MAX_POINTS:
            table.fail("count", f"expected an integer from 1 to {MAX_POINTS}, got {shown(count)}")
        grid = np.geomspace(low, high, count) if scale == "log" else np.linspace(low, high, count)
        values = [int(round(v)) for v in grid] if integer else [float(v) for v in grid]
        if integer and len(set(values)) < len(values):
            table.fail("count", f"{count} integers from {low:g} to {high:g} repeat; give values = [...]")
        return Axis(key, integer, values=tuple(values), low=low, high=high, scale=scale)
    return Axis(key, integer, low=low, high=high, scale=scale)


def _values(axes: tuple, sample: str, count: int | None, seed: int, head: _Reader) -> list[dict]:
    """The varied values of every point, in a fixed order."""
    if sample == "grid":
        return [dict(zip((a.key for a in axes), combo)) for combo in itertools.product(*(a.values for a in axes))]
    if sample == "population":
        rng = np.random.default_rng(seed)
        columns = [_draw(axis, count, rng, head) for axis in axes]
    else:
        unit = (qmc.LatinHypercube(d=len(axes), seed=seed).random(count) if sample == "lhs"
                else np.random.default_rng(seed).random((count, len(axes))))
        columns = []
        for k, axis in enumerate(axes):
            u = unit[:, k]
            if axis.scale == "log":
                column = np.exp(np.log(axis.low) + u * (np.log(axis.high) - np.log(axis.low)))
            else:
                column = axis.low + u * (axis.high - axis.low)
            columns.append(column)
    rows = []
    for k in range(count):
        rows.append({axis.key: (int(round(column[k])) if axis.integer else float(column[k]))
                     for axis, column in zip(axes, columns)})
    return rows


def _draw(axis: Axis, count: int, rng, head: _Reader) -> np.ndarray:
    """`count` values of a population axis; a normal one truncated to the declared bounds."""
    a, b = axis.arguments
    if axis.distribution == "uniform":
        return rng.uniform(a, b, count)
    if axis.distribution == "loguniform":
        return stats.loguniform(a, b).rvs(count, random_state=rng)
    if axis.distribution == "lognormal":
        values = stats.lognorm(s=b, scale=a).rvs(count, random_state=rng)
    else:
        low = -np.inf if axis.low is None else (axis.low - a) / b
        high = np.inf if axis.high is None else (axis.high - a) / b
        return stats.truncnorm(low, high, loc=a, scale=b).rvs(count, random_state=rng)
    if axis.high is not None and values.max() > axis.high:
        head.fail("points", f"{axis.key}: the lognormal draws {values.max():g} above its bound {axis.high:g}")
    return values


def set_key(doc: dict, key: str, value) -> dict:
    """The problem document with the dotted `key` set (tables made as needed)."""
    *tables, last = key.split(".")
    target = doc
    for name in tables:
        target = target.setdefault(name, {})
    target[last] = value
    return doc


def get_key(doc: dict, key: str):
    """The value of the dotted `key` in a problem document (KeyError if it has none)."""
    for name in key.split("."):
        doc = doc[name]
    return doc


def _point(index: int, values: dict, base: Problem, study: str, source: str) -> Point:
    doc = problem_to_dict(base)
    for key, value in values.items():
        set_key(doc, key, value)
    doc["meta"] = {"name": f"{study}_{index:04d}", "title": f"{study}, point {index}: "
                   + ", ".join(f"{k} = {v:g}" for k, v in values.items())}
    try:
        problem = problem_from_dict(doc, f"{source} point {index}")
    except ProblemError as exc:
        shown_values = ", ".join(f"{k} = {v:g}" for k, v in values.items())
        raise ProblemError(source, "[vary]", f"point {index} ({shown_values}) is not a valid problem: "
                                             f"{exc.key}: {str(exc).rsplit(': ', 1)[-1]}") from None
    return Point(index, values, problem)


def _criteria(criteria: list | None, base: Problem, head: _Reader) -> tuple:
    if criteria is None:
        criteria = ["a:max", "b:min", "c:min"] if base.kind == "effort" else ["final_F:max", "final_A:max"]
    parsed = []
    for item in criteria:
        column, _, sense = item.partition(":")
        if sense not in ("max", "min") or not column:
            head.fail("pareto", f"expected items COLUMN:max or COLUMN:min (e.g. \"a:max\"), got {shown(item)}")
        parsed.append((column, sense))
    if len(parsed) < 2:
        head.fail("pareto", f"expected at least two criteria, got {shown(criteria)}")
    return tuple(parsed)


def neighbours(study: Study) -> dict[int, int | None]:
    """For warm starts, each point's parent: the nearest point before it in a coarse-to-fine
    order (farthest-point first), in coordinates scaled to [0, 1] per axis (log axes in log).
    The tree does not depend on the number of workers, so neither do the results; its depth
    grows with the logarithm of the points, so the parents do not serialize the study."""
    points = study.points
    if not study.warm_start or study.base.kind != "effort" or len(points) < 2:
        return {p.index: None for p in points}
    x = np.array([[_coordinate(study.axes[k], p.values[key]) for k, key in enumerate(study.keys)]
                  for p in points], float)
    span = x.max(axis=0) - x.min(axis=0)
    x = (x - x.min(axis=0)) / np.where(span > 0, span, 1.0)
    centre = int(np.argmin(((x - x.mean(axis=0)) ** 2).sum(axis=1)))
    order, parent = [centre], {points[centre].index: None}
    distance = ((x - x[centre]) ** 2).sum(axis=1)
    nearest = np.full(len(points), centre)
    distance[centre] = -1.0
    for _ in range(len(points) - 1):
        k = int(np.argmax(distance))
        parent[points[k].index] = points[int(nearest[k])].index
        order.append(k)
        d = ((x - x[k]) ** 2).sum(axis=1)
        closer = d < distance
        nearest[closer] = k
        distance = np.where(closer, d, distance)
        distance[order] = -1.0
    return {points[k].index: parent[points[k].index] for k in order}


def _coordinate(axis: Axis, value: float) -> float:
    log = axis.scale == "log" or axis.distribution in ("loguniform", "lognormal")
    return math.log(value) if log and value > 0 else float(value)
