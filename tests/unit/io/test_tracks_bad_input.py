"""Malformed tracked data through ``cascadesweep tracks analyse``: exit 2, named, nothing written.

Every case writes one bad recording (or passes one bad option with a good
recording) into an empty folder and expects a clear refusal before any
compute: no output folder, no MLflow file, nothing else. The harness is in
``tests/fixtures/bad_input.py``.
"""

from __future__ import annotations

import pickle
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from bad_input import Case, Invocation, refused_clearly, run_case

FAST = ["--thresholds", "0.2:0.6:3", "--min-avalanches", "1", "--n-boot", "0", "--no-figures",
        "--no-track"]  # fmt: skip


def _walk(t: int = 120, n: int = 4) -> np.ndarray:
    rng = np.random.default_rng(3)
    heading = np.cumsum(rng.normal(0, 0.3, (t, n)), axis=0)
    steps = np.stack([np.cos(heading), np.sin(heading)], axis=2)
    return np.cumsum(steps, axis=0)


class Payload:
    """Unpickling this creates the file ``target``: proof that a pickle was executed."""

    def __init__(self, target: str):
        self.target = target

    def __reduce__(self) -> tuple[Callable[..., object], tuple[str, str]]:
        return (open, (self.target, "w"))


def write_pickle_payload(path: Path, target: Path) -> None:
    """An idtracker.ai-shaped ``trajectories.npy`` (a dict in a 0-d object array) with a payload."""
    content = {"trajectories": Payload(str(target)), "frames_per_second": 30}
    arr = np.empty((), dtype=object)
    arr[()] = content
    np.save(path, arr, allow_pickle=True)


def tracks_case(
    id: str,
    write: Callable[[Path], str | list[str]],
    *,
    field: str,
    value: str,
    options: tuple[str, ...] = (),
    out: Callable[[Path], str] | None = None,
) -> Case:
    """``write(folder)`` creates the input and returns its path argument(s)."""

    def build(tmp: Path) -> Invocation:
        src = write(tmp)
        dest = out(tmp) if out is not None else str(tmp / "result")
        srcs = [src] if isinstance(src, str) else src
        return Invocation(["tracks", "analyse", *srcs, "--out", dest, *FAST, *options])

    return Case(id, build, field, value)


def _npy(name: str, arr: np.ndarray) -> Callable[[Path], str]:
    def write(tmp: Path) -> str:
        np.save(tmp / name, arr, allow_pickle=False)
        return str(tmp / name)

    return write


def _good(tmp: Path) -> str:
    return _npy("walk.npy", _walk())(tmp)


def _bytes(name: str, content: bytes) -> Callable[[Path], str]:
    def write(tmp: Path) -> str:
        (tmp / name).write_bytes(content)
        return str(tmp / name)

    return write


def _payload(tmp: Path) -> str:
    write_pickle_payload(tmp / "trajectories.npy", tmp / "PWNED")
    return str(tmp / "trajectories.npy")


def _payload_folder(tmp: Path) -> str:
    (tmp / "session").mkdir()
    write_pickle_payload(tmp / "session" / "trajectories.npy", tmp / "PWNED")
    return str(tmp / "session")


def _object_list(tmp: Path) -> str:
    arr = np.empty(3, dtype=object)
    arr[:] = [Payload(str(tmp / "PWNED")), 1, 2]
    np.save(tmp / "objects.npy", arr, allow_pickle=True)
    return str(tmp / "objects.npy")


def _pickle_file(tmp: Path) -> str:
    (tmp / "data.npy").write_bytes(pickle.dumps(Payload(str(tmp / "PWNED"))))
    return str(tmp / "data.npy")


def _npz(name: str, **arrays: np.ndarray) -> Callable[[Path], str]:
    def write(tmp: Path) -> str:
        folder = tmp / "trex"
        folder.mkdir(exist_ok=True)
        np.savez(folder / name, **arrays)
        return str(folder)

    return write


def _npz_objects(tmp: Path) -> str:
    folder = tmp / "trex"
    folder.mkdir()
    x = np.empty(3, dtype=object)
    x[:] = [Payload(str(tmp / "PWNED")), 1, 2]
    np.savez(folder / "fish0.npz", X=x, Y=np.zeros(3), frame=np.arange(3))
    return str(folder)


def _two_arrays(tmp: Path) -> list[str]:
    return [_npy("a.npy", _walk())(tmp), _npy("b.npy", _walk())(tmp)]


def _empty_folder(tmp: Path) -> str:
    (tmp / "nothing").mkdir()
    return str(tmp / "nothing")


def _text(name: str, text: str) -> Callable[[Path], str]:
    return _bytes(name, text.encode())


def _existing(kind: str) -> Callable[[Path], str]:
    def out(tmp: Path) -> str:
        if kind == "file":
            (tmp / "taken").write_text("x")
            return str(tmp / "taken")
        if kind == "under-file":
            (tmp / "taken").write_text("x")
            return str(tmp / "taken" / "sub")
        (tmp / "taken").mkdir()
        return str(tmp / "taken")

    return out


