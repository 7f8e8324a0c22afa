"""``covplan convert``: recorded logs from one format into another (CARMEN log -> ROS bag)."""

from __future__ import annotations

from pathlib import Path

import click


@click.group("convert")
def command() -> None:
    """Convert recorded robot logs between formats."""


@command.command("clf-to-bag")
@click.argument("log", type=click.Path(exists=True, dir_okay=False))
@click.argument("bag", type=click.Path())
@click.option("--ros", type=click.Choice(["1", "2"]), default="1", show_default=True,
              help="ROS 1 (.bag file) or ROS 2 (bag folder).")
@click.option("--storage", type=click.Choice(["sqlite3", "mcap"]), default="sqlite3", show_default=True,
              help="ROS 2 storage.")
@click.option("--scans", "max_scans", type=click.IntRange(min=1), help="Only the first N scans.")
@click.option("--scan-topic", default="/scan", show_default=True)
@click.option("--odom-topic", default="/odom", show_default=True)
@click.option("--tf/--no-tf", default=True, show_default=True, help="Also write odom -> base_link on /tf.")
def clf_to_bag(log: str, bag: str, ros: str, storage: str, max_scans: int | None, scan_topic: str,
               odom_topic: str, tf: bool) -> None:
    """Write the CARMEN LOG as a ROS bag BAG: LaserScan per FLASER record (its stamps, angles and
    ranges), Odometry (and /tf) with each record's odometry pose, the laser mounting on /tf_static."""
    from covplan.rosbag_io import write_bag
    from covplan.slam_eval import portion, read_carmen

    data = portion(read_carmen(log), max_scans)
    out = write_bag(data, Path(bag), ros=int(ros), storage=storage, scan_topic=scan_topic,  # type: ignore[arg-type]
                    odom_topic=odom_topic, tf=tf)
    click.echo(f"wrote {len(data.scans)} scans to {out} (ROS {ros}{', ' + storage if ros == '2' else ''})")
