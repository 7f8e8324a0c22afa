"""Ablation studies: a grid of missions (axes x areas x seeds), run in parallel, tabulated.

A study file names a base mission and the settings to vary::

    name: decomposition-vs-stitching
    base: ../demo.yaml                  # relative to the study file
    areas: [areas/*.geojson]            # optional; each feature of a collection is one area
    seeds: [1, 2, 3]
    overrides: {robot.coverage_width: 1.0}   # optional: fixed changes to the base mission
    axes:
      decomposition.plugin: [bcd, msa_ear_clip]
      stitching.plugin: [classic_tsp, modified_tsp]
    mode: plan                          # plan (offline) or run (closed loop)
    metrics: [path_length_m, turns, coverage_ratio, planning_time_s]

:func:`load_study` validates it (errors name file, line and field like mission errors),
:func:`expand_grid` turns it into one full mission per grid point, :func:`validate_grid` checks
every one with :func:`covplan.mission.load_mission` before anything runs, and :func:`run_study`
runs the grid on a local process pool or on Ray, writing one SQLite row per finished run
(``results.sqlite``, WAL, one commit per row) so that an interrupted study resumes where it
stopped. :func:`write_outputs` then writes ``results.csv``, ``summary.md`` and the figures.
"""

from __future__ import annotations

import copy
import csv
import difflib
import glob
import hashlib
import io
import itertools
import json
import math
import os
import sqlite3
import statistics
import sys
import time
import traceback
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from covplan.errors import CovplanError, MissionError
from covplan.mission import (
    Mission,
    _clean_loc,
    _field_path,
    _lookup,
    load_mission,
    read_yaml,
)
from covplan.registry import Registry

#: what a study reports when it names no ``metrics``
DEFAULT_METRICS = ["path_length_m", "turns", "coverage_ratio", "planning_time_s"]
#: metrics where a larger value is better (every other metric: smaller is better)
HIGHER_IS_BETTER = frozenset({"coverage_ratio", "coverage", "final_coverage", "covered_ratio"})
#: relative difference below which a paired comparison is a tie
TIE_TOLERANCE = 1e-9

RESULTS_DB = "results.sqlite"
RegistryFactory = Callable[[], Registry]


# ----- the study file ------------------------------------------------------------------------


class Study(BaseModel):
    """A study file: the base mission, what to vary, and what to report."""

    model_config = ConfigDict(extra="forbid")

    name: str = Field(..., pattern=r"^[A-Za-z0-9_.\-]+$", description="also the default output folder")
    base: str = Field(..., description="the base mission file, relative to the study file")
    areas: list[str] | None = Field(
        None, description="globs of area files replacing the base area (each GeoJSON feature is one area)"
    )
    seeds: list[int] | None = Field(None, min_length=1, description="default: the base mission's seed")
    overrides: dict[str, Any] = Field(
        default_factory=dict, description="dotted mission paths -> a fixed value, set on the base mission"
    )
    axes: dict[str, list[Any]] = Field(
        default_factory=dict, description="dotted mission paths -> the values to try"
    )
    mode: Literal["plan", "run"] = "plan"
    metrics: list[str] = Field(default_factory=lambda: list(DEFAULT_METRICS), min_length=1)

    @field_validator("areas", mode="before")
    @classmethod
    def _one_glob(cls, v: Any) -> Any:
        return [v] if isinstance(v, str) else v

    @field_validator("axes", "overrides", mode="before")
    @classmethod
    def _no_null_axes(cls, v: Any) -> Any:
        return {} if v is None else v


@dataclass
class AreaChoice:
    """One area of the study: its id and the mission ``area`` mapping selecting it."""

    id: str
    spec: dict[str, Any]
    portable: dict[str, Any]


@dataclass
class LoadedStudy:
    """A validated study with its base mission and areas resolved."""

    study: Study
    path: Path
    lines: dict[tuple, int]
    base_path: Path
    base: dict[str, Any]
    base_lines: dict[tuple, int]
    areas: list[AreaChoice]
    seeds: list[int]

    @property
    def dir(self) -> Path:
        return self.path.parent

    @property
    def axis_names(self) -> list[str]:
        return list(self.study.axes)

    def default_out_dir(self) -> Path:
        """The folder next to the study file named after the study."""
        return self.dir / self.study.name


@dataclass
class GridPoint:
    """One run of the study: a full mission dict and where it sits in the grid."""

    index: int
    axes: dict[str, Any]
    area: str
    seed: int
    mission: dict[str, Any]
    config_hash: str

    def describe(self) -> str:
        parts = [f"{k}={_show(v)}" for k, v in self.axes.items()]
        return ", ".join([*parts, f"area={self.area}", f"seed={self.seed}"])


def _show(v: Any) -> str:
    return v if isinstance(v, str) else json.dumps(v, sort_keys=True)


def _study_error(exc: ValidationError, data: dict[str, Any], lines: dict[tuple, int], path: Path) -> MissionError:
    err = exc.errors()[0]
    loc = _clean_loc(tuple(err["loc"]))
    msg = err["msg"]
    if err["type"] == "extra_forbidden":
        close = difflib.get_close_matches(str(loc[-1]), list(Study.model_fields), n=1)
        msg = f"unknown key '{loc[-1]}'" + (f"; did you mean '{close[0]}'?" if close else "")
        msg += f" (a study has: {', '.join(Study.model_fields)})"
    elif err["type"] == "missing":
        msg = "this required key is missing"
    more = f" ({len(exc.errors()) - 1} more problem(s) after this one)" if len(exc.errors()) > 1 else ""
    return MissionError(msg + more, file=path, line=_lookup(lines, loc), field=_field_path(loc) or None)


