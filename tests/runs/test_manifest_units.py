"""runs/manifest.py function by function: what a manifest vouches for, how it is read and
written, which files removing a run's results removes, and what is moved aside.

These are the fast focused tests of the module (tools/mutate.py): no run, no Taichi.
"""
import hashlib
import json
import os

import pytest

from taichi_shear.runs.confine import OutsideRunDir
from taichi_shear.runs.manifest import (MANIFEST, ManifestError, add_to_run, digest, install,
                                        legacy_files, missing_names, read_manifest, read_missing,
                                        remove_files, vouched, write_manifest)


def put(path, data=b"x"):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data)
    return path


def record(data: bytes) -> dict:
    return {"size": len(data), "sha256": hashlib.sha256(data).hexdigest()}


# --- digest ---------------------------------------------------------------------------------
def test_digest_is_size_and_sha256_of_every_block(tmp_path):
    data = bytes(range(256)) * (5 << 12)                  # 5 MiB: more than one 1 MiB block
    assert digest(put(tmp_path / "big", data)) == record(data)
    assert digest(put(tmp_path / "empty", b"")) == record(b"")


# --- read_manifest --------------------------------------------------------------------------
def test_no_manifest_is_none(tmp_path):
    assert read_manifest(tmp_path) is None


def test_a_manifest_is_read_as_its_files(tmp_path):
    files = {"summary.json": {"size": 3, "sha256": "ab"},
             "cases/000.npz": {"size": 0, "sha256": "cd", "extra": 1}}
    put(tmp_path / MANIFEST, json.dumps({"files": files, "missing": ["fig2"]}).encode())
    assert read_manifest(tmp_path) == files
    put(tmp_path / MANIFEST, b'{"files": {}}')
    assert read_manifest(tmp_path) == {}


@pytest.mark.parametrize("text", [
    b"not json",
    b"[1, 2]",                                           # not a mapping
    b'{"missing": []}',                                   # no files
    b'{"files": ["summary.json"]}',                       # files not a mapping
    b'{"files": {"summary.json": 3}}',                    # an entry not a digest
    b'{"files": {"summary.json": {"size": 3}}}',          # an entry without its checksum
    b'{"files": {"summary.json": {"sha256": "ab"}}}',     # an entry without its size
    b'\xff\xfe{"files": {}}',                              # not UTF-8
])
def test_an_unreadable_manifest_is_refused_naming_its_file(tmp_path, text):
    path = put(tmp_path / MANIFEST, text)
    with pytest.raises(ManifestError) as err:
        read_manifest(tmp_path)
    assert str(err.value) == f"{path}: not a readable manifest"


def test_a_manifest_entry_outside_the_run_directory_is_refused(tmp_path):
    path = put(tmp_path / MANIFEST, json.dumps(
        {"files": {"../victim.txt": {"size": 1, "sha256": "ab"}}}).encode())
    with pytest.raises(OutsideRunDir) as err:
        read_manifest(tmp_path)
    assert str(err.value).startswith(f"{path}: entry '../victim.txt' lies outside the run "
                                     "directory; ")


# --- write_manifest, read_missing, missing_names -----------------------------------------------
def test_write_manifest_writes_sorted_files_and_missing(tmp_path):
    files = {"summary.json": {"size": 1, "sha256": "b"}, "cases/000.npz": {"size": 2, "sha256": "a"}}
    write_manifest(tmp_path, files, missing=["fig4", "fig2"])
    text = (tmp_path / MANIFEST).read_text()
    assert text == json.dumps({"files": {"cases/000.npz": files["cases/000.npz"],
                                         "summary.json": files["summary.json"]},
                               "missing": ["fig2", "fig4"]}, indent=1) + "\n"
    assert read_manifest(tmp_path) == files and read_missing(tmp_path) == ["fig2", "fig4"]


def test_write_manifest_keeps_the_missing_list_unless_given(tmp_path):
    write_manifest(tmp_path, {}, missing=["fig3"])
    write_manifest(tmp_path, {"a": {"size": 0, "sha256": "e"}})          # None: kept
    assert json.loads((tmp_path / MANIFEST).read_text()) == {
        "files": {"a": {"size": 0, "sha256": "e"}}, "missing": ["fig3"]}
    write_manifest(tmp_path, {}, missing=[])                             # []: none now
    assert json.loads((tmp_path / MANIFEST).read_text()) == {"files": {}}
    assert read_missing(tmp_path) == []


