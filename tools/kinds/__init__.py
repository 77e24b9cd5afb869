"""One module per problem kind, chosen from the model's declaration (modelica.declaration:
a pulse train gives "pulses", a continuous control "effort"), never from a model's name.

Each module offers the same steps, which the rest of the code calls through kind_of():
- parse(root, horizon, common) -> Problem: the kind's tables of a problem file
- to_dict(problem) -> dict: those tables again, as problem_to_dict writes them
- solve(problem, fmu_path, monitor, strategy) -> Solution (through solvers.run)
- check_result(data, problem, source): the kind's keys of a result file (ResultError)
- feasibility(sm, problem, data, source) -> (conditions, strategy): the domain and constraints
- optimality(sm, problem, data, strategy, fmu_path, source) -> (conditions, details): the
  replay and the necessary conditions of the certificate
- published(problem, J, verdict, status, strategy) -> dict | None: a published claim to compare with
- draw(fig, runs, baseline) and read(data, baseline): the report's figure and its reading
- problem_rows(data) -> rows of the report's problem table
- table_rows(data, baseline) -> (label, value, baseline value, unit) of the window's table
- displayable(data, source): what the window needs beyond check_result
- FORM: the name of the desktop form's panel for the kind
"""
from __future__ import annotations

from importlib import import_module
from types import ModuleType

KINDS = {"effort": "fatigue_opt.kinds.effort", "pulses": "fatigue_opt.kinds.pulses"}


def kind_named(name: str) -> ModuleType:
    return import_module(KINDS[name])


def kind_of(model: str) -> ModuleType:
    """The module of the problem kind `model` declares (KeyError for a model that declares none)."""
    from fatigue_opt.modelica import declaration

    kind = declaration(model).kind
    if kind not in KINDS:
        raise KeyError(f"{model} declares no problem kind (__FatigueOpt controls or pulseTimes)")
    return kind_named(kind)
