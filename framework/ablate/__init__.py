"""Ablation studies: a grid of missions (axes x areas x seeds), run in parallel, tabulated.

A study file names a base mission and the settings to vary::

    name: decomposition-vs-stitching
    base: ../demo.yaml                  # relative to the study file
    areas: [areas/*.geojson]            # optional; each feature of a collection is one area
    seeds: [1, 2, 3]
    overrides: {robot.coverage_width: 1.0}   # optional: fixed changes to the base mission
    axes:
      decomposition.plugin: [bcd, msa_ear_clip]
      stitching.plugin: [classic_tsp, modified_tsp]
    mode: plan                          # plan (offline) or run (closed loop)
    metrics: [path_length_m, turns, coverage_ratio, planning_time_s]

:func:`load_study` validates it (errors name file, line and field like mission errors),
:func:`expand_grid` turns it into one full mission per grid point, :func:`validate_grid` checks
every one with :func:`covplan.mission.load_mission` before anything runs, and :func:`run_study`
runs the grid on a local process pool or on Ray, writing one SQLite row per finished run
(``results.sqlite``, WAL, one commit per row) so that an interrupted study resumes where it
stopped. :func:`write_outputs` then writes ``results.csv``, ``summary.md`` and the figures.

Modules: :mod:`.study` (the study file and its grid), :mod:`.execute` (the worker, the local and
Ray executors, progress), :mod:`.store` (the SQLite results), :mod:`.summary` (tables, paired
comparisons, figures).
"""

from __future__ import annotations

from covplan.ablate.execute import StudyResult, default_workers, run_study, run_task
from covplan.ablate.store import ResultsDB
from covplan.ablate.study import (
    DEFAULT_METRICS,
    HIGHER_IS_BETTER,
    RESULTS_DB,
    AreaChoice,
    GridPoint,
    LoadedStudy,
    Study,
    config_hash,
    expand_grid,
    load_study,
    validate_grid,
)
from covplan.ablate.summary import (
    PairStats,
    paired_comparisons,
    report,
    results_table,
    summary_markdown,
    write_figures,
    write_outputs,
)

__all__ = [
    "DEFAULT_METRICS",
    "HIGHER_IS_BETTER",
    "RESULTS_DB",
    "AreaChoice",
    "GridPoint",
    "LoadedStudy",
    "PairStats",
    "ResultsDB",
    "Study",
    "StudyResult",
    "config_hash",
    "default_workers",
    "expand_grid",
    "load_study",
    "paired_comparisons",
    "report",
    "results_table",
    "run_study",
    "run_task",
    "summary_markdown",
    "validate_grid",
    "write_figures",
    "write_outputs",
]