@pytest.mark.parametrize("text, missing", [
    (None, []),                                           # no manifest
    (b"not json", []),
    (b"[1]", []),                                         # not a mapping
    (b"\xff", []),                                        # not UTF-8
    (b'{"files": {}}', []),
    (b'{"files": {}, "missing": "fig2"}', []),            # not a list
    (b'{"files": {}, "missing": ["fig2", 3, null, "fig4"]}', ["fig2", "fig4"]),
])
def test_read_missing_is_the_names_or_nothing(tmp_path, text, missing):
    if text is not None:
        put(tmp_path / MANIFEST, text)
    assert read_missing(tmp_path) == missing


def test_missing_names_keeps_the_strings_of_a_list():
    assert missing_names(["fig2", 1, ["fig3"], "cases"]) == ["fig2", "cases"]
    assert missing_names([]) == []
    assert missing_names("fig2") == [] and missing_names(None) == []
    assert missing_names({"fig2": 1}) == []


# --- vouched --------------------------------------------------------------------------------
def test_vouched_only_for_the_recorded_bytes(tmp_path):
    put(tmp_path / "a.txt", b"hello")
    files = {"a.txt": record(b"hello")}
    assert vouched(tmp_path, "a.txt", files) is True
    assert vouched(tmp_path, "b.txt", files) is False                      # not listed
    assert vouched(tmp_path, "a.txt", {"a.txt": record(b"hellO")}) is False  # same size
    assert vouched(tmp_path, "a.txt", {"a.txt": record(b"hello!")}) is False
    put(tmp_path / "b.txt", b"hello")
    (tmp_path / "b.txt").unlink()
    assert vouched(tmp_path, "b.txt", {"b.txt": record(b"hello")}) is False  # gone
    (tmp_path / "d").mkdir()
    assert vouched(tmp_path, "d", {"d": record(b"")}) is False              # a folder
    os.symlink(tmp_path / "a.txt", tmp_path / "link")
    assert vouched(tmp_path, "link", {"link": record(b"hello")}) is False   # a link


# --- install --------------------------------------------------------------------------------
def test_install_moves_a_file_into_place_making_its_folder(tmp_path):
    run, src = tmp_path / "run", put(tmp_path / "new.png", b"new")
    run.mkdir()
    assert install(src, run, "renders/sub/new.png", {}) is None
    assert (run / "renders/sub/new.png").read_bytes() == b"new" and not src.exists()
    assert sorted(p.name for p in run.rglob("*")) == ["new.png", "renders", "sub"]


def test_install_writes_over_a_vouched_file(tmp_path):
    run = tmp_path / "run"
    put(run / "fig2.png", b"old")
    assert install(put(tmp_path / "n", b"new"), run, "fig2.png",
                   {"fig2.png": record(b"old")}) is None
    assert (run / "fig2.png").read_bytes() == b"new"
    assert sorted(p.name for p in run.iterdir()) == ["fig2.png"]


def test_install_moves_a_users_file_aside_and_says_so(tmp_path):
    run = tmp_path / "run"
    dst = put(run / "fig2.png", b"mine")
    put(run / "fig2.png.user-1", b"taken")
    os.symlink(tmp_path / "nowhere", run / "fig2.png.user-2")              # a dangling link
    put(run / "fig2.png.user-3", b"taken too")
    notice = install(put(tmp_path / "n", b"new"), run, "fig2.png", {"fig2.png": record(b"old")})
    assert notice == (f"{dst}: not written by taichi-shear (or changed since); kept as "
                      "fig2.png.user-4")
    assert (run / "fig2.png").read_bytes() == b"new"
    assert (run / "fig2.png.user-4").read_bytes() == b"mine"
    assert (run / "fig2.png.user-1").read_bytes() == b"taken"
    assert (run / "fig2.png.user-3").read_bytes() == b"taken too"
    assert sorted(p.name for p in run.iterdir()) == [
        "fig2.png", "fig2.png.user-1", "fig2.png.user-2", "fig2.png.user-3", "fig2.png.user-4"]


