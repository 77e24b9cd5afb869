"""The desktop form follows the chosen model's declaration: an effort model other than
ThreeCompartment gets its own control and running integrals as fields (no hand-written form),
and the tracking and charge terms of a pulse problem survive the form unchanged."""
from __future__ import annotations

from dataclasses import replace

import pytest

from fatigue_opt import paths
from fatigue_opt.modelica import declaration
from fatigue_opt.problems import effort_weights, load_problem

pytest.importorskip("PySide6")


@pytest.fixture
def form(qtbot):
    from fatigue_opt.gui.problem_form import ProblemForm

    widget = ProblemForm()
    qtbot.addWidget(widget)
    return widget


@pytest.mark.parametrize("model", ["XiaFreyLaw", "VeltinkRiener"])
def test_an_effort_model_gets_the_fields_it_declares(form, model):
    form.model.setCurrentText(model)
    panel = form._panel(model)
    control = declaration(model).controls[0]
    labels = {field.path: field.label for field in panel.fields}
    assert labels[("control", "upper")] == f"upper bound on {control}"
    assert {p[-1] for p in labels if p[:2] == ("objective", "weights")} == set(effort_weights(model))
    assert not any(p[-1] in ("B2", "MA") and p[0] == "objective" and "exponents" in p for p in labels)
    # the tooltip of a weight describes its running integral from the Modelica source
    name = effort_weights(model)[-1]
    tip = panel.edits[("objective", "weights", name)].toolTip()
    assert declaration(model).description(name) in tip


@pytest.mark.parametrize("name", ["xia_load.toml", "veltink_current.toml", "ding2003_tracking.toml",
                                  "ding2007_tracking.toml", "ding2007_charge.toml", "hmed2018_charge.toml"])
def test_a_problem_survives_the_form(form, name):
    problem = load_problem(paths.PROBLEMS / name)
    form.set_problem(problem)
    assert replace(form.problem(), source=problem.source) == problem


def test_a_tracking_term_typed_into_the_form(form, qtbot):
    form.set_problem(load_problem(paths.PROBLEMS / "bakir_times.toml"))
    for path, text in (("objective_pulses.tracking.weight", "0.001"), ("objective_pulses.tracking.target", "150"),
                       ("objective_pulses.tracking.window", "0.1, 0.4")):
        form.edit(path).setText(text)
    problem = form.problem()
    assert problem.tracking.values == (150.0, 150.0) and problem.tracking.times == (0.1, 0.4)
    assert problem.weights == {"F": 1.0}  # the empty weights still mean F(T)
    form.edit("objective_pulses.tracking.window").setText("0.1, 0.5")
    assert not form.validate() and "within [0, t_final = 0.4] s" in form.status.text()
