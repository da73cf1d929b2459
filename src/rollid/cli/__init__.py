"""The ``rollid`` command: thin layer that parses, calls the library and prints.

Errors in the user's input (:class:`~rollid.record.InputError`, and any
``ValueError`` the library raises about arguments) end the command with a
one-line message on stderr and exit status 2, never a traceback.  Set
``ROLLID_DEBUG=1`` to get the traceback anyway.
"""

from __future__ import annotations

import os
import sys

import typer

# No rich markup in help texts: units such as "[s]" and "[m/s^2]" must print as written.
app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                  rich_markup_mode=None,
                  help="Identify vehicle roll dynamics from lateral acceleration and roll rate.")

#: Exit status for bad input (as click uses for usage errors).
EXIT_INPUT = 2


def _print_version(value: bool) -> None:
    if value:
        from .. import __version__

        print(f"rollid {__version__}")
        raise typer.Exit()


@app.callback()
def _main_options(
    version: bool = typer.Option(False, "--version", callback=_print_version,
                                 is_eager=True, help="Print rollid's version and exit."),
) -> None:
    """Identify vehicle roll dynamics from lateral acceleration and roll rate."""


def _register() -> None:
    # Sub-commands live in their own modules; importing them registers them on ``app``.
    from . import demo, identify, live, simulate  # noqa: F401


def error_message(exc: BaseException) -> str:
    """The one line shown for a refused input."""
    text = " ".join(str(exc).split())  # one line, whatever the message contained
    return f"error: {text}" if text else f"error: {type(exc).__name__}"


def run(argv: list[str] | None = None) -> int:
    """Run the command line ``argv`` (default ``sys.argv[1:]``); return the exit status."""
    _register()
    try:
        # Without standalone mode click returns an Exit's code instead of calling sys.exit.
        rv = app(args=argv, prog_name="rollid", standalone_mode=False)
    except typer.Exit as exc:
        return int(exc.exit_code or 0)
    except typer.Abort:
        _print_error("aborted")
        return 1
    except KeyboardInterrupt:
        _print_error("interrupted")
        return 130
    except Exception as exc:
        # Usage errors (unknown option, no command, bad choice) are click exceptions; typer
        # may carry its own copy of click, so they are recognised by what they can do.
        if callable(getattr(exc, "show", None)) and isinstance(getattr(exc, "exit_code", None),
                                                                int):
            exc.show()
            return exc.exit_code
        if isinstance(exc, ValueError) and not os.environ.get("ROLLID_DEBUG"):
            _print_error(error_message(exc))
            return EXIT_INPUT
        raise
    return rv if isinstance(rv, int) else 0


def _print_error(text: str) -> None:
    from rich.console import Console
    from rich.text import Text

    Console(stderr=True, highlight=False, soft_wrap=True).print(Text(text, style="bold red"))


def main(argv: list[str] | None = None) -> None:
    """Entry point of the ``rollid`` script."""
    sys.exit(run(argv))
