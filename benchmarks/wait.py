"""What a user waits for: the wall time of a run against its compute, with the start-up and
the drawing of each figure kind measured on their own.

    python benchmarks/wait.py                       # the quickstart and fig2 fast, 2 repeats
    python benchmarks/wait.py --baseline 5ce0dec    # and the package at that commit, interleaved
    python benchmarks/wait.py --all-figures         # also fig5b, laws and linear_law
    python benchmarks/wait.py --show                # the tables of the latest record

Runs, each a fresh `python -m taichi_shear run ... --quiet` into a new folder, Taichi's
kernels cached (the start-up runs below warm the cache first):

* the quickstart as shipped (renders: cases, animation) and scenarios/fig2.yaml with
  `--set preset=fast` (renders: fig2, cases); wall = the command's wall time, compute = the
  sum of the cases' `seconds` in summary.json, ratio = wall / compute; and after each, the
  same run with `--set renders=[]`: what the figures add to the wall time, and the wall
  time against that run's compute (the figures are drawn while the cases compute, so they
  also lengthen the compute a run records, which this shows);
* start-up: the same scenario with one band per replica and no figures, so nearly all of it
  is what comes before the first band (imports, validation, ti.init, kernels from the offline
  cache, the engine's set-up), warm (the user's cache) and, for this checkout, cold (a fresh
  TI_OFFLINE_CACHE_FILE_PATH: every kernel compiled);
* drawing: each figure kind of those runs drawn again, in a process of its own
  (draw_figures, after importing matplotlib and scipy, whose import is given apart).

With --baseline COMMIT the package as it was at that commit (`git archive`) runs the same
commands, alternating with this checkout's, so both see the same load (each command runs
with `python -P`, so that PYTHONPATH, not the working directory, picks the package). The machine may be
shared: the load average is recorded before and after, and each repeat is given.

Appends the run to benchmarks/wait.json (a list of dated runs, each with its commit) unless
--no-record, and prints the tables.
"""
from __future__ import annotations

import argparse
import datetime
import json
import os
import shutil
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
RECORD = HERE / "wait.json"

SCENARIOS = {
    "quickstart": ["scenarios/quickstart.yaml"],
    "fig2_fast": ["scenarios/fig2.yaml", "--set", "preset=fast"],
}
#: The limits of the issue this benchmark answers: wall / compute, kernels cached.
TARGETS = {"quickstart": 3.0, "fig2_fast": 1.8}
#: Figure kinds drawn again from each run (--all-figures adds the runs of EXTRA_RUNS).
KINDS = {"quickstart": ["cases", "animation"], "fig2_fast": ["cases", "fig2", "fig3", "fig4"]}
EXTRA_RUNS = {
    "fig5b_fast": (["scenarios/fig5b.yaml", "--set", "preset=fast"], ["fig5b"]),
    "laws_fast": (["scenarios/laws.yaml", "--set", "preset=fast"], ["laws"]),
    "linear": (["scenarios/linear.yaml"], ["cases", "linear_law"]),
}
# A start-up run: the scenario with one band per replica and nothing drawn.
STARTUP_SET = ["--set", "sampling.bands=1", "--set", "sampling.burn_in=0", "--set", "renders=[]"]

_DRAW = r"""
import json, resource, sys, time
t0 = time.perf_counter()
from taichi_shear.renders import draw_figures
from taichi_shear.renders import common
getattr(common, "pyplot", lambda: __import__("matplotlib.pyplot"))()
import taichi_shear.model.narrow.band
t1 = time.perf_counter()
run, out, kind = sys.argv[1:4]
c0 = time.process_time()
ch0 = resource.getrusage(resource.RUSAGE_CHILDREN)
paths, errors = draw_figures(run, out_dir=out, figures=[kind])
ch1 = resource.getrusage(resource.RUSAGE_CHILDREN)
print(json.dumps({"import_s": t1 - t0, "draw_s": time.perf_counter() - t1,
                  "cpu_s": time.process_time() - c0 + (ch1.ru_utime + ch1.ru_stime)
                  - (ch0.ru_utime + ch0.ru_stime),
                  "files": len(paths), "errors": errors}))
"""


def _load() -> list:
    return [round(x, 2) for x in os.getloadavg()]


def _git(*args) -> str:
    return subprocess.run(["git", *args], cwd=ROOT, check=True, capture_output=True,
                          text=True).stdout.strip()


