"""Nothing outside a run directory is ever touched: a manifest, a stage's COMPLETE list or a link
that names a path outside DIR is refused in one line, with nothing in DIR or outside it written
or removed, by `run` (new, --overwrite, resume), `render`, `fit` and `threshold`.

Then a property test of hostile run directories: manifests with random relative, absolute,
`..`, very long, unicode and symlinked entries; whatever they hold, no file outside DIR changes
and the run ends in results identical to an undamaged run or in a one-line refusal.
"""
import hashlib
import json
import os
import shutil
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from taichi_shear.cli import main
from taichi_shear.runs.confine import outside_reason
from helpers import assert_same_results, one_line, write

LATTICE = """\
name: confined
lattice: {{R_over_d: 16, stencil: 16}}
sampling: {{replicas: 2, bands: 30, burn_in: 5, seed: {seed}}}
cases:
  - {{H_over_R: 0.4, lam: inf}}
  - {{H_over_R: 0.6, lam: 1}}
renders: []
"""

# The continuum model: the same run directory (summary, scenario, provenance, manifest) in
# milliseconds and without Taichi, so the property test can try many directories.
NARROW = """\
name: narrowrun
model: narrow
cases:
  - {{H_over_R: {H}, lam: inf}}
  - {{H_over_R: 0.5, lam: 1}}
renders: []
"""


def run(path, out, *more):
    return main(["run", str(path), "--out", str(out), "--quiet", *more])


def tree(d: Path) -> dict:
    """Every entry under d (hidden ones included) -> its bytes, or its link target."""
    out = {}
    for p in sorted(d.rglob("*")):
        rel = str(p.relative_to(d))
        if p.is_symlink():
            out[rel] = ("link", os.readlink(p))
        elif p.is_file():
            out[rel] = p.read_bytes()
    return out


def digest(path: Path) -> dict:
    data = path.read_bytes()
    return {"size": len(data), "sha256": hashlib.sha256(data).hexdigest()}


def add_entries(out: Path, entries: dict):
    manifest = json.loads((out / "manifest.json").read_text())
    manifest["files"].update(entries)
    (out / "manifest.json").write_text(json.dumps(manifest))


@pytest.fixture(scope="module")
def finished(tmp_path_factory, taichi_cpu):
    """A finished lattice run, and the same scenario run with another seed (the reference of
    a replacing run)."""
    tmp = tmp_path_factory.mktemp("confined")
    for seed in (3, 4):
        path = write(tmp, LATTICE.format(seed=seed), f"s{seed}.yaml")
        assert run(path, tmp / f"run{seed}") == 0
    return tmp


@pytest.fixture
def victims(tmp_path):
    """Files outside the run directory that a hostile manifest names, with their true sizes
    and checksums (what the old code needed to delete them)."""
    (tmp_path / "victim.txt").write_text("a file everybody has")
    (tmp_path / "keep").mkdir()
    (tmp_path / "keep" / "v2.txt").write_text("another")
    return tmp_path


def hand_over(finished, tmp_path, name="run3") -> Path:
    out = tmp_path / "dir"
    shutil.copytree(finished / name, out, symlinks=True)
    return out


COMMANDS = {
    "run --overwrite": lambda f, out: run(f / "s4.yaml", out, "--overwrite"),
    "run (complete)": lambda f, out: run(f / "s3.yaml", out),
    "render": lambda f, out: main(["render", str(out), "--figures", "cases"]),
    "fit": lambda f, out: main(["fit", str(out)]),
}


@pytest.mark.parametrize("command", sorted(COMMANDS))
@pytest.mark.parametrize("form", ["../victim.txt", "absolute", "cases/../../victim.txt"])
def test_a_manifest_entry_outside_is_refused_and_nothing_is_touched(
        finished, tmp_path, victims, capsys, command, form):
    out = hand_over(finished, tmp_path)
    entry = str(victims / "keep" / "v2.txt") if form == "absolute" else form
    target = victims / "keep" / "v2.txt" if form == "absolute" else victims / "victim.txt"
    add_entries(out, {entry: digest(target)})
    before, outside = tree(out), tree(victims / "keep")
    victim = (victims / "victim.txt").read_bytes()
    capsys.readouterr()
    assert COMMANDS[command](finished, out) == 2
    line = one_line(capsys.readouterr().err)
    assert f"{out / 'manifest.json'}: entry {entry!r}" in line
    assert "outside the run directory" in line
    assert tree(out) == before
    assert tree(victims / "keep") == outside and (victims / "victim.txt").read_bytes() == victim