def load_study(path: str | Path) -> LoadedStudy:
    """Read and validate a study file, its base mission and its area files.

    :raises MissionError: naming the file, the YAML line and the field.
    """
    path = Path(path)
    data, lines = read_yaml(path)
    if not isinstance(data, dict):
        raise MissionError("a study file must be a YAML mapping (key: value)", file=path, line=1)
    try:
        study = Study.model_validate(data)
    except ValidationError as exc:
        raise _study_error(exc, data, lines, path) from None

    def fail(msg: str, loc: tuple) -> MissionError:
        return MissionError(msg, file=path, line=_lookup(lines, loc), field=_field_path(loc))

    _check_axes(study, fail)
    _check_unique(study.seeds or [], ("seeds",), fail, "seed")
    _check_unique(study.metrics, ("metrics",), fail, "metric")

    base_path = Path(study.base).expanduser()
    if not base_path.is_absolute():
        base_path = path.parent / base_path
    if not base_path.is_file():
        raise fail(f"the base mission {base_path} does not exist", ("base",))
    base, base_lines = read_yaml(base_path)
    if not isinstance(base, dict):
        raise MissionError("a mission file must be a YAML mapping (key: value)", file=base_path, line=1)
    base = _absolute_files(copy.deepcopy(base), base_path.parent)
    if study.areas is not None:
        areas = _study_areas(study.areas, path, fail)
    else:
        areas = [_base_area(base, base_path, path.parent)]
    seeds = list(study.seeds) if study.seeds is not None else [int(base.get("seed", 0) or 0)]
    return LoadedStudy(study, path.resolve(), lines, base_path.resolve(), base, base_lines, areas, seeds)


def _check_unique(values: list[Any], loc: tuple, fail, what: str) -> None:
    seen: set[str] = set()
    for i, v in enumerate(values):
        key = json.dumps(v, sort_keys=True)
        if key in seen:
            raise fail(f"the {what} {_show(v)} is listed twice", loc + (i,))
        seen.add(key)


def _check_path(study: Study, name: str, loc: tuple, fail, what: str) -> None:
    top = set(Mission.model_fields)
    parts = name.split(".")
    if not name or any(not p for p in parts):
        raise fail(f"'{name}' is not a dotted mission path (e.g. decomposition.plugin)", loc)
    if parts[0] not in top:
        close = difflib.get_close_matches(parts[0], sorted(top), n=1)
        hint = f"; did you mean '{close[0]}'?" if close else ""
        raise fail(f"'{parts[0]}' is not a mission key{hint} (mission keys: {', '.join(sorted(top))})", loc)
    if name in ("name", "seed"):
        raise fail(f"'{name}' cannot be {what}" + (" (list seeds under 'seeds')" if name == "seed" else ""), loc)
    area_keys = {"area", *(f"area.{k}" for k in _AREA_SOURCE_KEYS)}
    if study.areas is not None and name in area_keys:
        raise fail(f"'{name}' conflicts with 'areas', which already chooses the area", loc)


def _overlap(a: str, b: str) -> bool:
    return a == b or a.startswith(b + ".") or b.startswith(a + ".")


def _check_axes(study: Study, fail) -> None:
    names = list(study.axes)
    for name in study.overrides:
        _check_path(study, name, ("overrides", name), fail, "overridden")
        for other in study.overrides:
            if other != name and _overlap(name, other):
                raise fail(f"the overrides '{name}' and '{other}' overlap: set one or the other", ("overrides", name))
    for name, values in study.axes.items():
        loc = ("axes", name)
        _check_path(study, name, loc, fail, "an axis")
        if not values:
            raise fail("an axis needs at least one value", loc)
        for other in names:
            if other != name and _overlap(name, other):
                raise fail(f"the axes '{name}' and '{other}' overlap: vary one or the other", loc)
        for other in study.overrides:
            if _overlap(name, other):
                raise fail(f"'{name}' is both an axis and an override ('{other}')", loc)
        _check_unique(values, loc, fail, "value")


def _absolute_files(base: dict[str, Any], base_dir: Path) -> dict[str, Any]:
    """Make the base mission's file references absolute, so grid points load from anywhere."""
    for holder in (base.get("area"), (base.get("robot") or {}).get("world") if isinstance(base.get("robot"), dict) else None):
        if isinstance(holder, dict) and isinstance(holder.get("file"), str):
            p = Path(holder["file"]).expanduser()
            holder["file"] = str(p if p.is_absolute() else (base_dir / p).resolve())
    return base


def _portable(path: str, root: Path) -> str:
    """``path`` relative to the study folder when below it (what the config hash sees)."""
    try:
        return os.path.relpath(path, root)
    except ValueError:
        return path


def _base_area(base: dict[str, Any], base_path: Path, root: Path) -> AreaChoice:
    area = base.get("area")
    if isinstance(area, dict) and isinstance(area.get("file"), str):
        stem = Path(area["file"]).stem
        ident = stem if area.get("feature") is None else f"{stem}:{area['feature']}"
        portable = dict(area, file=_portable(area["file"], root))
    else:
        ident = str(base.get("name") or base_path.stem)
        portable = area if isinstance(area, dict) else {}
    return AreaChoice(ident, area if isinstance(area, dict) else {}, portable)


_AREA_SOURCE_KEYS = ("polygon", "holes", "file", "feature")


