"""The problem form: every field of a problem file, with units, validated as the user types.

The form holds the same document as a TOML problem file (fatigue_opt.problems.problem_to_dict);
validation is fatigue_opt.problems.problem_from_dict itself, so the form and the files can never
disagree about what a valid problem is.
"""
from __future__ import annotations

from PySide6.QtCore import Signal
from PySide6.QtWidgets import (QCheckBox, QComboBox, QFormLayout, QGroupBox, QHBoxLayout, QLabel, QLineEdit,
                               QStackedWidget, QVBoxLayout, QWidget)

from fatigue_opt.kinds import kind_of
from fatigue_opt.modelica import declaration
from fatigue_opt.problems import (EFFORT_MODEL, PULSE_MODEL, Problem, ProblemError, effort_weights, models,
                                 problem_from_dict, problem_to_dict, pulse_controls)

from fatigue_opt.gui.field_docs import BAKIR, THESIS, Field, placeholder, tooltip, unit, value_at
from fatigue_opt.gui.theme import INVALID_FIELD, text_color

NAME = "the problem's name in the run list, the reports and the result file"
EFFORT_FIELDS = [
    Field(("meta", "name"), "name", "text", source=NAME, empty="problem"),
    Field(("horizon", "t_final"), "horizon T", "number", unit="s", bounds="> 0", source=THESIS),
    Field(("control", "intervals"), "intervals N", "integer", bounds="≥ 1",
          source="B piecewise constant on N equal intervals of [0, T]"),
    Field(("control", "lower"), "lower bound on B", "optional number", "B", empty="none"),
    Field(("control", "upper"), "upper bound on B", "optional number", "B", bounds="≥ lower", empty="none"),
    Field(("control", "fixed"), "constant B to simulate", "optional number", "B", bounds="within [lower, upper]",
          empty="none: optimize B"),
    Field(("control", "initial"), "starting guess for B", "number", "B"),
    Field(("objective", "weights", "MA"), "weight wA on MA", "number", "MA", unit="", source=THESIS),
    Field(("objective", "weights", "MF"), "weight wF on MF", "number", "MF", unit="", source=THESIS),
    Field(("objective", "weights", "B2"), "weight wB on B²", "number", "B", unit="", source=THESIS),
    Field(("objective", "exponents", "MA"), "exponent pA on MA", "number", "pA", bounds="> 0", source=THESIS),
    Field(("objective", "exponents", "MF"), "exponent pF on MF", "number", "pF", bounds="> 0", source=THESIS),
    Field(("solver", "tolerance"), "integrator tolerance", "optional number", unit="", bounds="> 0",
          source="relative tolerance of the FMU's integrator"),
]
TRAIN_FIELDS = [
    Field(("meta", "name"), "name", "text", source=NAME, empty="problem"),
    Field(("horizon", "t_final"), "train duration T", "number", unit="s", bounds="> 0", source=BAKIR),
    Field(("pulses", "count"), "pulses n", "integer", "n", bounds="n·I_m ≤ T", source=BAKIR),
    Field(("pulses", "min_interval"), "minimum interpulse I_m", "number", unit="s", bounds="> 0", source=BAKIR),
    Field(("pulses", "times"), "pulse times t_i", "list", "t_pulse", bounds="n values, t₁ = 0, gaps ≥ I_m",
          empty="evenly spread"),
]
SOLVER_FIELDS = [
    Field(("solver", "starts"), "multi-start count", "optional integer", unit="", bounds="≥ 1",
          source="random starts of SLSQP; the best is kept"),
    Field(("solver", "tolerance"), "integrator tolerance", "optional number", unit="", bounds="> 0",
          source="relative tolerance of the FMU's integrator"),
]


def effort_fields(model: str) -> list[Field]:
    """The fields of an effort problem on `model`: the thesis' form on ThreeCompartment; on any
    other model, from its declaration: its control's bounds, start and fixed value, and a weight
    per declared running integral (J = Σ w·x(T))."""
    if model == EFFORT_MODEL:
        return EFFORT_FIELDS
    declared = declaration(model)
    u = declared.controls[0]
    fields = [
        Field(("meta", "name"), "name", "text", source=NAME, empty="problem"),
        Field(("horizon", "t_final"), "horizon T", "number", unit="s", bounds="> 0"),
        Field(("control", "intervals"), "intervals N", "integer", bounds="≥ 1",
              source=f"{u} piecewise constant on N equal intervals of [0, T]"),
        Field(("control", "lower"), f"lower bound on {u}", "optional number", u, empty="the Modelica min"),
        Field(("control", "upper"), f"upper bound on {u}", "optional number", u, bounds="≥ lower",
              empty="the Modelica max"),
        Field(("control", "fixed"), f"constant {u} to simulate", "optional number", u, bounds="within [lower, upper]",
              empty=f"none: optimize {u}"),
        Field(("control", "initial"), f"starting guess for {u}", "number", u),
    ]
    for name in effort_weights(model):
        fields.append(Field(("objective", "weights", name), f"weight on {name}(T)", "number", name, "per variable",
                            source="J = Σ w·x(T); a negative weight is a penalty"))
    return fields + [SOLVER_FIELDS[1]]


