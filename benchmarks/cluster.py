"""The cluster runner measured here, and projected on paper to 16, 64 and 256 cores.

    python benchmarks/cluster.py overhead [--reps 2]   # fig3 --set preset=fast: serial,
                                                       # --workers 2 -T 1, --workers 1 -T 2
    python benchmarks/cluster.py sample                # per-case times at the paper's
                                                       # resolution, one thread per case
    python benchmarks/cluster.py project               # laws and refined laws on 16/64/256 cores

Each stage adds its numbers to benchmarks/cluster.json (or --json); `project` prints the
tables of benchmarks/cluster.md.

overhead: `taichi-shear run scenarios/fig3.yaml --set preset=fast --set renders=[]` (55 cases,
R/d 30; renders off: they are the same client-side work either way) timed from outside, once
per configuration and repetition, interleaved. Taichi's offline cache is warmed first for both
thread counts (its key includes the thread count; a cold cache costs a compile in every
worker). From each cluster run's provenance.json: the start-up (command start to the first case
starting on a worker), the gap on a worker between one case finishing and its next starting
(scheduling and transfer), the in-task overhead (task wall time less the case's own set-up and
relaxation: Taichi's import and init in a fresh worker, the export, the arrays), and the tail
(last case finished to the command's end: summary, provenance, the move into place).

sample: 18 cases of fig3 at the paper's grain size and the 'paper' accuracy level (R/d 100, 32
neighbours, 8 replicas x (2000 + 200) bands, pinned on the command line; H/R in {0.1, 0.3, 0.5,
0.7, 0.9, 1.2} x g~ in {0.01, 1, 100}, P~ = 1, so lam = g~) on `--workers 2
--threads-per-worker 1`: each case's relaxation on one thread, from its provenance. These are
the per-case times the projection starts from.

project: on C = 16, 64, 256 cores (see ASSUMPTIONS): the laws scenario as it is (171 cases:
19 heights x 9 lam, accuracy 'standard': 8 x (500 + 200) bands), the same at accuracy 'paper'
(8 x (2000 + 200)), and a refined laws run at 'paper' (810 cases: H/R 0.1..1.2 in steps of
0.025 x 17 lam from 0.01 to 100 in quarter decades and lam = inf).
"""
from __future__ import annotations

import argparse
import datetime
import heapq
import json
import math
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
FIG3 = ROOT / "scenarios" / "fig3.yaml"
FAST = ["--set", "preset=fast", "--set", "renders=[]"]
# the knobs pinned to the values measured (whatever accuracy level the scenario file names)
SAMPLE = ["--set", "renders=[]", "--set", "lattice.stencil=32", "--set", "sampling.replicas=8",
          "--set", "sampling.bands=2000", "--set", "sampling.burn_in=200",
          "--set", "grid={H_over_R: [0.1, 0.3, 0.5, 0.7, 0.9, 1.2], g: [0.01, 1, 100], P: [1]}"]
CONFIGS = {"serial": [], "workers2_t1": ["--workers", "2", "--threads-per-worker", "1"],
           "workers1_t2": ["--workers", "1", "--threads-per-worker", "2"]}