def _study_areas(globs: list[str], study_path: Path, fail) -> list[AreaChoice]:
    from covplan.area import geojson_features

    root = study_path.parent
    files: list[Path] = []
    for i, pattern in enumerate(globs):
        full = Path(pattern).expanduser()
        full = full if full.is_absolute() else root / full
        matches = sorted(Path(m) for m in glob.glob(str(full), recursive=True) if Path(m).is_file())
        if not matches:
            raise fail(f"'{pattern}' matches no file (looked for {full})", ("areas", i))
        files.extend(m.resolve() for m in matches if m.resolve() not in files)
    raw: list[tuple[str, str, Path, int | str | None]] = []
    for f in files:
        if f.suffix.lower() in (".geojson", ".json"):
            feats = geojson_features(f.read_text(encoding="utf-8"), f)
            fids = [fid for fid, _ in feats]
            for i, fid in enumerate(fids):
                # select by index, unless some feature's id reads like this index (ids match first)
                ambiguous = str(i) in fids and fids.index(str(i)) != i
                raw.append((fid, f.stem, f, fid if ambiguous and fids.count(fid) == 1 else i))
        else:
            raw.append((f.stem, f.stem, f, None))
    counts: dict[str, int] = {}
    for fid, _, _, _ in raw:
        counts[fid] = counts.get(fid, 0) + 1
    out: list[AreaChoice] = []
    used: set[str] = set()
    for fid, stem, f, feature in raw:
        ident = fid if counts[fid] == 1 else f"{stem}:{fid}"
        if ident in used:
            ident = f"{stem}:{feature}"
        used.add(ident)
        spec: dict[str, Any] = {"file": str(f)}
        if feature is not None:
            spec["feature"] = feature
        out.append(AreaChoice(ident, spec, dict(spec, file=_portable(str(f), root))))
    return out


# ----- the grid --------------------------------------------------------------------------------


def _set_dotted(data: dict[str, Any], dotted: str, value: Any) -> None:
    parts = dotted.split(".")
    cur = data
    for depth, part in enumerate(parts[:-1]):
        nxt = cur.get(part)
        if nxt is None:
            nxt = {}
        elif isinstance(nxt, str) and depth == 0:
            nxt = {"plugin": nxt}  # stage shorthand: `stitching: in_order`
        elif not isinstance(nxt, dict):
            raise ValueError(f"'{'.'.join(parts[: depth + 1])}' is {nxt!r} in the base mission, not a mapping")
        else:
            nxt = dict(nxt)
        cur[part] = nxt
        cur = nxt
    cur[parts[-1]] = copy.deepcopy(value)


def config_hash(portable_mission: dict[str, Any], mode: str) -> str:
    """The identity of a grid point: a hash of its whole mission (paths relative to the study)."""
    blob = json.dumps({"mission": portable_mission, "mode": mode}, sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:20]


def expand_grid(loaded: LoadedStudy) -> list[GridPoint]:
    """Every axis combination x area x seed, as a full mission dict (not yet validated)."""
    st = loaded.study
    names = list(st.axes)
    points: list[GridPoint] = []
    combos = list(itertools.product(*(st.axes[n] for n in names))) if names else [()]
    for combo in combos:
        varied = dict(zip(names, combo, strict=True))
        for area in loaded.areas:
            for seed in loaded.seeds:
                runnable, portable = _point_missions(loaded, varied, area, seed)
                points.append(
                    GridPoint(len(points), varied, area.id, seed, runnable, config_hash(portable, st.mode))
                )
    return points


def _point_missions(
    loaded: LoadedStudy, varied: dict[str, Any], area: AreaChoice, seed: int
) -> tuple[dict[str, Any], dict[str, Any]]:
    out = []
    for area_spec in (area.spec, area.portable):
        m = copy.deepcopy(loaded.base)
        if loaded.study.areas is not None:
            old = m.get("area") if isinstance(m.get("area"), dict) else {}
            m["area"] = {**{k: v for k, v in old.items() if k not in _AREA_SOURCE_KEYS}, **area_spec}
        elif area_spec is area.portable and isinstance(m.get("area"), dict):
            m["area"] = copy.deepcopy(area.portable)
        m["seed"] = seed
        settings = [("overrides", k, v) for k, v in loaded.study.overrides.items()]
        settings += [("axes", k, v) for k, v in varied.items()]
        for section, name, value in settings:
            try:
                _set_dotted(m, name, value)
            except ValueError as exc:
                raise MissionError(
                    f"'{name}': {exc}", file=loaded.path, line=_lookup(loaded.lines, (section, name)),
                    field=f"{section}.{name}",
                ) from None
        out.append(m)
    return out[0], out[1]


def _parse_field(fieldpath: str) -> tuple:
    loc: list[Any] = []
    for part in fieldpath.replace("]", "").split("."):
        head, *idx = part.split("[")
        if head:
            loc.append(head)
        loc.extend(int(i) for i in idx if i.isdigit())
    return tuple(loc)


def validate_grid(loaded: LoadedStudy, points: list[GridPoint], registry: Registry | None = None) -> None:
    """Validate every grid point as a mission before anything runs.

    :raises MissionError: naming the grid point, and the study line (an axis, ``areas``) or the
        base mission line the problem comes from.
    """
    if registry is None:
        from covplan.plugins import default_registry

        registry = default_registry()
    for p in points:
        try:
            load_mission(p.mission, registry)
        except MissionError as exc:
            raise _point_error(loaded, p, len(points), exc) from None


