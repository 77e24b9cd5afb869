"""A study's output directory as the report and the desktop tool read it: DIR/study.json (what
was varied, the criteria, each point's directory), DIR/table.parquet, DIR/points/*/result.json."""
from __future__ import annotations

import json
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Callable

import pandas as pd

from fatigue_opt.certify.trust import UNCHECKED
from fatigue_opt.results import ResultError, load_result, write_atomic
from fatigue_opt.sweep.table import pareto_front, read_table, result_columns

DESCRIPTION = "study.json"


def describe(study, out: Path, point_dir) -> dict:
    """What DIR/study.json holds (written by run_study before any point)."""
    return {"name": study.name, "source": study.source, "model": study.base.model, "base": study.base.name,
            "sample": study.sample, "seed": study.seed, "keys": study.keys,
            "log_keys": [a.key for a in study.axes if a.scale == "log" or a.distribution in ("loguniform", "lognormal")],
            "warm_start": study.warm_start,
            "pareto": [list(c) for c in study.pareto],
            "points": [{"index": p.index, "hash": p.hash, "dir": str(point_dir(out, p).relative_to(out)),
                        "values": p.values} for p in study.points]}


def write_description(study, out: Path, point_dir):
    write_atomic(Path(out) / DESCRIPTION, json.dumps(describe(study, out, point_dir), indent=1))


@dataclass
class StudyDirectory:
    path: Path
    description: dict
    table: pd.DataFrame

    @property
    def name(self) -> str:
        return self.description["name"]

    @property
    def keys(self) -> list[str]:
        return self.description["keys"]

    @property
    def criteria(self) -> list[tuple[str, str]]:
        return [tuple(c) for c in self.description["pareto"]]

    def front(self) -> pd.DataFrame:
        return pareto_front(self.table, self.criteria)

    def result_path(self, index: int) -> Path:
        return self.path / self.description["points"][index]["dir"] / "result.json"

    def result(self, index: int) -> dict:
        return load_result(self.result_path(index))

    def rechecked(self, fmu_dir: Path | None = None, say: Callable[[str], None] = lambda line: None) \
            -> "StudyDirectory":
        """This study with each point's row taken from its result file, its certificate computed
        again (certify.trust) and its varied values read from the problem the file solved: the
        table and the stored certificates are claims that anyone can edit. A point without a
        readable result of its own problem keeps no verdict. One point after the other; a line
        per point to `say`."""
        rows = self.table.to_dict("records")
        for k, row in enumerate(rows, start=1):
            index = int(row["index"])
            if not self.result_path(index).is_file():  # a failed point, or one whose file is gone
                row["verdict"] = None if row.get("status") == "error" else UNCHECKED
                if row["verdict"]:
                    say(f"{self.name}: point {index} ({k}/{len(rows)}): no result file, certificate unchecked")
                continue
            columns, reason = self._rechecked_columns(index, fmu_dir)
            row.update(columns)
            say(f"{self.name}: point {index} re-checked ({k}/{len(rows)}): certificate {row['verdict'] or 'none'}"
                + (f": {reason}" if reason else ""))
        return replace(self, table=pd.DataFrame(rows))

    def _rechecked_columns(self, index: int, fmu_dir: Path | None) -> tuple[dict, str | None]:
        """The table's columns of point `index` from its result file (the varied values from the
        problem it solved), and why it was not re-checked or what its certificate fails."""
        from fatigue_opt.certify.trust import checked
        from fatigue_opt.problems import problem_from_dict
        from fatigue_opt.sweep.study import get_key, problem_hash

        path = self.result_path(index)
        try:
            data = load_result(path)
            if problem_hash(problem_from_dict(data["problem"], str(path))) != self.description["points"][index]["hash"]:
                raise ResultError(f"{path}: the result of another problem than the point's")
            values = {key: get_key(data["problem"], key) for key in self.keys}
        except (ResultError, KeyError) as exc:
            return {"verdict": UNCHECKED}, str(exc)
        data = checked(data, fmu_dir, str(path))
        certificate = data.get("certificate") or {}
        failing = [c["name"] for c in certificate.get("conditions", []) if c["verdict"] == "fails"]
        return {**values, **result_columns(data)}, certificate.get("reason") or ", ".join(failing[:3]) or None


def open_study(path: str | Path) -> StudyDirectory:
    """ResultError unless `path` is the output directory of `fatigue-opt sweep`."""
    path = Path(path)
    try:
        description = json.loads((path / DESCRIPTION).read_text(encoding="utf-8"))
        table = read_table(path)
    except FileNotFoundError as exc:
        raise ResultError(f"{path}: not a study directory of fatigue-opt sweep (no {Path(exc.filename).name})") from None
    except (OSError, ValueError) as exc:
        raise ResultError(f"{path}: cannot read the study: {exc}") from None
    return StudyDirectory(path, description, table)
