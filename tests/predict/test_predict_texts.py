"""`taichi-shear predict --simulate` as text: one row per observable with the prediction, its
interval and the simulation, marked inside or outside the interval by the printed numbers;
the erf comparison only where the simulation has an open zone. R/d 16: a short run."""
import re

import pytest

from taichi_shear.cli import main
from taichi_shear.predict import predict

pytestmark = pytest.mark.usefixtures("taichi_cpu")

NUM = r"(-?\d+\.\d{4})"


def rows(text):
    """{label: line} of the side-by-side table (the lines after the blank one)."""
    table = text.split("\n\n", 1)[1].splitlines()
    assert "predicted" in table[0] and "simulated (draft, R/d 16, " in table[0]
    return {line.split()[0]: line for line in table[1:] if line.split()[0] in
            ("R_H/R", "W_H/R", "Omega_H(0)/Omega", "top")}


def test_an_open_zone_side_by_side(capsys):
    assert main(["predict", "--H-over-R", "0.3", "--lam", "1", "--R-over-d", "16",
                 "--simulate"]) == 0
    out = capsys.readouterr().out
    pred = predict(H_over_R="0.3", lam="1", R_over_d="16")
    assert out.startswith(pred.text() + "\n")
    table = rows(out)
    for label, name in (("R_H/R", "R_H_over_R"), ("W_H/R", "W_H_over_R"),
                        ("Omega_H(0)/Omega", "Omega_H0")):
        o = pred.observables[name]
        m = re.fullmatch(rf"\S+\s+{NUM} \[{NUM}, {NUM}\]\s+{NUM} \+- {NUM}  \((inside|outside)\)",
                         table[label])
        assert m, table[label]
        value, lo, hi, sim = (float(m.group(i)) for i in (1, 2, 3, 4))
        assert value == pytest.approx(o["value"], abs=5e-5)
        assert (lo, hi) == pytest.approx(tuple(o["prediction_interval"]), abs=5e-5)
        # the mark is the simulation against the interval (away from its ends: the rounding)
        if lo + 1e-4 < sim < hi - 1e-4:
            assert m.group(6) == "inside", table[label]
        elif sim < lo - 1e-4 or sim > hi + 1e-4:
            assert m.group(6) == "outside", table[label]
    assert re.fullmatch(r"top profile vs the erf form with the simulation's R_H, W_H: max "
                        r"\|difference\| \d\.\d{3}, rms \d\.\d{3} \(units of Omega\)", table["top"])


def test_a_closed_zone_has_no_row_values_and_no_erf_comparison(capsys):
    assert main(["predict", "--H-over-R", "2", "--lam", "1", "--R-over-d", "16",
                 "--simulate"]) == 0
    table = rows(capsys.readouterr().out)
    assert table["R_H/R"].split() == ["R_H/R", "-", "-"]
    assert table["W_H/R"].split() == ["W_H/R", "-", "-"]
    assert "top" not in table
    assert re.search(rf"{NUM} \[{NUM}, {NUM}\]\s+0\.0000 \+- 0\.0000  \((inside|outside)\)$",
                     table["Omega_H(0)/Omega"])
