"""Self-contained HTML reports of a run (``report.html``) and of a study (``summary.html``).

One file each, no network: CSS and JS inline (kept as package data in ``assets/``), figures as
base64 PNG, the plan as inline SVG. :mod:`.run_page` builds the run page, :mod:`.study_page` the
study page; :mod:`._common` holds what they share.
"""

from covplan.report._common import FIGURE_CAPTIONS, KIND_COLORS, format_value, metric_unit
from covplan.report.run_page import build_report_html, has_truth, load_events, write_report
from covplan.report.study_page import (
    build_study_html,
    is_study_dir,
    markdown_to_html,
    write_study_report,
)

__all__ = [
    "FIGURE_CAPTIONS", "KIND_COLORS", "build_report_html", "build_study_html", "format_value", "has_truth",
    "is_study_dir", "load_events", "markdown_to_html", "metric_unit", "write_report", "write_study_report",
]
