"""``decomposition: auto`` plans its candidates and keeps the shortest plan meeting the target."""

from __future__ import annotations

import re

import shapely

import covplan

L_SHAPE = [[0, 0], [12, 0], [12, 8], [6, 8], [6, 5], [0, 5]]


def _mission(decomposition: str) -> dict:
    return {"name": "auto", "area": {"polygon": L_SHAPE, "holes": [[[2, 1], [3, 1], [3, 2], [2, 2]]]},
            "decomposition": decomposition}


def test_auto_keeps_the_shortest_candidate_that_meets_the_target(registry):
    plan = covplan.plan(_mission("auto"), registry)
    note = next(n for n in plan.notes if n.startswith("decomposition auto chose"))
    paths = {lab: float(p) for lab, p in re.findall(r"([a-z_+]+): path ([0-9.]+) m", note)}
    assert {"bcd", "msa_ear_clip"} <= set(paths)
    assert plan.metrics["coverage_met"] == 1.0
    # the chosen plan is no longer than any candidate planned alone that meets the target
    for name in ("bcd", "msa_ear_clip"):
        alone = covplan.plan(_mission(name), registry)
        if alone.metrics["coverage_met"] == 1.0:
            assert plan.metrics["path_length_m"] <= alone.metrics["path_length_m"] + 1e-6


def test_auto_skips_candidates_not_installed(registry):
    from covplan_plugins.decomposition.auto import Auto, AutoParams

    auto = Auto(AutoParams(candidates=["no_such_plugin", "bcd"]))
    labels = [lab for lab, *_ in auto.alternatives(shapely.box(0, 0, 4, 4), None)]
    assert labels == ["bcd"]
