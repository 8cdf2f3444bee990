"""Figures redrawn from small real runs saved on disk (Agg only, no window)."""
import contextlib
import json
import math

import imageio.v3 as iio
import numpy as np
import pytest

from taichi_shear import renders
from taichi_shear.renders.laws import draw_fits, render_fits
from taichi_shear.renders import FIGURES, render_run

@contextlib.contextmanager
def _saved_figures():
    """{file name: Figure} of every figure saved inside the block, to inspect what was drawn."""
    import matplotlib.pyplot as plt

    seen = {}
    real_savefig = plt.Figure.savefig

    def spy(fig, path, **kw):
        seen[str(path).rsplit("/", 1)[-1]] = fig
        return real_savefig(fig, path, **kw)

    plt.Figure.savefig = spy
    try:
        yield seen
    finally:
        plt.Figure.savefig = real_savefig


pytestmark = pytest.mark.usefixtures("taichi_cpu")

R_OVER_D = 14
FIG2_H = (0.48, 0.55, 0.77, 0.88, 1.10)
FIG2_G = (0.01, 1.0, 100.0)


def _case(**kw):
    from taichi_shear.model.case import Case

    base = dict(R_over_d=R_OVER_D, replicas=2, bands=20, burn_in=5, seed=3)
    base.update(kw)
    return Case(**base)


def _simulate_with_sample(case):
    """simulate(), but stepping one band at a time to keep replica 0's paths."""
    from taichi_shear.model.engine.band_engine import BandEngine
    from taichi_shear.model.simulate import Result

    eng = BandEngine(case.lattice(), case.strengths(), case.replicas, case.bands, case.burn_in,
                     case.radius, case.seed, case.precision)
    sample = []
    while eng.steps < eng.total_steps:
        eng.advance(1)
        if eng.steps > case.burn_in:
            sample.append(eng.last_band(0))
    out = eng.export()
    res = Result(case=case, records_kind=out["records_kind"], records_end=out["records_end"],
                 records_cost=out["records_cost"], occurrence=out["occurrence"],
                 omega_halves=out["omega_halves"], seconds=0.0, compile_seconds=0.0)
    res.extra["bands_sample"] = sample
    return res


def _write_run(path, results, name="test", renders_list=None):
    from taichi_shear.results import save_case, write_json

    (path / "cases").mkdir(parents=True)
    for k, r in enumerate(results):
        save_case(path / "cases" / f"{k:03d}.npz", r, meta=r.case.to_json())
    write_json(path / "summary.json", {"scenario": name, "cases": [r.summary() for r in results]})
    if renders_list is not None:
        (path / "scenario.yaml").write_text("name: test\nrenders: [" + ", ".join(renders_list)
                                            + "]\n")
    return path


def build_runs(root):
    """Two run directories under root: 'full' (every figure's cases) and 'small' (2 cases)."""
    from taichi_shear.model.simulate import simulate

    results = [simulate(_case(H_over_R=H, g=g, P=1.0)) for H in FIG2_H for g in FIG2_G]
    # Fig. 5b: lam = 0.25, 0.5 (g~ at P~ = 1) and a free surface; the last keeps its bands.
    results += [simulate(_case(H_over_R=0.55, g=0.25, P=1.0)),
                simulate(_case(H_over_R=0.55, g=0.5, P=1.0)),
                _simulate_with_sample(_case(H_over_R=0.55, g=1.0, P=0.0, bands=30))]
    full = _write_run(root / "full", results, "full")
    small = _write_run(root / "small", [results[3], results[4]], "small",
                       renders_list=["cases"])
    return full, small


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    return build_runs(tmp_path_factory.mktemp("runs"))


def _check_png(path, min_w=900, max_w=2100):
    img = iio.imread(path)
    assert img.ndim == 3 and img.shape[2] in (3, 4)
    h, w = img.shape[:2]
    assert min_w <= w <= max_w and 400 <= h <= 2100, (path.name, img.shape)
    rgb = img[..., :3].astype(float)
    assert rgb.std() > 10.0, path.name                      # not blank
    packed = (img[..., 0].astype(np.int32) << 16) | (img[..., 1].astype(np.int32) << 8) \
        | img[..., 2]
    assert np.unique(packed).size > 50, path.name           # more than a few flat colours
    return img


