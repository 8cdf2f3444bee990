# The scaling laws at one grain size R/d per preset (25, 50, 100, 200, 400), for the grain-size
# study (python benchmarks/grain_size.py runs every preset into its own folder and fits them).
# Fewer points than laws.yaml, chosen for the fits: per lam the heights run up to about
# 0.9 H*(lam), so that the width law (points below 0.8 H*) and the position law (open cases)
# both have their range, and the same heights recur at every R/d so that W_H/R can be followed
# at fixed H/R and lam. Every height is a multiple of 0.04 R: a whole number of lattice rows at
# every R/d of the study (at R/d 25 one row is 0.04 R), so no R/d rounds H differently.
name: grain_size
description: The laws' grid at one grain size R/d (a preset per R/d)
model: fluctuating
accuracy: standard
lattice: {R_over_d: 100, stencil: 32}          # the paper's grain size; the presets change it
fluctuations: {distribution: lognormal, width: 0.25, radius: 1.3}   # the calibrated default
# 4 x 500 bands after 200: the row cases of the transitions share this sampling, and a pass of
# 2000 counted bands bounds an empty row below the floor (5e-3 needs ~740) in one pass.
sampling: {replicas: 4, bands: 500, burn_in: 200, seed: 6}
numerics: {precision: f64}
cases:
  # lam = 0.01 (H* ~ 0.39 R at R/d 100)
  - {H_over_R: 0.12, lam: 0.01}
  - {H_over_R: 0.16, lam: 0.01}
  - {H_over_R: 0.2, lam: 0.01}
  - {H_over_R: 0.24, lam: 0.01}
  - {H_over_R: 0.28, lam: 0.01}
  - {H_over_R: 0.36, lam: 0.01}
  # lam = 0.1 (H* ~ 0.45 R)
  - {H_over_R: 0.12, lam: 0.1}
  - {H_over_R: 0.16, lam: 0.1}
  - {H_over_R: 0.2, lam: 0.1}
  - {H_over_R: 0.24, lam: 0.1}
  - {H_over_R: 0.32, lam: 0.1}
  - {H_over_R: 0.4, lam: 0.1}
  # lam = 1 (H* ~ 0.64 R)
  - {H_over_R: 0.12, lam: 1}
  - {H_over_R: 0.16, lam: 1}
  - {H_over_R: 0.2, lam: 1}
  - {H_over_R: 0.24, lam: 1}
  - {H_over_R: 0.32, lam: 1}
  - {H_over_R: 0.4, lam: 1}
  - {H_over_R: 0.48, lam: 1}
  - {H_over_R: 0.56, lam: 1}
  # lam = inf, a free surface (H* ~ 0.73 R)
  - {H_over_R: 0.12, lam: inf}
  - {H_over_R: 0.16, lam: inf}
  - {H_over_R: 0.2, lam: inf}
  - {H_over_R: 0.24, lam: inf}
  - {H_over_R: 0.32, lam: inf}
  - {H_over_R: 0.4, lam: inf}
  - {H_over_R: 0.48, lam: inf}
  - {H_over_R: 0.56, lam: inf}
  - {H_over_R: 0.64, lam: inf}
renders: []                      # numbers only: the study fits and draws its own figures
# Each lam's transition resolved to one lattice row. The floor is 5e-3, not laws.yaml's 1e-3:
# the stretched exponential holds from 1 down to ~1e-2 (below it the model's tail is fatter than
# the law, benchmarks/laws.md), so 0.99 -> 5e-3 is the part of the decay that fixes alpha and
# sigma (over 2 decades), and it costs one pass of 2000 bands where 1e-3 needs several.
transitions: {min_open_bands: 10, floor: 5.0e-3, max_bands: 20000}
presets:
  rd25:
    lattice: {R_over_d: 25}
  rd50:
    lattice: {R_over_d: 50}
  rd100:
    lattice: {R_over_d: 100}
  rd200:
    lattice: {R_over_d: 200}
  # R/d 400: a band costs ~20x one at 100 and its width decorrelates more slowly (the stderr of
  # W_H per band is ~2.5x R/d 25's), so fewer heights with twice the bands; its transition only
  # at lam = 0.01 (the cheapest, lowest H*), run apart with the sampling of the others
  # (preset rd400_transition, taichi-shear threshold).
  rd400:
    lattice: {R_over_d: 400}
    sampling: {bands: 1000}
    cases:
      - {H_over_R: 0.12, lam: 0.01}
      - {H_over_R: 0.2, lam: 0.01}
      - {H_over_R: 0.28, lam: 0.01}
      - {H_over_R: 0.2, lam: 0.1}
      - {H_over_R: 0.32, lam: 0.1}
      - {H_over_R: 0.2, lam: 1}
      - {H_over_R: 0.32, lam: 1}
      - {H_over_R: 0.48, lam: 1}
      - {H_over_R: 0.12, lam: inf}
      - {H_over_R: 0.2, lam: inf}
      - {H_over_R: 0.32, lam: inf}
      - {H_over_R: 0.48, lam: inf}
      - {H_over_R: 0.56, lam: inf}
    transitions: null
  rd400_transition:
    lattice: {R_over_d: 400}
    transitions: {lam: [0.01]}
