"""Malformed sweep files through the real CLI: exit 2, the field and value named, nothing written.

Each case is one sweep file (or one command-line override) that must be
refused by ``cascadesweep validate`` and by ``cascadesweep submit`` before any
work: no store, no tracking database, no log, nothing else in the folder.
The harness and its classes are in ``tests/fixtures/bad_input.py``; its
script prints the counts quoted in docs/concepts/reliability.md.
"""

from __future__ import annotations

import copy
import socket
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import yaml
from bad_input import Case, Invocation, refused_clearly, run_case
from readonly import readonly_dir

BASE: dict[str, Any] = {
    "name": "bad",
    "grid": {"L": [8], "eta": [0.2], "thresholds": [{"factor": 2.5}], "seeds": 1},
    "model": {"perturbations": 2, "warmup": 10, "trace_frames": 10, "sample_every": 10},
    "store": "data/bad.zarr",
    "cluster": {"kind": "local", "workers": 1},
}
DELETE = object()
Value = Any  # a literal, DELETE, or a callable of the case folder


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _apply(data: dict[str, Any], dotted: str, value: Any) -> None:
    *parents, last = dotted.split(".")
    node = data
    for part in parents:
        node = node.setdefault(part, {})
    if value is DELETE:
        node.pop(last, None)
    else:
        node[last] = value


def sweep_case(
    id: str,
    changes: dict[str, Value] | None = None,
    *,
    field: str,
    value: str,
    text: str | bytes | None = None,
    prepare: Callable[[Path], None] | None = None,
    args: tuple[str, ...] = (),
) -> Case:
    """A sweep file: BASE with ``changes`` (dotted keys), or the raw ``text``."""

    def build(tmp: Path, command: str = "validate") -> Invocation:
        if prepare is not None:
            prepare(tmp)
        path = tmp / "sweep.yaml"
        if text is not None:
            raw = text if isinstance(text, bytes) else text.encode()
        else:
            data = copy.deepcopy(BASE)
            for key, val in (changes or {}).items():
                _apply(data, key, val(tmp) if callable(val) else val)
            raw = yaml.safe_dump(data, sort_keys=False).encode()
        path.write_bytes(raw)
        extra = ("--no-progress",) if command == "submit" else ()
        return Invocation([command, str(path), *extra, *args])

    return Case(id, build, field, value)


def _as_submit(case: Case) -> Case:
    build: Any = case.build
    return Case(case.id, lambda tmp: build(tmp, "submit"), case.field, case.value)


def _file(name: str, content: bytes = b"not a folder\n") -> Callable[[Path], None]:
    def prepare(tmp: Path) -> None:
        (tmp / name).write_bytes(content)

    return prepare


def _readonly(tmp: Path) -> str:
    where = readonly_dir(tmp)
    if where is None:
        pytest.skip("no folder that this process cannot write into")
    return str(where / "sub" / "bad.zarr")


DUPLICATE_L = """\
name: bad
grid:
  L: [8]
  eta: [0.2]
  L: [12]
  thresholds: [{factor: 2.5}]
store: data/bad.zarr
"""
DUPLICATE_TOP = """\
name: bad
grid: {L: [8], eta: [0.2], thresholds: [{factor: 2.5}]}
store: data/bad.zarr
name: other
"""
DUPLICATE_IN_LIST = """\
name: bad
grid:
  L: [8]
  eta: [0.2]
  thresholds:
    - {factor: 2.5, factor: 2.8}
store: data/bad.zarr
"""
BIG = list(range(2, 1002))

