# The linear split-bottom cell: a trough whose bottom is split along a straight
# line, the half x < 0 sliding. Translation invariance along the split: a band costs
# int p mu ds (no r^2), and its continuum narrow band is the vertical line above the split.
# R is the length of the reference pressure P0 = rho g_earth 0.1 R, so at R/d = 40 lam = 1 is
# a lid of 4 grains' weight. Cases 0-2 are the occurrence maps at H/d = 80 (H/R = 2): free
# surface, under a lid (lam = 1) and no gravity (lam = 0). The grid adds H/d = 10, 20, 40 at
# the same three lam, so each lam has 4 heights over nearly a decade for `linear_law`, the
# fitted W_H/d = A (H/d)^beta (linear_law needs >= 3 heights per lam). At lam = 1 the lid
# weighs as much as 4 grains of the layer, so the pressure changes shape from H/d = 10 to 80:
# its beta is a crossover, not a single law. This is the quick look (a few minutes here); the
# width study, 11 heights H/d = 10-400 with more bands, is benchmarks/linear_width.py.
name: linear
description: Linear split-bottom cell, H/d = 10-80, free surface, under a lid (lam = 1) and no gravity (lam = 0); occurrence maps and the W_H(H) law
model: fluctuating
geometry: linear
accuracy: standard               # 32 neighbours
lattice: {R_over_d: 40}          # margin 0: the measured default width (1.2 H + 12 grains each side)
sampling: {replicas: 8, bands: 1000, burn_in: 300, seed: 1}
cases:
  - {H_over_R: 2, lam: inf}        # free surface
  - {H_over_R: 2, lam: 1}          # under a lid of the reference pressure
  - {H_over_R: 2, lam: 0}          # weightless layer under a lid: uniform pressure
grid: {H_over_R: [0.25, 0.5, 1], lam: [inf, 1, 0]}   # H/d = 10, 20, 40
renders: [cases, linear_law]
