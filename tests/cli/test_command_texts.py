"""What the commands print for a terminal, checked against the numbers they report: the
threshold command's table of rows (the same numbers as its transitions.json), the fitted laws
of a fits.json (every branch: a law not fitted, the width's kappa sensitivity, an unresolved
step, a lower bound), a linear case's line, and the bench command's text (its measurement
replaced by fixed numbers: the text is what is tested, never a speed). No Taichi."""
import copy
import json
from pathlib import Path

import pytest

from taichi_shear.cli import main
from taichi_shear.cli.commands import _linear_line, _spread
from taichi_shear.cli.reports import describe_fits, describe_transitions
from helpers import write

REPO = Path(__file__).resolve().parents[2]
FITS = REPO / "benchmarks" / "calibration" / "logn_s6" / "fits.json"

THRESHOLD = """\
name: thr
lattice: {{R_over_d: {Rd}, stencil: 16}}
sampling: {{replicas: 2, bands: 40, burn_in: 5, seed: 5}}
cases:
  - {{H_over_R: 0.5, lam: inf}}
renders: []
transitions: {{lam: [inf], floor: 0.05, max_bands: 400, min_open_bands: 5}}
{extra}"""


def fake_row_counts(case, threads=None):
    """A row's open bands as a fixed function of its height: all open below H/R 0.4, none
    above 0.7, linear between (the finder's machinery runs on it, the engine does not)."""
    h = case.H_over_R
    p = 1.0 if h < 0.4 else 0.0 if h > 0.7 else (0.7 - h) / 0.3
    k = int(round(p * case.bands))
    return {"k": [k] * case.replicas, "n": [case.bands] * case.replicas,
            "nodes_settled": 0, "seconds": 0.0}


@pytest.fixture
def fake_rows(monkeypatch):
    import taichi_shear.runs.compute as compute

    monkeypatch.setattr(compute, "row_counts", fake_row_counts)


def test_threshold_prints_the_rows_of_its_transitions_json(tmp_path, capsys, fake_rows):
    # the scenario's own lams (no --lam), and a preset that changes the grain size: its note
    extra = "presets: {coarse: {lattice: {R_over_d: 20}}}\npreset: coarse\n"
    path = write(tmp_path, THRESHOLD.format(Rd=24, extra=extra))
    out = tmp_path / "thr"
    assert main(["threshold", str(path), "--out", str(out), "--quiet"]) == 0
    printed = capsys.readouterr()
    assert printed.err.splitlines() == [
        "taichi-shear: preset 'coarse' sets lattice.R_over_d = 20 (the file: 24): other grains, "
        "i.e. another granular layer, not the same answer for less; for that use --set "
        "accuracy=draft"]
    result = json.loads((out / "transitions.json").read_text())
    assert result["scenario"] == "thr"
    lines = printed.out.splitlines()
    (t,) = result["lams"]
    star = t["H_star"]
    assert star is not None and 0.4 < star["value"] < 0.7
    lo, hi = star["interval"]
    assert lines[0].startswith(f"lam=inf: H*/R = {star['value']:.4f} [{lo:.4f}, {hi:.4f}]")
    assert lines[1] == (f"  {t['cost']['rows']} rows, {t['cost']['cases']} cases, "
                        f"{t['cost']['bands_computed']} bands (a uniform one-row grid over the "
                        f"same {t['uniform_grid']['rows']} rows: {t['uniform_grid']['cases']} "
                        f"cases, {t['uniform_grid']['bands_computed']} bands)")
    rows = lines[3:-1]
    assert len(rows) == len(t["rows"]) >= 3
    for line, row in zip(rows, t["rows"]):
        fields = line.split()
        assert float(fields[0]) == pytest.approx(row["H_over_R"], abs=5e-5)
        assert (int(fields[1]), int(fields[3])) == (row["n_open"], row["n_bands"])
        assert float(fields[4]) == pytest.approx(row["fraction_open"], rel=1e-3)
    assert lines[-1] == f"written to {out / 'transitions.json'}"