T = 120
TRACKS_CASES: list[Case] = [
    tracks_case("missing path", lambda tmp: str(tmp / "nope.npy"), field="nope.npy",
                value="do not exist"),
    tracks_case("pickle payload in trajectories.npy", _payload, field="trajectories.npy",
                value="--allow-pickle"),
    tracks_case("pickle payload in a session folder", _payload_folder,
                field="trajectories.npy", value="--allow-pickle"),
    tracks_case("pickle payload, format forced", _payload, field="trajectories.npy",
                value="--allow-pickle", options=("--format", "idtrackerai")),
    tracks_case("pickle payload read as array", _payload, field="trajectories.npy",
                value="--allow-pickle", options=("--format", "array")),
    tracks_case("object array, not a dict", _object_list, field="objects.npy",
                value="object"),
    tracks_case("raw pickle named .npy", _pickle_file, field="data.npy", value="not a .npy"),
    tracks_case("garbage .npy", _bytes("junk.npy", b"\x93NUMPY garbage"), field="junk.npy",
                value="not a .npy"),
    tracks_case("2-D array", _npy("flat.npy", np.zeros((T, 4))), field="flat.npy",
                value="(120, 4)"),
    tracks_case("3-D positions", _npy("xyz.npy", np.zeros((T, 4, 3))), field="xyz.npy",
                value="(120, 4, 3)"),
    tracks_case("string array", _npy("words.npy", np.array([["a", "b"]] * 3)),
                field="words.npy", value="<U1"),
    tracks_case("one individual", _npy("one.npy", _walk(n=1)), field="individual",
                value="1"),
    tracks_case("too few frames", _npy("short.npy", _walk(t=4)), field="frames", value="4"),
    tracks_case("empty folder", _empty_folder, field="nothing", value="no TRex"),
    tracks_case("TRex file without X", _npz("fish0.npz", Y=np.zeros(3), frame=np.arange(3)),
                field="fish0.npz", value="needs X, Y"),
    tracks_case("TRex X and Y lengths differ",
                _npz("fish0.npz", X=np.zeros(5), Y=np.zeros(3), frame=np.arange(5)),
                field="fish0.npz", value="5"),
    tracks_case("TRex file with objects", _npz_objects, field="fish0.npz", value="object"),
    tracks_case("empty CSV", _text("empty.csv", ""), field="empty.csv", value="cannot read"),
    tracks_case("CSV with words", _text("words.csv", "frame,id,x,y\n0,a,1,oops\n1,a,2,3\n"),
                field="words.csv", value="oops"),
    tracks_case("CSV without y", _text("nox.csv", "frame,id,x\n0,a,1\n"), field="nox.csv",
                value="columns"),
    tracks_case("binary CSV", _bytes("bin.csv", b"\xff\xfe\x00\x81" * 20), field="bin.csv",
                value="cannot read"),
    tracks_case("idtracker table, bad header", _text("trajectories.txt", "X1\tY1\tZ1\n1\t2\t3\n"),
                field="trajectories.txt", value="Z1"),
    tracks_case("idtracker table, words",
                _text("trajectories.txt", "X1\tY1\n1\tnope\n"), field="trajectories.txt",
                value="nope"),
    tracks_case("unknown suffix", _text("data.xyz", "1 2 3\n"), field="data.xyz",
                value=".xyz"),
    tracks_case("garbage netCDF", _bytes("data.nc", b"not netcdf at all"), field="data.nc",
                value="netCDF"),
    tracks_case("unknown --format", _good, field="format", value="nosuch",
                options=("--format", "nosuch")),
    tracks_case("zero --fps", _good, field="fps", value="0", options=("--fps", "0")),
    tracks_case("NaN --fps", _good, field="fps", value="nan", options=("--fps", "nan")),
    tracks_case("bad --thresholds", _good, field="thresholds", value="a:b:c",
                options=("--thresholds", "a:b:c")),
    tracks_case("thresholds beyond pi", _good, field="thresholds", value="4.0",
                options=("--thresholds", "1,4")),
    tracks_case("even --smooth-window", _good, field="smooth_window", value="4",
                options=("--smooth-window", "4")),
    tracks_case("negative --max-gap", _good, field="max_gap", value="-1",
                options=("--max-gap", "-1")),
    tracks_case("bad --interval", _good, field="interval", value="'1'",
                options=("--interval", "1")),
    tracks_case("--level outside (0, 1)", _good, field="level", value="1.5",
                options=("--level", "1.5")),
    tracks_case("negative --n-boot", _good, field="n_boot", value="-1",
                options=("--n-boot", "-1")),
    tracks_case("--out is a file", _good, field="taken", value="not a folder",
                out=_existing("file")),
    tracks_case("--out under a file", _good, field="--out", value="taken",
                out=_existing("under-file")),
    tracks_case("--out exists", _good, field="taken", value="exists", out=_existing("dir")),
    tracks_case("several non-TRex paths", _two_arrays, field="b.npy", value="only for TRex"),
]  # fmt: skip


@pytest.mark.parametrize("case", TRACKS_CASES, ids=lambda c: c.id)
def test_tracks_analyse_refuses_clearly(case: Case, tmp_path: Path) -> None:
    refused_clearly(case, tmp_path)
    assert not (tmp_path / "PWNED").exists(), "a pickle payload was executed"


def test_the_good_recording_is_analysed(tmp_path: Path) -> None:
    """The control: the recording the option cases use is accepted as it is."""
    case = tracks_case("good", _good, field="", value="")
    out = run_case(case, tmp_path)
    assert out.code == 0, out.explain()
    assert (tmp_path / "result" / "exponents.json").exists()


def test_there_are_at_least_twenty_cases() -> None:
    assert len(TRACKS_CASES) >= 20
