"""A data file never runs code unless the user says it is trusted.

The payload is real: unpickling it creates a file, which the trusted path
(``--allow-pickle``) shows happening, so the untrusted paths' "the file does
not exist afterwards" means something.
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from sweep_helpers import cli
from test_tracks_bad_input import Payload, write_pickle_payload

from cascadesweep.io import PickleRefused, TrajectoryError, detect_format, load_trajectories
from cascadesweep.io.idtrackerai import load_idtrackerai_npy

PACKAGE = Path(__file__).resolve().parents[3] / "cascadesweep"
CLI = [sys.executable, "-m", "cascadesweep.cli"]


def _run_cli(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return cli(*args, cwd=cwd)  # the console script's main(), in this process


def test_the_crafted_payload_is_real(tmp_path: Path) -> None:
    """Control: loading the file the way an unguarded reader does runs the payload."""
    write_pickle_payload(tmp_path / "trajectories.npy", tmp_path / "PWNED")
    np.load(tmp_path / "trajectories.npy", allow_pickle=True)
    assert (tmp_path / "PWNED").exists()


def test_tracks_analyse_refuses_the_payload_without_running_it(tmp_path: Path) -> None:
    write_pickle_payload(tmp_path / "trajectories.npy", tmp_path / "PWNED")
    proc = _run_cli("tracks", "analyse", str(tmp_path / "trajectories.npy"),
                    "--out", str(tmp_path / "out"), "--no-track", cwd=tmp_path)  # fmt: skip
    assert proc.returncode == 2, proc.stderr
    assert "trajectories.npy" in proc.stderr and "--allow-pickle" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not (tmp_path / "PWNED").exists()
    assert not (tmp_path / "out").exists()


def test_allow_pickle_is_the_user_saying_trust_this_file(tmp_path: Path) -> None:
    write_pickle_payload(tmp_path / "trajectories.npy", tmp_path / "PWNED")
    proc = _run_cli("tracks", "analyse", str(tmp_path / "trajectories.npy"),
                    "--out", str(tmp_path / "out"), "--no-track", "--allow-pickle",
                    cwd=tmp_path)  # fmt: skip
    assert (tmp_path / "PWNED").exists()  # trusted: unpickled, payload and all
    assert proc.returncode == 2  # and then refused as not a trajectories dictionary
    assert not (tmp_path / "out").exists()


def test_detection_reads_the_header_only(tmp_path: Path) -> None:
    path = tmp_path / "trajectories.npy"
    write_pickle_payload(path, tmp_path / "PWNED")
    assert detect_format(path) == "idtrackerai"
    assert detect_format(tmp_path) == "idtrackerai"
    for fmt in (None, "idtrackerai", "array"):
        with pytest.raises(TrajectoryError, match="allow-pickle"):
            load_trajectories(path, format=fmt)
    with pytest.raises(PickleRefused):
        load_idtrackerai_npy(path)
    assert not (tmp_path / "PWNED").exists()


def test_other_object_arrays_are_never_unpickled(tmp_path: Path) -> None:
    arr = np.empty(2, dtype=object)
    arr[:] = [Payload(str(tmp_path / "PWNED")), 1]
    np.save(tmp_path / "objects.npy", arr, allow_pickle=True)
    for fmt in (None, "array", "idtrackerai"):
        with pytest.raises(TrajectoryError, match=r"objects\.npy"):
            load_trajectories(tmp_path / "objects.npy", format=fmt, allow_pickle=True)
    np.savez(tmp_path / "fish0.npz", X=arr, Y=np.zeros(2), frame=np.arange(2))
    with pytest.raises(TrajectoryError, match=r"fish0\.npz"):
        load_trajectories(tmp_path / "fish0.npz", allow_pickle=True)
    assert not (tmp_path / "PWNED").exists()


def test_a_real_idtracker_dictionary_reads_when_trusted(tmp_path: Path) -> None:
    pos = np.random.default_rng(1).uniform(0, 50, (40, 3, 2))
    arr = np.empty((), dtype=object)
    arr[()] = {"trajectories": pos, "frames_per_second": 25}
    np.save(tmp_path / "trajectories.npy", arr, allow_pickle=True)
    with pytest.raises(PickleRefused):
        load_trajectories(tmp_path)
    ds = load_trajectories(tmp_path, allow_pickle=True)
    np.testing.assert_array_equal(ds["position"].values, pos)
    assert ds.attrs["fps"] == 25


def test_a_zarr_store_with_a_pickle_codec_is_refused_before_opening(tmp_path: Path) -> None:
    store = tmp_path / "poses.zarr"
    (store / "position").mkdir(parents=True)
    (store / ".zgroup").write_text(json.dumps({"zarr_format": 2}))
    meta = {
        "zarr_format": 2,
        "shape": [2],
        "chunks": [2],
        "dtype": "|O",
        "compressor": None,
        "fill_value": 0,
        "filters": [{"id": "pickle", "protocol": 5}],
        "order": "C",
    }
    (store / "position" / ".zarray").write_text(json.dumps(meta))  # fmt: skip
    with pytest.raises(TrajectoryError, match="pickle codec"):
        load_trajectories(store)


CODE_RUNNING = {"pickle.load", "pickle.loads", "yaml.load", "yaml.unsafe_load", "eval", "exec",
                "marshal.load", "marshal.loads", "joblib.load", "torch.load", "shelve.open",
                "dill.load", "dill.loads", "cloudpickle.load", "cloudpickle.loads"}  # fmt: skip


def _dotted(node: ast.expr) -> str:
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Attribute):
        return f"{_dotted(node.value)}.{node.attr}"
    return ""


def _unpickling_calls(path: Path) -> list[tuple[str, str]]:
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if not isinstance(node, ast.Call):
            continue
        name = _dotted(node.func)
        if name in CODE_RUNNING:
            out.append((name, ast.unparse(node)))
        if name in ("np.load", "numpy.load"):
            for kw in node.keywords:
                if kw.arg == "allow_pickle" and not (
                    isinstance(kw.value, ast.Constant) and kw.value.value is False
                ):
                    out.append((name, ast.unparse(node)))
    return out


def test_the_package_has_one_unpickling_call_and_it_is_guarded() -> None:
    """Every call in the package that can run code from data (parsed, not grepped)."""
    hits = [
        (path.relative_to(PACKAGE).as_posix(), call)
        for path in sorted(PACKAGE.rglob("*.py"))
        for _, call in _unpickling_calls(path)
    ]
    assert hits == [("io/idtrackerai.py", "np.load(path, allow_pickle=True)")], hits
    source = (PACKAGE / "io" / "idtrackerai.py").read_text()
    guard = source.index("if not allow_pickle:")
    assert guard < source.index("np.load(path, allow_pickle=True)")