SWEEP_CASES: list[Case] = [
    # -- the file itself
    sweep_case("binary file", text=b"\x89PNG\r\n\x1a\n\x00\xff\xfe\x00", field="sweep.yaml",
               value="UTF-8"),
    sweep_case("latin-1 text", text="name: caf\xe9\n".encode("latin-1"), field="sweep.yaml",
               value="UTF-8"),
    sweep_case("empty file", text="", field="sweep.yaml", value="empty"),
    sweep_case("only a comment", text="# nothing here\n", field="sweep.yaml", value="empty"),
    sweep_case("not YAML", text="name: [bad\n", field="sweep.yaml", value="line"),
    sweep_case("a list at the top", text="- 1\n- 2\n", field="top level", value="list"),
    sweep_case("a scalar at the top", text="just words\n", field="top level", value="str"),
    sweep_case("two documents", text="name: a\n---\nname: b\n", field="sweep.yaml",
               value="single document"),
    sweep_case("python tag", text="name: !!python/object/apply:os.system ['true']\n",
               field="sweep.yaml", value="python/object"),
    sweep_case("duplicate grid.L", text=DUPLICATE_L, field="grid.L", value="line 5"),
    sweep_case("duplicate top-level name", text=DUPLICATE_TOP, field="name", value="line 4"),
    sweep_case("duplicate key in a rule", text=DUPLICATE_IN_LIST, field="factor",
               value="line 6"),
    sweep_case("unknown top-level key", {"stor": "x.zarr"}, field="stor", value="unknown key"),
    sweep_case("unknown scale", field="--scale", value="paper", args=("--scale", "paper")),
    sweep_case("scales not a mapping", {"scales": [1, 2]}, field="scales", value="list"),
    # -- name and description
    sweep_case("no name", {"name": DELETE}, field="name", value="required"),
    sweep_case("name with a slash", {"name": "a/b"}, field="name", value="a/b"),
    sweep_case("empty name", {"name": ""}, field="name", value="''"),
    sweep_case("name too long", {"name": "n" * 150}, field="name", value="n" * 150),
    sweep_case("name a number", {"name": 5}, field="name", value="5"),
    sweep_case("description a list", {"description": ["a"]}, field="description",
               value="string"),
    # -- grid
    sweep_case("no grid", {"grid": DELETE}, field="grid", value="required"),
    sweep_case("L empty", {"grid.L": []}, field="grid.L", value="at least 1"),
    sweep_case("L too small", {"grid.L": [1]}, field="grid.L.0", value="got 1"),
    sweep_case("L duplicated", {"grid.L": [8, 8]}, field="grid.L", value="[8, 8]"),
    sweep_case("L a word", {"grid.L": ["eight"]}, field="grid.L.0", value="eight"),
    sweep_case("L fractional", {"grid.L": [8.5]}, field="grid.L.0", value="8.5"),
    sweep_case("L a bool", {"grid.L": [True]}, field="grid.L.0", value="true"),
    sweep_case("L a scalar", {"grid.L": 8}, field="grid.L", value="8"),
    sweep_case("eta above 1", {"grid.eta": [1.5]}, field="grid.eta.0", value="1.5"),
    sweep_case("eta negative", {"grid.eta": [-0.1]}, field="grid.eta.0", value="-0.1"),
    sweep_case("eta a bool", {"grid.eta": [True]}, field="grid.eta.0", value="true"),
    sweep_case("eta a word", {"grid.eta": ["high"]}, field="grid.eta.0", value="high"),
    sweep_case("eta NaN", {"grid.eta": [float("nan")]}, field="grid.eta.0", value="nan"),
    sweep_case("no thresholds", {"grid.thresholds": []}, field="grid.thresholds",
               value="at least 1"),
    sweep_case("rule with both kinds", {"grid.thresholds": [{"factor": 2.5, "absolute": 1.0}]},
               field="grid.thresholds.0", value="exactly one"),
    sweep_case("rule with neither", {"grid.thresholds": [{}]}, field="grid.thresholds.0",
               value="exactly one"),
    sweep_case("negative factor", {"grid.thresholds": [{"factor": -1}]},
               field="grid.thresholds.0.factor", value="-1"),
    sweep_case("absolute above pi", {"grid.thresholds": [{"absolute": 4}]},
               field="grid.thresholds.0.absolute", value="4"),
    sweep_case("misspelt rule", {"grid.thresholds": [{"fcator": 2.5}]},
               field="grid.thresholds.0.fcator", value="unknown key"),
    sweep_case("duplicate rules", {"grid.thresholds": [{"factor": 2.5}, {"factor": 2.5}]},
               field="grid", value="c2.5"),
    sweep_case("zero seeds", {"grid.seeds": 0}, field="grid.seeds", value="0"),
    sweep_case("seeds a bool", {"grid.seeds": True}, field="grid.seeds", value="true"),
    sweep_case("seeds a word", {"grid.seeds": "three"}, field="grid.seeds", value="three"),
    sweep_case("seeds fractional", {"grid.seeds": 2.5}, field="grid.seeds", value="2.5"),
    sweep_case("empty seed list", {"grid.seeds": []}, field="grid.seeds", value="empty"),
    sweep_case("duplicate seeds", {"grid.seeds": [1, 1]}, field="grid.seeds", value="[1, 1]"),
    sweep_case("negative seed", {"grid.seeds": [-1]}, field="grid.seeds", value="-1"),
    sweep_case("zero target", {"grid.target_avalanches": 0}, field="grid.target_avalanches",
               value="0"),
    sweep_case("unknown target rule", {"grid.target_rule": "c9"}, field="target_rule",
               value="c9"),
    sweep_case("zero max_seeds", {"grid.max_seeds": 0}, field="grid.max_seeds", value="0"),
    sweep_case("unknown grid key", {"grid.Ls": [8]}, field="grid.Ls", value="unknown key"),
    sweep_case("unknown variant on the grid", {"grid.variant": ["nosuch"]},
               field="grid.variant.0", value="nosuch"),
    sweep_case("10^9 runs", {"grid.L": BIG, "grid.eta": [i / 1000 for i in range(1000)],
                             "grid.seeds": 1000},
               field="grid", value="1000000000"),
    # -- model
    sweep_case("unknown model variant", {"model.variant": "nosuch"}, field="model.variant",
               value="nosuch"),
    sweep_case("zero density", {"model.rho": 0}, field="model.rho", value="0"),
    sweep_case("density too high", {"model.rho": 100}, field="model.rho", value="100"),
    sweep_case("radius a word", {"model.R": "one"}, field="model.R", value="one"),
    sweep_case("zero perturb_every", {"model.perturb_every": 0}, field="model.perturb_every",
               value="0"),
    sweep_case("zero perturbations", {"model.perturbations": 0}, field="model.perturbations",
               value="0"),
    sweep_case("perturbations a bool", {"model.perturbations": True},
               field="model.perturbations", value="true"),
    sweep_case("amplitude above pi", {"model.perturb_amplitude": 4},
               field="model.perturb_amplitude", value="4"),
    sweep_case("negative warmup", {"model.warmup": -1}, field="model.warmup", value="-1"),
    sweep_case("unknown model key", {"model.speed": 1}, field="model.speed", value="unknown key"),
    # -- store
    sweep_case("no store", {"store": DELETE}, field="store", value="required"),
    sweep_case("empty store", {"store": ""}, field="store", value="''"),
    sweep_case("store a number", {"store": 5}, field="store", value="5"),
    sweep_case("store is a file", {"store": "afile"}, field="store", value="afile",
               prepare=_file("afile")),
    sweep_case("store under a file", {"store": "afile/sub.zarr"}, field="store",
               value="afile", prepare=_file("afile")),
    sweep_case("store in a read-only place", {"store": _readonly}, field="store",
               value="bad.zarr"),
    sweep_case("unknown fsspec protocol", {"store": "nosuchproto://bucket/x.zarr"},
               field="store", value="nosuchproto"),
    # -- tracking
    sweep_case("tracking uri not a uri", {"tracking.uri": "not a uri"}, field="tracking.uri",
               value="not a uri"),
    sweep_case("tracking uri unknown scheme", {"tracking.uri": "ftp://host/db"},
               field="tracking.uri", value="ftp://host/db"),
    sweep_case("tracking uri without host", {"tracking.uri": "http://"}, field="tracking.uri",
               value="http://"),
    sweep_case("tracking file under a file",
               {"tracking.uri": lambda tmp: f"sqlite:///{tmp}/afile/mlflow.db"},
               field="tracking.uri", value="afile", prepare=_file("afile")),
    sweep_case("tracking enabled a word", {"tracking.enabled": "maybe"},
               field="tracking.enabled", value="maybe"),
    sweep_case("unknown tracking key", {"tracking.url": "x"}, field="tracking.url",
               value="unknown key"),
    sweep_case("tracking uri override", field="--tracking-uri", value="not a uri",
               args=("--tracking-uri", "not a uri")),
    # -- cluster
    sweep_case("unknown cluster kind", {"cluster.kind": "kubernetes"}, field="cluster.kind",
               value="kubernetes"),
    sweep_case("zero workers", {"cluster.workers": 0}, field="cluster.workers", value="0"),
    sweep_case("workers a bool", {"cluster.workers": True}, field="cluster.workers",
               value="true"),
    sweep_case("4096 local workers", {"cluster.workers": 4096}, field="cluster.workers",
               value="4096"),
    sweep_case("4096 workers override", field="--workers", value="4096",
               args=("--workers", "4096")),
    sweep_case("address kind without address", {"cluster.kind": "address"},
               field="cluster", value="address"),
    sweep_case("port out of range", {"cluster.kind": "address",
                                     "cluster.address": "tcp://127.0.0.1:99999"},
               field="cluster.address", value="99999"),
    sweep_case("address without scheme", {"cluster.kind": "address",
                                          "cluster.address": "127.0.0.1:8786"},
               field="cluster.address", value="127.0.0.1:8786"),
    sweep_case("scheduler not listening",
               {"cluster.kind": "address",
                "cluster.address": lambda tmp: f"tcp://127.0.0.1:{_free_port()}"},
               field="cluster.address", value="tcp://127.0.0.1:"),
    sweep_case("scheduler override port out of range", field="--scheduler", value="99999",
               args=("--scheduler", "tcp://127.0.0.1:99999")),
    sweep_case("zero cores per job", {"cluster.kind": "slurm", "cluster.jobqueue": {"cores": 0}},
               field="cluster.jobqueue.cores", value="0"),
    sweep_case("unknown cluster key", {"cluster.nodes": 3}, field="cluster.nodes",
               value="unknown key"),
    sweep_case("TLS file missing",
               {"cluster.kind": "address", "cluster.address": "tls://127.0.0.1:8786",
                "cluster.security": {"tls_ca_file": "missing-ca.pem"}},
               field="cluster.security.tls_ca_file", value="missing-ca.pem"),
    sweep_case("TLS settings for a tcp address",
               {"cluster.kind": "address", "cluster.address": "tcp://127.0.0.1:8786",
                "cluster.security": {"require_encryption": True}},
               field="cluster.security", value="tcp://127.0.0.1:8786"),
    sweep_case("TLS address without settings",
               {"cluster.kind": "address", "cluster.address": "tls://127.0.0.1:8786"},
               field="cluster.security", value="tls://127.0.0.1:8786"),
    # -- run settings
    sweep_case("negative retries", {"retries": -1}, field="retries", value="-1"),
    sweep_case("too many retries", {"retries": 1000}, field="retries", value="1000"),
    sweep_case("zero chunk_steps", {"chunk_steps": 0}, field="chunk_steps", value="0"),
    sweep_case("retries a bool", {"retries": True}, field="retries", value="true"),
]  # fmt: skip

SUBMIT_CASES = [_as_submit(c) for c in SWEEP_CASES]


@pytest.mark.parametrize("case", SWEEP_CASES, ids=lambda c: c.id)
def test_validate_refuses_clearly(case: Case, tmp_path: Path) -> None:
    refused_clearly(case, tmp_path)


@pytest.mark.parametrize("case", SUBMIT_CASES, ids=lambda c: c.id)
def test_submit_refuses_before_any_work(case: Case, tmp_path: Path) -> None:
    refused_clearly(case, tmp_path)


def test_the_base_sweep_is_valid(tmp_path: Path) -> None:
    """The control: without a change, the same harness calls the file valid."""
    out = run_case(sweep_case("base", field="", value=""), tmp_path)
    assert out.code == 0 and out.kind == "accepted", out.explain()
    assert not out.wrote, out.explain()


def test_there_are_at_least_sixty_cases() -> None:
    assert len(SWEEP_CASES) >= 60
