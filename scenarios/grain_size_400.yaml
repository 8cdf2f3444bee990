# The grain-size study's second run at R/d 400 (python benchmarks/grain_size.py runs it after
# scenarios/grain_size.yaml's presets and merges it with preset rd400): the heights of the other
# R/d that preset rd400 left out, with its sampling (4 x 1000 bands after 200), and, with the
# others' sampling (4 x 500: the row cases' passes), the transition of a free surface
# (preset transition_inf, taichi-shear threshold). Same material, seed and transition settings
# as scenarios/grain_size.yaml.
name: grain_size_400
description: The laws' remaining heights at R/d 400, and its free surface's transition
model: fluctuating
accuracy: standard
lattice: {R_over_d: 400, stencil: 32}
fluctuations: {distribution: lognormal, width: 0.25, radius: 1.3}
sampling: {replicas: 4, bands: 1000, burn_in: 200, seed: 6}
numerics: {precision: f64}
cases:
  - {H_over_R: 0.16, lam: 0.01}
  - {H_over_R: 0.24, lam: 0.01}
  - {H_over_R: 0.36, lam: 0.01}
  - {H_over_R: 0.12, lam: 0.1}
  - {H_over_R: 0.16, lam: 0.1}
  - {H_over_R: 0.24, lam: 0.1}
  - {H_over_R: 0.4, lam: 0.1}
  - {H_over_R: 0.12, lam: 1}
  - {H_over_R: 0.16, lam: 1}
  - {H_over_R: 0.24, lam: 1}
  - {H_over_R: 0.4, lam: 1}
  - {H_over_R: 0.56, lam: 1}
  - {H_over_R: 0.16, lam: inf}
  - {H_over_R: 0.24, lam: inf}
  - {H_over_R: 0.4, lam: inf}
  - {H_over_R: 0.64, lam: inf}
renders: []
presets:
  transition_inf:
    sampling: {bands: 500}
    transitions: {lam: [inf], min_open_bands: 10, floor: 5.0e-3, max_bands: 20000}
