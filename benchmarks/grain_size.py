"""The laws at five grain sizes: how R_H, W_H, the transition and the axial decay depend on R/d.

    python benchmarks/grain_size.py [--root renders/grain_size] [--nice 10] [--no-run]

R/d is the grain size (physics, not resolution). Per R/d (25, 50, 100, 200, 400) one run of
``scenarios/grain_size.yaml`` with its preset (``taichi-shear run ... --set preset=rdN --out
ROOT/rdN``): the same heights H/R (multiples of 0.04, whole rows at every R/d) and lam (0.01,
0.1, 1, inf) at every R/d, and each lam's transition refined to one row (the `transitions`
section). R/d 400 costs ~20x R/d 100 per band: its heights get twice the bands, in two runs
(preset rd400, then ``scenarios/grain_size_400.yaml`` for the rest of the heights), and its
transitions are run apart with the others' sampling, only at lam = 0.01 and inf (``taichi-shear
threshold``: preset rd400_transition, and grain_size_400.yaml's preset transition_inf). Each
command resumes where a killed run stopped (a finished one is skipped), so rerunning this script
after a kill loses at most a case.

Then, with the project's own fits (taichi_shear.study.laws.fit_laws, as ``taichi-shear fit``):
the laws at each R/d with intervals, and with taichi_shear.study.grain_size (and grain_drift)
the dependence on R/d: the width exponent gamma (W_H/R ~ (R/d)^gamma) per H/R and lam, over all
R/d and over sliding windows of three R/d, with the curvature test of a drift towards -1/3; one
gamma for all series (per-series prefactors) over the same windows; the common width factor
W(R/d)/W(100); every constant's trend in ln(R/d) (does it move, within its intervals?); sigma
and the axial decay's width against the zone's width. A width point enters where its case is
open and H/R <= 0.8 H*(lam) at that R/d (the width law's rule).

Writes ROOT/rdN/fits.json, OUT.json (dated, with the commit and the commands), the measured
dependence for predict (taichi_shear/predict/data/grain_size.json) and the figures
renders/grain_size_width.png and renders/grain_size_transition.png.
"""
from __future__ import annotations

import argparse
import datetime
import json
import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from taichi_shear.study import grain_drift as gd  # noqa: E402
from taichi_shear.study import grain_size as gs  # noqa: E402
from taichi_shear.study.laws import fit_laws, fit_width  # noqa: E402
from taichi_shear.study.laws.result import jsonable  # noqa: E402

from grain_size_report import draw, tables  # noqa: E402  (its sibling in benchmarks/)

SCENARIO = "scenarios/grain_size.yaml"
#: preset -> R/d, in the order they run (the cheap ones first)
PRESETS = {"rd25": 25, "rd50": 50, "rd100": 100, "rd200": 200, "rd400": 400}
#: R/d whose transitions are run apart: (folder, scenario, preset) of each threshold command
APART = {400: [("rd400_transition", SCENARIO, "rd400_transition"),
               ("rd400_transition_inf", "scenarios/grain_size_400.yaml", "transition_inf")]}
#: R/d with a second run of more heights: (folder, scenario), merged with the preset's cases
MORE = {400: [("rd400_more", "scenarios/grain_size_400.yaml")]}
KAPPA = 0.8          # the width law's exclusion: H/R <= KAPPA H*(lam)
SPAN = 3             # R/d per sliding window
REF_WIDTH = (0.32, "inf")   # the zone whose width sigma and the decay are compared with


def lam_key(lam) -> str:
    """One spelling per lam: "inf" for a free surface, else %g ("1.0" and 1 are "1")."""
    value = float(lam)          # float("inf") and float("0.01") both parse
    return "inf" if math.isinf(value) else f"{value:g}"


def run_commands(root: Path, nice: int):
    """The commands of the study, (preset, R/d, argv) in order."""
    pre = ["nice", "-n", str(nice)] if nice else []
    out = []
    for preset, rd in PRESETS.items():
        out.append((preset, rd, pre + ["taichi-shear", "run", SCENARIO, "--set", f"preset={preset}",
                                       "--out", str(root / preset), "--quiet"]))
        for folder, scenario, p in APART.get(rd, []):
            out.append((folder, rd, pre + ["taichi-shear", "threshold", scenario, "--set",
                                           f"preset={p}", "--out", str(root / folder),
                                           "--quiet"]))
        for folder, scenario in MORE.get(rd, []):
            out.append((folder, rd, pre + ["taichi-shear", "run", scenario, "--out",
                                           str(root / folder), "--quiet"]))
    return out


