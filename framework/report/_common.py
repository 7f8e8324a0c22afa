"""What the run page and the study page share: units and number formats, readers that
tolerate missing files, escaping, and the page's CSS and scripts (package data in ``assets/``)."""

from __future__ import annotations

import base64
import csv
import html
import json
import math
import re
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

# Longest suffix first: (key suffix, unit shown)
UNITS: tuple[tuple[str, str], ...] = (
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
COUNT_KEYS = re.compile(r"^(n_.+|turns|.*_count|iterations|replans)$")

FIGURE_CAPTIONS = {
    "area": "Area to cover, with the start point",
    "decomposition": "Decomposition into cells, with each cell's sweep pattern and visiting order",
    "path": "Total path: sweeps, turns and transits, from the start point",
    "driven": "Driven run: true and estimated trajectories over the SLAM map",
    "coverage": "Coverage over time",
}
KIND_COLORS = {"sweep": "#1565c0", "turn": "#2e7d32", "transit": "#e65100"}
CELL_COLORS = ("#8dd3c7", "#ffffb3", "#bebada", "#fb8072", "#80b1d3", "#fdb462", "#b3de69",
                "#fccde5", "#d9d9d9", "#bc80bd", "#ccebc5", "#ffed6f")
MAX_TRAJ_POINTS = 4000


# ----- small helpers --------------------------------------------------------------------------


def esc(x: Any) -> str:
    return html.escape(str(x), quote=True)


def read_json(p: Path) -> Any:
    try:
        return json.loads(p.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError):
        return None


def read_yaml(p: Path) -> Any:
    try:
        return yaml.safe_load(p.read_text(encoding="utf-8"))
    except (OSError, yaml.YAMLError):
        return None


def read_csv(p: Path) -> list[dict[str, str]]:
    try:
        with open(p, newline="", encoding="utf-8") as f:
            return list(csv.DictReader(f))
    except OSError:
        return []


def as_float(v: Any) -> float | None:
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) else None


def metric_unit(key: str) -> tuple[str, str]:
    """(label, unit) of a metrics key from its suffix: ``path_length_m`` -> ("path length", "m")."""
    for suffix, unit in UNITS:
        if key.endswith(suffix) and len(key) > len(suffix):
            label = key if unit == "ratio" else key[: -len(suffix)]
            return label.replace("_", " "), unit
    if COUNT_KEYS.match(key):
        return key.replace("_", " "), "count"
    return key.replace("_", " "), ""


def format_value(v: Any, unit: str = "") -> str:
    """A metric value for people: integers as such, 4-5 significant digits, ratios also in %."""
    f = as_float(v) if not isinstance(v, bool) else None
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


def png_data_uri(p: Path) -> str:
    return "data:image/png;base64," + base64.b64encode(p.read_bytes()).decode("ascii")


def json_script(obj: Any) -> str:
    """JSON safe inside a <script> element."""
    return json.dumps(obj, separators=(",", ":")).replace("</", "<\\/")


def rounded(v: float, nd: int = 6) -> float:
    return round(float(v), nd)


# ----- run data -------------------------------------------------------------------------------


def asset(name: str) -> str:
    """The text of ``assets/NAME`` (the pages' CSS and scripts, shipped as package data)."""
    return resources.files(__package__).joinpath("assets", name).read_text(encoding="utf-8")
