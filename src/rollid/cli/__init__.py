"""The ``rollid`` command: thin layer that parses, calls the library and prints."""

from __future__ import annotations

import typer

app = typer.Typer(add_completion=False, no_args_is_help=True,
                  help="Identify vehicle roll dynamics from lateral acceleration and roll rate.")


def _register() -> None:
    # Sub-commands live in their own modules; importing them registers them on ``app``.
    from . import demo, identify, simulate  # noqa: F401


def main() -> None:
    _register()
    app()
