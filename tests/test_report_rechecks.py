"""A certificate stored in a result file is only a claim: the reports, the Python API and the
desktop tool compute it again before they show it or count it (fatigue_opt.certify.trust), as
`fatigue-opt check` does, and say so where they cannot; a result certified in this process is
shown as it is. The tampering is the outside review's: J and a 20 % larger, the effort ∫B² dt
halved, the old "holds" certificate left in place."""
from __future__ import annotations

import json
import shutil
from pathlib import Path

import pandas as pd
import pytest
from pypdf import PdfReader

import fatigue_opt as fo
from fatigue_opt.results import load_result
from fatigue_opt.sweep.directory import open_study
from fatigue_opt.sweep.run import open_client, point_dir, run_study
from fatigue_opt.sweep.study import load_study
from test_sweep import write_study


def text_of(path) -> str:
    return " ".join(" ".join(page.extract_text().split()) for page in PdfReader(str(path)).pages)


def tamper(path: Path, edit=None) -> dict:
    data = json.loads(path.read_text())
    data["objective"] *= 1.2
    data["metrics"]["a"] *= 1.2
    data["final_state"]["e"] *= 0.5
    if edit:
        edit(data)
    path.write_text(json.dumps(data))
    return data


def short_j1():
    """J1 on 30 intervals with B <= 20 1/s: solved and certified in about a second."""
    return fo.changed(fo.seed_problem("j1"), intervals=30, upper=20.0)


@pytest.fixture(scope="module")
def solved(fmu_dir, tmp_path_factory) -> Path:
    """result.json of short_j1, certified: its certificate holds."""
    result = fo.run(short_j1(), fmu_dir, out=tmp_path_factory.mktemp("j1") / "j1")
    assert result.verdict == "holds"
    return result.path


@pytest.fixture
def window(qtbot, fmu_dir, tmp_path):
    from PySide6.QtCore import QSettings

    from fatigue_opt.gui.main_window import MainWindow

    QSettings.setPath(QSettings.Format.IniFormat, QSettings.Scope.UserScope, str(tmp_path / "config"))
    w = MainWindow(fmu_dir)
    qtbot.addWidget(w)
    yield w
    w.setWindowModified(False)


def test_a_tampered_result_file_is_not_reported_as_certified(solved, fmu_dir, window, tmp_path):
    from fatigue_opt.report.pdf import write_problem_report

    path = tmp_path / "result.json"
    shutil.copy(solved, path)
    assert tamper(path)["certificate"]["verdict"] == "holds"  # the stored claim
    back = fo.read_result(path)
    assert back.verdict == "fails"
    failing = {c["name"] for c in back.certificate["conditions"] if c["verdict"] == "fails"}
    assert {"objective reproduced", "final state reproduced", "metrics reproduced"} <= failing
    back.write_report(tmp_path / "api.pdf", baseline=False)
    write_problem_report(load_result(path), tmp_path / "direct.pdf", fmu_dir=fmu_dir)
    assert window.open_result(path) and window.export_report(tmp_path / "gui.pdf")
    assert "FAIL" in window.verdict.text() and "HOLD" not in window.verdict.text()
    for pdf in ("api.pdf", "direct.pdf", "gui.pdf"):
        text = text_of(tmp_path / pdf)
        assert "the necessary conditions FAIL" in text and "HOLD" not in text, pdf
        assert f"{back.objective:.8g}" in text  # the tampered J, beside its failed certificate


def test_a_stored_certificate_that_cannot_be_checked_again_is_not_shown_as_holding(solved, fmu_dir, window,
                                                                                   tmp_path):
    path = tmp_path / "result.json"
    shutil.copy(solved, path)
    tamper(path, lambda d: d["solver"].update(fmu_sha256=None))  # check: a broken file (exit 2)
    back = fo.read_result(path)
    assert back.verdict == "unchecked" and back.certificate["stored_verdict"] == "holds"
    assert "solver.fmu_sha256" in back.certificate["reason"]
    back.write_report(tmp_path / "api.pdf", baseline=False)
    text = text_of(tmp_path / "api.pdf")
    assert "Not re-checked: the certificate stored in the result file (verdict holds)" in text
    assert "HOLD" not in text and "solver.fmu_sha256" in text
    assert window.open_result(path)
    assert "could not be re-checked" in window.verdict.text() and "HOLD" not in window.verdict.text()
    assert window.conditions.rowCount() == 0
    # what is shown is not what is kept: written again, the file holds its own certificate, which
    # its next reader checks again, not the placeholder (which the desktop tool would refuse)
    written = load_result(back.write(tmp_path / "again"))
    assert written["certificate"] == json.loads(path.read_text())["certificate"]


