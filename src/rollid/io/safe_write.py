"""Outputs that never replace inputs, written atomically.

Two halves, used by every command (``identify``, ``simulate``, ``demo``) and by the
library writers:

- :func:`check_outputs` runs *before any work*: it refuses (with an
  :class:`OutputError`, a ``ValueError``, so the CLI prints one line and exits 2) any
  output that resolves -- symlinks and hard links included -- to an input, an input's
  sidecar or another output of the same run; an output that is a folder or not a regular
  file; an output whose folder cannot be written; and, unless ``force``, an existing file
  or report folder that rollid did not write.
- :class:`AtomicWrite` (and :func:`write_bytes` / :func:`write_text`) writes every file
  into a temporary file in the same folder and moves it into place with ``os.replace``;
  a report folder is built as a temporary sibling folder and swapped in.  Whatever goes
  wrong -- an ``OSError``, Ctrl-C, SIGTERM (the CLI turns it into an exception) -- the
  temporaries are removed and the previous file is left as it was.

How rollid recognises its own files (so that a rerun may replace them):

- a table (CSV, Parquet, MDF) has the sidecar ``<file>.meta.json`` with
  ``"written_by": "rollid <version>"``, its ``"file"`` name and its size in ``"bytes"``;
- a sidecar itself says ``"written_by": "rollid ..."``;
- a results JSON is an object with the key ``"rollid_version"`` (or ``"written_by"``),
  among its opening keys when the file is too large (> 16 MiB) to be parsed for the check;
- a report folder holds ``index.html.meta.json`` listing every file of the report;
  only those files (and rollid's own temporaries) count as rollid's.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import re
import secrets
import signal
import stat
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path
from typing import Any

__all__ = [
    "MANIFEST",
    "SIDECAR_SUFFIX",
    "TMP_PREFIX",
    "AtomicWrite",
    "OutputError",
    "check_outputs",
    "is_rollid_file",
    "sidecar",
    "table_outputs",
    "write_bytes",
    "write_text",
]

#: Free-form metadata and the ownership mark of a table go beside it under this suffix.
SIDECAR_SUFFIX = ".meta.json"
#: Every temporary file or folder rollid makes starts with this (hidden, same folder).
TMP_PREFIX = ".rollid-tmp-"
#: The ownership mark of a report folder: the sidecar of its index.html, listing its files.
MANIFEST = "index.html" + SIDECAR_SUFFIX

# Sidecars and results are small; a larger file is not rollid's (and is never read whole).
_MAX_MARK_BYTES = 16 * 2**20
# A results JSON too large to parse for the check: its opening keys must carry the mark.
_JSON_MARK = re.compile(rb'^(?:\xef\xbb\xbf)?\s*\{(?:\s*"(?:schema|rollid_version|written_by)"'
                        rb'\s*:\s*"[^"]*"\s*,?)*?\s*"(?:rollid_version|written_by)"\s*:')


class OutputError(ValueError):
    """An output that must not or cannot be written: names the file and the problem.

    A ``ValueError`` like :class:`~rollid.record.InputError`, so the CLI prints it as one
    line and exits with status 2.
    """

    def __init__(self, path: str | os.PathLike[str], problem: str):
        self.path = Path(path)
        self.problem = problem
        super().__init__(f"{path}: {problem}")


def sidecar(path: str | os.PathLike[str]) -> Path:
    """``<path>.meta.json``: where rollid keeps a file's units, metadata and mark."""
    p = Path(path)
    return p.with_name(p.name + SIDECAR_SUFFIX)


def table_outputs(path: str | os.PathLike[str]) -> list[Path]:
    """The files :func:`rollid.io.write_table` writes for ``path``: it and its sidecar."""
    return [Path(path), sidecar(path)]


def _companions(path: Path) -> list[tuple[Path, str]]:
    """An input and the files a reader may read with it (its sidecar, an ERG's .info)."""
    return [(path, f"the input {path}"),
            (sidecar(path), f"the sidecar of the input {path}"),
            (path.with_name(path.name + ".info"), f"the info file of the input {path}")]


def _real(path: Path) -> str:
    return os.path.realpath(os.fspath(path))


def _inode(path: Path | str) -> tuple[int, int] | None:
    try:
        st = os.stat(path)
    except OSError:
        return None
    return (st.st_dev, st.st_ino) if stat.S_ISREG(st.st_mode) else None


