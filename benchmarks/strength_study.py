"""The choice of P(mu_eff), measured against the free-surface laws.

    python benchmarks/strength_study.py [--quick] [--stencil 32] [--R-over-d 100]
        [--move-cost grains] --out benchmarks/strength_study.json

The paper does not print the distribution of local strengths. With a free surface (lam = inf,
Case(H_over_R=H, g=1, P=0)) the paper's model should give the Fenistein-van Hecke law
1 - R_H/R = (H/R)^(5/2) and W_H/R ~ (H/R)^(2/3). For every configuration (family, width,
refresh radius xi, R/d) this script runs H/R in HEIGHTS and measures:

* f: weighted least squares of 1 - R_H/R = f (H/R)^(5/2), f free, weights 1/stderr^2 (stderr
  floored at 1e-3 R as in taichi_shear.study.laws); f_err is the 1-sigma error times
  max(1, sqrt(reduced chi^2)) (Birge ratio, as in taichi_shear.study.laws);
* rms_rel: RMS over heights of (y - f x^(5/2)) / (f x^(5/2)), the relative deviation of the data
  from the fitted curve;
* p: the free exponent, weighted straight-line fit of ln(1 - R_H/R) against ln(H/R)
  (sigma_ln = stderr / (1 - R_H/R)), with its Birge-scaled 1-sigma error;
* beta: the same log-log fit for W_H/R against H/R.

H/R is the lattice's own height round(H R/d)/(R/d) (equal to the nominal one on the grid used).

Every configuration runs at one grain size and lattice: by default the paper's R/d = 100 (R/d
is the grain size, i.e. physics, not a numerical knob), the 32-neighbour stencil (converged
for the fluctuating zone with chain-of-grains move costs, benchmarks/convergence.md) and
the package's move costs ("grains").

Stages: (1) the families and widths at xi = 0; (2) xi = 1, 2 for the two best by SCORE;
(2b) further widths of the best family at its best xi; (3) the winner with another seed, and
with the older endpoint move costs (what the convention alone changes). --quick: fewer bands,
stage 1 only for a subset (a smoke test, not for the table).

SCORE = |f - 1| + |p - 5/2| / (5/2) + |beta - 2/3| / (2/3) + rms_rel: the sum of relative
distances from the three laws plus the curve's misfit (smaller is better).
"""
from __future__ import annotations

import argparse
import datetime
import json
import math
import platform
import sys
import time

import numpy as np

HEIGHTS = (0.1, 0.2, 0.3, 0.4, 0.5, 0.6)
FLOOR = 1e-3
STAGE1 = (
    ("uniform", 0.1), ("uniform", 0.3), ("uniform", 0.5), ("uniform", 0.8),
    ("normal", 0.1), ("normal", 0.2), ("normal", 0.4),
)
RADII = (1, 2)
#: Stage 2b: further widths of the best family at the best xi (brackets the optimum).
REFINE = {"uniform": (0.05, 0.2), "normal": (0.05, 0.15)}


def _wls_line(x, y, sig):
    """Weighted fit y = A + B x; returns (A, B, errA, errB, chi2_red) with Birge-scaled errors."""
    w = 1.0 / sig ** 2
    X = np.stack([np.ones_like(x), x], axis=1)
    cov = np.linalg.inv(X.T @ (X * w[:, None]))
    coef = cov @ (X.T @ (w * y))
    res = (y - X @ coef) / sig
    dof = max(1, len(x) - 2)
    chi2 = float(res @ res) / dof
    scale = math.sqrt(max(1.0, chi2))
    return coef[0], coef[1], math.sqrt(cov[0, 0]) * scale, math.sqrt(cov[1, 1]) * scale, chi2


def analyse(rows):
    """rows: list of dicts with H, R_H, R_H_err, W_H, W_H_err (open cases only)."""
    H = np.array([r["H"] for r in rows])
    y = 1.0 - np.array([r["R_H"] for r in rows])
    sy = np.maximum(FLOOR, np.array([r["R_H_err"] for r in rows]))
    W = np.array([r["W_H"] for r in rows])
    sW = np.maximum(FLOOR, np.array([r["W_H_err"] for r in rows]))
    x = H ** 2.5
    w = 1.0 / sy ** 2
    f = float(np.sum(w * x * y) / np.sum(w * x * x))
    chi2 = float(np.sum(w * (y - f * x) ** 2)) / max(1, len(H) - 1)
    f_err = math.sqrt(1.0 / np.sum(w * x * x)) * math.sqrt(max(1.0, chi2))
    rms_rel = float(np.sqrt(np.mean(((y - f * x) / (f * x)) ** 2)))
    ok = y > 0
    lnA, p, _, p_err, p_chi2 = _wls_line(np.log(H[ok]), np.log(y[ok]), sy[ok] / y[ok])
    lnk, beta, _, beta_err, b_chi2 = _wls_line(np.log(H), np.log(W), sW / W)
    out = {"f": f, "f_err": f_err, "f_chi2_red": chi2, "rms_rel": rms_rel,
           "p": float(p), "p_err": float(p_err), "p_prefactor": float(math.exp(lnA)),
           "p_chi2_red": float(p_chi2),
           "beta": float(beta), "beta_err": float(beta_err), "k": float(math.exp(lnk)),
           "beta_chi2_red": float(b_chi2)}
    out["score"] = (abs(f - 1) + abs(p - 2.5) / 2.5 + abs(beta - 2 / 3) / (2 / 3) + rms_rel)
    return out


