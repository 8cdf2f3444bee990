"""What a figure draws, read back from the figure itself (its meshes and lines), against the
numbers it was given: the picture's size and colours say nothing of whether the right data
is drawn where its axes say."""
import math

import numpy as np
import pytest

from taichi_shear import renders

LAMS = [0.01, 0.1, 1.0, 10.0, 100.0]
GS = [0.01, 1.0, 100.0]
HS = [0.2, 0.4, 0.6]


def _H_star(lam):
    return 0.4 + 0.08 * math.log10(lam)


@pytest.fixture()
def drawn_figures(monkeypatch):
    """Every matplotlib figure saved while the fixture is active, in order."""
    from matplotlib.figure import Figure

    saved = []
    real = Figure.savefig

    def savefig(self, *args, **kwargs):
        saved.append(self)
        return real(self, *args, **kwargs)
    monkeypatch.setattr(Figure, "savefig", savefig)
    return saved


def _fig3_summary():
    # each case's numbers distinct, so that a value drawn in the wrong cell shows
    cases = []
    for j, g in enumerate(GS):
        for i, h in enumerate(HS):
            cases.append({"H_over_R": h, "g": g, "P": 1.0, "lam": g,
                          "fraction_open": float(h < _H_star(g)),
                          "R_H_over_R": {"value": 0.5 + 0.1 * i + 0.01 * j, "stderr": 0.01},
                          "W_H_over_R": {"value": 0.05 + 0.02 * i + 0.003 * j, "stderr": 0.01},
                          "Omega_H0": {"value": 0.9 - 0.2 * i - 0.05 * j, "stderr": 0.0}})
    transitions = {"lams": [{"lam": lam, "H_star": {"value": _H_star(lam)}} for lam in LAMS]}
    return {"scenario": "s", "model": "fluctuating", "cases": cases, "transitions": transitions}


def test_fig3_draws_each_case_in_its_cell_and_the_thresholds_from_lam(tmp_path, drawn_figures):
    """Fig. 3's three maps hold R_H, W_H and 1 - Omega_H(0) of the case at (g~, H/R) in that
    cell (rows H/R, columns g~, both ascending), and the dashed line is H*(lam = g~/P~) of the
    refined transitions, the dotted ones the same under the other lids."""
    from taichi_shear.renders.phase import FIG3_OTHER_LIDS

    summary = _fig3_summary()
    sel = renders._FIGS["fig3"][0]([], summary)
    renders._FIGS["fig3"][1](sel, tmp_path)
    (fig,) = drawn_figures
    maps = [ax for ax in fig.axes if ax.collections and ax.get_label() != "<colorbar>"]
    assert len(maps) == 3
    by_cell = {(c["H_over_R"], c["g"]): c for c in summary["cases"]}
    for ax, key in zip(maps, ("R_H_over_R", "W_H_over_R", "Omega_H0")):
        mesh = ax.collections[0]
        data = np.asarray(mesh.get_array()).reshape(len(HS), len(GS))
        want = np.array([[by_cell[(h, g)][key]["value"] for g in GS] for h in HS])
        if key == "Omega_H0":
            want = 1.0 - want
        np.testing.assert_allclose(data, want, rtol=0, atol=1e-12, err_msg=key)
        # the cells' edges bracket their centres: H/R up the y axis, g~ along the log x axis
        corners = mesh.get_coordinates()
        xs, ys = corners[0, :, 0], corners[:, 0, 1]
        assert all(a < g < b for a, g, b in zip(xs, GS, xs[1:])) and ax.get_xscale() == "log"
        assert all(a < h < b for a, h, b in zip(ys, HS, ys[1:]))
        lines = {ln.get_linestyle(): ln for ln in ax.get_lines()}
        dashed = [ln for ln in ax.get_lines() if ln.get_linestyle() == "--"]
        dotted = [ln for ln in ax.get_lines() if ln.get_linestyle() == ":"]
        assert len(dashed) == 1 and len(dotted) == len(FIG3_OTHER_LIDS), lines
        g, H = dashed[0].get_data()
        np.testing.assert_allclose(H, [_H_star(x) for x in g], atol=1e-9)
        for line, f in zip(dotted, FIG3_OTHER_LIDS):
            g, H = line.get_data()
            np.testing.assert_allclose(H, [_H_star(x / f) for x in g], atol=1e-9)
            assert min(g / f) >= min(LAMS) * (1 - 1e-9) and max(g / f) <= max(LAMS) * (1 + 1e-9)
