"""The run (or plan) report: one self-contained ``report.html``.

One file each, no network: CSS and JS inline, figures as base64 PNG, the plan as inline SVG you can
zoom (wheel) and pan (drag) with a slider that replays the route by arc length (and, for runs with
``trajectory.csv``, a second one replaying the driven trajectory by time).

Every input but ``path.geojson`` is optional; whatever is missing is left out of the page.

For tests the page reads its URL hash (keys joined with ``&``): ``test-slider=F`` sets the route
slider to fraction F on load, ``test-run=F`` the run slider, ``test-zoom=Z`` zooms by Z, and
``test-wheel=DY`` / ``test-drag=DX,DY`` send a wheel event / a drag (pixels) to the SVG's centre.
The markers' positions and the zoom are mirrored in ``data-*`` attributes of ``<svg id="plan-svg">``.
"""

from __future__ import annotations

import base64
import contextlib
import json
import math
from pathlib import Path
from typing import Any

import yaml

from covplan.outputs import atomic_write_text
from covplan.report._common import (
    CELL_COLORS,
    FIGURE_CAPTIONS,
    KIND_COLORS,
    MAX_TRAJ_POINTS,
    as_float,
    asset,
    esc,
    format_value,
    json_script,
    metric_unit,
    png_data_uri,
    read_csv,
    read_json,
    read_yaml,
    rounded,
)


def _route(path_doc: dict[str, Any]) -> dict[str, Any]:
    """The route for the page: vertices with the kind of the edge leaving each, and the start."""
    from covplan.export import route_from_collection

    route = route_from_collection(path_doc)
    return {
        "x": [rounded(p[0]) for p in route.points],
        "y": [rounded(p[1]) for p in route.points],
        "kind": route.kinds,
        "cell": route.cells,
        "start": [rounded(route.start[0]), rounded(route.start[1])],
    }


def _trajectory(run_dir: Path) -> dict[str, list[float]] | None:
    rows = read_csv(run_dir / "trajectory.csv")
    if not rows:
        return None
    step = max(1, math.ceil(len(rows) / MAX_TRAJ_POINTS))
    picked = rows[::step]
    if picked[-1] is not rows[-1]:
        picked.append(rows[-1])
    out: dict[str, list[float]] = {k: [] for k in ("t", "xt", "yt", "xe", "ye")}
    cols = {"t": "t", "xt": "x_true", "yt": "y_true", "xe": "x_est", "ye": "y_est"}
    for r in picked:
        vals = {k: as_float(r.get(c)) for k, c in cols.items()}
        if vals["t"] is None:
            continue
        for k, v in vals.items():
            out[k].append(rounded(v, 4) if v is not None else None)  # type: ignore[arg-type]
    if not out["t"]:
        return None
    return out


def has_truth(traj: dict[str, list[float]] | None) -> bool:
    """Whether a trajectory has any true pose (a simulator's); a real robot's has none."""
    return bool(traj) and any(v is not None for v in traj["xt"])


def load_events(run_dir: Path) -> list[dict[str, Any]] | None:
    """Re-plans and other events of a run from replans.json / events.json(l); None if no file."""
    found = False
    events: list[dict[str, Any]] = []
    for name in ("replans.json", "events.json", "replans.jsonl", "events.jsonl"):
        p = run_dir / name
        if not p.exists():
            continue
        found = True
        if name.endswith(".jsonl"):
            items = []
            for line in p.read_text(encoding="utf-8").splitlines():
                try:
                    items.append(json.loads(line))
                except json.JSONDecodeError:
                    continue
        else:
            data = read_json(p)
            if isinstance(data, dict):
                data = data.get("replans", data.get("events", [data]))
            items = data if isinstance(data, list) else []
        for it in items:
            if isinstance(it, dict):
                ev = dict(it)
                ev.setdefault("_source", name)
                events.append(ev)
    if not found:
        return None
    events.sort(key=lambda ev: as_float(ev.get("t", ev.get("time"))) or 0.0)
    return events


_CAUSE_KEYS = ("cause", "reason", "trigger", "type", "kind", "event")


def _event_row(ev: dict[str, Any]) -> tuple[str, str, str]:
    t = as_float(ev.get("t", ev.get("time")))
    cause = next((str(ev[k]) for k in _CAUSE_KEYS if ev.get(k) not in (None, "")), "unspecified")
    skip = {"t", "time", "_source", *(k for k in _CAUSE_KEYS if str(ev.get(k)) == cause)}
    details = ", ".join(f"{k}={v}" for k, v in ev.items() if k not in skip)
    return ("" if t is None else f"{t:.2f}"), cause, details


