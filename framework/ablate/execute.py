"""Running a study's grid: the worker, the local process pool and Ray, progress, resumption."""

from __future__ import annotations

import math
import os
import sys
import time
import traceback
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from covplan.ablate.store import ResultsDB
from covplan.ablate.study import (
    RESULTS_DB,
    GridPoint,
    LoadedStudy,
    RegistryFactory,
    expand_grid,
    load_study,
    validate_grid,
)
from covplan.ablate.summary import plural, write_outputs
from covplan.errors import CovplanError
from covplan.mission import load_mission
from covplan.registry import Registry

# ----- the worker --------------------------------------------------------------------------------


_FACTORY: RegistryFactory | None = None
_REGISTRY: Registry | None = None


def _init_worker(factory: RegistryFactory | None) -> None:
    """Process-pool initializer: remember how this worker builds its plugin registry; its plans
    run in it (the pool has the cores)."""
    from covplan.parallel import one_process

    global _FACTORY, _REGISTRY
    _FACTORY, _REGISTRY = factory, None
    one_process()


def _worker_registry() -> Registry:
    global _REGISTRY
    if _REGISTRY is None:
        if _FACTORY is not None:
            _REGISTRY = _FACTORY()
        else:
            from covplan.plugins import default_registry

            _REGISTRY = default_registry()
    return _REGISTRY


