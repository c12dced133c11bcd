# The paper's open questions (Discussion): does the scale-free behaviour survive when the leader
# role switches between individuals, and does a short-range leader (felt only within R) fail to
# induce system-wide rearrangements? The three leaders share every other parameter.
#   cascadesweep submit configs/paper/open_questions_leader_variants.yaml
#   cascadesweep report configs/paper/open_questions_leader_variants.yaml --out reports/variants
name: paper-leader-variants
description: Open questions - switching and short-range leaders against the global perturbed leader.
grid:
  variant: [perturbed_leader, switching_leader, short_range_leader]
  L: [16, 24, 32, 48]
  eta: [0.2]
  thresholds:
    - factor: 2.5
  seeds: 4
model:
  perturb_every: 250
  perturbations: 600          # 150 000 recorded steps per run
  warmup: 5000
store: ../../data/paper/variants.zarr
cluster:
  kind: local
  workers: 2
scales:
  paper:
    grid:
      L: [32, 64, 128, 220]
      target_avalanches: 100000
      max_seeds: 5000
    model:
      perturbations: 2000
      warmup: 20000
    store: ../../data/paper-scale/variants.zarr
    cluster:
      kind: slurm
      workers: 64
