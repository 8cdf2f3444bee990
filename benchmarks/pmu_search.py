"""Search P(mu_eff) for a setting that gives the paper's three laws at once.

    python benchmarks/pmu_search.py [--maxiter 2] [--popsize 2] [--budget-s 2400]
        [--confirm 3] [--out benchmarks/pmu_search.json]
    python benchmarks/pmu_search.py --report      # the tables of benchmarks/pmu_search.md
    python benchmarks/pmu_search.py --pool RUN_DIR ...   # full-protocol runs pooled over seeds

One evaluation of a setting (family, width, xi[, tail]) runs at the paper's R/d = 100 (the
grain size is physics, never lowered), accuracy "draft" (32 neighbours, 4 replicas x 250 bands
after 200 burn-in), one fixed seed:

* position: lam in LAMS x H/R in POS_HEIGHTS (closed cases, open fraction < 0.5, left out);
  per lam f_lam = least squares of (1 - R_H/R) = f (H/R)^(5/2); the paper's logistic
  f(lam) = 2.7 - 1.7 expit(ln lam + 1.5) at the same lam (f(inf) = 1);
  Misfit_pos = RMS over lam of ln(f_lam / f_paper);
* width: beta at lam = inf, log-log least squares of W_H/R against H/R over WIDTH_HEIGHTS;
  Misfit_W = (beta - 2/3) / (2/3);
* axial: the transition finder at lam = inf (FinderSettings(max_bands=20000)) gives the open
  counts row by row; taichi_shear.study.laws.fit_axial fits p = exp(-((H - H_c)/sigma)^alpha)
  (f = 1 at a free surface: a hand-built position FitResult a = 1, b = c = 0);
  Misfit_A = ln(alpha / 2.8).

J = sqrt(Misfit_pos^2 + Misfit_W^2 + Misfit_A^2). A law that cannot be measured (no open
height at a lam, a failed axial fit) gets the misfit PENALTY. Every evaluation is written to
the JSON file as it finishes (atomically); a rerun skips the settings already there.

Search: scipy.optimize.differential_evolution (seeded, polish=False) over one vector
(family index, log10 CV, xi, tail), family an integer (integrality): one population shares
what it learns about xi and the width across families, which a per-family search of the same
cost could not (each family would get a handful of points). The width is given as the
coefficient of variation CV for every family (uniform and core_tail: half-width = sqrt(3) CV,
normal: sigma = CV) so that the same point means the same spread in each; tail is used by
core_tail only. The reference (uniform 0.1, xi 1) is evaluated first. --budget-s stops the
optimiser (between evaluations) before the wall-clock budget is spent. Afterwards the best
--confirm settings, and the reference, are evaluated once more at accuracy "standard"
(8 replicas x 500 bands) with another seed.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

R_OVER_D = 100
LAMS = (0.01, 1.0, math.inf)
POS_HEIGHTS = (0.2, 0.3, 0.4, 0.5)
WIDTH_HEIGHTS = (0.1, 0.2, 0.3, 0.4, 0.5)
BETA_PAPER, ALPHA_PAPER = 2.0 / 3.0, 2.8
FAMILIES = ("uniform", "normal", "lognormal", "gamma", "weibull", "core_tail")
BOUNDS = [(0, len(FAMILIES) - 1), (math.log10(0.02), math.log10(0.5)), (0.0, 3.0), (0.0, 0.3)]
PENALTY = 3.0
SEED, CONFIRM_SEED = 7, 8
REFERENCE = {"family": "uniform", "width": 0.1, "xi": 1.0, "tail": 0.0}
#: --local: a small grid at standard accuracy around where the search did best (lognormal and
#: gamma, CV ~0.2, xi ~1.5), so that the ranking there is not a single draft seed's.
LOCAL_GRID = [{"family": fam, "width": cv, "xi": xi, "tail": 0.0}
              for fam in ("lognormal", "gamma") for cv in (0.15, 0.25) for xi in (1.3, 1.8)]


def f_paper(lam):
    from scipy.special import expit

    return 1.0 if math.isinf(lam) else 2.7 - 1.7 * float(expit(math.log(lam) + 1.5))


def setting_from(x):
    """Optimiser vector -> setting dict (family, width in the family's own parameter, xi, tail)."""
    fam = FAMILIES[int(round(x[0]))]
    cv = 10.0 ** x[1]
    width = {"uniform": min(0.99, math.sqrt(3) * cv), "core_tail": min(0.99, math.sqrt(3) * cv),
             "normal": min(1.0, cv)}.get(fam, cv)
    return {"family": fam, "width": round(width, 4), "xi": round(float(x[2]), 3),
            "tail": round(float(x[3]), 3) if fam == "core_tail" else 0.0}


def key(s):
    return f"{s['family']}:{s['width']:.4f}:{s['xi']:.3f}:{s['tail']:.3f}"


def base_case(s, accuracy, seed, **kw):
    from taichi_shear import Case

    return Case(H_over_R=0.3, lam=math.inf, R_over_d=R_OVER_D, accuracy=accuracy,
                distribution=s["family"], width=s["width"], radius=s["xi"], tail=s["tail"],
                seed=seed, accumulate=("omega",), **kw)


def axial_fit(transition):
    from taichi_shear.study.laws import fit_axial
    from taichi_shear.study.laws.result import FitError, FitResult

    pos = FitResult(law="position", params={"a": 1.0, "b": 0.0, "c": 0.0}, intervals={},
                    confidence=0.95, reduced_chi2=0.0, rms_residual=0.0, collapse_rms=0.0,
                    n_points=0)
    cases = [{"H_over_R": transition["rows"][0]["H_over_R"], "lam": "inf",
              "fraction_open": None}]
    try:
        fit = fit_axial(cases, pos, transitions={"lams": [transition]})
    except FitError as exc:
        return {"alpha": None, "sigma": None, "H_c": None, "axial_error": str(exc)}
    hc = fit.params["H_c"]
    return {"alpha": fit.params["alpha"], "sigma": fit.params["sigma"],
            "H_c": float(next(iter(hc.values()))) if isinstance(hc, dict) else float(hc),
            "alpha_interval": fit.intervals["alpha"]}


def evaluate(s, accuracy="draft", seed=SEED):
    from taichi_shear import simulate
    from taichi_shear.study.transition import FinderSettings, find_transition

    t0 = time.perf_counter()
    base = base_case(s, accuracy, seed)
    res, nodes = {}, 0
    heights = {lam: POS_HEIGHTS for lam in LAMS}
    heights[math.inf] = tuple(sorted(set(POS_HEIGHTS) | set(WIDTH_HEIGHTS)))
    for lam, hs in heights.items():
        for H in hs:
            r = simulate(base.with_(H_over_R=H, lam=lam))
            nodes += int(r.extra.get("nodes_settled") or 0)
            fo = r.fractions["open"].value
            if fo >= 0.5 and r.R_H is not None and r.W_H is not None:
                res[(lam, H)] = (r.R_H.value, r.W_H.value, fo)
    out = {"setting": s, "accuracy": accuracy, "seed": seed, "R_over_d": R_OVER_D,
           "cases": [{"lam": "inf" if math.isinf(l) else l, "H_over_R": h, "R_H": v[0],
                      "W_H": v[1], "fraction_open": v[2]} for (l, h), v in res.items()]}
    f_lam, logs = {}, []
    for lam in LAMS:
        pts = [(h, 1.0 - res[(lam, h)][0]) for h in POS_HEIGHTS if (lam, h) in res]
        name = "inf" if math.isinf(lam) else f"{lam:g}"
        if pts:
            x = np.array([p[0] for p in pts]) ** 2.5
            y = np.array([p[1] for p in pts])
            f = float(x @ y / (x @ x))
            f_lam[name] = f
            logs.append(math.log(f / f_paper(lam)) if f > 0 else PENALTY)
        else:
            f_lam[name] = None
            logs.append(PENALTY)
    out["f_lam"] = f_lam
    out["f_paper"] = {("inf" if math.isinf(l) else f"{l:g}"): f_paper(l) for l in LAMS}
    m_pos = float(np.sqrt(np.mean(np.square(logs))))
    wp = [(h, res[(math.inf, h)][1]) for h in WIDTH_HEIGHTS if (math.inf, h) in res]
    if len(wp) >= 2:
        beta = float(np.polyfit(np.log([p[0] for p in wp]), np.log([p[1] for p in wp]), 1)[0])
        m_w = (beta - BETA_PAPER) / BETA_PAPER
    else:
        beta, m_w = None, PENALTY
    tr = find_transition(base, math.inf, FinderSettings(max_bands=20000))
    nodes += tr["cost"]["nodes_settled"]
    ax = axial_fit(tr)
    m_a = math.log(ax["alpha"] / ALPHA_PAPER) if ax["alpha"] else PENALTY
    out.update(beta=beta, **ax, misfit_pos=m_pos, misfit_W=m_w, misfit_A=m_a,
               J=math.sqrt(m_pos ** 2 + m_w ** 2 + m_a ** 2),
               transition_rows=[{k: r[k] for k in ("H_over_R", "n_open", "n_bands")}
                                for r in tr["rows"]],
               seconds=time.perf_counter() - t0, nodes_settled=nodes)
    return out


class Store:
    """The JSON file is the search: every evaluation appended and written atomically."""

    def __init__(self, path):
        self.path = Path(path)
        self.data = json.loads(self.path.read_text()) if self.path.is_file() else {
            "evaluations": [], "confirmations": []}

    def find(self, s, section="evaluations", accuracy="draft"):
        for e in self.data[section]:
            if key(e["setting"]) == key(s) and e["accuracy"] == accuracy:
                return e
        return None

    def add(self, e, section="evaluations"):
        self.data[section].append(e)
        self.save()

    def save(self):
        tmp = self.path.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(self.data, indent=1, allow_nan=False) + "\n")
        os.replace(tmp, self.path)


