name: my_map
description: Fig. 2 at coarse grains and draft accuracy
lattice: {R_over_d: 40}
accuracy: draft
grid: {H_over_R: [0.48, 0.55, 0.77, 0.88, 1.10], g: [0.01, 1, 100], P: [1]}
renders: [fig2]