def run_config(distribution, width, radius, R_over_d, bands, burn_in, replicas, seed,
               stencil=32, move_cost="grains"):
    from taichi_shear import Case, simulate

    rows, t0 = [], time.perf_counter()
    for H in HEIGHTS:
        case = Case(H_over_R=H, g=1, P=0, R_over_d=R_over_d, stencil=stencil,
                    move_cost=move_cost,
                    distribution=distribution, width=width, radius=radius,
                    replicas=replicas, bands=bands, burn_in=burn_in, seed=seed,
                    accumulate=("omega",))
        res = simulate(case)
        H_lat = case.lattice().n_h - 1
        H_lat = H_lat / R_over_d
        fo = res.fractions["open"].value
        if res.R_H is None or res.W_H is None or fo < 0.5:
            print(f"  H/R={H}: not open (fraction {fo:.2f}), dropped", file=sys.stderr)
            continue
        rows.append({"H": H_lat, "R_H": res.R_H.value, "R_H_err": res.R_H.stderr or 0.0,
                     "W_H": res.W_H.value, "W_H_err": res.W_H.stderr or 0.0,
                     "fraction_open": fo, "seconds": res.seconds})
    seconds = time.perf_counter() - t0
    cfg = {"distribution": distribution, "width": width, "radius": radius,
           "R_over_d": R_over_d, "stencil": stencil, "move_cost": move_cost,
           "replicas": replicas, "bands": bands,
           "burn_in": burn_in, "seed": seed, "seconds": seconds, "cases": rows}
    cfg.update(analyse(rows))
    print(f"{distribution:8s} w={width:<4g} xi={radius} R/d={R_over_d} {move_cost}: "
          f"f={cfg['f']:.3f}±"
          f"{cfg['f_err']:.3f} p={cfg['p']:.2f}±{cfg['p_err']:.2f} rms={cfg['rms_rel']:.3f} "
          f"beta={cfg['beta']:.2f}±{cfg['beta_err']:.2f} score={cfg['score']:.3f} "
          f"({seconds:.1f} s)", file=sys.stderr)
    return cfg


def narrow_reference():
    """The continuum narrow band (no fluctuations), fitted like the others (R_H only)."""
    from taichi_shear.model.narrow.band import narrow_band

    t0 = time.perf_counter()
    H = np.array(HEIGHTS)
    y = np.array([1.0 - narrow_band(h, math.inf).R_H_over_R for h in HEIGHTS])
    x = H ** 2.5
    f = float(np.sum(x * y) / np.sum(x * x))
    rms_rel = float(np.sqrt(np.mean(((y - f * x) / (f * x)) ** 2)))
    _, p, _, _, _ = _wls_line(np.log(H), np.log(y), np.full_like(H, 1e-6))
    return {"distribution": "narrow (continuum)", "width": 0.0, "radius": 0, "R_over_d": None,
            "f": f, "f_err": 0.0, "rms_rel": rms_rel, "p": float(p), "p_err": 0.0,
            "beta": None, "beta_err": None, "score": None,
            "seconds": time.perf_counter() - t0,
            "cases": [{"H": float(h), "R_H": float(1 - v)} for h, v in zip(H, y)]}


