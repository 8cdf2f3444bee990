# The linear split-bottom cell (issue 20): a trough whose bottom is split along a straight
# line, the half x < 0 sliding. Translation invariance along the split: a band costs
# int p mu ds (no r^2), and its continuum narrow band is the vertical line above the split.
# H/d = 80 grains (H/R = 2 at R/d = 40; R is the length of the reference pressure
# P0 = rho g_earth 0.1 R, so lam = 1 is a lid of 4 grains' weight). The width W_H against H
# is benchmarks/linear_width.py.
name: linear
description: Linear split-bottom cell, H/d = 80, free surface against a lid (lam = 1) and no gravity (lam = 0)
model: fluctuating
geometry: linear
lattice: {R_over_d: 40}          # margin 0: the measured default width (1.2 H + 12 grains each side)
sampling: {replicas: 8, bands: 1000, burn_in: 300, seed: 1}
cases:
  - {H_over_R: 2, lam: inf}        # free surface
  - {H_over_R: 2, lam: 1}          # under a lid of the reference pressure
  - {H_over_R: 2, lam: 0}          # weightless layer under a lid: uniform pressure
renders: [cases]
