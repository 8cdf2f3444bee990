"""Soak: one case of at least 10^6 bands, with the resident memory of the process measured
along the way (VmRSS from /proc/self/status), to show that a long run does not grow.

    python benchmarks/soak.py                    # R/d = 40, 8 replicas x 125 000 bands (~1e6)
    python benchmarks/soak.py --bands 2000       # a quick check of the script itself

The case runs through `simulate` as a scenario run does, with a checkpoint in a temporary
folder every `--checkpoint-seconds` (default: the run default), so the checkpoint path is
soaked too. Memory is read after the first chunk (engine built, kernels compiled: "start"),
at about 50 points of the run, after the last chunk ("end", before the export), and after the
export. The per-band records (replicas x bands of kind, end node and cost) are allocated at
the start but their pages are touched as bands are recorded, so up to their size
(`records_bytes`) of growth is the records themselves, not a leak.

Writes benchmarks/soak.json (or --out) and prints the numbers.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def rss_bytes(field: str = "VmRSS") -> int:
    """Resident set size (or VmHWM, its peak) of this process, in bytes."""
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(field + ":"):
                return int(line.split()[1]) * 1024
    raise RuntimeError(f"{field} not in /proc/self/status")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--R-over-d", type=int, default=40)
    ap.add_argument("--H-over-R", type=float, default=0.5)
    ap.add_argument("--lam", type=float, default=1.0)
    ap.add_argument("--replicas", type=int, default=8)
    ap.add_argument("--bands", type=int, default=125_000, help="bands per replica")
    ap.add_argument("--burn-in", type=int, default=100)
    ap.add_argument("--checkpoint-seconds", type=float, default=None)
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--out", default=str(HERE / "soak.json"))
    args = ap.parse_args(argv)

    from taichi_shear import Case, simulate
    from taichi_shear.runs.checkpoint import CHECKPOINT_SECONDS, CaseCheckpoint
    from taichi_shear.model.engine.runtime import init_taichi

    every = CHECKPOINT_SECONDS if args.checkpoint_seconds is None else args.checkpoint_seconds
    rss_import = rss_bytes()
    init_taichi("cpu", args.threads)
    case = Case(H_over_R=args.H_over_R, lam=args.lam, R_over_d=args.R_over_d,
                replicas=args.replicas, bands=args.bands, burn_in=args.burn_in)
    total = case.replicas * (case.bands + case.burn_in)
    samples = []                     # (steps per replica, seconds, rss bytes)
    t0 = time.perf_counter()
    every_steps = max(1, (case.bands + case.burn_in) // 50)
    saves = [0]

    def progress(steps):
        if not samples or steps - samples[-1][0] >= every_steps or steps == case.bands + case.burn_in:
            samples.append((steps, time.perf_counter() - t0, rss_bytes()))

    with tempfile.TemporaryDirectory() as tmp:
        cp = CaseCheckpoint(Path(tmp), 0, case, 0, every)
        real_save = cp.save

        def save(state):
            saves[0] += 1
            real_save(state)
        cp.save = save
        result = simulate(case, progress=progress, checkpoint=cp)
        checkpoint_bytes = (Path(tmp) / "checkpoint.npz").stat().st_size if saves[0] else 0
    seconds = time.perf_counter() - t0
    rss_after_export = rss_bytes()
    start, end = samples[0][2], samples[-1][2]
    records_bytes = case.replicas * case.bands * (1 + 2 * 4 + 8)
    out = {
        "command": " ".join(["python benchmarks/soak.py", *(argv if argv is not None else sys.argv[1:])]),
        "case": case.label(), "R_over_d": case.R_over_d, "stencil": case.stencil,
        "replicas": case.replicas, "bands_per_replica": case.bands, "burn_in": case.burn_in,
        "bands_total": total, "seconds": seconds, "bands_per_s": total / result.seconds,
        "checkpoints_saved": saves[0], "checkpoint_seconds": every,
        "checkpoint_file_bytes": checkpoint_bytes,
        "rss_after_import_bytes": rss_import,
        "rss_start_bytes": start, "rss_end_bytes": end, "rss_growth_bytes": end - start,
        "rss_after_export_bytes": rss_after_export, "rss_peak_bytes": rss_bytes("VmHWM"),
        "records_bytes": records_bytes,
        "samples": [{"steps": s, "seconds": round(t, 3), "rss_bytes": r} for s, t, r in samples],
        "R_H_over_R": result.R_H.to_json() if result.R_H is not None else None,
        "machine": {"platform": platform.platform(), "cpus": os.cpu_count()},
    }
    Path(args.out).write_text(json.dumps(out, indent=2) + "\n")
    mib = 1 / 2 ** 20
    print(f"{total} bands ({case.replicas} x {case.bands + case.burn_in}) of {case.label()}, "
          f"R/d = {case.R_over_d}, stencil {case.stencil}: {seconds:.0f} s, "
          f"{out['bands_per_s']:.0f} bands/s, {saves[0]} checkpoints")
    print(f"resident memory: start {start * mib:.1f} MiB, end {end * mib:.1f} MiB "
          f"(growth {(end - start) * mib:+.1f} MiB; the records are {records_bytes * mib:.1f} MiB), "
          f"after export {rss_after_export * mib:.1f} MiB, peak {out['rss_peak_bytes'] * mib:.1f} MiB")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
