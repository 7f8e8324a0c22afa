"""``decomposition: auto`` plans its candidates and keeps the shortest plan meeting the target."""

from __future__ import annotations

import re
from types import SimpleNamespace

import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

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
    assert "msa_ear_clip" in paths  # the first candidate is always finished
    assert plan.metrics["coverage_met"] == 1.0
    # the chosen plan is no longer than any candidate finished that, planned alone, meets the target
    for name in {"bcd", "msa_ear_clip"} & set(paths):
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


@settings(max_examples=60, deadline=None, derandomize=True, database=None)
@given(figures=st.lists(st.tuples(st.floats(10, 500), st.floats(0, 50), st.floats(0.8, 1.0)), min_size=1, max_size=12),
       finished=st.integers(0, 5))
def test_the_first_finished_are_the_baseline_and_the_most_promising(figures, finished):
    """Drafts ranked by drive cost plus the fills their coverage lacks: the first candidate and
    the ``finished`` best are finished first (every one where ``finished`` is 0), then the rest
    in that order."""
    from covplan.planner import FILL_FACTOR, Draft, drive_cost, finishing_order

    drafts = {k: (Draft(SimpleNamespace(metrics={"path_length_m": p, "turning_rev": r, "coverage_ratio": c}),
                        None), 0.0)
              for k, (p, r, c) in enumerate(figures)}
    first, rest = finishing_order(drafts, finished, 100.0, 0.5, 1.0)
    assert sorted(first + rest) == list(drafts)
    if finished == 0:
        assert rest == [] and first == sorted(first)
        return
    assert first[0] == 0 and len(first) <= finished + 1
    most = max(c for _, _, c in figures)

    def estimate(k):
        return drive_cost(drafts[k][0].rough, 1.0) + FILL_FACTOR * (most - figures[k][2]) * 100.0 / 0.5

    promised = [k for k in first if k != 0 or len(first) <= finished]
    worst_first = max(estimate(k) for k in promised)
    assert all(estimate(k) >= worst_first - 1e-9 for k in rest)
    assert [estimate(k) for k in first[1:]] == sorted(estimate(k) for k in first[1:])
    assert [estimate(k) for k in rest] == sorted(estimate(k) for k in rest)


def test_auto_finishes_more_candidates_while_none_meets_the_target(registry, monkeypatch):
    """When the candidates finished first all fall short of the target, the next in the ranking
    are finished until one meets it (here: every one, since none can)."""
    import covplan.planner as planner

    mission = _mission("auto")
    mission["decomposition"] = {"plugin": "auto", "finished_candidates": 1}
    plan = covplan.plan(mission, registry)
    note = next(n for n in plan.notes if n.startswith("decomposition auto chose"))
    assert "ranked below those finished" in note and plan.metrics["coverage_met"] == 1.0

    def never_met(plan, *args, **kwargs):
        plan.metrics.update(coverage_target=1.0, coverage_met=0.0, reachable_ratio=1.0)
        return []

    monkeypatch.setattr(planner, "coverage_check", never_met)
    plan = covplan.plan(mission, registry)
    note = next(n for n in plan.notes if n.startswith("decomposition auto chose"))
    assert "not finished" not in note and "none meets the coverage target" in note


def test_past_the_time_budget_only_the_baseline_and_the_most_promising_are_finished(registry):
    mission = _mission("auto")
    mission["decomposition"] = {"plugin": "auto", "time_budget_s": 1e-9, "always_planned": 4}
    plan = covplan.plan(mission, registry)
    note = next(n for n in plan.notes if n.startswith("decomposition auto chose"))
    assert len(re.findall(r": path [0-9.]+ m", note)) == 2
    assert "msa_ear_clip" in re.findall(r"([a-z_+=]+): path", note)[0]
    assert note.count("over the time budget") >= 2
