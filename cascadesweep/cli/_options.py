"""Options several commands share (one definition each)."""

from __future__ import annotations

import typer

OVERWRITE = typer.Option(False, "--overwrite", help="Replace an existing --out.")


SWEEP_FILE = typer.Argument(..., help="Sweep file (YAML).")


SELECTION = typer.Option(
    None,
    "--selection",
    help="Which avalanches count: all, induced (start within the window after a leader "
    "perturbation), first (per perturbation) or response (everything one perturbation "
    "induces, as one event). Default: the sweep file's analysis section.",
    case_sensitive=False,
)


WINDOW = typer.Option(
    None,
    "--window",
    help="Frames after a perturbation that count as induced, or 'auto' (from the data).",
)


SCALE = typer.Option(
    None,
    "--scale",
    help="Merge a named overlay of the sweep file's `scales:` section into it, e.g. --scale "
    "paper for the cluster-sized version of the sweep.",
)


SCHEDULER = typer.Option(
    None, "--scheduler", help="Join a running Dask scheduler, tcp://HOST:PORT (or tls://)."
)
WORKERS = typer.Option(None, "--workers", help="Local workers (or batch jobs).")
TRACKING_URI = typer.Option(None, "--tracking-uri", help="MLflow tracking URI.")
FORCE = typer.Option(
    False,
    "--force",
    help="Accept more runs than the file's max_runs and more local workers than CPUs.",
)
SETS = typer.Option(
    [],
    "--set",
    metavar="KEY=VALUE",
    help="Override a field of the sweep file, the value read as YAML (repeatable), "
    "e.g. --set grid.eta=[0.2] --set model.perturbations=20; validated like the file.",
)


MIN_ACTIVE = typer.Option(
    None,
    "--min-active",
    help="A frame is active when at least this many followers turn (default: the sweep "
    "file's analysis.min_active, 1). 2 or more needs the runs' whole activity trace.",
)
MERGE_GAP = typer.Option(
    None,
    "--merge-gap",
    help="Bursts separated by at most this many quiet frames form one avalanche (default: "
    "the sweep file's analysis.merge_gap, 0).",
)


N_BOOT = typer.Option(200, "--n-boot", help="Bootstrap replicates of the moments.")
COLLAPSE_BOOT = typer.Option(50, "--collapse-boot", help="Bootstrap replicates of each collapse.")
BOOT_SEED = typer.Option(0, "--seed", help="Seed of the bootstraps.")
