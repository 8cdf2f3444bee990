"""The model: a Case in, a Result out.

physics (pressure, lam), lattice (grains, stencils, move costs), strengths (P(mu_eff)), case
(one configuration), accuracy (the numerical levels), layers (a layered stack), linear (the
linear cell), observables (estimates with errors), simulate (Case -> Result), reference (the
same band with scipy). Two floors below: engine/ (the fluctuating band in Taichi: the engine
and its kernels) and narrow/ (the continuum band, with and without layers).
Nothing here knows scenarios, run directories or figures.
"""
import os as _os

# Every `import taichi` of the package is below this folder, and the first one decides: no
# version check (these machines have no network) and no banner on stdout, which belongs to
# --json output (`taichi-shear bench engine --breakdown --json` imports the engine first).
_os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")
_os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "False")
