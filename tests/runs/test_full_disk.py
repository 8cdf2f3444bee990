"""A full disk (or any failed write) ends a run in one line naming the file being written,
what is kept and what to do; the rerun after space is freed gives results identical to a run
that never failed. A figure that failed to draw is drawn by the rerun before it calls the
results complete.

The writer is made to fail at its n-th write, for every n of a run: `open` inside
results.atomic_write (every file of a run directory goes through it) raises ENOSPC.
"""
import errno
import re

import pytest

import taichi_shear.results as results
from taichi_shear.renders import jobs
from taichi_shear.cli import main
from taichi_shear.runs.manifest import read_missing
from helpers import assert_same_results, one_line, write

pytestmark = pytest.mark.usefixtures("taichi_cpu")

SCEN = """\
name: disk
lattice: {{R_over_d: 16, stencil: 16}}
sampling: {{replicas: 2, bands: 40, burn_in: 5, seed: 9}}
cases:
  - {{H_over_R: 0.4, lam: inf}}
  - {{H_over_R: 0.6, lam: 1}}
  - {{H_over_R: 0.9, lam: 1}}
renders: {renders}
"""


def run(path, out, *more):
    return main(["run", str(path), "--out", str(out), "--quiet", *more])


class FailingDisk:
    """`open` for results.atomic_write that fails with ENOSPC at write number `at` (1-based;
    None: never), counting every write into the run directory `root` (the rate record in the
    user's cache is not the run's, and its failure never fails a run)."""

    def __init__(self, root, at=None):
        self.root, self.at, self.writes, self.failed = str(root), at, [], None

    def __call__(self, path, mode="r", *args, **kw):
        if "w" in mode and str(path).startswith(self.root):
            self.writes.append(str(path))
            if len(self.writes) == self.at:
                self.failed = str(path)
                raise OSError(errno.ENOSPC, "No space left on device", str(path))
        return open(path, mode, *args, **kw)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("disk_reference")
    path = write(tmp, SCEN.format(renders="[]"))
    assert run(path, tmp / "out") == 0
    return path, tmp / "out"


@pytest.fixture(scope="module")
def writes(tmp_path_factory, reference):
    """How many writes a whole run makes (each one is made to fail below)."""
    tmp = tmp_path_factory.mktemp("disk_count")
    disk = FailingDisk(tmp / "out")
    mp = pytest.MonkeyPatch()
    mp.setattr(results, "open", disk, raising=False)
    try:
        assert run(reference[0], tmp / "out") == 0
    finally:
        mp.undo()
    return len(disk.writes)


def test_every_write_of_a_run_is_made(writes):
    assert writes >= 10        # 3 cases x (arrays, entry), summary, provenance, COMPLETE, manifest


@pytest.mark.parametrize("at", range(1, 16))
def test_a_full_disk_at_any_write_names_it_and_the_rerun_is_identical(
        tmp_path, capsys, monkeypatch, reference, writes, at):
    if at > writes:
        pytest.skip(f"a run makes {writes} writes")
    path, ref = reference
    out = tmp_path / "out"
    disk = FailingDisk(out, at)
    monkeypatch.setattr(results, "open", disk, raising=False)
    capsys.readouterr()
    code = run(path, out)
    err = capsys.readouterr().err
    assert code == 1, err
    line = one_line(err)
    target = re.sub(r"/\.([^/]+)\.tmp-\d+$", r"/\1", disk.failed)   # the file, not its twin
    assert line.startswith(f"taichi-shear: no space left writing {target};"), line
    assert line.endswith("free space and run the same command again"), line
    kept = re.search(r"(\d+) of 3 cases are kept|all 3 cases and the results are kept", line)
    assert kept, line
    if kept.group(1) is not None:
        assert int(kept.group(1)) == len(list((out / ".partial" / "entries").glob("*.json")))
    monkeypatch.undo()
    assert run(path, out) == 0
    assert_same_results(ref, out)
    assert not (out / ".partial").exists()


def test_a_figure_that_failed_is_drawn_by_the_rerun(tmp_path, capsys, monkeypatch):
    """The disk fills while the figures are drawn: the numbers are written (exit 3), the
    manifest records the figure as missing, and the rerun draws it before it says complete."""
    import matplotlib.figure

    path = write(tmp_path, SCEN.format(renders="[cases]"))
    out = tmp_path / "out"
    real = matplotlib.figure.Figure.savefig
    calls = []

    def savefig(self, fname, *args, **kw):
        calls.append(fname)
        if len(calls) == 2:
            raise OSError(errno.ENOSPC, "No space left on device", str(fname))
        return real(self, fname, *args, **kw)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", savefig)
    # drawn in this process, where the stand-in savefig is (drawing workers start afresh)
    monkeypatch.setattr(jobs, "default_workers", lambda: 1)
    assert run(path, out) == 3
    assert "cases" in capsys.readouterr().err
    assert read_missing(out) == ["cases"]
    monkeypatch.undo()
    assert run(path, out) == 0
    said = capsys.readouterr().out
    assert "drew the figures again" in said and "cases" in said
    assert sorted(p.name for p in (out / "renders").glob("case_*.png")) == [
        "case_000.png", "case_001.png", "case_002.png"]
    assert read_missing(out) == []
    assert run(path, out) == 0
    assert "nothing to run" in capsys.readouterr().out
