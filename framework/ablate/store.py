"""The results database: one SQLite row per finished run (WAL, one commit per row)."""

from __future__ import annotations

import json
import math
import sqlite3
from pathlib import Path
from typing import Any

from covplan.ablate.study import GridPoint

# ----- the results database ----------------------------------------------------------------------


_SCHEMA = """
CREATE TABLE IF NOT EXISTS runs (
    config_hash TEXT PRIMARY KEY,
    point_index INTEGER NOT NULL,
    axes TEXT NOT NULL,          -- JSON: the varied values of this grid point
    area TEXT NOT NULL,
    seed INTEGER NOT NULL,
    mode TEXT NOT NULL,
    status TEXT NOT NULL CHECK (status IN ('ok', 'failed')),
    error TEXT,
    metrics TEXT NOT NULL,       -- JSON: every metric of the run
    started_at REAL,             -- unix time, in the worker
    finished_at REAL,
    run_s REAL,                  -- time spent in the worker
    elapsed_s REAL,              -- submit -> result, seen by the driver (includes queueing)
    worker TEXT,
    attempts INTEGER NOT NULL DEFAULT 1,
    mission TEXT NOT NULL        -- JSON: the full mission of the grid point
);
CREATE TABLE IF NOT EXISTS metrics (
    config_hash TEXT NOT NULL REFERENCES runs(config_hash) ON DELETE CASCADE,
    name TEXT NOT NULL,
    value REAL,
    PRIMARY KEY (config_hash, name)
) WITHOUT ROWID;
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT);
"""


def _finite(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


class ResultsDB:
    """``results.sqlite``: one row per grid point, committed as each run finishes (WAL mode)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        path.parent.mkdir(parents=True, exist_ok=True)
        self.con = sqlite3.connect(path, timeout=30)
        self.con.row_factory = sqlite3.Row
        self.con.execute("PRAGMA journal_mode=WAL")
        self.con.execute("PRAGMA synchronous=NORMAL")  # WAL + NORMAL: a killed process loses nothing
        self.con.execute("PRAGMA foreign_keys=ON")
        self.con.executescript(_SCHEMA)
        self.con.commit()

    def close(self) -> None:
        self.con.close()

    def __enter__(self) -> ResultsDB:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def set_meta(self, **items: Any) -> None:
        with self.con:
            self.con.executemany(
                "INSERT OR REPLACE INTO meta (key, value) VALUES (?, ?)",
                [(k, json.dumps(v, default=str)) for k, v in items.items()],
            )

    def statuses(self) -> dict[str, str]:
        return {r[0]: r[1] for r in self.con.execute("SELECT config_hash, status FROM runs")}

    def clear(self) -> None:
        with self.con:
            self.con.execute("DELETE FROM metrics")
            self.con.execute("DELETE FROM runs")

    def record(self, point: GridPoint, mode: str, result: dict[str, Any], elapsed_s: float | None) -> None:
        """Insert or replace the row of ``point`` and its metrics, in one committed transaction."""
        metrics = {k: _finite(v) for k, v in result.get("metrics", {}).items()}
        with self.con:
            self.con.execute(
                """INSERT INTO runs (config_hash, point_index, axes, area, seed, mode, status, error, metrics,
                       started_at, finished_at, run_s, elapsed_s, worker, attempts, mission)
                   VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, 1, ?)
                   ON CONFLICT(config_hash) DO UPDATE SET
                       point_index=excluded.point_index, axes=excluded.axes, area=excluded.area,
                       seed=excluded.seed, mode=excluded.mode, status=excluded.status, error=excluded.error,
                       metrics=excluded.metrics, started_at=excluded.started_at,
                       finished_at=excluded.finished_at, run_s=excluded.run_s, elapsed_s=excluded.elapsed_s,
                       worker=excluded.worker, attempts=runs.attempts + 1, mission=excluded.mission""",
                (
                    point.config_hash, point.index, json.dumps(point.axes, sort_keys=True), point.area,
                    point.seed, mode, result["status"], result.get("error"),
                    json.dumps(metrics, sort_keys=True), result.get("started_at"), result.get("finished_at"),
                    result.get("run_s"), elapsed_s, result.get("worker"), json.dumps(point.mission, sort_keys=True),
                ),
            )
            self.con.execute("DELETE FROM metrics WHERE config_hash = ?", (point.config_hash,))
            self.con.executemany(
                "INSERT INTO metrics (config_hash, name, value) VALUES (?, ?, ?)",
                [(point.config_hash, k, v) for k, v in metrics.items() if isinstance(v, float | int | type(None))],
            )

    def rows(self) -> dict[str, dict[str, Any]]:
        out = {}
        for r in self.con.execute("SELECT * FROM runs"):
            d = dict(r)
            d["metrics"] = json.loads(d["metrics"])
            d["axes"] = json.loads(d["axes"])
            out[d["config_hash"]] = d
        return out