def _problem(exc: BaseException) -> str:
    if isinstance(exc, OSError) and exc.strerror:
        return exc.strerror[0].lower() + exc.strerror[1:]
    return str(exc) or type(exc).__name__


# -- what is rollid's -----------------------------------------------------------------------

def _read_json_mark(path: Path) -> Any:
    try:
        if path.stat().st_size > _MAX_MARK_BYTES:
            return None
        return json.loads(path.read_bytes())
    except (OSError, ValueError):
        return None


def _says_rollid(obj: Any) -> bool:
    return isinstance(obj, dict) and str(obj.get("written_by", "")).startswith("rollid")


def is_rollid_file(path: str | os.PathLike[str]) -> bool:
    """Whether the existing file ``path`` was written by rollid (see the module's rules)."""
    p = Path(path)
    name = p.name.lower()
    if name.endswith(SIDECAR_SUFFIX):
        return _says_rollid(_read_json_mark(p))
    if name.endswith(".json"):
        obj = _read_json_mark(p)
        if isinstance(obj, dict):
            return "rollid_version" in obj or _says_rollid(obj)
        try:
            with open(p, "rb") as fh:
                head = fh.read(4096)
        except OSError:
            return False
        return bool(_JSON_MARK.match(head))
    mark = _read_json_mark(sidecar(p))
    if not _says_rollid(mark) or mark.get("file") != p.name:
        return False
    if "bytes" in mark:
        try:
            return int(mark["bytes"]) == os.stat(p).st_size
        except (OSError, TypeError, ValueError):
            return False
    return True


def _report_files(folder: Path) -> set[str]:
    """The names rollid's manifest in ``folder`` lists (empty when there is none)."""
    mark = _read_json_mark(folder / MANIFEST)
    if not _says_rollid(mark):
        return set()
    files = mark.get("files")
    return ({str(f) for f in files if isinstance(f, str)} | {MANIFEST}
            if isinstance(files, list) else set())


def _foreign_entries(folder: Path) -> list[str]:
    """The entries of an existing ``folder`` that rollid did not write, sorted."""
    own = _report_files(folder)
    return sorted(e for e in os.listdir(folder) if e not in own and not e.startswith(TMP_PREFIX))


# -- the check before the work --------------------------------------------------------------

def _check_writable_place(path: Path) -> None:
    """The nearest existing ancestor of ``path`` is a folder rollid can create files in."""
    parent = path.parent
    while not parent.exists():
        if parent.parent == parent:
            break
        parent = parent.parent
    if not parent.is_dir():
        raise OutputError(path, f"{parent} is not a folder")
    # A probe, not os.access: it also sees read-only mounts, ACLs and immutable folders,
    # and root's permissions.
    probe = parent / f"{TMP_PREFIX}{secrets.token_hex(4)}-probe"
    try:
        fd = os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    except OSError as exc:
        raise OutputError(path, f"cannot write into {parent} ({_problem(exc)})") from None
    os.close(fd)
    with contextlib.suppress(OSError):
        os.unlink(probe)


