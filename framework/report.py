"""Self-contained HTML reports of a run (``report.html``) and of a study (``summary.html``).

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
import csv
import html
import json
import math
import re
from pathlib import Path
from typing import Any

import yaml

from covplan.outputs import atomic_write_text

# Longest suffix first: (key suffix, unit shown)
_UNITS: tuple[tuple[str, str], ...] = (
    ("_m2", "m²"),
    ("_m_s", "m/s"),
    ("_mps", "m/s"),
    ("_rad_s", "rad/s"),
    ("_ms", "ms"),
    ("_m", "m"),
    ("_s", "s"),
    ("_deg", "°"),
    ("_rad", "rad"),
    ("_ratio", "ratio"),
    ("_pct", "%"),
    ("_percent", "%"),
    ("_hz", "Hz"),
    ("_mb", "MB"),
    ("_kb", "kB"),
)
_COUNT_KEYS = re.compile(r"^(n_.+|turns|.*_count|iterations|replans)$")

FIGURE_CAPTIONS = {
    "area": "Area to cover, with the start point",
    "decomposition": "Decomposition into cells, with each cell's sweep pattern and visiting order",
    "path": "Total path: sweeps, turns and transits, from the start point",
    "driven": "Driven run: true and estimated trajectories over the SLAM map",
    "coverage": "Coverage over time",
}
KIND_COLORS = {"sweep": "#1565c0", "turn": "#2e7d32", "transit": "#e65100"}
_CELL_COLORS = ("#8dd3c7", "#ffffb3", "#bebada", "#fb8072", "#80b1d3", "#fdb462", "#b3de69",
                "#fccde5", "#d9d9d9", "#bc80bd", "#ccebc5", "#ffed6f")
_MAX_TRAJ_POINTS = 4000


# ----- small helpers --------------------------------------------------------------------------


def _e(x: Any) -> str:
    return html.escape(str(x), quote=True)


def _read_json(p: Path) -> Any:
    try:
        return json.loads(p.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError):
        return None


def _read_yaml(p: Path) -> Any:
    try:
        return yaml.safe_load(p.read_text(encoding="utf-8"))
    except (OSError, yaml.YAMLError):
        return None


def _read_csv(p: Path) -> list[dict[str, str]]:
    try:
        with open(p, newline="", encoding="utf-8") as f:
            return list(csv.DictReader(f))
    except OSError:
        return []


def _float(v: Any) -> float | None:
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) else None


def metric_unit(key: str) -> tuple[str, str]:
    """(label, unit) of a metrics key from its suffix: ``path_length_m`` -> ("path length", "m")."""
    for suffix, unit in _UNITS:
        if key.endswith(suffix) and len(key) > len(suffix):
            label = key if unit == "ratio" else key[: -len(suffix)]
            return label.replace("_", " "), unit
    if _COUNT_KEYS.match(key):
        return key.replace("_", " "), "count"
    return key.replace("_", " "), ""


def format_value(v: Any, unit: str = "") -> str:
    """A metric value for people: integers as such, 4-5 significant digits, ratios also in %."""
    f = _float(v) if not isinstance(v, bool) else None
    if f is None:
        return "n/a" if v is None or isinstance(v, float) else str(v)
    if f.is_integer() and abs(f) < 1e15:
        text = f"{int(f):,}" if abs(f) >= 10000 else str(int(f))
    elif abs(f) >= 1000:
        text = f"{f:,.1f}"
    elif abs(f) >= 0.01:
        text = f"{f:.4f}".rstrip("0").rstrip(".")
    else:
        text = f"{f:.3g}"
    if unit == "ratio":
        text += f" ({100 * f:.2f} %)"
    elif unit == "s" and f >= 120:
        text += f" ({int(f // 60)} min {f % 60:.0f} s)"
    return text


def _png_data_uri(p: Path) -> str:
    return "data:image/png;base64," + base64.b64encode(p.read_bytes()).decode("ascii")


def _json_script(obj: Any) -> str:
    """JSON safe inside a <script> element."""
    return json.dumps(obj, separators=(",", ":")).replace("</", "<\\/")


def _r(v: float, nd: int = 6) -> float:
    return round(float(v), nd)


# ----- run data -------------------------------------------------------------------------------


def _route(path_doc: dict[str, Any]) -> dict[str, Any]:
    """The route for the page: vertices with the kind of the edge leaving each, and the start."""
    from covplan.export import route_from_collection

    route = route_from_collection(path_doc)
    return {
        "x": [_r(p[0]) for p in route.points],
        "y": [_r(p[1]) for p in route.points],
        "kind": route.kinds,
        "cell": route.cells,
        "start": [_r(route.start[0]), _r(route.start[1])],
    }


def _trajectory(run_dir: Path) -> dict[str, list[float]] | None:
    rows = _read_csv(run_dir / "trajectory.csv")
    if not rows:
        return None
    step = max(1, math.ceil(len(rows) / _MAX_TRAJ_POINTS))
    picked = rows[::step]
    if picked[-1] is not rows[-1]:
        picked.append(rows[-1])
    out: dict[str, list[float]] = {k: [] for k in ("t", "xt", "yt", "xe", "ye")}
    cols = {"t": "t", "xt": "x_true", "yt": "y_true", "xe": "x_est", "ye": "y_est"}
    for r in picked:
        vals = {k: _float(r.get(c)) for k, c in cols.items()}
        if vals["t"] is None:
            continue
        for k, v in vals.items():
            out[k].append(_r(v, 4) if v is not None else None)  # type: ignore[arg-type]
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
            data = _read_json(p)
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
    events.sort(key=lambda ev: _float(ev.get("t", ev.get("time"))) or 0.0)
    return events


_CAUSE_KEYS = ("cause", "reason", "trigger", "type", "kind", "event")


def _event_row(ev: dict[str, Any]) -> tuple[str, str, str]:
    t = _float(ev.get("t", ev.get("time")))
    cause = next((str(ev[k]) for k in _CAUSE_KEYS if ev.get(k) not in (None, "")), "unspecified")
    skip = {"t", "time", "_source", *(k for k in _CAUSE_KEYS if str(ev.get(k)) == cause)}
    details = ", ".join(f"{k}={v}" for k, v in ev.items() if k not in skip)
    return ("" if t is None else f"{t:.2f}"), cause, details


# ----- sections -------------------------------------------------------------------------------


def _mission_section(mission: dict[str, Any] | None, raw: str | None) -> str:
    if not mission:
        return "<section id='mission'><h2>Mission</h2><p class='muted'>No mission.resolved.yaml in this run.</p></section>"
    rows: list[tuple[str, str]] = [("name", _e(mission.get("name", "?")))]
    if "seed" in mission:
        rows.append(("seed", _e(mission["seed"])))
    area = mission.get("area") or {}
    if area.get("polygon"):
        holes = area.get("holes") or []
        rows.append(("area", f"inline polygon, {len(area['polygon'])} vertices, {len(holes)} hole(s)"))
    elif area.get("file"):
        feat = f" (feature {_e(area['feature'])})" if area.get("feature") is not None else ""
        rows.append(("area", f"file <code>{_e(area['file'])}</code>{feat}"))
    if mission.get("start") is not None:
        rows.append(("start", _e(", ".join(f"{float(c):g}" for c in mission["start"])) + " m"))
    for stage in ("robot", "decomposition", "pattern", "stitching", "transit", "slam", "controller"):
        spec = mission.get(stage)
        if not isinstance(spec, dict):
            continue
        opts = ", ".join(f"{k}={v}" for k, v in spec.items()
                         if k != "plugin" and v is not None and not isinstance(v, dict | list))
        rows.append((stage, f"<b>{_e(spec.get('plugin', '?'))}</b>" + (f" <span class='muted'>{_e(opts)}</span>" if opts else "")))
    if mission.get("covplan_version"):
        rows.append(("covplan", _e(mission["covplan_version"])))
    body = "".join(f"<tr><th>{_e(k)}</th><td>{v}</td></tr>" for k, v in rows)
    yaml_block = (f"<details><summary>mission.resolved.yaml</summary><pre>{_e(raw)}</pre></details>"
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
            f"<tr data-key='{_e(key)}'><td>{_e(label)}<br><code>{_e(key)}</code></td>"
            f"<td class='num'>{_e(format_value(metrics[key], unit))}</td><td>{_e(shown_unit or unit)}</td></tr>"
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
        f"<figure><img alt='{_e(p.stem)}' src='{_png_data_uri(p)}'>"
        f"<figcaption>{_e(FIGURE_CAPTIONS.get(p.stem, p.stem))} <code>figures/{_e(p.name)}</code></figcaption></figure>"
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
        f"<tr><td class='num'>{_e(t)}</td><td><b>{_e(c)}</b></td><td>{_e(d)}</td></tr>"
        for t, c, d in map(_event_row, events)
    )
    return (
        f"<section id='replans'><h2>Re-plans ({len(events)})</h2><table id='replans-table' class='grid'>"
        f"<thead><tr><th>t [s]</th><th>cause</th><th>details</th></tr></thead><tbody>{rows}</tbody></table></section>"
    )


def _coverage_svg(run_dir: Path) -> str:
    rows = _read_csv(run_dir / "coverage.csv")
    pts = []
    for r in rows:
        vals = list(r.values())
        t = _float(r.get("t", vals[0] if vals else None))
        c = _float(next((r[k] for k in r if k != "t"), None))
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
    meta = _read_yaml(run_dir / "map.yaml")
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
    pts = " L".join(f"{_r(x, 4)} {_r(-y, 4)}" for x, y, *_ in coords)
    return f"M{pts} Z"


def _plan_svg(run_dir: Path, route: dict[str, Any], cells: dict[str, Any] | None,
              traj: dict[str, list[float]] | None) -> str:
    """The interactive plan: cells, route by kind, start, trajectories, markers. y is flipped."""
    xs, ys = list(route["x"]), list(route["y"])
    polys = []
    for f in (cells or {}).get("features", []):
        g = f.get("geometry") or {}
        rings = g.get("coordinates", []) if g.get("type") == "Polygon" else (
            [r for poly in g.get("coordinates", []) for r in poly] if g.get("type") == "MultiPolygon" else [])
        if rings:
            polys.append((f.get("properties") or {}, rings))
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
    vb = (minx - pad, -maxy - pad, maxx - minx + 2 * pad, maxy - miny + 2 * pad)
    parts = []
    m = _map_image(run_dir)
    if m:
        uri, (ox, oy, w, h) = m
        parts.append(f"<image id='slam-map' href='{uri}' x='{ox}' y='{-(oy + h)}' width='{w}' height='{h}' "
                     "preserveAspectRatio='none' opacity='0.55' style='image-rendering:pixelated'/>")
    labels = []
    for props, rings in polys:
        order = props.get("cell")
        color = _CELL_COLORS[(order if isinstance(order, int) else 0) % len(_CELL_COLORS)]
        d = " ".join(_ring_d(r) for r in rings)
        title = (f"cell {order}: sweep angle {format_value(props.get('sweep_angle_deg'))}°, "
                 f"{props.get('n_lines', '?')} lines, {format_value(props.get('area_m2'))} m²")
        parts.append(f"<path class='cell' d='{d}' fill='{color}'><title>{_e(title)}</title></path>")
        try:
            from shapely.geometry import Polygon

            rp = Polygon(rings[0], rings[1:]).representative_point()
            labels.append(f"<text class='cell-label' x='{_r(rp.x, 4)}' y='{_r(-rp.y, 4)}' "
                          f"font-size='{_r(0.035 * ext, 4)}'>{_e(order)}</text>")
        except Exception:  # noqa: BLE001 - a label is optional
            pass
    # route polylines, one per run of equal kind
    n = len(route["x"])
    i = 0
    while i < n - 1:
        k = route["kind"][i]
        j = i
        while j < n - 1 and route["kind"][j] == k:
            j += 1
        pts = " ".join(f"{route['x'][q]},{-route['y'][q]}" for q in range(i, j + 1))
        parts.append(f"<polyline class='route {_e(k)}' points='{pts}'/>")
        i = j
    parts.append("<polyline id='route-done' class='done' points=''/>")
    # a real robot has no ground truth: only the trajectories (and markers) with data are drawn
    firsts: dict[str, tuple[float, float]] = {}
    if traj:
        for cls, kx, ky in (("traj-true", "xt", "yt"), ("traj-est", "xe", "ye")):
            xy = [(x, y) for x, y in zip(traj[kx], traj[ky], strict=True) if x is not None and y is not None]
            if not xy:
                continue
            firsts[kx] = xy[0]
            pts = " ".join(f"{x},{-y}" for x, y in xy)
            parts.append(f"<polyline id='{cls}' class='traj {cls}' points='{pts}'/>")
    sx, sy = route["start"]
    r = _r(0.012 * ext, 5)
    parts.append(f"<rect id='start' class='start' x='{_r(sx - r, 5)}' y='{_r(-sy - r, 5)}' width='{2 * r}' height='{2 * r}'>"
                 "<title>start</title></rect>")
    parts.extend(labels)
    for mid, cls, key in (("marker-true", "mtrue", "xt"), ("marker-est", "mest", "xe")):
        if key in firsts:
            x0, y0 = firsts[key]
            parts.append(f"<circle id='{mid}' class='marker {cls}' r='{r}' cx='{x0}' cy='{-y0}'/>")
    parts.append(f"<circle id='marker' class='marker' r='{r}' cx='{route['x'][0]}' cy='{-route['y'][0]}'/>")
    vbs = " ".join(f"{_r(v, 5)}" for v in vb)
    return (
        f"<svg id='plan-svg' viewBox='{vbs}' data-viewbox='{vbs}' preserveAspectRatio='xMidYMid meet' "
        f"data-marker-x='{route['x'][0]}' data-marker-y='{route['y'][0]}' data-route-s='0' role='img'>"
        + "".join(parts) + "</svg>"
    )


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


# ----- page -----------------------------------------------------------------------------------

_CSS = """
:root{--fg:#1d2330;--muted:#6b7280;--line:#d8dde6;--bg:#f6f7f9}
*{box-sizing:border-box}body{margin:0;font:14px/1.45 system-ui,-apple-system,Segoe UI,Roboto,sans-serif;color:var(--fg);background:var(--bg)}
header{background:#1f3b73;color:#fff;padding:14px 24px}header h1{margin:0;font-size:20px}header p{margin:2px 0 0;opacity:.8}
main{max-width:1200px;margin:0 auto;padding:8px 24px 40px}section{background:#fff;border:1px solid var(--line);border-radius:8px;padding:12px 18px;margin:16px 0}
h2{font-size:16px;margin:4px 0 10px}.muted{color:var(--muted)}code{font-size:12px;color:#475569}
table{border-collapse:collapse}table.grid th,table.grid td,table.kv th,table.kv td{border-bottom:1px solid var(--line);padding:4px 10px;text-align:left;vertical-align:top}
table.kv th{color:var(--muted);font-weight:600}td.num{text-align:right;font-variant-numeric:tabular-nums;white-space:nowrap}
table.grid thead th{background:#eef1f6;cursor:default}table.sortable thead th{cursor:pointer}
.figs{display:grid;grid-template-columns:repeat(auto-fill,minmax(360px,1fr));gap:12px}figure{margin:0}figure img{width:100%;border:1px solid var(--line);border-radius:4px}
figcaption{font-size:12px;color:var(--muted)}pre{background:#f3f4f6;padding:8px;overflow:auto;font-size:12px}
.svgbox{border:1px solid var(--line);border-radius:4px;background:#fbfcfe;height:560px}
#plan-svg{width:100%;height:100%;display:block;cursor:grab;touch-action:none;user-select:none}#plan-svg.drag{cursor:grabbing}
.cell{fill-opacity:.45;stroke:#334;stroke-width:1;vector-effect:non-scaling-stroke;fill-rule:evenodd}.cell:hover{fill-opacity:.7}
.route{fill:none;stroke-width:1.6;vector-effect:non-scaling-stroke;stroke-linejoin:round}
.route.sweep{stroke:#1565c0}.route.turn{stroke:#2e7d32}.route.transit{stroke:#e65100;stroke-width:2.4;stroke-dasharray:6 3}
.done{fill:none;stroke:#f9a825;stroke-width:4;stroke-opacity:.55;vector-effect:non-scaling-stroke}
.traj{fill:none;stroke-width:1.2;vector-effect:non-scaling-stroke}.traj-true{stroke:#222;stroke-opacity:.7}.traj-est{stroke:#9c27b0;stroke-dasharray:4 3}
.start{fill:#d32f2f;stroke:#fff;stroke-width:1;vector-effect:non-scaling-stroke}
.marker{fill:#ffeb3b;stroke:#111;stroke-width:2;vector-effect:non-scaling-stroke}.mtrue{fill:#222}.mest{fill:#ce93d8}
.cell-label{text-anchor:middle;dominant-baseline:middle;fill:#1d2330;font-weight:700;pointer-events:none}
.legend{display:flex;gap:14px;align-items:center;margin:6px 0;flex-wrap:wrap}.legend i{display:inline-block;width:18px;height:4px;margin-right:5px;vertical-align:middle}
.legend button{margin-left:auto}.ctl{display:flex;gap:10px;align-items:center;margin:6px 0}.ctl input[type=range]{flex:1}.readout{min-width:320px;font-variant-numeric:tabular-nums;color:var(--muted)}
svg.chart{max-width:100%;height:auto}svg.chart text{font-size:11px;fill:#555}#results-table td{white-space:nowrap}svg.chart .gridline{stroke:#e5e7eb}
.two{display:grid;grid-template-columns:minmax(0,1fr) minmax(0,1fr);gap:16px;align-items:start}.two section{margin:16px 0 0}
@media (max-width:900px){.two{grid-template-columns:1fr}}
"""

_JS = r"""
(function(){
"use strict";
const D = JSON.parse(document.getElementById('report-data').textContent);
const svg = document.getElementById('plan-svg');
if (!svg) return;
const R = D.route, T = D.traj;
// cumulative arc length of the route
const S = [0];
for (let i = 1; i < R.x.length; i++) S.push(S[i-1] + Math.hypot(R.x[i]-R.x[i-1], R.y[i]-R.y[i-1]));
const L = S[S.length-1];
function search(a, v){ let lo = 0, hi = a.length - 1; while (hi - lo > 1){ const m = (lo + hi) >> 1; if (a[m] <= v) lo = m; else hi = m; } return lo; }
function routeAt(f){
  const s = Math.min(Math.max(f, 0), 1) * L;
  if (R.x.length < 2 || L === 0) return {x: R.x[0], y: R.y[0], s: 0, i: 0};
  const i = Math.min(search(S, s), R.x.length - 2);
  const d = S[i+1] - S[i], u = d > 0 ? (s - S[i]) / d : 0;
  return {x: R.x[i] + u*(R.x[i+1]-R.x[i]), y: R.y[i] + u*(R.y[i+1]-R.y[i]), s: s, i: i};
}
const marker = document.getElementById('marker'), done = document.getElementById('route-done');
const routeSlider = document.getElementById('route-slider'), routeOut = document.getElementById('route-readout');
function setRoute(f){
  const p = routeAt(f);
  marker.setAttribute('cx', p.x); marker.setAttribute('cy', -p.y);
  let pts = [];
  for (let k = 0; k <= p.i; k++) pts.push(R.x[k] + ',' + (-R.y[k]));
  pts.push(p.x + ',' + (-p.y));
  done.setAttribute('points', pts.join(' '));
  svg.dataset.markerX = p.x.toFixed(6); svg.dataset.markerY = p.y.toFixed(6);
  svg.dataset.routeS = p.s.toFixed(6); svg.dataset.routeFraction = String(f);
  const cell = R.cell[p.i];
  routeOut.textContent = 's = ' + p.s.toFixed(2) + ' m of ' + L.toFixed(2) + ' m \u00b7 ' + R.kind[p.i] + (cell === null || cell === undefined ? '' : ' \u00b7 cell ' + cell);
}
routeSlider.addEventListener('input', () => setRoute(parseFloat(routeSlider.value)));
// driven trajectory by time
const runSlider = document.getElementById('run-slider');
function setRun(f){
  if (!T) return;
  const t0 = T.t[0], t1 = T.t[T.t.length-1], t = t0 + Math.min(Math.max(f,0),1) * (t1 - t0);
  const i = Math.min(search(T.t, t), T.t.length - 2 < 0 ? 0 : T.t.length - 2);
  const j = Math.min(i + 1, T.t.length - 1), d = T.t[j] - T.t[i], u = d > 0 ? (t - T.t[i]) / d : 0;
  const lerp = (a) => (a[i] === null || a[j] === null) ? null : a[i] + u * (a[j] - a[i]);
  const xt = lerp(T.xt), yt = lerp(T.yt), xe = lerp(T.xe), ye = lerp(T.ye);
  const mt = document.getElementById('marker-true'), me = document.getElementById('marker-est');
  if (xt !== null && mt) { mt.setAttribute('cx', xt); mt.setAttribute('cy', -yt); svg.dataset.trueX = xt.toFixed(6); svg.dataset.trueY = yt.toFixed(6); }
  if (xe !== null && me) { me.setAttribute('cx', xe); me.setAttribute('cy', -ye); svg.dataset.estX = xe.toFixed(6); svg.dataset.estY = ye.toFixed(6); }
  svg.dataset.runT = t.toFixed(4);
  const err = (xt !== null && xe !== null) ? ' \u00b7 |est - true| = ' + Math.hypot(xe-xt, ye-yt).toFixed(3) + ' m' : '';
  document.getElementById('run-readout').textContent = 't = ' + t.toFixed(1) + ' s of ' + t1.toFixed(1) + ' s' + err;
}
if (runSlider) runSlider.addEventListener('input', () => setRun(parseFloat(runSlider.value)));
// play buttons
function player(btn, slider, fn, seconds){
  if (!btn) return;
  let raf = null, last = null;
  function step(ts){
    if (last !== null){ let v = parseFloat(slider.value) + (ts - last) / 1000 / seconds; if (v >= 1){ v = 1; } slider.value = v; fn(v); if (v >= 1){ stop(); return; } }
    last = ts; raf = requestAnimationFrame(step);
  }
  function stop(){ if (raf) cancelAnimationFrame(raf); raf = null; last = null; btn.textContent = 'play'; }
  btn.addEventListener('click', () => { if (raf){ stop(); return; } if (parseFloat(slider.value) >= 1) slider.value = 0; btn.textContent = 'pause'; raf = requestAnimationFrame(step); });
}
player(document.getElementById('route-play'), routeSlider, setRoute, 12);
player(document.getElementById('run-play'), runSlider, setRun, 12);
// zoom (wheel, about the cursor) and pan (drag)
const home = svg.dataset.viewbox.split(' ').map(Number);
let vb = home.slice();
const r0 = parseFloat(marker.getAttribute('r'));
function apply(){
  svg.setAttribute('viewBox', vb.join(' '));
  const r = r0 * vb[2] / home[2];
  svg.querySelectorAll('circle.marker').forEach(c => c.setAttribute('r', r));
  svg.dataset.zoom = (home[2] / vb[2]).toFixed(4);
}
function toUser(ev){ const p = svg.createSVGPoint(); p.x = ev.clientX; p.y = ev.clientY; return p.matrixTransform(svg.getScreenCTM().inverse()); }
svg.addEventListener('wheel', (ev) => {
  ev.preventDefault();
  const k = Math.exp(Math.max(-1, Math.min(1, ev.deltaY * 0.0015)));
  const p = toUser(ev);
  vb = [p.x - (p.x - vb[0]) * k, p.y - (p.y - vb[1]) * k, vb[2] * k, vb[3] * k];
  apply();
}, {passive: false});
let drag = null;
svg.addEventListener('pointerdown', (ev) => {
  drag = {x: ev.clientX, y: ev.clientY, vb: vb.slice()};
  try { svg.setPointerCapture(ev.pointerId); } catch (e) { /* synthetic pointer */ }
  svg.classList.add('drag');
});
svg.addEventListener('pointermove', (ev) => {
  if (!drag) return;
  const rect = svg.getBoundingClientRect();
  const s = Math.max(drag.vb[2] / rect.width, drag.vb[3] / rect.height);
  vb = [drag.vb[0] - (ev.clientX - drag.x) * s, drag.vb[1] - (ev.clientY - drag.y) * s, drag.vb[2], drag.vb[3]];
  apply();
});
function endDrag(){ drag = null; svg.classList.remove('drag'); }
svg.addEventListener('pointerup', endDrag); svg.addEventListener('pointercancel', endDrag);
function reset(){ vb = home.slice(); apply(); }
svg.addEventListener('dblclick', reset);
document.getElementById('zoom-reset').addEventListener('click', reset);
// initial state, and the test hooks in the URL hash: #test-slider=0.5&test-run=0.25&test-zoom=2
const h = new URLSearchParams(location.hash.replace(/^#/, ''));
const fr = h.has('test-slider') ? parseFloat(h.get('test-slider')) : 0;
routeSlider.value = fr; setRoute(fr);
if (runSlider){ const fu = h.has('test-run') ? parseFloat(h.get('test-run')) : 0; runSlider.value = fu; setRun(fu); }
if (h.has('test-zoom')){ const z = parseFloat(h.get('test-zoom')); const cx = vb[0] + vb[2]/2, cy = vb[1] + vb[3]/2; vb = [cx - vb[2]/z/2, cy - vb[3]/z/2, vb[2]/z, vb[3]/z]; apply(); }
const box = svg.getBoundingClientRect(), cx = box.left + box.width / 2, cy = box.top + box.height / 2;
if (h.has('test-wheel')) svg.dispatchEvent(new WheelEvent('wheel', {deltaY: parseFloat(h.get('test-wheel')), clientX: cx, clientY: cy, bubbles: true, cancelable: true}));
if (h.has('test-drag')){
  const d = h.get('test-drag').split(',').map(Number), o = {clientX: cx, clientY: cy, pointerId: 1, bubbles: true};
  svg.dispatchEvent(new PointerEvent('pointerdown', o));
  svg.dispatchEvent(new PointerEvent('pointermove', Object.assign({}, o, {clientX: cx + d[0], clientY: cy + d[1]})));
  svg.dispatchEvent(new PointerEvent('pointerup', Object.assign({}, o, {clientX: cx + d[0], clientY: cy + d[1]})));
}
svg.dataset.routeLength = L.toFixed(6);
document.body.dataset.reportReady = '1';
})();
"""


def build_report_html(run_dir: Path) -> str:
    """The report page of ``run_dir`` as a string."""
    run_dir = Path(run_dir)
    raw_yaml = None
    with contextlib.suppress(OSError):
        raw_yaml = (run_dir / "mission.resolved.yaml").read_text(encoding="utf-8")
    mission = yaml.safe_load(raw_yaml) if raw_yaml else None
    mission = mission if isinstance(mission, dict) else None
    metrics = _read_json(run_dir / "metrics.json")
    path_doc = _read_json(run_dir / "path.geojson")
    cells = _read_json(run_dir / "cells.geojson")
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
    subtitle = f"{kind} report · {_e(run_dir.name)}"
    if mission and mission.get("covplan_version"):
        subtitle += f" · covplan {_e(mission['covplan_version'])}"
    script = f"<script id='report-data' type='application/json'>{_json_script(data)}</script>"
    js = f"<script>{_JS}</script>" if data["route"] else ""
    return (
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>"
        "<meta name='viewport' content='width=device-width,initial-scale=1'>"
        f"<title>covplan report: {_e(name)}</title><style>{_CSS}</style></head><body>"
        f"<header><h1>{_e(name)}</h1><p>{subtitle}</p></header><main>"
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


# ----- study ----------------------------------------------------------------------------------


def _inline_md(text: str) -> str:
    t = _e(text)
    t = re.sub(r"`([^`]+)`", r"<code>\1</code>", t)
    t = re.sub(r"\*\*([^*]+)\*\*", r"<b>\1</b>", t)
    return re.sub(r"(?<!\*)\*([^*]+)\*(?!\*)", r"<i>\1</i>", t)


def markdown_to_html(md: str) -> str:
    """A small Markdown subset: headings, pipe tables, lists, code blocks, paragraphs."""
    out: list[str] = []
    lines = md.splitlines()
    i = 0
    while i < len(lines):
        line = lines[i]
        s = line.strip()
        if s.startswith("```"):
            j = i + 1
            while j < len(lines) and not lines[j].strip().startswith("```"):
                j += 1
            out.append("<pre>" + _e("\n".join(lines[i + 1 : j])) + "</pre>")
            i = j + 1
        elif m := re.match(r"^(#{1,6})\s+(.*)", s):
            lvl = min(len(m.group(1)) + 1, 6)
            out.append(f"<h{lvl}>{_inline_md(m.group(2))}</h{lvl}>")
            i += 1
        elif s.startswith("|") and i + 1 < len(lines) and re.match(r"^\|?\s*:?-{2,}", lines[i + 1].strip()):
            def cells(row: str) -> list[str]:
                return [c.strip() for c in row.strip().strip("|").split("|")]

            head = cells(s)
            j = i + 2
            body = []
            while j < len(lines) and lines[j].strip().startswith("|"):
                body.append(cells(lines[j]))
                j += 1
            th = "".join(f"<th>{_inline_md(c)}</th>" for c in head)
            tb = "".join("<tr>" + "".join(
                f"<td class='{'num' if _float(c) is not None else ''}'>{_inline_md(c)}</td>" for c in r) + "</tr>"
                for r in body)
            out.append(f"<table class='grid'><thead><tr>{th}</tr></thead><tbody>{tb}</tbody></table>")
            i = j
        elif re.match(r"^[-*+]\s+", s):
            items = []
            while i < len(lines) and re.match(r"^[-*+]\s+", lines[i].strip()):
                item = re.sub(r"^[-*+]\s+", "", lines[i].strip())
                items.append(f"<li>{_inline_md(item)}</li>")
                i += 1
            out.append("<ul>" + "".join(items) + "</ul>")
        elif not s:
            i += 1
        else:
            para = [s]
            i += 1
            while i < len(lines) and lines[i].strip() and not re.match(r"^(#|\||[-*+]\s|```)", lines[i].strip()):
                para.append(lines[i].strip())
                i += 1
            out.append(f"<p>{_inline_md(' '.join(para))}</p>")
    return "\n".join(out)


def _group_columns(rows: list[dict[str, str]], numeric: list[str]) -> list[str]:
    """The columns a study varies: text columns with several values, and dotted axis paths."""
    skip = {"seed", "status", "error", "run", "run_dir", "index", "repeat"}
    out = []
    for c in rows[0]:
        if c.lower() in skip:
            continue
        distinct = {r.get(c) for r in rows}
        if 1 < len(distinct) < len(rows) and (c not in numeric or "." in c):
            out.append(c)
    return out


def _bar_charts(rows: list[dict[str, str]]) -> str:
    """One small SVG bar chart per varying numeric column: its mean per combination of the axes."""
    if not rows:
        return ""
    if "status" in rows[0]:
        rows = [r for r in rows if r.get("status") in ("ok", "", None)] or rows
    cols = list(rows[0])
    numeric = [c for c in cols if all(_float(r.get(c)) is not None for r in rows if r.get(c) not in ("", None))
               and any(_float(r.get(c)) is not None for r in rows)]
    group_cols = _group_columns(rows, numeric)
    groups: dict[str, list[dict[str, str]]] = {}
    for r in rows:
        key = ", ".join(f"{r.get(c)}" for c in group_cols) or "all"
        groups.setdefault(key, []).append(r)
    charts = []
    for c in numeric:
        if c in group_cols or c.lower() in ("seed", "repeat", "run", "index"):
            continue
        if len({r.get(c) for r in rows}) < 2:
            continue  # the same in every run: nothing to compare
        means = []
        for g, rs in groups.items():
            vals = [v for v in (_float(r.get(c)) for r in rs) if v is not None]
            if vals:
                means.append((g, sum(vals) / len(vals), len(vals)))
        if not means:
            continue
        top = max(abs(m) for _, m, _ in means) or 1.0
        bh, w, lw = 22, 460, 170
        h = bh * len(means) + 10
        bars = "".join(
            f"<text x='0' y='{5 + k * bh + 15}'>{_e(g[:28])}</text>"
            f"<rect x='{lw}' y='{5 + k * bh + 3}' width='{max(1.0, abs(m) / top * (w - lw - 120)):.1f}' height='{bh - 6}' fill='#5c85d6'/>"
            f"<text x='{lw + abs(m) / top * (w - lw - 120) + 6:.1f}' y='{5 + k * bh + 15}'>{_e(format_value(m))} (n={n})</text>"
            for k, (g, m, n) in enumerate(means)
        )
        label, unit = metric_unit(c)
        charts.append(f"<figure><svg class='chart' viewBox='0 0 {w} {h}' width='{w}' height='{h}'>{bars}</svg>"
                      f"<figcaption>mean {_e(label)}{' [' + _e(unit) + ']' if unit and unit != 'count' else ''}"
                      f" by {_e(', '.join(group_cols) or 'all')}</figcaption></figure>")
        if len(charts) >= 12:
            break
    if not charts:
        return ""
    return f"<section id='plots'><h2>Plots</h2><div class='figs'>{''.join(charts)}</div></section>"


_SORT_JS = r"""
document.querySelectorAll('table.sortable').forEach(function(t){
  t.querySelectorAll('thead th').forEach(function(th, col){
    th.addEventListener('click', function(){
      const body = t.tBodies[0], rows = Array.from(body.rows), asc = th.dataset.dir !== 'asc';
      th.dataset.dir = asc ? 'asc' : 'desc';
      rows.sort(function(a, b){
        const x = a.cells[col].textContent, y = b.cells[col].textContent, nx = parseFloat(x), ny = parseFloat(y);
        const c = (!isNaN(nx) && !isNaN(ny)) ? nx - ny : x.localeCompare(y);
        return asc ? c : -c;
      });
      rows.forEach(function(r){ body.appendChild(r); });
    });
  });
});
document.body.dataset.reportReady = '1';
"""


def build_study_html(study_dir: Path) -> str:
    """The summary page of a study directory as a string."""
    study_dir = Path(study_dir)
    rows = _read_csv(study_dir / "results.csv")
    sections = []
    md_path = study_dir / "summary.md"
    if md_path.exists():
        sections.append("<section id='summary'>" + markdown_to_html(md_path.read_text(encoding="utf-8")) + "</section>")
    if rows:
        cols = list(rows[0])
        head = "".join(f"<th>{_e(c)}</th>" for c in cols)
        body = "".join(
            "<tr>" + "".join(
                f"<td class='num'>{_e(format_value(r.get(c)))}</td>" if _float(r.get(c)) is not None
                else f"<td>{_e(r.get(c, ''))}</td>" for c in cols) + "</tr>"
            for r in rows
        )
        sections.append(
            f"<section id='results'><h2>Results ({len(rows)} runs)</h2><p class='muted'>Click a header to sort.</p>"
            f"<div style='overflow:auto'><table id='results-table' class='grid sortable'><thead><tr>{head}</tr></thead>"
            f"<tbody>{body}</tbody></table></div></section>"
        )
        sections.append(_bar_charts(rows))
    pngs = sorted(study_dir.glob("*.png")) + sorted((study_dir / "figures").glob("*.png"))
    if pngs:
        figs = "".join(f"<figure><img alt='{_e(p.stem)}' src='{_png_data_uri(p)}'>"
                       f"<figcaption><code>{_e(p.relative_to(study_dir))}</code></figcaption></figure>" for p in pngs)
        sections.append(f"<section id='figures'><h2>Figures</h2><div class='figs'>{figs}</div></section>")
    if not sections:
        sections.append("<section><p class='muted'>No results.csv or summary.md in this study.</p></section>")
    title = _e(study_dir.name)
    return (
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>"
        f"<title>covplan study: {title}</title><style>{_CSS}</style></head><body>"
        f"<header><h1>{title}</h1><p>study summary</p></header><main>"
        + "".join(s for s in sections if s)
        + f"</main><script>{_SORT_JS}</script></body></html>\n"
    )


def is_study_dir(path: Path) -> bool:
    """A study directory has results.csv or summary.md and no path.geojson of its own."""
    path = Path(path)
    return not (path / "path.geojson").exists() and (
        (path / "results.csv").exists() or (path / "summary.md").exists()
    )


def write_study_report(study_dir: str | Path) -> Path:
    """Write ``study_dir/summary.html`` from results.csv / summary.md (and PNGs) and return it."""
    study_dir = Path(study_dir)
    out = study_dir / "summary.html"
    atomic_write_text(out, build_study_html(study_dir))
    return out