ASSUMPTIONS = [
    "per-case relaxation time on one thread as measured in `sample` on this machine (2 shared "
    "cores, other work running: an upper bound for a quiet core); a laws case (H, lam) takes the "
    "time of the sample at the nearest lam (log scale; lam = inf takes lam = 100, the largest "
    "measured) interpolated linearly in H/R (the sample spans 0.1..1.2), scaled by bands per "
    "replica: (500 + 200)/(2000 + 200) for the 'standard' level (the relaxation's work, "
    "nodes_settled, scales so within 5 %: 196864 vs 597172 nodes at H/R 0.1, lam 100)",
    "a worker process runs one case at a time on T Taichi threads (T <= 8 = replicas: the engine "
    "runs one replica per thread); speed-up of T threads s(T) = T * 0.95**log2(T) (measured here: "
    "s(2) = 1.9, README 'Speed'); C cores = W workers x T threads, the best T in 1, 2, 4, 8",
    "cases start largest first (the runner's Dask priority), each on the first free worker "
    "(list scheduling, simulated); each case adds the measured per-case overhead (scheduling gap + "
    "in-task overhead of a warm worker) to its worker",
    "start-up: the workers of a running cluster are started beforehand; the first case on each "
    "worker pays Taichi's import, init and a warm kernel cache (measured in-task overhead of a "
    "worker's first case); a cold cache adds a compile per worker",
    "the client writes each case (one compressed npz + one JSON, both fsynced) one after another; "
    "its measured write time bounds the rate at which results can land",
    "the renders and fits are client-side and the same as a serial run's; not included",
]


def _run(args, out, env=None):
    cmd = [sys.executable, "-m", "taichi_shear", "run", str(FIG3), "--out", str(out), "--quiet",
           "--overwrite"] + args
    t0 = time.time()
    p = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=3600)
    wall = time.time() - t0
    if p.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)}: exit {p.returncode}: {p.stderr[-2000:]}")
    prov = json.loads((out / "provenance.json").read_text())
    return t0, wall, prov


def _ts(text):
    return datetime.datetime.fromisoformat(text).timestamp()


def analyse(t0, wall, prov):
    """Start-up, gaps, in-task overhead and tail of one cluster run (see the docstring)."""
    times = prov["timings"]
    out = {"wall_s": wall, "cases": len(times),
           "compute_s": sum(t["seconds"] + t.get("setup_seconds", 0.0) for t in times)}
    if "worker" not in times[0]:
        out["outside_cases_s"] = wall - out["compute_s"]
        return out
    by_worker = {}
    for t in times:
        by_worker.setdefault(t["worker"], []).append(t)
    gaps, first, later = [], [], []
    for ts in by_worker.values():
        ts.sort(key=lambda t: _ts(t["started"]))
        for i, t in enumerate(ts):
            extra = t["wall_seconds"] - t["seconds"] - t.get("setup_seconds", 0.0)
            (first if i == 0 else later).append(extra)
            if i:
                gaps.append(_ts(t["started"]) - _ts(ts[i - 1]["finished"]))
    mean = lambda xs: sum(xs) / len(xs) if xs else None  # noqa: E731
    out.update(workers=len(by_worker),
               startup_s=min(_ts(t["started"]) for t in times) - t0,
               tail_s=t0 + wall - max(_ts(t["finished"]) for t in times),
               gap_mean_s=mean(gaps), gap_max_s=max(gaps) if gaps else None,
               first_case_extra_mean_s=mean(first), later_case_extra_mean_s=mean(later),
               task_wall_sum_s=sum(t["wall_seconds"] for t in times))
    return out


def stage_overhead(args, doc):
    tmp = Path(tempfile.mkdtemp(prefix="cluster-bench-"))
    env = dict(os.environ, TI_SKIP_VERSION_CHECK="ON")
    try:
        for name in ("serial", "workers2_t1"):                  # warm the kernel cache
            _run(FAST + CONFIGS[name], tmp / f"warm_{name}", env)
        runs = {name: [] for name in CONFIGS}
        for rep in range(args.reps):
            for name, extra in CONFIGS.items():
                t0, wall, prov = _run(FAST + extra, tmp / f"{name}_{rep}", env)
                runs[name].append(analyse(t0, wall, prov))
                print(f"{name} rep {rep}: {wall:.1f} s", flush=True)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    n = runs["serial"][0]["cases"]
    serial = [r["wall_s"] for r in runs["serial"]]
    summary = {}
    for name in ("workers2_t1", "workers1_t2"):
        walls = [r["wall_s"] for r in runs[name]]
        summary[name] = {"wall_s": walls,
                         "per_case_overhead_vs_serial_s": [(w - s) / n for w, s in zip(walls, serial)]}
    doc["overhead"] = {"command": "taichi-shear run scenarios/fig3.yaml --set preset=fast "
                                  "--set renders=[] --quiet [--workers 2 --threads-per-worker 1 | "
                                  "--workers 1 --threads-per-worker 2]",
                       "cases": n, "serial_wall_s": serial, "runs": runs, "summary": summary}