@pytest.fixture(scope="module")
def rendered(runs, tmp_path_factory):
    out = tmp_path_factory.mktemp("renders")
    # the disk's run: every figure but the linear cell's law (tested on a linear run below)
    return out, render_run(runs[0], out_dir=out,
                           figures=[f for f in FIGURES if f != "linear_law"])


def test_all_figures(rendered):
    out, paths = rendered
    names = {p.name for p in paths}
    assert {"fig2.png", "fig3.png", "fig4.png", "fig5b.png", "animation.gif"} <= names
    assert sum(n.startswith("case_") for n in names) == 18
    for p in paths:
        assert p.exists() and p.parent == out
        if p.suffix == ".png":
            _check_png(p)
    frames = iio.imread(out / "animation.gif", index=None)
    assert frames.shape[0] > 10
    assert frames[-1].astype(float).std() > 10.0
    assert not np.array_equal(frames[0], frames[-1])


def test_redraw_is_reproducible(runs, rendered, tmp_path):
    """Drawing again from the saved files gives the same pixels (and here the same bytes)."""
    out, _ = rendered
    figs = ["fig2", "fig3", "fig4", "fig5b"]
    for p in render_run(runs[0], out_dir=tmp_path, figures=figs):
        assert np.array_equal(iio.imread(p), iio.imread(out / p.name)), p.name
        assert p.read_bytes() == (out / p.name).read_bytes(), p.name


def test_default_figures_from_scenario_yaml(runs):
    _, small = runs
    paths = render_run(small)
    assert [p.name for p in paths] == ["case_000.png", "case_001.png"]
    assert all(p.parent == small / "renders" for p in paths)


def test_default_without_scenario_is_cases(runs, tmp_path):
    _, small = runs
    import shutil

    d = tmp_path / "run"
    shutil.copytree(small, d)
    (d / "scenario.yaml").unlink()
    assert [p.name for p in render_run(d)] == ["case_000.png", "case_001.png"]


def test_unknown_figure_name(runs):
    _, small = runs
    with pytest.raises(ValueError, match="allowed: cases, fig2, fig3, fig4, fig5b, animation"):
        render_run(small, figures=["fig9"])


@pytest.mark.parametrize("figure, needs", [
    ("fig2", r"fig2 needs P~=1 cases .*missing: \(0\.48, 0\.01\)"),
    ("fig5b", r"fig5b needs H/R=0.55 cases .* at lam 0.25, 0.5, inf; missing lam 0.25, 0.5, inf"),
    ("fig3", r"fig3 needs cases at >= 2 values of g~"),
    ("animation", r"animation needs a case saved with bands_sample"),
])
def test_missing_cases_say_what_is_needed(runs, figure, needs):
    _, small = runs   # H/R = 0.55 at g~ = 0.01, 1 (P~ = 1): too few for these figures
    with pytest.raises(ValueError, match=needs):
        render_run(small, out_dir=small / "tmp", figures=[figure])


def test_missing_cases_stop_before_any_file(runs, tmp_path):
    _, small = runs
    with pytest.raises(ValueError, match="fig5b needs"):
        render_run(small, out_dir=tmp_path / "o", figures=["cases", "fig5b"])
    out = tmp_path / "o"
    assert not out.exists() or not any(out.iterdir())


def test_fig4_needs_two_cases(runs, tmp_path):
    _, small = runs
    d = tmp_path / "one"
    (d / "cases").mkdir(parents=True)
    s = json.loads((small / "summary.json").read_text())
    s["cases"] = s["cases"][:1]
    (d / "summary.json").write_text(json.dumps(s))
    with pytest.raises(ValueError, match="fig4 needs >= 2 cases"):
        render_run(d, figures=["fig4"])


def test_transition_interpolates_half_crossing():
    assert renders.phase._transition([(0.5, 1.0), (0.7, 0.6), (0.9, 0.2)]) == pytest.approx(0.75)
    assert math.isnan(renders.phase._transition([(0.5, 1.0), (0.7, 0.9)]))