def pareto(evals):
    pts = [(abs(e["misfit_pos"]), abs(e["misfit_W"]), abs(e["misfit_A"])) for e in evals]
    front = []
    for i, p in enumerate(pts):
        dominated = any(all(q[k] <= p[k] for k in range(3)) and q != p for q in pts)
        if not dominated:
            front.append(evals[i])
    return sorted(front, key=lambda e: e["J"])


def log(e):
    s = e["setting"]
    fl = " ".join(f"{k}={v:.3f}" if v is not None else f"{k}=-" for k, v in e["f_lam"].items())
    a = "-" if e["alpha"] is None else f"{e['alpha']:.2f}"
    b = "-" if e["beta"] is None else f"{e['beta']:.3f}"
    print(f"{s['family']:9s} w={s['width']:<7g} xi={s['xi']:<6g} tail={s['tail']:<5g} "
          f"[{e['accuracy']} seed {e['seed']}] f: {fl} beta={b} alpha={a} "
          f"mis=({e['misfit_pos']:+.3f},{e['misfit_W']:+.3f},{e['misfit_A']:+.3f}) "
          f"J={e['J']:.3f} ({e['seconds']:.0f} s)", file=sys.stderr, flush=True)


def within(e, tol=0.10):
    """Each law within tol: f_lam / f_paper at every lam, beta / (2/3), alpha / 2.8."""
    fs = [e["f_lam"][k] / e["f_paper"][k] if e["f_lam"][k] else math.inf for k in e["f_lam"]]
    rel = [abs(r - 1) for r in fs]
    rel.append(abs(e["beta"] / BETA_PAPER - 1) if e["beta"] else math.inf)
    rel.append(abs(e["alpha"] / ALPHA_PAPER - 1) if e["alpha"] else math.inf)
    return max(rel) <= tol, max(rel)


