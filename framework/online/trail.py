"""The way the robot came: a robot wedged where no link starts (a recess its clearance does not
fit, a keep-out disc round the obstacle it was wedged against) backs out along the path it has
driven, as a person would, until a link to the new route starts."""

from __future__ import annotations

from collections import deque
from collections.abc import Callable

import numpy as np


class Trail:
    """The positions the follower steered by, thinned to one every ``step`` m, the last
    ``length`` m of them kept."""

    def __init__(self, step: float = 0.1, length: float = 20.0) -> None:
        if step <= 0 or length <= step:
            raise ValueError(f"a trail needs 0 < step < length (step {step}, length {length})")
        self.step, self.length = step, length
        self._points: deque[np.ndarray] = deque(maxlen=int(np.ceil(length / step)) + 1)

    def add(self, xy: np.ndarray) -> None:
        """The follower is at ``xy`` now: kept where it is ``step`` m or more from the last point."""
        p = np.asarray(xy, float).reshape(2)
        if not np.isfinite(p).all():
            return
        if not self._points or np.linalg.norm(p - self._points[-1]) >= self.step:
            self._points.append(p)

    def clear(self) -> None:
        """Forget the way (the poses it was recorded in were moved: a loop closure)."""
        self._points.clear()

    def back_from(self, here: np.ndarray) -> np.ndarray:
        """The way back from ``here``: ``here`` first, then the kept points, newest first."""
        here = np.asarray(here, float).reshape(1, 2)
        if not self._points:
            return here
        return np.vstack([here, np.array(self._points)[::-1]])


def way_back(back: np.ndarray, link_from: Callable[[np.ndarray], np.ndarray | None], *, every: float = 0.5,
             attempts: int = 8) -> np.ndarray | None:
    """Back out along ``back`` (:meth:`Trail.back_from`: here first) and link on: from every
    ``every`` m of it (at most ``attempts`` tries, nearest first) ask ``link_from`` for a link; the
    first one found, after the way back to where it starts, or None where none starts."""
    back = np.asarray(back, float)
    if len(back) < 2 or every <= 0:
        return None
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(back, axis=0), axis=1))])
    for k in range(1, attempts + 1):
        at = k * every
        if at > s[-1] + 1e-9:
            at = s[-1]
        i = int(np.searchsorted(s, at, side="right"))  # back[:i] lies before ``at``
        i = min(max(i, 1), len(back) - 1)
        f = (at - s[i - 1]) / max(s[i] - s[i - 1], 1e-12)
        p = back[i - 1] + min(max(f, 0.0), 1.0) * (back[i] - back[i - 1])
        link = link_from(p)
        if link is not None and len(link):
            out = np.vstack([back[:i], p.reshape(1, 2), np.asarray(link, float)])
            keep = np.concatenate([[True], np.linalg.norm(np.diff(out, axis=0), axis=1) > 1e-9])
            return out[keep]
        if at >= s[-1]:
            break
    return None
