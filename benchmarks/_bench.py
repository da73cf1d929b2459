"""Command line shared by the benchmark scripts: ``--help`` only helps, ``--write`` writes.

A benchmark run without ``--write`` prints its table and touches nothing; with ``--write``
it replaces its ``docs/benchmarks-*.md`` (or ``--out PATH``) atomically, so an interrupted
run never leaves half a table behind.
"""

from __future__ import annotations

import argparse
import os
import tempfile
from pathlib import Path

DOCS = Path(__file__).resolve().parents[1] / "docs"
#: The team's measured drives, read in place: $ROLLID_SHARED_DATA/real or ../shared/data/real.
REAL_DATA = Path(os.environ.get("ROLLID_SHARED_DATA",
                                Path(__file__).resolve().parents[2] / "shared" / "data")) / "real"


def parser(doc: str | None, default_out: str | None) -> argparse.ArgumentParser:
    """An argparse parser whose description is the script's docstring.

    ``default_out`` is the file under ``docs/`` that ``--write`` replaces (None: the
    script only prints).
    """
    ap = argparse.ArgumentParser(description=doc,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    if default_out is not None:
        ap.add_argument("--write", action="store_true",
                        help=f"write the table to docs/{default_out} (default: print only)")
        ap.add_argument("--out", type=Path, default=DOCS / default_out,
                        help="file that --write replaces (default: %(default)s)")
    return ap


def write(args: argparse.Namespace, text: str) -> None:
    """Write ``text`` to ``args.out`` only when ``--write`` was given (atomic replace)."""
    if not getattr(args, "write", False):
        print(f"\n(not written; pass --write to replace {args.out})")
        return
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=out.parent, prefix=f".{out.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        os.replace(tmp, out)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    print(f"\nwritten to {out}")