def stage_sample(args, doc):
    tmp = Path(tempfile.mkdtemp(prefix="cluster-sample-"))
    env = dict(os.environ, TI_SKIP_VERSION_CHECK="ON")
    try:
        t0, wall, prov = _run(SAMPLE + CONFIGS["workers2_t1"], tmp / "run", env)
        summary = json.loads((tmp / "run" / "summary.json").read_text())
        # what the client writes per case: one case's arrays saved again, as the runner does
        from taichi_shear.results import load_case, save_npz
        writes = []
        for k in range(len(summary["cases"])):
            arrays = load_case(tmp / "run" / "cases" / f"{k:03d}.npz")
            meta = arrays.pop("meta")
            import numpy as np
            w0 = time.perf_counter()
            save_npz(tmp / "again.npz", dict(meta=np.array(json.dumps(meta)), **arrays))
            writes.append(time.perf_counter() - w0)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    cases = []
    for entry, t in zip(summary["cases"], sorted(prov["timings"], key=lambda t: t["case"])):
        cases.append({"H_over_R": entry["H_over_R"], "lam": entry["lam"],
                      "seconds": t["seconds"], "setup_seconds": t["setup_seconds"],
                      "wall_seconds": t["wall_seconds"], "nodes_settled": entry["nodes_settled"],
                      "fraction_open": entry["fraction_open"]})
    doc["sample"] = {"command": "taichi-shear run scenarios/fig3.yaml " + " ".join(
                         f"'{a}'" if " " in a else a for a in SAMPLE)
                     + " --workers 2 --threads-per-worker 1",
                     "wall_s": wall, "analysis": analyse(t0, wall, prov), "cases": cases,
                     "client_write_s": {"mean": sum(writes) / len(writes), "max": max(writes)}}


# --- the projection --------------------------------------------------------------------------
def _speedup(T):
    return T * 0.95 ** math.log2(T)


def _case_time(sample, H, lam):
    """One-thread time of a laws case from the sample (nearest lam in log, linear in H)."""
    lams = sorted({c["lam"] for c in sample})
    target = max(lams) if lam == "inf" or (isinstance(lam, float) and math.isinf(lam)) else lam
    near = min(lams, key=lambda x: abs(math.log(x) - math.log(target)))
    pts = sorted((c["H_over_R"], c["seconds"] + c["setup_seconds"]) for c in sample
                 if c["lam"] == near)
    if H <= pts[0][0]:
        return pts[0][1]
    for (h0, t0), (h1, t1) in zip(pts, pts[1:]):
        if H <= h1:
            return t0 + (t1 - t0) * (H - h0) / (h1 - h0)
    return pts[-1][1]


def _makespan(times, workers, per_case):
    """Largest first onto the first free worker; returns the finish of the last case."""
    free = [0.0] * workers
    heapq.heapify(free)
    for t in sorted(times, reverse=True):
        start = heapq.heappop(free)
        heapq.heappush(free, start + t + per_case)
    return max(free)


SAMPLED_BANDS = 2000 + 200         # bands per replica of the sample, burn-in included


def _laws_grid():
    H = [0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.45, 0.5, 0.55, 0.6, 0.65, 0.7, 0.75, 0.8, 0.9,
         1.0, 1.1, 1.2]
    lam = [0.01, 0.03, 0.1, 0.3, 1, 3, 10, 100, "inf"]
    return [(h, l) for h in H for l in lam]


