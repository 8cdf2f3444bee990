"""Are two run folders the same results? The check behind "a speed-up never changes a number".

    python benchmarks/compare_runs.py DIR_A DIR_B [--ignore KEY ...]

Compares summary.json without wall times ("seconds") and without the keys given to --ignore
(e.g. `nodes_settled`, the engine's own work count, when the engine itself changed), every
array of every cases/NNN.npz byte for byte (dtype included), and fits.json if either has one.
Prints what differs and a one-line verdict; exit status 0 when identical, 1 otherwise.

The usual use: the same scenarios from two checkouts, e.g.

    git worktree add /tmp/before <commit>
    PYTHONPATH=/tmp/before taichi-shear run scenarios/quickstart.yaml --out /tmp/q_before --quiet
    taichi-shear run scenarios/quickstart.yaml --out /tmp/q_after --quiet
    python benchmarks/compare_runs.py /tmp/q_before /tmp/q_after
"""
import argparse
import json
import sys
from pathlib import Path

import numpy as np


def _strip(obj, ignore):
    if isinstance(obj, dict):
        return {k: _strip(v, ignore) for k, v in obj.items() if k not in ignore}
    if isinstance(obj, list):
        return [_strip(v, ignore) for v in obj]
    return obj


def compare(a: Path, b: Path, ignore=()) -> bool:
    ignore = {"seconds", *ignore}
    same = True
    sa, sb = (_strip(json.loads((d / "summary.json").read_text()), ignore) for d in (a, b))
    if sa != sb:
        same = False
        print("summary.json differs")
        for i, (x, y) in enumerate(zip(sa.get("cases", []), sb.get("cases", []))):
            if x != y:
                print(f"  case {i}:", {k: (x.get(k), y.get(k)) for k in sorted(set(x) | set(y))
                                       if x.get(k) != y.get(k)})
    names = sorted(p.name for p in (a / "cases").glob("*.npz"))
    if names != sorted(p.name for p in (b / "cases").glob("*.npz")):
        print("the case files differ")
        return False
    n_arrays = 0
    for name in names:
        with np.load(a / "cases" / name) as x, np.load(b / "cases" / name) as y:
            if sorted(x.files) != sorted(y.files):
                same = False
                print(f"{name}: other arrays")
                continue
            for k in x.files:
                n_arrays += 1
                if x[k].dtype != y[k].dtype or x[k].tobytes() != y[k].tobytes():
                    same = False
                    print(f"{name}: {k} differs")
    fa, fb = a / "fits.json", b / "fits.json"
    if fa.exists() or fb.exists():
        fits_same = fa.exists() and fb.exists() and fa.read_bytes() == fb.read_bytes()
        same &= fits_same
        print("fits.json", "identical" if fits_same else "DIFFERS")
    print(f"{a} vs {b}: {len(names)} case files, {n_arrays} arrays:",
          "IDENTICAL" if same else "DIFFERENT")
    return same


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("a", type=Path)
    p.add_argument("b", type=Path)
    p.add_argument("--ignore", nargs="*", default=[], help="summary keys to leave out")
    args = p.parse_args(argv)
    for d in (args.a, args.b):
        if not (d / "summary.json").is_file():
            print(f"compare_runs: {d} is not a finished run folder (no summary.json)",
                  file=sys.stderr)
            return 2
    return 0 if compare(args.a, args.b, args.ignore) else 1


if __name__ == "__main__":
    sys.exit(main())
