"""Jobs side by side in forked processes: the candidates of a choosing decomposition are planned
at once on the cores the process may use, each in a copy of the planner's memory.

A forked child inherits the job's state (areas, plugin objects, a transit planner that may not
pickle) without pickling it; only the item indices go out and the results (plans) come back.
Processes are forked only where the platform forks and this process runs a single thread (a
fork copies no other thread, and a lock another thread held stays held in the child), and not
from a process that is itself one of several side by side (a worker of this module's, of a
daemonic pool, or one that called :func:`one_process`: their cores are taken). Elsewhere, and for
one worker or one item, the jobs run here, one after another, with the same results.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import threading
from collections.abc import Callable, Iterable
from typing import Any, TypeVar

T = TypeVar("T")

_STATE: Any = None  # the running fork_map's state, read by the forked children
_ONE_PROCESS = False  # set in a process that runs side by side with others


def one_process() -> None:
    """Run every later :func:`fork_map` of this process here: it is one of several processes
    side by side (an ablation's worker), whose cores are taken."""
    global _ONE_PROCESS
    _ONE_PROCESS = True


def usable_cores() -> int:
    """The cores this process may run on (its affinity where the platform says, else all)."""
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return max(1, os.cpu_count() or 1)


def can_fork() -> bool:
    """Whether :func:`fork_map` may fork here: the platform forks, only this thread runs, and
    this process is not one of several side by side."""
    return ("fork" in multiprocessing.get_all_start_methods() and threading.active_count() == 1
            and not _ONE_PROCESS and not multiprocessing.current_process().daemon)


def workers_for(requested: int, items: int) -> int:
    """Processes for ``items`` jobs: ``requested`` (0: :func:`usable_cores`), at most one a job,
    1 where :func:`can_fork` says no."""
    n = usable_cores() if requested <= 0 else requested
    n = min(n, items)
    return n if n > 1 and can_fork() else 1


def _worker_start() -> None:
    """A worker's signals: SIGTERM ends it (a handler it inherited, say one that asks a run to
    stop, would keep it waiting on its queue while the pool is ended, and the pool waiting for
    it), SIGINT is its parent's to handle; and it forks no workers of its own."""
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    one_process()


def _call(args: tuple[Callable[[Any, Any], Any], Any]) -> Any:
    job, item = args
    return job(_STATE, item)


def fork_map(job: Callable[[Any, Any], T], items: Iterable[Any], state: Any, workers: int) -> list[T]:
    """``[job(state, item) for item in items]``, in order, in ``workers`` forked processes (see
    :func:`workers_for`; 1: here). ``job`` is a module-level function (it is sent by name) and its
    results must pickle; an exception in a job is raised here. Where no process can be forked
    the jobs run here."""
    items = list(items)
    workers = workers_for(workers, len(items))
    if workers <= 1:
        return [job(state, item) for item in items]
    global _STATE
    _STATE = state
    try:
        try:
            pool = multiprocessing.get_context("fork").Pool(workers, initializer=_worker_start)
        except OSError:  # no process to be had (a container's or a user's limit): here, one by one
            return [job(state, item) for item in items]
        with pool:  # on an exception: the workers are terminated
            out = pool.map(_call, [(job, item) for item in items], chunksize=1)
            pool.close()  # done: the workers end on their own
            pool.join()
            return out
    finally:
        _STATE = None