def _tree_of(commit: str, into: Path) -> Path:
    """The package as it was at `commit`, extracted under `into` (for PYTHONPATH)."""
    into.mkdir(parents=True)
    data = subprocess.run(["git", "archive", commit, "taichi_shear"], cwd=ROOT, check=True,
                          capture_output=True).stdout
    tar = into / "tree.tar"
    tar.write_bytes(data)
    with tarfile.open(tar) as t:
        t.extractall(into, filter="data")
    tar.unlink()
    return into


def _run(tree: Path, args, out: Path, env_extra=None) -> dict:
    """One `python -m taichi_shear run` with PYTHONPATH=tree: its wall time and compute."""
    env = dict(os.environ, PYTHONPATH=str(tree), **(env_extra or {}))
    t0 = time.perf_counter()
    # -P: the working directory (this checkout) is not put first on sys.path, so PYTHONPATH
    # decides which package runs
    proc = subprocess.run([sys.executable, "-P", "-m", "taichi_shear", "run", *args, "--out",
                           str(out), "--quiet"], cwd=ROOT, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    print(f"  {tree.name or tree}: run {' '.join(args)}: {wall:.1f} s", file=sys.stderr,
          flush=True)
    if proc.returncode != 0:
        raise SystemExit(f"run {' '.join(args)} failed ({proc.returncode}): "
                         f"{proc.stderr.strip()[-400:]}")
    summary = json.loads((out / "summary.json").read_text())
    compute = sum(float(c["seconds"]) for c in summary["cases"])
    return {"wall_s": round(wall, 3), "compute_s": round(compute, 3),
            "ratio": round(wall / compute, 3)}


def _draw(tree: Path, run_dir: Path, kind: str, out: Path) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree))
    proc = subprocess.run([sys.executable, "-P", "-c", _DRAW, str(run_dir), str(out), kind],
                          cwd=ROOT, env=env, capture_output=True, text=True)
    if proc.returncode != 0:
        raise SystemExit(f"drawing {kind} of {run_dir} failed: {proc.stderr.strip()[-400:]}")
    got = json.loads(proc.stdout.strip().splitlines()[-1])
    return {k: round(v, 3) if isinstance(v, float) else v for k, v in got.items()}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=2, help="runs of each scenario (default 2)")
    ap.add_argument("--baseline", default=None, help="a commit: its package runs alongside")
    ap.add_argument("--all-figures", action="store_true",
                    help="also run fig5b, laws (fast presets) and linear, to draw their kinds")
    ap.add_argument("--no-cold", action="store_true", help="skip the cold-cache start-up")
    ap.add_argument("--no-record", action="store_true", help=f"do not append to {RECORD.name}")
    ap.add_argument("--show", action="store_true",
                    help=f"print the tables of the latest record in {RECORD.name}; run nothing")
    args = ap.parse_args(argv)
    if args.show:
        _print(json.loads(RECORD.read_text())[-1])
        return

    work = Path(tempfile.mkdtemp(prefix="wait_"))
    trees = {"current": ROOT}
    if args.baseline:
        trees = {"baseline": _tree_of(args.baseline, work / "baseline"), "current": ROOT}
    rec = {"date": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
           "commit": _git("rev-parse", "--short", "HEAD"),
           "dirty": bool(_git("status", "--porcelain", "--", "taichi_shear")),
           "baseline": _git("rev-parse", "--short", args.baseline) if args.baseline else None,
           "cores": len(os.sched_getaffinity(0)), "load_before": _load(),
           "command": " ".join(["python", "benchmarks/wait.py", *(argv or sys.argv[1:])])}
    try:
        # start-up, which also warms the kernel cache of both trees
        startup = {}
        for name, sargs in SCENARIOS.items():
            for label, tree in trees.items():
                _run(tree, [*sargs, *STARTUP_SET], work / f"su_{label}_{name}_0")
                warm = _run(tree, [*sargs, *STARTUP_SET], work / f"su_{label}_{name}_1")
                entry = {"warm_s": warm["wall_s"]}
                if not args.no_cold and label == "current":
                    cache = work / f"cache_{label}_{name}"
                    cold = _run(tree, [*sargs, *STARTUP_SET], work / f"su_{label}_{name}_c",
                                {"TI_OFFLINE_CACHE_FILE_PATH": str(cache)})
                    entry["cold_s"] = cold["wall_s"]
                startup.setdefault(label, {})[name] = entry
        rec["startup"] = startup
        runs = {label: {name: [] for name in SCENARIOS} for label in trees}
        last = {}
        for r in range(args.repeats):
            for name, sargs in SCENARIOS.items():
                for label, tree in trees.items():
                    out = work / f"run_{label}_{name}_{r}"
                    row = _run(tree, sargs, out)
                    # the same run drawing nothing: what the figures add to the wall time
                    bare = _run(tree, [*sargs, "--set", "renders=[]"],
                                work / f"bare_{label}_{name}_{r}")
                    row.update(bare_wall_s=bare["wall_s"], bare_compute_s=bare["compute_s"],
                               figures_add_s=round(row["wall_s"] - bare["wall_s"], 3))
                    runs[label][name].append(row)
                    last[label, name] = out
        rec["runs"] = runs
        rec["median_ratio"] = {label: {name: round(statistics.median(x["ratio"] for x in rows), 3)
                                       for name, rows in by.items()} for label, by in runs.items()}
        draw_runs = {name: (last.get(("current", name)), KINDS[name]) for name in SCENARIOS}
        if args.all_figures:
            for name, (sargs, kinds) in EXTRA_RUNS.items():
                out = work / f"extra_{name}"
                _run(ROOT, sargs, out)
                draw_runs[name] = (out, kinds)
        drawing = {label: {} for label in trees}
        for name, (run_dir, kinds) in draw_runs.items():
            for kind in kinds:
                for label, tree in trees.items():
                    drawing[label][f"{name}:{kind}"] = _draw(
                        tree, run_dir, kind, work / f"draw_{label}_{name}_{kind}")
        rec["drawing"] = drawing
        rec["load_after"] = _load()
    finally:
        shutil.rmtree(work, ignore_errors=True)
    _print(rec)
    if not args.no_record:
        runs_so_far = json.loads(RECORD.read_text()) if RECORD.exists() else []
        runs_so_far.append(rec)
        RECORD.write_text(json.dumps(runs_so_far, indent=1) + "\n")
        print(f"appended to {RECORD}")


