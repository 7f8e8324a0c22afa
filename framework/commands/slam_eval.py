"""``covplan slam-eval``: run a SLAM plugin over a CARMEN log and score it against relations."""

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
@click.argument("log", type=click.Path(exists=True, dir_okay=False))
@click.option("--relations", "relations", type=click.Path(exists=True, dir_okay=False),
              help="Ground-truth relations (Kummerle 2009 format).")
@click.option("--slam", "slam_name", default="particle_filter", show_default=True, help="SLAM plugin name.")
@click.option("--set", "sets", multiple=True, metavar="KEY=VALUE", help="A plugin option (YAML scalar); repeatable.")
@click.option("--seed", default=0, show_default=True, help="Random seed.")
@click.option("--out", "out", type=click.Path(file_okay=False), help="Output directory (default runs/slam-eval-<name>-<time>).")
@click.option("--progress/--no-progress", default=False, help="Show a progress bar.")
def command(log: str, relations: str | None, slam_name: str, sets: tuple[str, ...], seed: int,
            out: str | None, progress: bool) -> None:
    """Run a SLAM plugin over the CARMEN LOG and print the relation metrics."""
    from covplan.outputs import default_run_dir
    from covplan.slam_eval import run_slam_eval

    out_dir = Path(out) if out else default_run_dir(f"slam-eval-{slam_name}")
    m = run_slam_eval(log, relations, slam_name, _parse_set(sets), out_dir, seed=seed, progress=progress)
    if "relation_trans_mean_m" in m:
        click.echo(
            f"{slam_name}: trans {m['relation_trans_mean_m']:.4f} +- {m['relation_trans_std_m']:.4f} m, "
            f"rot {m['relation_rot_mean_deg']:.3f} +- {m['relation_rot_std_deg']:.3f} deg "
            f"({m['n_relations']} relations)"
        )
    click.echo(
        f"{m['n_scans']} scans in {m['wall_time_s']:.1f} s, realtime factor {m['realtime_factor']:.2f}"
    )
    for key in ("relation_trans_mean_m", "relation_trans_std_m", "relation_rot_mean_deg",
                "relation_rot_std_deg", "n_relations", "n_scans", "wall_time_s", "realtime_factor"):
        if key in m:
            click.echo(f"  {key}: {m[key]}")
    click.echo(f"outputs in {out_dir}")