def row(e):
    s, f = e["setting"], e["f_lam"]
    num = lambda v, fmt=".3f": "–" if v is None else format(v, fmt)
    fam = s["family"] + (f" (tail {s['tail']:g})" if s["family"] == "core_tail" else "")
    ok, worst = within(e)
    return (f"| {fam} | {s['width']:g} | {s['xi']:g} | {e['accuracy']}, seed {e['seed']} | "
            f"{num(f['0.01'])} | {num(f['1'])} | {num(f['inf'])} | {num(e['beta'])} | "
            f"{num(e['alpha'], '.2f')} | {e['misfit_pos']:.3f} | {e['misfit_W']:+.3f} | "
            f"{e['misfit_A']:+.3f} | {e['J']:.3f} | {worst:.0%} | {e['seconds']:.0f} |")


def report(path):
    """Markdown tables of the file: the front (by J), the best and the reference."""
    data = json.loads(Path(path).read_text())
    evals = data["evaluations"]
    fp = evals[0]["f_paper"]
    head = ("| family | width | xi | accuracy | f(0.01) | f(1) | f(inf) | beta | alpha | "
            "Misfit_pos | Misfit_W | Misfit_A | J | worst law off by | s |\n"
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n"
            f"| **paper** | | | | {fp['0.01']:.3f} | {fp['1']:.3f} | {fp['inf']:.3f} | "
            f"{BETA_PAPER:.3f} | {ALPHA_PAPER:.2f} | 0 | 0 | 0 | 0 | | |")
    front = pareto(evals)
    out = [f"{len(evals)} evaluations, {len(front)} on the front.", "", "Front:", "", head]
    out += [row(e) for e in front]
    out += ["", "All evaluations by J (best 10) and the reference:", "", head]
    ranked = sorted(evals, key=lambda e: e["J"])
    ref = next(e for e in evals if key(e["setting"]) == key(REFERENCE))
    out += [row(e) for e in ranked[:10]] + (["| ... |"] if ref not in ranked[:10] else [])
    out += [row(ref) + " (reference)"]
    if data.get("confirmations"):
        out += ["", "Confirmations (standard accuracy, another seed) beside their draft runs:",
                "", head]
        for c in data["confirmations"]:
            d = next(e for e in evals if key(e["setting"]) == key(c["setting"]))
            out += [row(d), row(c)]
    if data.get("local"):
        out += ["", "Local grid (`--local`: standard accuracy, seed 8), by J:", "", head]
        out += [row(c) for c in sorted(data["local"], key=lambda e: e["J"])]
    return "\n".join(out)


