"""Paths read from a run directory, held inside it.

A run directory travels (a colleague's results, an archive from a cluster), so nothing in it is
trusted to name a path: every name the tool reads there (the manifest's entries, the stage's
COMPLETE list, anything listed) must be a relative path that stays inside DIR, with no absolute
path, no `..`, no empty or odd part, and no symlink on the way (a link inside DIR is never
followed, to read, write or remove what it points to). A file that lists such a name is refused
whole, before anything is written or removed:

    DIR/manifest.json: entry '../victim.txt' lies outside the run directory

The names the tool reads or writes by name (DIR/.partial and its files and folders; DIR/cases,
DIR/renders and the top-level results) must not be links, and no file in the folders it lists
may be a link that leads out.
"""
from __future__ import annotations

import os
from pathlib import Path, PurePosixPath

__all__ = ["RunDirError", "OutsideRunDir", "outside_reason", "check_entries", "check_links",
           "MAX_ENTRY"]

#: The longest entry a manifest may list (the tool's own names are under 40 characters).
MAX_ENTRY = 255


class RunDirError(ValueError):
    """A run directory this run must not write (another scenario's results, a run in progress,
    a path that is not a run's own folder, damaged results): one line saying what is there
    and how to proceed; exit status 2."""


class OutsideRunDir(RunDirError):
    """A run directory that names, or links to, a path outside itself: one line naming the
    file and the entry; exit status 2, nothing written or removed."""


def outside_reason(run_dir, rel) -> str | None:
    """Why the entry `rel` of run directory `run_dir` is not a path inside it (None: it is).

    The entry must be a relative POSIX path of plain parts (no '', '.', '..', no control
    character or backslash), at most MAX_ENTRY characters, and its resolved path must lie inside the run
    directory's: a symlink on the way (a part, or the file itself) that leads out is refused.
    """
    if not isinstance(rel, str) or not rel:
        return "is not a relative path"
    if len(rel) > MAX_ENTRY:
        return f"is longer than {MAX_ENTRY} characters"
    if "\\" in rel or any(ord(ch) < 0x20 or ord(ch) == 0x7F for ch in rel):
        return "holds a control character or a backslash"
    pure = PurePosixPath(rel)
    if pure.is_absolute() or rel.startswith("/"):
        return "lies outside the run directory"
    parts = rel.split("/")
    if any(p in ("", ".", "..") for p in parts):
        return "lies outside the run directory"
    root = Path(run_dir)
    try:
        real_root = root.resolve()
        real = (root / rel).resolve()
    except (OSError, RuntimeError):
        return "cannot be resolved"
    if real != real_root and real_root not in real.parents:
        return "lies outside the run directory"
    return None


def check_entries(listing: Path, run_dir, rels):
    """Refuse the file `listing` when one of its entries `rels` is not a path inside run_dir.

    Raises:
        OutsideRunDir: "LISTING: entry 'REL' lies outside the run directory" (the first such).
    """
    for rel in rels:
        why = outside_reason(run_dir, rel)
        if why is not None:
            raise OutsideRunDir(f"{listing}: entry {rel!r} {why}; taichi-shear does not trust "
                                "this run directory (nothing was written or removed): remove "
                                "the entry, or choose another directory")


def check_links(run_dir, names, listed=()):
    """Refuse a run directory where one of the names the tool reads or writes is a symlink:
    `names` (the folders it writes into, the files it reads by name) may not be links at all,
    and the files of the folders `listed` may not be links that lead out of run_dir.

    Raises:
        OutsideRunDir: "DIR/NAME: is a symlink (to TARGET) ..." for the first such name.
    """
    root = Path(run_dir)
    for name in names:
        path = root / name
        if path.is_symlink():
            raise _link(path)
    for folder in listed:
        path = root / folder
        if not path.is_dir():
            continue
        for child in sorted(path.iterdir()):
            if child.is_symlink() and outside_reason(root, child.relative_to(root).as_posix()):
                raise _link(child)


def _link(path: Path) -> OutsideRunDir:
    try:
        target = os.readlink(path)
    except OSError:
        target = "?"
    return OutsideRunDir(f"{path}: is a symlink (to {target}); taichi-shear never reads or "
                         "writes through a link in a run directory (nothing was written or "
                         "removed)")