def table(configs):
    lines = ["| family | width | xi | R/d | move cost | seed | f ± err | free exponent | "
             "RMS rel. dev. | beta ± err | score | seconds |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for c in configs:
        beta = "–" if c["beta"] is None else f"{c['beta']:.3f} ± {c['beta_err']:.3f}"
        score = "–" if c["score"] is None else f"{c['score']:.3f}"
        lines.append(f"| {c['distribution']} | {c['width']:g} | {c['radius']:g} | "
                     f"{c['R_over_d'] or '∞'} | {c.get('move_cost', '–')} | "
                     f"{c.get('seed', '–')} | "
                     f"{c['f']:.3f} ± {c['f_err']:.3f} | {c['p']:.2f} ± {c['p_err']:.2f} | "
                     f"{c['rms_rel']:.3f} | {beta} | {score} | {c['seconds']:.1f} |")
    return "\n".join(lines)


def compare(args, run, t0):
    """Each configuration at every seed; mean score and its seed-to-seed spread."""
    configs, ranking = [], []
    for spec in args.compare:
        d, w, xi = spec.split(":")
        runs = [run(d, float(w), float(xi), seed=seed) for seed in args.seeds]
        configs += runs
        scores = np.array([r["score"] for r in runs])
        mean = {k: float(np.mean([r[k] for r in runs])) for k in ("f", "p", "beta", "rms_rel")}
        ranking.append({"distribution": d, "width": float(w), "radius": float(xi),
                        "seeds": args.seeds, "score_mean": float(scores.mean()),
                        "score_sd": float(scores.std(ddof=1)) if len(scores) > 1 else None,
                        **{k + "_mean": v for k, v in mean.items()}})
    ranking.sort(key=lambda r: r["score_mean"])
    lines = ["| family | width | xi | mean f | mean free exponent | mean beta | mean RMS rel. dev. "
             "| score mean ± sd (seeds) |", "|---|---|---|---|---|---|---|---|"]
    for r in ranking:
        lines.append(f"| {r['distribution']} | {r['width']:g} | {r['radius']:g} | {r['f_mean']:.3f} | "
                     f"{r['p_mean']:.2f} | {r['beta_mean']:.3f} | {r['rms_rel_mean']:.3f} | "
                     f"{r['score_mean']:.3f} ± {r['score_sd']:.3f} ({len(r['seeds'])}) |")
    print(table(configs))
    print()
    print("\n".join(lines))
    if args.out:
        with open(args.out, "w") as fh:
            json.dump({"command": "python benchmarks/strength_study.py --compare "
                       + " ".join(args.compare) + " --seeds " + " ".join(map(str, args.seeds))
                       + f" --stencil {args.stencil} --R-over-d {args.R_over_d} --move-cost "
                       f"{args.move_cost} --bands {args.bands} --replicas {args.replicas} "
                       f"--out {args.out}",
                       "date": datetime.datetime.now().isoformat(timespec="seconds"),
                       "platform": platform.platform(), "python": sys.version.split()[0],
                       "heights": HEIGHTS, "total_seconds": time.perf_counter() - t0,
                       "best": ranking[0], "ranking": ranking, "configs": configs}, fh, indent=1)
    return 0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="smoke test: fewer bands and configs")
    ap.add_argument("--out", default=None, help="JSON output path")
    ap.add_argument("--seed", type=int, default=5)
    ap.add_argument("--stencil", type=int, default=32)
    ap.add_argument("--R-over-d", type=int, default=100, help="grain size R/d (physics)")
    ap.add_argument("--move-cost", choices=("grains", "endpoints"), default="grains")
    ap.add_argument("--bands", type=int, default=800, help="bands per replica (default 800)")
    ap.add_argument("--replicas", type=int, default=8)
    ap.add_argument("--compare", nargs="+", metavar="FAMILY:WIDTH:XI",
                    help="instead of the staged search: run these configurations at every "
                         "--seeds and rank them by their mean score (the search's single-seed "
                         "ranking is noisy)")
    ap.add_argument("--seeds", type=int, nargs="+", default=[5, 6, 7])
    args = ap.parse_args(argv)
    from taichi_shear.model.engine.runtime import init_taichi

    init_taichi("cpu")
    if args.quick:
        bands, burn_in, replicas = 200, 50, 4
        stage1 = STAGE1[1:3] + STAGE1[5:6]
    else:
        bands, burn_in, replicas = args.bands, 200, args.replicas
        stage1 = STAGE1
    Rd, st, mc = args.R_over_d, args.stencil, args.move_cost

    def run(d, w, xi, seed=args.seed, move_cost=mc):
        return run_config(d, w, xi, Rd, bands, burn_in, replicas, seed, st, move_cost)

    t0 = time.perf_counter()
    if args.compare:
        return compare(args, run, t0)
    configs = [run(d, w, 0) for d, w in stage1]
    best = sorted(configs, key=lambda c: c["score"])[:2]
    if not args.quick:
        for b in best:
            for xi in RADII:
                configs.append(run(b["distribution"], b["width"], xi))
    top = min(configs, key=lambda c: c["score"])
    if not args.quick:
        done = {(c["distribution"], c["width"], c["radius"]) for c in configs}
        for w in REFINE[top["distribution"]]:
            if (top["distribution"], w, top["radius"]) not in done:
                configs.append(run(top["distribution"], w, top["radius"]))
        top = min(configs, key=lambda c: c["score"])
        configs.append(run(top["distribution"], top["width"], top["radius"], seed=args.seed + 1))
        other = "endpoints" if mc == "grains" else "grains"
        configs.append(run(top["distribution"], top["width"], top["radius"], move_cost=other))
    configs.append(narrow_reference())
    out = {"command": "python benchmarks/strength_study.py" + (" --quick" if args.quick else "")
           + f" --stencil {st} --R-over-d {Rd} --move-cost {mc}"
           + ("" if args.quick else f" --bands {bands} --replicas {replicas}")
           + (f" --out {args.out}" if args.out else ""),
           "date": datetime.datetime.now().isoformat(timespec="seconds"),
           "platform": platform.platform(), "python": sys.version.split()[0],
           "heights": HEIGHTS, "stderr_floor": FLOOR, "total_seconds": time.perf_counter() - t0,
           "best": {k: top[k] for k in ("distribution", "width", "radius", "R_over_d", "stencil",
                                        "move_cost")},
           "configs": configs}
    print(table(configs))
    if args.out:
        with open(args.out, "w") as fh:
            json.dump(out, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
