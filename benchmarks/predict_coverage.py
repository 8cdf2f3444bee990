"""Coverage of predict's intervals on held-out simulations.

For points (H/R, lam) that no laws run fitted (lam between the fitted ones, several seeds), run
the model and count how often predict's interval holds the simulated value of R_H/R, W_H/R and
Omega_H(0)/Omega: the coverage, for the fit's interval alone (delta method over the
covariance) and for the prediction interval (plus the laws' residual scatter, laws.py), at the
stated confidence. Also measures how close each simulated top profile is to the error-function
form (profile.py).

Points, per lam: open heights H/R in OPEN_HEIGHTS up to the width law's range kappa H*(lam),
and the heights where law 3 predicts Omega_H(0)/Omega = 0.9, 0.5, 0.1, 0.01 (rounded to a
lattice row: the prediction is made at the lattice's own height). An observable is scored
where the law applies: R_H where the zone is predicted and simulated open (>= 1/2 of the bands
reach the top), W_H at those points with H <= kappa H*, Omega_H(0) everywhere.

Usage (resumable: each case is kept in --cache as it finishes; rerun to continue):

    nice -n 10 python benchmarks/predict_coverage.py            # R/d 100, shipped laws
    python benchmarks/predict_coverage.py --fits DIR/fits.json --R-over-d 50 \\
        --json benchmarks/grain_coverage_50.json --md benchmarks/grain_coverage_50.md

The record (--json, --md) is dated and carries the commit. R/d is passed to predict, so at
another grain size predict's grain-size adjustment (taichi_shear/predict/grain.py) is part of
what is checked; the simulations use the material the constants were fitted with (their
provenance), and a cached case of another material is computed again.
"""
from __future__ import annotations

import argparse
import datetime
import json
import os
import subprocess
import sys
import time

LAMS = (0.02, 0.06, 0.2, 0.5, 2.0, 6.0, 30.0)
OPEN_HEIGHTS = (0.125, 0.275, 0.425, 0.575)
OMEGA_TARGETS = (0.9, 0.5, 0.1, 0.01)
SEEDS = (11, 12, 13)
OBSERVABLES = ("R_H_over_R", "W_H_over_R", "Omega_H0")


def height_for_omega(c, lam, target):
    """H/R where law 3 gives Omega_H(0)/Omega = target: H_c + sigma (-ln target)^(1/alpha)/f."""
    from taichi_shear.predict import laws

    f, _ = laws.logistic(lam, *[c.position["params"][k] for k in ("a", "b", "c")])
    hc, _, _ = laws.table_value(c.axial["H_c"], lam)
    a, s = c.axial["params"]["alpha"], c.axial["params"]["sigma"]
    import math

    return hc + s * (-math.log(target)) ** (1.0 / a) / f


def design(c, R_over_d, lams=LAMS, open_heights=OPEN_HEIGHTS, targets=OMEGA_TARGETS):
    """The held-out points [(H/R on a lattice row, lam, role)], without duplicates.

    Raises:
        ValueError: a point that coincides with a fitted grid point (same lam) of the
            constants' run.
    """
    from taichi_shear.predict import laws

    fitted = {l for l, _ in c.axial["H_c"]}
    pts = []
    for lam in lams:
        if lam in fitted:
            raise ValueError(f"lam = {lam} is one the laws were fitted at: not held out")
        hs, _, _ = laws.table_value(c.H_star, lam)
        kappa = c.width.get("kappa") or 0.8
        for h in open_heights:
            if h <= kappa * hs:
                pts.append((round(h * R_over_d) / R_over_d, lam, "open"))
        for t in targets:
            h = height_for_omega(c, lam, t)
            pts.append((round(h * R_over_d) / R_over_d, lam, f"Omega {t:g}"))
    seen, out = set(), []
    for p in pts:
        if (p[0], p[1]) not in seen:
            seen.add((p[0], p[1]))
            out.append(p)
    return out


def case_key(h, lam, seed, R_over_d, level):
    return f"rd{R_over_d}_h{h:.4f}_lam{lam:g}_s{seed}_{level}"


