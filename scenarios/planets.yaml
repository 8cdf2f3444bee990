# Where does a lidded layer shear on other bodies? The same cell (a tool or footpad pressing
# with P~ = 1, i.e. the weight of a 0.1 R pile on Earth) on Earth, Mars, the Moon, Ceres and a
# rubble-pile asteroid (Bennu-like surface gravity). Gravity only matters through lam = g~/P~.
name: planets
description: Shear zone of a lidded layer from Earth to a small asteroid
model: fluctuating
accuracy: standard               # stencil, replicas, bands, burn-in: the measured 'standard' level (many cases)
lattice: {R_over_d: 100}         # the paper's grain size
fluctuations: {distribution: lognormal, width: 0.25, radius: 1.3}   # the calibrated default
sampling: {seed: 7}
grid:
  H_over_R: [0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8]
  g: [1.0, 0.38, 0.165, 0.029, 6.0e-6]   # Earth, Mars, Moon, Ceres, Bennu
  P: [1]
renders: [fig3, fig4]
# The fast preset is a smoke test, not a cheaper version of the same answer: R/d is the grain
# size, so R_over_d 30-40 is a layer of coarser grains (other W_H/R and crossover heights).
# For the same physics at a lower cost use --set accuracy=draft.
presets:
  fast: {lattice: {R_over_d: 40}, sampling: {bands: 400, burn_in: 100}}
