"""`taichi-shear predict`: the shear zone at the top from the fitted laws, at once.

Without --simulate nothing heavier than numpy is imported (no taichi, no scipy of its own, no
matplotlib unless --plot). --simulate runs the model at the same point (taichi_shear.model) and
prints both side by side.
"""
from __future__ import annotations

import json

from .errors import UsageError

__all__ = ["add_predict_parser", "cmd_predict", "simulate_point"]

LEVELS = ("draft", "standard", "paper")


def add_predict_parser(sub):
    """Register the `predict` subcommand on the subparsers `sub`."""
    p = sub.add_parser("predict", allow_abbrev=False,
                       help="the shear zone at the top from the fitted laws (SI or lam), at "
                            "once; --simulate also runs the model there")
    d = p.add_argument_group("dimensionless point")
    d.add_argument("--H-over-R", dest="H_over_R", metavar="X", help="layer height H/R")
    d.add_argument("--lam", metavar="L", help="g~/P~ >= 0, or 'inf' (free surface)")
    s = p.add_argument_group("SI point (lam = density g 0.1 R / P)")
    s.add_argument("--H", metavar="M", help="depth of the layer (m)")
    s.add_argument("--R", metavar="M", help="radius of the turning disk or fault (m)")
    s.add_argument("--density", metavar="KG_M3", help="bulk density (kg/m^3)")
    s.add_argument("--d", metavar="M", help="grain size (m): gives R/d")
    p.add_argument("--g", metavar="G", help="gravity: m/s^2 or a body (earth, moon, mars, "
                   "ceres, bennu, ...) with SI inputs; g~ = g/g_earth with --H-over-R")
    p.add_argument("--P", metavar="P", help="lid pressure: Pa with SI inputs; P~ = P/P0 with "
                   "--H-over-R (0: free surface)")
    p.add_argument("--R-over-d", dest="R_over_d", metavar="N", help="grain size R/d (the laws "
                   "are fitted at 100)")
    p.add_argument("--confidence", default="0.95", metavar="C",
                   help="level of the intervals, in (0, 1) (default 0.95)")
    p.add_argument("--fits", metavar="DIR/fits.json", help="use another fit's constants")
    p.add_argument("--constants", default="model", choices=("model", "paper"),
                   help="model: the project's laws (default); paper: the paper's a, b, c, "
                        "beta, alpha")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--plot", metavar="FILE", help="draw omega(r)/Omega at the top to FILE (PNG)")
    p.add_argument("--simulate", nargs="?", const="draft", choices=LEVELS, metavar="LEVEL",
                   help="also run the model at this point (accuracy level, default draft), "
                        "at the given R/d or else the laws' own")
    p.set_defaults(func=cmd_predict)
    return p


def cmd_predict(args) -> int:
    from ..predict import ConstantsError, InputError, predict

    if args.plot is not None and not args.plot.lower().endswith(".png"):
        raise UsageError(f"--plot must be a file name ending in .png (got {args.plot!r})")
    try:
        pred = predict(H_over_R=args.H_over_R, lam=args.lam, g=args.g, P=args.P, H=args.H,
                       R=args.R, density=args.density, d=args.d, R_over_d=args.R_over_d,
                       confidence=args.confidence, fits=args.fits, constants=args.constants)
    except (InputError, ConstantsError) as err:
        raise UsageError(f"taichi-shear predict: {err}") from None
    sim = None
    if args.simulate is not None:
        sim = simulate_point(pred, args.simulate)
    if args.plot is not None:
        from ..predict.plot import draw_profile

        draw_profile(pred, args.plot, sim)
    if args.json:
        out = pred.to_json()
        if sim is not None:
            out["simulation"] = sim
        print(json.dumps(out, indent=1, allow_nan=False))
    else:
        print(pred.text())
        if sim is not None:
            print(side_by_side(pred, sim))
        if args.plot is not None:
            print(f"wrote {args.plot}")
    return 0


def simulate_point(pred, level: str) -> dict:
    """Run the model at the prediction's point: its observables with their errors.

    R/d is the user's (rounded to whole grains) or the laws' own; the material (P(mu_eff)) is
    the one the constants were fitted with where they record it, else the Case default.
    """
    from ..model.case import Case
    from ..model.simulate import simulate
    from ..predict.profile import compare, top_profile

    p = pred.point
    fitted = pred.constants.range.get("R_over_d") or 100
    rd = int(round(p.R_over_d)) if p.R_over_d is not None else int(fitted)
    material = (pred.constants.source.get("material")
                or pred.constants.source.get("borrowed_from", {}).get("material") or {})
    kw = {k: material[k] for k in ("distribution", "width", "radius") if k in material}
    try:
        case = Case(H_over_R=p.H_over_R, lam=p.lam, R_over_d=rd, accuracy=level, **kw)
    except ValueError as err:
        raise UsageError(f"taichi-shear predict: --simulate: {err}") from None
    res = simulate(case)
    est = lambda e: None if e is None else {"value": e.value, "stderr": e.stderr}  # noqa: E731
    out = {"accuracy": level, "R_over_d": rd, "replicas": case.replicas, "bands": case.bands,
           "seed": case.seed, "seconds": res.seconds,
           "R_H_over_R": est(res.R_H), "W_H_over_R": est(res.W_H),
           "Omega_H0": est(res.Omega_H0), "fraction_open": res.fractions["open"].value}
    r, om = top_profile(res)
    out["profile"] = {"r_over_R": r, "omega_over_Omega": om}
    if res.R_H is not None and res.W_H is not None and res.W_H.value > 0:
        out["erf_distance"] = compare(r, om, res.R_H.value, res.W_H.value, res.Omega_H0.value)
    return out


def side_by_side(pred, sim: dict) -> str:
    """The prediction and the simulation, one observable a row."""
    pct = f"{100 * pred.confidence:g} % interval"
    lines = ["", f"{'':18}{'predicted':>10} {pct:>22}    simulated ({sim['accuracy']}, "
                 f"R/d {sim['R_over_d']}, {sim['replicas']} x {sim['bands']} bands, "
                 f"{sim['seconds']:.1f} s)"]
    for name, label in (("R_H_over_R", "R_H/R"), ("W_H_over_R", "W_H/R"),
                        ("Omega_H0", "Omega_H(0)/Omega")):
        o, s = pred.observables.get(name), sim.get(name)
        left = (f"{o['value']:>10.4f} [{o['prediction_interval'][0]:.4f}, "
                f"{o['prediction_interval'][1]:.4f}]" if o is not None else f"{'-':>10} "
                f"{'':>18}")
        right = "-" if s is None else f"{s['value']:.4f}" + (
            f" +- {s['stderr']:.4f}" if s["stderr"] is not None else " (no error: 1 replica)")
        inside = ""
        if o is not None and s is not None:
            lo, hi = o["prediction_interval"]
            inside = "  (inside)" if lo <= s["value"] <= hi else "  (outside)"
        lines.append(f"{label:<18}{left}    {right}{inside}")
    if "erf_distance" in sim:
        dist = sim["erf_distance"]
        lines.append(f"top profile vs the erf form with the simulation's R_H, W_H: max "
                     f"|difference| {dist['max_abs']:.3f}, rms {dist['rms']:.3f} (units of Omega)")
    return "\n".join(lines)