def run_case(h, lam, seed, R_over_d, level, material, threads):
    """One simulation: its observables, stderrs, fraction open and the top profile's distance
    from the erf form with its own R_H, W_H."""
    from taichi_shear.model.case import Case
    from taichi_shear.model.simulate import simulate
    from taichi_shear.predict.profile import compare, top_profile

    case = Case(H_over_R=h, lam=lam, R_over_d=R_over_d, accuracy=level, seed=seed, **material)
    t0 = time.perf_counter()
    res = simulate(case, threads=threads)
    est = lambda e: None if e is None else {"value": e.value, "stderr": e.stderr}  # noqa: E731
    out = {"H_over_R": h, "lam": lam, "seed": seed, "R_over_d": R_over_d, "accuracy": level,
           "material": dict(material),
           "replicas": case.replicas, "bands": case.bands,
           "R_H_over_R": est(res.R_H), "W_H_over_R": est(res.W_H),
           "Omega_H0": est(res.Omega_H0), "fraction_open": res.fractions["open"].value,
           "seconds": time.perf_counter() - t0}
    if res.R_H is not None and res.W_H is not None and res.W_H.value > 0:
        r, om = top_profile(res)
        out["profile"] = {"r_over_R": r, "omega_over_Omega": om}
        out["erf_own"] = compare(r, om, res.R_H.value, res.W_H.value, res.Omega_H0.value)
    return out


def score(c, records, confidence, R_over_d):
    """Coverage per observable for both interval kinds, and the erf distances.

    Args:
        c: the constants predicted with; records: run_case outputs.
    Returns:
        {"rows": per-record verdicts, "table": {observable: {n, fit, prediction, ...}},
         "erf": {...}}.
    """
    from taichi_shear.predict import predict
    from taichi_shear.predict.profile import compare

    rows, erf_pred = [], []
    for rec in records:
        p = predict(H_over_R=rec["H_over_R"], lam=rec["lam"], confidence=confidence,
                    R_over_d=R_over_d, **({"fits": c.source["fits"]} if "fits" in c.source
                                          else {}))
        kappa, hs = c.width.get("kappa") or 0.8, p.laws["H_star_over_R"]
        sim_open = rec["fraction_open"] >= 0.5
        row = {"H_over_R": rec["H_over_R"], "lam": rec["lam"], "seed": rec["seed"],
               "kind_predicted": p.kind, "fraction_open": rec["fraction_open"]}
        for name in OBSERVABLES:
            o, s = p.observables.get(name), rec.get(name)
            applies = o is not None and s is not None
            if name in ("R_H_over_R", "W_H_over_R"):
                applies = applies and sim_open
            if name == "W_H_over_R":
                applies = applies and rec["H_over_R"] <= kappa * hs
            if not applies:
                continue
            v = s["value"]
            fi, pi = o["interval"], o["prediction_interval"]
            row[name] = {"simulated": v, "stderr": s["stderr"], "predicted": o["value"],
                         "fit_interval": fi, "prediction_interval": pi,
                         "in_fit": bool(fi[0] <= v <= fi[1]),
                         "in_prediction": bool(pi[0] <= v <= pi[1])}
        if "profile" in rec and p.kind == "open":
            pr = rec["profile"]
            erf_pred.append(compare(pr["r_over_R"], pr["omega_over_Omega"],
                                    p.observables["R_H_over_R"]["value"],
                                    p.observables["W_H_over_R"]["value"],
                                    p.observables["Omega_H0"]["value"]))
        rows.append(row)
    table = {}
    for name in OBSERVABLES:
        got = [r[name] for r in rows if name in r]
        n = len(got)
        if not n:
            continue
        half_fit = [(g["fit_interval"][1] - g["fit_interval"][0]) / 2 for g in got]
        half_pred = [(g["prediction_interval"][1] - g["prediction_interval"][0]) / 2 for g in got]
        err = sorted(abs(g["simulated"] - g["predicted"]) for g in got)
        se = sorted(g["stderr"] for g in got if g["stderr"] is not None)
        table[name] = {"n": n, "fit": sum(g["in_fit"] for g in got) / n,
                       "prediction": sum(g["in_prediction"] for g in got) / n,
                       "median_half_width_fit": _median(half_fit),
                       "median_half_width_prediction": _median(half_pred),
                       "median_abs_error": _median(err), "max_abs_error": err[-1],
                       "median_simulation_stderr": _median(se) if se else None}
    by_lam = {}
    for lam in sorted({r["lam"] for r in rows}):
        sub = [r for r in rows if r["lam"] == lam]
        by_lam[f"{lam:g}"] = {name: {"n": sum(name in r for r in sub),
                                     "prediction": (sum(r[name]["in_prediction"] for r in sub
                                                        if name in r)
                                                    / max(1, sum(name in r for r in sub)))}
                              for name in OBSERVABLES}
    own = [r["erf_own"] for r in records if "erf_own" in r]
    erf = {"n": len(own),
           "own_max_abs": {"median": _median([e["max_abs"] for e in own]),
                           "max": max(e["max_abs"] for e in own)} if own else None,
           "own_rms": {"median": _median([e["rms"] for e in own]),
                       "max": max(e["rms"] for e in own)} if own else None,
           "predicted_max_abs": {"median": _median([e["max_abs"] for e in erf_pred]),
                                 "max": max(e["max_abs"] for e in erf_pred)} if erf_pred else None}
    return {"rows": rows, "table": table, "by_lam": by_lam, "erf": erf}


