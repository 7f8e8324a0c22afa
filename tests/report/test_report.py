"""report.html and summary.html without a browser: structure, self-containment, data."""

from __future__ import annotations

import base64
import json
import re
import shutil
from html.parser import HTMLParser
from pathlib import Path

import click
import numpy as np
import pytest
from click.testing import CliRunner

from covplan.errors import CovplanError
from covplan.report import format_value, metric_unit, write_report, write_study_report


class Page(HTMLParser):
    """Every start tag with its attributes, the text of each element id, and a tag-balance check."""

    VOID = {"meta", "img", "br", "input", "link", "hr", "source", "wbr"}
    SVG_VOID = {"polyline", "circle", "rect", "line", "path", "image", "polygon"}

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.tags: list[tuple[str, dict[str, str]]] = []
        self.stack: list[str] = []
        self.text: dict[str, str] = {}
        self._capture: list[tuple[str, list[str]]] = []

    def handle_starttag(self, tag, attrs):
        a = {k: v or "" for k, v in attrs}
        self.tags.append((tag, a))
        if tag not in self.VOID:
            self.stack.append(tag)
            self._capture.append((a.get("id", ""), []))

    def handle_startendtag(self, tag, attrs):
        self.tags.append((tag, {k: v or "" for k, v in attrs}))

    def handle_endtag(self, tag):
        if tag in self.VOID:
            return
        assert self.stack and self.stack[-1] == tag, f"unbalanced </{tag}> (open: {self.stack[-3:]})"
        self.stack.pop()
        ident, chunks = self._capture.pop()
        if ident:
            self.text[ident] = "".join(chunks)
        if self._capture:
            self._capture[-1][1].extend(chunks)

    def handle_data(self, data):
        if self._capture:
            self._capture[-1][1].append(data)

    def find(self, tag: str | None = None, **attrs: str) -> list[dict[str, str]]:
        return [a for t, a in self.tags if (tag is None or t == tag)
                and all(a.get(k.replace("_", "-")) == v for k, v in attrs.items())]


def parse(path: Path) -> Page:
    p = Page()
    p.feed(path.read_text(encoding="utf-8"))
    p.close()
    assert not p.stack, f"unclosed tags: {p.stack}"
    return p


def assert_self_contained(text: str, page: Page) -> None:
    for _tag, a in page.tags:
        for key in ("src", "href", "xlink:href", "action", "data"):
            v = a.get(key, "")
            assert not re.match(r"\s*(https?:)?//", v), f"external reference {key}={v[:80]}"
    assert "http://" not in text and "https://" not in text, "the page mentions a network URL"
    assert "<link" not in text and "@import" not in text and "url(" not in text


def test_plan_report_self_contained_with_metrics_figures_and_svg(plan_run: Path) -> None:
    out = write_report(plan_run)
    assert out == plan_run / "report.html"
    text = out.read_text(encoding="utf-8")
    page = parse(out)
    assert_self_contained(text, page)
    # figures: the three plan PNGs, inline and decodable
    imgs = page.find("img")
    assert sorted(a["alt"] for a in imgs) == ["area", "decomposition", "path"]
    for a in imgs:
        assert a["src"].startswith("data:image/png;base64,")
        raw = base64.b64decode(a["src"].split(",", 1)[1])
        assert raw[:8] == b"\x89PNG\r\n\x1a\n" and len(raw) > 1000
    # metrics: one row per key, units from the suffixes
    metrics = json.loads((plan_run / "metrics.json").read_text())
    rows = {a["data-key"] for a in page.find("tr") if "data-key" in a}
    assert rows == set(metrics)
    assert page.find("table", id="metrics-table")
    m_row = re.search(r"<tr data-key='path_length_m'>(.*?)</tr>", text).group(1)
    assert f"{metrics['path_length_m']:.4f}".rstrip("0") in m_row and "<td>m</td>" in m_row
    assert "<td>m²</td>" in re.search(r"<tr data-key='area_m2'>(.*?)</tr>", text).group(1)
    # the plan viewer: svg, one cell path per cell, route polylines by kind, marker, slider
    assert page.find("svg", id="plan-svg") and page.find("circle", id="marker")
    assert page.find("input", id="route-slider", type="range")
    cells = json.loads((plan_run / "cells.geojson").read_text())["features"]
    assert len([a for a in page.find("path") if a.get("class") == "cell"]) == len(cells)
    kinds = {a["class"].split()[1] for a in page.find("polyline") if a.get("class", "").startswith("route ")}
    assert kinds == {"sweep", "turn", "transit"}
    assert "Mission" in text and ">in_order<" in text and ">whole<" in text
    assert not page.find("input", id="run-slider"), "a plan has no run to replay"


def test_route_data_is_the_path(plan_run: Path) -> None:
    write_report(plan_run)
    page = parse(plan_run / "report.html")
    data = json.loads(page.text["report-data"])
    path = next(f for f in json.loads((plan_run / "path.geojson").read_text())["features"]
                if f["properties"]["role"] == "path")
    xy = np.asarray(path["geometry"]["coordinates"])
    np.testing.assert_allclose(np.column_stack((data["route"]["x"], data["route"]["y"])), xy, atol=1e-6)
    assert set(data["route"]["kind"]) == {"sweep", "turn", "transit"}
    assert data["traj"] is None