def _point_error(loaded: LoadedStudy, p: GridPoint, total: int, exc: MissionError) -> MissionError:
    msg = f"grid point {p.index + 1}/{total} ({p.describe()}): {exc.message}"
    fld = exc.field or ""
    for section, names in (("axes", loaded.axis_names), ("overrides", list(loaded.study.overrides))):
        for name in names:
            if fld and (fld == name or fld.startswith((name + ".", name + "[")) or name.startswith(fld + ".")):
                line = _lookup(loaded.lines, (section, name))
                return MissionError(msg, file=loaded.path, line=line, field=f"{section}.{name}")
    if fld.startswith("area") and loaded.study.areas is not None:
        return MissionError(msg, file=exc.file or loaded.path, line=exc.line or _lookup(loaded.lines, ("areas",)),
                            field=fld or "areas")
    if exc.file:
        return MissionError(msg, file=exc.file, line=exc.line, field=exc.field)
    loc = _parse_field(fld) if fld else ()
    line = _lookup(loaded.base_lines, loc) if loc and loc[:1] in loaded.base_lines else None
    return MissionError(msg, file=loaded.base_path, line=line, field=exc.field)


# ----- the worker --------------------------------------------------------------------------------


_FACTORY: RegistryFactory | None = None
_REGISTRY: Registry | None = None


def _init_worker(factory: RegistryFactory | None) -> None:
    """Process-pool initializer: remember how this worker builds its plugin registry."""
    global _FACTORY, _REGISTRY
    _FACTORY, _REGISTRY = factory, None


def _worker_registry() -> Registry:
    global _REGISTRY
    if _REGISTRY is None:
        if _FACTORY is not None:
            _REGISTRY = _FACTORY()
        else:
            from covplan.plugins import default_registry

            _REGISTRY = default_registry()
    return _REGISTRY