def run_all(root: Path, nice: int) -> list:
    """Run (or resume, or skip) every command; their wall times."""
    walls = []
    for preset, rd, argv in run_commands(root, nice):
        t0 = time.perf_counter()
        print(" ".join(argv), flush=True)
        subprocess.run(argv, cwd=REPO, check=True, stdout=subprocess.DEVNULL)
        walls.append({"preset": preset, "R_over_d": rd, "command": " ".join(argv),
                      "wall_seconds_this_call": round(time.perf_counter() - t0, 1)})
    return walls


def load_runs(root: Path) -> dict:
    """R/d -> the summary (transitions run apart merged in), fitted."""
    runs = {}
    for preset, rd in PRESETS.items():
        if not (root / preset / "summary.json").exists():
            print(f"no {root / preset / 'summary.json'}: R/d {rd} left out", flush=True)
            continue
        summary = json.loads((root / preset / "summary.json").read_text())
        for folder, scenario in MORE.get(rd, []):
            more = root / folder / "summary.json"
            if more.exists():
                summary["cases"] += json.loads(more.read_text())["cases"]
            else:
                print(f"no {more}: its heights left out at R/d {rd}", flush=True)
        lams = []
        for folder, _, _ in APART.get(rd, []):
            apart = root / folder / "transitions.json"
            if apart.exists():
                tr = json.loads(apart.read_text())
                lams += tr.get("transitions", tr)["lams"]
            else:
                print(f"no {apart}: its transitions left out at R/d {rd}", flush=True)
        if lams:
            summary["transitions"] = {"lams": lams}
        rows = [r for l in (summary.get("transitions") or {}).get("lams", []) for r in l["rows"]]
        runs[rd] = {"summary": summary, "preset": preset,
                    "compute_seconds": {
                        "cases": round(sum(c["seconds"] for c in summary["cases"]), 1),
                        "transition_rows": round(sum(r["seconds"] for r in rows), 1)},
                    "n_cases": len(summary["cases"]), "n_rows": len(rows),
                    "bands": {"cases": sum(c["bands"] * c["replicas"] for c in summary["cases"]),
                              "rows": sum(r["bands_computed"] for r in rows)}}
    return runs


def fit_runs(runs, hs, root: Path):
    """The laws at each R/d (fit_laws, as ``taichi-shear fit``), written to its fits.json.

    Where an R/d has no transition at some lam (R/d 400 at lam 0.1 and 1), the width law's cut
    H/R <= 0.8 H*(lam) takes H* from the nearest R/d that has it (H* moves by ~0.01 R over the
    study) rather than dropping the cut, which would let the points near the transition in and
    steepen beta; the record says which H* were borrowed."""
    for rd, run in runs.items():
        summary = run["summary"]
        fits = fit_laws(summary)
        have = {lam_key(e["lam"]) for e in (summary.get("transitions") or {}).get("lams", [])}
        borrowed = []
        for lam in sorted({lam_key(c["lam"]) for c in summary["cases"]} - have):
            near = sorted((abs(math.log(r / rd)), r) for r, l in hs if l == lam)
            if near:
                src = near[0][1]
                borrowed.append({"lam": lam if lam == "inf" else float(lam),
                                 "H_star": {"value": hs[(src, lam)]["value"]},
                                 "rows": [], "from_R_over_d": src})
        if borrowed:
            tr = {"lams": list((summary.get("transitions") or {}).get("lams", [])) + borrowed}
            fits["width"] = fit_width(summary["cases"], transitions=tr).to_json()
            fits["width"]["extra"]["H_star_borrowed"] = {b["lam"]: b["from_R_over_d"]
                                                         for b in borrowed}
        (root / run["preset"] / "fits.json").write_text(json.dumps(fits, indent=2) + "\n")
        run["fits"] = fits


