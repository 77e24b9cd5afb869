"""A study's output directory as the report and the desktop tool read it: DIR/study.json (what
was varied, the criteria, each point's directory), DIR/table.parquet, DIR/points/*/result.json."""
from __future__ import annotations

import json
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Callable

import pandas as pd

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
        """This study with each solved point's row taken from its result file and its certificate
        computed again (certify.trust): the table and the stored certificates are claims that
        anyone can edit. One point after the other; a line per point to `say`."""
        rows = self.table.to_dict("records")
        solved = [row for row in rows if row.get("status") != "error"]
        for k, row in enumerate(solved, start=1):
            columns, reason = self._rechecked_columns(int(row["index"]), fmu_dir)
            row.update(columns)
            say(f"{self.name}: point {int(row['index'])} re-checked ({k}/{len(solved)}): "
                f"certificate {row['verdict'] or 'none'}" + (f": {reason}" if reason else ""))
        return replace(self, table=pd.DataFrame(rows))

    def _rechecked_columns(self, index: int, fmu_dir: Path | None) -> tuple[dict, str | None]:
        """The table's columns of point `index` from its result file, and why it was not re-checked."""
        from fatigue_opt.certify.trust import UNCHECKED, checked
        from fatigue_opt.problems import problem_from_dict
        from fatigue_opt.sweep.study import problem_hash

        path = self.result_path(index)
        try:
            data = load_result(path)
        except ResultError as exc:
            return {"verdict": UNCHECKED}, str(exc)
        if problem_hash(problem_from_dict(data["problem"], str(path))) != self.description["points"][index]["hash"]:
            return {"verdict": UNCHECKED}, f"{path}: the result of another problem than the point's"
        data = checked(data, fmu_dir, str(path))
        return result_columns(data), (data.get("certificate") or {}).get("reason")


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
