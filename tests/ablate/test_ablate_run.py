"""Running studies: rows in SQLite, a failing run recorded without stopping, outputs, CLI, Ray."""

from __future__ import annotations

import csv
import importlib.util
import json
import sqlite3
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

from covplan.ablate import run_study
from covplan.errors import CovplanError

STUDY = {
    "name": "run-test",
    "base": "missions/base.yaml",
    "areas": ["areas/*.geojson"],
    "seeds": [1, 2],
    "axes": {"decomposition.plugin": ["whole", "boom"], "robot.coverage_width": [0.5, 1.0]},
    "metrics": ["path_length_m", "turns", "coverage_ratio", "planning_time_s", "length_ratio"],
}


def _rows(db: Path) -> list[dict]:
    con = sqlite3.connect(db)
    con.row_factory = sqlite3.Row
    try:
        return [dict(r) for r in con.execute("SELECT * FROM runs ORDER BY point_index")]
    finally:
        con.close()


def test_failing_runs_are_recorded_and_the_study_goes_on(write_study, study_dir: Path, stub_factory):
    path = write_study(STUDY)
    result = run_study(path, workers=2, registry_factory=stub_factory, progress="none")
    assert result.out_dir == study_dir / "run-test"  # default: next to the study, named after it
    assert (result.total, result.ran, result.ok, result.failed) == (24, 24, 12, 12)
    rows = _rows(result.db_path)
    assert len(rows) == 24 and len({r["config_hash"] for r in rows}) == 24
    for r in rows:
        axes = json.loads(r["axes"])
        if axes["decomposition.plugin"] == "boom":
            assert r["status"] == "failed"
            assert r["error"].startswith(f"RuntimeError: boom on seed {r['seed']}")
            assert json.loads(r["metrics"]) == {}
        else:
            assert r["status"] == "ok" and r["error"] is None
            m = json.loads(r["metrics"])
            assert m["path_length_m"] > 0 and 0.9 < m["coverage_ratio"] <= 1.0
            assert r["run_s"] > 0 and r["finished_at"] >= r["started_at"]
    con = sqlite3.connect(result.db_path)
    assert con.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    n_long = con.execute("SELECT COUNT(*) FROM metrics WHERE name = 'path_length_m'").fetchone()[0]
    assert n_long == 12
    con.close()


def test_results_csv_is_tidy(write_study, stub_factory):
    result = run_study(write_study(STUDY), workers=2, registry_factory=stub_factory, progress="none")
    with open(result.out_dir / "results.csv", newline="") as f:
        table = list(csv.DictReader(f))
    header = list(table[0])
    assert header[:4] == ["area", "seed", "decomposition.plugin", "robot.coverage_width"]
    assert header[4:9] == STUDY["metrics"]  # the requested metrics first, then every other one
    assert "n_vertices" in header and header[-2:] == ["status", "error"]
    assert len(table) == 24
    assert {(r["area"], r["seed"]) for r in table} == {(a, s) for a in ("r1", "r2", "r3") for s in ("1", "2")}
    ok = [r for r in table if r["status"] == "ok"]
    assert all(r["decomposition.plugin"] == "whole" and float(r["path_length_m"]) > 0 for r in ok)
    assert all(r["error"] == "" for r in ok)
    failed = [r for r in table if r["status"] == "failed"]
    assert all(r["path_length_m"] == "" and "boom" in r["error"] for r in failed)
    figures = {p.name for p in (result.out_dir / "figures").iterdir()}
    assert {"box_path_length_m.png", "box_turns.png", "length_ratio_vs_vertices.png"} <= figures
    assert "## Failed runs (12)" in (result.out_dir / "summary.md").read_text()


def test_existing_results_need_resume_or_overwrite(write_study, stub_factory, tmp_path: Path):
    path = write_study(dict(STUDY, axes={"robot.coverage_width": [1.0]}))
    out = tmp_path / "out"
    first = run_study(path, out, workers=1, registry_factory=stub_factory, progress="none")
    assert first.ran == 6
    with pytest.raises(CovplanError, match="--resume"):
        run_study(path, out, workers=1, registry_factory=stub_factory, progress="none")
    again = run_study(path, out, workers=1, registry_factory=stub_factory, progress="none", overwrite=True)
    assert again.ran == 6 and len(_rows(again.db_path)) == 6