# ----- sections -------------------------------------------------------------------------------


def _mission_section(mission: dict[str, Any] | None, raw: str | None) -> str:
    if not mission:
        return "<section id='mission'><h2>Mission</h2><p class='muted'>No mission.resolved.yaml in this run.</p></section>"
    rows: list[tuple[str, str]] = [("name", esc(mission.get("name", "?")))]
    if "seed" in mission:
        rows.append(("seed", esc(mission["seed"])))
    area = mission.get("area") or {}
    if area.get("polygon"):
        holes = area.get("holes") or []
        rows.append(("area", f"inline polygon, {len(area['polygon'])} vertices, {len(holes)} hole(s)"))
    elif area.get("file"):
        feat = f" (feature {esc(area['feature'])})" if area.get("feature") is not None else ""
        rows.append(("area", f"file <code>{esc(area['file'])}</code>{feat}"))
    if mission.get("start") is not None:
        rows.append(("start", esc(", ".join(f"{float(c):g}" for c in mission["start"])) + " m"))
    for stage in ("robot", "decomposition", "pattern", "stitching", "transit", "slam", "controller"):
        spec = mission.get(stage)
        if not isinstance(spec, dict):
            continue
        opts = ", ".join(f"{k}={v}" for k, v in spec.items()
                         if k != "plugin" and v is not None and not isinstance(v, dict | list))
        rows.append((stage, f"<b>{esc(spec.get('plugin', '?'))}</b>" + (f" <span class='muted'>{esc(opts)}</span>" if opts else "")))
    if mission.get("covplan_version"):
        rows.append(("covplan", esc(mission["covplan_version"])))
    body = "".join(f"<tr><th>{esc(k)}</th><td>{v}</td></tr>" for k, v in rows)
    yaml_block = (f"<details><summary>mission.resolved.yaml</summary><pre>{esc(raw)}</pre></details>"
                  if raw else "")
    return f"<section id='mission'><h2>Mission</h2><table class='kv'>{body}</table>{yaml_block}</section>"


def _metrics_section(metrics: dict[str, Any] | None) -> str:
    if not metrics:
        return "<section id='metrics'><h2>Metrics</h2><p class='muted'>No metrics.json in this run.</p></section>"
    rows = []
    for key in sorted(metrics):
        label, unit = metric_unit(key)
        shown_unit = "" if unit in ("count", "ratio") else unit
        rows.append(
            f"<tr data-key='{esc(key)}'><td>{esc(label)}<br><code>{esc(key)}</code></td>"
            f"<td class='num'>{esc(format_value(metrics[key], unit))}</td><td>{esc(shown_unit or unit)}</td></tr>"
        )
    return (
        "<section id='metrics'><h2>Metrics</h2><table id='metrics-table' class='grid'>"
        "<thead><tr><th>metric</th><th>value</th><th>unit</th></tr></thead>"
        f"<tbody>{''.join(rows)}</tbody></table></section>"
    )


def _figures_section(run_dir: Path) -> str:
    fdir = run_dir / "figures"
    pngs = sorted(fdir.glob("*.png")) if fdir.is_dir() else []
    if not pngs:
        return ""
    known = list(FIGURE_CAPTIONS)
    pngs.sort(key=lambda p: (known.index(p.stem) if p.stem in known else len(known), p.name))
    items = "".join(
        f"<figure><img alt='{esc(p.stem)}' src='{png_data_uri(p)}'>"
        f"<figcaption>{esc(FIGURE_CAPTIONS.get(p.stem, p.stem))} <code>figures/{esc(p.name)}</code></figcaption></figure>"
        for p in pngs
    )
    return f"<section id='figures'><h2>Figures</h2><div class='figs'>{items}</div></section>"


def _events_section(events: list[dict[str, Any]] | None, is_run: bool) -> str:
    if events is None:
        if not is_run:
            return ""
        return "<section id='replans'><h2>Re-plans</h2><p class='muted'>This run recorded no re-plan events file.</p></section>"
    if not events:
        return "<section id='replans'><h2>Re-plans</h2><p>No re-plans.</p></section>"
    rows = "".join(
        f"<tr><td class='num'>{esc(t)}</td><td><b>{esc(c)}</b></td><td>{esc(d)}</td></tr>"
        for t, c, d in map(_event_row, events)
    )
    return (
        f"<section id='replans'><h2>Re-plans ({len(events)})</h2><table id='replans-table' class='grid'>"
        f"<thead><tr><th>t [s]</th><th>cause</th><th>details</th></tr></thead><tbody>{rows}</tbody></table></section>"
    )


