# Fig. 5b: the band position R_h inside the bulk for H/R = 0.55 at lam = 0.25, 0.5 and inf,
# set as in the paper's simulations (g~ = 0.25, 0.5, 1 with P~ = 1, 1, 0), with the
# continuum narrow band overlaid.
name: fig5b
description: Band position inside the bulk, H/R = 0.55 (paper Fig. 5b)
model: fluctuating
lattice: {R_over_d: 100, stencil: 32}
fluctuations: {distribution: lognormal, width: 0.25, radius: 1.3}   # the calibrated default
sampling: {replicas: 16, bands: 4000, burn_in: 500, seed: 5}
cases:
  - {H_over_R: 0.55, g: 0.25, P: 1}
  - {H_over_R: 0.55, g: 0.5, P: 1}
  - {H_over_R: 0.55, g: 1, P: 0}
renders: [fig5b, cases]
# The fast preset is a smoke test, not a cheaper version of the same answer: R/d is the grain
# size, so R_over_d 30-40 is a layer of coarser grains (other W_H/R and crossover heights).
# Its sampling (16 x 4000 bands, for smooth R_h(h) profiles) is set here, so --set
# accuracy=draft changes only what this file leaves out.
presets:
  fast: {lattice: {R_over_d: 40}, sampling: {replicas: 8, bands: 800, burn_in: 200}}