#: The paper's constants the calibration is judged on, and where each sits in fits.json.
PAPER = {"a": 2.7, "b": -1.7, "c": 1.5, "beta": 2.0 / 3.0, "alpha": 2.8}
_LAW = {"a": "position", "b": "position", "c": "position", "beta": "width", "alpha": "axial"}


def tail_excess(summary: dict, fits: dict, below: float = 1e-2) -> dict:
    """Law 3's far tail against the sampling: every refined row where the fitted stretched
    exponential predicts an open fraction p in [1e-12, below), its measured fraction against p
    in units of the row's jackknife stderr over replicas (which carries the correlation of
    bands within a replica). Many rows beyond +2 se say the excess is the model's (the law
    does not describe the tail), rows within +-2 se that it is the sampling's."""
    def lam_value(x):
        return math.inf if str(x) == "inf" else float(x)

    a, b, c = (fits["position"]["params"][k] for k in "abc")
    alpha, sigma = fits["axial"]["params"]["alpha"], fits["axial"]["params"]["sigma"]
    H_c = {lam_value(k): v for k, v in fits["axial"]["params"]["H_c"].items()}
    out = {"rows": 0, "above_2se": 0, "within_2se": 0, "below_2se": 0, "no_open_band": 0}
    ratios = []
    for t in summary["transitions"]["lams"]:
        lam = lam_value(t["lam"])
        if lam not in H_c:
            continue
        f = a + b if math.isinf(lam) else a + b / (1 + math.exp(-(math.log(lam) + c)))
        for r in t["rows"]:
            x = f * (r["H_over_R"] - H_c[lam])
            p = math.exp(-((x / sigma) ** alpha)) if x > 0 else 1.0
            if not 1e-12 <= p < below:
                continue
            out["rows"] += 1
            if r["n_open"] == 0:
                out["no_open_band"] += 1
                continue
            ratios.append(r["fraction_open"] / p)
            z = (r["fraction_open"] - p) / r["stderr"] if r["stderr"] else math.inf
            out["above_2se" if z > 2 else "below_2se" if z < -2 else "within_2se"] += 1
    out["median_measured_over_law"] = float(np.median(ratios)) if ratios else None
    return out


