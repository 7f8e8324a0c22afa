"""The ``covplan`` command line: a thin layer over the Python API."""

from __future__ import annotations

import json
import sys
import time
import traceback
from pathlib import Path

import click

from covplan import __version__
from covplan.errors import CovplanError


def _fail(exc: BaseException) -> None:
    if isinstance(exc, CovplanError):
        click.echo(f"covplan: error: {exc}", err=True)
        sys.exit(exc.exit_code)
    click.echo("covplan: internal error (a bug; please report it with the traceback below)", err=True)
    traceback.print_exception(exc, file=sys.stderr)
    sys.exit(1)


class _Group(click.Group):
    def invoke(self, ctx: click.Context):
        try:
            return super().invoke(ctx)
        except (click.exceptions.Exit, click.exceptions.Abort, click.ClickException, SystemExit):
            raise
        except KeyboardInterrupt:
            click.echo("covplan: interrupted", err=True)
            sys.exit(130)
        except Exception as exc:  # noqa: BLE001 - the one place errors become exit codes
            _fail(exc)


@click.group(cls=_Group, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="covplan")
@click.option("-v", "--verbose", is_flag=True, help="Show plugin libraries' own logging (OMPL).")
@click.pass_context
def cli(ctx: click.Context, verbose: bool) -> None:
    """covplan: SLAM-assisted coverage path planning."""
    ctx.ensure_object(dict)
    ctx.obj["verbose"] = verbose
    if verbose:
        import os

        os.environ["COVPLAN_VERBOSE"] = "1"


def _load(mission_path: str):
    from covplan.mission import load_mission

    return load_mission(mission_path)


def _out_dir(mission, out: str | None) -> Path:
    from covplan.outputs import default_run_dir

    return Path(out) if out else default_run_dir(mission.name)


def _plan_and_write(mission, out_dir: Path, figures: bool = True):
    from covplan import __version__ as v
    from covplan.figures import write_plan_figures
    from covplan.outputs import write_plan_outputs
    from covplan.planner import plan_mission
    from covplan.plugins import default_plugin_manager

    pm = default_plugin_manager()
    pm.hook.covplan_before_mission_run(mission=mission, out_dir=out_dir)
    try:
        plan = plan_mission(mission)
        pm.hook.covplan_after_plan_built(mission=mission, plan=plan)
        write_plan_outputs(out_dir, plan, mission.resolved(v))
        if figures:
            write_plan_figures(out_dir, plan, mission.name)
    except BaseException as exc:
        pm.hook.covplan_on_mission_error(mission=mission, error=exc)
        raise
    return plan


def _report(out_dir: Path, enabled: bool) -> None:
    """Write report.html into the run directory (unless disabled) and say where it is."""
    if not enabled:
        return
    try:
        from covplan.report import write_report
    except ImportError:  # pragma: no cover - the report module ships with covplan
        return
    click.echo(f"report: {write_report(out_dir)}")


def _summary(plan) -> str:
    m = plan.metrics
    return (
        f"{int(m['n_cells'])} cells, path {m['path_length_m']:.1f} m "
        f"(sweeps {m['sweep_length_m']:.1f}, transit {m['transit_length_m']:.1f}), "
        f"{int(m['turns'])} turns, coverage {m['coverage_ratio']:.4f}, outside {m['outside_ratio']:.4f}, "
        f"{m['planning_time_s'] * 1000:.0f} ms"
    )


@cli.command()
@click.argument("mission", type=click.Path(dir_okay=False))
@click.option("--out", "out", type=click.Path(file_okay=False), help="Run directory (default runs/<name>-<time>).")
@click.option("--no-figures", is_flag=True, help="Skip the PNG figures.")
@click.option("--no-report", is_flag=True, help="Skip report.html.")
def plan(mission: str, out: str | None, no_figures: bool, no_report: bool) -> None:
    """Plan MISSION offline and write the run outputs."""
    m = _load(mission)
    out_dir = _out_dir(m, out)
    p = _plan_and_write(m, out_dir, figures=not no_figures)
    for note in p.notes:
        click.echo(f"note: {note}")
    click.echo(f"planned {m.name}: {_summary(p)}")
    click.echo(f"outputs in {out_dir}")
    _report(out_dir, not no_report)
    if p.metrics.get("coverage_met", 1.0) < 1.0:  # short of its coverage target: said in a note
        sys.exit(4)


@cli.command()
@click.argument("mission", type=click.Path(dir_okay=False))
@click.option("--out", "out", type=click.Path(file_okay=False), help="Run directory (default runs/<name>-<time>).")
@click.option("--no-figures", is_flag=True, help="Skip the PNG figures.")
@click.option("--no-report", is_flag=True, help="Skip report.html.")
@click.option("--offline-only", is_flag=True, help="Stop after the offline plan.")
def run(mission: str, out: str | None, no_figures: bool, no_report: bool, offline_only: bool) -> None:
    """Run MISSION: the offline plan, then the online loop with its robot and SLAM."""
    m = _load(mission)
    out_dir = _out_dir(m, out)
    t0 = time.perf_counter()
    p = _plan_and_write(m, out_dir, figures=not no_figures)
    for note in p.notes:
        click.echo(f"note: {note}")
    click.echo(f"planned {m.name}: {_summary(p)}")
    if not offline_only:
        try:
            from covplan.online import run_online
        except ImportError:
            run_online = None
        if run_online is not None:
            result = run_online(m, p, out_dir, figures=not no_figures)
            click.echo(result.summary())
    click.echo(f"outputs in {out_dir} ({time.perf_counter() - t0:.1f} s)")
    _report(out_dir, not no_report)


@cli.command()
@click.argument("mission", type=click.Path(dir_okay=False))
def validate(mission: str) -> None:
    """Check MISSION (keys, types, plugins and their options, the area) without running it."""
    from covplan.planner import prepare

    m = _load(mission)
    prepared = prepare(m)
    for note in prepared.notes:
        click.echo(f"note: {note}")
    click.echo(f"{mission}: valid ({prepared.polygon.area:.2f} m^2, {len(prepared.polygon.interiors)} holes)")


@cli.command()
@click.option("--json", "as_json", is_flag=True, help="Machine-readable output.")
def plugins(as_json: bool) -> None:
    """List every installed plugin per stage, with its distribution and description."""
    from covplan.plugins import default_registry

    entries = default_registry().entries()
    if as_json:
        click.echo(json.dumps([
            {"kind": e.kind, "name": e.name, "distribution": e.distribution, "description": e.description,
             "options": e.cls.Params.model_json_schema().get("properties", {})}
            for e in entries
        ], indent=2))
        return
    kind = None
    for e in entries:
        if e.kind != kind:
            kind = e.kind
            click.echo(f"{kind}:")
        click.echo(f"  {e.name:<18} [{e.distribution}] {e.description}")


@cli.command()
def schema() -> None:
    """Print the JSON Schema of mission files (for editor completion)."""
    from covplan.mission import mission_schema

    click.echo(json.dumps(mission_schema(), indent=2))


def main(argv: list[str] | None = None) -> None:
    """Entry point of the ``covplan`` script."""
    try:
        from covplan.plugins import default_plugin_manager

        default_plugin_manager().hook.covplan_add_commands(cli=cli)
    except CovplanError as exc:
        _fail(exc)
    cli.main(args=argv, prog_name="covplan")


if __name__ == "__main__":  # pragma: no cover - python -m covplan.cli
    main()
