"""The three laws measured the paper's way, end to end: `taichi-shear run scenarios/laws.yaml`
runs the grid, refines each lam's transition to one row, fits the laws and draws Figs. 4c-f.

CI runs the fast preset (R/d = 30: coarser grains, so other numbers; it checks the protocol and
the physics' direction); `pytest -m slow` runs it at the paper's R/d = 100 on two lam, where
the issue's criterion for the axial law (six decaying rows per lam over two decades) applies.
"""
import json
import math
from pathlib import Path

import pytest

from taichi_shear.cli import main

pytestmark = pytest.mark.usefixtures("taichi_cpu")

LAWS = str(Path(__file__).resolve().parents[2] / "scenarios" / "laws.yaml")


def _lam(x):
    return math.inf if x == "inf" else float(x)


def _run(tmp_path, *sets):
    out = tmp_path / "laws"
    args = ["run", LAWS, "--out", str(out), "--quiet"]
    for s in sets:
        args += ["--set", s]
    assert main(args) == 0
    summary = json.loads((out / "summary.json").read_text())
    fits = json.loads((out / "fits.json").read_text())
    return out, summary, fits


def _check_protocol(out, summary, fits):
    for law in ("position", "width", "axial"):
        assert "error" not in fits[law], (law, fits[law])
    names = {p.name for p in (out / "renders").iterdir()}
    assert {"fig4c_collapse.png", "fig4d_width.png", "fig4e_axial.png",
            "fig4f_collapse.png"} <= names
    trans = summary["transitions"]["lams"]
    stars = [(_lam(t["lam"]), t["H_star"]["value"]) for t in trans]
    row = 1.0 / trans[0]["R_over_d"]
    # gravity against the lid keeps the zone open to deeper layers: H* grows with lam (up to
    # a saturation at large lam, where neighbours may differ by noise within one row)
    hs = [h for _, h in sorted(stars)]
    assert all(b > a - row for a, b in zip(hs, hs[1:])) and hs[-1] > hs[0] + 5 * row
    for t in trans:
        rows = [r["row"] for r in t["rows"]]
        lo, hi = t["H_star"]["interval"]
        assert lo <= t["H_star"]["value"] <= hi
        # the decay is sampled row by row: the rows around H* are consecutive
        near = [r for r in rows if abs(r / t["R_over_d"] - t["H_star"]["value"]) < 2.5 / t["R_over_d"]]
        assert near == list(range(near[0], near[-1] + 1)) and len(near) >= 3
        assert t["cost"]["bands_computed"] <= t["uniform_grid"]["bands_computed"]
    ax = fits["axial"]
    for name in ("alpha", "sigma"):
        lo, hi = ax["intervals"][name]
        assert math.isfinite(lo) and math.isfinite(hi) and lo < ax["params"][name] < hi
    hc = [v for _, v in sorted((_lam(k), v) for k, v in ax["params"]["H_c"].items())]
    assert all(b > a - row for a, b in zip(hc, hc[1:])) and hc[-1] > hc[0]   # grows with lam
    # the width law has its own logistic and a stated exclusion rule
    w = fits["width"]
    assert {"a_W", "b_W", "c_W", "beta"} <= set(w["params"])
    assert w["extra"]["kappa"] == 0.8 and "H/R <= kappa H_star" in w["extra"]["exclusion_rule"]
    return ax, w


def test_laws_fast_preset(tmp_path):
    out, summary, fits = _run(tmp_path, "preset=fast")
    ax, w = _check_protocol(out, summary, fits)
    assert 1.5 < ax["params"]["alpha"] < 6.0
    assert 0.3 < w["params"]["beta"] < 1.0


@pytest.mark.slow
def test_laws_paper_fidelity(tmp_path):
    """R/d = 100, the paper's grain size: at lam = 1 and a free surface the decay of
    Omega_H(0)/Omega spans >= 6 rows and >= 2 decades; alpha is near the paper's 2.8 and the
    width exponent near 2/3."""
    out, summary, fits = _run(tmp_path, "grid={H_over_R: [0.1, 0.2, 0.3, 0.4, 0.5], "
                              "lam: [0.01, 0.1, 1, 10, inf]}", "transitions.lam=[1, inf]")
    ax, w = _check_protocol(out, summary, fits)
    for key, per in ax["extra"]["per_lambda"].items():
        if per["source"] == "transitions":
            assert per["n_decaying"] >= 6 and per["decades"] >= 2.0, (key, per)
    lo, hi = ax["intervals"]["alpha"]
    assert lo < 3.5 and hi > 2.5, ax["intervals"]["alpha"]
    assert 0.5 < w["params"]["beta"] < 0.9
