# Fig. 4a-d: turning-angle distributions with a perturbed and a fixed leader over eta, the
# cut-off phi_c(eta) against 2.4 pi eta (4a), activity traces (4b) and P_c(s), P_c(t) across
# eta (4c-d). Both leaders share every other parameter, so the two histograms of one
# (L, eta) differ only by the perturbations.
#   cascadesweep submit configs/paper/fig4_turning_angles.yaml                # local scale
#   cascadesweep submit configs/paper/fig4_turning_angles.yaml --scale paper  # cluster scale
#   cascadesweep report configs/paper/fig4_turning_angles.yaml --out reports/fig4
name: paper-fig4
description: Fig. 4 - turning angles with perturbed and fixed leaders, phi_c(eta), activity, P_c across eta.
grid:
  variant: [perturbed_leader, fixed_leader]
  L: [48]
  eta: [0.1, 0.15, 0.2, 0.25, 0.3, 0.35]
  thresholds:
    - factor: 2.5
    - factor: 2.8
  seeds: 2
model:
  perturb_every: 250
  perturbations: 120          # 30 000 recorded steps per run
  warmup: 5000
  trace_frames: 10000         # Fig. 4b shows 10^4 steps
store: ../../data/paper/fig4.zarr
cluster:
  kind: local
  workers: 2
scales:
  paper:                      # the paper's L = 220 (Fig. 4a, c, d); eta <= 0.35 keeps 2.8 pi eta < pi
    grid:
      L: [220]
      eta: [0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.35]
      seeds: 4
    model:
      perturbations: 400
      warmup: 20000
    store: ../../data/paper-scale/fig4.zarr
    cluster:
      kind: slurm
      workers: 16
