# Data for the scaling laws (taichi-shear fit DIR): open bands over a wide range of lam for
# the position and width laws, and heights past the transition for the axial decay.
name: laws
description: Heights x lam grid for the position, width and axial-velocity laws
model: fluctuating
accuracy: standard
# The knobs pinned (the 'standard' level's when the laws were calibrated), so the laws stay this
# run when a level is re-chosen: the fits weigh each point by its own jackknife error.
lattice: {R_over_d: 100, stencil: 32}   # the paper's grain size
fluctuations: {distribution: lognormal, width: 0.25, radius: 1.3}   # the calibrated default
sampling: {replicas: 8, bands: 500, burn_in: 200, seed: 6}
numerics: {precision: f64}
grid:
  H_over_R: [0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.45, 0.5, 0.55, 0.6, 0.65, 0.7, 0.75, 0.8, 0.9, 1.0, 1.1, 1.2]
  lam: [0.01, 0.03, 0.1, 0.3, 1, 3, 10, 100, inf]
renders: [fig4, laws]            # laws: fits.json and Figs. 4c-f, fitted at the end of the run
# Each lam's open -> closed crossover resolved to one lattice row (one grain), its tail sampled
# to >= 20 open bands or a bound below 1e-3 (taichi_shear/study/transition.py): the axial law's data.
transitions: {min_open_bands: 20, floor: 1.0e-3}
# The fast preset is a smoke test, not a cheaper version of the same answer: R/d is the grain
# size, so R_over_d 30-40 is a layer of coarser grains (other W_H/R and crossover heights).
# For the same physics at a lower cost use --set accuracy=draft.
presets:
  fast:
    lattice: {R_over_d: 30}
    sampling: {bands: 300, burn_in: 100}
    grid:
      H_over_R: [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0, 1.2]
      lam: [0.01, 0.1, 1, 10, inf]
    transitions: {lam: [0.01, 1, inf]}
