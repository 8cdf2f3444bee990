# A strong crust over a weak layer: does the shear zone still reach the top?
# The weak layer is 0.3 R thick; the crust above it (twice as strong, same density) fills up
# to H, so the grid's H/R = 0.4, 0.5, 0.6 are crusts 0.1, 0.2, 0.3 R thick. The same grid
# without the crust: --set layers=null.
name: layers
description: Crust twice as strong over a 0.3 R weak layer, under a lid (lam = 1) and free (lam = inf)
model: fluctuating
lattice: {R_over_d: 40}          # coarse grains: a quick look, not the paper's R/d = 100
sampling: {seed: 1}              # replicas, bands, burn-in: accuracy 'standard' (the default)
layers:                          # from the bottom up; thickness in units of R
  - {thickness: 0.3, density: 1, strength: 1}    # the weak layer on the disk
  - {density: 1, strength: 2}                    # the crust: fills up to H
grid: {H_over_R: [0.4, 0.5, 0.6], lam: [1, inf]}
renders: [cases]
