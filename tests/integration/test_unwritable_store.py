"""A store that cannot be written (a full disk): the write is retried, the run never re-simulated.

A full disk is the file-size limit ``RLIMIT_FSIZE`` here: a writer gets EFBIG
("File too large") for any byte past the limit, root included (root ignores
permissions, not limits), and Python ignores the SIGXFSZ that comes with it.
With a 256-byte limit the lease files (about 100 bytes) can be written and
the run group's metadata cannot.

* in one worker-like process: a run whose write fails returns a one-line
  ``write_error`` (no exception), keeps its simulated catalogue, and the
  next task for the key writes it without simulating again;
* a real ``cascadesweep submit`` under the limit: one line per run that could
  not be stored, no worker traceback, exit 2, nothing half-written, no lease
  or lease temporary left; the same submit without the limit then completes.
"""

from __future__ import annotations

import json
import resource
import subprocess
import sys
from pathlib import Path

import pytest
from sweep_helpers import BIN, cli, write_sweep

from cascadesweep.storage.store import RunStore
from cascadesweep.sweep.config import load_sweep
from cascadesweep.sweep.plan import plan_runs

pytestmark = pytest.mark.integration

LIMIT = 256
SWEEP = {
    "grid": {"L": [8], "eta": [0.2], "thresholds": [{"factor": 2.5}], "seeds": [0]},
    "model": {"perturbations": 2, "warmup": 100, "trace_frames": 50, "sample_every": 50},
    "cluster": {"kind": "local", "workers": 1},
}

WORKER = """
import json, resource, sys
from cascadesweep.sweep import runner
from cascadesweep.sweep.config import load_sweep
from cascadesweep.sweep.plan import plan_runs
from cascadesweep.storage.store import RunStore

cfg = load_sweep(sys.argv[1])
RunStore(cfg.store).ensure(sweep=cfg.name)  # what the submitting client does
specs = plan_runs(cfg)
runner.WRITE_RETRY_S = (0.2, 0.2)
run = lambda s: runner.execute_run(s.params, s.key, cfg.store, cfg.chunk_steps)
run(specs[0])  # compiles the kernels, without a limit
soft, hard = resource.getrlimit(resource.RLIMIT_FSIZE)
resource.setrlimit(resource.RLIMIT_FSIZE, (int(sys.argv[2]), hard))
failed = run(specs[1])
kept = sorted(runner._UNWRITTEN)
resource.setrlimit(resource.RLIMIT_FSIZE, (soft, hard))
again = run(specs[1])
print(json.dumps({"failed": failed, "kept": kept, "again": again,
                  "kept_after": sorted(runner._UNWRITTEN), "key": specs[1].key}))
"""


def _leftovers(store: Path) -> list[str]:
    work = Path(f"{store}.tmp")
    return sorted(str(p.relative_to(work)) for p in work.rglob("*") if p.is_file())


def test_a_failed_write_is_retried_without_simulating_again(tmp_path: Path) -> None:
    path = write_sweep(tmp_path, "full", **{**SWEEP, "grid": {**SWEEP["grid"], "seeds": [0, 1]}})
    run = subprocess.run(
        [sys.executable, "-c", WORKER, str(path), str(LIMIT)],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr[-3000:]
    out = json.loads(run.stdout.strip().splitlines()[-1])
    assert "File too large" in out["failed"]["write_error"], out["failed"]
    assert "\n" not in out["failed"]["write_error"]
    assert out["kept"] == [out["key"]]  # the simulated catalogue was kept ...
    assert out["again"].get("rewritten") is True  # ... and written, not simulated again
    assert out["kept_after"] == []
    cfg = load_sweep(path)
    store = RunStore(cfg.store)
    assert store.complete_keys() == {s.key for s in plan_runs(cfg)}
    assert all(store.verify_run(k) for k in store.complete_keys())
    assert _leftovers(Path(cfg.store)) == []


def _limited() -> None:
    _, hard = resource.getrlimit(resource.RLIMIT_FSIZE)
    resource.setrlimit(resource.RLIMIT_FSIZE, (LIMIT, hard))


def test_submit_on_a_full_disk_prints_one_line_per_run(tmp_path: Path) -> None:
    path = write_sweep(tmp_path, "disk", **SWEEP)
    first = cli("submit", str(path), "--no-progress", "--no-track", timeout=600)
    assert first.returncode == 0, first.stderr  # the store exists, the kernels are cached
    path = write_sweep(tmp_path, "disk", **{**SWEEP, "grid": {**SWEEP["grid"], "seeds": [0, 1, 2]}})
    cfg = load_sweep(path)
    full = subprocess.run(
        [str(BIN / "cascadesweep"), "submit", str(path), "--no-progress", "--no-track"],
        capture_output=True, text=True, timeout=600, preexec_fn=_limited,
    )  # fmt: skip
    err = full.stderr
    assert full.returncode == 2, err
    assert "Traceback" not in err and "Compute Failed" not in err, err
    not_stored = [line for line in err.splitlines() if "is not stored:" in line]
    assert len(not_stored) == 2, err
    assert all("File too large" in line for line in not_stored), err
    assert "2 runs failed" in err, err
    assert len(RunStore(cfg.store).complete_keys()) == 1
    assert _leftovers(Path(cfg.store)) == []
    again = cli("submit", str(path), "--no-progress", "--no-track", timeout=600)
    assert again.returncode == 0, again.stderr
    assert len(RunStore(cfg.store).complete_keys()) == 3
