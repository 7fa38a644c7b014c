"""Output paths: checked before any work, written atomically, never replacing what is not ours.

A file is written beside its target and renamed over it.  An output folder
(``--out DIR``) is reserved first — :func:`reserve_dir` checks the path, creates
missing parents and makes the temporary sibling that the files go into — and
put in place by :meth:`OutputDir.commit` only once every file is complete
(``with reserve_dir(out) as tmp:`` commits when the block succeeds, discards otherwise).
``DIR`` may replace only an earlier output of the same kind (a plan is
recognised by its manifest ``format``), or anything with ``force``; the old
contents stay, moved aside, until the new folder is in place.  Interrupts are
held back during the renames (:func:`gcs.interrupts.deferred`).  Folders are
0755, files 0644 (docs/output-files.md).
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import stat
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterable

from .errors import InputError
from .interrupts import COMPLETED, deferred
from .wording import count

DIR_MODE, FILE_MODE = 0o755, 0o644


def write_atomic(path: str | Path, data: str | bytes) -> Path:
    """Write ``data`` to ``path`` through a temporary file in the same folder and ``os.replace``.

    The file is 0644; an OS failure becomes an :class:`InputError` naming the path.
    """
    path = Path(path)
    folder = os.path.dirname(os.path.abspath(path))
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=folder)
    except OSError as exc:
        raise InputError(f"{path}: cannot write here ({exc.strerror}); choose a writable folder") from None
    try:
        binary = isinstance(data, bytes)
        with os.fdopen(fd, "wb" if binary else "w", **({} if binary else {"encoding": "utf-8", "newline": ""})) as f:
            os.fchmod(f.fileno(), FILE_MODE)
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        with deferred():
            os.replace(tmp, path)
            COMPLETED.append(str(path))
    except BaseException as exc:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        if isinstance(exc, OSError):
            raise InputError(f"{path}: cannot write the file ({exc.strerror})") from None
        raise
    return path


def is_plan_dir(folder: Path) -> bool:
    """An earlier ``gcs plan`` output: its manifest.json has a ``format`` of ``gcs-plan/…``."""
    try:
        manifest = json.loads((folder / "manifest.json").read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError):
        return False
    return isinstance(manifest, dict) and str(manifest.get("format", "")).startswith("gcs-plan/")


def holds_only(names: Iterable[str]) -> Callable[[Path], bool]:
    """Recogniser of an earlier output made of the given file names only (the experiments')."""
    allowed = frozenset(names)

    def check(folder: Path) -> bool:
        try:
            return all(p.name in allowed and p.is_file() for p in folder.iterdir())
        except OSError:
            return False
    return check


@dataclass
class OutputDir:
    """A reserved output folder: fill :attr:`tmp`, then :meth:`commit` (or :meth:`discard`)."""

    flag: str                 # how the user named it, for messages ("--out plan")
    shown: str                # the path as given ("plan")
    target: Path              # absolute path of the folder to create or replace
    tmp: Path                 # the temporary sibling being filled
    made: tuple[Path, ...]    # missing parents this reservation created (outermost first)
    replaces: str             # "" (a new folder), "an earlier output", "a folder that is not ours (--force)"

    def commit(self) -> None:
        """Put the filled folder in place: old contents aside, new in, old removed (no interrupt in between)."""
        _set_modes(self.tmp)
        parent, name = self.target.parent, self.target.name
        with deferred():
            old = None
            try:
                if self.target.exists():
                    old = Path(tempfile.mkdtemp(prefix=f".{name}.", suffix=".old", dir=parent))
                    os.rmdir(old)
                    os.replace(self.target, old)
                os.replace(self.tmp, self.target)
            except OSError as exc:
                if old is not None and old.exists() and not self.target.exists():
                    os.replace(old, self.target)
                self.discard()
                raise InputError(f"{self.flag}: cannot put the output in place ({exc.strerror})") from None
            COMPLETED[:] = [c for c in COMPLETED if not os.path.abspath(c).startswith(f"{self.tmp}{os.sep}")]
            COMPLETED.append(self.shown)
            if old is not None:
                _remove_tree(old)

    def __enter__(self) -> Path:
        return self.tmp

    def __exit__(self, kind, exc, tb) -> None:
        if kind is None:
            self.commit()
        else:
            self.discard()

    def discard(self) -> None:
        """Remove the temporary folder and the parents this reservation created; the target is untouched."""
        _remove_tree(self.tmp)
        _remove_empty(self.made)


def reserve_dir(out: str | Path, *, force: bool = False, inputs: Iterable[str | Path] = (),
                ours: Callable[[Path], bool] = is_plan_dir, what: str = "an earlier gcs plan",
                flag: str = "--out") -> OutputDir:
    """Check ``out`` before any work and reserve it; :class:`InputError` (exit 2) says why it cannot be used.

    Refused: an existing file; the current folder or one holding it (``--out .``); a folder holding
    one of ``inputs`` unless it is ours; a non-empty folder that is not ``ours`` unless ``force``;
    a path under a file or where nothing can be created.  Missing parents are created.
    """
    shown = f"{flag} {out}"
    target = Path(os.path.abspath(out))
    real = Path(os.path.realpath(target))
    if target.exists() and not target.is_dir():
        raise InputError(f"{shown}: exists and is not a folder; choose a new folder for the output")
    cwd = Path(os.path.realpath(os.getcwd()))
    if real == cwd or real in cwd.parents:
        raise InputError(f"{shown}: is the current folder{'' if real == cwd else ' or holds it'}; the output "
                         f"replaces its whole folder, so give a new one, e.g. {flag} {Path(out) / 'plan'}")
    exists = target.is_dir()
    mine = exists and ours(target)
    for inp in inputs:
        if real in Path(os.path.realpath(inp)).parents and not mine:
            raise InputError(f"{shown}: holds the input {inp}; write the output to a new folder, "
                             f"e.g. {flag} {Path(out) / 'plan'}")
    replaces = ""
    if exists and not mine:
        entries = _entries(target, shown)
        if entries and not force:
            raise InputError(f"{shown}: exists and is not {what} ({count(len(entries), 'entry')}, "
                             f"e.g. {entries[0]!r}); refusing to replace it: choose a new folder, or add --force "
                             "to replace it (its contents are deleted once the new output is in place)")
        replaces = "a folder that is not ours (--force)" if entries else ""
    elif exists:
        replaces = what
    if exists and not os.access(target, os.W_OK | os.X_OK):
        raise InputError(f"{shown}: is read-only, so its old contents could not be removed; choose another folder")
    made = _make_parents(target.parent, shown)
    try:
        tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent))
        os.chmod(tmp, DIR_MODE)
    except OSError as exc:
        _remove_empty(made)
        raise InputError(f"{shown}: cannot write in {target.parent} ({exc.strerror}); "
                         "choose a writable folder") from None
    return OutputDir(shown, str(out), target, tmp, made, replaces)


