"""`taichi-shear predict`: bad input in one line with exit 2, the --json shape, the range
warnings, the grain-size hook, --plot and --simulate."""
import json
import math
import subprocess
import sys

import pytest

import taichi_shear.predict
from taichi_shear.cli import main
from taichi_shear.predict import predict
from taichi_shear.predict.grain import grain_size_adjustment as grain_fn

SI_MOON = ["--H", "0.04", "--R", "0.1", "--g", "moon", "--P", "50", "--density", "1500"]


@pytest.mark.parametrize("argv, flag", [
    (["--H", "0", "--R", "0.1", "--g", "moon", "--P", "50", "--density", "1500"], "--H"),
    (["--H", "-0.1", "--R", "0.1", "--g", "moon", "--P", "50", "--density", "1500"], "--H"),
    (["--H", "0.1", "--R", "0", "--g", "moon", "--P", "50", "--density", "1500"], "--R"),
    (["--H", "0.1", "--R", "0.1", "--g", "moon", "--P", "50", "--density", "-3"], "--density"),
    (["--H", "0.1", "--R", "0.1", "--g", "moon", "--P", "-1", "--density", "1500"], "--P"),
    (["--H", "0.1", "--R", "0.1", "--g", "pluto", "--P", "5", "--density", "1500"], "--g"),
    (["--H-over-R", "0.4", "--lam", "1", "--g", "1", "--P", "1"], "--lam"),
    (["--H-over-R", "0.4", "--lam", "1", "--R", "0.1"], "--H-over-R"),
    (["--H-over-R", "0.4", "--lam", "nan"], "--lam"),
    (["--H-over-R", "0.4", "--lam", "1", "--confidence", "1.5"], "--confidence"),
    (["--H-over-R", "0.4", "--lam", "1", "--R-over-d", "-5"], "--R-over-d"),
    (["--H-over-R", "0.4", "--lam", "1", "--constants", "book"], "--constants"),
    (["--H-over-R", "0.4", "--lam", "1", "--simulate", "fast"], "--simulate"),
    (["--H-over-R", "0.4", "--lam", "1", "--plot", "out.txt"], "--plot"),
])
def test_bad_input_is_one_line_and_exit_2(argv, flag, capsys):
    assert main(["predict", *argv]) == 2
    out = capsys.readouterr()
    assert out.out == ""
    lines = out.err.strip().splitlines()
    assert len(lines) == 1 and flag in lines[0] and "Traceback" not in out.err


