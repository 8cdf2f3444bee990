name: laws
description: Heights x lam grid for the position, width and axial-velocity laws
model: fluctuating
geometry: disk
accuracy: standard
layers: null
lattice:
  R_over_d: 100
  stencil: 32
  move_cost: grains
  margin: 0
fluctuations:
  distribution: lognormal
  width: 0.25
  radius: 1.3
  table: null
  tail: 0.0
sampling:
  replicas: 8
  bands: 500
  burn_in: 200
  seed: 7
  peak: smoothed
  target_stderr: null
numerics:
  precision: f64
  arch: cpu
  threads: null
cases: []
grid:
  H_over_R:
  - 0.1
  - 0.15
  - 0.2
  - 0.25
  - 0.3
  - 0.35
  - 0.4
  - 0.45
  - 0.5
  - 0.55
  - 0.6
  - 0.65
  - 0.7
  - 0.75
  - 0.8
  - 0.9
  - 1.0
  - 1.1
  - 1.2
  lam:
  - 0.01
  - 0.03
  - 0.1
  - 0.3
  - 1.0
  - 3.0
  - 10.0
  - 100.0
  - inf
renders: []
animation: null
transitions:
  lam: null
  plateau: 0.99
  floor: 0.001
  min_open_bands: 20
  max_bands: 100000
preset: null
presets:
  fast:
    lattice:
      R_over_d: 30
    sampling:
      bands: 300
      burn_in: 100
    grid:
      H_over_R:
      - 0.1
      - 0.2
      - 0.3
      - 0.4
      - 0.5
      - 0.6
      - 0.7
      - 0.8
      - 0.9
      - 1.0
      - 1.2
      lam:
      - 0.01
      - 0.1
      - 1
      - 10
      - inf
    transitions:
      lam:
      - 0.01
      - 1
      - inf
