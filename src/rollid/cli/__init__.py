"""The ``rollid`` command: thin layer that parses, calls the library and prints.

Errors in the user's input (:class:`~rollid.record.InputError`: files, channels,
options and arguments) and outputs that cannot or must not be written
(:class:`~rollid.io.safe_write.OutputError`, and an ``OSError`` of the file system) end
the command with a one-line message on stderr and exit status 2, never a traceback.
Anything else (a ``ValueError`` included) is a bug in rollid, not the user's mistake: one
line says so, where its traceback was saved, and the command exits with status
:data:`EXIT_BUG` (70).  Set ``ROLLID_DEBUG=1`` to get the traceback on stderr instead.

Ctrl-C (SIGINT) and SIGTERM end it with the line "interrupted" and exit status 130 or
143, after every temporary output has been removed (the writes are atomic: see
``rollid.io.safe_write``).
"""

from __future__ import annotations

import io
import os
import signal
import sys
import threading
import unicodedata
from collections.abc import Iterator
from contextlib import contextmanager

import typer

from ..threads import single_threaded_defaults

# No rich markup in help texts: units such as "[s]" and "[m/s^2]" must print as written.
app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                  rich_markup_mode=None,
                  help="Identify vehicle roll dynamics from lateral acceleration and roll rate.")

#: Exit status for bad input (as click uses for usage errors).
EXIT_INPUT = 2
#: Exit status for an internal error, a bug in rollid (EX_SOFTWARE of sysexits.h).
EXIT_BUG = 70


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


#: Sub-command name -> the module that registers it on ``app`` when imported.
COMMANDS = {"identify": "identify", "batch": "batch", "demo": "demo", "live": "live",
            "simulate": "simulate"}


def _register(argv: list[str] | None = None) -> None:
    """Import the sub-command modules (importing one registers it on ``app``).

    With a command line that names one sub-command, only that module is imported: the
    process start of ``rollid identify`` does not pay for dask (batch), python-can (live)
    or the simulator.  Anything else (no command, ``--help``, a misspelt command) imports
    them all, so that help and click's suggestions list every command.
    """
    import importlib

    args = sys.argv[1:] if argv is None else argv
    first = next((a for a in args if not a.startswith("-")), None)
    names = [COMMANDS[first]] if first in COMMANDS else list(COMMANDS.values())
    for name in names:
        importlib.import_module(f"{__name__}.{name}")


# Bidirectional overrides and line/paragraph separators reorder or break what a terminal
# shows; other format characters (zero-width joiners in emoji, soft hyphens) are harmless.
_UNSAFE_FORMAT = frozenset("\u061c\u200e\u200f\u202a\u202b\u202c\u202d\u202e"
                           "\u2066\u2067\u2068\u2069\u2028\u2029")


def printable(text: object) -> str:
    """``text`` safe for a terminal: control characters (escape sequences, bells, carriage
    returns, newlines) and bidi overrides shown as ``\\x1b``/``\\u202e`` escapes.

    For everything a file supplies (paths, channel names, notes) before it is printed.
    Print the result as a rich ``Text`` (never as markup) so ``[bold]`` stays literal.
    """
    s = str(text)
    if s.isprintable():
        return s
    out = []
    for ch in s:
        if ch == " " or ch.isprintable() and ch not in _UNSAFE_FORMAT:
            out.append(ch)
        elif unicodedata.category(ch) in ("Cc", "Zl", "Zp") or ch in _UNSAFE_FORMAT:
            code = ord(ch)
            out.append(f"\\x{code:02x}" if code < 0x100 else f"\\u{code:04x}")
        else:
            out.append(ch)  # other format or private-use characters: displayed as they are
    return "".join(out)


def error_message(exc: BaseException) -> str:
    """The one line shown for a refused input or output."""
    text = " ".join(str(exc).split())  # one line, whatever the message contained
    return printable(f"error: {text}" if text else f"error: {type(exc).__name__}")


class Interrupted(BaseException):
    """SIGINT or SIGTERM arrived: unwinds like KeyboardInterrupt (removing temporaries on
    the way) but is not caught by typer, which would turn it into a silent exit."""

    def __init__(self, signum: int):
        self.signum = signum
        super().__init__(signal.Signals(signum).name)


def _raise_interrupted(signum: int, frame: object) -> None:
    raise Interrupted(signum)