def pulse_fields(model: str) -> list[Field]:
    """The fields of a pulse problem on `model`, from its declaration: the train, each declared
    pulse quantity (with its bounds, where a problem may narrow them), a weight per objective."""
    declared = declaration(model)
    fields = list(TRAIN_FIELDS)
    for name, quantity in declared.pulse.quantities.items():
        fields.append(Field(("pulses", name), f"{name} {quantity.array}_i", "list", quantity.array,
                            bounds="n values", empty=f"all {quantity.start:g}"))
        if name != "amplitudes":
            fields.append(Field(("pulses", "bounds", name), f"bounds on the {name}", "list", quantity.array,
                                bounds="low, high", empty="the Modelica min, max"))
    for output in declared.objectives:
        fields.append(Field(("objective_pulses", "weights", output), f"weight on {output}(T)", "optional number",
                            output, "per variable", source=BAKIR, empty="1 if all are empty" if output == "F" else "0"))
    # the running and per-pulse terms of J ([objective_pulses.tracking] of F, [.charge])
    force = declared.unit("F") or "1"
    tracking = "J −= weight · ∫ (F − target)² dt over the window (least squares)"
    charge = " · ".join(declared.pulse.quantities)
    charge_unit = "·".join(q.unit for q in declared.pulse.quantities.values() if q.unit not in ("", "1"))
    fields += [
        Field(("objective_pulses", "tracking", "weight"), "tracking weight", "optional number",
              unit=f"1/({force}²·s)", bounds="> 0", source=tracking, empty="no tracking"),
        Field(("objective_pulses", "tracking", "target"), "target force", "optional number", "F", source=tracking,
              empty="none: a target curve"),
        Field(("objective_pulses", "tracking", "window"), "tracking window", "list", unit="s",
              bounds="t0, t1 within [0, T]", source=tracking, empty="with a target force"),
        Field(("objective_pulses", "tracking", "target_times"), "target curve times", "list", unit="s",
              bounds="increasing, within [0, T]", source=tracking, empty="none: a target force"),
        Field(("objective_pulses", "tracking", "target_values"), "target curve values", "list", "F",
              bounds="one per time", source=tracking, empty="none: a target force"),
        Field(("objective_pulses", "charge", "weight"), "charge weight", "optional number",
              unit=f"1/{charge_unit}" if charge_unit else "", bounds="> 0",
              source=f"J −= weight · Σ_i {charge} (the charge of pulse i)", empty="no charge cost"),
    ]
    return fields + SOLVER_FIELDS


class PulsePage(QWidget):
    """The fields of a pulse problem on one model, and a box per control it may optimize."""

    def __init__(self, model: str):
        super().__init__()
        self.panel = FieldsPanel(pulse_fields(model), model)
        self.boxes = {name: QCheckBox(f"optimize the pulse {name}") for name in pulse_controls(model)}
        layout = QVBoxLayout(self)
        layout.setContentsMargins(0, 0, 0, 0)
        layout.addWidget(self.panel)
        for name, box in self.boxes.items():
            box.setObjectName(f"optimize_{name}")
            layout.addWidget(box)


def _set(doc: dict, path: tuple, value):
    for key in path[:-1]:
        doc = doc.setdefault(key, {})
    doc[path[-1]] = value


def _format(value) -> str:
    if value is None:
        return ""
    if isinstance(value, list):
        return ", ".join(repr(v) for v in value)
    return repr(value) if isinstance(value, float) else str(value)


class FieldError(ValueError):
    pass


def _parse(text: str, kind: str, label: str):
    text = text.strip()
    if kind == "text":
        return text
    if not text:  # left out of the document: the problem reader's default (the placeholder says it)
        return None
    try:
        if kind.endswith("integer"):
            return int(text)
        if kind.endswith("number"):
            return float(text)
        return [float(x) for x in text.replace(";", ",").split(",") if x.strip()]
    except ValueError:
        expected = {"integer": "a whole number", "number": "a number", "list": "numbers separated by commas"}
        raise FieldError(f"{label}: expected {expected[kind.split()[-1]]}, got {text!r}") from None


