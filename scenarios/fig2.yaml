# Fig. 2 of the paper: occurrence probability of the instantaneous band on the vertical
# section, rows H/R = 0.48 ... 1.10, columns g~ = 0.01, 1, 100, all under the lid P~ = 1.
name: fig2
description: Gravity turns closed shear zones into open ones (paper Fig. 2)
model: fluctuating
lattice: {R_over_d: 100, stencil: 32}
fluctuations: {distribution: uniform, width: 0.1, radius: 1}
sampling: {replicas: 8, bands: 2000, burn_in: 500, seed: 2}
grid: {H_over_R: [0.48, 0.55, 0.77, 0.88, 1.10], g: [0.01, 1, 100], P: [1]}
renders: [fig2, cases]
presets:
  fast: {lattice: {R_over_d: 40}, sampling: {bands: 600, burn_in: 150}}