def _paper_fits():
    return {"position": {"params": {"a": 2.7, "b": -1.7, "c": 1.5},
                         "extra": {"f_free_per_lambda": {"inf": {"value": 1.0, "stderr": 0.1}}}},
            "width": {"params": {"a_W": 0.05, "b_W": -0.01, "c_W": 0.0, "beta": 2.0 / 3.0},
                      "extra": {"kappa": 0.8, "left_out": {"inf": {"not_open": [],
                                                                   "above_cutoff": [0.55]}}}},
            "axial": {"params": {"alpha": 2.8, "sigma": 0.3,
                                 "H_c": {"0.01": 0.4, "1.0": 0.5, "100.0": 0.6, "0.25": 0.45,
                                         "0.5": 0.5, "inf": 0.6}},
                      "intervals": {"H_c": {"0.01": [0.39, 0.41], "inf": [0.58, 0.62]}}}}


FIT_NAMES = ["fig4c_collapse.png", "fig4d_width.png", "fig4e_axial.png", "fig4f_collapse.png"]


def test_render_fits(runs, tmp_path):
    full, _ = runs
    paths = render_fits(full, _paper_fits(), out_dir=tmp_path)
    assert [p.name for p in paths] == FIT_NAMES
    for p in paths:
        _check_png(p, min_w=800)
    fits = _paper_fits()
    fits["width"] = {"error": "width fit: too few points"}
    assert [p.name for p in render_fits(full, fits, out_dir=tmp_path / "e")] == \
        [n for n in FIT_NAMES if n != "fig4d_width.png"]
    assert render_fits(full, {"position": {"error": "x"}, "width": {"error": "x"},
                              "axial": {"error": "x"}}, out_dir=tmp_path / "n") == []


def test_fig4f_draws_the_refined_rows_on_a_log_axis(tmp_path):
    """Transition rows from the law itself (and a row with no open band) on Fig. 4f: the
    points follow the dashed curve over three decades, the empty row is a bound marker."""
    fits = _paper_fits()
    rows = []
    for n in range(58, 72):
        H = n / 100
        x = 1.0 * max(H - 0.6, 0.0)           # f(inf) = a + b = 1
        p = math.exp(-(x / 0.03) ** 2.8)
        N = 100000
        rows.append({"row": n, "H_over_R": H, "n_open": int(round(p * N)), "n_bands": N})
    summary = {"cases": [], "transitions": {"lams": [{"lam": "inf", "rows": rows}]}}
    fits["axial"]["params"]["sigma"] = 0.03
    with _saved_figures() as seen:
        paths = draw_fits(summary, {"position": fits["position"], "axial": fits["axial"]},
                          tmp_path)
    assert [p.name for p in paths] == ["fig4c_collapse.png", "fig4e_axial.png",
                                       "fig4f_collapse.png"]
    ax = seen["fig4f_collapse.png"].axes[0]
    assert ax.get_yscale() == "log"
    ys = np.concatenate([ln.get_ydata() for ln in ax.lines if ln.get_marker() == "o"])
    assert ys.min() < 1e-3 and ys.max() > 0.9          # three decades of data are drawn
    assert any(ln.get_marker() == "v" for ln in ax.lines)   # the empty rows: bounds
    for p in paths:
        _check_png(p, min_w=800)


def test_render_fits_from_fit_laws(runs, tmp_path):
    from taichi_shear.study.laws import fit_laws
    from taichi_shear.results import read_summary

    full, _ = runs
    fits = fit_laws(read_summary(full))
    paths = render_fits(full, fits, out_dir=tmp_path)
    ok = {law: "error" not in fits[law] for law in ("position", "width", "axial")}
    expected = [n for n, need in (("fig4c_collapse.png", ok["position"]),
                                  ("fig4d_width.png", ok["width"]),
                                  ("fig4e_axial.png", ok["axial"]),
                                  ("fig4f_collapse.png", ok["axial"] and ok["position"]))
                if need]
    assert [p.name for p in paths] == expected
    for p in paths:
        _check_png(p, min_w=800)


