"""The model: a Case in, a Result out.

physics (pressure, lam), lattice (grains, stencils, move costs), strengths (P(mu_eff)), case
(one configuration), accuracy (the numerical levels), kernels and engine (the fluctuating band
in Taichi; heap, stencil, search and repair are the kernels' parts: the queue, the moves, the
A* search of a band, the lower bound kept consistent), runtime (ti.init), observables
(estimates with errors), simulate (Case -> Result), reference (the same band with scipy), narrow and narrow_geodesic (the continuum band).
Nothing here knows scenarios, run directories or figures.
"""
import os as _os

# Every `import taichi` of the package is below this folder, and the first one decides: no
# version check (these machines have no network) and no banner on stdout, which belongs to
# --json output (`taichi-shear bench engine --breakdown --json` imports the engine first).
_os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")
_os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "False")