def test_a_result_certified_in_this_process_is_not_certified_again(fmu_dir, tmp_path, monkeypatch):
    import fatigue_opt.certify

    result = fo.run(short_j1(), fmu_dir)

    def again(*args, **kwargs):
        raise AssertionError("certified twice")

    monkeypatch.setattr(fatigue_opt.certify, "certify_result", again)
    assert result.verdict == "holds"
    result.write_report(tmp_path / "fresh.pdf", baseline=False)
    assert "the necessary conditions HOLD" in text_of(tmp_path / "fresh.pdf")


@pytest.fixture(scope="module")
def tampered_study(fmu_dir, tmp_path_factory) -> Path:
    """J1 on 12 intervals at three weights wB: point 1 tampered (its result.json and its row of
    table.parquet, as the review did), point 2's J edited in table.parquet only."""
    tmp_path = tmp_path_factory.mktemp("study")
    study = load_study(write_study(tmp_path, 'pareto = ["a:max", "final_e:min"]\n'
                                   '[vary."objective.weights.B2"]\nlow = 0.25\nhigh = 4.0\ncount = 3\nscale = "log"\n'))
    out = tmp_path / "out"
    client, cluster = open_client(None, 1)
    try:
        run = run_study(study, out, fmu_dir, client=client, say=lambda s: None)
    finally:
        client.close()
        cluster.close()
    assert (run.done, run.failed) == (3, 0)
    tamper(point_dir(out, study.points[1]) / "result.json")
    table = pd.read_parquet(out / "table.parquet")
    assert (table["verdict"] == "holds").all()
    table.loc[table["index"] == 1, ["J", "a"]] *= 1.2
    table.loc[table["index"] == 1, "final_e"] *= 0.5
    table.loc[table["index"] == 2, "J"] *= 1.5
    table.to_parquet(out / "table.parquet", index=False)
    return out


def test_a_tampered_study_point_is_not_counted_as_certified(tampered_study, fmu_dir, tmp_path, capsys):
    from fatigue_opt.cli import main

    assert main(["report", str(tampered_study), "--pdf", str(tmp_path / "study.pdf")]) == 0
    text = text_of(tmp_path / "study.pdf")
    assert "solved and certified 2" in text and "solved, certificate fails 1" in text, text[:800]
    assert "non-dominated points 2" in text
    out = capsys.readouterr().out
    assert "point 1 re-checked (2/3): certificate fails" in out and "point 2 re-checked (3/3): certificate holds" in out
    study = open_study(tampered_study).rechecked(fmu_dir)
    table = study.table.set_index("index")
    assert list(table["verdict"]) == ["holds", "fails", "holds"]
    assert 1 not in set(study.front()["index"])
    assert table.loc[2, "J"] == load_result(study.result_path(2))["objective"]  # the file's J, not the table's


def test_the_desktop_tool_draws_no_tampered_study_point_as_certified(tampered_study, window, qtbot):
    view = window.open_study(tampered_study)
    qtbot.addWidget(view)
    assert sorted(view.certified["index"]) == [0, 2] and 1 not in set(view.front["index"])
    header = [view.table.horizontalHeaderItem(c).text() for c in range(view.table.columnCount())]
    verdicts = [view.table.item(r, header.index("verdict")).text() for r in range(view.table.rowCount())]
    assert verdicts == ["holds", "fails", "holds"]


def test_a_study_row_s_own_claims_are_not_taken(tampered_study, fmu_dir, tmp_path):
    """An outside review's: a row marked failed, with its verdict kept and its numbers made up,
    was not re-checked and still counted certified (and dominated the front); the varied values
    of the table, reversed, were shown beside the other points' J; a row whose file is gone
    kept its verdict."""
    study_dir = tmp_path / "study"
    shutil.copytree(tampered_study, study_dir)
    table = pd.read_parquet(study_dir / "table.parquet")
    key = "objective.weights.B2"
    honest = list(table[key])
    table.loc[table["index"] == 0, ["status", "J", "a", "final_e"]] = ["error", 9998.0, 9999.0, 1.0]
    table[key] = honest[::-1]
    table.to_parquet(study_dir / "table.parquet", index=False)
    study = open_study(study_dir)
    study.result_path(2).unlink()
    rows = study.rechecked(fmu_dir).table.set_index("index")
    first = load_result(study.result_path(0))
    assert (rows.loc[0, "status"], rows.loc[0, "J"], rows.loc[0, "verdict"]) == (first["status"], first["objective"],
                                                                                 "holds")
    assert list(rows[key][:2]) == honest[:2]  # from the problems the files solved
    assert rows.loc[2, "verdict"] == "unchecked"


def test_a_copy_of_a_certified_result_edited_since_is_checked_again(solved, fmu_dir):
    import copy
    import pickle

    result = fo.read_result(solved)
    assert result.verdict == "holds"  # computed here: the mark of this process
    for copied in (copy.deepcopy(result.data), pickle.loads(pickle.dumps(result.data))):
        copied["objective"] *= 1.5  # the review's: the mark kept through the copy, the numbers not
        assert fo.Result(copied, fmu_dir=fmu_dir).verdict == "fails"
