"""What the tool wrote into a run directory, and the only files it will ever remove there.

    DIR/manifest.json    {"files": {"cases/000.npz": {"size": 123, "sha256": "..."}, ...}}

Every file a run, `taichi-shear render` or `taichi-shear fit` puts into DIR is recorded here
with its size and checksum. A file is the tool's ("vouched for") only while it is listed and
its bytes still match: a listed file that changed since (edited, damaged) is treated as the
user's. The rules that follow from this, and nothing else, decide what happens to a file:

- removing a run's results (a new run replacing them) removes the vouched files one by one,
  never a folder with what is in it; a folder is removed only once it is empty;
- a new file whose name is taken by a file the tool cannot vouch for moves that file aside
  (`NAME.user-1`, ...) instead of writing over it, and says so;
- a run directory written before manifests existed vouches for the names the tool writes
  (`legacy_files`), so upgrading does not turn the old results into the user's.
"""
from __future__ import annotations

import hashlib
import json
import os
import re
from pathlib import Path

from .confine import check_entries
from .identity import case_count, read_yaml
from ..results import atomic_write

__all__ = ["MANIFEST", "digest", "read_manifest", "write_manifest", "read_missing", "missing_names", "vouched", "install",
           "remove_files", "legacy_files", "add_to_run", "ManifestError"]

MANIFEST = "manifest.json"
#: Files the renderer writes (`renders/`): what a run directory without a manifest vouches for.
_RENDER_NAMES = re.compile(r"(case_\d{3,}|fig2|fig3|fig4|fig5b|fig4c_collapse|fig4d_width|"
                           r"fig4e_axial|fig4f_collapse)\.png|animation\.gif")
_CASE_NAME = re.compile(r"\d{3,}\.npz")
_TOP_NAMES = ("summary.json", "scenario.yaml", "provenance.json", "fits.json")


class ManifestError(ValueError):
    """A manifest that cannot be read (its file named in the message)."""


def digest(path) -> dict:
    """{"size", "sha256"} of a file (read in 1 MiB blocks)."""
    h = hashlib.sha256()
    size = 0
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
            size += len(block)
    return {"size": size, "sha256": h.hexdigest()}


def read_manifest(run_dir) -> dict | None:
    """{relative path: digest} of DIR/manifest.json; None when there is none.

    Raises:
        ManifestError: the manifest exists but is not a readable manifest.
        OutsideRunDir: an entry is not a path inside DIR (confine.py): the manifest is not
            trusted at all, not even as damaged.
    """
    path = Path(run_dir) / MANIFEST
    if not path.exists():
        return None
    try:
        files = json.loads(path.read_text())["files"]
        if not isinstance(files, dict) or not all(
                isinstance(v, dict) and {"size", "sha256"} <= set(v) for v in files.values()):
            raise ValueError("malformed")
    except (OSError, ValueError, KeyError, TypeError, UnicodeDecodeError):
        raise ManifestError(f"{path}: not a readable manifest") from None
    check_entries(path, run_dir, files)
    return files


def write_manifest(run_dir, files: dict, missing=None):
    """Write DIR/manifest.json: `files` ({relative path: digest}) and `missing`, the figures
    the run asked for that failed to draw (None keeps the list the manifest has now), which
    a rerun draws before it calls the results complete."""
    if missing is None:
        missing = read_missing(run_dir)
    doc = {"files": dict(sorted(files.items()))}
    if missing:
        doc["missing"] = sorted(missing)
    text = json.dumps(doc, indent=1) + "\n"
    atomic_write(Path(run_dir) / MANIFEST, lambda f: f.write(text.encode()))


def read_missing(run_dir) -> list:
    """The figures DIR/manifest.json records as asked for and not drawn ([] if none, or no
    readable manifest)."""
    try:
        missing = json.loads((Path(run_dir) / MANIFEST).read_text()).get("missing", [])
    except (OSError, ValueError, AttributeError, UnicodeDecodeError):
        return []
    return missing_names(missing)


def missing_names(value) -> list:
    """The figure names of a `missing` list read from disk ([] for anything that is not one)."""
    return [m for m in value if isinstance(m, str)] if isinstance(value, list) else []