def test_a_resumed_run_with_an_entry_outside_is_refused(finished, tmp_path, victims, capsys,
                                                        monkeypatch):
    """The same refusal from an interrupted run (the stage is read before it resumes)."""
    from conftest import interrupt_case

    out = tmp_path / "partial"
    path = finished / "s3.yaml"
    interrupt_case(monkeypatch, 2)
    assert run(path, out) == 130
    monkeypatch.undo()
    (out / "manifest.json").write_text(json.dumps(
        {"files": {"../victim.txt": digest(victims / "victim.txt")}}))
    before = tree(out)
    capsys.readouterr()
    assert run(path, out) == 2
    assert "entry '../victim.txt' lies outside" in one_line(capsys.readouterr().err)
    assert tree(out) == before and (victims / "victim.txt").exists()


def test_a_complete_list_naming_a_file_outside_is_refused(finished, tmp_path, victims, capsys):
    """A stage killed while moving its results in (COMPLETE written) whose list names a file
    outside: moving it in would move a file from outside DIR."""
    out = hand_over(finished, tmp_path)
    stage = out / ".partial"
    stage.mkdir()
    (stage / "COMPLETE").write_text(json.dumps({"files": {"../victim.txt": {"size": 1,
                                                                            "sha256": "0" * 64}}}))
    before = tree(out)
    capsys.readouterr()
    assert run(finished / "s3.yaml", out) == 2
    assert "COMPLETE: entry '../victim.txt'" in one_line(capsys.readouterr().err)
    assert tree(out) == before and (victims / "victim.txt").exists()


@pytest.mark.parametrize("link", [".partial", "cases", "renders", ".partial/cases"])
def test_a_folder_the_tool_writes_that_is_a_link_is_refused(finished, tmp_path, victims,
                                                            capsys, link):
    """A stage or results folder that is a symlink to a folder outside, holding files under
    the names the tool writes and removes there (summary.json, cases/000.npz, ...)."""
    out = hand_over(finished, tmp_path)
    elsewhere = victims / "elsewhere"
    elsewhere.mkdir()
    for name in ("summary.json", "fingerprint", "000.npz", "001.npz", "case_000.png"):
        (elsewhere / name).write_text("not the run's")
    if link.startswith(".partial/"):
        (out / ".partial").mkdir()
    if (out / link).exists():
        shutil.rmtree(out / link)
    (out / link).symlink_to(elsewhere, target_is_directory=True)
    outside = tree(elsewhere)
    capsys.readouterr()
    for argv in (["run", str(finished / "s4.yaml"), "--out", str(out), "--quiet", "--overwrite"],
                 ["render", str(out), "--figures", "cases"]):
        assert main(argv) == 2
        line = one_line(capsys.readouterr().err)
        assert f"{out / link}: is a symlink" in line
    assert tree(elsewhere) == outside


def test_a_listed_file_that_links_out_is_refused(finished, tmp_path, victims, capsys):
    out = hand_over(finished, tmp_path)
    (out / "renders").mkdir(exist_ok=True)
    (out / "renders" / "case_000.png").symlink_to(victims / "victim.txt")
    add_entries(out, {"renders/case_000.png": digest(victims / "victim.txt")})
    capsys.readouterr()
    assert run(finished / "s4.yaml", out, "--overwrite") == 2
    line = one_line(capsys.readouterr().err)
    assert "case_000.png" in line and ("symlink" in line or "outside" in line)
    assert (victims / "victim.txt").read_text() == "a file everybody has"


def test_a_link_inside_is_never_followed_to_remove_what_it_points_to(finished, tmp_path, capsys):
    """A listed case file replaced by a link to the user's file inside DIR: the link stays
    inside, so the run goes on, but the file it points to is the user's and stays."""
    out = hand_over(finished, tmp_path)
    (out / "mine.txt").write_text("the user's")
    (out / "cases" / "001.npz").unlink()
    (out / "cases" / "001.npz").symlink_to(out / "mine.txt")
    assert run(finished / "s4.yaml", out, "--overwrite") == 0
    assert (out / "mine.txt").read_text() == "the user's"
    assert_same_results(finished / "run4", out)


