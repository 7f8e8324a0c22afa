"""What ``covplan run`` shows while the robot drives, and how it stops on a signal.

The online loop calls an observer with a :class:`Progress` snapshot every few control periods
(:attr:`covplan.online.CoverageLoop.progress`). :class:`ProgressDisplay` turns the snapshots into a
live tqdm bar on a terminal, or into one log line every ``interval`` seconds otherwise (a pipe, a
file, a service's journal). :class:`StopSignals` turns SIGINT and SIGTERM into a request that the
loop stop at the end of the current control period, so the robot is stopped and every output is
written; a second signal aborts at once.
"""

from __future__ import annotations

import math
import signal
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import IO, Any


@dataclass(frozen=True)
class Progress:
    """A snapshot of an online run.

    ``t_s`` is the run clock: simulated time with the simulator, wall time on a real robot.
    ``path_done_m`` / ``path_length_m`` are along the current route (a re-plan starts a new one).
    """

    t_s: float
    wall_s: float
    steps: int
    path_done_m: float | None
    path_length_m: float | None
    coverage_ratio: float
    replans: int
    stop_reason: str | None = None

    @property
    def path_ratio(self) -> float | None:
        if self.path_done_m is None or not self.path_length_m:
            return None
        return min(1.0, max(0.0, self.path_done_m / self.path_length_m))


class ProgressDisplay:
    """Shows :class:`Progress` snapshots: a tqdm bar (``mode="bar"``), log lines (``"log"``) or
    nothing (``"none"``); ``"auto"`` picks the bar on a terminal and log lines elsewhere.

    The time left is estimated in the run clock from the mean speed along the route so far
    (route metres done, summed over re-plans, per second): a rate, not a schedule, so it is rough
    at first and after a re-plan.
    """

    def __init__(self, mode: str = "auto", *, stream: IO[str] | None = None, interval: float = 10.0,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.stream = stream if stream is not None else sys.stderr
        if mode == "auto":
            isatty = getattr(self.stream, "isatty", None)
            mode = "bar" if isatty is not None and isatty() else "log"
        self.mode = mode
        self.interval = interval
        self.clock = clock
        self._bar: Any = None
        self._last_log = -math.inf
        self._done_before = 0.0  # route metres of the routes replaced by re-plans
        self._last: Progress | None = None
        self.lines = 0

    # ----- estimates ---------------------------------------------------------------------

    def _advance(self, p: Progress) -> None:
        last = self._last
        if last is not None and p.path_done_m is not None and last.path_done_m is not None and (
            p.replans != last.replans or p.path_length_m != last.path_length_m
        ):
            self._done_before += last.path_done_m
        self._last = p

    def eta_s(self, p: Progress) -> float | None:
        """Seconds of run clock left at the mean route speed so far (None before any progress)."""
        if p.path_done_m is None or p.path_length_m is None or p.t_s <= 0:
            return None
        done = self._done_before + p.path_done_m
        if done <= 1e-6:
            return None
        return max(0.0, p.path_length_m - p.path_done_m) / (done / p.t_s)

    @staticmethod
    def wall_eta_s(p: Progress, eta: float) -> float | None:
        """``eta`` in wall-clock seconds where the run clock is not the wall clock (a simulator)."""
        if p.t_s <= 0 or abs(p.wall_s - p.t_s) <= 0.5:
            return None
        return eta * p.wall_s / p.t_s

    def text(self, p: Progress) -> str:
        """One line describing ``p``."""
        parts = [f"t {p.t_s:.1f} s" + (f" (wall {p.wall_s:.1f} s)" if abs(p.wall_s - p.t_s) > 0.5 else "")]
        ratio = p.path_ratio
        if ratio is not None:
            parts.append(f"path {100 * ratio:.0f} % ({p.path_done_m:.1f} / {p.path_length_m:.1f} m)")
        parts.append(f"coverage {p.coverage_ratio:.3f}")
        parts.append(f"{p.replans} re-plan{'s' if p.replans != 1 else ''}")
        eta = self.eta_s(p)
        if p.stop_reason is None and eta is not None:
            wall = self.wall_eta_s(p, eta)
            parts.append(f"~{_duration(eta)} left" + (f" (wall ~{_duration(wall)})" if wall is not None else ""))
        if p.stop_reason is not None:
            parts.append(f"stop: {p.stop_reason}")
        return ", ".join(parts)

    # ----- output ------------------------------------------------------------------------

    def __call__(self, p: Progress) -> None:
        self._advance(p)
        if self.mode == "none":
            return
        if self.mode == "bar":
            self._update_bar(p)
            return
        now = self.clock()
        if p.stop_reason is not None or now - self._last_log >= self.interval:
            self._last_log = now
            self.stream.write(f"progress: {self.text(p)}\n")
            self.stream.flush()
            self.lines += 1

    def _update_bar(self, p: Progress) -> None:
        from tqdm import tqdm

        if self._bar is None:
            tqdm.monitor_interval = 0  # no monitor thread: a process running one forks no planners
            self._bar = tqdm(total=1000, file=self.stream, unit="", dynamic_ncols=True, leave=True,
                             bar_format="{desc} {percentage:3.0f}%|{bar}| {postfix}")
        ratio = p.path_ratio
        self._bar.n = int(round(1000 * (ratio if ratio is not None else p.coverage_ratio)))
        eta = self.eta_s(p)
        self._bar.set_description_str(f"t {p.t_s:7.1f} s", refresh=False)
        post = f"coverage {p.coverage_ratio:.3f}, {p.replans} re-plans"
        if p.path_length_m is not None and p.path_done_m is not None:
            post = f"{p.path_done_m:.1f}/{p.path_length_m:.1f} m, " + post
        if eta is not None and p.stop_reason is None:
            wall = self.wall_eta_s(p, eta)
            post += f", ~{_duration(eta if wall is None else wall)} left"
        if p.stop_reason is not None:
            post += f", stop: {p.stop_reason}"
        self._bar.set_postfix_str(post, refresh=False)
        self._bar.refresh()

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None


def _duration(s: float) -> str:
    if s >= 3600:
        return f"{int(s // 3600)} h {int(s % 3600 // 60):02d} min"
    if s >= 120:
        return f"{int(s // 60)} min {int(s % 60):02d} s"
    return f"{s:.0f} s"


class StopSignals:
    """While active, SIGINT and SIGTERM call ``target.request_stop()`` (the online loop's), or
    raise KeyboardInterrupt while there is no target yet (planning). The first signal also
    restores the previous handlers, so a second one aborts at once.

    :attr:`received` is the number of the first signal caught (None if none), for the exit code.
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self, notify: Callable[[str], None] | None = None) -> None:
        self.target: Any = None
        self.received: int | None = None
        self.notify = notify
        self._previous: dict[int, Any] = {}

    def __enter__(self) -> StopSignals:
        import threading

        if threading.current_thread() is threading.main_thread():
            for sig in self.SIGNALS:
                self._previous[sig] = signal.signal(sig, self._handle)
        return self

    def __exit__(self, *exc: object) -> None:
        self._restore()

    def _restore(self) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        self._previous = {}

    def _handle(self, signum: int, frame: object) -> None:
        if self.received is None:
            self.received = signum
        self._restore()
        if self.target is None:
            raise KeyboardInterrupt
        self.target.request_stop()
        if self.notify is not None:
            name = signal.Signals(signum).name
            self.notify(f"{name}: stopping the robot and writing the outputs (again to abort)")

    @property
    def exit_code(self) -> int | None:
        """128 + the signal's number, the shell's convention (130 for SIGINT, 143 for SIGTERM)."""
        return None if self.received is None else 128 + int(self.received)
