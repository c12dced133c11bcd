# SF4: avalanches in the standard Vicsek model (no leader) are short-ranged and exponential.
# The same thresholds as the leader model, phi_th = 2.5 and 2.8 pi eta.
#   cascadesweep submit configs/paper/sf4_standard_avalanches.yaml
#   cascadesweep report configs/paper/sf4_standard_avalanches.yaml --out reports/sf4
name: paper-sf4
description: SF4 - avalanches in the standard Vicsek model.
grid:
  variant: [standard]
  L: [16, 32, 64]
  eta: [0.2, 0.3]
  thresholds:
    - factor: 2.5
    - factor: 2.8
  seeds: 2
model:
  perturbations: 200          # 50 000 recorded steps
  warmup: 5000
store: ../../data/paper/sf4.zarr
cluster:
  kind: local
  workers: 2
scales:
  paper:
    grid:
      L: [64, 128, 220]
    model:
      perturbations: 1000
      warmup: 20000
    store: ../../data/paper-scale/sf4.zarr
    cluster:
      kind: slurm
      workers: 16