def check_outputs(
    inputs: Iterable[str | os.PathLike[str]],
    outputs: Iterable[str | os.PathLike[str]] = (),
    *,
    folders: Mapping[str | os.PathLike[str], Iterable[str]] | None = None,
    force: bool = False,
) -> None:
    """Refuse, before any work, outputs that would replace inputs or other people's files.

    Parameters
    ----------
    inputs : the files the run reads; each one's sidecar (``.meta.json``) and info file
        (``.info``) are protected with it.
    outputs : every file the run writes, sidecars included (see :func:`table_outputs`).
    folders : report folders the run owns -> the names of the files it writes into each.
    force : replace existing files (and write into report folders holding files) that
        rollid did not write.  Never lets an output replace an input.

    Raises :class:`OutputError` naming the first offending output.
    """
    folders = {Path(d): list(names) for d, names in (folders or {}).items()}
    protected: dict[str, str] = {}
    protected_inodes: dict[tuple[int, int], str] = {}
    for inp in inputs:
        for path, what in _companions(Path(inp)):
            protected.setdefault(_real(path), what)
            ino = _inode(path)
            if ino is not None:
                protected_inodes.setdefault(ino, what)
    claimed: dict[str, str] = {}

    def claim(path: Path, what: str) -> None:
        real = _real(path)
        via = f" (a link to {real})" if os.path.islink(path) else ""
        hit = protected.get(real)
        if hit is None:
            hit = protected_inodes.get(_inode(path) or (-1, -1))
            via = " (a hard link to it)" if hit else via
        if hit is not None:
            raise OutputError(path, f"would overwrite {hit}{via}; outputs never replace inputs")
        if real in claimed:
            notes = "; ".join(dict.fromkeys(w for w in (claimed[real], what) if w))
            raise OutputError(path, f"given for two outputs of this run{via}"
                              f"{f' ({notes})' if notes else ''}; give each its own name")
        claimed[real] = what

    files = [Path(p) for p in outputs]
    for d, names in folders.items():
        if os.path.lexists(d) and not d.is_dir():
            raise OutputError(d, "exists and is not a folder (the report is a folder)")
        for name in names:
            claim(d / name, f"a file of the report {d}")
        real_d = _real(d)
        for p in files:
            if os.path.commonpath([real_d, _real(p)]) == real_d:
                raise OutputError(p, f"is inside the report folder {d}, which rollid replaces "
                                  "as a whole; write it elsewhere")
        if d.is_dir():
            foreign = _foreign_entries(d)
            if foreign and not force:
                shown = ", ".join(foreign[:3]) + (", ..." if len(foreign) > 3 else "")
                raise OutputError(d, f"the folder holds files rollid did not write ({shown}); "
                                  "choose a new or empty folder, or --force to write beside "
                                  "them (none of them is deleted)")
        # The new report is built beside the folder and swapped in: its parent is written.
        _check_writable_place(Path(_real(d)))
    names = {os.fspath(p) for p in files}
    for p in files:
        base = os.fspath(p)[: -len(SIDECAR_SUFFIX)]
        claim(p, f"the sidecar of {base}" if p.name.endswith(SIDECAR_SUFFIX) and base in names
              else "")
    for p in files:
        if p.is_dir():
            raise OutputError(p, "is a folder; give a file name")
        if p.exists():
            if not stat.S_ISREG(os.stat(p).st_mode):
                raise OutputError(p, "exists and is not a regular file")
            if not force and not is_rollid_file(p):
                raise OutputError(p, "exists and was not written by rollid; choose another "
                                  "name or --force to replace it")
        _check_writable_place(Path(_real(p)))


# -- atomic writes --------------------------------------------------------------------------

@contextlib.contextmanager
def _signals_held() -> Iterator[None]:
    """SIGINT and SIGTERM wait while a set of files is moved into place (or cleaned up),
    so an interrupt leaves either all of them old or all of them new."""
    try:
        old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
    except (AttributeError, OSError, ValueError):
        old = None
    try:
        yield
    finally:
        if old is not None:
            signal.pthread_sigmask(signal.SIG_SETMASK, old)


def _temp_name(final: Path) -> Path:
    # Ends with the final name, so writers that pick a format or compression by suffix
    # (pandas: .gz) do the same; short enough for a 255-byte name.
    return final.with_name(f"{TMP_PREFIX}{secrets.token_hex(4)}-{final.name[-200:]}")


def _make_parent(path: Path) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(path, f"cannot create its folder {path.parent} ({_problem(exc)})"
                          ) from None


def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