def test_online_run_report_has_replans_trajectory_map_and_coverage(online_run: Path) -> None:
    out = write_report(online_run)
    text = out.read_text(encoding="utf-8")
    page = parse(out)
    assert_self_contained(text, page)
    assert page.find("table", id="replans-table")
    replans = page.text["replans-table"]
    assert "deviation" in replans and "area_update" in replans and "cross-track error 0.62 m" in replans
    assert "Re-plans (2)" in text
    assert page.find("polyline", id="traj-true") and page.find("polyline", id="traj-est")
    assert page.find("circle", id="marker-true") and page.find("input", id="run-slider")
    img = page.find("image", id="slam-map")
    assert img and img[0]["href"].startswith("data:image/png;base64,")
    assert float(img[0]["width"]) == pytest.approx(7.0) and float(img[0]["height"]) == pytest.approx(6.0)
    assert page.find("section", id="coverage")
    data = json.loads(page.text["report-data"])
    assert len(data["traj"]["t"]) == 400
    assert "run report" in text


def test_run_without_ground_truth_reports_the_estimate_only(estimated_run: Path) -> None:
    out = write_report(estimated_run)
    page = parse(out)
    assert page.find("polyline", id="traj-est") and page.find("circle", id="marker-est")
    assert not page.find("polyline", id="traj-true") and not page.find("circle", id="marker-true")
    assert page.find("input", id="run-slider")
    assert "estimated poses only" in out.read_text(encoding="utf-8")
    data = json.loads(page.text["report-data"])
    assert set(data["traj"]["xt"]) == {None} and None not in data["traj"]["xe"]
    metrics = page.text["metrics-table"]
    assert "ate rmse" in metrics and "n/a" in metrics


def test_report_tolerates_missing_optional_files(tmp_path: Path, plan_run: Path) -> None:
    d = tmp_path / "bare"
    shutil.copytree(plan_run, d)
    shutil.rmtree(d / "figures")
    (d / "cells.geojson").unlink()
    (d / "mission.resolved.yaml").unlink()
    (d / "report.html").unlink(missing_ok=True)
    page = parse(write_report(d))
    assert not page.find("img") and page.find("svg", id="plan-svg")
    assert not [a for a in page.find("path") if a.get("class") == "cell"]
    with pytest.raises(CovplanError, match="not a covplan run directory"):
        write_report(tmp_path)


@pytest.mark.parametrize(
    ("key", "label", "unit"),
    [
        ("path_length_m", "path length", "m"),
        ("area_m2", "area", "m²"),
        ("planning_time_s", "planning time", "s"),
        ("sweep_angle_deg", "sweep angle", "°"),
        ("coverage_ratio", "coverage ratio", "ratio"),
        ("step_ms", "step", "ms"),
        ("n_cells", "n cells", "count"),
        ("efficiency", "efficiency", ""),
    ],
)
def test_metric_units(key: str, label: str, unit: str) -> None:
    assert metric_unit(key) == (label, unit)


def test_format_value() -> None:
    assert format_value(3.0) == "3"
    assert format_value(0.97616, "ratio") == "0.9762 (97.62 %)"
    assert format_value(165.99, "s") == "165.99 (2 min 46 s)"
    assert format_value(0.00695) == "0.00695"
    assert format_value(None) == "n/a"
    assert format_value(12345.678) == "12,345.7"


def test_study_report(tmp_path: Path, plan_run: Path) -> None:
    (tmp_path / "results.csv").write_text(
        "variant,seed,path_length_m,coverage_ratio\n"
        "full,0,50.5,0.98\nfull,1,51.5,0.97\nno_merge,0,60.0,0.95\nno_merge,1,62.0,0.94\n"
    )
    (tmp_path / "summary.md").write_text(
        "# Ablation\n\nThe **merge** step matters.\n\n| variant | path_length_m |\n|---|---|\n"
        "| full | 51.0 |\n| no_merge | 61.0 |\n\n- one\n- two\n"
    )
    shutil.copy(plan_run / "figures" / "path.png", tmp_path / "lengths.png")
    out = write_study_report(tmp_path)
    assert out == tmp_path / "summary.html"
    text = out.read_text(encoding="utf-8")
    page = parse(out)
    assert_self_contained(text, page)
    assert text.count("<tr>") >= 4 + 2 + 2  # results rows, markdown rows, headers
    assert "<h2>Ablation</h2>" in text and "<b>merge</b>" in text and "<li>two</li>" in text
    assert page.find("table", id="results-table")
    # bar chart of the mean path length per variant: 51.0 and 61.0
    assert "mean path length [m] by variant" in text and "51 (n=2)" in text and "61 (n=2)" in text
    assert page.find("img")[0]["src"].startswith("data:image/png;base64,")


def test_report_command_on_run_and_study(tmp_path: Path, plan_run: Path) -> None:
    from covplan.commands import covplan_add_commands
    from covplan.commands.report import command

    group = click.Group()
    covplan_add_commands(cli=group)
    assert {"report", "export"} <= set(group.commands)
    res = CliRunner().invoke(command, [str(plan_run)])
    assert res.exit_code == 0, res.output
    assert res.output.strip() == str(plan_run / "report.html")
    (tmp_path / "results.csv").write_text("variant,x_m\na,1\n")
    res = CliRunner().invoke(command, [str(tmp_path)])
    assert res.exit_code == 0 and res.output.strip() == str(tmp_path / "summary.html")
