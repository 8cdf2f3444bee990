"""Engine speed against the scipy baseline, measured in one run: `python benchmarks/bench_engine.py`.

Same as `taichi-shear bench engine --json`; kept here so every benchmark lives in benchmarks/.
"""
import json
import sys

from taichi_shear.bench import bench_engine

if __name__ == "__main__":
    seconds = float(sys.argv[1]) if len(sys.argv) > 1 else 5.0
    print(json.dumps(bench_engine(seconds=seconds), indent=2))
