"""The refusals of the commands not met elsewhere: each is one line on stderr with the exit
status it promises (2 refused before any work, 1 a failure at run time), and nothing is left
half written. No Taichi: every refusal comes before a kernel would run."""
import errno
import json
import sys

import pytest

from taichi_shear.cli import main
from helpers import one_line, refused, tiny, write

NO_TRANSITIONS = """\
name: plain
lattice: {R_over_d: 20, stencil: 16}
sampling: {replicas: 2, bands: 20, burn_in: 5, seed: 1}
cases:
  - {H_over_R: 0.5, lam: inf}
renders: []
"""

NARROW = """\
name: narrowfit
model: narrow
cases:
  - {H_over_R: 0.3, lam: inf}
  - {H_over_R: 0.5, lam: 1}
renders: []
"""


def test_threads_per_worker_without_a_cluster_is_refused(tmp_path, capsys):
    out = tmp_path / "out"
    err = refused(["run", str(tiny(tmp_path)), "--out", str(out), "--threads-per-worker", "2"],
                  capsys)
    assert err == "run: --threads-per-worker needs --workers or --scheduler"
    assert not out.exists()


def test_a_cluster_run_without_dask_is_one_line_and_starts_nothing(tmp_path, capsys,
                                                                   monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)     # `import distributed` fails
    out = tmp_path / "out"
    assert main(["run", str(tiny(tmp_path)), "--out", str(out), "--workers", "1",
                 "--quiet"]) == 1
    assert one_line(capsys.readouterr().err) == (
        "taichi-shear: the cluster runner needs Dask's distributed scheduler: pip install "
        "'taichi_shear[cluster]' (or dask[distributed])")
    assert not out.exists()


def test_threshold_of_a_scenario_without_transitions_is_refused(tmp_path, capsys):
    path = write(tmp_path, NO_TRANSITIONS)
    out = tmp_path / "thr"
    err = refused(["threshold", str(path), "--out", str(out)], capsys)
    assert err == (f"threshold: {path}: has no 'transitions' section; give --lam or --set "
                   "transitions.lam=[...]")
    assert not out.exists()


def test_threshold_settings_the_finder_refuses_are_one_line(tmp_path, capsys):
    # 0.5 passes the schema's range for floor, the finder needs it below 1/2
    out = tmp_path / "thr"
    err = refused(["threshold", "--lam", "1", "--set", "transitions.floor=0.5",
                   "--out", str(out)], capsys)
    assert err == "threshold: transitions.floor must be in (0, 0.5) (got 0.5)"
    assert not out.exists()


def test_threshold_into_a_file_is_refused(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("mine")
    err = refused(["threshold", "--lam", "1", "--out", str(blocker)], capsys)
    assert err == f"threshold: --out {blocker}: exists and is not a folder"
    assert blocker.read_text() == "mine"


@pytest.mark.parametrize("text", [b"not json", b"\xff\xfe", b"[1, 2]"])
def test_threshold_never_replaces_an_unreadable_transitions_json(tmp_path, capsys, text):
    out = tmp_path / "thr"
    out.mkdir()
    (out / "transitions.json").write_bytes(text)
    err = refused(["threshold", "--lam", "1", "--out", str(out)], capsys)
    assert err == (f"threshold: {out / 'transitions.json'} holds the transitions of other "
                   "settings; choose another --out, or --overwrite to replace it")
    assert (out / "transitions.json").read_bytes() == text
    assert sorted(p.name for p in out.iterdir()) == ["transitions.json"]


def test_fit_of_an_unreadable_summary_is_refused_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", str(write(tmp_path, NARROW)), "--out", str(out), "--quiet"]) == 0
    (out / "summary.json").write_text("{not json")
    before = sorted(p.name for p in out.iterdir())
    capsys.readouterr()
    err = refused(["fit", str(out)], capsys)
    assert err.startswith(f"fit: {out / 'summary.json'} is not valid JSON: ")
    assert sorted(p.name for p in out.iterdir()) == before        # no fits.json, no .tmp-


def test_fit_that_fits_no_law_writes_fits_json_and_exits_3(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", str(write(tmp_path, NARROW)), "--out", str(out), "--quiet"]) == 0
    capsys.readouterr()
    assert main(["fit", str(out)]) == 3
    printed = capsys.readouterr()
    fits = json.loads((out / "fits.json").read_text())
    failed = [law for law in ("position", "width", "axial") if "error" in fits[law]]
    assert failed
    for law in failed:
        assert f"{law}: not fitted: {fits[law]['error']}" in printed.out.splitlines()
    assert one_line(printed.err) == (
        f"taichi-shear: {out / 'fits.json'} is written, but {len(failed)} of 3 laws could not "
        f"be fitted ({', '.join(failed)}: see above)")
    assert "fits.json" in json.loads((out / "manifest.json").read_text())["files"]


def test_a_file_that_cannot_be_written_is_named_in_one_line(tmp_path, capsys):
    target = tmp_path / "missing" / "moon.png"
    assert main(["predict", "--H-over-R", "0.4", "--lam", "1", "--plot", str(target)]) == 1
    line = one_line(capsys.readouterr().err)      # the file named is the PNG's temporary
    assert line.startswith(f"taichi-shear: {target}") and line.endswith(
        ": No such file or directory")
    assert not (tmp_path / "missing").exists()


def test_an_os_error_without_a_file_is_its_reason_in_one_line(capsys, monkeypatch):
    import taichi_shear.cli.commands as commands

    def fails(args):
        raise OSError(errno.EIO, "Input/output error")

    monkeypatch.setattr(commands, "cmd_narrow", fails)
    assert main(["narrow", "--H-over-R", "0.4", "--lam", "1"]) == 1
    assert one_line(capsys.readouterr().err) == "taichi-shear: Input/output error"


def test_simulate_at_a_grain_size_the_model_refuses_is_one_line(capsys):
    err = refused(["predict", "--H-over-R", "0.4", "--lam", "1", "--R-over-d", "3",
                   "--simulate"], capsys)
    assert err == ("taichi-shear predict: --simulate: R_over_d must be an integer in "
                   "[4, 2000] (got 3)")
