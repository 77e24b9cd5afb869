"""The project's Modelica models as flat CasADi models, read once per process (for the
independent symbolic path of the adjoint module and for the parameter tables of reports)."""
from __future__ import annotations

from functools import lru_cache

from . import paths


@lru_cache(maxsize=4)
def flat_model(model: str):
    """fmu_build's flat model of the package model whose short name is `model`."""
    from fmu_build.frontend import flatten_model, load_package

    package = load_package(paths.MODELICA)
    full = next((m for m in package.models if m.split(".")[-1] == model), None)
    if full is None:
        raise KeyError(f"the Modelica package has no model {model}")
    return flatten_model(package, full)