def _plain_metrics(metrics: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in metrics.items():
        try:
            out[k] = float(v)
        except (TypeError, ValueError):
            out[k] = v if isinstance(v, str | type(None)) else str(v)
    return out


def _run_online(mission, plan, out_dir: Path | None, registry: Registry) -> dict[str, Any]:
    from covplan.runner import drive_run

    result = drive_run(mission, plan, out_dir, registry, figures=False)
    metrics = dict(result.metrics)
    if result.stop_reason:
        metrics.setdefault("stop_reason", result.stop_reason)
    return metrics


def run_task(task: dict[str, Any]) -> dict[str, Any]:
    """Run one grid point (in a worker process): plan it, and in mode ``run`` run it online.

    Never raises for a failing run: the error is returned as ``status: failed``.
    """
    started = time.time()
    t0 = time.perf_counter()
    metrics: dict[str, Any] = {}
    error = None
    try:
        from covplan.runner import plan_run

        registry = _worker_registry()
        mission = load_mission(task["mission"], registry)
        plan = plan_run(mission, registry)
        metrics = dict(plan.metrics)
        if task["mode"] == "run":
            out_dir = Path(task["run_dir"]) if task.get("run_dir") else None
            online = _run_online(mission, plan, out_dir, registry)
            for k in set(online) & set(metrics):  # the closed loop's figure wins; keep the plan's too
                metrics[f"plan_{k}"] = metrics[k]
            metrics.update(online)
    except CovplanError as exc:
        error = f"{type(exc).__name__}: {exc}"
    except Exception as exc:  # noqa: BLE001 - a failing run is a result, not the study's end
        tb = traceback.format_exception(exc)
        error = f"{type(exc).__name__}: {exc}\n" + "".join(tb[-6:]).rstrip()
    return {
        "config_hash": task["config_hash"],
        "status": "failed" if error else "ok",
        "error": error,
        "metrics": _plain_metrics(metrics) if not error else {},
        "started_at": started,
        "finished_at": time.time(),
        "run_s": time.perf_counter() - t0,
        "worker": f"{os.uname().nodename}:{os.getpid()}",
    }


def _ray_task(task: dict[str, Any], factory: RegistryFactory | None) -> dict[str, Any]:
    if _FACTORY is not factory:
        _init_worker(factory)
    return run_task(task)



# ----- running a study ---------------------------------------------------------------------------


@dataclass
class StudyResult:
    """What :func:`run_study` did."""

    out_dir: Path
    db_path: Path
    total: int
    skipped: int
    ran: int
    ok: int
    failed: int
    wall_s: float
    outputs: list[Path] = field(default_factory=list)
    stale_rows: int = 0
    exec_s: float = 0.0  #: wall time spent running the grid (no validation, no outputs)
    run_s: float = 0.0  #: the sum of the runs' own times in the workers


def default_workers() -> int:
    """The cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


class _Progress:
    """A tqdm bar on a terminal, plain log lines otherwise (or nothing)."""

    def __init__(self, total: int, desc: str, style: str, stream=None) -> None:
        self.stream = stream or sys.stderr
        if style == "auto":
            style = "bar" if getattr(self.stream, "isatty", lambda: False)() else "log"
        self.style = style
        self.total = total
        self.done = self.ok = self.failed = 0
        self.t0 = time.perf_counter()
        self._last_log = -math.inf
        self.bar = None
        if style == "bar":
            from tqdm import tqdm

            tqdm.monitor_interval = 0  # no monitor thread: a process running one forks no planners
            self.bar = tqdm(total=total, desc=desc, unit="run", file=self.stream, dynamic_ncols=True)

    def log(self, text: str) -> None:
        if self.bar is not None:
            self.bar.write(text, file=self.stream)
        elif self.style != "none":
            print(text, file=self.stream, flush=True)

    def update(self, point: GridPoint, result: dict[str, Any]) -> None:
        self.done += 1
        if result["status"] == "ok":
            self.ok += 1
        else:
            self.failed += 1
            first = (result.get("error") or "").splitlines()[0][:300] if result.get("error") else ""
            self.log(f"ablate: FAILED point {point.index + 1} ({point.describe()}): {first}")
        if self.bar is not None:
            self.bar.set_postfix(ok=self.ok, failed=self.failed, refresh=False)
            self.bar.update(1)
            return
        now = time.perf_counter()
        if self.style == "log" and (now - self._last_log >= 2.0 or self.done == self.total):
            self._last_log = now
            el = now - self.t0
            rate = self.done / el if el > 0 else 0.0
            eta = (self.total - self.done) / rate if rate > 0 else math.inf
            self.log(
                f"ablate: {self.done}/{self.total} done (ok {self.ok}, failed {self.failed}), "
                f"{rate:.2f} runs/s, elapsed {_hms(el)}, ETA {_hms(eta)}"
            )

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _hms(s: float) -> str:
    if not math.isfinite(s):
        return "?"
    s = int(round(s))
    return f"{s // 3600:d}:{s // 60 % 60:02d}:{s % 60:02d}"


def run_study(
    study: str | Path | LoadedStudy,
    out_dir: str | Path | None = None,
    *,
    executor: Literal["local", "ray"] = "local",
    workers: int | None = None,
    resume: bool = False,
    retry_failed: bool = False,
    overwrite: bool = False,
    ray_address: str | None = None,
    registry_factory: RegistryFactory | None = None,
    progress: str = "auto",
    figures: bool = True,
    stream=None,
) -> StudyResult:
    """Validate the whole grid, run what is not done yet, record each run as it ends, write outputs.

    :param registry_factory: a picklable, module-level function building the plugin registry in
        each worker (default: the installed plugins).
    :param progress: ``auto`` (a bar on a terminal, log lines otherwise), ``bar``, ``log``, ``none``.
    :raises MissionError: for an invalid study or grid point (nothing has run then).
    """
    t_start = time.perf_counter()
    loaded = study if isinstance(study, LoadedStudy) else load_study(study)
    out = Path(out_dir) if out_dir is not None else loaded.default_out_dir()
    points = expand_grid(loaded)
    registry = registry_factory() if registry_factory is not None else None
    validate_grid(loaded, points, registry)
    resume = resume or retry_failed
    db_path = out / RESULTS_DB
    with ResultsDB(db_path) as db:
        done = _previous_results(db, db_path, resume, overwrite)
        db.set_meta(study=loaded.study.name, study_file=str(loaded.path), base=str(loaded.base_path),
                    axes=loaded.axis_names, mode=loaded.study.mode, points=len(points))
        todo = [
            p for p in points
            if p.config_hash not in done or (retry_failed and done[p.config_hash] == "failed")
        ]
        prog = _Progress(len(todo), loaded.study.name, progress, stream)
        prog.log(_plan_line(loaded, len(points), len(todo), executor))
        mode = loaded.study.mode
        tasks = [_task(p, mode, out) for p in todo]
        recorder = _Recorder(db, prog, mode, loaded.study.metrics, todo)
        t_exec = time.perf_counter()
        try:
            if tasks:
                _execute(tasks, executor, workers, ray_address, registry_factory, recorder.on_result)
        finally:
            prog.close()
        exec_s = time.perf_counter() - t_exec
        rows = db.rows()
    current = {p.config_hash for p in points}
    res_rows = [rows[p.config_hash] for p in points if p.config_hash in rows]
    outputs = write_outputs(out, loaded, points, rows, figures=figures)
    return StudyResult(
        out_dir=out,
        db_path=db_path,
        total=len(points),
        skipped=len(points) - len(todo),
        ran=len(todo),
        ok=sum(r["status"] == "ok" for r in res_rows),
        failed=sum(r["status"] == "failed" for r in res_rows),
        wall_s=time.perf_counter() - t_start,
        outputs=outputs,
        stale_rows=sum(h not in current for h in rows),
        exec_s=exec_s,
        run_s=sum(rows[t["config_hash"]]["run_s"] or 0.0 for t in tasks if t["config_hash"] in rows),
    )


def _previous_results(db: ResultsDB, db_path: Path, resume: bool, overwrite: bool) -> dict[str, str]:
    """The status of each run already in ``db`` to keep: all of them on ``resume``, none (the
    database cleared) on ``overwrite``; a CovplanError where the database holds runs and neither
    is given."""
    done = db.statuses()
    if done and not resume:
        if not overwrite:
            raise CovplanError(
                f"{db_path} already holds {len(done)} result(s); use --resume to continue the study "
                "(--retry-failed to re-run failed runs too) or --overwrite to start over"
            )
        db.clear()
        done = {}
    return done


def _plan_line(loaded: LoadedStudy, n_points: int, n_todo: int, executor: str) -> str:
    """The study's size and what is left to run, as the first log line."""
    combos = max(1, n_points // max(1, len(loaded.areas) * len(loaded.seeds)))
    return (
        f"ablate: {loaded.study.name}: {plural(n_points, 'grid point')} "
        f"({plural(combos, 'combination')} x "
        f"{plural(len(loaded.areas), 'area')} x {plural(len(loaded.seeds), 'seed')}), "
        f"{n_points - n_todo} already done, "
        f"{n_todo} to run on {executor}"
    )


class _Recorder:
    """Records each finished run in the database and the progress display; warns once, at the
    first successful run, of study metrics the runs do not produce."""

    def __init__(self, db: ResultsDB, prog: _Progress, mode: str, metrics: list[str],
                 todo: list[GridPoint]) -> None:
        self.db, self.prog, self.mode, self.metrics = db, prog, mode, metrics
        self.by_hash = {p.config_hash: p for p in todo}
        self.warned = False

    def on_result(self, result: dict[str, Any], elapsed: float | None) -> None:
        p = self.by_hash[result["config_hash"]]
        self.db.record(p, self.mode, result, elapsed)
        self.prog.update(p, result)
        if not self.warned and result["status"] == "ok":
            self.warned = True
            missing = [m for m in self.metrics if m not in result["metrics"]]
            if missing:
                self.prog.log(
                    f"ablate: warning: metric(s) {', '.join(missing)} not produced by the runs "
                    f"(they have: {', '.join(sorted(result['metrics']))})"
                )


def _execute(tasks: list[dict[str, Any]], executor: str, workers: int | None, ray_address: str | None,
             registry_factory: RegistryFactory | None, on_result) -> None:
    """Run ``tasks`` on the named executor, reporting each result to ``on_result`` as it ends."""
    if executor == "local":
        _execute_local(tasks, workers or default_workers(), registry_factory, on_result)
    elif executor == "ray":
        _execute_ray(tasks, workers, ray_address, registry_factory, on_result)
    else:
        raise CovplanError(f"unknown executor '{executor}' (use local or ray)")


def _task(p: GridPoint, mode: str, out: Path) -> dict[str, Any]:
    task = {"config_hash": p.config_hash, "mission": p.mission, "mode": mode}
    if mode == "run":
        task["run_dir"] = str((out / "runs" / p.config_hash).resolve())
    return task


def _died(task: dict[str, Any], what: str) -> dict[str, Any]:
    now = time.time()
    return {
        "config_hash": task["config_hash"], "status": "failed", "metrics": {},
        "error": f"{what}; re-run it with --resume --retry-failed",
        "started_at": None, "finished_at": now, "run_s": None, "worker": None,
    }


def _execute_local(
    tasks: list[dict[str, Any]],
    workers: int,
    factory: RegistryFactory | None,
    on_result: Callable[[dict[str, Any], float | None], None],
) -> None:
    """A process pool; at most 2 x workers runs submitted at a time (what a kill can lose)."""
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    import covplan.planner  # noqa: F401 - forked workers then run the driver's code, loaded once

    queue: Iterator[dict[str, Any]] = iter(tasks)
    window = 2 * workers
    exhausted = False
    while not exhausted:
        pool = ProcessPoolExecutor(max_workers=workers, initializer=_init_worker, initargs=(factory,))
        inflight: dict[Any, tuple[dict[str, Any], float]] = {}
        broken = False
        try:
            while True:
                while not broken and len(inflight) < window:
                    task = next(queue, None)
                    if task is None:
                        break
                    inflight[pool.submit(run_task, task)] = (task, time.perf_counter())
                if not inflight:
                    exhausted = True
                    break
                finished, _ = wait(inflight, return_when=FIRST_COMPLETED)
                for fut in finished:
                    task, t_sub = inflight.pop(fut)
                    try:
                        result = fut.result()
                    except BrokenProcessPool:
                        broken = True
                        result = _died(task, "the worker process died while this run was in flight "
                                             "(a crash, out of memory, or killed)")
                    except Exception as exc:  # noqa: BLE001 - e.g. a mission that does not pickle
                        result = _died(task, f"the executor failed: {type(exc).__name__}: {exc}")
                    on_result(result, time.perf_counter() - t_sub)
                if broken and not inflight:
                    break  # a fresh pool for the rest
        except BaseException:
            pool.shutdown(wait=False, cancel_futures=True)
            raise
        pool.shutdown(wait=True)


def _execute_ray(
    tasks: list[dict[str, Any]],
    workers: int | None,
    address: str | None,
    factory: RegistryFactory | None,
    on_result: Callable[[dict[str, Any], float | None], None],
) -> None:
    """The same tasks as Ray remote functions; results are recorded as they complete."""
    try:
        import ray
    except ImportError:
        raise CovplanError(
            "the ray executor needs Ray, which is not installed: pip install 'covplan-slam[ray]' "
            "(or use --executor local)"
        ) from None
    address = address or os.environ.get("RAY_ADDRESS") or None
    started_here = not ray.is_initialized()
    if started_here:
        kwargs: dict[str, Any] = {"address": address, "log_to_driver": False, "include_dashboard": False}
        if address is None and workers:
            kwargs["num_cpus"] = workers
        ray.init(**kwargs)
    try:
        remote = ray.remote(num_cpus=1, max_retries=0)(_ray_task)
        factory_ref = ray.put(factory)
        queue = iter(tasks)
        cap = 4 * int(ray.cluster_resources().get("CPU", workers or 1))
        inflight: dict[Any, tuple[dict[str, Any], float]] = {}
        while True:
            while len(inflight) < cap:
                task = next(queue, None)
                if task is None:
                    break
                inflight[remote.remote(task, factory_ref)] = (task, time.perf_counter())
            if not inflight:
                break
            ready, _ = ray.wait(list(inflight), num_returns=1)
            for ref in ready:
                task, t_sub = inflight.pop(ref)
                try:
                    result = ray.get(ref)
                except Exception as exc:  # noqa: BLE001 - a lost worker is a failed run
                    result = _died(task, f"Ray could not run this point: {type(exc).__name__}: {exc}")
                on_result(result, time.perf_counter() - t_sub)
    finally:
        if started_here:
            ray.shutdown()
