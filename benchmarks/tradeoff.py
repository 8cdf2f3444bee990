"""Speed for accuracy, measured: each numerical knob's error against its cost.

    python benchmarks/tradeoff.py [--json benchmarks/tradeoff.json] [--plot renders/tradeoff.png]

One fixed set of physical cases at the paper's grain size R/d = 100 and the default P(mu_eff)
(see CASES). For every setting of the numerical knobs (stencil, replicas x bands, burn-in,
precision) each case is run once and compared with a reference of the same physics: 32
neighbours (converged for the fluctuating zone, benchmarks/convergence.md), many more bands.
For every observable (R_H/R, W_H/R, open fraction, h_axis/R) it records

* bias = value - reference, with sigma_bias = sqrt(stderr^2 + stderr_ref^2): the knob's
  systematic part, resolved where |bias| > 2 sigma_bias;
* stat = the setting's own jackknife stderr: the statistical part;
* err = sqrt(bias^2 + stat^2): what a user of that setting should expect;

and, as the cost, the wall time (relaxation only, on this machine, 2 threads) and the nodes the
relaxation settled (machine-independent). The front is the set of settings no other setting
beats on both cost and max error of R_H and W_H. R/d is not a knob (it is the grain size):
the last block runs the same cases at R/d = 60 and 40, labelled as a change of grain size.

Rows are appended to the JSON as they finish; a rerun skips rows already there.
"""
from __future__ import annotations

import argparse
import datetime
import json
import math
import platform
import sys
import time
from pathlib import Path

#: (name, H/R, lam): the physical case set.
CASES = (
    ("free 0.3", 0.3, math.inf),
    ("free 0.6", 0.6, math.inf),
    ("lid 0.5", 0.5, 1.0),
    ("crossover", 0.73, math.inf),
    ("dome", 1.0, 1.0),
)
OBSERVABLES = ("R_H", "W_H", "fraction_open", "h_axis")
#: The reference: 32 neighbours, 16 x 12000 bands after 500 burn-in, f64.
REFERENCE = dict(stencil=32, replicas=16, bands=12000, burn_in=500, precision="f64")
#: The settings measured: stencil x sampling, then burn-in and precision around two of them.
SAMPLING = ((4, 250), (8, 500), (8, 2000), (16, 4000))
SETTINGS = tuple(dict(stencil=s, replicas=r, bands=b, burn_in=200, precision="f64")
                 for s in (8, 16, 32) for r, b in SAMPLING) + (
    dict(stencil=32, replicas=8, bands=2000, burn_in=20, precision="f64"),
    dict(stencil=32, replicas=8, bands=2000, burn_in=800, precision="f64"),
    # burn-in 800 at every sampling of 32 neighbours, and 2000 once: with the calibrated
    # P(mu_eff) the burn-in 200 rows sat 0.015-0.03 from the reference (benchmarks/tradeoff.md)
    dict(stencil=32, replicas=4, bands=250, burn_in=800, precision="f64"),
    dict(stencil=32, replicas=8, bands=500, burn_in=800, precision="f64"),
    dict(stencil=32, replicas=16, bands=4000, burn_in=800, precision="f64"),
    dict(stencil=32, replicas=8, bands=2000, burn_in=2000, precision="f64"),
    dict(stencil=32, replicas=8, bands=2000, burn_in=200, precision="f32"),
    dict(stencil=16, replicas=8, bands=500, burn_in=200, precision="f32"),
)
GRAIN_SIZES = (60, 40)


def key(s: dict) -> str:
    return (f"{s['stencil']}n {s['replicas']}x{s['bands']} burn {s['burn_in']} "
            f"{s['precision']}" + (f" R/d {s['R_over_d']}" if s.get("R_over_d", 100) != 100 else ""))


def run_one(name, H, lam, s, seed):
    from taichi_shear import Case, simulate

    case = Case(H_over_R=H, lam=lam, R_over_d=s.get("R_over_d", 100), stencil=s["stencil"],
                replicas=s["replicas"], bands=s["bands"], burn_in=s["burn_in"],
                precision=s["precision"], seed=seed, accumulate=("omega",))
    r = simulate(case)
    est = {"R_H": r.R_H, "W_H": r.W_H, "fraction_open": r.fractions["open"], "h_axis": r.h_axis}
    return {"case": name, "setting": key(s), **{k: s[k] for k in s},
            "values": {k: None if e is None else {"value": e.value, "stderr": e.stderr}
                       for k, e in est.items()},
            "seconds": r.seconds, "nodes_settled": r.extra["nodes_settled"]}


