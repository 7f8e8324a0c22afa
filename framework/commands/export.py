"""``covplan export RUN_DIR --format F``: the run's path for other tools."""

from __future__ import annotations

from pathlib import Path

import click

from covplan.export import FORMATS


@click.command("export")
@click.argument("run_dir", type=click.Path(exists=True, file_okay=False))
@click.option("--format", "-f", "fmt", required=True, type=click.Choice(list(FORMATS), case_sensitive=False),
              help="geojson, csv (x, y, heading, kind), wkt, nav2 (a nav_msgs/Path in YAML), kml or gpx (lon/lat).")
@click.option("--out", "-o", type=click.Path(dir_okay=False), help="Output file (default RUN_DIR/export/path.<ext>).")
def command(run_dir: str, fmt: str, out: str | None) -> None:
    """Export the path of RUN_DIR in format F and print the file written."""
    from covplan.export import export_run

    click.echo(str(export_run(Path(run_dir), fmt, Path(out) if out else None)))
