"""Which folders a run may write, and what the tool may remove or add there.

A run's folder is its own: never the working directory or a parent of it, the renders/ root,
a folder inside another run, or one holding another run (`check_out_dir`). Inside a stage the
tool removes only the names it writes there (`remove_stage`); in a finished run's folder,
files are added through its manifest (`write_into_run`, manifest.py), so a file of the user's
is moved aside, never written over.
"""
from __future__ import annotations

import os
import re
from pathlib import Path

from ..texts import notice
from .confine import OutsideRunDir, RunDirError, check_entries, check_links
from .manifest import MANIFEST

__all__ = ["RunDirError", "OutsideRunDir", "check_confined", "STAGE", "STAGE_FILES", "is_run_dir", "check_out_dir", "remove_stage",
           "write_into_run"]

STAGE = ".partial"
#: Everything the tool ever writes inside a stage, by relative path: all it may remove there.
STAGE_FILES = re.compile(
    r"(fingerprint|scenario\.yaml|COMPLETE|summary\.json|provenance\.json|fits\.json"
    r"|checkpoint\.(npz|json)|entries/\d{3,}\.json|cases/\d{3,}\.npz"
    r"|transitions/[0-9a-f]{24}\.json|renders/[^/]+\.(png|gif))"
    r"|(.+/)?\.[^/]+\.tmp-\d+")



def is_run_dir(path: Path) -> bool:
    """Whether a folder holds a run (complete, or staged)."""
    path = Path(path)
    return ((path / MANIFEST).is_file() or (path / STAGE / "fingerprint").is_file()
            or ((path / "summary.json").is_file() and (path / "scenario.yaml").is_file()))


def check_out_dir(out: Path):
    """Refuse a run directory that is not a run's own folder: the working directory or a
    parent of it, the renders/ root that holds every run's folder, a folder inside another
    run's directory, or one holding another run's directory.

    Raises:
        RunDirError: one line naming the path and why.
    """
    out = Path(out)
    real = out.resolve()
    cwd = Path.cwd().resolve()
    if real == cwd or real in cwd.parents:
        raise RunDirError(f"{out}: is the working directory or a parent of it, not a run's own "
                          "folder; give the scenario another name or choose another --out")
    if real == (cwd / "renders").resolve():
        raise RunDirError(f"{out}: is the renders/ root, which holds every run's folder; give "
                          "the scenario another name or choose another --out")
    for parent in real.parents:
        if is_run_dir(parent):
            raise RunDirError(f"{out}: lies inside the run directory {parent}; choose another "
                              "--out")
    if real.is_dir():
        for child in sorted(real.iterdir()):
            if child.is_dir() and not child.name.startswith(".") and is_run_dir(child):
                raise RunDirError(f"{out}: holds the run directory {child.name}/ of another "
                                  "run; choose another --out")


#: What the tool reads or writes in a run directory by name: none of these may be a link.
_NAMED = ("manifest.json", "summary.json", "scenario.yaml", "provenance.json", "fits.json",
          "cases", "renders", STAGE, STAGE + ".new", ".rows", "transitions.json") + tuple(
    f"{STAGE}/{n}" for n in ("fingerprint", "scenario.yaml", "COMPLETE", "summary.json",
                             "provenance.json", "fits.json", "checkpoint.npz", "checkpoint.json",
                             "cases", "entries", "renders", "transitions"))
#: Folders whose files the tool reads: none of those may be a link that leads out.
_LISTED = ("cases", "renders", ".rows", f"{STAGE}/cases", f"{STAGE}/entries", f"{STAGE}/renders",
           f"{STAGE}/transitions")


def check_confined(run_dir):
    """Refuse a run directory that names, or links to, a path outside itself (confine.py),
    before anything in it is read, written or removed: its manifest's entries and its stage's
    COMPLETE list must be paths inside it, and nothing it reads or writes by name is a link.
    A folder that does not exist yet passes.

    Raises:
        OutsideRunDir: one line naming the file and the entry (or the link).
    """
    from .manifest import ManifestError, read_manifest
    from ..results import read_json

    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        return
    check_links(run_dir, _NAMED, _LISTED)
    try:
        read_manifest(run_dir)              # raises OutsideRunDir for an entry outside
    except ManifestError:
        pass                                # a damaged manifest: the run decides (rundir.py)
    complete = run_dir / STAGE / "COMPLETE"
    if complete.is_file():
        try:
            files = read_json(complete)["files"]
        except (OSError, ValueError, KeyError, TypeError, UnicodeDecodeError):
            return                          # a damaged COMPLETE is finished again (rundir.py)
        if isinstance(files, dict):
            check_entries(complete, run_dir, files)


def remove_stage(stage: Path):
    """Remove a stage: the files the tool writes there, then the folders left empty. What the
    tool did not write stays (the stage is then moved aside, so a new one can be made). A
    stage that is a link is refused: its files are not the run directory's."""
    if stage.is_symlink():
        raise OutsideRunDir(f"{stage}: is a symlink; taichi-shear never removes what a link in "
                            "a run directory points to")
    if not stage.exists():
        return
    others = []
    for p in sorted(stage.rglob("*"), key=lambda q: len(q.parts), reverse=True):
        rel = p.relative_to(stage).as_posix()
        if p.is_dir() and not p.is_symlink():
            try:
                p.rmdir()
            except OSError:
                pass
        elif STAGE_FILES.fullmatch(rel):
            p.unlink()
        else:
            others.append(rel)
    try:
        stage.rmdir()
    except OSError:
        n = 1
        while stage.with_name(f"{stage.name}.user-{n}").exists():
            n += 1
        aside = stage.with_name(f"{stage.name}.user-{n}")
        os.replace(stage, aside)
        notice(f"{stage}: held {len(others)} file(s) taichi-shear did not write "
               f"({', '.join(others[:3])}); kept in {aside.name}")


def write_into_run(run_dir, write):
    """Call write(tmp) on a temporary folder inside a finished run's directory, then move what
    it wrote (files, and files under tmp/renders) into the run directory through its manifest:
    a file the tool did not write is moved aside, never written over. What `render`, `fit`
    and a rerun that redraws go through. Returns write's result."""
    import shutil
    import tempfile

    from .manifest import add_to_run

    run_dir = Path(run_dir)
    tmp = Path(tempfile.mkdtemp(prefix=".tmp-", dir=run_dir))
    try:
        result = write(tmp)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)     # our own temporary folder, nothing else
        raise
    if (tmp / "renders").is_dir():
        for moved in add_to_run(run_dir, tmp / "renders", "renders"):
            notice(moved)
    for moved in add_to_run(run_dir, tmp):
        notice(moved)
    return result