def pool(run_dirs) -> dict:
    """The full protocol's laws over seeds: per run (fits.json of `taichi-shear run
    scenarios/laws.yaml --set sampling.seed=S ...`) a, b, c, beta (and its kappa table), alpha,
    sigma and H_c; per P(mu) setting the seed mean, the seed-to-seed scatter (SD) next to the
    fits' own standard errors (interval half-width / 1.96: are the intervals honest?), the
    mean's offset from the paper and whether the paper's value lies in every run's interval."""
    import yaml

    groups = {}
    for d in map(Path, run_dirs):
        sc = yaml.safe_load((d / "scenario.yaml").read_text())
        fits = json.loads((d / "fits.json").read_text())
        fl = sc["fluctuations"]
        name = f"{fl['distribution']} width {fl['width']:g} xi {fl['radius']:g}"
        run = {"dir": str(d), "seed": sc["sampling"]["seed"], "values": {}, "intervals": {}}
        for q, law in _LAW.items():
            f = fits.get(law) or {}
            if "error" in f or q not in f.get("params", {}):
                continue
            run["values"][q] = f["params"][q]
            run["intervals"][q] = f["intervals"][q]
        ax = fits.get("axial") or {}
        run["sigma"] = ax.get("params", {}).get("sigma")
        run["H_c"] = ax.get("params", {}).get("H_c")
        run["kappa"] = (fits.get("width") or {}).get("extra", {}).get("kappa_sensitivity")
        summary = json.loads((d / "summary.json").read_text())
        if "error" not in ax and "error" not in (fits.get("position") or {"error": 1}):
            run["tail"] = tail_excess(summary, fits)
        groups.setdefault(name, []).append(run)
    out = {}
    for name, runs in groups.items():
        summary = {}
        for q, ref in PAPER.items():
            vals = [r["values"][q] for r in runs if q in r["values"]]
            if not vals:
                continue
            mean = float(np.mean(vals))
            se = [(r["intervals"][q][1] - r["intervals"][q][0]) / (2 * 1.96) for r in runs
                  if q in r["intervals"]]
            summary[q] = {"mean": mean, "n_seeds": len(vals),
                          "seed_sd": float(np.std(vals, ddof=1)) if len(vals) > 1 else None,
                          "fit_se_rms": float(np.sqrt(np.mean(np.square(se)))),
                          "offset": (mean - ref) / abs(ref),
                          "paper_in_every_interval": all(
                              r["intervals"][q][0] <= ref <= r["intervals"][q][1]
                              for r in runs if q in r["intervals"])}
        out[name] = {"runs": sorted(runs, key=lambda r: r["seed"]), "pooled": summary}
    return out


def pool_report(pooled: dict) -> str:
    lines = []
    for name, g in pooled.items():
        lines += [f"{name}: seeds {', '.join(str(r['seed']) for r in g['runs'])}", "",
                  "| seed | a | b | c | beta | alpha |", "|---|---|---|---|---|---|"]
        for r in g["runs"]:
            cells = [f"{r['values'][q]:.3g} [{r['intervals'][q][0]:.3g}, "
                     f"{r['intervals'][q][1]:.3g}]" if q in r["values"] else "not fitted"
                     for q in PAPER]
            lines.append(f"| {r['seed']} | " + " | ".join(cells) + " |")
        m = g["pooled"]
        lines.append("| mean | " + " | ".join(
            f"{m[q]['mean']:.3g} ({100 * m[q]['offset']:+.0f} %)" if q in m else "" for q in PAPER)
            + " |")
        lines.append("| seed SD / fit se | " + " | ".join(
            (f"{m[q]['seed_sd']:.2g} / {m[q]['fit_se_rms']:.2g}" if m[q]["seed_sd"] is not None
             else f"- / {m[q]['fit_se_rms']:.2g}") if q in m else "" for q in PAPER) + " |")
        for r in g["runs"]:
            t = r.get("tail")
            if t:
                lines.append(f"far tail (law < 1e-2), seed {r['seed']}: {t['rows']} rows; "
                             f"{t['above_2se']} above the law by > 2 jackknife se, "
                             f"{t['within_2se']} within, {t['below_2se']} below, "
                             f"{t['no_open_band']} without an open band; measured/law median "
                             f"{t['median_measured_over_law']:.3g}")
        lines.append("")
    return "\n".join(lines)