@pytest.fixture(scope="module")
def linear_run(tmp_path_factory):
    """A small linear-cell run: H/d = 5, 10, 20 (R/d = 10) at lam = 0 and inf."""
    from taichi_shear.model.simulate import simulate

    results = [simulate(_case(H_over_R=H, lam=lam, R_over_d=10, geometry="linear",
                              accumulate=("omega",)))
               for lam in (math.inf, 0.0) for H in (0.5, 1.0, 2.0)]
    return _write_run(tmp_path_factory.mktemp("linear") / "run", results, "linear",
                      renders_list=["cases", "linear_law"])


def test_linear_law_draws_each_lam_with_its_fit(linear_run, tmp_path):
    """W_H/d against H/d per lam, on log-log axes, with the fit of study.linear_width (its
    beta and interval in the legend) and the slope 2/3 for reference."""
    from taichi_shear.results import read_summary
    from taichi_shear.study.linear_width import fit_summary

    fits = fit_summary(read_summary(linear_run))
    assert sorted(fits) == ["0.0", "inf"] and all(f["points"] == 3 for f in fits.values())
    with _saved_figures() as seen:
        (path,) = render_run(linear_run, out_dir=tmp_path, figures=["linear_law"])
    assert path.name == "linear_law.png"
    _check_png(path, min_w=800)
    ax = seen["linear_law.png"].axes[0]
    assert ax.get_xscale() == ax.get_yscale() == "log"
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    for lam, name in (("0.0", "0"), ("inf", "∞")):
        lo, hi = fits[lam]["interval95"]
        assert any(s.startswith(f"λ = {name} fit: β = {fits[lam]['beta']:.3f} "
                                f"[{lo:.3f}, {hi:.3f}]") for s in legend), legend
    assert any("slope 2/3" in s for s in legend)


def test_linear_law_failing_keeps_the_other_figures(linear_run, tmp_path):
    """A lam left with too few usable widths: linear_law is named with its reason, the case
    panels are still drawn (and a disk run has no law to draw)."""
    import shutil

    from taichi_shear.renders import draw_figures

    d = tmp_path / "run"
    shutil.copytree(linear_run, d)
    s = json.loads((d / "summary.json").read_text())
    s["cases"][0]["W_H_over_d"]["stderr"] = None         # lam = inf keeps 2 usable points
    (d / "summary.json").write_text(json.dumps(s))
    paths, errors = draw_figures(d)
    assert list(errors) == ["linear_law"]
    assert "lam ∞: the power-law fit needs at least 3 points (got 2)" in errors["linear_law"]
    assert sorted(p.name for p in paths) == [f"case_{k:03d}.png" for k in range(6)]


def test_linear_law_needs_a_linear_run(runs):
    _, small = runs
    with pytest.raises(ValueError, match="linear_law needs linear-cell cases"):
        render_run(small, out_dir=small / "tmp", figures=["linear_law"])


@pytest.mark.parametrize("module", ["renders", "renders.common", "renders.maps", "renders.phase",
                                    "renders.laws", "renders.linear"])