def test_threshold_refuses_a_row_cache_that_links_out(tmp_path, victims, capsys):
    out = tmp_path / "thr"
    out.mkdir()
    (victims / "rows").mkdir()
    (victims / "rows" / ("0" * 24 + ".json")).write_text("{}")
    (out / ".rows").symlink_to(victims / "rows", target_is_directory=True)
    capsys.readouterr()
    assert main(["threshold", "--lam", "inf", "--out", str(out), "--quiet",
                 "--set", "lattice.R_over_d=16"]) == 2
    assert f"{out / '.rows'}: is a symlink" in one_line(capsys.readouterr().err)
    assert (victims / "rows" / ("0" * 24 + ".json")).read_text() == "{}"


@pytest.mark.parametrize("rel, inside", [
    ("cases/000.npz", True), ("renders/fig2.png", True), ("a/b/c", True),
    ("../x", False), ("/etc/passwd", False), ("cases/../../x", False), ("", False),
    ("./x", False), ("a//b", False), ("a\\..\\b", False), ("x" * 300, False), ("a\0b", False),
    ("a\nb", False),
])
def test_outside_reason_reads_the_entry_not_the_disk(tmp_path, rel, inside):
    assert (outside_reason(tmp_path, rel) is None) == inside


# --- the property: hostile run directories ---------------------------------------------------
ENTRY_FORMS = st.one_of(
    st.sampled_from(["../victim.txt", "../../victim.txt", "cases/../../victim.txt", "./summary.json",
                     "summary.json", "scenario.yaml", "a//b", "renders/", "..", "."]),
    st.builds(lambda s: "../" + s, st.text("abcxyz/.", min_size=1, max_size=12)),
    st.text(st.characters(codec="utf-8", exclude_characters="\0"), min_size=1, max_size=20),
    st.text("ab/", min_size=200, max_size=300),                       # very long
    st.just("ABSOLUTE"), st.just("LINK_OUT"), st.just("LINK_IN"),
)


@pytest.fixture(scope="module")
def narrow_runs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("narrow_runs")
    for H in (0.3, 0.4):
        path = write(tmp, NARROW.format(H=H), f"n{H}.yaml")
        assert run(path, tmp / f"run{H}") == 0
    return tmp


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(entries=st.lists(ENTRY_FORMS, min_size=1, max_size=4), replace=st.booleans())
def test_hostile_manifests_never_touch_a_file_outside(narrow_runs, capsys, entries, replace):
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        (tmp / "victim.txt").write_text("outside")
        out = tmp / "dir"
        shutil.copytree(narrow_runs / "run0.3", out)
        listed = {}
        for i, form in enumerate(entries):
            if form == "ABSOLUTE":
                form = str(tmp / "victim.txt")
            elif form in ("LINK_OUT", "LINK_IN"):
                link = out / f"link{i}.png"
                link.symlink_to(tmp / "victim.txt" if form == "LINK_OUT" else out / "summary.json")
                form = link.name
            listed[form] = digest(tmp / "victim.txt")
        add_entries(out, listed)
        capsys.readouterr()
        scenario = narrow_runs / ("n0.4.yaml" if replace else "n0.3.yaml")
        code = run(scenario, out, *(["--overwrite"] if replace else []))
        err = capsys.readouterr().err
        assert "Traceback" not in err
        assert (tmp / "victim.txt").read_text() == "outside"
        assert sorted(p.name for p in tmp.iterdir()) == ["dir", "victim.txt"]
        if code == 0:
            reference = narrow_runs / ("run0.4" if replace else "run0.3")
            a, b = (json.loads((d / "summary.json").read_text()) for d in (reference, out))
            for entry in a["cases"] + b["cases"]:
                entry.pop("seconds")
            assert a == b
        else:
            assert code == 2, err
            line = one_line(err)
            assert "manifest.json: entry" in line or "changed since" in line or "symlink" in line
