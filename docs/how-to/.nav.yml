nav:
  - own-sweep.md
  - reproduce-paper.md
  - mlflow.md
  - move-results.md
  - tracked-data.md
  - distributed.md
  - slurm.md
  - postgres-mlflow.md
  - s3.md
  - docker-compose.md
  - loopback-and-tls.md
append_unmatched: true   # pages added later in this folder come last, alphabetically
