"""C sources of one FMU: CasADi-generated model functions and the model's variable table.

The generic runtime (runtime/*.c) is copied beside them unchanged; only model.c and
<id>_functions.c differ from model to model.
"""
from __future__ import annotations

import math
from pathlib import Path

import casadi as ca

from fatigue_opt.build.errors import ModelError
from fatigue_opt.build.explicit import parameter_events
from fatigue_opt.build.frozen import Freezer
from fatigue_opt.build.layout import Layout

RUNTIME = Path(__file__).parent / "runtime"
_KINDS = {"time": "VK_TIME", "parameter": "VK_PARAMETER", "constant": "VK_CONSTANT",
          "calculated": "VK_CALCULATED", "input": "VK_INPUT", "state": "VK_STATE",
          "derivative": "VK_DERIVATIVE", "algebraic": "VK_ALGEBRAIC", "discrete": "VK_DISCRETE"}
FUNCTION_NAMES = ("ode", "alg", "jvp", "vjp", "events", "calc", "x0", "parameter_checks", "state_checks",
                  "discrete", "discrete_start", "frozen")
FROZEN_READERS = ("ode", "alg", "jvp", "vjp", "state_checks")  # take fz as their last input (frozen.py)
TYPE_CODES = {"Real": 0, "Integer": 1, "Boolean": 2}  # VariableInfo.type (fmu_model.h)


def model_functions(layout: Layout, freeze: bool = True) -> list[ca.Function]:
    """The CasADi functions the runtime calls, in FUNCTION_NAMES order (see fmu_model.h).
    freeze=False: ode, alg, jvp, vjp and state_checks as written, without fz, and no frozen
    function (the reference of tests/test_frozen_work.py)."""
    m = layout.model
    prefix = layout.identifier
    args = [m.t, m.x, m.u, m.p, m.r, m.d]
    nx, nu, nz = m.x.numel(), m.u.numel(), m.z.numel()
    out = ca.vertcat(m.dx, m.z)
    known = ca.vertcat(m.x, m.u)
    seed_x, seed_u = ca.SX.sym("seed_x", nx), ca.SX.sym("seed_u", nu)
    bar_dx, bar_z = ca.SX.sym("bar_dx", nx), ca.SX.sym("bar_z", nz)
    if out.numel() and known.numel():
        forward = ca.jtimes(out, known, ca.vertcat(seed_x, seed_u))
        reverse = ca.jtimes(out, known, ca.vertcat(bar_dx, bar_z), True)
    else:
        forward, reverse = ca.SX.zeros(out.numel()), ca.SX.zeros(known.numel())
    checks = lambda cs: ca.vertcat(*[c.expr for c in cs]) if cs else ca.SX(0, 1)  # noqa: E731
    values = lambda cs: ca.vertcat(*[v for c in cs for v in c.values]) if any(c.values for c in cs) \
        else ca.SX(0, 1)  # noqa: E731
    definitions = {
        "ode": (args, [m.dx]),
        "alg": (args, [m.z]),
        "jvp": (args + [seed_x, seed_u], [forward[:nx, :], forward[nx:, :]]),
        "vjp": (args + [bar_dx, bar_z], [reverse[:nx, :], reverse[nx:, :]]),
        "events": ([m.p], [m.tau]),
        "calc": ([m.p], [m.calc]),
        "x0": ([m.p], [m.x0]),
        "parameter_checks": ([m.p], [checks(m.parameter_checks), values(m.parameter_checks)]),
        "state_checks": (args, [checks(m.state_checks), values(m.state_checks)]),
        "discrete": (args + [m.m, m.init], [m.d_next, m.m_next]),
        "discrete_start": (args, [m.m_start]),
    }
    if not freeze:
        return [ca.Function(f"{prefix}_{name}", *definitions[name]) for name in FUNCTION_NAMES if name != "frozen"]
    # the work that changes only at events, once per event (frozen.py)
    freezer = Freezer(m.t, ca.vertcat(m.p, m.r, m.d))
    outputs = [e for name in FROZEN_READERS for e in definitions[name][1]]
    sizes = [e.numel() for e in outputs]
    rewritten = freezer.rewrite(ca.vertcat(m.x, m.u, seed_x, seed_u, bar_dx, bar_z), ca.vertcat(*outputs))
    fz, (rewritten,), fz_values, rate = freezer.finish([rewritten])
    parts, at = [], 0
    for size in sizes:
        parts.append(rewritten[at:at + size, :])
        at += size
    for name in FROZEN_READERS:
        inputs, outputs = definitions[name]
        definitions[name] = (inputs + [fz], parts[:len(outputs)])
        parts = parts[len(outputs):]
    definitions["frozen"] = ([freezer.te, m.p, m.r, m.d], [fz_values, rate])
    functions = []
    for name in FUNCTION_NAMES:
        inputs, outputs = definitions[name]
        try:
            functions.append(ca.Function(f"{prefix}_{name}", inputs, outputs))
        except RuntimeError as exc:
            raise ModelError(f"{name} of {m.flat.name} depends on a variable it may not use: {exc}",
                             m.flat.file) from None
    return functions