@contextmanager
def _signals_raise() -> Iterator[None]:
    """SIGINT and SIGTERM raise :class:`Interrupted` while the command runs."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = {s: signal.signal(s, _raise_interrupted) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)


def _os_error_message(exc: OSError) -> str:
    where = f"{exc.filename}: " if exc.filename else ""
    return error_message(f"{where}{exc.strerror or exc}")


def run(argv: list[str] | None = None) -> int:
    """Run the command line ``argv`` (default ``sys.argv[1:]``); return the exit status."""
    _register(argv)
    try:
        with _signals_raise():
            return _run(argv)
    except Interrupted as exc:
        # The signal came after the command had finished (e.g. while restoring handlers).
        _print_error("interrupted")
        return 128 + exc.signum


def _run(argv: list[str] | None) -> int:
    try:
        # Without standalone mode click returns an Exit's code instead of calling sys.exit.
        rv = app(args=argv, prog_name="rollid", standalone_mode=False)
    except Interrupted as exc:
        _print_error("interrupted")
        return 128 + exc.signum
    except typer.Exit as exc:
        if isinstance(exc.__cause__, KeyboardInterrupt):
            # typer's own translation of a Ctrl-C raised outside our handler
            _print_error("interrupted")
            return 130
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
            # click echoes the offending argument back: a file name from a glob can hold
            # terminal escapes, so its text goes through printable() like ours.
            buf = io.StringIO()
            exc.show(file=buf)
            sys.stderr.write("".join(printable(line) + "\n"
                                     for line in buf.getvalue().splitlines()))
            return exc.exit_code
        if os.environ.get("ROLLID_DEBUG"):
            raise
        from ..io.safe_write import OutputError
        from ..record import InputError

        if isinstance(exc, InputError | OutputError):
            _print_error(error_message(exc))
            return EXIT_INPUT
        if isinstance(exc, OSError):
            # a file-system problem the command did not foresee (the writers name theirs)
            _print_error(_os_error_message(exc))
            return EXIT_INPUT
        _print_error(internal_error_message(exc, _save_traceback(exc)))
        return EXIT_BUG
    return rv if isinstance(rv, int) else 0


def _save_traceback(exc: BaseException) -> str | None:
    """Write ``exc``'s traceback to a new file in the temporary folder; its path, or None
    when it cannot be written."""
    import tempfile
    import traceback

    from .. import __version__

    try:
        fd, path = tempfile.mkstemp(prefix="rollid-traceback-", suffix=".txt")
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(f"rollid {__version__}, python {sys.version.split()[0]}\n"
                    f"command: rollid {' '.join(sys.argv[1:])}\n\n")
            f.write("".join(traceback.format_exception(exc)))
    except OSError:
        return None
    return path


def internal_error_message(exc: BaseException, saved: str | None) -> str:
    """The one line shown for an exception that is not the user's mistake."""
    what = " ".join(str(exc).split())
    where = f"traceback saved to {saved}; " if saved else ""
    return printable(f"internal error (a bug in rollid, not in your input): "
                     f"{type(exc).__name__}{': ' + what if what else ''} ({where}run again "
                     f"with ROLLID_DEBUG=1 to see the traceback)")


def _print_error(text: str) -> None:
    from rich.console import Console
    from rich.text import Text

    Console(stderr=True, highlight=False, soft_wrap=True).print(Text(text, style="bold red"))


#: glibc malloc settings of the ``rollid`` process (``mallopt``), fixed (which also stops
#: glibc raising its mmap threshold by itself): blocks up to 4 MiB — the chunk temporaries
#: of the streamed stages (rollid.stream, result.series_blocks, 0.5 MB) and the 100 Hz
#: view's arrays of a 1 h record (2.9 MB) — come from the heap and are reused, and up to
#: 64 MiB of free heap top is kept; full-length arrays (29 MB per channel per hour at
#: 1 kHz) and the out-of-core readers' 8 MB blocks are mapped and given back when freed,
#: so that they do not stay resident in a fragmenting heap (a glibc that has raised its
#: threshold keeps them).  The earlier 1 MiB / 32 MiB mapped (and the kernel zeroed)
#: every 1-4 MB block afresh.  Measured, `rollid identify` 1 h at 1 kHz: Parquet (user +
#: sys CPU, /usr/bin/time, three runs each, load 1.8-2.8) 1 MiB / 32 MiB 12.5, 11.2,
#: 10.8 s, 1.23 M minor faults; 4 MiB / 64 MiB 9.9, 10.3, 10.5 s; 8 MiB / 64 MiB 10.1,
#: 9.7, 10.4 s, 0.22 M faults.  Peak RSS of the 1 h MF4 file (benchmarks/memory.py
#: --formats mf4, the format closest to the 600 MB target; it varies by ~30 MB from run to
#: run): 1 MiB / 32 MiB 586, 615, 586 MB (identify CPU 10.7, 10.3, 11.2 s); 4 MiB / 64 MiB
#: 593, 596, 612 MB (9.2, 8.2, 8.0 s); 2 MiB / 32 MiB 615 MB; 8 MiB / 64 MiB 656 MB.
_MALLOC = ((-3, 4 << 20), (-1, 64 << 20))      # (M_MMAP_THRESHOLD, M_TRIM_THRESHOLD)


def _tune_malloc() -> None:
    """Apply ``_MALLOC`` on glibc (nothing elsewhere, nor when the environment already
    sets malloc tunables: the user's choice wins)."""
    if not sys.platform.startswith("linux") or "malloc" in os.environ.get("GLIBC_TUNABLES", "") \
            or any(k.startswith("MALLOC_") for k in os.environ):
        return
    try:
        import ctypes

        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):
        return      # not glibc (musl has no mallopt)
    for param, value in _MALLOC:
        mallopt(param, value)


def main(argv: list[str] | None = None) -> None:
    """Entry point of the ``rollid`` script."""
    _tune_malloc()
    # before numpy is first imported (nothing above imports it): rollid.threads says why
    single_threaded_defaults()
    sys.exit(run(argv))
