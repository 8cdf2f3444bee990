"""Results on disk: one run directory per scenario.

    DIR/summary.json      the contract other tools read (see README, "summary.json")
    DIR/scenario.yaml     the scenario as resolved (defaults filled in)
    DIR/provenance.json   package, Taichi and numpy versions, arch, seeds, timings
    DIR/cases/NNN.npz     per case: maps, profiles, per-band records (see `save_case`)
    DIR/renders/*.png     figures, redrawn by `taichi-shear render DIR`

Every file is written atomically (a temporary file, flushed to disk, then renamed over the
name), so a reader or a killed run never sees half a file. How a run stages, checkpoints,
resumes and moves its files into DIR is runs/rundir.py's job.
"""
from __future__ import annotations

import json
import math
import os
import zipfile
from pathlib import Path

import numpy as np

from .machine import available_memory, size_text

#: The figures a run can draw (renders/), by the names a scenario's `renders:` lists them.
FIGURES = ("cases", "fig2", "fig3", "fig4", "fig5b", "animation", "laws", "linear_law")

__all__ = ["FIGURES", "save_case", "load_case", "write_json", "read_json", "read_summary", "case_arrays",
           "atomic_write", "save_npz", "case_file", "check_npz", "NPZ_DAMAGE"]


def _est_arrays(estimates):
    value = np.array([np.nan if e is None else e.value for e in estimates])
    stderr = np.array([np.nan if (e is None or e.stderr is None) else e.stderr for e in estimates])
    return value, stderr


def case_arrays(result) -> dict:
    """Arrays of one case, as saved in its .npz (NaN marks 'undefined at this height').

    Keys: r_over_R (n_r), h_over_R (n_h), occurrence (n_r, n_h) probability or absent,
    omega (n_r, n_h) or absent, R_h / R_h_stderr / W_h / W_h_stderr (n_h),
    records_kind (B, n) [0 open, 1 closed, 2 bottom], records_end (B, n, 2) node (i, j),
    records_cost (B, n), bands_sample (K, L, 2) node paths of replica 0 padded with -1
    (only if the case kept bands for an animation).
    The linear cell (model/linear.py): x_over_R (n_r, the split at 0) instead of r_over_R,
    X_h / X_h_stderr instead of R_h, and records_span (B, n, 2), each band's leftmost and
    rightmost column.
    """
    lat = result.lattice
    linear = result.case.geometry == "linear"
    centre = "X_h" if linear else "R_h"
    out = {
        "x_over_R" if linear else "r_over_R": lat.column_position,
        "h_over_R": np.arange(lat.n_h) / lat.R_over_d,
        "records_kind": result.records_kind,
        "records_end": result.records_end,
        "records_cost": result.records_cost,
    }
    if result.occurrence is not None:
        out["occurrence"] = result.occurrence_probability()
    if result.omega_halves is not None:
        out["omega"] = result.omega()
        out[centre], out[centre + "_stderr"] = _est_arrays(result.profiles[centre])
        out["W_h"], out["W_h_stderr"] = _est_arrays(result.profiles["W_h"])
    if result.records_span is not None:
        out["records_span"] = result.records_span
    sample = result.extra.get("bands_sample")
    if sample:
        L = max(len(p) for p in sample)
        arr = np.full((len(sample), L, 2), -1, dtype=np.int32)
        for k, p in enumerate(sample):
            arr[k, :len(p)] = p
        out["bands_sample"] = arr
    return out


def _fsync_dir(path: Path):
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def atomic_write(path, write):
    """Write a file atomically: `write(f)` fills a temporary binary file next to `path`, which
    is flushed to disk and renamed over `path` (then the folder entry is synced too)."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        with open(tmp, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except OSError as err:
        tmp.unlink(missing_ok=True)
        # named by the file being written (not its temporary twin): what the user is told
        raise OSError(err.errno, err.strerror or str(err), str(path)) from err
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    _fsync_dir(path.parent)


def save_npz(path, arrays: dict, compress: bool = True):
    """np.savez(_compressed) of `arrays`, atomically."""
    saver = np.savez_compressed if compress else np.savez
    atomic_write(path, lambda f: saver(f, **arrays))


def case_file(arrays: dict, meta: dict) -> dict:
    """What cases/NNN.npz holds: a case's arrays (`case_arrays`) and its metadata (the Case,
    as a JSON string under key 'meta')."""
    return dict(meta=np.array(json.dumps(meta)), **arrays)


def save_case(path: Path, result, meta: dict):
    """Write one case's arrays and its metadata, atomically."""
    save_npz(path, case_file(case_arrays(result), meta))


#: What reading a damaged or truncated .npz raises (every member is read whole, with its CRC).
NPZ_DAMAGE = (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile)


def check_npz(path: Path):
    """Refuse an .npz before anything in it is decompressed, where reading it would not end
    well: a member whose .npy header does not account for exactly the bytes it holds (np.load
    would make the array the header says, of any size), or members that take more memory
    than there is (a small file can hold a thousandfold of zeros: one handed over with a run
    directory must not fill the memory). Only the zip's directory and each header are read.

    Raises:
        ValueError (and what a damaged zip raises, NPZ_DAMAGE): saying which member and why.
    """
    with zipfile.ZipFile(path) as zf:
        members = zf.infolist()
        total = sum(m.file_size for m in members)
        free = available_memory()
        if free is not None and total > free:
            raise ValueError(f"its arrays take {size_text(total)}, more than the "
                             f"{size_text(free)} of memory available")
        for m in members:
            with zf.open(m) as f:
                version = np.lib.format.read_magic(f)
                if version == (1, 0):
                    shape, _, dtype = np.lib.format.read_array_header_1_0(f)
                elif version == (2, 0):
                    shape, _, dtype = np.lib.format.read_array_header_2_0(f)
                else:
                    raise ValueError(f"{m.filename}: .npy format {version[0]}.{version[1]}, "
                                     "not one this package writes")
                data = math.prod(shape) * dtype.itemsize
                if f.tell() + data != m.file_size:
                    raise ValueError(f"{m.filename}: its header says {data} bytes of data, it "
                                     f"holds {m.file_size - f.tell()}")


def load_case(path: Path) -> dict:
    """Arrays of a saved case plus 'meta' (a dict), every member read whole (check_npz
    first).

    Raises:
        NPZ_DAMAGE: any of these exceptions, for a missing, truncated or damaged file.
    """
    check_npz(path)
    with np.load(path, allow_pickle=False) as z:
        out = {k: z[k] for k in z.files}
    out["meta"] = json.loads(str(out["meta"]))
    return out


def _no_nan(obj):
    """Refuse to write NaN/inf into JSON silently (inf lam is the string 'inf' upstream)."""
    if isinstance(obj, float) and not math.isfinite(obj):
        raise ValueError(f"refusing to write a non-finite number ({obj}) to JSON")
    if isinstance(obj, dict):
        for v in obj.values():
            _no_nan(v)
    elif isinstance(obj, (list, tuple)):
        for v in obj:
            _no_nan(v)


def write_json(path: Path, obj):
    """JSON file, atomically; refuses NaN and infinity."""
    _no_nan(obj)
    text = json.dumps(obj, indent=2, allow_nan=False) + "\n"
    atomic_write(path, lambda f: f.write(text.encode()))


def read_json(path):
    return json.loads(Path(path).read_text())


def read_summary(run_dir) -> dict:
    return read_json(Path(run_dir) / "summary.json")
