"""The ``caster`` command: builds the typer app and turns errors into a message, a hint and an
exit code (0 success, 2 bad input, 1 runtime failure). A traceback is printed only with
``CASTER_DEBUG=1``."""

from __future__ import annotations

import os
import sys
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import typer

from caster_core.environment import version_lines
from caster_core.errors import CasterError
from caster_core.logs import configure
from caster_core.registry import Registry


@dataclass
class CliState:
    """What every command shares: where plugins come from (tests pass their own)."""

    registry_factory: Callable[[], Registry] = Registry.discover
    _registry: Registry | None = None

    @property
    def registry(self) -> Registry:
        if self._registry is None:
            self._registry = self.registry_factory()
        return self._registry


def state(ctx: typer.Context) -> CliState:
    return ctx.find_root().obj


def _print_versions() -> None:
    for line in version_lines():
        typer.echo(line)


def _version_option(value: bool) -> None:
    if value:
        _print_versions()
        raise typer.Exit(0)


def build_app() -> typer.Typer:
    from caster_core.cli import bench, demos, pipeline, plugins, policy, report, scene, skills, stack, tasks, videos
    from caster_core.hooks import plugin_manager

    app = typer.Typer(
        name="caster",
        help="Turn imagined videos of a task into robot trajectories that a physics twin proves feasible.",
        no_args_is_help=True,
        add_completion=False,
        pretty_exceptions_enable=False,
    )

    @app.callback()
    def _root(
        log_level: str = typer.Option("info", "--log-level", envvar="CASTER_LOG_LEVEL", help="debug, info, warning or error."),
        log_json: bool | None = typer.Option(None, "--log-json/--log-console", help="Log format; default: console on a terminal, JSON otherwise."),
        _version: bool = typer.Option(False, "--version", callback=_version_option, is_eager=True,
                                      help="Print the versions of caster-core, its engines and Python, and exit."),
    ) -> None:
        """caster: video-to-trajectory transfer by constrained optimization in a digital twin."""
        configure(log_level, json=log_json)

    @app.command()
    def version() -> None:
        """Print the versions of caster-core, its engines and Python."""
        _print_versions()

    app.add_typer(pipeline.app, name="pipeline")
    app.add_typer(plugins.app, name="plugins")
    app.add_typer(videos.app, name="videos")
    app.add_typer(tasks.app, name="tasks")
    app.add_typer(scene.app, name="scene")
    app.add_typer(demos.app, name="demos")
    app.add_typer(skills.app, name="skills")
    app.add_typer(stack.app, name="stack")
    app.add_typer(policy.app, name="policy")
    app.command("bench")(bench.bench)
    app.command("report")(report.report)
    plugin_manager().hook.caster_cli_commands(app=app)
    return app


def _print_error(exc: CasterError) -> None:
    typer.echo(f"error: {exc.message}", err=True)
    typer.echo(f"hint: {exc.hint}", err=True)


def main(argv: Sequence[str] | None = None, registry_factory: Callable[[], Registry] | None = None) -> int:
    """Run the CLI with ``argv`` (default: ``sys.argv[1:]``); returns the exit code."""
    debug = os.environ.get("CASTER_DEBUG", "") not in ("", "0")
    obj = CliState(registry_factory) if registry_factory else CliState()
    try:
        configure(os.environ.get("CASTER_LOG_LEVEL", "info"))  # until the options are parsed
        command = typer.main.get_command(build_app())
        result = command.main(args=list(sys.argv[1:] if argv is None else argv), prog_name="caster", standalone_mode=False, obj=obj)
        return result if isinstance(result, int) else 0
    except CasterError as exc:
        if debug:
            traceback.print_exc()
        _print_error(exc)
        return exc.exit_code
    except typer.Exit as exc:
        return exc.exit_code
    except (typer.Abort, KeyboardInterrupt):
        typer.echo("interrupted: finished work is kept; rerun with --resume to continue", err=True)
        return 130
    except Exception as exc:  # noqa: BLE001 - last resort: one line, not a traceback
        if callable(getattr(exc, "show", None)) and isinstance(getattr(exc, "exit_code", None), int):
            exc.show()  # a usage error from the command-line parser: it prints its own message
            # A bare `caster` or `caster pipeline` asks for help: that is not an error.
            return 0 if type(exc).__name__ == "NoArgsIsHelpError" else exc.exit_code
        if debug:
            traceback.print_exc()
        _print_error(CasterError(f"unexpected {type(exc).__name__}: {exc}"))
        return 1


def entry_point() -> None:
    sys.exit(main())
