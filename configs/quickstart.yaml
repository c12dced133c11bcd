# The README's main job: a small finite-size sweep of the perturbed-leader Vicsek model,
# 3 L x 3 eta x 2 threshold rules x 4 seeds = 36 runs, about 2-4 minutes on 2 cores.
#   cascadesweep validate configs/quickstart.yaml
#   cascadesweep submit configs/quickstart.yaml      # local 2-worker Dask cluster
#   cascadesweep status configs/quickstart.yaml
#   cascadesweep ui configs/quickstart.yaml          # MLflow UI on http://127.0.0.1:5000
name: quickstart
description: Perturbed global leader, phi_th = 2.5 and 2.8 pi eta (the paper's rules), small L.
grid:
  L: [16, 24, 32]
  eta: [0.1, 0.2, 0.3]
  thresholds:
    - factor: 2.5
    - factor: 2.8
  seeds: 4
model:
  variant: perturbed_leader
  perturb_every: 250
  perturbations: 200        # 50 000 recorded steps per run
  warmup: 5000
  sample_every: 100
  trace_frames: 2000
store: ../data/quickstart.zarr   # relative to this file: <repo>/data/quickstart.zarr
tracking:
  uri: null                      # sqlite:///<repo>/data/mlflow.db, artifacts in data/mlartifacts
cluster:
  kind: local
  workers: 2
retries: 2
