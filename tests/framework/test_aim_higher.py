"""A plan whose fills fell short of the coverage target once the route was fitted to the free
space is touched up again, the fills aiming the shortfall higher (``PatternPlanner.aiming_higher``),
and a pattern without fills is not asked twice."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from covplan import planner
from covplan.mission import load_mission
from covplan.planner import plan_mission

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "decomposition"))
from plan_families import fam_star  # noqa: E402

ROUNDS = planner.AIM_ROUNDS


def _plan(registry, monkeypatch, poly, radius: float, rounds: int, spurs: str | None = "auto"):
    """The plan (msa_ear_clip: one candidate) and the spurs' headroom of each touch-up."""
    monkeypatch.undo()
    d = {"name": "aim", "area": {"polygon": [list(map(float, p)) for p in poly.exterior.coords[:-1]],
                                 "holes": [[list(map(float, p)) for p in r.coords[:-1]] for r in poly.interiors]},
         "robot": {"coverage_width": 0.5, "radius": radius}, "decomposition": "msa_ear_clip",
         "pattern": {"plugin": "boustrophedon", "gap_spurs_to": spurs}}
    mission = load_mission(d, registry)
    from covplan_plugins.pattern.boustrophedon import Boustrophedon

    aims: list[float] = []
    original = Boustrophedon.touch_up

    def recording(self, *args, **kwargs):
        aims.append(self.gap_spur_headroom)
        return original(self, *args, **kwargs)

    monkeypatch.setattr(Boustrophedon, "touch_up", recording)
    monkeypatch.setattr(planner, "AIM_ROUNDS", rounds)
    return plan_mission(mission, registry), aims


@settings(max_examples=6, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 2**31 - 1))
@example(seed=7003)  # two generated stars whose first touch-up fell short (benchmarks/bench_floors.py)
@example(seed=7004)
def test_a_plan_short_after_the_fit_is_touched_up_again_aiming_higher(registry, monkeypatch, seed):
    poly, _, _ = fam_star(np.random.default_rng(seed))
    once, aims_once = _plan(registry, monkeypatch, poly, 0.17, rounds=0)
    assert len(aims_once) == 1
    plan, aims = _plan(registry, monkeypatch, poly, 0.17, rounds=ROUNDS)
    assert aims[0] == 0.0
    assert plan.metrics["coverage_ratio"] >= once.metrics["coverage_ratio"] - 1e-12  # never worse
    if once.metrics["coverage_met"] < 1.0:
        # touched up again, each try aiming higher than the one before
        assert len(aims) >= 2 and all(b > a for a, b in zip(aims, aims[1:], strict=False))
    else:
        assert len(aims) == 1 and plan.metrics["coverage_ratio"] == once.metrics["coverage_ratio"]
    if plan.metrics["coverage_met"] < 1.0:
        assert any("short of the target" in n for n in plan.notes)


def test_a_pattern_without_fills_is_not_asked_again(registry, monkeypatch):
    poly, _, _ = fam_star(np.random.default_rng(7004))
    plan, aims = _plan(registry, monkeypatch, poly, 0.17, rounds=ROUNDS, spurs=None)
    assert len(aims) == 1 and plan.metrics["coverage_met"] == 0.0
    assert any("short of the target" in n for n in plan.notes)
