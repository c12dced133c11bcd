# SF2: the order parameter (polarization) against eta for the standard Vicsek model and with a
# fixed (never perturbed) leader, at several L. The threshold is irrelevant here (absolute, so
# that it is valid at every eta); runs record it anyway.
#   cascadesweep submit configs/paper/sf2_order_parameter.yaml
#   cascadesweep report configs/paper/sf2_order_parameter.yaml --out reports/sf2
name: paper-sf2
description: SF2 - order parameter against noise, standard model and fixed leader.
grid:
  variant: [standard, fixed_leader]
  L: [16, 32, 64]
  eta: [0.05, 0.15, 0.25, 0.35, 0.45, 0.55, 0.65, 0.75, 0.85, 0.95]
  thresholds:
    - absolute: 3.0
  seeds: 2
model:
  perturb_every: 250
  perturbations: 40           # 10 000 recorded steps
  warmup: 10000
store: ../../data/paper/sf2.zarr
cluster:
  kind: local
  workers: 2
scales:
  paper:
    grid:
      L: [32, 64, 128]
      seeds: 5
    model:
      perturbations: 200
      warmup: 50000
    store: ../../data/paper-scale/sf2.zarr
    cluster:
      kind: slurm
      workers: 32