def test_install_moves_aside_a_folder_or_a_link_in_the_way(tmp_path):
    run = tmp_path / "run"
    put(run / "fig2.png" / "inside", b"user")
    notice = install(put(tmp_path / "n", b"new"), run, "fig2.png", {"fig2.png": record(b"x")})
    assert notice == (f"{run / 'fig2.png'}: not written by taichi-shear (or changed since); "
                      "kept as fig2.png.user-1")
    assert (run / "fig2.png").read_bytes() == b"new"
    assert (run / "fig2.png.user-1" / "inside").read_bytes() == b"user"
    target = put(tmp_path / "target", b"x")
    os.symlink(target, run / "fig3.png")             # a link to bytes the manifest vouches for
    notice = install(put(tmp_path / "m", b"new"), run, "fig3.png", {"fig3.png": record(b"x")})
    assert notice.endswith("kept as fig3.png.user-1")
    assert (run / "fig3.png.user-1").is_symlink() and target.read_bytes() == b"x"
    os.symlink(tmp_path / "nowhere", run / "fig4.png")                      # dangling
    notice = install(put(tmp_path / "k", b"new"), run, "fig4.png", {})
    assert notice.endswith("kept as fig4.png.user-1")
    assert (run / "fig4.png").read_bytes() == b"new" and not (run / "fig4.png").is_symlink()


# --- remove_files ---------------------------------------------------------------------------
def test_remove_files_removes_only_vouched_files_and_empty_folders(tmp_path):
    run = tmp_path / "run"
    files = {}
    for rel, data in [("summary.json", b"s"), ("cases/000.npz", b"c0"), ("cases/001.npz", b"c1"),
                      ("renders/a/b/fig.png", b"f"), ("renders/a/g.png", b"g"),
                      ("renders/kept.png", b"k")]:
        put(run / rel, data)
        files[rel] = record(data)
    files["gone.json"] = record(b"never written")          # listed, not there: skipped
    (run / "cases/001.npz").write_bytes(b"C1")             # changed since: the user's
    put(run / "renders/a/users.txt", b"u")
    removed, left = remove_files(run, files, keep={"renders/kept.png"})
    assert removed == ["cases/000.npz", "renders/a/b/fig.png", "renders/a/g.png", "summary.json"]
    assert left == ["cases/001.npz"]
    assert sorted(str(p.relative_to(run)) for p in run.rglob("*")) == [
        "cases", "cases/001.npz", "renders", "renders/a", "renders/a/users.txt",
        "renders/kept.png"]


def test_remove_files_removes_the_folders_left_empty_but_not_the_run_directory(tmp_path):
    run = tmp_path / "run"
    files = {}
    for rel in ("summary.json", "renders/fig2.png", "renders/sub/fig3.png"):
        put(run / rel, rel.encode())
        files[rel] = record(rel.encode())
    removed, left = remove_files(run, files)
    assert removed == sorted(files) and left == []
    assert run.is_dir() and list(run.iterdir()) == []


def test_remove_files_never_follows_a_link(tmp_path):
    run, target = tmp_path / "run", put(tmp_path / "target", b"t")
    run.mkdir()
    os.symlink(target, run / "summary.json")
    os.symlink(tmp_path / "nowhere", run / "fits.json")
    removed, left = remove_files(run, {"summary.json": record(b"t"), "fits.json": record(b"t")})
    assert removed == [] and left == ["fits.json", "summary.json"]
    assert target.read_bytes() == b"t" and (run / "summary.json").is_symlink()


# --- legacy_files ---------------------------------------------------------------------------
def test_legacy_files_vouch_for_the_tools_names_only_where_a_run_is(tmp_path):
    run = tmp_path / "run"
    put(run / "summary.json", b"{}")
    put(run / "cases/000.npz", b"0")
    assert legacy_files(run, 1) == {}                      # no scenario.yaml: no run there
    (run / "summary.json").unlink()
    put(run / "scenario.yaml", b"name: a\n")
    assert legacy_files(run, 1) == {}                      # no summary.json