def test_an_unreadable_fits_file_is_one_line(tmp_path, capsys):
    bad = tmp_path / "fits.json"
    bad.write_text("{broken")
    assert main(["predict", "--H-over-R", "0.4", "--lam", "1", "--fits", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--fits" in err[0]
    assert main(["predict", "--H-over-R", "0.4", "--lam", "1", "--fits",
                 str(tmp_path / "none.json")]) == 2
    assert "--fits" in capsys.readouterr().err


def test_json_shape(capsys):
    assert main(["predict", *SI_MOON, "--d", "1e-3", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    for key in ("inputs", "lam", "H_over_R", "kind", "R_H_over_R", "W_H_over_R", "Omega_H0",
                "warnings", "SI", "chance_open", "profile"):
        assert key in d
    assert d["kind"] == "open"
    for name in ("R_H_over_R", "W_H_over_R", "Omega_H0"):
        lo, hi = d[name]["interval"]
        assert lo <= d[name]["value"] <= hi
    assert d["lam"] == pytest.approx(1500 * 1.62 * 0.01 / 50)
    assert d["H_over_R"] == pytest.approx(0.4)
    assert d["SI"]["R_H_m"]["value"] == pytest.approx(0.1 * d["R_H_over_R"]["value"])
    assert d["SI"]["P0_Pa"] == pytest.approx(1500 * 9.80665 * 0.01)
    assert d["R_over_d"] == pytest.approx(100)
    assert d["inputs"] == {"H": 0.04, "R": 0.1, "g": "moon", "P": 50.0, "density": 1500.0,
                           "d": pytest.approx(1e-3)}
    # a free surface: lam = inf, written as "inf"
    assert main(["predict", "--H-over-R", "0.3", "--lam", "inf", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["lam"] == "inf" and d["warnings"] == []


def test_api_and_cli_agree_and_the_module_is_callable(capsys):
    assert main(["predict", "--H-over-R", "0.45", "--lam", "0.3", "--json"]) == 0
    cli = json.loads(capsys.readouterr().out)
    api = taichi_shear.predict(H_over_R=0.45, lam=0.3).to_json()
    assert cli["R_H_over_R"] == api["R_H_over_R"]
    assert predict(H_over_R=0.45, lam=0.3).to_json()["Omega_H0"] == api["Omega_H0"]
    # P = 0 is lam = inf
    assert predict(H=0.03, R=0.1, g="mars", P=0, density=1700).point.lam == math.inf


@pytest.mark.parametrize("kwargs, needle", [
    (dict(H_over_R=0.3, lam=0.001), "outside the fitted range [0.01, inf]"),
    (dict(H_over_R=0.05, lam=1), "H/R = 0.05 is outside the fitted range"),
    (dict(H_over_R=1.5, lam=1), "H/R = 1.5 is outside the fitted range"),
    (dict(H_over_R=0.6, lam=1), "the width law is fitted only up to"),
    (dict(H_over_R=0.62, lam=1), "near the transition"),
])
def test_range_warnings(kwargs, needle):
    p = predict(**kwargs)
    assert any(needle in w for w in p.warnings), p.warnings


def test_no_warning_inside_the_range():
    assert predict(H_over_R=0.3, lam=1).warnings == []
    assert predict(H_over_R=0.3, lam=1, R_over_d=100).warnings == []


def test_a_closed_zone_has_no_surface_zone():
    p = predict(H_over_R=0.9, lam=1)
    assert p.kind == "closed"
    assert p.observables["R_H_over_R"] is None and p.observables["W_H_over_R"] is None
    assert p.observables["Omega_H0"]["value"] < 1e-3
    assert p.to_json()["profile"] is None


def test_grain_hook_keeps_its_contract(monkeypatch):
    # predict calls grain_size_adjustment(R/d, observables, fitted R/d) whenever R/d is
    # given, and shows what it returns
    obs = predict(H_over_R=0.3, lam=1).observables
    adjusted, warnings = grain_fn(100, obs, 100)
    assert adjusted == obs and adjusted is not obs and warnings == []
    calls = []

    def hook(R_over_d, observables, fitted):
        calls.append((R_over_d, fitted))
        out = dict(observables)
        out["W_H_over_R"] = dict(out["W_H_over_R"], value=0.5)
        return out, ["from the hook"]

    monkeypatch.setattr(sys.modules["taichi_shear.predict.grain"], "grain_size_adjustment", hook)
    p = predict(H_over_R=0.3, lam=1, R_over_d=250)
    assert calls == [(250.0, 100)]
    assert p.observables["W_H_over_R"]["value"] == 0.5 and "from the hook" in p.warnings
    assert predict(H_over_R=0.3, lam=1).warnings == [] and len(calls) == 1


def test_kind_follows_the_open_share():
    # across the transition at lam = 1 the answer turns from open to closed where
    # Omega_H(0)/Omega crosses 1/2
    kinds = [(h, predict(H_over_R=h, lam=1)) for h in (0.55, 0.6, 0.63, 0.66, 0.7)]
    for h, p in kinds:
        assert (p.kind == "open") == (p.observables["Omega_H0"]["value"] >= 0.5)
    assert kinds[0][1].kind == "open" and kinds[-1][1].kind == "closed"


def test_plot_writes_a_png(tmp_path, capsys):
    out = tmp_path / "moon.png"
    assert main(["predict", *SI_MOON, "--plot", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert f"wrote {out}" in capsys.readouterr().out


def test_predict_imports_neither_taichi_nor_matplotlib_nor_scipy():
    # the fast path: the command answers from numpy and the shipped JSON alone
    code = ("import sys; from taichi_shear.cli import main; "
            "main(['predict', '--H-over-R', '0.4', '--lam', '1']); "
            "print('taichi' in sys.modules, 'matplotlib' in sys.modules, 'scipy' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip().splitlines()[-1] == "False False False"


@pytest.mark.usefixtures("taichi_cpu")
def test_simulate_prints_both(capsys, monkeypatch):
    # R/d 30 keeps the run short; the grain-size dependence is not what is tested here
    monkeypatch.setattr(sys.modules["taichi_shear.predict.grain"], "grain_size_adjustment",
                        lambda R_over_d, obs, fitted: (obs, []))
    assert main(["predict", "--H-over-R", "0.3", "--lam", "1", "--R-over-d", "30",
                 "--simulate", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    sim = d["simulation"]
    assert sim["accuracy"] == "draft" and sim["R_over_d"] == 30
    assert 0.8 < sim["R_H_over_R"]["value"] < 1.0 and sim["R_H_over_R"]["stderr"] > 0
    assert sim["Omega_H0"]["value"] == pytest.approx(1.0)
    # the law and the model agree on an open zone far from the transition (R/d 30 is
    # another grain size: within a few grains)
    assert abs(sim["R_H_over_R"]["value"] - d["R_H_over_R"]["value"]) < 0.1