def h_stars(runs) -> dict:
    """(R/d, lam key) -> {"value", "interval", "decay": [H_plateau, H_floor]}."""
    out = {}
    for rd, run in runs.items():
        for entry in (run["summary"].get("transitions") or {}).get("lams", []):
            hs = entry.get("H_star") or {}
            if hs.get("value") is None:
                continue
            dec = entry.get("decay") or {}
            ends = [(dec.get(k) or {}).get("value") for k in ("H_plateau", "H_floor")]
            out[(rd, lam_key(entry["lam"]))] = {"value": hs["value"], "interval": hs["interval"],
                                                "decay": ends}
    return out


def h_star_for(hs, rd, lam):
    """H* at (rd, lam), else the nearest R/d's (H* barely moves with R/d: see the record)."""
    if (rd, lam) in hs:
        return hs[(rd, lam)]["value"]
    near = sorted((abs(math.log(r / rd)), r) for r, l in hs if l == lam)
    return hs[(near[0][1], lam)]["value"] if near else None


def observable_series(runs, hs, name: str, *, cut: bool):
    """(H/R, lam) -> {"R_over_d", "W" (values), "stderr", "H_over_H_star"}: open cases, and
    with ``cut`` only those with H/R <= KAPPA H*(lam)."""
    series = {}
    for rd, run in sorted(runs.items()):
        for c in run["summary"]["cases"]:
            obs, lam = c.get(name), lam_key(c["lam"])
            if obs is None or obs.get("value") is None or (c["fraction_open"] or 0) < 0.5:
                continue
            hstar = h_star_for(hs, rd, lam)
            if cut and hstar is not None and c["H_over_R"] > KAPPA * hstar * (1 + 1e-12):
                continue
            s = series.setdefault((round(c["H_over_R"], 4), lam),
                                  {"R_over_d": [], "W": [], "stderr": [], "H_over_H_star": []})
            s["R_over_d"].append(rd)
            s["W"].append(obs["value"])
            s["stderr"].append(max(obs["stderr"] or 0.0, 1e-4))
            s["H_over_H_star"].append(None if hstar is None else c["H_over_R"] / hstar)
    return series


def _try(fun, *args, **kw):
    try:
        return fun(*args, **kw)
    except gs.GrainSizeError as exc:
        return {"error": str(exc)}


def width_study(series) -> dict:
    per = {}
    for (h, lam), s in sorted(series.items(), key=lambda kv: (kv[0][1], kv[0][0])):
        if len(s["R_over_d"]) < 2:
            continue
        args = (s["R_over_d"], s["W"], s["stderr"])
        per[f"H={h:g},lam={lam}"] = {
            "H_over_R": h, "lam": lam, "points": s, "fit": gs.power_law(*args),
            "sliding": (_try(gd.sliding_exponents, *args, span=SPAN)
                        if len(args[0]) >= SPAN else []),
            "local_slopes": gd.local_slopes(*args),
            "curvature": _try(gd.curvature, *args) if len(args[0]) >= 4 else None}
    full = [s for s in series.values() if len(s["R_over_d"]) >= 2]
    rds = sorted(PRESETS.values())
    windows = [(rds[i], rds[i + SPAN - 1]) for i in range(len(rds) - SPAN + 1)]
    pairs = [(rds[i], rds[i + 1]) for i in range(len(rds) - 1)]
    with_ref = [s for s in full if gs.REFERENCE_R_OVER_D in s["R_over_d"]]
    return {"per_series": per,
            "pooled": gs.pooled_power_law(full),
            "pooled_sliding": [_try(gs.pooled_power_law, full, window=w) for w in windows],
            "pooled_pairs": [_try(gs.pooled_power_law, full, window=w) for w in pairs],
            "pooled_curvature": _try(gd.pooled_curvature, full),
            "factors": gs.grain_factors(with_ref)}


def _stderr_of(interval, confidence=0.95):
    from scipy import stats
    return (interval[1] - interval[0]) / (2 * float(stats.norm.ppf(0.5 + confidence / 2)))