def _print(rec):
    print(f"{rec['date']}  commit {rec['commit']}{' (dirty)' if rec['dirty'] else ''}  "
          f"{rec['cores']} cores  load {rec['load_before']} -> {rec['load_after']}")
    # wall / bare compute: against the compute of the same run drawing nothing (drawing
    # alongside the engine on shared cores lengthens the compute a run records)
    print("\n| code | scenario | wall s | compute s | wall/compute | target | "
          "wall without figures s (its compute s) | the figures add s | wall / that compute |")
    print("|---|---|---|---|---|---|---|---|---|")
    for label, by in rec["runs"].items():
        for name, rows in by.items():
            for row in rows:
                bare = (f"{row['bare_wall_s']:.2f} ({row['bare_compute_s']:.2f}) | "
                        f"{row['figures_add_s']:.2f} | "
                        f"{row['wall_s'] / row['bare_compute_s']:.2f}"
                        if "bare_wall_s" in row else "— | — | —")
                print(f"| {label} | {name} | {row['wall_s']:.2f} | {row['compute_s']:.2f} | "
                      f"{row['ratio']:.2f} | {TARGETS[name]:g} | {bare} |")
    print("\nmedian wall/compute:", json.dumps(rec["median_ratio"]))
    strict = {label: {name: round(statistics.median(r["wall_s"] / r["bare_compute_s"]
                                                    for r in rows), 3)
                      for name, rows in by.items() if rows and "bare_compute_s" in rows[0]}
              for label, by in rec["runs"].items()}
    print("median wall / compute without figures:", json.dumps(strict))
    print("\n| code | scenario | start-up warm s | start-up cold s |")
    print("|---|---|---|---|")
    for label, by in rec["startup"].items():
        for name, e in by.items():
            cold = f"{e['cold_s']:.2f}" if "cold_s" in e else "not measured (--no-cold)"
            print(f"| {label} | {name} | {e['warm_s']:.2f} | {cold} |")
    print("\n| code | run:figure | files | draw wall s | draw CPU s (all processes) | import s |")
    print("|---|---|---|---|---|---|")
    for label, by in rec["drawing"].items():
        for key, d in by.items():
            bad = f" (errors: {d['errors']})" if d["errors"] else ""
            print(f"| {label} | {key} | {d['files']}{bad} | {d['draw_s']:.2f} | {d['cpu_s']:.2f} | "
                  f"{d['import_s']:.2f} |")


if __name__ == "__main__":
    main()