def _coverage_svg(run_dir: Path) -> str:
    rows = read_csv(run_dir / "coverage.csv")
    pts = []
    for r in rows:
        vals = list(r.values())
        t = as_float(r.get("t", vals[0] if vals else None))
        c = as_float(next((r[k] for k in r if k != "t"), None))
        if t is not None and c is not None:
            pts.append((t, c))
    if len(pts) < 2:
        return ""
    t0, t1 = pts[0][0], pts[-1][0]
    span = (t1 - t0) or 1.0
    w, h, ml, mb = 600, 220, 48, 28
    xy = " ".join(f"{ml + (t - t0) / span * (w - ml - 10):.1f},{h - mb - c * (h - mb - 10):.1f}" for t, c in pts)
    ticks = "".join(
        f"<line x1='{ml - 4}' x2='{w - 10}' y1='{h - mb - v * (h - mb - 10):.1f}' y2='{h - mb - v * (h - mb - 10):.1f}' class='gridline'/>"
        f"<text x='{ml - 8}' y='{h - mb - v * (h - mb - 10) + 4:.1f}' text-anchor='end'>{v:.0%}</text>"
        for v in (0, 0.25, 0.5, 0.75, 1.0)
    )
    return (
        "<section id='coverage'><h2>Coverage over time</h2>"
        f"<svg class='chart' viewBox='0 0 {w} {h}' width='{w}' height='{h}' role='img'>{ticks}"
        f"<polyline points='{xy}' fill='none' stroke='#1565c0' stroke-width='2'/>"
        f"<text x='{ml}' y='{h - 6}'>{t0:.0f} s</text><text x='{w - 10}' y='{h - 6}' text-anchor='end'>{t1:.0f} s</text>"
        f"</svg><p class='muted'>final coverage {pts[-1][1]:.4f}</p></section>"
    )


def _map_image(run_dir: Path) -> tuple[str, tuple[float, float, float, float]] | None:
    """The SLAM map as a base64 PNG with its (x, y, width, height) in metres, if readable."""
    meta = read_yaml(run_dir / "map.yaml")
    if not isinstance(meta, dict) or "image" not in meta:
        return None
    img_path = run_dir / str(meta["image"])
    try:
        import io

        from PIL import Image

        with Image.open(img_path) as im:
            im = im.convert("L")
            if meta.get("negate"):
                from PIL import ImageOps

                im = ImageOps.invert(im)
            buf = io.BytesIO()
            im.save(buf, format="PNG", optimize=True)
            w, h = im.size
    except Exception:  # noqa: BLE001 - a map we cannot read is left out, not fatal
        return None
    res = float(meta.get("resolution", 0.05))
    ox, oy = (float(v) for v in (meta.get("origin") or [0, 0, 0])[:2])
    uri = "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode("ascii")
    return uri, (ox, oy, w * res, h * res)


def _ring_d(coords: list[list[float]]) -> str:
    pts = " L".join(f"{rounded(x, 4)} {rounded(-y, 4)}" for x, y, *_ in coords)
    return f"M{pts} Z"


def _plan_svg(run_dir: Path, route: dict[str, Any], cells: dict[str, Any] | None,
              traj: dict[str, list[float]] | None) -> str:
    """The interactive plan: cells, route by kind, start, trajectories, markers. y is flipped."""
    polys = _cell_rings(cells)
    vb, ext = _view_box(route, polys, traj)
    parts = []
    m = _map_image(run_dir)
    if m:
        uri, (ox, oy, w, h) = m
        parts.append(f"<image id='slam-map' href='{uri}' x='{ox}' y='{-(oy + h)}' width='{w}' height='{h}' "
                     "preserveAspectRatio='none' opacity='0.55' style='image-rendering:pixelated'/>")
    cell_parts, labels = _cell_parts(polys, ext)
    parts += cell_parts
    parts += _route_parts(route)
    parts.append("<polyline id='route-done' class='done' points=''/>")
    traj_parts, firsts = _trajectory_parts(traj)
    parts += traj_parts
    sx, sy = route["start"]
    r = rounded(0.012 * ext, 5)
    parts.append(f"<rect id='start' class='start' x='{rounded(sx - r, 5)}' y='{rounded(-sy - r, 5)}' width='{2 * r}' height='{2 * r}'>"
                 "<title>start</title></rect>")
    parts.extend(labels)
    for mid, cls, key in (("marker-true", "mtrue", "xt"), ("marker-est", "mest", "xe")):
        if key in firsts:
            x0, y0 = firsts[key]
            parts.append(f"<circle id='{mid}' class='marker {cls}' r='{r}' cx='{x0}' cy='{-y0}'/>")
    parts.append(f"<circle id='marker' class='marker' r='{r}' cx='{route['x'][0]}' cy='{-route['y'][0]}'/>")
    vbs = " ".join(f"{rounded(v, 5)}" for v in vb)
    return (
        f"<svg id='plan-svg' viewBox='{vbs}' data-viewbox='{vbs}' preserveAspectRatio='xMidYMid meet' "
        f"data-marker-x='{route['x'][0]}' data-marker-y='{route['y'][0]}' data-route-s='0' role='img'>"
        + "".join(parts) + "</svg>"
    )