def vouched(run_dir, rel: str, files: dict) -> bool:
    """Whether DIR/rel is the file the manifest `files` recorded (same size and checksum)."""
    rec = files.get(rel)
    path = Path(run_dir) / rel
    if rec is None or not path.is_file() or path.is_symlink():
        return False
    if path.stat().st_size != rec["size"]:
        return False
    return digest(path)["sha256"] == rec["sha256"]


def _aside(path: Path) -> Path:
    n = 1
    while True:
        other = path.with_name(f"{path.name}.user-{n}")
        if not other.exists() and not other.is_symlink():
            return other
        n += 1


def install(src, run_dir, rel: str, old_files: dict, record: dict | None = None) -> str | None:
    """Move the file `src` to DIR/rel. A file already there that `old_files` does not vouch for
    is moved aside first, never written over.

    Returns:
        a one-line notice when something was moved aside, else None.
    """
    dst = Path(run_dir) / rel
    notice = None
    if dst.exists() or dst.is_symlink():
        if dst.is_dir() and not dst.is_symlink() or not vouched(run_dir, rel, old_files):
            other = _aside(dst)
            os.replace(dst, other)
            notice = (f"{dst}: not written by taichi-shear (or changed since); kept as "
                      f"{other.name}")
    dst.parent.mkdir(parents=True, exist_ok=True)
    os.replace(src, dst)
    return notice


def remove_files(run_dir, files: dict, keep=()) -> tuple[list, list]:
    """Remove each vouched file of `files` (but those in `keep`), then the folders left empty.

    Returns:
        (removed, left): relative paths removed, and those left because they changed since
        the tool wrote them (they are the user's now).
    """
    run_dir = Path(run_dir)
    removed, left = [], []
    for rel in sorted(files):
        if rel in keep:
            continue
        path = run_dir / rel
        if not path.exists() and not path.is_symlink():
            continue
        if vouched(run_dir, rel, files):
            path.unlink()
            removed.append(rel)
        else:
            left.append(rel)
    for rel in sorted({str(Path(r).parent) for r in removed}, key=len, reverse=True):
        if rel not in (".", ""):
            try:
                (run_dir / rel).rmdir()         # only if empty: a user's file keeps it
            except OSError:
                pass
    return removed, left


def legacy_files(run_dir, n_cases: int) -> dict:
    """The manifest a run directory written before manifests would have: the names the tool
    writes (its top-level files, cases/NNN.npz of its cases, the renderer's figure names),
    recorded as they are now."""
    run_dir = Path(run_dir)
    if not ((run_dir / "summary.json").is_file() and (run_dir / "scenario.yaml").is_file()):
        return {}                       # no run there: nothing in it is the tool's
    rels = [n for n in _TOP_NAMES if (run_dir / n).is_file()]
    # the files that are there, not every index a (possibly huge) case count names
    if (run_dir / "cases").is_dir():
        rels += [f"cases/{p.name}" for p in sorted((run_dir / "cases").iterdir())
                 if p.is_file() and not p.is_symlink() and _CASE_NAME.fullmatch(p.name)
                 and int(p.name[:-4]) < n_cases and p.name == f"{int(p.name[:-4]):03d}.npz"]
    if (run_dir / "renders").is_dir():
        rels += [f"renders/{p.name}" for p in sorted((run_dir / "renders").iterdir())
                 if p.is_file() and not p.is_symlink() and _RENDER_NAMES.fullmatch(p.name)]
    return {rel: digest(run_dir / rel) for rel in rels}


def add_to_run(run_dir, src_dir, rel_dir: str = "") -> list:
    """Move every file of the temporary folder `src_dir` into DIR/rel_dir and record each in
    DIR's manifest (a run directory without one gets it now, vouching for the tool's names).
    What `taichi-shear render` and `fit` write goes this way.

    Returns:
        one-line notices (files of the user's moved aside).
    """
    run_dir, src_dir = Path(run_dir), Path(src_dir)
    try:
        files = read_manifest(run_dir)
    except ManifestError:
        files = None
    if files is None:
        files = legacy_files(run_dir, case_count(read_yaml(run_dir / "scenario.yaml")))
    notices = []
    for src in sorted(src_dir.iterdir()):
        rel = f"{rel_dir}/{src.name}" if rel_dir else src.name
        record = digest(src)
        moved = install(src, run_dir, rel, files)
        if moved:
            notices.append(moved)
        files[rel] = record
    write_manifest(run_dir, files)
    src_dir.rmdir()
    return notices
