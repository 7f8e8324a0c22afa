"""``covplan slam-eval``: run a SLAM plugin over a CARMEN log or a ROS bag and score it against
relations."""

from __future__ import annotations

from pathlib import Path

import click

from covplan.yamlfile import parse_assignments


def _parse_set(values: tuple[str, ...]) -> dict:
    try:
        return parse_assignments(values)
    except ValueError as e:
        raise click.BadParameter(str(e), param_hint="--set") from None


@click.command("slam-eval")
@click.argument("log", type=click.Path(exists=True))
@click.option("--relations", "relations", type=click.Path(exists=True, dir_okay=False),
              help="Ground-truth relations (Kummerle 2009 format).")
@click.option("--slam", "slam_name", default="particle_filter", show_default=True, help="SLAM plugin name.")
@click.option("--set", "sets", multiple=True, metavar="KEY=VALUE", help="A plugin option (YAML scalar); repeatable.")
@click.option("--seed", default=0, show_default=True, help="Random seed.")
@click.option("--out", "out", type=click.Path(file_okay=False), help="Output directory (default runs/slam-eval-<name>-<time>).")
@click.option("--progress/--no-progress", default=False, help="Show a progress bar.")
@click.option("--scans", "max_scans", type=click.IntRange(min=1), help="Only the first N scans (and the relations within them).")
@click.option("--scan-topic", help="Bags: the sensor_msgs/LaserScan topic (default the only one).")
@click.option("--odom-topic", help="Bags: a nav_msgs/Odometry topic, or /tf (default the only Odometry topic, else /tf).")
@click.option("--odom-frame", default="odom", show_default=True, help="Bags: odometry frame of the /tf transforms.")
@click.option("--base-frame", default="base_link", show_default=True, help="Bags: the robot's frame.")
@click.option("--truth", type=click.Path(exists=True, dir_okay=False), help="Ground truth as a TUM file: ATE and RPE as evo's.")
@click.option("--truth-topic", help="Bags: a pose topic with the ground truth (Odometry, PoseStamped).")
def command(log: str, relations: str | None, slam_name: str, sets: tuple[str, ...], seed: int,
            out: str | None, progress: bool, max_scans: int | None, scan_topic: str | None,
            odom_topic: str | None, odom_frame: str, base_frame: str, truth: str | None,
            truth_topic: str | None) -> None:
    """Run a SLAM plugin over LOG (a CARMEN log, a ROS 1 .bag or a ROS 2 bag folder) and print
    the relation metrics. Outputs: metrics.json, trajectory.csv, trajectory.tum (the estimate),
    odometry.tum (the raw odometry), the map."""
    from covplan.outputs import default_run_dir
    from covplan.rosbag_io import BagTopics, is_bag
    from covplan.slam_eval import run_slam_eval

    topics = None
    if is_bag(log):
        topics = BagTopics(scan_topic=scan_topic, odom_topic=odom_topic, odom_frame=odom_frame,
                           base_frame=base_frame, truth_topic=truth_topic)
    elif scan_topic or odom_topic or truth_topic:
        raise click.BadParameter("--scan-topic / --odom-topic / --truth-topic are for ROS bags", param_hint="LOG")
    out_dir = Path(out) if out else default_run_dir(f"slam-eval-{slam_name}")
    m = run_slam_eval(log, relations, slam_name, _parse_set(sets), out_dir, seed=seed, progress=progress,
                      topics=topics, max_scans=max_scans, truth=truth)
    if "relation_trans_mean_m" in m:
        click.echo(
            f"{slam_name}: trans {m['relation_trans_mean_m']:.4f} +- {m['relation_trans_std_m']:.4f} m, "
            f"rot {m['relation_rot_mean_deg']:.3f} +- {m['relation_rot_std_deg']:.3f} deg "
            f"({m['n_relations']} relations)"
        )
    click.echo(
        f"{m['n_scans']} scans in {m['wall_time_s']:.1f} s, realtime factor {m['realtime_factor']:.2f}"
    )
    if "ate_rmse_m" in m:
        click.echo(f"{slam_name}: ATE {m['ate_rmse_m']:.4f} m (SE(3)-aligned; unaligned "
                   f"{m['ate_unaligned_rmse_m']:.4f} m), RPE {m['rpe_trans_rmse_m']:.4f} m / "
                   f"{m['rpe_rot_rmse_deg']:.3f} deg ({m['n_truth_matched']} poses)")
    for key in ("relation_trans_mean_m", "relation_trans_std_m", "relation_rot_mean_deg",
                "relation_rot_std_deg", "n_relations", "ate_rmse_m", "ate_unaligned_rmse_m",
                "rpe_trans_rmse_m", "rpe_rot_rmse_deg", "n_scans", "wall_time_s", "realtime_factor"):
        if key in m:
            click.echo(f"  {key}: {m[key]}")
    for key, value in m.get("slam_stats", {}).items():
        click.echo(f"  {key}: {value}")
    click.echo(f"outputs in {out_dir}")
