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
    # candidates giving the same cells are planned once, labelled "a=b"
    paths = {lab: float(p) for labs, p in re.findall(r"([a-z_+=]+): path ([0-9.]+) m", note) for lab in labs.split("=")}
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


def test_auto_plans_candidates_with_the_same_cells_once(registry):
    """On a rectangle every decomposition is the rectangle: bcd and msa_ear_clip plan once."""
    from covplan.interfaces import PlanContext
    from covplan_plugins.decomposition.auto import Auto

    pattern = registry.get("pattern", "boustrophedon").cls()
    ctx = PlanContext(start=[0.0, 0.0], spacing=0.5, coverage_width=0.5, seed=0, pattern=pattern)
    labels = [lab for lab, *_ in Auto().alternatives(shapely.box(0, 0, 6, 4), ctx)]
    assert "msa_ear_clip=bcd" in labels
    assert len(labels) < len(Auto().candidates(shapely.box(0, 0, 6, 4)))
    plan = covplan.plan({"name": "box", "area": {"polygon": [[0, 0], [6, 0], [6, 4], [0, 4]]}, "decomposition": "auto"},
                        registry)
    note = next(n for n in plan.notes if n.startswith("decomposition auto chose"))
    assert "msa_ear_clip=bcd: path" in note and plan.metrics["coverage_met"] == 1.0


def test_the_time_budget_never_skips_the_first_two_candidates(registry):
    """msa_ear_clip (auto never loses to it) and rooms are planned however little time is left."""
    mission = _mission("auto")
    mission["decomposition"] = {"plugin": "auto", "time_budget_s": 1e-9}
    plan = covplan.plan(mission, registry)
    note = next(n for n in plan.notes if n.startswith("decomposition auto chose"))
    assert re.search(r"msa_ear_clip[a-z_+=]*: path", note) and re.search(r"rooms[a-z_+=]*: path", note)
    assert "skipped: over the time budget" in note


def test_the_plan_names_its_choice_and_a_narrowed_auto_plans_only_it(registry):
    """A re-plan sweeps what is left of the same floor with the candidate the plan chose: the
    plan names it, and ``narrowed`` gives an auto of that one candidate, which plans the same."""
    from covplan_plugins.decomposition.auto import Auto

    plan = covplan.plan(_mission("auto"), registry)
    note = next(n for n in plan.notes if n.startswith("decomposition auto chose"))
    assert plan.chosen and note.startswith(f"decomposition auto chose {plan.chosen} (")
    one = Auto().narrowed(plan.chosen)
    assert one.params.candidates == [plan.chosen.split("=")[0]]
    again = covplan.plan(dict(_mission("auto"), decomposition={"plugin": "auto", "candidates": one.params.candidates}),
                         registry)
    assert again.metrics["auto_candidates"] == 1.0
    assert again.metrics["path_length_m"] == plan.metrics["path_length_m"]
    assert Auto().narrowed("not_a_candidate").params.candidates == Auto().params.candidates
    assert covplan.plan(_mission("bcd"), registry).chosen == ""  # no choice made
