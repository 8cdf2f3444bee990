"""CPU time per band of two engines in one process: the steadiest speed comparison here.

On this 2-vCPU VM the rate of a whole `bench engine` run moves by 10-15 % from process to
process, more than most changes to the kernels. Timing both engines in the same process,
fresh engines each round, alternating which goes first, cancels most of that. Each round
runs the same bands (Case default, H/R 0.7, lam 1, 8 replicas, f64, no maps, seed 1) on
both, times `advance` with time.process_time (both threads) and checks that both recorded
the same bands (ends and costs, bit for bit).

The other engine is a copy of another commit's package under another name:

    git worktree add /tmp/base <commit>
    mkdir -p /tmp/basepkg && cp -r /tmp/base/taichi_shear /tmp/basepkg/taichi_shear_base
    PYTHONPATH=/tmp/basepkg python benchmarks/cpu_ab.py 100 400     # ROUNDS=6 by default

Prints, per R/d, the median CPU microseconds per band-replica of each and the median (min,
max) over rounds of new / base.
"""
import importlib
import os
import sys
import time

import numpy as np

os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")


def main(argv=None) -> int:
    from taichi_shear.model.case import Case
    from taichi_shear.model.lattice import Lattice
    from taichi_shear.model.engine.runtime import init_taichi
    from taichi_shear.model.strengths import Strengths

    sizes = [int(a) for a in (argv if argv is not None else sys.argv[1:])] or [100, 400]
    init_taichi("cpu", int(os.environ.get("THREADS", "2")))
    engines = {"base": importlib.import_module(
                   os.environ.get("BASE", "taichi_shear_base") + ".model.engine").BandEngine,
               "new": importlib.import_module("taichi_shear.model.engine.band_engine").BandEngine}
    rounds = int(os.environ.get("ROUNDS", "6"))
    same_everywhere = True
    for R in sizes:
        d = Case(H_over_R=0.7, lam=1.0)
        lat = Lattice(0.7, R, d.stencil, 1.0, move_cost=d.move_cost)
        nb = {50: 600, 100: 300, 200: 100, 400: 40}.get(R, 40)
        cpu = {k: [] for k in engines}
        records = {}
        for r in range(rounds):
            for name in (("base", "new") if r % 2 == 0 else ("new", "base")):
                eng = engines[name](lat, Strengths(d.distribution, d.width), 8, nb + 20, 0,
                                    d.radius, 1, "f64", False, False)
                eng.advance(20)
                t0 = time.process_time()
                eng.advance(nb)
                cpu[name].append(1e6 * (time.process_time() - t0) / (8 * nb))
                records[name] = (eng.rec_end.to_numpy().tobytes(),
                                 eng.rec_cost.to_numpy().tobytes())
        same = records["base"] == records["new"]
        same_everywhere &= same
        ratio = np.array(cpu["new"]) / np.array(cpu["base"])
        print(f"R/d {R}: base {np.median(cpu['base']):.0f} us, new {np.median(cpu['new']):.0f} us "
              f"per band-replica; new/base {np.median(ratio):.3f} (min {ratio.min():.3f}, max "
              f"{ratio.max():.3f}) over {rounds} rounds; same bands: {same}")
    return 0 if same_everywhere else 1


if __name__ == "__main__":
    sys.exit(main())
