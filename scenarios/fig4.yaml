# Fig. 4a,b,d,e: R_H against g~ and against lam = g~/P~ for several heights and lids,
# W_H and Omega_H(0) against H. Two lids, so that the collapse onto lam can be seen.
name: fig4
description: Universal characteristics of shear zones (paper Fig. 4a, b, d, e)
model: fluctuating
accuracy: paper                  # stencil, replicas, bands, burn-in: the measured 'paper' level
lattice: {R_over_d: 100}         # the paper's grain size
fluctuations: {distribution: lognormal, width: 0.25, radius: 1.3}   # the calibrated default
sampling: {seed: 4}
grid:
  H_over_R: [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0]
  g: [0.01, 0.1, 1, 10, 100]
  P: [1, 4]
renders: [fig4]
# The fast preset is a smoke test, not a cheaper version of the same answer: R/d is the grain
# size, so R_over_d 30-40 is a layer of coarser grains (other W_H/R and crossover heights).
# For the same physics at a lower cost use --set accuracy=draft.
presets:
  fast:
    lattice: {R_over_d: 30}
    sampling: {bands: 300, burn_in: 100}
    grid: {H_over_R: [0.2, 0.4, 0.6, 0.8, 1.0], g: [0.01, 1, 100], P: [1, 4]}
