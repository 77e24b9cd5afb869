"""The table of a study: one row per point (Parquet via pyarrow, and CSV), and its Pareto fronts.

Columns: index, name, hash, the varied keys (as the study names them), J, status, verdict
(of the certificate), the metrics (effort: a, b, c and their ratios), final_X for each final
state X, iterations, warm_start (the point started from), cold_after_warm (the point whose warm
start was not certified, so the point was solved again from the cold start), time (s, on the
worker, both solves), worker,
error (of a failed point), fmu_sha256.
"""
from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pandas as pd

from fatigue_opt.results import write_atomic

TABLE = "table"


def row_of(point, record: dict, fmu_sha256: str, study) -> dict:
    row = {"index": point.index, "name": point.problem.name, "hash": point.hash, **point.values,
           "J": None, "status": "error", "verdict": None}
    if record["ok"]:
        row.update(result_columns(record["data"]))
    row.update(warm_start=record.get("warm_start"), cold_after_warm=record.get("cold_after_warm"), time=record["time"], worker=record["worker"],
               error=record.get("error"), fmu_sha256=fmu_sha256)
    return row


def result_columns(data: dict) -> dict:
    """The columns a point's result gives: J, status, the verdict of its certificate, the
    metrics, final_X, iterations."""
    return {"J": data["objective"], "status": data["status"],
            "verdict": (data.get("certificate") or {}).get("verdict"),
            **{k: v for k, v in (data.get("metrics") or {}).items() if not isinstance(v, dict)},
            **{f"final_{k}": v for k, v in data["final_state"].items()},
            "iterations": data["solver"].get("iterations")}


def read_rows(study, out: Path) -> pd.DataFrame:
    from fatigue_opt.sweep.run import point_dir

    rows = []
    for point in study.points:
        path = point_dir(out, point) / "row.json"
        if path.is_file():
            try:
                rows.append(json.loads(path.read_text(encoding="utf-8")))
            except ValueError:
                continue
    frame = pd.DataFrame(rows)
    if not frame.empty:
        frame = frame.sort_values("index").reset_index(drop=True)
    return frame


def write_table(study, out: Path) -> pd.DataFrame:
    """DIR/table.parquet and DIR/table.csv from the points written so far (each atomically)."""
    out = Path(out)
    frame = read_rows(study, out)
    partial = out / f".{TABLE}.parquet.partial"
    frame.to_parquet(partial, engine="pyarrow", index=False)
    os.replace(partial, out / f"{TABLE}.parquet")
    write_atomic(out / f"{TABLE}.csv", frame.to_csv(index=False))
    return frame


def read_table(out: Path) -> pd.DataFrame:
    return pd.read_parquet(Path(out) / f"{TABLE}.parquet", engine="pyarrow")


def non_dominated(values: np.ndarray, senses: list[str]) -> np.ndarray:
    """Boolean mask of the rows of `values` (points x criteria) that no other row dominates:
    none at least as good in every criterion ("max" or "min") and better in one."""
    x = np.asarray(values, float) * np.array([-1.0 if s == "max" else 1.0 for s in senses])  # all minimized
    better_or_equal = (x[:, None, :] <= x[None, :, :]).all(axis=2)  # [j, i]: j at least as good as i
    strictly = (x[:, None, :] < x[None, :, :]).any(axis=2)
    dominated = (better_or_equal & strictly).any(axis=0)
    return ~dominated


def pareto_front(frame: pd.DataFrame, criteria) -> pd.DataFrame:
    """The certified points of the table that are non-dominated over `criteria` ((column, sense)),
    sorted by the first criterion."""
    missing = [c for c, _ in criteria if c not in frame.columns]
    if missing:
        raise KeyError(f"the table has no column {missing[0]!r} (columns: {', '.join(frame.columns)})")
    good = frame[frame["verdict"] == "holds"].dropna(subset=[c for c, _ in criteria])
    if good.empty:
        return good
    mask = non_dominated(good[[c for c, _ in criteria]].to_numpy(float), [s for _, s in criteria])
    return good[mask].sort_values(criteria[0][0])
