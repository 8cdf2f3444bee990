# A first look: a free-surface layer and a lidded one, at modest resolution.
# Runs in well under a minute on 2 cores (Taichi compile included).
name: quickstart
description: Free surface vs a lid at Earth gravity, H/R = 0.5
model: fluctuating
lattice: {R_over_d: 40}          # coarse grains: a quick look, not the paper's R/d = 100
fluctuations: {distribution: lognormal, width: 0.25, radius: 1.3}   # the calibrated default
sampling: {seed: 1}              # replicas, bands, burn-in: accuracy 'standard' (the default)
cases:
  - {H_over_R: 0.5, g: 1, P: 0}     # free surface (lam = inf)
  - {H_over_R: 0.5, g: 1, P: 1}     # under a lid of the reference pressure (lam = 1)
  - {H_over_R: 0.8, g: 1, P: 1}     # deeper: the band closes into a dome
renders: [cases, animation]
animation: {case: 1, bands: 60}
