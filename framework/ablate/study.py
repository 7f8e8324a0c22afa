"""Study files and their grid: load and validate a study, expand it into one mission per point."""

from __future__ import annotations

import copy
import difflib
import glob
import hashlib
import itertools
import json
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from covplan.errors import MissionError
from covplan.mission import Mission, load_mission
from covplan.registry import Registry
from covplan.yamlfile import field_path, line_at, located_error, read_yaml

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
        parts = [f"{k}={show_value(v)}" for k, v in self.axes.items()]
        return ", ".join([*parts, f"area={self.area}", f"seed={self.seed}"])


def show_value(v: Any) -> str:
    return v if isinstance(v, str) else json.dumps(v, sort_keys=True)


def _study_key_hint(loc: tuple) -> str:
    close = difflib.get_close_matches(str(loc[-1]), list(Study.model_fields), n=1)
    return (f"; did you mean '{close[0]}'?" if close else "") + f" (a study has: {', '.join(Study.model_fields)})"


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
        raise located_error(exc, lines, path, _study_key_hint) from None

    def fail(msg: str, loc: tuple) -> MissionError:
        return MissionError(msg, file=path, line=line_at(lines, loc), field=field_path(loc))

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
            raise fail(f"the {what} {show_value(v)} is listed twice", loc + (i,))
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
                    f"'{name}': {exc}", file=loaded.path, line=line_at(loaded.lines, (section, name)),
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
                line = line_at(loaded.lines, (section, name))
                return MissionError(msg, file=loaded.path, line=line, field=f"{section}.{name}")
    if fld.startswith("area") and loaded.study.areas is not None:
        return MissionError(msg, file=exc.file or loaded.path, line=exc.line or line_at(loaded.lines, ("areas",)),
                            field=fld or "areas")
    if exc.file:
        return MissionError(msg, file=exc.file, line=exc.line, field=exc.field)
    loc = _parse_field(fld) if fld else ()
    line = line_at(loaded.base_lines, loc) if loc and loc[:1] in loaded.base_lines else None
    return MissionError(msg, file=loaded.base_path, line=line, field=exc.field)