def errors(row, ref):
    """Per observable: bias, sigma_bias, stat, err (None where either side lacks it)."""
    out = {}
    for k in OBSERVABLES:
        a, b = row["values"][k], ref["values"][k]
        if a is None or b is None or a["stderr"] is None:
            out[k] = None
            continue
        bias = a["value"] - b["value"]
        sb = math.hypot(a["stderr"], b["stderr"] or 0.0)
        out[k] = {"bias": bias, "sigma_bias": sb, "stat": a["stderr"],
                  "err": math.hypot(bias, a["stderr"]), "resolved": abs(bias) > 2 * sb}
    return out


def summarise(doc):
    """Per setting: max err of R_H and W_H over the open cases, the crossover's open-fraction
    err, the dome's h_axis err, total seconds and nodes settled; and the Pareto front."""
    refs = {r["case"]: r for r in doc["rows"] if r["setting"] == "reference"}
    table = []
    for s in list(SETTINGS) + [dict(REFERENCE, R_over_d=n) for n in GRAIN_SIZES]:
        rows = [r for r in doc["rows"] if r["setting"] == key(s)]
        if len(rows) < len(CASES) or len(refs) < len(CASES):
            continue
        errs = {r["case"]: errors(r, refs[r["case"]]) for r in rows}
        open_cases = ("free 0.3", "free 0.6", "lid 0.5")
        line = {"setting": key(s), **s,
                "seconds": sum(r["seconds"] for r in rows),
                "nodes_settled": sum(r["nodes_settled"] for r in rows)}
        for obs in ("R_H", "W_H"):
            es = [errs[c][obs] for c in open_cases if errs[c][obs] is not None]
            worst = max(es, key=lambda e: e["err"])
            line[obs] = {"err": worst["err"], "bias": worst["bias"], "stat": worst["stat"],
                         "resolved": worst["resolved"]}
        line["fraction_open_crossover"] = errs["crossover"]["fraction_open"]
        line["h_axis_dome"] = errs["dome"]["h_axis"]
        table.append(line)
    knobs = [t for t in table if t.get("R_over_d", 100) == 100]
    for t in knobs:
        worse = lambda o: (o["seconds"] <= t["seconds"] and  # noqa: E731
                           o["R_H"]["err"] <= t["R_H"]["err"] and o["W_H"]["err"] <= t["W_H"]["err"]
                           and o is not t and (o["seconds"] < t["seconds"]
                                               or o["R_H"]["err"] < t["R_H"]["err"]
                                               or o["W_H"]["err"] < t["W_H"]["err"]))
        t["front"] = not any(worse(o) for o in knobs)
    return table


def choose_levels(table) -> dict:
    """Each level: the cheapest setting on the front that meets its stated errors, among the
    stencil x sampling grid (burn-in 200, f64). The burn-in and precision rows are measured
    around a few settings only, to show whether those knobs matter; a level is not chosen from
    them, so that a difference of wall time under a shared machine's load cannot pick it."""
    front = sorted((t for t in table if t.get("front") and t["burn_in"] == 200
                    and t["precision"] == "f64"), key=lambda t: t["seconds"])
    # the levels' stated errors (max error of R_H/R and of W_H/R over the open cases): the
    # package's own table, so the choice and the levels cannot disagree
    from taichi_shear.model.accuracy import STATED_ERRORS

    levels = {}
    for name, (r_err, w_err) in STATED_ERRORS.items():
        ok = [t for t in front if t["R_H"]["err"] <= r_err and t["W_H"]["err"] <= w_err]
        if ok:
            t = ok[0]
            levels[name] = {"stated": {"R_H": r_err, "W_H": w_err},
                            "setting": {k: t[k] for k in ("stencil", "replicas", "bands",
                                                          "burn_in", "precision")},
                            "measured": {"R_H": t["R_H"]["err"], "W_H": t["W_H"]["err"]},
                            "seconds": t["seconds"], "nodes_settled": t["nodes_settled"]}
    return levels


def markdown(table) -> str:
    f = lambda e: "—" if e is None else (  # noqa: E731
        f"{e['err']:.4f} ({e['bias']:+.4f}{'' if e['resolved'] else '~'} / {e['stat']:.4f})")
    lines = ["| setting | front | R_H/R err (bias / stat) | W_H/R err (bias / stat) | "
             "crossover open fraction err | dome h_axis/R err | s | nodes settled (M) |",
             "|---|---|---|---|---|---|---|---|"]
    for t in table:
        lines.append(f"| {t['setting']} | {'**yes**' if t.get('front') else ''} | {f(t['R_H'])} | "
                     f"{f(t['W_H'])} | {f(t['fraction_open_crossover'])} | "
                     f"{f(t['h_axis_dome'])} | {t['seconds']:.1f} | "
                     f"{t['nodes_settled'] / 1e6:.1f} |")
    return "\n".join(lines)