def constants_table(runs, hs) -> dict:
    """name -> {"R_over_d", "value", "stderr", "interval", "trend"} for every constant."""
    table = {}

    def add(name, rd, value, se, interval):
        t = table.setdefault(name, {"R_over_d": [], "value": [], "stderr": [], "interval": []})
        t["R_over_d"].append(rd), t["value"].append(value), t["stderr"].append(se)
        t["interval"].append(interval)

    for rd, run in sorted(runs.items()):
        f = run["fits"]
        for law, names in (("position", ("a", "b", "c")),
                           ("width", ("a_W", "b_W", "c_W", "beta")),
                           ("axial", ("alpha", "sigma"))):
            if "error" in f[law]:
                continue
            for n in names:
                add(n, rd, f[law]["params"][n], f[law]["stderr"][n], f[law]["intervals"][n])
        if "error" not in f["position"]:
            for lam, fr in f["position"]["extra"]["f_free_per_lambda"].items():
                add(f"f_free[{lam_key(lam)}]", rd, fr["value"], fr["stderr"], None)
        if "error" not in f["axial"]:
            for lam, v in f["axial"]["params"]["H_c"].items():
                add(f"H_c[{lam_key(lam)}]", rd, v, f["axial"]["stderr"]["H_c"][lam],
                    f["axial"]["intervals"]["H_c"][lam])
    for (rd, lam), h in sorted(hs.items()):
        add(f"H_star[{lam}]", rd, h["value"], _stderr_of(h["interval"]), h["interval"])
        if None not in h["decay"]:
            add(f"decay_width[{lam}]", rd, h["decay"][1] - h["decay"][0], None, None)
    for name, t in table.items():
        # f_free's stderr is the per-lam slope's, not scaled by the law's misfit: a chi^2 of
        # one value over it would call every lam "moving"; the position factor answers that
        if name.startswith("f_free["):
            continue
        if t["stderr"][0] is not None and len(set(t["R_over_d"])) >= 3:
            t["trend"] = _try(gs.trend, t["R_over_d"], t["value"],
                              [max(s, 1e-6) for s in t["stderr"]])
    return table


def scale_with_width(table, series) -> dict:
    """sigma, the decay's width (0.99 -> floor) and H* - H_c against R/d, as power laws, beside
    the reference zone's width exponent: the same exponent means they scale with the width."""
    out = {}
    h, lam = REF_WIDTH
    ref = series.get((h, lam))
    if ref:
        out["reference_width"] = {"H_over_R": h, "lam": lam,
                                  "fit": gs.power_law(ref["R_over_d"], ref["W"], ref["stderr"])}
    sig = table.get("sigma")
    if sig:
        out["sigma"] = _try(gs.power_law, sig["R_over_d"], sig["value"], sig["stderr"])
    for name, t in table.items():
        if name.startswith("decay_width[") and len(t["R_over_d"]) >= 2:
            # a decay is resolved to one row: its width's error is about one row, d/R
            se = [1.0 / rd for rd in t["R_over_d"]]
            out[name] = _try(gs.power_law, t["R_over_d"], t["value"], se)
    return out


def position_factors(series_rh) -> dict:
    """The position's scale 1 - R_H/R (= f(lam) (H/R)^(5/2) by law 1) as the width's: one
    factor per R/d common to every (H/R, lam), and its pooled exponent over the windows."""
    series = [{"R_over_d": s["R_over_d"], "W": [1.0 - v for v in s["W"]],
               "stderr": s["stderr"]} for s in series_rh.values() if len(s["R_over_d"]) >= 2]
    rds = sorted(PRESETS.values())
    windows = [(rds[i], rds[i + SPAN - 1]) for i in range(len(rds) - SPAN + 1)]
    with_ref = [s for s in series if gs.REFERENCE_R_OVER_D in s["R_over_d"]]
    return {"factors": gs.grain_factors(with_ref), "pooled": gs.pooled_power_law(series),
            "pooled_sliding": [_try(gs.pooled_power_law, series, window=w) for w in windows]}


def position_spread(series_rh) -> dict:
    """R_H/R per (H/R, lam): its trend in ln(R/d) (does the position move with the grains?)."""
    out = {}
    for (h, lam), s in sorted(series_rh.items(), key=lambda kv: (kv[0][1], kv[0][0])):
        if len(set(s["R_over_d"])) >= 3:
            out[f"H={h:g},lam={lam}"] = dict(_try(gs.trend, s["R_over_d"], s["W"], s["stderr"]),
                                             H_over_R=h, lam=lam, points=s)
    return out