class FieldsPanel(QWidget):
    changed = Signal()  # any change of a field, also by fill()
    edited = Signal()  # a change made by the user

    def __init__(self, fields: list[Field], model: str):
        super().__init__()
        self.fields = fields
        self.edits: dict[tuple, QLineEdit] = {}
        layout = QFormLayout(self)
        layout.setFieldGrowthPolicy(QFormLayout.FieldGrowthPolicy.AllNonFixedFieldsGrow)
        for field in fields:
            edit = QLineEdit()
            edit.setObjectName(".".join(field.path))
            edit.setToolTip(tooltip(field, model))
            edit.setPlaceholderText(placeholder(field, model))
            edit.textEdited.connect(self.edited)
            edit.textChanged.connect(self.changed)
            label = QLabel(field.label)
            label.setToolTip(edit.toolTip())
            label.setBuddy(edit)
            unit_label = QLabel(unit(field, model) or " ")
            unit_label.setObjectName("unit")
            row = QHBoxLayout()
            row.addWidget(edit, 1)
            row.addWidget(unit_label)
            layout.addRow(label, row)
            self.edits[field.path] = edit
        units = self.findChildren(QLabel, "unit")
        width = max(u.sizeHint().width() for u in units)
        for u in units:  # one column of units: the fields line up
            u.setMinimumWidth(width)

    def fill(self, doc: dict):
        for field in self.fields:
            edit = self.edits[field.path]
            edit.blockSignals(True)
            edit.setText(_format(value_at(doc, field.path)))
            edit.blockSignals(False)

    def read(self, doc: dict) -> list[str]:
        errors = []
        for field in self.fields:
            edit = self.edits[field.path]
            try:
                value = _parse(edit.text(), field.kind, field.label)
            except FieldError as exc:
                errors.append(str(exc))
                edit.setStyleSheet(INVALID_FIELD)
                continue
            edit.setStyleSheet("")
            if value is not None:
                _set(doc, field.path, value)
        return errors

    def mark(self, key: str):
        """Highlight the field a ProblemError names: its key is '[table] name', or the table of
        a group of fields ('[objective] weights')."""
        for path, edit in self.edits.items():
            own = f"[{'.'.join(path[:-1])}] {path[-1]}"
            group = f"[{'.'.join(path[:-2])}] {path[-2]}" if len(path) > 2 else None
            if key in (own, group):
                edit.setStyleSheet(INVALID_FIELD)