def test_log_lines_when_not_a_terminal(write_study, stub_factory):
    import io

    stream = io.StringIO()
    run_study(write_study(STUDY), workers=1, registry_factory=stub_factory, progress="auto", stream=stream,
              figures=False)
    text = stream.getvalue()
    assert "24 grid points (4 combinations x 3 areas x 2 seeds)" in text
    assert "24/24 done (ok 12, failed 12)" in text and "runs/s" in text and "ETA" in text
    assert text.count("FAILED point") == 12


def test_cli_ablate(write_study, stub_factory, monkeypatch, tmp_path: Path):
    import covplan.plugins as plugins
    from covplan.cli import cli
    from covplan.commands import ablate as ablate_cmd

    # the CLI uses the default registry; give it the test plugins (workers fork and inherit it)
    monkeypatch.setattr(plugins, "_default", (plugins.get_plugin_manager(), stub_factory()))
    cli.add_command(ablate_cmd.command)
    path = write_study(STUDY)
    out = tmp_path / "cli-out"
    res = CliRunner().invoke(cli, ["ablate", str(path), "--out", str(out), "--workers", "2", "--no-figures"])
    assert res.exit_code == 0, res.output
    assert "24 grid points: ran 24" in res.output and "ok 12, failed 12" in res.output
    assert len(_rows(out / "results.sqlite")) == 24
    res = CliRunner().invoke(cli, ["ablate", str(path), "--out", str(out), "--resume", "--no-figures"])
    assert res.exit_code == 0 and "ran 0, kept 24" in res.output
    bad = write_study(dict(STUDY, axes={"decomposition.plugin": ["whole", "nonesuch"]}), "bad.yaml")
    res = CliRunner().invoke(cli, ["ablate", str(bad), "--out", str(tmp_path / "bad")])
    assert res.exit_code == 2
    line = next(i for i, t in enumerate(bad.read_text().splitlines(), 1) if "decomposition.plugin" in t)
    assert f"bad.yaml:{line}, field 'axes.decomposition.plugin': grid point" in res.output
    assert not (tmp_path / "bad" / "results.sqlite").exists()  # nothing ran


def test_ray_missing_is_a_clear_error(write_study, stub_factory, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)
    path = write_study(dict(STUDY, axes={"robot.coverage_width": [1.0]}))
    with pytest.raises(CovplanError, match=r"pip install 'covplan-slam\[ray\]'"):
        run_study(path, executor="ray", registry_factory=stub_factory, progress="none")


@pytest.mark.skipif(importlib.util.find_spec("ray") is None,
                    reason="Ray is not installed (pip install 'covplan-slam[ray]'); the ray executor is untested")
def test_ray_executor_on_a_local_instance(write_study, stub_factory):
    import ablate_stubs
    import ray
    from ray import cloudpickle

    cloudpickle.register_pickle_by_value(ablate_stubs)  # the Ray workers cannot import the test folder
    try:
        path = write_study(STUDY)
        result = run_study(path, executor="ray", workers=2, registry_factory=stub_factory, progress="none",
                           figures=False)
    finally:
        cloudpickle.unregister_pickle_by_value(ablate_stubs)
    assert not ray.is_initialized()  # started and stopped by run_study
    assert (result.ran, result.ok, result.failed) == (24, 12, 12)
    rows = _rows(result.db_path)
    assert len({r["config_hash"] for r in rows}) == 24
    assert all("boom" in r["error"] for r in rows if r["status"] == "failed")


def test_progress_bar_shows_done_total_and_rate(write_study, stub_factory):
    import io

    stream = io.StringIO()
    path = write_study(dict(STUDY, axes={"robot.coverage_width": [1.0]}))
    run_study(path, workers=1, registry_factory=stub_factory, progress="bar", stream=stream, figures=False)
    text = stream.getvalue()
    assert "6/6" in text and "run/s" in text and "ok=6" in text