def coverage_compare(cache: Path, rd: int) -> dict:
    """predict's coverage on the held-out simulations of benchmarks/predict_coverage.py at R/d
    ``rd`` (its cached cases in ``cache``), with the measured grain-size dependence applied and
    without it (the laws at their own R/d 100): what the dependence changes."""
    import predict_coverage as pc
    from taichi_shear.predict import load_constants

    c = load_constants()
    records = [json.loads(f.read_text()) for f in sorted(cache.glob("*.json"))]
    records = [r for r in records if r.get("R_over_d") == rd]
    out = {"R_over_d": rd, "n_cases": len(records), "cache": str(cache)}
    for label, at in (("with_dependence", rd), ("without", 100)):
        scored = pc.score(c, records, 0.95, at)
        out[label] = scored["table"]
    return out


def git_commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "HEAD"], cwd=REPO, capture_output=True,
                              text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", default="renders/grain_size", help="folder of the runs")
    ap.add_argument("--nice", type=int, default=10, help="niceness of the runs (0: none)")
    ap.add_argument("--no-run", action="store_true", help="only fit and draw the runs there")
    ap.add_argument("--out", default="benchmarks/grain_size", help="record OUT.json")
    ap.add_argument("--data", default="taichi_shear/predict/data/grain_size.json",
                    help="the dependence for predict")
    ap.add_argument("--coverage", nargs=2, action="append", metavar=("R_OVER_D", "CACHE"),
                    default=[], help="also score predict_coverage.py's cached cases at this R/d "
                    "with and without the dependence (repeatable)")
    ap.add_argument("--tables", action="store_true",
                    help="print the record's tables (Markdown) and exit")
    args = ap.parse_args(argv)
    if args.tables:
        print(tables(json.loads((REPO / (args.out + ".json")).read_text())))
        return
    root = (REPO / args.root).resolve()
    walls = [] if args.no_run else run_all(root, args.nice)
    runs = load_runs(root)
    hs = h_stars(runs)
    fit_runs(runs, hs, root)
    series_w = observable_series(runs, hs, "W_H_over_R", cut=True)
    series_rh = observable_series(runs, hs, "R_H_over_R", cut=False)
    width = width_study(series_w)
    table = constants_table(runs, hs)
    record = {
        "what": "the laws at R/d 25-400 and their dependence on R/d (benchmarks/grain_size.py)",
        "date": datetime.datetime.now().isoformat(timespec="seconds"), "commit": git_commit(),
        "command": "python benchmarks/grain_size.py " + " ".join(argv or sys.argv[1:]),
        "commands": [" ".join(a) for _, _, a in run_commands(Path(args.root), args.nice)],
        "walls": walls, "kappa": KAPPA, "span": SPAN,
        "runs": {str(rd): {k: v for k, v in r.items() if k not in ("summary", "fits", "preset")}
                 | {"fits": {law: r["fits"][law] for law in ("position", "width", "axial")}}
                 for rd, r in sorted(runs.items())},
        "width": width, "constants": table,
        "scale_with_width": scale_with_width(table, series_w),
        "position": position_spread(series_rh),
        "position_factors": position_factors(series_rh)}
    record = jsonable(record, "grain_size")
    out = REPO / (args.out + ".json")
    out.write_text(json.dumps(record, indent=1) + "\n")
    fac = width["factors"]
    sl = [w for w in width["pooled_sliding"] if "gamma" in w]
    extra = {"source": f"benchmarks/grain_size.json ({record['date']}, commit {record['commit']})",
             "H_star": {k: {"R_over_d": v["R_over_d"], "value": v["value"],
                            "interval": v["interval"]}
                        for k, v in table.items() if k.startswith("H_star[")},
             "sigma": {k: table["sigma"][k] for k in ("R_over_d", "value", "interval")}
             if "sigma" in table else None}
    pf = record["position_factors"]
    psl = [w for w in pf["pooled_sliding"] if "gamma" in w]
    cur = width.get("pooled_curvature")
    data = gs.dependence_table(fac, sl[0], sl[-1], extra=extra,
                               position=(pf["factors"], psl[0], psl[-1]),
                               curvature=cur if cur and "gamma" in cur else None)
    (REPO / args.data).write_text(json.dumps(jsonable(data, "dependence"), indent=1) + "\n")
    if args.coverage:
        record["coverage"] = [coverage_compare(REPO / cache, int(rd))
                              for rd, cache in args.coverage]
        out.write_text(json.dumps(jsonable(record, "grain_size"), indent=1) + "\n")
    draw(record, REPO / "renders")
    print(f"wrote {out}, {args.data}, renders/grain_size_width.png, "
          f"renders/grain_size_transition.png")


if __name__ == "__main__":
    main()
