# Fig. 3: phase maps over (g~, H/R) at P~ = 1 of R_H/R, W_H/R and 1 - Omega_H(0)/Omega,
# with the open/closed transition line.
name: fig3
description: Phase diagrams in the (g, H) plane under the lid P~ = 1 (paper Fig. 3)
model: fluctuating
accuracy: standard               # stencil, replicas, bands, burn-in: the measured 'standard' level (many cases)
lattice: {R_over_d: 100}         # the paper's grain size
fluctuations: {distribution: lognormal, width: 0.25, radius: 1.3}   # the calibrated default
sampling: {seed: 3}
grid:
  H_over_R: [0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.45, 0.5, 0.55, 0.6, 0.65, 0.7, 0.75, 0.8, 0.85, 0.9, 1.0, 1.1, 1.2]
  g: [0.01, 0.03, 0.1, 0.3, 1, 3, 10, 30, 100]
  P: [1]
renders: [fig3]
# Fig. 3a's threshold lines: H* depends only on lam = g~/P~, so the transitions refined to one
# row over lam = 0.0025 ... 400 give the open/closed line under P~ = 1 (dashed) and under
# P~ = 0.25 and 4 (dotted) across g~ = 0.01 ... 100.
transitions: {lam: [0.0025, 0.01, 0.03, 0.1, 0.3, 1, 3, 10, 30, 100, 400]}
# The fast preset is a smoke test, not a cheaper version of the same answer: R/d is the grain
# size, so R_over_d 30-40 is a layer of coarser grains (other W_H/R and crossover heights).
# For the same physics at a lower cost use --set accuracy=draft.
presets:
  fast:
    lattice: {R_over_d: 30}
    sampling: {bands: 300, burn_in: 100}
    grid: {H_over_R: [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0, 1.2], g: [0.01, 0.1, 1, 10, 100], P: [1]}
    transitions: {lam: [0.01, 1, 100], max_bands: 2000}
