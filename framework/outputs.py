"""Run outputs, a stable contract: mission.resolved.yaml, path.geojson, cells.geojson, metrics.json.

Every file is written atomically (temp file in the same directory, then rename).
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from datetime import datetime
from pathlib import Path
from typing import Any

import yaml
from shapely.geometry import mapping

from covplan.types import PassPattern, Plan


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` so that a crash leaves either the old file or the new one."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; give the file the usual mode
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def atomic_write_text(path: Path, text: str) -> None:
    """Write ``text`` (UTF-8) atomically; see :func:`atomic_write_bytes`."""
    atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_json(path: Path, data: Any) -> None:
    atomic_write_text(path, json.dumps(_finite(data), indent=2, sort_keys=True) + "\n")


def _finite(x: Any) -> Any:
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_finite(v) for v in x]
    return x


def default_run_dir(name: str, root: Path = Path("runs")) -> Path:
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S-%f")
    return root / f"{name}-{stamp}"


def path_feature_collection(plan: Plan) -> dict[str, Any]:
    path = plan.path
    features = [
        {
            "type": "Feature",
            "properties": {"role": "path", "length_m": plan.metrics.get("path_length_m")},
            "geometry": {"type": "LineString", "coordinates": path.tolist()},
        },
        {
            "type": "Feature",
            "properties": {"role": "start"},
            "geometry": {"type": "Point", "coordinates": plan.start.tolist()},
        },
    ]
    for i, seg in enumerate(plan.segments):
        features.append(
            {
                "type": "Feature",
                "properties": {"role": "segment", "kind": seg.kind, "cell": seg.cell, "order": i},
                "geometry": {"type": "LineString", "coordinates": seg.points.tolist()},
            }
        )
    return {"type": "FeatureCollection", "features": features}


def cells_feature_collection(plan: Plan) -> dict[str, Any]:
    """Every cell of the decomposition: the swept ones in visiting order (``cell``), then those
    that got no sweep line (``swept: false``, no order)."""
    cell_visits = [v for v in plan.visits if not isinstance(plan.patterns[v.cell], PassPattern)]
    order = {v.cell: pos for pos, v in enumerate(cell_visits)}
    features = []
    for i, (cell, pat) in enumerate(zip(plan.cells, plan.patterns, strict=True)):
        if isinstance(pat, PassPattern):  # a pass round the walls: in route.geojson, not a cell
            continue
        features.append(
            {
                "type": "Feature",
                "properties": {
                    "cell": order.get(i),
                    "decomposition_index": i,
                    "variant": cell_visits[order[i]].variant if i in order else None,
                    "sweep_angle_deg": math.degrees(pat.angle),
                    "n_lines": len(pat.lines),
                    "area_m2": cell.area,
                    "swept": True,
                },
                "geometry": mapping(cell),
            }
        )
    for cell in plan.unswept:  # the decomposition's cells that got no sweep line
        features.append(
            {
                "type": "Feature",
                "properties": {"cell": None, "decomposition_index": None, "variant": None,
                               "sweep_angle_deg": None, "n_lines": 0, "area_m2": cell.area, "swept": False},
                "geometry": mapping(cell),
            }
        )
    features.sort(key=lambda f: (f["properties"]["cell"] is None, f["properties"]["cell"]))
    return {"type": "FeatureCollection", "features": features}


def write_plan_outputs(out_dir: Path, plan: Plan, resolved_mission: dict[str, Any]) -> None:
    """Write the plan's part of the run-output contract into ``out_dir``.

    The one place the planning frame is undone: the GeoJSON files are written in the caller's
    frame (:meth:`covplan.frames.PlanningFrame.collection_to_output`, stating its CRS), and a
    plan whose area has a CRS also gets ``*.wgs84.geojson`` in lon/lat (RFC 7946) beside them.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out_dir / "mission.resolved.yaml", yaml.safe_dump(resolved_mission, sort_keys=False))
    for name, doc in caller_frame_collections(plan).items():
        atomic_write_json(out_dir / name, doc)
    write_metrics(out_dir, plan.metrics)


def caller_frame_collections(plan: Plan) -> dict[str, dict[str, Any]]:
    """The plan's GeoJSON outputs by file name, in the caller's frame (and in lon/lat)."""
    frame = plan.frame
    docs = {"path.geojson": path_feature_collection(plan), "cells.geojson": cells_feature_collection(plan)}
    if frame.is_identity and frame.crs is None:
        return docs
    out = {name: frame.collection_to_output(doc) for name, doc in docs.items()}
    if frame.output_crs is not None:
        for name, doc in docs.items():
            out[name.replace(".geojson", ".wgs84.geojson")] = frame.collection_to_lonlat(doc)
    return out


def write_metrics(out_dir: Path, metrics: dict[str, Any]) -> None:
    atomic_write_json(out_dir / "metrics.json", {k: _plain(v) for k, v in metrics.items()})


def _plain(v: Any) -> Any:
    try:
        return float(v) if not isinstance(v, str | bool | int | type(None) | list | dict) else v
    except (TypeError, ValueError):
        return str(v)
