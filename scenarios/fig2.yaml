# Fig. 2 of the paper: occurrence probability of the instantaneous band on the vertical
# section, rows H/R = 0.48 ... 1.10, columns g~ = 0.01, 1, 100, all under the lid P~ = 1.
name: fig2
description: Gravity turns closed shear zones into open ones (paper Fig. 2)
model: fluctuating
accuracy: paper                  # stencil, replicas, bands, burn-in: the measured 'paper' level
lattice: {R_over_d: 100}         # the paper's grain size
fluctuations: {distribution: lognormal, width: 0.25, radius: 1.3}   # the calibrated default
sampling: {seed: 2}
grid: {H_over_R: [0.48, 0.55, 0.77, 0.88, 1.10], g: [0.01, 1, 100], P: [1]}
renders: [fig2, cases]
# The fast preset is a smoke test, not a cheaper version of the same answer: R/d is the grain
# size, so R_over_d 30-40 is a layer of coarser grains (other W_H/R and crossover heights).
# For the same physics at a lower cost use --set accuracy=draft.
presets:
  fast: {lattice: {R_over_d: 40}, sampling: {bands: 600, burn_in: 150}}