def _cell_rings(cells: dict[str, Any] | None) -> list[tuple[dict[str, Any], list]]:
    """(properties, rings) of each polygon or multipolygon feature of ``cells`` (GeoJSON)."""
    polys = []
    for f in (cells or {}).get("features", []):
        g = f.get("geometry") or {}
        rings = g.get("coordinates", []) if g.get("type") == "Polygon" else (
            [r for poly in g.get("coordinates", []) for r in poly] if g.get("type") == "MultiPolygon" else [])
        if rings:
            polys.append((f.get("properties") or {}, rings))
    return polys


def _view_box(route: dict[str, Any], polys: list[tuple[dict[str, Any], list]],
              traj: dict[str, list[float]] | None) -> tuple[tuple[float, float, float, float], float]:
    """The SVG view box (y flipped) around the route, the cells and the trajectories, padded,
    and the drawing's extent (its larger side) that sizes labels and markers."""
    xs, ys = list(route["x"]), list(route["y"])
    for _, rings in polys:
        for ring in rings:
            xs.extend(c[0] for c in ring)
            ys.extend(c[1] for c in ring)
    if traj:
        for kx, ky in (("xt", "yt"), ("xe", "ye")):
            xs.extend(v for v in traj[kx] if v is not None)
            ys.extend(v for v in traj[ky] if v is not None)
    minx, maxx, miny, maxy = min(xs), max(xs), min(ys), max(ys)
    ext = max(maxx - minx, maxy - miny, 1e-9)
    pad = 0.04 * ext
    return (minx - pad, -maxy - pad, maxx - minx + 2 * pad, maxy - miny + 2 * pad), ext


def _cell_parts(polys: list[tuple[dict[str, Any], list]], ext: float) -> tuple[list[str], list[str]]:
    """The cells as coloured paths with a tooltip, and their order labels (drawn last)."""
    parts, labels = [], []
    for props, rings in polys:
        order = props.get("cell")
        color = CELL_COLORS[(order if isinstance(order, int) else 0) % len(CELL_COLORS)]
        d = " ".join(_ring_d(r) for r in rings)
        title = (f"cell {order}: sweep angle {format_value(props.get('sweep_angle_deg'))}°, "
                 f"{props.get('n_lines', '?')} lines, {format_value(props.get('area_m2'))} m²")
        parts.append(f"<path class='cell' d='{d}' fill='{color}'><title>{esc(title)}</title></path>")
        try:
            from shapely.geometry import Polygon

            rp = Polygon(rings[0], rings[1:]).representative_point()
            labels.append(f"<text class='cell-label' x='{rounded(rp.x, 4)}' y='{rounded(-rp.y, 4)}' "
                          f"font-size='{rounded(0.035 * ext, 4)}'>{esc(order)}</text>")
        except Exception:  # noqa: BLE001 - a label is optional
            pass
    return parts, labels


def _route_parts(route: dict[str, Any]) -> list[str]:
    """The route as polylines, one per run of equal kind (sweep, turn, transit)."""
    parts = []
    n = len(route["x"])
    i = 0
    while i < n - 1:
        k = route["kind"][i]
        j = i
        while j < n - 1 and route["kind"][j] == k:
            j += 1
        pts = " ".join(f"{route['x'][q]},{-route['y'][q]}" for q in range(i, j + 1))
        parts.append(f"<polyline class='route {esc(k)}' points='{pts}'/>")
        i = j
    return parts


def _trajectory_parts(traj: dict[str, list[float]] | None) -> tuple[list[str], dict[str, tuple[float, float]]]:
    """The true and estimated trajectories as polylines, and each one's first point. A real robot
    has no ground truth: only the trajectories with data are drawn."""
    parts: list[str] = []
    firsts: dict[str, tuple[float, float]] = {}
    if traj:
        for cls, kx, ky in (("traj-true", "xt", "yt"), ("traj-est", "xe", "ye")):
            xy = [(x, y) for x, y in zip(traj[kx], traj[ky], strict=True) if x is not None and y is not None]
            if not xy:
                continue
            firsts[kx] = xy[0]
            pts = " ".join(f"{x},{-y}" for x, y in xy)
            parts.append(f"<polyline id='{cls}' class='traj {cls}' points='{pts}'/>")
    return parts, firsts


