"""A case file or checkpoint handed over with a run directory is checked before anything in it
is decompressed (results.check_npz): a member whose .npy header promises more than it holds
(np.load would make the array the header says: MemoryError, a traceback), or members that
decompress to more memory than there is (a small file of zeros), are refused as damaged, named
in one line, and no array is made."""
import json
import zipfile
from pathlib import Path

import numpy as np
import pytest
from numpy.lib import format as npy

import taichi_shear.results as results
from taichi_shear.renders.common import load_cases
from taichi_shear.results import NPZ_DAMAGE, check_npz, load_case

META = {"H_over_R": 0.5, "lam": 1.0, "R_over_d": 20}


def _npz(path: Path, members: dict) -> Path:
    """An .npz of these members: name -> an array, or (header dict, bytes of data)."""
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        for name, value in members.items():
            with zf.open(f"{name}.npy", "w", force_zip64=True) as f:
                if isinstance(value, np.ndarray):
                    npy.write_array(f, value)
                    continue
                header, chunks = value
                npy.write_array_header_1_0(f, header)
                for chunk in chunks:
                    f.write(chunk)
    return path


def _meta():
    return np.array(json.dumps(META))


def test_a_case_file_the_package_writes_passes_and_reads_the_same(tmp_path):
    arrays = {"occurrence": np.arange(12.0).reshape(3, 4), "bands": np.arange(5, dtype=np.int32)}
    path = tmp_path / "000.npz"
    results.save_npz(path, results.case_file(arrays, META))
    check_npz(path)
    got = load_case(path)
    assert got["meta"] == META
    assert all(np.array_equal(got[k], v) and got[k].dtype == v.dtype for k, v in arrays.items())


def test_a_header_that_promises_more_than_the_member_holds_is_refused(tmp_path):
    path = _npz(tmp_path / "000.npz", {
        "meta": _meta(),
        "occurrence": ({"descr": "<f8", "fortran_order": False, "shape": (10 ** 11,)},
                       [b"\0" * 80])})
    with pytest.raises(ValueError) as err:
        load_case(path)
    assert str(err.value) == ("occurrence.npy: its header says 800000000000 bytes of data, it "
                              "holds 80")


def test_members_that_decompress_past_the_memory_available_are_refused_unread(tmp_path,
                                                                              monkeypatch):
    """64 MiB of zeros in a file of some 64 KiB, on a machine with 8 MiB to spare: refused
    from the zip's directory alone (np.load is never called)."""
    n = 8 * 2 ** 20                                   # float64: 64 MiB
    path = _npz(tmp_path / "000.npz", {
        "meta": _meta(),
        "occurrence": ({"descr": "<f8", "fortran_order": False, "shape": (n,)},
                       [bytes(2 ** 20)] * 64)})
    assert path.stat().st_size < 2 ** 20
    monkeypatch.setattr(results, "available_memory", lambda: 8 * 2 ** 20)
    loads = []
    monkeypatch.setattr(results.np, "load", lambda *a, **k: loads.append(a))
    with pytest.raises(ValueError) as err:
        load_case(path)
    assert str(err.value).startswith("its arrays take 64 MiB, more than the 8 MiB of memory "
                                     "available")
    assert loads == []
    monkeypatch.setattr(results, "available_memory", lambda: None)     # unknown: not refused
    check_npz(path)


@pytest.mark.parametrize("member", [
    ({"descr": "<f8", "fortran_order": False, "shape": (3,)}, [b"\0" * 16]),    # short
    ({"descr": "<f8", "fortran_order": False, "shape": (2,)}, [b"\0" * 24]),    # long
])
def test_a_member_of_another_length_than_its_header_is_damage(tmp_path, member):
    path = _npz(tmp_path / "000.npz", {"meta": _meta(), "R_h": member})
    with pytest.raises(NPZ_DAMAGE):
        load_case(path)


def test_render_names_such_a_case_and_reads_the_others(tmp_path):
    """What `render` reads a run's cases with: the refused file is named as unreadable, the
    good one is read."""
    (tmp_path / "cases").mkdir()
    results.save_npz(tmp_path / "cases" / "000.npz",
                     results.case_file({"occurrence": np.ones((3, 4))}, META))
    _npz(tmp_path / "cases" / "001.npz", {
        "meta": _meta(),
        "occurrence": ({"descr": "<f8", "fortran_order": False, "shape": (10 ** 12,)}, [])})
    unreadable = {}
    cases = load_cases(tmp_path, unreadable)
    assert [stem for stem, _ in cases] == ["000"]
    assert unreadable == {str(tmp_path / "cases" / "001.npz"): "cannot be read (ValueError)"}


def test_a_checkpoint_that_would_not_fit_starts_the_case_over(tmp_path, capsys):
    """The running case's checkpoint, checked the same way: refused, the case starts over
    (the same numbers, later), and the notice says so in one line."""
    from taichi_shear.model.case import Case
    from taichi_shear.runs.checkpoint import CaseCheckpoint

    case = Case(H_over_R=0.5, lam=1.0, R_over_d=20, replicas=2, bands=10, burn_in=2)
    cp = CaseCheckpoint(tmp_path, 0, case, keep_bands=0)
    _npz(cp.path, {"key": np.array(cp.key),
                   "occurrence": ({"descr": "<f8", "fortran_order": False,
                                   "shape": (10 ** 12,)}, [])})
    assert cp.load() is None
    assert capsys.readouterr().err.strip() == (
        f"taichi-shear: {cp.path}: unreadable checkpoint (ValueError); case 0 starts over")
