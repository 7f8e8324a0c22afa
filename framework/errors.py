"""Errors a user can act on.

Every user-facing error carries where it came from (file, YAML line, field path) so the CLI can
print one paragraph and exit with status 2; anything else is an internal failure (exit 1).
"""

from __future__ import annotations

from pathlib import Path


class CovplanError(Exception):
    """Base class of covplan's user-facing errors (the CLI exits with status 2)."""

    exit_code = 2


class MissionError(CovplanError):
    """A mission or study file that cannot be accepted: names the file, the line and the field."""

    def __init__(
        self,
        message: str,
        *,
        file: str | Path | None = None,
        line: int | None = None,
        field: str | None = None,
    ) -> None:
        self.message = message
        self.file = str(file) if file is not None else None
        self.line = line
        self.field = field
        super().__init__(self.format())

    def format(self) -> str:
        where = []
        if self.file:
            where.append(self.file if self.line is None else f"{self.file}:{self.line}")
        if self.field:
            where.append(f"field '{self.field}'")
        prefix = ", ".join(where)
        return f"{prefix}: {self.message}" if prefix else self.message


class GeometryError(CovplanError):
    """A polygon that cannot be planned over (self-intersection, zero area, bad hole...)."""


class PluginError(CovplanError):
    """A plugin problem: unknown name, duplicate registration, invalid options."""


class PlanningError(CovplanError):
    """The planner could not produce a route (e.g. a transit with no collision-free link)."""


class NothingToCover(PlanningError):
    """Every cell was left out by the caller's ``keep_cell`` (an online re-plan with the area
    already covered): not a failure of the planner."""


class RobotFault(CovplanError):
    """The robot stopped because of a fault (bump, wheel drop, lost connection, serial error)."""

    exit_code = 3