def _viewer_section(run_dir: Path, route: dict[str, Any], cells: dict[str, Any] | None,
                    traj: dict[str, list[float]] | None) -> str:
    svg = _plan_svg(run_dir, route, cells, traj)
    legend = "".join(f"<span><i style='background:{c}'></i>{k}</span>" for k, c in KIND_COLORS.items())
    if traj and has_truth(traj):
        legend += "<span><i style='background:#222'></i>true trajectory</span>"
    if traj:
        legend += "<span><i style='background:#9c27b0'></i>estimate</span>"
        if not has_truth(traj):
            legend += "<span class='muted'>no ground truth (a real robot): estimated poses only</span>"
    run_ctl = ""
    if traj:
        run_ctl = (
            "<div class='ctl'><label for='run-slider'>replay run</label>"
            "<input type='range' id='run-slider' min='0' max='1' step='any' value='0'>"
            "<button type='button' id='run-play'>play</button><span id='run-readout' class='readout'></span></div>"
        )
    return (
        "<section id='viewer'><h2>Plan viewer</h2>"
        "<p class='muted'>Mouse wheel zooms, drag pans, double-click resets. Hover a cell for its pattern.</p>"
        f"<div class='svgbox'>{svg}</div><div class='legend'>{legend}"
        "<button type='button' id='zoom-reset'>reset view</button></div>"
        "<div class='ctl'><label for='route-slider'>replay route</label>"
        "<input type='range' id='route-slider' min='0' max='1' step='any' value='0'>"
        "<button type='button' id='route-play'>play</button><span id='route-readout' class='readout'></span></div>"
        f"{run_ctl}</section>"
    )


def build_report_html(run_dir: Path) -> str:
    """The report page of ``run_dir`` as a string."""
    run_dir = Path(run_dir)
    raw_yaml = None
    with contextlib.suppress(OSError):
        raw_yaml = (run_dir / "mission.resolved.yaml").read_text(encoding="utf-8")
    mission = yaml.safe_load(raw_yaml) if raw_yaml else None
    mission = mission if isinstance(mission, dict) else None
    metrics = read_json(run_dir / "metrics.json")
    path_doc = read_json(run_dir / "path.geojson")
    cells = read_json(run_dir / "cells.geojson")
    traj = _trajectory(run_dir)
    is_run = traj is not None or (run_dir / "trajectory.csv").exists()
    name = (mission or {}).get("name", run_dir.name)
    sections = [
        "<div class='two'>" + _mission_section(mission, raw_yaml)
        + _metrics_section(metrics if isinstance(metrics, dict) else None) + "</div>"
    ]
    data: dict[str, Any] = {"route": None, "traj": traj}
    if isinstance(path_doc, dict):
        route = _route(path_doc)
        data["route"] = route
        sections.append(_viewer_section(run_dir, route, cells if isinstance(cells, dict) else None, traj))
    else:
        sections.append("<section id='viewer'><h2>Plan viewer</h2><p class='muted'>No path.geojson in this run.</p></section>")
    sections.append(_events_section(load_events(run_dir), is_run))
    sections.append(_coverage_svg(run_dir))
    sections.append(_figures_section(run_dir))
    kind = "run" if is_run else "plan"
    subtitle = f"{kind} report · {esc(run_dir.name)}"
    if mission and mission.get("covplan_version"):
        subtitle += f" · covplan {esc(mission['covplan_version'])}"
    script = f"<script id='report-data' type='application/json'>{json_script(data)}</script>"
    js = f"<script>{asset('viewer.js')}</script>" if data["route"] else ""
    return (
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>"
        "<meta name='viewport' content='width=device-width,initial-scale=1'>"
        f"<title>covplan report: {esc(name)}</title><style>{asset('report.css')}</style></head><body>"
        f"<header><h1>{esc(name)}</h1><p>{subtitle}</p></header><main>"
        + "".join(s for s in sections if s)
        + f"</main>{script}{js}</body></html>\n"
    )


def write_report(run_dir: str | Path) -> Path:
    """Write ``run_dir/report.html`` (one self-contained file) and return its path."""
    run_dir = Path(run_dir)
    if not (run_dir / "path.geojson").exists() and not (run_dir / "metrics.json").exists():
        from covplan.errors import CovplanError

        raise CovplanError(f"{run_dir} is not a covplan run directory (no path.geojson or metrics.json)")
    out = run_dir / "report.html"
    atomic_write_text(out, build_report_html(run_dir))
    return out