class ProblemForm(QGroupBox):
    """Model choice and the fields of its problem; `problem()` is the validated problem."""

    validity_changed = Signal(bool, str)
    edited = Signal()  # the user changed something (not set_problem)

    def __init__(self):
        super().__init__("Problem")
        self.model = QComboBox()
        self.model.setObjectName("model")
        self.model.addItems(list(models()))  # every model whose Modelica source declares a problem kind
        self.effort = FieldsPanel(EFFORT_FIELDS, EFFORT_MODEL)
        self.stack = QStackedWidget()
        self.stack.addWidget(self.effort)
        self.efforts: dict[str, FieldsPanel] = {EFFORT_MODEL: self.effort}  # one per effort model, built when shown
        self.pages: dict[str, PulsePage] = {}  # one page per pulse model, built when first shown
        self._page(PULSE_MODEL)
        self.status = QLabel()
        self.status.setObjectName("validation")
        self.status.setWordWrap(True)
        layout = QVBoxLayout(self)
        layout.addWidget(self.model)
        layout.addWidget(self.stack)
        layout.addWidget(self.status)
        self._extra: dict = {}  # keys of the document the form has no field for (kept on save)
        self._problem: Problem | None = None
        self.model.currentIndexChanged.connect(self._model_changed)
        self.model.activated.connect(lambda _: self.edited.emit())
        self.effort.changed.connect(self.validate)
        self.effort.edited.connect(self.edited)

    def _page(self, model: str) -> PulsePage:
        if model not in self.pages:
            page = PulsePage(model)
            page.panel.changed.connect(self.validate)
            page.panel.edited.connect(self.edited)
            for box in page.boxes.values():
                box.toggled.connect(self.validate)
                box.clicked.connect(lambda _: self.edited.emit())
            self.pages[model] = page
            self.stack.addWidget(page)
        return self.pages[model]

    @property
    def pulses(self) -> "FieldsPanel":
        """The fields of the pulse model chosen (of the default one while an effort model is)."""
        model = self.model.currentText()
        return self._page(model if kind_of(model).FORM == "pulses" else PULSE_MODEL).panel

    @property
    def optimize_times(self) -> QCheckBox:
        return self._current_page().boxes["times"]

    @property
    def optimize_amplitudes(self) -> QCheckBox:
        return self._current_page().boxes["amplitudes"]

    def _current_page(self) -> PulsePage:
        model = self.model.currentText()
        return self._page(model if kind_of(model).FORM == "pulses" else PULSE_MODEL)

    def _effort(self, model: str) -> "FieldsPanel":
        if model not in self.efforts:
            panel = FieldsPanel(effort_fields(model), model)
            panel.changed.connect(self.validate)
            panel.edited.connect(self.edited)
            self.efforts[model] = panel
            self.stack.addWidget(panel)
        return self.efforts[model]

    def _panel(self, model: str) -> "FieldsPanel":
        """The panel of the model's problem kind (fatigue_opt.kinds, from its declaration)."""
        return self._effort(model) if kind_of(model).FORM == "effort" else self._page(model).panel

    def _show(self, model: str):
        self.stack.setCurrentWidget(self._effort(model) if kind_of(model).FORM == "effort" else self._page(model))

    def _model_changed(self, index: int):
        self._show(self.model.currentText())
        self.validate()

    def set_problem(self, problem: Problem):
        doc = problem_to_dict(problem)
        # what the form has no field for (title, published row, model parameters) is kept as it was
        self._extra = {"model": doc["model"], "meta": {k: v for k, v in doc["meta"].items() if k != "name"}}
        self.model.blockSignals(True)
        self.model.setCurrentText(problem.model)
        self._show(problem.model)
        self.model.blockSignals(False)
        panel = self._panel(problem.model)
        objective = doc.get("objective_pulses", {})
        if objective.get("maximize") == "weighted" and not objective.get("weights"):
            objective["weights"] = {"F": 0.0}  # tracking or charge alone: shown as a zero weight on F(T)
        panel.fill(doc)
        if kind_of(problem.model).FORM != "effort":
            for item, box in self._page(problem.model).boxes.items():
                box.blockSignals(True)
                box.setChecked(item in problem.optimize)
                box.blockSignals(False)
        self.validate()

    def document(self) -> tuple[dict, list[str]]:
        model = self.model.currentText()
        doc: dict = {"meta": dict(self._extra.get("meta", {})), "model": {**self._extra.get("model", {}), "name": model}}
        if self._extra.get("model", {}).get("name") not in (None, model):
            doc["model"].pop("parameters", None)  # those of the other model
        if kind_of(model).FORM == "effort":
            errors = self._effort(model).read(doc)
        else:
            page = self._page(model)
            errors = page.panel.read(doc)
            doc.setdefault("pulses", {})["optimize"] = [name for name, box in page.boxes.items() if box.isChecked()]
            table = doc.get("objective_pulses", {})
            weights = table.get("weights", {})
            terms = {k: table[k] for k in ("tracking", "charge") if k in table}
            if terms and weights:  # a zero weight beside a tracking or charge term: no final value
                weights = {k: v for k, v in weights.items() if v} or {"F": 0.0}
            final = weights == {"F": 1.0} or not weights  # empty weights: F(T), as the placeholder says
            doc["objective_pulses"] = ({"maximize": "F_final"} if final else {"maximize": "weighted",
                                       "weights": {} if weights == {"F": 0.0} else weights}) | terms
        return doc, errors

    def validate(self) -> bool:
        doc, errors = self.document()
        self._problem = None
        if not errors:
            try:
                self._problem = problem_from_dict(doc, "form", default_name="problem")
            except ProblemError as exc:
                self._panel(doc["model"]["name"]).mark(exc.key)
                errors = [str(exc).removeprefix("form: ")]
        message = "valid" if not errors else errors[0]
        self.status.setText(("✔ " if not errors else "✖ ") + message)
        self.status.setStyleSheet(f"color: {text_color('ok' if not errors else 'error')}")
        self.validity_changed.emit(not errors, message)
        return not errors

    def problem(self) -> Problem:
        if self._problem is None and not self.validate():
            raise ProblemError("form", "", self.status.text().removeprefix("✖ "))
        return self._problem

    def edit(self, path: str) -> QLineEdit:
        """The field of `path` (e.g. 'horizon.t_final') in the visible panel, for tests and scripts."""
        panel = self._panel(self.model.currentText())
        return panel.edits[tuple(path.split("."))]