def test_renders_does_not_import_taichi(module):
    import ast
    import importlib
    import inspect

    tree = ast.parse(inspect.getsource(importlib.import_module(f"taichi_shear.{module}")))
    mods = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)} | \
        {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    assert not any(m and m.split(".")[0] == "taichi" for m in mods)
    assert "engine" not in {m for m in mods if m}


def test_fig3_threshold_lines_under_other_lids_follow_from_lam(tmp_path):
    """H* depends on g~ and P~ only through lam = g~/P~ (the paper's Fig. 3a dotted lines):
    under the lid P~ the line at g~ is the P~ = 1 line at g~/P~; no extrapolation beyond the
    refined lam; the figure draws them."""
    from taichi_shear.renders.phase import FIG3_OTHER_LIDS, _threshold_lines

    lams = [0.01, 0.1, 1.0, 10.0, 100.0]
    H = {lam: 0.4 + 0.08 * math.log10(lam) for lam in lams}
    transitions = {"lams": [{"lam": lam, "H_star": {"value": H[lam]}} for lam in lams]
                   + [{"lam": "inf", "H_star": {"value": 0.7}}]}
    lines = _threshold_lines({"transitions": transitions}, 1.0, [0.01, 100.0])
    assert sorted(lines) == sorted([1.0, *FIG3_OTHER_LIDS])
    g1, h1 = lines[1.0]
    assert np.allclose(h1, 0.4 + 0.08 * np.log10(g1))
    for P in FIG3_OTHER_LIDS:
        g, h = lines[P]
        assert np.allclose(h, 0.4 + 0.08 * np.log10(g / P))        # the P~ = 1 line at g~/P~
        assert (g / P).min() >= 0.01 * (1 - 1e-9) and (g / P).max() <= 100 * (1 + 1e-9)
    assert _threshold_lines({"transitions": None}, 1.0, [0.01, 100.0]) == {}
    # drawn: a P~ = 1 grid with those transitions
    cases = [{"H_over_R": h, "g": g, "P": 1.0, "lam": g, "fraction_open": float(h < H[g]),
              "R_H_over_R": {"value": 0.9, "stderr": 0.01}, "W_H_over_R": {"value": 0.1,
              "stderr": 0.01}, "Omega_H0": {"value": 1.0, "stderr": 0.0}}
             for g in lams for h in (0.2, 0.4, 0.6)]
    summary = {"scenario": "s", "model": "fluctuating", "cases": cases,
               "transitions": transitions}
    sel = renders._FIGS["fig3"][0]([], summary)
    (path,) = renders._FIGS["fig3"][1](sel, tmp_path)
    assert iio.imread(path).shape[0] > 100


def test_case_panels_on_one_figure_are_the_panels_drawn_alone(runs, tmp_path):
    """The cases of a run drawn on one reused figure give the bytes each case gives on a
    figure of its own (nothing of one case is left on the next)."""
    from taichi_shear.renders.common import close_figure_slots, load_cases
    from taichi_shear.renders.maps import draw_case_panel, draw_cases

    cases = load_cases(runs[0])
    picked = [cases[0], cases[14], cases[3]]       # a shallow, a deep, a shallow case again
    (tmp_path / "together").mkdir()
    (tmp_path / "alone").mkdir()
    together = draw_cases(picked, tmp_path / "together")
    close_figure_slots()
    for (stem, arr), path in zip(picked, together):
        alone = draw_case_panel(stem, arr, tmp_path / "alone")
        assert alone.name == path.name
        assert alone.read_bytes() == path.read_bytes(), path.name


def test_animation_frames_are_the_whole_figure_drawn_per_band(runs):
    """Each frame drawn over the kept background is the figure drawn whole at that band, but
    for antialiasing of the band's edge (at most 1 of 255, in a few pixels); the frames
    follow the bands (the map accumulates, the title counts)."""
    from taichi_shear.renders.common import load_cases
    from taichi_shear.renders.animation import animation_frames, select_animation

    hit = select_animation(load_cases(runs[0]), None)
    fast, whole = animation_frames(hit), animation_frames(hit, whole=True)
    assert fast.shape == whole.shape and fast.shape[0] == 30 and fast.dtype == np.uint8
    diff = np.abs(fast.astype(int) - whole.astype(int))
    assert np.array_equal(fast[0], whole[0])           # the first frame is a whole draw
    assert diff.max() <= 1
    assert (diff.max(axis=-1) == 0).mean() > 0.999
    # consecutive frames differ (a new band each), and not in the static parts of the figure
    changed = [(np.abs(fast[i].astype(int) - fast[i + 1]).max(axis=-1) > 0)
               for i in range(len(fast) - 1)]
    assert all(c.any() for c in changed)
    assert not any(c[-5:, :].any() for c in changed)   # the x label's margin stays
    # drawn in parts (as worker processes draw them), the frames are the same
    parts = [animation_frames(hit, frames=range(lo, hi)) for lo, hi in ((0, 11), (11, 30))]
    assert np.array_equal(np.concatenate(parts), fast)


def test_the_gif_holds_every_frame_as_drawn(runs, tmp_path):
    """The GIF, decoded (each frame after the second stored as the box of what changed, over
    the one before), is the drawn frames but for each frame's palette of 256 colours: on the
    quickstart's animation the mean difference is 0.05 of 255 and 98 % of the pixels are
    exact (the former whole-frame palettes gave 0.09 and 97.7 %); bounded here at 0.3 and
    95 %. It loops, ten frames a second."""
    from PIL import Image, ImageSequence

    from taichi_shear.renders.animation import (animation_frames, draw_animation,
                                                frame_bands, select_animation)
    from taichi_shear.renders.common import load_cases

    hit = select_animation(load_cases(runs[0]), None)
    drawn = animation_frames(hit)
    (path,) = draw_animation(hit, tmp_path)
    gif = Image.open(path)
    assert gif.info.get("loop") == 0 and gif.info.get("duration") == 100
    decoded = np.stack([np.asarray(f.convert("RGB")) for f in ImageSequence.Iterator(gif)])
    assert decoded.shape == drawn.shape and len(decoded) == frame_bands(hit).size
    err = np.abs(decoded.astype(int) - drawn.astype(int)).max(axis=-1)
    assert err.mean() < 0.3 and (err == 0).mean() > 0.95
    for k in range(len(drawn)):          # every frame is its own band's, not a neighbour's
        assert np.abs(decoded[k].astype(int) - drawn[k]).mean() \
            < min(np.abs(decoded[k].astype(int) - drawn[j]).mean()
                  for j in (k - 1, k + 1) if 0 <= j < len(drawn))


def test_figures_drawn_in_worker_processes_are_those_drawn_here(runs, tmp_path):
    """The same files (byte for byte), listed in the same order, whether the figures are
    drawn here one after the other or spread over worker processes."""
    figs = ["fig2", "cases", "fig5b", "animation"]
    here = render_run(runs[0], out_dir=tmp_path / "here", figures=figs, workers=1)
    pool = render_run(runs[0], out_dir=tmp_path / "pool", figures=figs, workers=2)
    assert [p.name for p in here] == [p.name for p in pool]
    assert [p.name for p in here][:2] == ["fig2.png", "case_000.png"]
    for a, b in zip(here, pool):
        assert a.read_bytes() == b.read_bytes(), a.name


def test_a_figure_failing_in_a_worker_is_named_and_the_others_are_drawn(runs, tmp_path,
                                                                       monkeypatch):
    """One figure raising while drawn in a worker process: draw_figures names it with its
    reason and lists none of its files; the other figures are drawn (and render_run raises
    the figure's own error)."""
    from taichi_shear.renders import draw_figures

    def broken(picked, out_dir):
        raise RuntimeError("fig5b broke\nsecond line")

    # the forked workers inherit the patch
    monkeypatch.setitem(renders._FIGS, "fig5b", (renders._FIGS["fig5b"][0], broken))
    paths, errors = draw_figures(runs[0], out_dir=tmp_path, figures=["fig5b", "fig2", "fig4"],
                                 workers=2)
    assert errors == {"fig5b": "RuntimeError: fig5b broke"}
    assert [p.name for p in paths] == ["fig2.png", "fig4.png"]
    with pytest.raises(RuntimeError, match="fig5b broke"):
        render_run(runs[0], out_dir=tmp_path / "r", figures=["fig2", "fig5b"], workers=2)


def test_choosing_the_cases_of_figures_imports_no_matplotlib_nor_scipy():
    """What `validate` asks of the renders (each figure's case selection) loads neither
    matplotlib nor scipy: a fresh interpreter checks every figure of a scenario."""
    import subprocess
    import sys

    code = ("import sys\n"
            "from taichi_shear.runs.scenario import load_scenario\n"
            "from taichi_shear.runs.preflight import check_figures\n"
            "print(check_figures(load_scenario('scenarios/quickstart.yaml')))\n"
            "print(sorted({m.split('.')[0] for m in sys.modules} & {'matplotlib', 'scipy'}))\n")
    from pathlib import Path

    root = Path(renders.__file__).resolve().parents[2]
    out = subprocess.run([sys.executable, "-c", code], cwd=root, capture_output=True, text=True,
                         check=True).stdout.splitlines()
    assert out == ["['cases', 'animation']", "[]"]