def main(argv=None):
    from scipy.optimize import differential_evolution

    from taichi_shear.model.engine.runtime import init_taichi

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="benchmarks/pmu_search.json")
    ap.add_argument("--popsize", type=int, default=2)
    ap.add_argument("--maxiter", type=int, default=2)
    ap.add_argument("--budget-s", type=float, default=2400.0)
    ap.add_argument("--confirm", type=int, default=3)
    ap.add_argument("--only-reference", action="store_true")
    ap.add_argument("--report", action="store_true", help="print the tables of --out")
    ap.add_argument("--local", action="store_true",
                    help="no optimiser: evaluate LOCAL_GRID (around the best region) at standard "
                         "accuracy with the confirmation seed (section 'local')")
    ap.add_argument("--pool", nargs="+", metavar="RUN_DIR",
                    help="no compute: pool the full protocol's fits.json of these run "
                         "directories (one per seed) by P(mu) setting; writes --pool-out")
    ap.add_argument("--pool-out", default="benchmarks/calibration.json")
    args = ap.parse_args(argv)
    if args.pool:
        pooled = pool(args.pool)
        Path(args.pool_out).write_text(json.dumps(pooled, indent=1) + "\n")
        print(pool_report(pooled))
        return 0
    if args.report:
        print(report(args.out))
        return 0
    init_taichi("cpu")
    store, t0 = Store(args.out), time.perf_counter()
    if args.local:
        store.data.setdefault("local", [])
        store.data["local_command"] = "python benchmarks/pmu_search.py --local"
        for setting in LOCAL_GRID:
            if store.find(setting, "local", "standard") is None:
                if time.perf_counter() - t0 > args.budget_s:
                    break
                c = evaluate(setting, accuracy="standard", seed=CONFIRM_SEED)
                store.add(c, "local")
                log(c)
        store.data["local_seconds"] = (store.data.get("local_seconds", 0.0)
                                       + time.perf_counter() - t0)
        store.save()
        return 0
    store.data["command"] = "python benchmarks/pmu_search.py " + " ".join(argv or sys.argv[1:])

    class Budget(Exception):
        pass

    def run(s):
        e = store.find(s)
        if e is None:
            if time.perf_counter() - t0 > args.budget_s:
                raise Budget
            e = evaluate(s)
            store.add(e)
            log(e)
        return e["J"]

    run(REFERENCE)
    if args.only_reference:
        return 0
    try:
        r = differential_evolution(lambda x: run(setting_from(x)), BOUNDS, seed=SEED,
                                   popsize=args.popsize, maxiter=args.maxiter, polish=False,
                                   integrality=[True, False, False, False],
                                   tol=0.0, updating="immediate")
        store.data["optimizer"] = {"message": str(r.message), "nfev": int(r.nfev),
                                   "nit": int(r.nit)}
    except Budget:
        store.data["optimizer"] = {"message": f"stopped: wall-clock budget {args.budget_s} s"}
    evals = store.data["evaluations"]
    best = sorted(evals, key=lambda e: e["J"])[: args.confirm]
    for setting in [e["setting"] for e in best] + [REFERENCE]:
        if store.find(setting, "confirmations", "standard") is None:
            c = evaluate(setting, accuracy="standard", seed=CONFIRM_SEED)
            store.add(c, "confirmations")
            log(c)
    store.data["front"] = [key(e["setting"]) for e in pareto(evals)]
    store.data["best"] = key(min(evals, key=lambda e: e["J"])["setting"])
    store.data["total_seconds"] = store.data.get("total_seconds", 0.0) + time.perf_counter() - t0
    store.save()
    return 0


if __name__ == "__main__":
    sys.exit(main())
