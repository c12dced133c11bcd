"""Export/import of a sweep's complete runs: round trip, tampering, merging, bad input."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import pytest
import xarray as xr
import yaml

from cascadesweep.cli import main
from cascadesweep.model import simulate
from cascadesweep.storage.store import RunStore
from cascadesweep.sweep.config import load_sweep
from cascadesweep.sweep.plan import plan_runs
from cascadesweep.sweep.stored import store_run, verify_run_summary

SWEEP = {
    "name": "porttest",
    "grid": {
        "L": [8, 12],
        "eta": [0.2],
        "thresholds": [{"factor": 2.5}, {"factor": 2.8}],
        "seeds": 2,
    },
    "model": {"perturbations": 6, "warmup": 200, "trace_frames": 100, "sample_every": 50},
    "tracking": {"enabled": False},
}


def _sweep(directory: Path, store: str) -> Path:
    path = directory / f"{store}.yaml"
    path.write_text(yaml.safe_dump({**SWEEP, "store": f"{store}.zarr"}))
    return path


@pytest.fixture(scope="module")
def computed(tmp_path_factory) -> Path:
    """A sweep file whose store holds all its runs (computed serially, no Dask)."""
    directory = tmp_path_factory.mktemp("port")
    path = _sweep(directory, "orig")
    cfg = load_sweep(path)
    store = RunStore(cfg.store)
    for spec in plan_runs(cfg):
        store_run(store, spec.key, simulate(spec.params, run_key=spec.key))
    return path


class _Result:
    def __init__(self, exit_code: int, output: str):
        self.exit_code, self.output = exit_code, output


def _cli(*args: str) -> _Result:
    """Run the console entry point in-process: exit code and stdout + stderr."""
    import contextlib
    import io
    import sys

    out, err = io.StringIO(), io.StringIO()
    argv, sys.argv = sys.argv, ["cascadesweep", *args]
    code = 0
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            main()
    except SystemExit as exc:
        code = int(exc.code or 0)
    finally:
        sys.argv = argv
    return _Result(code, out.getvalue() + err.getvalue())


def test_export_then_import_into_an_empty_store_gives_the_same_runs(computed, tmp_path):
    out = tmp_path / "runs.zip"
    res = _cli("export", str(computed), "--out", str(out))
    assert res.exit_code == 0, res.output
    assert "exported 4 runs" in res.output
    target = _sweep(tmp_path, "copy")
    res = _cli("import", str(out), str(target))
    assert res.exit_code == 0, res.output
    assert "imported 4 runs" in res.output
    a, b = RunStore(load_sweep(computed).store), RunStore(load_sweep(target).store)
    assert a.complete_keys() == b.complete_keys()
    for key in a.complete_keys():
        assert verify_run_summary(b, key)
        xr.testing.assert_identical(a.open_run(key), b.open_run(key))
    # status reads the same counts from both
    s1, s2 = _cli("status", str(computed)).output, _cli("status", str(target)).output
    assert s1.splitlines()[1:] == s2.splitlines()[1:]
    # the zip is a Zarr store that xarray opens as it is
    import zarr
    from zarr.storage import ZipStore

    key = sorted(a.complete_keys())[0]
    with ZipStore(out, mode="r") as zs:
        root = zarr.open_group(zs, mode="r")
        assert root.attrs["cascadesweep_export"]["runs"] == sorted(a.complete_keys())
        ds = xr.open_zarr(zs, group=f"runs/{key}", consolidated=False).load()
    assert int(ds["n_avalanches"].sum()) == int(a.open_run(key)["n_avalanches"].sum())


def test_import_adds_only_the_missing_runs(computed, tmp_path):
    out = tmp_path / "runs.zip"
    assert _cli("export", str(computed), "--out", str(out)).exit_code == 0
    target = _sweep(tmp_path, "partial")
    cfg = load_sweep(target)
    store = RunStore(cfg.store)
    first = plan_runs(cfg)[0]
    store_run(store, first.key, simulate(first.params, run_key=first.key))
    before = (Path(cfg.store) / "complete" / first.key / "zarr.json").read_bytes()
    res = _cli("import", str(out), str(target))
    assert res.exit_code == 0, res.output
    assert "imported 3 runs" in res.output and "1 already there kept" in res.output
    assert (Path(cfg.store) / "complete" / first.key / "zarr.json").read_bytes() == before
    assert sorted(p.name for p in (Path(cfg.store) / "runs").iterdir() if p.is_dir()) == sorted(
        s.key for s in plan_runs(cfg)
    )
    # importing again adds nothing
    assert "imported 0 runs" in _cli("import", str(out), str(target)).output


def test_a_tampered_chunk_refuses_its_run_by_name_and_the_others_import(computed, tmp_path):
    out = tmp_path / "runs.zip"
    assert _cli("export", str(computed), "--out", str(out)).exit_code == 0
    bad = tmp_path / "bad.zip"
    with zipfile.ZipFile(out) as src, zipfile.ZipFile(bad, "w") as dst:
        victim = next(n for n in src.namelist() if n.startswith("runs/") and "/size/c/" in n)
        for name in src.namelist():
            data = src.read(name)
            if name == victim:
                data = data[:-1] + bytes([data[-1] ^ 0xFF])
            dst.writestr(name, data)
    target = _sweep(tmp_path, "tampered")
    res = _cli("import", str(bad), str(target))
    assert res.exit_code == 2
    key = victim.split("/")[1]
    assert f"run {key} refused: {victim} does not match its digest" in res.output
    assert "imported 3 runs" in res.output
    store = RunStore(load_sweep(target).store)
    assert key not in store.complete_keys() and len(store.complete_keys()) == 3
    assert not (Path(store.url) / "runs" / key).exists()


def test_no_traces_export_is_smaller_and_imports_without_activity(computed, tmp_path):
    full, small = tmp_path / "full.zip", tmp_path / "small.zip"
    assert _cli("export", str(computed), "--out", str(full)).exit_code == 0
    assert _cli("export", str(computed), "--out", str(small), "--no-traces").exit_code == 0
    assert small.stat().st_size < full.stat().st_size
    target = _sweep(tmp_path, "notrace")
    assert _cli("import", str(small), str(target)).exit_code == 0
    store = RunStore(load_sweep(target).store)
    key = sorted(store.complete_keys())[0]
    ds = store.open_run(key)
    assert "activity" not in ds and int(ds["n_avalanches"].sum()) >= 0
    assert store.read_marker(key)["trimmed"] == ["activity"]


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda d: d / "missing.zip", "does not exist"),
        (lambda d: (d / "text.zip").write_text("hello") and d / "text.zip", "is not a zip file"),
        (lambda d: _plain_zip(d / "plain.zip"), "is not a cascadesweep export"),
    ],
)
def test_bad_import_files_exit_2_and_write_nothing(computed, tmp_path, make, message):
    target = _sweep(tmp_path, "bad")
    res = _cli("import", str(make(tmp_path)), str(target))
    assert res.exit_code == 2 and message in res.output
    assert "Traceback" not in res.output
    assert not Path(load_sweep(target).store).exists()


def test_bad_exports_exit_2_and_write_nothing(computed, tmp_path):
    out = tmp_path / "x.zip"
    out.write_text("keep me")
    res = _cli("export", str(computed), "--out", str(out))
    assert res.exit_code == 2 and "exists; pass --overwrite" in res.output
    assert out.read_text() == "keep me"
    empty = _sweep(tmp_path, "empty")
    RunStore(load_sweep(empty).store).ensure()
    res = _cli("export", str(empty), "--out", str(tmp_path / "y.zip"))
    assert res.exit_code == 2 and "no complete runs" in res.output
    assert not (tmp_path / "y.zip").exists()
    res = _cli("export", str(computed), "--out", str(tmp_path / "nowhere" / "z.zip"))
    assert res.exit_code == 2 and "does not exist" in res.output


def _plain_zip(path: Path) -> Path:
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("zarr.json", json.dumps({"zarr_format": 3, "node_type": "group"}))
    return path