def _plain_metrics(metrics: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in metrics.items():
        try:
            out[k] = float(v)
        except (TypeError, ValueError):
            out[k] = v if isinstance(v, str | type(None)) else str(v)
    return out


def _run_online(mission, plan, out_dir: Path | None, registry: Registry) -> dict[str, Any]:
    try:
        from covplan.online import run_online  # optional: mode `run` needs it
    except ImportError as exc:
        raise CovplanError(
            f"mode 'run' needs covplan.online.run_online, which this covplan does not have ({exc}); "
            "use mode: plan"
        ) from None
    import inspect

    kwargs: dict[str, Any] = {"figures": False}
    if "registry" in inspect.signature(run_online).parameters:
        kwargs["registry"] = registry
    result = run_online(mission, plan, out_dir, **kwargs)
    metrics = result if isinstance(result, dict) else getattr(result, "metrics", None)
    if not isinstance(metrics, dict):
        raise CovplanError(f"run_online returned {type(result).__name__} without a 'metrics' mapping")
    metrics = dict(metrics)
    if getattr(result, "stop_reason", None):
        metrics.setdefault("stop_reason", result.stop_reason)
    return metrics


def run_task(task: dict[str, Any]) -> dict[str, Any]:
    """Run one grid point (in a worker process): plan it, and in mode ``run`` run it online.

    Never raises for a failing run: the error is returned as ``status: failed``.
    """
    started = time.time()
    t0 = time.perf_counter()
    metrics: dict[str, Any] = {}
    error = None
    try:
        from covplan.planner import plan_mission

        registry = _worker_registry()
        mission = load_mission(task["mission"], registry)
        plan = plan_mission(mission, registry)
        metrics = dict(plan.metrics)
        if task["mode"] == "run":
            out_dir = Path(task["run_dir"]) if task.get("run_dir") else None
            online = _run_online(mission, plan, out_dir, registry)
            for k in set(online) & set(metrics):  # the closed loop's figure wins; keep the plan's too
                metrics[f"plan_{k}"] = metrics[k]
            metrics.update(online)
    except CovplanError as exc:
        error = f"{type(exc).__name__}: {exc}"
    except Exception as exc:  # noqa: BLE001 - a failing run is a result, not the study's end
        tb = traceback.format_exception(exc)
        error = f"{type(exc).__name__}: {exc}\n" + "".join(tb[-6:]).rstrip()
    return {
        "config_hash": task["config_hash"],
        "status": "failed" if error else "ok",
        "error": error,
        "metrics": _plain_metrics(metrics) if not error else {},
        "started_at": started,
        "finished_at": time.time(),
        "run_s": time.perf_counter() - t0,
        "worker": f"{os.uname().nodename}:{os.getpid()}",
    }


def _ray_task(task: dict[str, Any], factory: RegistryFactory | None) -> dict[str, Any]:
    if _FACTORY is not factory:
        _init_worker(factory)
    return run_task(task)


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


# ----- running a study ---------------------------------------------------------------------------


@dataclass
class StudyResult:
    """What :func:`run_study` did."""

    out_dir: Path
    db_path: Path
    total: int
    skipped: int
    ran: int
    ok: int
    failed: int
    wall_s: float
    outputs: list[Path] = field(default_factory=list)
    stale_rows: int = 0
    exec_s: float = 0.0  #: wall time spent running the grid (no validation, no outputs)
    run_s: float = 0.0  #: the sum of the runs' own times in the workers


def default_workers() -> int:
    """The cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


class _Progress:
    """A tqdm bar on a terminal, plain log lines otherwise (or nothing)."""

    def __init__(self, total: int, desc: str, style: str, stream=None) -> None:
        self.stream = stream or sys.stderr
        if style == "auto":
            style = "bar" if getattr(self.stream, "isatty", lambda: False)() else "log"
        self.style = style
        self.total = total
        self.done = self.ok = self.failed = 0
        self.t0 = time.perf_counter()
        self._last_log = -math.inf
        self.bar = None
        if style == "bar":
            from tqdm import tqdm

            self.bar = tqdm(total=total, desc=desc, unit="run", file=self.stream, dynamic_ncols=True)

    def log(self, text: str) -> None:
        if self.bar is not None:
            self.bar.write(text, file=self.stream)
        elif self.style != "none":
            print(text, file=self.stream, flush=True)

    def update(self, point: GridPoint, result: dict[str, Any]) -> None:
        self.done += 1
        if result["status"] == "ok":
            self.ok += 1
        else:
            self.failed += 1
            first = (result.get("error") or "").splitlines()[0][:300] if result.get("error") else ""
            self.log(f"ablate: FAILED point {point.index + 1} ({point.describe()}): {first}")
        if self.bar is not None:
            self.bar.set_postfix(ok=self.ok, failed=self.failed, refresh=False)
            self.bar.update(1)
            return
        now = time.perf_counter()
        if self.style == "log" and (now - self._last_log >= 2.0 or self.done == self.total):
            self._last_log = now
            el = now - self.t0
            rate = self.done / el if el > 0 else 0.0
            eta = (self.total - self.done) / rate if rate > 0 else math.inf
            self.log(
                f"ablate: {self.done}/{self.total} done (ok {self.ok}, failed {self.failed}), "
                f"{rate:.2f} runs/s, elapsed {_hms(el)}, ETA {_hms(eta)}"
            )

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _hms(s: float) -> str:
    if not math.isfinite(s):
        return "?"
    s = int(round(s))
    return f"{s // 3600:d}:{s // 60 % 60:02d}:{s % 60:02d}"


def run_study(
    study: str | Path | LoadedStudy,
    out_dir: str | Path | None = None,
    *,
    executor: Literal["local", "ray"] = "local",
    workers: int | None = None,
    resume: bool = False,
    retry_failed: bool = False,
    overwrite: bool = False,
    ray_address: str | None = None,
    registry_factory: RegistryFactory | None = None,
    progress: str = "auto",
    figures: bool = True,
    stream=None,
) -> StudyResult:
    """Validate the whole grid, run what is not done yet, record each run as it ends, write outputs.

    :param registry_factory: a picklable, module-level function building the plugin registry in
        each worker (default: the installed plugins).
    :param progress: ``auto`` (a bar on a terminal, log lines otherwise), ``bar``, ``log``, ``none``.
    :raises MissionError: for an invalid study or grid point (nothing has run then).
    """
    t_start = time.perf_counter()
    loaded = study if isinstance(study, LoadedStudy) else load_study(study)
    out = Path(out_dir) if out_dir is not None else loaded.default_out_dir()
    points = expand_grid(loaded)
    registry = registry_factory() if registry_factory is not None else None
    validate_grid(loaded, points, registry)
    resume = resume or retry_failed
    db_path = out / RESULTS_DB
    with ResultsDB(db_path) as db:
        done = db.statuses()
        if done and not resume:
            if not overwrite:
                raise CovplanError(
                    f"{db_path} already holds {len(done)} result(s); use --resume to continue the study "
                    "(--retry-failed to re-run failed runs too) or --overwrite to start over"
                )
            db.clear()
            done = {}
        db.set_meta(study=loaded.study.name, study_file=str(loaded.path), base=str(loaded.base_path),
                    axes=loaded.axis_names, mode=loaded.study.mode, points=len(points))
        todo = [
            p for p in points
            if p.config_hash not in done or (retry_failed and done[p.config_hash] == "failed")
        ]
        prog = _Progress(len(todo), loaded.study.name, progress, stream)
        prog.log(
            f"ablate: {loaded.study.name}: {_plural(len(points), 'grid point')} "
            f"({_plural(max(1, len(points) // max(1, len(loaded.areas) * len(loaded.seeds))), 'combination')} x "
            f"{_plural(len(loaded.areas), 'area')} x {_plural(len(loaded.seeds), 'seed')}), "
            f"{len(points) - len(todo)} already done, "
            f"{len(todo)} to run on {executor}"
        )
        mode = loaded.study.mode
        tasks = [_task(p, mode, out) for p in todo]
        by_hash = {p.config_hash: p for p in todo}
        warned = False

        def on_result(result: dict[str, Any], elapsed: float | None) -> None:
            nonlocal warned
            p = by_hash[result["config_hash"]]
            db.record(p, mode, result, elapsed)
            prog.update(p, result)
            if not warned and result["status"] == "ok":
                warned = True
                missing = [m for m in loaded.study.metrics if m not in result["metrics"]]
                if missing:
                    prog.log(
                        f"ablate: warning: metric(s) {', '.join(missing)} not produced by the runs "
                        f"(they have: {', '.join(sorted(result['metrics']))})"
                    )

        t_exec = time.perf_counter()
        try:
            if tasks:
                if executor == "local":
                    _execute_local(tasks, workers or default_workers(), registry_factory, on_result)
                elif executor == "ray":
                    _execute_ray(tasks, workers, ray_address, registry_factory, on_result)
                else:
                    raise CovplanError(f"unknown executor '{executor}' (use local or ray)")
        finally:
            prog.close()
        exec_s = time.perf_counter() - t_exec
        rows = db.rows()
    current = {p.config_hash for p in points}
    res_rows = [rows[p.config_hash] for p in points if p.config_hash in rows]
    outputs = write_outputs(out, loaded, points, rows, figures=figures)
    return StudyResult(
        out_dir=out,
        db_path=db_path,
        total=len(points),
        skipped=len(points) - len(todo),
        ran=len(todo),
        ok=sum(r["status"] == "ok" for r in res_rows),
        failed=sum(r["status"] == "failed" for r in res_rows),
        wall_s=time.perf_counter() - t_start,
        outputs=outputs,
        stale_rows=sum(h not in current for h in rows),
        exec_s=exec_s,
        run_s=sum(rows[t["config_hash"]]["run_s"] or 0.0 for t in tasks if t["config_hash"] in rows),
    )


def _task(p: GridPoint, mode: str, out: Path) -> dict[str, Any]:
    task = {"config_hash": p.config_hash, "mission": p.mission, "mode": mode}
    if mode == "run":
        task["run_dir"] = str((out / "runs" / p.config_hash).resolve())
    return task


def _died(task: dict[str, Any], what: str) -> dict[str, Any]:
    now = time.time()
    return {
        "config_hash": task["config_hash"], "status": "failed", "metrics": {},
        "error": f"{what}; re-run it with --resume --retry-failed",
        "started_at": None, "finished_at": now, "run_s": None, "worker": None,
    }


def _execute_local(
    tasks: list[dict[str, Any]],
    workers: int,
    factory: RegistryFactory | None,
    on_result: Callable[[dict[str, Any], float | None], None],
) -> None:
    """A process pool; at most 2 x workers runs submitted at a time (what a kill can lose)."""
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    import covplan.planner  # noqa: F401 - forked workers then run the driver's code, loaded once

    queue: Iterator[dict[str, Any]] = iter(tasks)
    window = 2 * workers
    exhausted = False
    while not exhausted:
        pool = ProcessPoolExecutor(max_workers=workers, initializer=_init_worker, initargs=(factory,))
        inflight: dict[Any, tuple[dict[str, Any], float]] = {}
        broken = False
        try:
            while True:
                while not broken and len(inflight) < window:
                    task = next(queue, None)
                    if task is None:
                        break
                    inflight[pool.submit(run_task, task)] = (task, time.perf_counter())
                if not inflight:
                    exhausted = True
                    break
                finished, _ = wait(inflight, return_when=FIRST_COMPLETED)
                for fut in finished:
                    task, t_sub = inflight.pop(fut)
                    try:
                        result = fut.result()
                    except BrokenProcessPool:
                        broken = True
                        result = _died(task, "the worker process died while this run was in flight "
                                             "(a crash, out of memory, or killed)")
                    except Exception as exc:  # noqa: BLE001 - e.g. a mission that does not pickle
                        result = _died(task, f"the executor failed: {type(exc).__name__}: {exc}")
                    on_result(result, time.perf_counter() - t_sub)
                if broken and not inflight:
                    break  # a fresh pool for the rest
        except BaseException:
            pool.shutdown(wait=False, cancel_futures=True)
            raise
        pool.shutdown(wait=True)


def _execute_ray(
    tasks: list[dict[str, Any]],
    workers: int | None,
    address: str | None,
    factory: RegistryFactory | None,
    on_result: Callable[[dict[str, Any], float | None], None],
) -> None:
    """The same tasks as Ray remote functions; results are recorded as they complete."""
    try:
        import ray
    except ImportError:
        raise CovplanError(
            "the ray executor needs Ray, which is not installed: pip install 'covplan-slam[ray]' "
            "(or use --executor local)"
        ) from None
    address = address or os.environ.get("RAY_ADDRESS") or None
    started_here = not ray.is_initialized()
    if started_here:
        kwargs: dict[str, Any] = {"address": address, "log_to_driver": False, "include_dashboard": False}
        if address is None and workers:
            kwargs["num_cpus"] = workers
        ray.init(**kwargs)
    try:
        remote = ray.remote(num_cpus=1, max_retries=0)(_ray_task)
        factory_ref = ray.put(factory)
        queue = iter(tasks)
        cap = 4 * int(ray.cluster_resources().get("CPU", workers or 1))
        inflight: dict[Any, tuple[dict[str, Any], float]] = {}
        while True:
            while len(inflight) < cap:
                task = next(queue, None)
                if task is None:
                    break
                inflight[remote.remote(task, factory_ref)] = (task, time.perf_counter())
            if not inflight:
                break
            ready, _ = ray.wait(list(inflight), num_returns=1)
            for ref in ready:
                task, t_sub = inflight.pop(ref)
                try:
                    result = ray.get(ref)
                except Exception as exc:  # noqa: BLE001 - a lost worker is a failed run
                    result = _died(task, f"Ray could not run this point: {type(exc).__name__}: {exc}")
                on_result(result, time.perf_counter() - t_sub)
    finally:
        if started_here:
            ray.shutdown()


# ----- outputs -----------------------------------------------------------------------------------


def _metric_names(loaded: LoadedStudy, rows: Iterable[dict[str, Any]]) -> list[str]:
    names = list(loaded.study.metrics)
    extra = sorted({k for r in rows for k in r["metrics"]} - set(names))
    return names + extra


def _cell(v: Any) -> Any:
    if v is None:
        return ""
    if isinstance(v, dict | list):
        return json.dumps(v, sort_keys=True)
    return v


def results_table(
    loaded: LoadedStudy, points: list[GridPoint], rows: dict[str, dict[str, Any]]
) -> tuple[list[str], list[list[Any]]]:
    """The tidy table: area, seed, one column per axis, every metric, status, error."""
    have = [rows[p.config_hash] for p in points if p.config_hash in rows]
    metrics = _metric_names(loaded, have)
    header = ["area", "seed", *loaded.axis_names, *metrics, "status", "error"]
    table = []
    for p in points:
        r = rows.get(p.config_hash)
        if r is None:
            continue
        table.append([
            p.area, p.seed, *(_cell(p.axes[a]) for a in loaded.axis_names),
            *(_cell(r["metrics"].get(m)) for m in metrics), r["status"], r["error"] or "",
        ])
    return header, table


def _stats(values: list[float]) -> tuple[float, float, float, float]:
    return statistics.fmean(values), statistics.median(values), min(values), max(values)


def _fmt(v: float | None) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    if isinstance(v, float) and math.isinf(v):
        return "inf" if v > 0 else "-inf"
    a = abs(v)
    if a != 0 and (a >= 1e6 or a < 1e-3):
        return f"{v:.3e}"
    return f"{v:.4g}" if a < 1 else f"{v:.4f}".rstrip("0").rstrip(".") if a < 100 else f"{v:.1f}"


def _num(v: Any) -> float | None:
    if isinstance(v, bool) or not isinstance(v, int | float) or v is None:
        return None
    return float(v) if math.isfinite(v) else None


def _key(v: Any) -> str:
    return json.dumps(v, sort_keys=True)


@dataclass
class PairStats:
    """One metric of one pairwise comparison ``b`` vs ``a`` (b better = a win)."""

    axis: str
    a: Any
    b: Any
    metric: str
    pairs: int
    wins: int
    ties: int
    losses: int
    median_ratio: float | None


def paired_comparisons(
    loaded: LoadedStudy, points: list[GridPoint], rows: dict[str, dict[str, Any]], metrics: list[str]
) -> list[PairStats]:
    """For each axis with two or more values and each pair (earlier ``a``, later ``b``) of them:
    runs paired on (area, seed, the other axes), both ok; wins/ties/losses of ``b`` and the
    median of b/a per metric. Larger is better for :data:`HIGHER_IS_BETTER`, smaller otherwise."""
    ok = {p.config_hash: (p, rows[p.config_hash]) for p in points
          if p.config_hash in rows and rows[p.config_hash]["status"] == "ok"}
    out: list[PairStats] = []
    for axis, values in loaded.study.axes.items():
        if len(values) < 2:
            continue
        others = [n for n in loaded.axis_names if n != axis]
        index: dict[tuple, dict[str, Any]] = {}
        for p, r in ok.values():
            k = (p.area, p.seed, *(_key(p.axes[o]) for o in others))
            index.setdefault(k, {})[_key(p.axes[axis])] = r["metrics"]
        for i, j in itertools.combinations(range(len(values)), 2):
            a, b = values[i], values[j]
            ka, kb = _key(a), _key(b)
            matched = [(g[ka], g[kb]) for g in index.values() if ka in g and kb in g]
            for m in metrics:
                wins = ties = losses = n = 0
                ratios = []
                for ma, mb in matched:
                    va, vb = _num(ma.get(m)), _num(mb.get(m))
                    if va is None or vb is None:
                        continue
                    n += 1
                    if abs(vb - va) <= TIE_TOLERANCE * max(abs(va), abs(vb), 1e-300):
                        ties += 1
                    elif (vb > va) == (m in HIGHER_IS_BETTER):
                        wins += 1
                    else:
                        losses += 1
                    if va != 0:
                        ratios.append(vb / va)
                    elif vb == 0:
                        ratios.append(1.0)
                med = statistics.median(ratios) if ratios else None
                out.append(PairStats(axis, a, b, m, n, wins, ties, losses, med))
    return out


def summary_markdown(loaded: LoadedStudy, points: list[GridPoint], rows: dict[str, dict[str, Any]]) -> str:
    """``summary.md``: per axis combination statistics of each metric, then the paired comparisons."""
    st = loaded.study
    have = [(p, rows[p.config_hash]) for p in points if p.config_hash in rows]
    n_ok = sum(r["status"] == "ok" for _, r in have)
    n_failed = sum(r["status"] == "failed" for _, r in have)
    names = loaded.axis_names
    buf = io.StringIO()
    w = buf.write
    w(f"# Study `{st.name}`\n\n")
    w(f"- base mission: `{loaded.base_path}`\n- mode: {st.mode}\n")
    if st.overrides:
        w(f"- overrides: {', '.join(f'`{k}` = {_show(v)}' for k, v in st.overrides.items())}\n")
    w(f"- axes: {', '.join(f'`{n}` ({len(v)})' for n, v in st.axes.items()) or 'none'}\n")
    w(f"- areas: {len(loaded.areas)}, seeds: {', '.join(map(str, loaded.seeds))}\n")
    w(f"- grid points: {len(points)}; recorded: {len(have)} (ok {n_ok}, failed {n_failed})"
      f"{'; missing: ' + str(len(points) - len(have)) if len(have) < len(points) else ''}\n\n")
    metrics = list(st.metrics)
    ok_rows = [(p, r) for p, r in have if r["status"] == "ok"]
    missing = [m for m in metrics if ok_rows and not any(_num(r["metrics"].get(m)) is not None for _, r in ok_rows)]
    if missing:
        w(f"> metric(s) not produced by any run: {', '.join(missing)}\n\n")
    w("## Per axis combination\n\nStatistics across areas and seeds, over the runs that succeeded.\n\n")
    combos: dict[str, tuple[dict[str, Any], list[dict[str, Any]], int]] = {}
    for p, r in have:
        k = _key([p.axes[n] for n in names])
        entry = combos.setdefault(k, (p.axes, [], 0))
        if r["status"] == "ok":
            entry[1].append(r["metrics"])
        else:
            combos[k] = (entry[0], entry[1], entry[2] + 1)
    for m in metrics:
        w(f"### `{m}`\n\n")
        w("| " + " | ".join([*(f"`{n}`" for n in names), "n", "failed", "mean", "median", "min", "max"]) + " |\n")
        w("|" + "---|" * (len(names) + 6) + "\n")
        for axes, ms, nfail in combos.values():
            vals = [v for v in (_num(x.get(m)) for x in ms) if v is not None]
            stats = [_fmt(s) for s in _stats(vals)] if vals else ["-"] * 4
            w("| " + " | ".join([*(str(_show(axes[n])) for n in names), str(len(vals)), str(nfail), *stats]) + " |\n")
        w("\n")
    pairs = paired_comparisons(loaded, points, rows, metrics)
    if pairs:
        w("## Paired comparisons\n\n")
        w("Runs paired on (area, seed, the other axes), both ok. A *win* means the second value did "
          f"better (larger for {', '.join(sorted(HIGHER_IS_BETTER & set(metrics))) or 'no metric here'}, "
          "smaller otherwise); *ratio* is the median of second / first.\n\n")
        for (axis, _, _), group in itertools.groupby(pairs, key=lambda ps: (ps.axis, _key(ps.a), _key(ps.b))):
            group = list(group)
            w(f"### `{axis}`: {_show(group[0].b)} vs {_show(group[0].a)}\n\n")
            w("| metric | pairs | wins | ties | losses | median ratio |\n|---|---|---|---|---|---|\n")
            for ps in group:
                w(f"| `{ps.metric}` | {ps.pairs} | {ps.wins} | {ps.ties} | {ps.losses} | {_fmt(ps.median_ratio)} |\n")
            w("\n")
    failed = [(p, r) for p, r in have if r["status"] == "failed"]
    if failed:
        w(f"## Failed runs ({len(failed)})\n\n")
        for p, r in failed[:50]:
            first = (r["error"] or "").splitlines()[0] if r["error"] else ""
            w(f"- point {p.index + 1} ({p.describe()}): {first}\n")
        if len(failed) > 50:
            w(f"- ... and {len(failed) - 50} more (see results.csv)\n")
        w("\n")
    return buf.getvalue()


def write_figures(
    out: Path, loaded: LoadedStudy, points: list[GridPoint], rows: dict[str, dict[str, Any]]
) -> list[Path]:
    """A box plot per metric across each varied axis, and length ratio vs vertex count."""
    from matplotlib.figure import Figure

    fig_dir = out / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    ok = [(p, rows[p.config_hash]["metrics"]) for p in points
          if p.config_hash in rows and rows[p.config_hash]["status"] == "ok"]
    written: list[Path] = []
    if not ok:
        return written
    names = [n for n in loaded.axis_names if len(loaded.study.axes[n]) > 1] or loaded.axis_names
    for m in loaded.study.metrics:
        if not any(_num(x.get(m)) is not None for _, x in ok):
            continue
        panels = names or [None]
        fig = Figure(figsize=(max(4.5, 4.0 * len(panels)), 4.2), dpi=110)
        for k, axis in enumerate(panels):
            ax = fig.add_subplot(1, len(panels), k + 1)
            values = loaded.study.axes[axis] if axis else [None]
            data, labels = [], []
            for v in values:
                vals = [y for p, x in ok if axis is None or _key(p.axes[axis]) == _key(v)
                        if (y := _num(x.get(m))) is not None]
                data.append(vals or [math.nan])
                label = "all" if axis is None else str(_show(v))
                labels.append(label if vals else f"{label}\n(no ok run)")
            ax.boxplot(data, tick_labels=labels, showmeans=True)
            ax.set_xlabel(axis or "")
            ax.set_ylabel(m)
            ax.grid(True, axis="y", alpha=0.3)
        fig.suptitle(f"{loaded.study.name}: {m}")
        fig.tight_layout()
        path = fig_dir / f"box_{_safe(m)}.png"
        fig.savefig(path)
        written.append(path)
    pts = [(p, _num(x.get("n_vertices")), _num(x.get("length_ratio"))) for p, x in ok]
    pts = [(p, xv, yv) for p, xv, yv in pts if xv is not None and yv is not None]
    if pts:
        fig = Figure(figsize=(6.5, 4.8), dpi=110)
        ax = fig.add_subplot(1, 1, 1)
        groups: dict[str, list[tuple[float, float]]] = {}
        for p, xv, yv in pts:
            label = ", ".join(f"{n}={_show(p.axes[n])}" for n in names) or "all"
            groups.setdefault(label, []).append((xv, yv))
        for label, xy in groups.items():
            ax.scatter([a for a, _ in xy], [b for _, b in xy], s=14, alpha=0.7, label=label)
        ax.set_xscale("log")
        ax.set_xlabel("vertices of the area (n_vertices)")
        ax.set_ylabel("length ratio (path / area-over-spacing bound)")
        ax.set_title(f"{loaded.study.name}: length ratio vs vertex count")
        ax.grid(True, alpha=0.3)
        if len(groups) > 1:
            ax.legend(fontsize=7)
        fig.tight_layout()
        path = fig_dir / "length_ratio_vs_vertices.png"
        fig.savefig(path)
        written.append(path)
    return written


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name)


def write_outputs(
    out: Path, loaded: LoadedStudy, points: list[GridPoint], rows: dict[str, dict[str, Any]], figures: bool = True
) -> list[Path]:
    """Write ``results.csv``, ``summary.md`` and (unless ``figures`` is False) the figures."""
    from covplan.outputs import atomic_write_text

    header, table = results_table(loaded, points, rows)
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(header)
    writer.writerows(table)
    atomic_write_text(out / "results.csv", buf.getvalue())
    atomic_write_text(out / "summary.md", summary_markdown(loaded, points, rows))
    written = [out / "results.csv", out / "summary.md"]
    if figures:
        written += write_figures(out, loaded, points, rows)
    return written


def report(study: str | Path | LoadedStudy, out_dir: str | Path | None = None, figures: bool = True) -> list[Path]:
    """Re-write the outputs of a study from its ``results.sqlite`` without running anything."""
    loaded = study if isinstance(study, LoadedStudy) else load_study(study)
    out = Path(out_dir) if out_dir is not None else loaded.default_out_dir()
    with ResultsDB(out / RESULTS_DB) as db:
        rows = db.rows()
    return write_outputs(out, loaded, expand_grid(loaded), rows, figures=figures)


def _plural(n: int, word: str) -> str:
    return f"{n} {word}" if n == 1 else f"{n} {word}s"