def _median(xs):
    xs = sorted(xs)
    n = len(xs)
    return None if not n else (xs[n // 2] if n % 2 else 0.5 * (xs[n // 2 - 1] + xs[n // 2]))


def _commit():
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None


def markdown(record) -> str:
    t = record["table"]
    conf = record["confidence"]
    lines = [f"# Coverage of `taichi-shear predict` on held-out simulations "
             f"(R/d {record['R_over_d']})",
             "",
             f"Run {record['date']} at commit {record['commit']}: `{record['command']}` "
             f"({record['n_cases']} cases, {record['level']} accuracy, seeds "
             f"{', '.join(map(str, record['seeds']))}, {record['compute_seconds']:.0f} s of "
             "compute). Constants: "
             f"{record['constants']}. Held-out lam: {', '.join(f'{l:g}' for l in record['lams'])}"
             " (none of them fitted); heights: the open ones up to the width law's range and "
             "those where law 3 predicts Omega_H(0)/Omega = "
             f"{', '.join(f'{x:g}' for x in OMEGA_TARGETS)}.",
             "",
             f"Coverage = share of the simulated values inside predict's {100 * conf:g} % "
             "interval. 'fit': the delta method over the fits' covariance alone; "
             "'prediction': plus the laws' residual scatter (what predict reports).",
             "",
             "| observable | n | fit interval | prediction interval | median half-width (fit / "
             "prediction) | median abs error | max abs error | median simulation stderr |",
             "|---|---|---|---|---|---|---|---|"]
    label = {"R_H_over_R": "R_H/R", "W_H_over_R": "W_H/R", "Omega_H0": "Omega_H(0)/Omega"}
    for name in OBSERVABLES:
        if name not in t:
            continue
        r = t[name]
        se = r["median_simulation_stderr"]
        lines.append(f"| {label[name]} | {r['n']} | {100 * r['fit']:.0f} % | "
                     f"{100 * r['prediction']:.0f} % | {r['median_half_width_fit']:.4f} / "
                     f"{r['median_half_width_prediction']:.4f} | {r['median_abs_error']:.4f} | "
                     f"{r['max_abs_error']:.4f} | {'-' if se is None else f'{se:.4f}'} |")
    short = [n for n in OBSERVABLES if n in t and t[n]["fit"] < conf]
    misfit = [n for n in short if t[n]["median_simulation_stderr"] is not None
              and t[n]["median_simulation_stderr"] < 0.5 * t[n]["median_abs_error"]]
    if misfit:
        lines += ["", f"The fit interval alone falls short for "
                  f"{', '.join(label[n] for n in short)}; for "
                  f"{', '.join(label[n] for n in misfit)} the simulations' own stderr is under "
                  "half the median "
                  "error: the shortfall is the laws' misfit (their residual scatter about the "
                  "model), not the sampling, and the prediction interval adds that scatter."]
    lines += ["", "Per lam, the prediction interval's coverage (n):", "",
              "| lam | R_H/R | W_H/R | Omega_H(0)/Omega |", "|---|---|---|---|"]
    for lam, cov in record["by_lam"].items():
        cells = ["-" if not cov[n]["n"] else f"{100 * cov[n]['prediction']:.0f} % ({cov[n]['n']})"
                 for n in OBSERVABLES]
        lines.append(f"| {lam} | " + " | ".join(cells) + " |")
    e = record["erf"]
    if e["own_max_abs"]:
        lines += ["", f"Top profile against the error-function form (profile.py), over the "
                  f"{e['n']} simulations with an open zone: with the simulation's own R_H, W_H "
                  f"and Omega_H(0) the largest difference is {e['own_max_abs']['median']:.3f} "
                  f"(median; worst {e['own_max_abs']['max']:.3f}) in units of Omega, rms "
                  f"{e['own_rms']['median']:.4f}; with predict's values "
                  f"{e['predicted_max_abs']['median']:.3f} (worst "
                  f"{e['predicted_max_abs']['max']:.3f})."]
    return "\n".join(lines) + "\n"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fits", help="fits.json to predict with (default: the shipped laws)")
    ap.add_argument("--R-over-d", dest="R_over_d", type=int, default=None,
                    help="grain size of the simulations (default: the laws' own, 100)")
    ap.add_argument("--seeds", type=int, nargs="+", default=list(SEEDS))
    ap.add_argument("--lam", type=float, nargs="+", default=list(LAMS))
    ap.add_argument("--level", default="standard", choices=("draft", "standard", "paper"))
    ap.add_argument("--confidence", type=float, default=0.95)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--cache", default="renders/predict_coverage",
                    help="folder of finished cases (resumable)")
    ap.add_argument("--json", default="benchmarks/predict_coverage.json")
    ap.add_argument("--md", default="benchmarks/predict_coverage.md")
    ap.add_argument("--plan", action="store_true", help="print the points and exit")
    args = ap.parse_args(argv)

    from taichi_shear.predict import load_constants

    c = load_constants(fits=args.fits)
    rd = args.R_over_d or c.range.get("R_over_d") or 100
    material = {k: v for k, v in (c.source.get("material") or {}).items()
                if k in ("distribution", "width", "radius")}
    pts = design(c, rd, lams=args.lam)
    jobs = [(h, lam, s) for h, lam, _ in pts for s in args.seeds]
    print(f"{len(pts)} points x {len(args.seeds)} seeds = {len(jobs)} cases at R/d {rd}",
          flush=True)
    if args.plan:
        for p in pts:
            print(p)
        return 0
    os.makedirs(args.cache, exist_ok=True)
    records = []
    for i, (h, lam, seed) in enumerate(jobs):
        path = os.path.join(args.cache, case_key(h, lam, seed, rd, args.level) + ".json")
        if os.path.exists(path):
            with open(path, encoding="utf-8") as fh:
                rec = json.load(fh)
            if rec.get("material") == material:
                records.append(rec)
                continue
            # a case of another material under the same key: computed again
        rec = run_case(h, lam, seed, rd, args.level, material, args.threads)
        tmp = path + ".tmp"
        with open(tmp, "w", encoding="utf-8") as fh:
            json.dump(rec, fh, allow_nan=False)
        os.replace(tmp, path)
        records.append(rec)
        print(f"[{i + 1}/{len(jobs)}] H/R {h:.3f} lam {lam:g} seed {seed}: "
              f"{rec['seconds']:.1f} s", flush=True)
    scored = score(c, records, args.confidence, rd)
    record = {"date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
              "commit": _commit(),
              "command": " ".join(["python benchmarks/predict_coverage.py",
                                   *(argv if argv is not None else sys.argv[1:])]),
              "constants": c.source.get("fits") or c.source.get("run"),
              "R_over_d": rd, "level": args.level, "seeds": args.seeds, "lams": args.lam,
              "confidence": args.confidence, "n_cases": len(records),
              "compute_seconds": sum(r["seconds"] for r in records),
              "points": [list(p) for p in pts], **scored}
    text = json.dumps(record, indent=1, allow_nan=False) + "\n"   # fails before writing
    for path, body in ((args.json, text), (args.md, markdown(record))):
        with open(path + ".tmp", "w", encoding="utf-8") as fh:
            fh.write(body)
        os.replace(path + ".tmp", path)
    print(markdown(record))
    return 0


if __name__ == "__main__":
    sys.exit(main())
