"""``covplan report DIR``: the self-contained HTML report of a run (or a study's summary)."""

from __future__ import annotations

from pathlib import Path

import click


@click.command("report")
@click.argument("run_dir", type=click.Path(exists=True, file_okay=False))
def command(run_dir: str) -> None:
    """Write RUN_DIR/report.html (a study directory: summary.html) and print its path."""
    from covplan.report import is_study_dir, write_report, write_study_report

    d = Path(run_dir)
    out = write_study_report(d) if is_study_dir(d) else write_report(d)
    click.echo(str(out))
