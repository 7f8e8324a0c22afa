"""The ``covplan`` command line: a thin layer over the Python API."""

from __future__ import annotations

import json
import os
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
    from covplan.runner import plan_run

    return plan_run(mission, None, out_dir, figures=figures)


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
        f"{int(m['turns'])} turns ({int(m.get('sharp_turns', 0))} corners over 35 deg, "
        f"{m.get('turning_rev', 0.0):.0f} revolutions turned), "
        f"coverage {m['coverage_ratio']:.4f}, outside {m['outside_ratio']:.4f}, "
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
@click.option(
    "--progress", "progress", type=click.Choice(["auto", "bar", "log", "none"]), default="auto", show_default=True,
    help="auto: a live bar on a terminal, a log line every --progress-interval seconds otherwise (on stderr).",
)
@click.option("--progress-interval", type=click.FloatRange(min=0), default=10.0, show_default=True,
              help="Seconds (wall clock) between two progress log lines.")
@click.option("-q", "--quiet", is_flag=True, help="No progress display (same as --progress none).")
def run(mission: str, out: str | None, no_figures: bool, no_report: bool, offline_only: bool,
        progress: str, progress_interval: float, quiet: bool) -> None:
    """Run MISSION: the offline plan, then the online loop with its robot and SLAM.

    Ctrl-C or SIGTERM stops the robot at the end of the current control period and still writes
    every output (stop reason "interrupted", exit status 128 + the signal); a second one aborts.
    """
    from covplan.progress import ProgressDisplay, StopSignals

    with StopSignals(notify=lambda msg: click.echo(f"covplan: {msg}", err=True)) as signals:
        try:
            code = _run(mission, out, no_figures, no_report, offline_only,
                        ProgressDisplay("none" if quiet else progress, interval=progress_interval), signals)
        except KeyboardInterrupt:
            if signals.received is None:
                raise
            click.echo("covplan: interrupted", err=True)
            code = signals.exit_code
    if code:
        sys.exit(code)


def _run(mission: str, out: str | None, no_figures: bool, no_report: bool, offline_only: bool,
         display, signals) -> int | None:
    m = _load(mission)
    out_dir = _out_dir(m, out)
    t0 = time.perf_counter()
    p = _plan_and_write(m, out_dir, figures=not no_figures)
    for note in p.notes:
        click.echo(f"note: {note}")
    click.echo(f"planned {m.name}: {_summary(p)}")
    code = None
    if offline_only and p.metrics.get("coverage_met", 1.0) < 1.0:  # short of its target: said in a note
        code = 4
    if not offline_only:
        from covplan.runner import drive_run

        def attach(loop) -> None:
            loop.progress = display
            signals.target = loop

        try:
            result = drive_run(m, p, out_dir, figures=not no_figures, on_start=attach)
        finally:
            signals.target = None
            display.close()
        click.echo(result.summary())
        if result.stop_reason == "interrupted":
            code = signals.exit_code or 130
        elif not getattr(result, "target_met", True):
            click.echo(f"the run ended short of its target: {result.stop_reason}", err=True)
            code = 4
    click.echo(f"outputs in {out_dir} ({time.perf_counter() - t0:.1f} s)")
    _report(out_dir, not no_report)
    return code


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
             "options": e.cls.Params.model_json_schema().get("properties", {}),
             "requires": list(e.requires), "extra": e.extra, "available": e.available}
            for e in entries
        ], indent=2))
        return
    kind = None
    for e in entries:
        if e.kind != kind:
            kind = e.kind
            click.echo(f"{kind}:")
        missing = "" if e.available else f" (not usable here: {e.install_hint})"
        click.echo(f"  {e.name:<18} [{e.distribution}] {e.description}{missing}")


@cli.command()
def schema() -> None:
    """Print the JSON Schema of mission files (for editor completion)."""
    from covplan.mission import mission_schema

    click.echo(json.dumps(mission_schema(), indent=2))


class _ClosedPipeGuard:
    """``sys.stdout`` that, once its reader has gone (``covplan plan m.yaml | head -1``), drops
    the rest of the output instead of failing: the command still finishes and writes its files."""

    def __init__(self, stream) -> None:
        self._stream = stream
        self.broken = False

    def write(self, data):
        if not self.broken:
            try:
                return self._stream.write(data)
            except BrokenPipeError:
                self._broke()
        return len(data)

    def flush(self) -> None:
        if not self.broken:
            try:
                self._stream.flush()
            except BrokenPipeError:
                self._broke()

    def _broke(self) -> None:
        self.broken = True
        try:  # the interpreter's own flush at exit must not fail either
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, self._stream.fileno())
            os.close(devnull)
        except (OSError, ValueError):
            pass

    def __getattr__(self, name: str):
        return getattr(self._stream, name)


def main(argv: list[str] | None = None) -> None:
    """Entry point of the ``covplan`` script (and of ``python -m covplan``)."""
    if not isinstance(sys.stdout, _ClosedPipeGuard) and sys.stdout is not None:
        sys.stdout = _ClosedPipeGuard(sys.stdout)
    try:
        from covplan.plugins import default_plugin_manager

        default_plugin_manager().hook.covplan_add_commands(cli=cli)
    except CovplanError as exc:
        _fail(exc)
    cli.main(args=argv, prog_name="covplan")


if __name__ == "__main__":  # pragma: no cover - python -m covplan.cli (python -m covplan: __main__.py)
    main()
