"""`status` shows each cell's stationarity as the analysis computes it from the stored blocks."""

from __future__ import annotations

from sweep_helpers import cli, write_sweep

from cascadesweep.analysis.stationarity import cell_drifts, drift_label
from cascadesweep.storage.store import RunStore
from cascadesweep.sweep.config import load_sweep


def test_status_drift_column_is_the_pooled_block_drift(tmp_path):
    path = write_sweep(
        tmp_path, "drift",
        grid={"L": [8], "eta": [0.2], "seeds": 2},
        model={"position_update": "new", "perturbations": 20, "warmup": 0, "sample_every": 50},
    )  # fmt: skip
    proc = cli("submit", str(path), "--no-progress", "--workers", "2")
    assert proc.returncode == 0, proc.stderr
    store = RunStore(load_sweep(path).store)
    summaries = list(store.summaries().values())
    assert len(summaries) == 2 and all("blocks" in s for s in summaries)
    assert all(s["position_update"] == "new" for s in summaries)
    status = cli("status", str(path))
    assert status.returncode == 0, status.stderr
    lines = status.stdout.splitlines()
    header = next(line for line in lines if line.split()[:2] == ["L", "eta"])
    assert "drift" in header.split()
    for rule in ("c2.5", "abs1.4"):
        expected = drift_label(cell_drifts([s["blocks"] for s in summaries], rule))
        row = next(line for line in lines if line.split()[:3] == ["8", "0.2", rule])
        assert row.split()[6] == expected, (row, expected)
    drifting = any(line.startswith("drifting_state:") for line in lines)
    assert drifting == any("σ" in line.split()[6] for line in lines if line.split()[:1] == ["8"])