def test_the_transitions_text_without_a_crossing_or_a_decay(tmp_path, capsys, fake_rows):
    path = write(tmp_path, THRESHOLD.format(Rd=20, extra=""))
    out = tmp_path / "thr"
    assert main(["threshold", str(path), "--out", str(out), "--quiet", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    t = result["lams"][0]
    ends = t["decay"]["H_plateau"], t["decay"]["H_floor"]
    assert all(e is not None for e in ends)
    head = describe_transitions(result, out).splitlines()[0]
    at_most = "<= " if ends[1]["how"] == "at_most" else ""
    assert head.endswith(f"; decay {t['decay']['plateau']:g} -> {t['decay']['floor']:g} over "
                         f"H/R {ends[0]['value']:.4f} .. {at_most}{ends[1]['value']:.4f}")
    other = copy.deepcopy(result)
    other["lams"][0]["H_star"] = None
    other["lams"][0]["decay"]["H_floor"] = None
    assert describe_transitions(other, out).splitlines()[0] == "lam=inf: no crossing of 1/2 found"
    other["lams"][0]["decay"]["H_floor"] = dict(ends[1], how="at_most")
    assert f".. <= {ends[1]['value']:.4f}" in describe_transitions(other, out).splitlines()[0]


def test_fits_text_gives_every_law_with_its_interval():
    fits = json.loads(FITS.read_text())
    lines = describe_fits(fits).splitlines()
    pos = fits["position"]
    lo, hi = pos["intervals"]["a"]
    assert lines[0].startswith(f"position: a = {pos['params']['a']:.3g} [{lo:.3g}, {hi:.3g}]")
    assert lines[0].endswith(f"; reduced chi2 {pos['reduced_chi2']:.2g}, collapse RMS "
                             f"{pos['collapse_rms']:.2g}, {pos['n_points']} points")
    assert lines[1].startswith("width: ") and lines[2].startswith("  points with H/R <= ")
    assert [ln for ln in lines if ln.startswith("axial: ")][0].count("phi (dispersion)") == 1
    per = fits["axial"]["params"]["H_c"]
    assert len([ln for ln in lines if "H_c/R = " in ln]) == len(per)


def test_fits_text_names_a_law_not_fitted_and_the_axial_cases_without_a_decay():
    fits = json.loads(FITS.read_text())
    fits["position"] = {"error": "too few open cases (2 < 5)"}
    ax = fits["axial"]
    key = next(iter(ax["params"]["H_c"]))
    ax["extra"]["per_lambda"][key] = {"n_decaying": 3, "source": "cases"}     # no decades, shape
    ax["extra"]["H_c_unresolved_step"] = {"0.5": [0.62, 0.64]}
    ax["extra"]["H_c_lower_bound"] = {"2.0": 1.1}
    lines = describe_fits(fits).splitlines()
    assert lines[0] == "position: not fitted: too few open cases (2 < 5)"
    assert lines[1].startswith("width: a_W = ")
    hc = ax["params"]["H_c"][key]
    lo, hi = ax["intervals"]["H_c"][key]
    assert f"  lam={key}: H_c/R = {hc:.4g} [{lo:.4g}, {hi:.4g}], 3 decaying rows (cases)" in lines
    assert lines[-2:] == [
        "  lam=0.5: steps from 1 to 0 between H/R 0.62 and 0.64: not fitted (refine its "
        "transition)",
        "  lam=2.0: no decay up to H/R 1.1 (H_c above it)"]


def _linear_entry(**kw):
    e = {"geometry": "linear", "H_over_R": 0.5, "H_over_d": 10, "lam": "inf", "R_over_d": 20,
         "X_H_over_R": {"value": 0.25, "stderr": 0.01}, "W_H_over_R": {"value": 0.1,
                                                                       "stderr": None}}
    e.update(kw)
    return e


def test_a_linear_cases_line_in_grains():
    assert _linear_line(_linear_entry()) == (
        "  linear H/d=10 lam=inf: X_H/d = 5.00 ± 0.20, W_H/d = 2.00")
    assert _linear_line(_linear_entry(X_H_over_R=None, bands_at_side_edge=3,
                                      half_width_over_d=12)) == (
        "  linear H/d=10 lam=inf: X_H/d = none (fewer than 1 % of the bands reach the top), "
        "W_H/d = 2.00; 3 bands reached a side edge of the lattice: widen lattice.margin (now 12 "
        "grains each side)")


BENCH = {
    "bands_per_s": 1234.4, "scipy_bands_per_s": 40.2, "ratio": 30.71, "slice_ratios": [29.5, 31.9],
    "bands_per_s_with_maps": 900.0, "ratio_with_maps": 22.4, "replicas": 8, "threads": 2,
    "lattice": {"stencil": 32, "move_cost": "grains"},
    "strengths": {"distribution": "lognormal", "width": 0.6, "xi": 2},
    "scaling": {"sizes": [{"R_over_d": 100, "bands_per_s": 1200.0, "scipy_bands_per_s": 41.0,
                           "ratio": 29.3, "slice_ratios": [29.3]}],
                "exponent_100_400": 0.781, "scipy_exponent_100_400": 1.02},
    "others": [{"name": "16 neighbours", "bands_per_s": 2000.0, "scipy_bands_per_s": 80.0,
                "ratio": 25.0, "slice_ratios": [24.0, 25.0, 26.5]}],
}


def test_bench_prints_each_measurement_with_its_slice_spread(capsys, monkeypatch):
    import taichi_shear.study.bench as bench

    asked = []
    monkeypatch.setattr(bench, "bench_engine", lambda **kw: asked.append(kw) or BENCH)
    assert main(["bench", "engine", "--seconds", "0.5", "--threads", "2"]) == 0
    assert asked == [{"seconds": 0.5, "replicas": None, "threads": 2}]
    assert capsys.readouterr().out.splitlines() == [
        "Case defaults (32 neighbours, grains move costs, lognormal 0.6, xi = 2):",
        "  Taichi engine: 1234 bands/s (8 replicas, 2 threads; 900 with maps)",
        "  scipy dijkstra: 40 bands/s",
        "  ratio: 30.7x (slices 29.5-31.9x)  (with maps: 22.4x)",
        "  R/d 100: 1200 vs 41 bands/s, ratio 29.3x",
        "  time per band ~ N^0.78 from R/d 100 to 400 (scipy N^1.02)",
        "16 neighbours: 2000 vs 80 bands/s, ratio 25.0x (slices 24.0-26.5x)"]
    assert _spread({"slice_ratios": None}) == "" and _spread({}) == ""
    no_scaling = {k: v for k, v in BENCH.items() if k != "scaling"}
    monkeypatch.setattr(bench, "bench_engine", lambda **kw: no_scaling)
    assert main(["bench", "engine"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 5 and not any("R/d" in ln or "N^" in ln for ln in lines)


def test_bench_breakdown_measures_both_sizes_and_prints_each(capsys, monkeypatch):
    import taichi_shear.study.bench as bench

    def breakdown(R_over_d, replicas, threads, bands, warm_up):
        return {"R_over_d": R_over_d, "n_nodes": 10 * R_over_d, "replicas": replicas or 4,
                "threads": threads or 1, "bands": bands, "phases": {"search": 2e-5, "trace": 0.0},
                "phase_sum": 2e-5, "fused": 2.1e-5, "launch": 1e-6, "nodes_settled": 100.0,
                "nodes_lowered": 50.0, "ns_per_settled": 200.0, "warm_up": warm_up}

    monkeypatch.setattr(bench, "bench_breakdown", breakdown)
    assert main(["bench", "engine", "--breakdown", "--json"]) == 0
    outs = json.loads(capsys.readouterr().out)
    assert [(o["R_over_d"], o["bands"], o["warm_up"]) for o in outs] == [(100, 150, 20),
                                                                         (400, 30, 10)]
    assert main(["bench", "engine", "--breakdown"]) == 0
    assert capsys.readouterr().out == "\n".join(map(bench.format_breakdown, outs)) + "\n"


def test_validate_without_a_memory_reading_gives_the_need_alone(tmp_path, capsys, monkeypatch):
    import taichi_shear.runs.preflight as preflight
    from taichi_shear.model.engine.sizes import memory_estimate
    from taichi_shear.runs.scenario import load_scenario

    path = write(tmp_path, THRESHOLD.format(Rd=20, extra=""))
    monkeypatch.setattr(preflight, "available_memory", lambda: None)
    assert main(["validate", str(path)]) == 0
    case = load_scenario(path).cases()[0]
    need = 2 * memory_estimate(case.lattice(), case.replicas, case.bands, case.precision,
                               want_occurrence="occurrence" in case.accumulate,
                               want_omega="omega" in case.accumulate)["bytes"]
    line = capsys.readouterr().out.strip()
    assert f", largest case 0 needs ~{preflight.size_text(need)}; estimated cost " in line
    assert "available" not in line


def test_the_version_of_a_source_tree_never_installed_is_the_packages(monkeypatch):
    import importlib.metadata

    import taichi_shear
    from taichi_shear.cli.parser import _version

    def not_installed(name):
        raise importlib.metadata.PackageNotFoundError(name)

    monkeypatch.setattr(importlib.metadata, "version", not_installed)
    assert _version() == taichi_shear.__version__


def test_fit_of_a_run_that_fits_every_law_prints_them_and_exits_0(tmp_path, capsys):
    import shutil

    run_dir = tmp_path / "run"
    shutil.copytree(FITS.parent, run_dir)          # a calibration run: summary.json, scenario
    (run_dir / "fits.json").unlink()
    assert main(["fit", str(run_dir)]) == 0
    fits = json.loads((run_dir / "fits.json").read_text())
    assert all("error" not in fits[law] for law in ("position", "width", "axial"))
    assert capsys.readouterr().out == describe_fits(fits) + "\n"
    assert "fits.json" in json.loads((run_dir / "manifest.json").read_text())["files"]
