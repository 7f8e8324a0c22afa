"""``covplan ablate STUDY``: run an ablation study (a grid of missions) and tabulate it."""

from __future__ import annotations

import click


@click.command("ablate")
@click.argument("study", type=click.Path(dir_okay=False))
@click.option(
    "--out", "out", type=click.Path(file_okay=False),
    help="Output folder (default: a folder next to STUDY named after the study's `name`, "
    "e.g. missions/studies/<name>/). Holds results.sqlite, results.csv, summary.md, figures/.",
)
@click.option(
    "--executor", type=click.Choice(["local", "ray"]), default="local", show_default=True,
    help="local: a process pool on this machine; ray: a Ray cluster (pip install 'covplan-slam[ray]').",
)
@click.option(
    "--workers", type=click.IntRange(min=1),
    help="Worker processes (local: default all cores; ray: CPUs of a local Ray instance).",
)
@click.option(
    "--ray-address", envvar="RAY_ADDRESS", show_envvar=True,
    help="Ray cluster to join (default $RAY_ADDRESS, else a local instance).",
)
@click.option("--resume", is_flag=True, help="Keep the runs already in results.sqlite; run the rest.")
@click.option("--retry-failed", is_flag=True, help="With --resume (implied): run failed runs again too.")
@click.option("--overwrite", is_flag=True, help="Discard the results already in results.sqlite.")
@click.option("--no-figures", is_flag=True, help="Skip the PNG figures.")
@click.option(
    "--progress", type=click.Choice(["auto", "bar", "log", "none"]), default="auto", show_default=True,
    help="auto: a progress bar on a terminal, log lines otherwise.",
)
def command(
    study: str,
    out: str | None,
    executor: str,
    workers: int | None,
    ray_address: str | None,
    resume: bool,
    retry_failed: bool,
    overwrite: bool,
    no_figures: bool,
    progress: str,
) -> None:
    """Run the ablation STUDY: every axis combination x area x seed, recorded in results.sqlite.

    Every grid point is validated as a mission before anything runs. A run that fails is recorded
    with its error and the study goes on; an interrupted study continues with --resume.
    """
    from covplan.ablate import run_study

    if resume and overwrite:
        raise click.UsageError("--resume and --overwrite exclude each other")
    result = run_study(
        study, out, executor=executor, workers=workers, resume=resume, retry_failed=retry_failed,
        overwrite=overwrite, ray_address=ray_address, progress=progress, figures=not no_figures,
    )
    click.echo(
        f"{result.total} grid points: ran {result.ran}, kept {result.skipped} from before; "
        f"ok {result.ok}, failed {result.failed} ({result.wall_s:.1f} s)"
    )
    if result.stale_rows:
        click.echo(f"note: {result.stale_rows} row(s) in the database belong to an earlier version of the study "
                   "and are not reported")
    click.echo(f"outputs in {result.out_dir} (summary.md, results.csv, results.sqlite)")
