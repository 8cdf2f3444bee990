"""Engine speed against the scipy baseline, measured in one run: `python benchmarks/bench_engine.py`.

    python benchmarks/bench_engine.py [SECONDS]        # = taichi-shear bench engine --json
    python benchmarks/bench_engine.py breakdown [R/d ...]   # where a band's time goes

The first form is the same as `taichi-shear bench engine --json` (ratios at R/d 50-400,
scipy measured at each, and the scaling exponent); the second prints bench_breakdown: each
step of a band timed on its own, and the nodes expanded and lowered per band. Kept here so every
benchmark lives in benchmarks/; results and commands are in benchmarks/engine.md.
"""
import json
import sys

from taichi_shear.study.bench import bench_breakdown, bench_engine, format_breakdown

if __name__ == "__main__":
    if sys.argv[1:2] == ["breakdown"]:
        sizes = [int(a) for a in sys.argv[2:]] or [100, 400]
        for R in sizes:
            out = bench_breakdown(R_over_d=R, bands=150 if R <= 100 else 30,
                                  warm_up=20 if R <= 100 else 10)
            print(format_breakdown(out))
            print(json.dumps(out))
    else:
        seconds = float(sys.argv[1]) if len(sys.argv) > 1 else 5.0
        print(json.dumps(bench_engine(seconds=seconds), indent=2))