class AtomicWrite:
    """A set of outputs that appear together, complete, or not at all.

    ::

        with AtomicWrite() as tx:
            tmp = tx.file("out.csv")          # write the data to tmp
            tmp_meta = tx.file("out.csv.meta.json")
            d = tx.folder("report/")          # fill the temporary folder d

    On leaving the block without an exception every temporary is moved into place (files
    with ``os.replace``; a folder swapped for the old one).  On any exception -- Ctrl-C and
    SIGTERM included -- every temporary is removed and the old outputs are untouched; an
    ``OSError`` becomes an :class:`OutputError` naming the output.  A path that is a
    symlink is written through: the file it points to is replaced.
    """

    def __init__(self) -> None:
        self._files: list[tuple[Path, Path, Path]] = []      # (temporary, target, as given)
        self._folders: list[tuple[Path, Path, Path, bool]] = []  # (tmp, target, given, force)
        self._extra: list[Path] = []
        self._current: Path | None = None

    def file(self, path: str | os.PathLike[str]) -> Path:
        """A new empty temporary file for ``path``, in its folder (created when missing)."""
        given = Path(path)
        target = Path(_real(given))
        self._current = given
        if target.is_dir():
            raise OutputError(given, "is a folder; give a file name")
        _make_parent(target)
        while True:
            tmp = _temp_name(target)
            try:
                fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
            except FileExistsError:
                continue
            except OSError as exc:
                raise OutputError(given, f"cannot write ({_problem(exc)})") from None
            os.close(fd)
            self._files.append((tmp, target, given))
            return tmp

    def folder(self, path: str | os.PathLike[str], *, force: bool = False) -> Path:
        """A new empty temporary folder for the report folder ``path`` (a sibling of it).

        On commit it replaces ``path`` when that is missing, empty or holds only rollid's
        files; otherwise (``force``) its files are moved into ``path`` one by one and only
        rollid's old files there are removed.
        """
        given = Path(path)
        target = Path(_real(given))
        self._current = given
        if os.path.lexists(target) and not target.is_dir():
            raise OutputError(given, "exists and is not a folder (the report is a folder)")
        _make_parent(target)
        while True:
            tmp = _temp_name(target)
            try:
                os.mkdir(tmp, 0o777)
            except FileExistsError:
                continue
            except OSError as exc:
                raise OutputError(given, f"cannot write ({_problem(exc)})") from None
            self._folders.append((tmp, target, given, force))
            return tmp

    def also_remove(self, path: str | os.PathLike[str]) -> None:
        """Remove ``path`` too if the write fails (a writer's own stray temporary)."""
        self._extra.append(Path(path))

    def __enter__(self) -> AtomicWrite:
        return self

    def __exit__(self, et: type[BaseException] | None, ev: BaseException | None,
                 tb: Any) -> bool:
        if et is None:
            try:
                self._commit()
            except OSError as exc:
                self._cleanup()
                raise OutputError(self._current or "output", f"cannot write ({_problem(exc)})"
                                  ) from exc
            return False
        self._cleanup()
        if isinstance(ev, OSError):
            raise OutputError(self._current or "output", f"cannot write ({_problem(ev)})"
                              ) from ev
        return False

    # Everything is written and flushed before anything is moved; the moves run with the
    # signals held, so an interrupt never leaves half of a set of outputs new.
    def _commit(self) -> None:
        for tmp, _, given in self._files:
            self._current = given
            _fsync(tmp)
        with _signals_held():
            for tmp, target, given in self._files:
                self._current = given
                os.replace(tmp, target)
            for tmp, target, given, force in self._folders:
                self._current = given
                _swap_folder(tmp, target, force)
        self._files.clear()
        self._folders.clear()
        self._extra.clear()

    def _cleanup(self) -> None:
        with _signals_held():
            for tmp, *_ in self._files:
                with contextlib.suppress(OSError):
                    os.unlink(tmp)
            for tmp, *_ in self._folders:
                _remove_tree(tmp)
            for extra in self._extra:
                with contextlib.suppress(OSError):
                    os.unlink(extra)
        self._files.clear()
        self._folders.clear()
        self._extra.clear()


def _remove_tree(folder: Path) -> None:
    """Remove one of rollid's temporary folders (flat: the files rollid put there)."""
    with contextlib.suppress(OSError):
        for entry in os.listdir(folder):
            with contextlib.suppress(OSError):
                os.unlink(folder / entry)
        os.rmdir(folder)


def _swap_folder(tmp: Path, target: Path, force: bool) -> None:
    if not target.exists():
        os.rename(tmp, target)
        return
    old = _report_files(target)
    entries = os.listdir(target)
    foreign = [e for e in entries if e not in old and not e.startswith(TMP_PREFIX)]
    if not foreign:
        # Only rollid's files: the new folder takes the old one's place; the old one's
        # files (listed by name, never a recursive delete) go.
        aside = _temp_name(target)
        os.rename(target, aside)
        os.rename(tmp, target)
        for e in entries:
            with contextlib.suppress(OSError):
                os.unlink(aside / e)
        with contextlib.suppress(OSError):
            os.rmdir(aside)
        return
    if not force:
        # Someone put files there after check_outputs: leave them and the folder alone.
        _remove_tree(tmp)
        raise OSError(errno.ENOTEMPTY, "the folder now holds files rollid did not write")
    new = set(os.listdir(tmp))
    for e in sorted(new):
        os.replace(tmp / e, target / e)
    for e in old - new:
        with contextlib.suppress(OSError):
            os.unlink(target / e)
    os.rmdir(tmp)


def write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically; return ``path``."""
    with AtomicWrite() as tx:
        tmp = tx.file(path)
        with open(tmp, "wb") as fh:
            fh.write(data)
    return Path(path)


def write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically; return ``path``."""
    return write_bytes(path, text.encode("utf-8"))
