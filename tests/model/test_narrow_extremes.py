"""The narrow solver on its whole domain: thin layers, extreme lam, the command line."""
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from taichi_shear.cli import main
from taichi_shear.results import load_case
from conftest import interrupt_case

from helpers import RESUME, TINY, assert_same_results, one_line, snapshot, tiny, write  # noqa: F401

pytestmark = pytest.mark.usefixtures("taichi_cpu")


# --- the narrow solver at extreme inputs -------------------------------------------------
@pytest.mark.parametrize("H, lam", [(1e-9, 1e300), (1e-300, 0.0), (1e-6, 1e3), (1e-12, math.inf),
                                    (3e-6, 1e-300), (9.9e-6, 1.0)])
def test_narrow_band_of_a_thin_layer_is_finite(H, lam):
    from taichi_shear import narrow_band

    band = narrow_band(H, lam)
    assert band.kind == "open" and 0.0 < band.R_H_over_R <= 1.0
    assert math.isfinite(band.dissipation) and np.isfinite(band.profile).all()
    assert tuple(band.profile[0]) == (1.0, 0.0) and band.profile[-1][1] == H


def test_thin_layer_limit_joins_the_shooting_solution():
    """Just above the switch (H/R = 1e-5) the shooting solver's band and the thin-layer limit
    agree far below every digit reported."""
    from taichi_shear.model.narrow import band as narrow

    for lam in (0.0, 1.0, 1e3, math.inf):
        H = 2e-5
        shot = narrow._solve(H, lam)[0]
        thin = narrow._thin_open(H, lam)
        assert shot.kind == "open"
        assert abs(shot.R_H_over_R - thin.R_H_over_R) < 1e-13     # the shots resolve ~1e-14
        assert thin.dissipation == pytest.approx(shot.dissipation, rel=1e-9)


def test_cli_narrow_at_extreme_inputs(capsys):
    assert main(["narrow", "--H-over-R", "1e-9", "--lam", "1e300", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["kind"] == "open" and math.isfinite(out["dissipation"])
    assert main(["narrow", "--H-over-R", "11", "--lam", "1"]) == 2
    assert "(0, 10]" in one_line(capsys.readouterr().err)