def atomic_directory(target: str | Path, **kw) -> OutputDir:
    """``with atomic_directory(out) as tmp:`` fill ``tmp``; it replaces ``out`` when the block succeeds."""
    return reserve_dir(target, **kw)


def _entries(folder: Path, shown: str) -> list[str]:
    try:
        return sorted(p.name for p in folder.iterdir())
    except OSError as exc:
        raise InputError(f"{shown}: cannot read the folder ({exc.strerror})") from None


def _make_parents(parent: Path, shown: str) -> tuple[Path, ...]:
    """Create the missing folders down to ``parent``; the ones created, outermost first."""
    missing = []
    p = parent
    while not p.exists():
        if p.is_symlink():
            raise InputError(f"{shown}: {p} is a broken symbolic link; choose another folder")
        missing.append(p)
        p = p.parent
    if not p.is_dir():
        raise InputError(f"{shown}: {p} is a file, not a folder; choose another output path")
    made: list[Path] = []
    for d in reversed(missing):
        try:
            d.mkdir(mode=DIR_MODE)
            os.chmod(d, DIR_MODE)
        except OSError as exc:
            _remove_empty(made)
            raise InputError(f"{shown}: cannot create the folder {d} ({exc.strerror}); "
                             "choose a writable folder") from None
        made.append(d)
    return tuple(made)


def _remove_empty(folders) -> None:
    """rmdir the folders (innermost last in the list, removed first) that are still empty."""
    for d in reversed(folders):
        with contextlib.suppress(OSError):
            d.rmdir()


def _set_modes(root: Path) -> None:
    os.chmod(root, DIR_MODE)
    for folder, dirs, files in os.walk(root):
        for d in dirs:
            os.chmod(os.path.join(folder, d), DIR_MODE)
        for f in files:
            os.chmod(os.path.join(folder, f), FILE_MODE)


def _remove_tree(path: Path) -> None:
    """Remove a folder even where read-only subfolders would stop ``rmtree``."""
    def retry(func, p, _exc):
        with contextlib.suppress(OSError):
            os.chmod(os.path.dirname(p), stat.S_IRWXU)
            func(p)
    if path.exists():
        if sys.version_info >= (3, 12):
            shutil.rmtree(path, onexc=retry)
        else:
            shutil.rmtree(path, onerror=retry)
