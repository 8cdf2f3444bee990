"""The three laws measured the paper's way, end to end: `taichi-shear run scenarios/laws.yaml`
runs the grid, refines each lam's transition to one row, fits the laws and draws Figs. 4c-f.

CI runs the fast preset (R/d = 30: coarser grains, so other numbers; it checks the protocol and
the physics' direction); `pytest -m slow` runs it at the paper's R/d = 100 on two lam, where
the criterion for the axial law (six decaying rows per lam over two decades) applies.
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


# The fast preset measured on seeds 6 (the scenario's, which this test runs), 1 and 2
# (`taichi-shear run scenarios/laws.yaml --set preset=fast --set sampling.seed=S`):
# parameter: value on seed 6 [its 95 % interval]; values on seeds 1, 2; interval widths
#   alpha   2.520 [1.912, 3.129]; 3.160, 3.088; widths 1.22, 2.51, 2.43
#   beta    0.646 [0.597, 0.695]; 0.648, 0.632; widths 0.098, 0.094, 0.085
#   a       2.815 [1.972, 3.659]; 2.768, 2.657; widths 1.69, 1.28, 0.93
#   b      -1.821 [-2.654, -0.987]; -1.770, -1.688; widths 1.67, 1.26, 0.92
#   c       1.521 [0.588, 2.454]; 1.225, 1.158; widths 1.87, 1.91, 1.75
# Each value must lie within the seeds' range widened by a quarter of seed 6's half-width,
# inside its own interval, and the interval's width within half the narrowest and twice the
# widest measured.
FAST = {  # name: (law, lowest, highest value over the seeds, narrowest, widest interval)
    "alpha": ("axial", 2.520, 3.160, 1.22, 2.51),
    "beta": ("width", 0.632, 0.648, 0.085, 0.098),
    "a": ("position", 2.657, 2.815, 0.93, 1.69),
    "b": ("position", -1.821, -1.688, 0.92, 1.67),
    "c": ("position", 1.158, 1.521, 1.75, 1.91),
}


def test_laws_fast_preset(tmp_path):
    out, summary, fits = _run(tmp_path, "preset=fast")
    _check_protocol(out, summary, fits)
    for name, (law, lowest, highest, narrowest, widest) in FAST.items():
        value = fits[law]["params"][name]
        lo, hi = fits[law]["intervals"][name]
        slack = (hi - lo) / 8               # a quarter of the half-width
        assert lowest - slack <= value <= highest + slack, (name, value, lowest, highest)
        assert lo < value < hi, (name, lo, value, hi)
        assert narrowest / 2 <= hi - lo <= 2 * widest, (name, lo, hi)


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