def test_legacy_files_are_the_names_the_tool_writes_as_they_are_now(tmp_path):
    run = tmp_path / "run"
    names = {"summary.json": b"{}", "scenario.yaml": b"name: a\n", "fits.json": b"f",
             "provenance.json": b"p",
             "cases/000.npz": b"0", "cases/001.npz": b"1", "cases/1000.npz": b"k",
             "renders/case_000.png": b"c", "renders/fig2.png": b"2", "renders/fig4f_collapse.png": b"4",
             "renders/animation.gif": b"a"}
    others = {"notes.txt": b"n", "cases/002.npz": b"2", "cases/0001.npz": b"p", "cases/01.npz": b"s",
              "cases/000.npz.bak": b"b", "renders/fig9.png": b"9", "renders/case_00.png": b"c",
              "renders/fig2.png.user-1": b"u", "renders/sub/fig2.png": b"d", "cases/005.npz/x": b"x"}
    for rel, data in {**names, **others}.items():
        put(run / rel, data)
    os.symlink(run / "cases/000.npz", run / "cases/003.npz")
    os.symlink(run / "renders/fig2.png", run / "renders/fig3.png")
    (run / "cases" / "004.npz").mkdir()
    # of the case names, 002 is past the 2 cases, 003 a link, 004 a folder; 0001 and 01 are
    # not the tool's spelling of a case index
    expected = {rel: record(data) for rel, data in names.items() if rel != "cases/1000.npz"}
    assert legacy_files(run, 2) == expected
    assert legacy_files(run, 1001) == {**expected, "cases/1000.npz": record(b"k"),
                                       "cases/002.npz": record(b"2")}
    assert legacy_files(run, 0) == {rel: rec for rel, rec in expected.items()
                                    if not rel.startswith("cases/")}


def test_legacy_files_without_the_folders(tmp_path):
    run = tmp_path / "run"
    put(run / "summary.json", b"{}")
    put(run / "scenario.yaml", b"y")
    put(run / "renders", b"a file, not the folder")
    put(run / "cases", b"a file, not the folder")
    assert legacy_files(run, 5) == {"summary.json": record(b"{}"), "scenario.yaml": record(b"y")}


# --- add_to_run -----------------------------------------------------------------------------
SCENARIO = b"name: a\ncases: [{H_over_R: 0.5, lam: 1}, {H_over_R: 0.6, lam: 1}]\n"


def legacy_run(tmp_path):
    run = tmp_path / "run"
    for rel, data in [("summary.json", b"{}"), ("scenario.yaml", SCENARIO),
                      ("cases/000.npz", b"0"), ("cases/001.npz", b"1"), ("cases/002.npz", b"2"),
                      ("renders/fig2.png", b"old")]:
        put(run / rel, data)
    return run


def staged(tmp_path, **files):
    src = tmp_path / "tmp"
    for name, data in files.items():
        put(src / name, data)
    return src


def test_add_to_run_records_each_file_and_vouches_for_a_legacy_runs_names(tmp_path):
    run = legacy_run(tmp_path)
    put(run / "renders/fig3.png", b"any bytes")           # no manifest: a tool's name, vouched
    src = staged(tmp_path, **{"fig2.png": b"new2", "fig3.png": b"new3"})
    notices = add_to_run(run, src, "renders")
    assert notices == []                                  # both legacy names: written over
    assert not src.exists()
    assert read_manifest(run) == {
        "summary.json": record(b"{}"), "scenario.yaml": record(SCENARIO),
        "cases/000.npz": record(b"0"), "cases/001.npz": record(b"1"),     # 2 cases: not 002
        "renders/fig2.png": record(b"new2"), "renders/fig3.png": record(b"new3")}
    assert (run / "renders/fig2.png").read_bytes() == b"new2"


def test_add_to_run_moves_a_changed_file_aside_and_keeps_the_manifest(tmp_path):
    run = legacy_run(tmp_path)
    write_manifest(run, {"renders/fig2.png": record(b"older")}, missing=["fig4"])
    src = staged(tmp_path, **{"fits.json": b"{}"})
    assert add_to_run(run, src) == []                     # top level: no folder
    assert read_manifest(run) == {"renders/fig2.png": record(b"older"), "fits.json": record(b"{}")}
    assert read_missing(run) == ["fig4"]
    src = staged(tmp_path, **{"fig2.png": b"new"})
    assert add_to_run(run, src, "renders") == [
        f"{run / 'renders/fig2.png'}: not written by taichi-shear (or changed since); kept as "
        "fig2.png.user-1"]
    assert (run / "renders/fig2.png.user-1").read_bytes() == b"old"
    assert read_manifest(run)["renders/fig2.png"] == record(b"new")


def test_add_to_run_over_a_damaged_manifest_vouches_for_the_tools_names(tmp_path):
    run = legacy_run(tmp_path)
    put(run / MANIFEST, b"damaged")
    src = staged(tmp_path, **{"fig2.png": b"new"})
    assert add_to_run(run, src, "renders") == []
    assert sorted(read_manifest(run)) == ["cases/000.npz", "cases/001.npz", "renders/fig2.png",
                                          "scenario.yaml", "summary.json"]
