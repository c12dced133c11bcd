"""The kernels' results version guards the run keys: 20 reference runs hash as recorded.

``hashes``: the 20 runs of the default model (``position_update = current``) over the
variables stored since results version 2; a run's ``neighbours`` probe (added
later, no change to any other number) is hashed on its own under ``probes``, so the
original hashes still prove that default runs keep their bits. ``new_update``: the same
20 runs under ``position_update = new``.

A kernel change that alters any stored number must raise
``cascadesweep.kernels.RESULTS_VERSION`` (so that new runs get new keys and a
store never mixes kernels) and re-record the hashes::

    .venv/bin/python tests/unit/kernels/test_results_version.py --write
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from cascadesweep.kernels import RESULTS_VERSION
from cascadesweep.model import make_params, simulate

FIXTURE = Path(__file__).resolve().parents[2] / "fixtures" / "reference_runs.json"
VARIANTS = (
    "standard",
    "fixed_leader",
    "perturbed_leader",
    "short_range_leader",
    "switching_leader",
)
ETAS = (0.1, 0.2, 0.25, 0.3)


#: variables added after the hashes were first recorded, hashed under ``probes``
ADDED_VARIABLES = ("neighbours",)


def _digest(ds, names) -> str:
    h = hashlib.sha256()
    for name in names:
        values = np.asarray(ds[name].values)
        if values.dtype.kind in "OUT":
            values = values.astype(str)
        h.update(name.encode() + str(values.dtype).encode() + values.tobytes())
    return h.hexdigest()


def reference_runs(position_update: str = "current") -> dict[str, dict[str, str]]:
    """SHA-256 of every data array (values and dtype) of the 20 reference runs.

    Returns ``{"hashes": ..., "probes": ...}``: the variables of results version 2, and
    the variables of :data:`ADDED_VARIABLES`, per run.
    """
    out: dict[str, str] = {}
    probes: dict[str, str] = {}
    for variant in VARIANTS:
        for eta in ETAS:
            params = make_params(
                L=16,
                eta=eta,
                variant=variant,
                steps=2500,
                warmup=500,
                perturb_every=250,
                threshold_factors=(2.5, 2.8),
                seed=7,
                trace_frames=200,
                sample_every=50,
                position_update=position_update,
            )
            ds = simulate(params, chunk_steps=700)
            names = sorted(map(str, ds.variables))
            name = f"{variant},eta={eta:g}"
            out[name] = _digest(ds, [n for n in names if n not in ADDED_VARIABLES])
            probes[name] = _digest(ds, [n for n in names if n in ADDED_VARIABLES])
    return {"hashes": out, "probes": probes}


def _changed(recorded: dict[str, str], now: dict[str, str]) -> list[str]:
    return sorted(name for name, digest in now.items() if recorded.get(name) != digest)


@pytest.mark.slow
def test_reference_runs_hash_as_recorded_for_this_results_version():
    recorded = json.loads(FIXTURE.read_text())
    assert recorded["results_version"] == RESULTS_VERSION, (
        f"RESULTS_VERSION is {RESULTS_VERSION} but the reference hashes were recorded for "
        f"{recorded['results_version']}: re-record them (see this module's docstring)"
    )
    now = reference_runs()
    changed = _changed(recorded["hashes"], now["hashes"])
    assert not changed, (
        f"{len(changed)} of 20 reference runs changed ({', '.join(changed[:4])}...) while "
        f"RESULTS_VERSION stayed {RESULTS_VERSION}: a kernel change altered results; raise "
        "RESULTS_VERSION and re-record the hashes"
    )
    assert not _changed(recorded["probes"], now["probes"]), "the neighbour probe changed"


@pytest.mark.slow
def test_new_heading_runs_hash_as_recorded():
    """The ``position_update = new`` model is guarded the same way (and is another model)."""
    recorded = json.loads(FIXTURE.read_text())
    now = reference_runs("new")
    assert not _changed(recorded["new_update"], now["hashes"])
    assert not _changed(recorded["new_update_probes"], now["probes"])
    # not the default model: every run differs from its current-update reference
    assert all(recorded["hashes"][k] != v for k, v in now["hashes"].items())


if __name__ == "__main__":
    if sys.argv[1:] != ["--write"]:
        raise SystemExit(__doc__)
    current, new = reference_runs(), reference_runs("new")
    data = {
        "results_version": RESULTS_VERSION,
        "hashes": current["hashes"],
        "probes": current["probes"],
        "new_update": new["hashes"],
        "new_update_probes": new["probes"],
    }
    FIXTURE.write_text(json.dumps(data, indent=1) + "\n")
    print(f"wrote {FIXTURE}")
