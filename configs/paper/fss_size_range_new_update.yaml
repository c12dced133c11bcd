# The paper's size range under the new-heading position update (issue 21): r(t+1) = r(t) +
# v0 e(t+1), as in Gregoire and Chate and the published Vicsek codes of one of the paper's
# authors, beside the current-heading runs of fss_size_range.yaml (the paper's Eq. 1). The same
# grid, rules and avalanche targets; its own store (run keys differ between the updates anyway).
# Every frame's active counts are kept (trace_frames = the whole recording) so that every
# avalanche definition (min_active, merge_gap, response) can be computed from the store.
# The warm-up is measured, not assumed: docs/results.md, "Stationarity".
#   nice cascadesweep submit configs/paper/fss_size_range_new_update.yaml --scale eta0.2
#   nice cascadesweep submit configs/paper/fss_size_range_new_update.yaml
#   nice cascadesweep submit configs/paper/fss_size_range_new_update.yaml --scale beyond
#   cascadesweep status configs/paper/fss_size_range_new_update.yaml
#   cascadesweep report configs/paper/fss_size_range_new_update.yaml --out reports/fss_new
name: paper-fss-size-range-new-update
description: Finite-size scaling at L = 16-220 under the new-heading position update.
grid:
  L: [220, 160, 128, 96, 64, 48, 32, 24, 16]   # largest first: long runs start early
  eta: [0.2, 0.3]
  thresholds:
    - factor: 2.5
    - factor: 2.8
  seeds: 2
  target_avalanches: {c2.5: 10000, c2.8: 5000}
  max_seeds: 200
model:
  variant: perturbed_leader
  position_update: new
  perturb_every: 250
  perturbations: 1000         # 250 000 recorded steps per run
  warmup: 50000               # measured: docs/results.md, "Stationarity"
  sample_every: 100
  trace_frames: 250000        # every recorded frame's active counts
analysis:
  selection: induced
  window: auto
store: ../../data/paper/fss_new_update.zarr
cluster:
  kind: local
  workers: 2
retries: 2
scales:
  eta0.2:
    grid:
      eta: [0.2]
  eta0.3:
    grid:
      eta: [0.3]
  small-sizes:
    grid:
      L: [64, 48, 32, 24, 16]
  beyond:                     # issue 21 item 7: L = 320 and 440 beside the paper's sizes, eta = 0.2
    grid:                     # 5e3 induced avalanches per cell under both rules
      L: [440, 320, 220, 160, 128, 96, 64, 48, 32, 24, 16]
      eta: [0.2]
      target_avalanches: {c2.5: 5000, c2.8: 5000}
  paper:                      # the paper's statistics: 10^5 induced avalanches per cell and rule
    grid:
      target_avalanches: 100000
      max_seeds: 5000
    store: ../../data/paper-scale/fss_new_update.zarr
    cluster:
      kind: slurm
      workers: 64
