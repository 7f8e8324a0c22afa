"""The summary's paired comparison, on a tiny fixed study with known numbers."""

from __future__ import annotations

import statistics

import pytest

from covplan.ablate import expand_grid, load_study, paired_comparisons, run_study, summary_markdown

STUDY = {
    "name": "pairs",
    "base": "missions/base.yaml",
    "areas": ["areas/two.geojson"],          # r1, r2
    "seeds": [1, 2],
    "axes": {"stitching.plugin": ["classic", "modified"], "robot.coverage_width": [0.5, 1.0]},
    "metrics": ["path_length_m", "coverage_ratio"],
}

# path length per (stitching, width, area, seed); modified vs classic on the same (area, seed, width):
LENGTH = {
    ("classic", 0.5, "r1", 1): 10.0, ("modified", 0.5, "r1", 1): 8.0,    # win, ratio 0.8
    ("classic", 0.5, "r1", 2): 10.0, ("modified", 0.5, "r1", 2): 10.0,   # tie, 1.0
    ("classic", 0.5, "r2", 1): 20.0, ("modified", 0.5, "r2", 1): 25.0,   # loss, 1.25
    ("classic", 0.5, "r2", 2): 20.0, ("modified", 0.5, "r2", 2): 15.0,   # win, 0.75
    ("classic", 1.0, "r1", 1): 5.0, ("modified", 1.0, "r1", 1): 4.0,     # win, 0.8
    ("classic", 1.0, "r1", 2): 5.0, ("modified", 1.0, "r1", 2): 6.0,     # loss, 1.2
    ("classic", 1.0, "r2", 1): 9.0, ("modified", 1.0, "r2", 1): 3.0,     # win, 1/3
    ("classic", 1.0, "r2", 2): 9.0,                                      # modified failed: unpaired
}


def _rows(points):
    rows = {}
    for p in points:
        key = (p.axes["stitching.plugin"], p.axes["robot.coverage_width"], p.area, p.seed)
        length = LENGTH.get(key)
        # coverage: modified is always higher (a win), except one tie
        cov = 0.9 if key[0] == "classic" else (0.9 if key[2:] == ("r1", 2) else 0.95)
        rows[p.config_hash] = {
            "status": "ok" if length is not None else "failed",
            "error": None if length is not None else "PlanningError: nope",
            "metrics": {"path_length_m": length, "coverage_ratio": cov} if length is not None else {},
        }
    return rows


@pytest.fixture
def fixed(write_study):
    loaded = load_study(write_study(STUDY))
    points = expand_grid(loaded)
    assert len(points) == 16
    return loaded, points, _rows(points)


def test_paired_comparison_counts_and_median_ratio(fixed):
    loaded, points, rows = fixed
    stats = {(s.axis, s.a, s.b, s.metric): s for s in paired_comparisons(loaded, points, rows,
                                                                          loaded.study.metrics)}
    s = stats[("stitching.plugin", "classic", "modified", "path_length_m")]
    assert (s.pairs, s.wins, s.ties, s.losses) == (7, 4, 1, 2)
    assert s.median_ratio == pytest.approx(statistics.median([0.8, 1.0, 1.25, 0.75, 0.8, 1.2, 1 / 3]))
    c = stats[("stitching.plugin", "classic", "modified", "coverage_ratio")]
    assert (c.pairs, c.wins, c.ties, c.losses) == (7, 5, 2, 0)  # larger coverage is better
    # the other axis, paired on (area, seed, stitching): width 1.0 vs 0.5
    w = stats[("robot.coverage_width", 0.5, 1.0, "path_length_m")]
    assert (w.pairs, w.wins, w.ties, w.losses) == (7, 7, 0, 0)
    assert w.median_ratio == pytest.approx(statistics.median([0.5, 0.5, 0.45, 0.45, 0.5, 0.6, 0.12]))


def test_summary_markdown_tables(fixed):
    loaded, points, rows = fixed
    md = summary_markdown(loaded, points, rows)
    assert "grid points: 16; recorded: 16 (ok 15, failed 1)" in md
    assert "### `stitching.plugin`: modified vs classic" in md
    assert "| `path_length_m` | 7 | 4 | 1 | 2 | 0.8 |" in md
    # per combination: classic, 0.5 over r1/r2 x seeds 1/2 = 10, 10, 20, 20
    assert "| classic | 0.5 | 4 | 0 | 15 | 15 | 10 | 20 |" in md
    assert "| modified | 1.0 | 3 | 1 | 4.3333 | 4 | 3 | 6 |" in md
    assert "## Failed runs (1)" in md and "PlanningError: nope" in md


def test_paired_comparison_of_a_real_run(write_study, stub_factory):
    study = dict(STUDY, axes={"robot.coverage_width": [0.5, 1.0]}, metrics=["path_length_m", "turns"])
    result = run_study(write_study(study), workers=2, registry_factory=stub_factory, progress="none",
                       figures=False)
    md = (result.out_dir / "summary.md").read_text()
    # a wider swath always needs a shorter path with fewer turns over the same rectangle
    assert "| `path_length_m` | 4 | 4 | 0 | 0 |" in md
    assert "| `turns` | 4 | 4 | 0 | 0 |" in md
