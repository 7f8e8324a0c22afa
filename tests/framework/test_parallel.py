"""Candidates planned side by side (``decomposition: {plugin: auto, workers: N}``): forked workers
give the plan one process gives, and the fork is refused where it is not safe."""

from __future__ import annotations

import os
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

import covplan
from covplan import parallel
from covplan.planner import Draft, draft_area

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "decomposition"))
from plan_families import FAMILIES  # noqa: E402
from test_plan_properties import mission_of  # noqa: E402


@pytest.fixture
def forks():
    """Skip where this platform does not fork, or another thread runs in the test process (a
    fork is then refused, and the jobs run here)."""
    import multiprocessing

    if "fork" not in multiprocessing.get_all_start_methods():
        pytest.skip("this platform does not fork")
    if not parallel.can_fork():
        pytest.skip(f"other threads run in this process: {[t.name for t in threading.enumerate()]}")


def _square_and_pid(state: int, item: int) -> tuple[int, int]:
    return state * item * item, os.getpid()


def _raises(state: int, item: int) -> int:
    if item == 2:
        raise ValueError(f"item {item} refused")
    return item


def test_fork_map_keeps_the_order_and_runs_in_other_processes(forks):
    out = parallel.fork_map(_square_and_pid, range(7), 3, workers=2)
    assert [v for v, _ in out] == [3 * i * i for i in range(7)]
    assert os.getpid() not in {pid for _, pid in out}


def test_a_job_that_raises_raises_here(forks):
    with pytest.raises(ValueError, match="item 2 refused"):
        parallel.fork_map(_raises, range(4), None, workers=2)


def test_one_worker_or_another_thread_running_plans_here():
    assert {pid for _, pid in parallel.fork_map(_square_and_pid, range(3), 1, workers=1)} == {os.getpid()}
    release = threading.Event()
    t = threading.Thread(target=release.wait)
    t.start()
    try:
        assert not parallel.can_fork() and parallel.workers_for(4, 10) == 1
        assert {pid for _, pid in parallel.fork_map(_square_and_pid, range(3), 1, workers=4)} == {os.getpid()}
    finally:
        release.set()
        t.join()


def _workers_there(state: None, item: int) -> int:
    return parallel.workers_for(4, 10)


def test_a_worker_forks_no_workers_of_its_own(forks):
    assert parallel.workers_for(2, 10) == 2
    assert parallel.fork_map(_workers_there, range(2), None, workers=2) == [1, 1]
    assert parallel.workers_for(2, 10) == 2  # the flag is the workers', not this process's


def test_where_no_process_can_be_forked_the_jobs_run_here(forks, monkeypatch):
    import multiprocessing

    ctx = multiprocessing.get_context("fork")

    def refused(*args, **kwargs):
        raise BlockingIOError(11, "Resource temporarily unavailable")

    monkeypatch.setattr(type(ctx), "Pool", refused)
    out = parallel.fork_map(_square_and_pid, range(4), 2, workers=2)
    assert out == [(2 * i * i, os.getpid()) for i in range(4)]


def _worker_signals(state: None, item: int) -> tuple[bool, bool]:
    import signal

    return signal.getsignal(signal.SIGTERM) is signal.SIG_DFL, signal.getsignal(signal.SIGINT) is signal.SIG_IGN


def test_the_pool_ends_though_this_process_catches_sigterm(forks):
    """A SIGTERM handler that does not exit (a run's stop request, a library's) is inherited by
    the workers; ending the pool must not wait on them for ever."""
    import signal

    def timed_out(*_):
        raise TimeoutError("the pool did not end")

    previous = signal.signal(signal.SIGTERM, lambda *_: None)
    alarm = signal.signal(signal.SIGALRM, timed_out)
    signal.alarm(60)
    try:
        # the workers do not inherit the handler: the pool's terminate ends them
        assert parallel.fork_map(_worker_signals, range(2), None, workers=2) == [(True, True)] * 2
        for _ in range(3):
            assert [v for v, _ in parallel.fork_map(_square_and_pid, range(5), 1, workers=2)] == [i * i for i in range(5)]
        with pytest.raises(ValueError):
            parallel.fork_map(_raises, range(4), None, workers=2)  # terminated, not closed
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, alarm)
        signal.signal(signal.SIGTERM, previous)


def test_workers_are_at_most_one_a_job():
    assert parallel.workers_for(8, 1) == 1
    assert parallel.workers_for(0, 3) <= 3


def _route(plan) -> np.ndarray:
    return np.vstack([sg.points for sg in plan.segments if len(sg.points)])


@pytest.mark.parametrize("family, seed", [("star_holes", 11), ("transformed", 5), ("near_collinear", 3)])
def test_side_by_side_the_choice_and_the_route_are_those_of_one_process(registry, family, seed, forks):
    poly, width, radius = FAMILIES[family](np.random.default_rng(seed))
    plans = {}
    for workers in (1, 2):
        mission = mission_of(poly, width, radius)
        mission["decomposition"] = {"plugin": "auto", "workers": workers}
        plans[workers] = covplan.plan(mission, registry)
    one, two = plans[1], plans[2]
    assert one.chosen == two.chosen
    assert np.array_equal(_route(one), _route(two))
    strip = lambda notes: [n.split("; candidates:")[0] for n in notes]  # noqa: E731 - the timings differ
    assert strip(one.notes) == strip(two.notes)
    assert one.metrics["coverage_ratio"] == two.metrics["coverage_ratio"]


def test_a_draft_pickles_and_finishes_elsewhere_as_here(registry):
    """A draft is a value (no closure): a worker can finish one another process made."""
    import pickle

    from covplan.mission import load_mission
    from covplan.planner import instantiate, prepare

    poly, width, radius = FAMILIES["star_holes"](np.random.default_rng(2))
    mission = load_mission({**mission_of(poly, width, radius), "decomposition": "msa_ear_clip"}, registry)
    area = prepare(mission).polygon
    start = np.asarray(area.exterior.coords[0], float)
    draft = draft_area(area, start, given=prepare(mission).raw_local, decomposer=instantiate(mission, "decomposition", registry),
                       pattern=instantiate(mission, "pattern", registry),
                       stitcher=instantiate(mission, "stitching", registry),
                       transit=instantiate(mission, "transit", registry), spacing=width, width=width,
                       clearance=radius)
    copy = pickle.loads(pickle.dumps(draft))
    assert isinstance(copy, Draft)
    assert np.array_equal(_route(copy.finish()), _route(draft.finish()))
