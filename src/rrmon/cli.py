"""The ``rrmon`` command line: analyze, monitor, simulate, evaluate, telemetry, demo.

Each command is a thin front end over the same engine (``rrmon.engine``). Errors a user
can cause become one line on stderr and an exit code (see ``rrmon.errors``); ``--debug``
shows the traceback instead.
"""

from __future__ import annotations

import logging
import sys

import typer
from rich.console import Console

from rrmon.errors import EXIT_INTERNAL, RrmonError

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    help="Contactless respiratory-rate monitoring from robot cameras.",
)
err_console = Console(stderr=True)
_state = {"debug": False}


@app.callback()
def _root(
    debug: bool = typer.Option(False, "--debug", help="Show tracebacks and debug logs."),
) -> None:
    _state["debug"] = debug
    logging.basicConfig(
        level=logging.DEBUG if debug else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
    )


def _register() -> None:
    """Attach each front end's commands; every module owns its own command function."""
    from rrmon.commands import register

    register(app)


def main() -> None:
    """Entry point: run the app and turn user errors into one line and an exit code."""
    _register()
    try:
        app(standalone_mode=False)
    except RrmonError as exc:
        if _state["debug"]:
            raise
        err_console.print(f"[bold red]error:[/] {exc}", highlight=False, soft_wrap=True)
        sys.exit(exc.exit_code)
    except (typer.Exit, SystemExit) as exc:
        code = getattr(exc, "exit_code", None)
        sys.exit(code if code is not None else getattr(exc, "code", 0))
    except KeyboardInterrupt:
        err_console.print("interrupted")
        sys.exit(130)
    except Exception as exc:  # click usage errors and anything unforeseen
        import click

        if isinstance(exc, click.exceptions.ClickException):
            exc.show()
            sys.exit(exc.exit_code)
        if isinstance(exc, click.exceptions.Abort):
            err_console.print("aborted")
            sys.exit(130)
        if _state["debug"]:
            raise
        err_console.print(
            f"[bold red]internal error:[/] {type(exc).__name__}: {exc} "
            "(run with --debug for the traceback and please report it)",
            highlight=False,
            soft_wrap=True,
        )
        sys.exit(EXIT_INTERNAL)
