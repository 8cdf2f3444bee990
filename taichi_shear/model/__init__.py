"""The model: a Case in, a Result out.

physics (pressure, lam), lattice (grains, stencils, move costs), strengths (P(mu_eff)), case
(one configuration), accuracy (the numerical levels), kernels and engine (the fluctuating band
in Taichi; heap, stencil and repair are the kernels' parts: the queue, the moves, the warm
start), runtime (ti.init), observables (estimates with errors), simulate (Case -> Result),
reference (the same band with scipy), narrow and narrow_geodesic (the continuum band).
Nothing here knows scenarios, run directories or figures.
"""