def write_sources(layout: Layout, token: str, tolerance: float, version: int, directory: Path) -> list[str]:
    """Write every C source and header of the FMI `version` FMU into `directory`; return their names."""
    directory.mkdir(parents=True, exist_ok=True)
    functions_file = f"{layout.identifier}_functions.c"
    generator = ca.CodeGenerator(functions_file, {"with_header": True, "casadi_int": "long long int"})
    functions = model_functions(layout)
    for f in functions:
        generator.add(f)
    generator.generate(str(directory) + "/")
    n_frozen = functions[FUNCTION_NAMES.index("frozen")].size1_out(0)
    (directory / "model.c").write_text(_model_table(layout, token, tolerance, n_frozen))
    names = [functions_file, functions_file[:-2] + ".h", "model.c"]
    runtime = sorted(RUNTIME.glob("fmu_*.[ch]")) + [RUNTIME / f"fmi{version}_api.c"]
    for path in runtime + sorted((RUNTIME / f"fmi{version}").glob("*.h")):
        (directory / path.name).write_text(path.read_text())
        names.append(path.name)
    return sorted(names)


def _c_string(text: str) -> str:
    out = []
    for byte in text.encode("utf-8"):
        char = chr(byte)
        if char in '"\\':
            out.append("\\" + char)
        elif 32 <= byte < 127:
            out.append(char)
        else:
            out.append("\\%03o" % byte)
    return '"' + "".join(out) + '"'


def _c_double(value: float | None, default: str) -> str:
    if value is None:
        return default
    if math.isinf(value):
        return "HUGE_VAL" if value > 0 else "-HUGE_VAL"
    return repr(float(value))


def _int_array(name: str, values: list[int]) -> str:
    body = ", ".join(str(v) for v in values) if values else "0"  # C has no empty arrays
    return f"static const int {name}[] = {{{body}}};\n"


def _string_array(name: str, values: list[str]) -> str:
    body = ", ".join(_c_string(v) for v in values) if values else "0"
    return f"static const char *const {name}[] = {{{body}}};\n"


def _check_location(check) -> str:
    """Where the assert is written, and which element of a for-loop assert failed."""
    where = f"{Path(check.assertion.file).name}:{check.assertion.line}" if check.assertion.file else "assert"
    index = check.element[check.element.rfind("["):] if check.element.endswith("]") else ""
    return where + (f", element {index}" if index else "")


def _model_table(layout: Layout, token: str, tolerance: float, n_frozen: int) -> str:
    m = layout.model
    rows = []
    for v in layout.variables:
        tunable = 1 if v.variability == "tunable" else 0
        # a discrete variable's start is the value before the first event (pre() at
        # initialization); modelDescription.xml gives none, as its initial is "calculated"
        start = m.discretes[v.index].start if v.kind == "discrete" else v.start
        rows.append(f"    {{{_c_string(v.name)}, {_KINDS[v.kind]}, {v.index}, {TYPE_CODES[v.type_name]}, {tunable}, "
                    f"{_c_double(start, '0.0')}, {_c_double(v.min, '-HUGE_VAL')}, {_c_double(v.max, 'HUGE_VAL')}, "
                    f"{_c_double(v.nominal, '1.0')}}}")
    checks = m.parameter_checks + m.state_checks
    value_end = []  # where each check's message values end in its group's value vector
    for group in (m.parameter_checks, m.state_checks):
        total = 0
        for c in group:
            total += len(c.values)
            value_end.append(total)
    events = parameter_events(m)
    starts = [0]
    for e in events:
        starts.append(starts[-1] + len(e))
    max_values = max([sum(len(c.values) for c in group) for group in (m.parameter_checks, m.state_checks)] + [0])
    functions = ",\n    ".join(f"{{{layout.identifier}_{n}, {layout.identifier}_{n}_work}}" for n in FUNCTION_NAMES)
    return (
        f"/* Generated by fmu_build from {m.flat.name}: the model's variable table. */\n"
        "#include <math.h>\n\n"
        '#include "fmu_model.h"\n'
        f'#include "{layout.identifier}_functions.h"\n\n'
        "static const VariableInfo VARIABLES[] = {\n" + ",\n".join(rows) + "\n};\n"
        + _int_array("STATE_VR", [v.vr for v in layout.by_kind("state")])
        + _int_array("START_EXACT", [int(e) for e in m.x0_exact])
        + _string_array("CHECK_MESSAGES", [c.assertion.message for c in checks])
        + _string_array("CHECK_NAMES", [_check_location(c) for c in checks])
        + _int_array("CHECK_VALUE_END", value_end)
        + _int_array("CHECK_VALUE_INTEGER", [int(i) for c in checks for i in c.assertion.integer])
        + _int_array("EVENT_USE_START", starts)
        + _int_array("EVENT_USE", [j for e in events for j in e])
        + "\nconst ModelInfo MODEL_INFO = {\n"
        f"    {_c_string(layout.identifier)}, {_c_string(token)},\n"
        f"    {m.x.numel()}, {m.u.numel()}, {m.p.numel()}, {m.calc.numel()}, {m.z.numel()}, {m.r.numel()},\n"
        f"    {m.d.numel()}, {m.m.numel()}, {m.n_pre},\n"
        f"    {len(layout.variables)}, VARIABLES, STATE_VR, START_EXACT,\n"
        f"    {len(m.parameter_checks)}, {len(m.state_checks)}, CHECK_MESSAGES, CHECK_NAMES,\n"
        f"    CHECK_VALUE_END, CHECK_VALUE_INTEGER, {max_values},\n"
        "    EVENT_USE_START, EVENT_USE,\n"
        f"    {functions},\n"
        f"    {tolerance!r},\n"
        f"    {m.n_indicators},\n"
        f"    {n_frozen}\n"
        "};\n")
