"""Modelica conventions that two outside Modelica tools asked for (issue 12), as the FMUs show them."""
from __future__ import annotations

import re
from ctypes import c_double

import pytest
from fmpy import read_model_description

from fmi_harness import Harness, unzip

VERSIONS = pytest.mark.parametrize("version", [2, 3], ids=["fmi2", "fmi3"])


@VERSIONS
def test_no_unit_is_percent_and_the_descriptions_say_percent(fmu, version):
    md = read_model_description(str(unzip(fmu("ThreeCompartment", version))))
    units = {v.name: v.unit for v in md.modelVariables}
    assert not [name for name, unit in units.items() if unit and "%" in unit]
    assert (units["MA"], units["a"]) == ("1", "s")
    assert "percent" in next(v.description for v in md.modelVariables if v.name == "MA")


@VERSIONS
def test_unused_pulse_slots_lie_beyond_the_stop_time(fmu, version):
    md = read_model_description(str(unzip(fmu("DingForceFatigue", version))))
    starts = {v.name: float(v.start) for v in md.modelVariables if v.name.startswith("t_pulse[")}
    stop = float(md.defaultExperiment.stopTime)
    assert all(starts[f"t_pulse[{i}]"] > stop for i in range(9, 41))


@VERSIONS
def test_times_display_in_ms_and_states_carry_their_nominals(fmu, version):
    path = fmu("DingForceFatigue", version)
    text = (unzip(path) / "modelDescription.xml").read_text()
    assert re.search(r'<Unit name="s">\s*<BaseUnit s="1" />\s*<DisplayUnit name="ms" factor="1000.0" />', text)
    md = read_model_description(str(unzip(path)))
    by_name = {v.name: v for v in md.modelVariables}
    assert by_name["t_pulse[2]"].displayUnit == "ms" and by_name["F"].quantity == "Force"
    h = Harness(path, "ME")
    h.init(stop=0.4)
    nominals = (c_double * 5)()
    get = h.fmu.fmi2GetNominalsOfContinuousStates if version == 2 else h.fmu.fmi3GetNominalsOfContinuousStates
    get(h.fmu.component, nominals, 5)
    states = [v for v in md.modelVariables if v.name in ("CN", "F", "A", "Km", "tau1")]
    assert list(nominals) == [float(v.nominal) if v.nominal is not None else 1.0 for v in states]
    h.free()


@VERSIONS
def test_a_model_with_an_input_proposes_no_experiment_times(fmu, version):
    md = read_model_description(str(unzip(fmu("ThreeCompartment", version))))
    assert md.defaultExperiment.stopTime is None and md.defaultExperiment.tolerance is not None