def laws_cases():
    return _laws_grid(), (500 + 200) / SAMPLED_BANDS          # accuracy: standard


def laws_paper_cases():
    return _laws_grid(), 1.0                                   # accuracy: paper


def refined_cases():
    H = [round(0.1 + 0.025 * i, 3) for i in range(45)]
    lam = [10 ** (-2 + k / 4) for k in range(17)] + ["inf"]
    return [(h, l) for h in H for l in lam], 1.0               # accuracy: paper


def _dur(seconds):
    return f"{seconds:.0f} s" if seconds < 120 else f"{seconds / 60:.1f} min"


def stage_project(args, doc):
    sample = doc["sample"]["cases"]
    an = doc["sample"]["analysis"]
    over = doc.get("overhead", {}).get("runs", {}).get("workers2_t1", [])
    gaps = [r["gap_mean_s"] for r in over if r.get("gap_mean_s") is not None]
    later = [r["later_case_extra_mean_s"] for r in over if r.get("later_case_extra_mean_s") is not None]
    per_case = (sum(gaps) / len(gaps) if gaps else an["gap_mean_s"] or 0.0) + (
        sum(later) / len(later) if later else an["later_case_extra_mean_s"] or 0.0)
    first_extra = an["first_case_extra_mean_s"]
    write = doc["sample"]["client_write_s"]["mean"]
    out = {"assumptions": ASSUMPTIONS, "per_case_overhead_s": per_case,
           "first_case_extra_s": first_extra, "client_write_s": write, "runs": {}}
    for name, make in (("laws", laws_cases), ("laws_paper", laws_paper_cases),
                       ("refined_laws", refined_cases)):
        cases, scale = make()
        t1 = [_case_time(sample, h, l) * scale for h, l in cases]
        row = {"cases": len(cases), "one_thread_total_s": sum(t1),
               "this_machine_serial_s": sum(t1) / _speedup(2), "cores": {}}
        for C in (16, 64, 256):
            best = None
            for T in (1, 2, 4, 8):
                W = C // T
                times = [t / _speedup(T) for t in t1]
                span = first_extra + _makespan(times, W, per_case)
                span = max(span, len(cases) * write)          # the client's writing
                if best is None or span < best["makespan_s"]:
                    best = {"workers": W, "threads_per_worker": T, "makespan_s": span,
                            "longest_case_s": max(times),
                            "efficiency": sum(t1) / (C * span)}
            row["cores"][str(C)] = best
        out["runs"][name] = row
    doc["projection"] = out
    print(f"per-case overhead {per_case:.3f} s, first case on a worker +{first_extra:.2f} s, "
          f"client write {write * 1000:.0f} ms/case")
    print("| run | cases | serial here (2 cores) | 16 cores | 64 cores | 256 cores |")
    print("|---|---|---|---|---|---|")
    for name, row in out["runs"].items():
        cells = []
        for C in ("16", "64", "256"):
            b = row["cores"][C]
            cells.append(f"{_dur(b['makespan_s'])} ({b['workers']} x {b['threads_per_worker']}"
                         f", eff. {b['efficiency']:.2f})")
        print(f"| {name} | {row['cases']} | {_dur(row['this_machine_serial_s'])} | "
              + " | ".join(cells) + " |")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("stage", choices=["overhead", "sample", "project"])
    ap.add_argument("--reps", type=int, default=2)
    ap.add_argument("--json", default=str(HERE / "cluster.json"))
    args = ap.parse_args(argv)
    path = Path(args.json)
    doc = json.loads(path.read_text()) if path.exists() else {}
    doc.setdefault("machine", {"platform": platform.platform(), "cpus": os.cpu_count(),
                               "python": sys.version.split()[0]})
    {"overhead": stage_overhead, "sample": stage_sample, "project": stage_project}[args.stage](args, doc)
    path.write_text(json.dumps(doc, indent=1) + "\n")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