def plot(table, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2), constrained_layout=True)
    colors = {8: "tab:red", 16: "tab:orange", 32: "tab:blue"}
    for ax, obs in zip(axes, ("R_H", "W_H")):
        for t in table:
            if t.get("R_over_d", 100) != 100:
                continue
            marker = "s" if t["precision"] == "f32" else ("^" if t["burn_in"] != 200 else "o")
            ax.scatter(t["seconds"], t[obs]["err"], color=colors[t["stencil"]], marker=marker,
                       s=60 if t.get("front") else 25, edgecolor="k" if t.get("front") else "none")
        front = sorted((t for t in table if t.get("front")), key=lambda t: t["seconds"])
        ax.plot([t["seconds"] for t in front], [t[obs]["err"] for t in front], "k--", lw=0.8)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("wall time of the 5 cases (s, 2 threads)")
        ax.set_ylabel(f"max error of {obs}/R over the open cases")
        ax.set_title(f"{obs}/R")
        # the levels as the package sets them (model/accuracy.py), wherever they fall
        from taichi_shear.model.accuracy import LEVELS

        for name, setting in LEVELS.items():
            t = next((x for x in table if all(x[k] == v for k, v in setting.items())
                      and x.get("R_over_d", 100) == 100), None)
            if t is not None:
                ax.annotate(name, (t["seconds"], t[obs]["err"]), textcoords="offset points",
                            xytext=(6, 6), fontsize=8)
    for s, c in colors.items():
        axes[0].scatter([], [], color=c, label=f"{s} neighbours")
    axes[0].scatter([], [], color="gray", marker="s", label="f32")
    axes[0].scatter([], [], color="gray", marker="^", label="burn-in 20, 800, 2000")
    axes[0].scatter([], [], color="w", edgecolor="k", s=60, label="on the front")
    axes[0].legend(fontsize=8)
    fig.suptitle("Speed for accuracy at R/d = 100, default P(mu_eff): error against a "
                 "32-neighbour, 16 x 12000-band reference (benchmarks/tradeoff.py)", fontsize=10)
    fig.savefig(path, dpi=110)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", default="benchmarks/tradeoff.json")
    ap.add_argument("--plot", default="renders/tradeoff.png")
    ap.add_argument("--seed", type=int, default=11)
    args = ap.parse_args(argv)
    from taichi_shear.model.engine.runtime import init_taichi

    init_taichi("cpu")
    # compile both precisions' kernels first, so that no timed case pays for a compile
    from taichi_shear import Case, simulate

    for precision in ("f64", "f32"):
        simulate(Case(H_over_R=0.3, lam=1.0, R_over_d=10, replicas=2, bands=2, burn_in=1,
                      precision=precision, accumulate=("omega",)))
    out = Path(args.json)
    doc = json.loads(out.read_text()) if out.exists() else {"rows": []}
    doc.update(command=" ".join(["python", "benchmarks/tradeoff.py"]
                                + list(argv if argv is not None else sys.argv[1:])),
               date=datetime.date.today().isoformat(), python=sys.version.split()[0],
               machine=platform.machine(), reference=REFERENCE)
    t0 = time.perf_counter()
    jobs = [("reference", REFERENCE, args.seed + 1000)] + \
        [(key(s), s, args.seed) for s in SETTINGS] + \
        [(key(dict(REFERENCE, R_over_d=n)), dict(REFERENCE, R_over_d=n), args.seed + 1000)
         for n in GRAIN_SIZES]
    for label, s, seed in jobs:
        for name, H, lam in CASES:
            if any(r["setting"] == label and r["case"] == name for r in doc["rows"]):
                continue
            row = run_one(name, H, lam, s, seed)
            row["setting"] = label
            doc["rows"].append(row)
            tmp = out.with_suffix(".tmp")
            tmp.write_text(json.dumps(doc, indent=1))
            tmp.replace(out)
            print(f"{label} / {name}: {row['seconds']:.1f} s ({time.perf_counter() - t0:.0f} s)",
                  file=sys.stderr, flush=True)
    table = summarise(doc)
    doc["table"] = table
    doc["levels"] = choose_levels(table)
    out.write_text(json.dumps(doc, indent=1))
    print(markdown(table))
    print()
    for name, lv in doc["levels"].items():
        print(f"{name}: {lv['setting']} -> R_H err {lv['measured']['R_H']:.4f} (stated "
              f"{lv['stated']['R_H']}), W_H err {lv['measured']['W_H']:.4f} (stated "
              f"{lv['stated']['W_H']}), {lv['seconds']:.1f} s for the 5 cases")
    if args.plot:
        plot(table, args.plot)
    return 0


if __name__ == "__main__":
    sys.exit(main())
