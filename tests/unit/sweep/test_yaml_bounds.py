"""Hostile sweep files: YAML that would explode, crash or hang is refused fast, naming the field.

Every case is a raw sweep file (or an option) that once ran for minutes or
ended in a traceback: a "billion laughs" alias bomb, a self-referencing
alias, lists nested 5,000 deep, a seed of 2**63, a 5,000-character store path,
``~nosuchuser``. Through the real CLI (``validate`` and ``submit``) each must
exit 2 with the field path and the value in the message, and write nothing.
The harness (``tests/fixtures/bad_input.py``) counts them as the table
"hostile sweep files".
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from bad_input import Case, Invocation, refused_clearly

from cascadesweep.sweep.config import load_sweep, parse_sweep
from cascadesweep.sweep.document import MAX_DEPTH, MAX_SWEEP_BYTES, SweepConfigError

GRID = """\
grid:
  L: [8]
  eta: [0.2]
  thresholds: [{factor: 2.5}]
  seeds: SEEDS
"""
MODEL = """\
model: {perturbations: 2, warmup: 10, trace_frames: 10, sample_every: 10}
cluster: {kind: local, workers: 1}
"""


def sweep_text(*, seeds: str = "1", store: str = "data/bad.zarr", extra: str = "") -> str:
    """A small valid sweep file with ``seeds`` and ``store`` replaced and ``extra`` appended."""
    return f"name: bad\n{GRID.replace('SEEDS', seeds)}{MODEL}store: '{store}'\n{extra}"


def laughs(levels: int) -> str:
    """The "billion laughs": level k is a list of 9 aliases of level k-1 (9**levels strings)."""
    lines = ["lol0: &l0 [lol, lol, lol, lol, lol, lol, lol, lol, lol]"]
    for k in range(1, levels + 1):
        lines.append(f"lol{k}: &l{k} [{', '.join([f'*l{k - 1}'] * 9)}]")
    return "\n".join(lines) + "\n"


def nested(depth: int) -> str:
    return "[" * depth + "]" * depth


def mapping_nested(depth: int) -> str:
    return "{a: " * depth + "1" + "}" * depth


def yaml_case(
    id: str,
    text: str | Callable[[Path], str],
    *,
    field: str,
    value: str,
    args: tuple[str, ...] = (),
) -> Case:
    """A raw sweep file ``sweep.yaml`` (``text`` may depend on the case folder)."""

    def build(tmp: Path, command: str = "validate") -> Invocation:
        path = tmp / "sweep.yaml"
        path.write_text(text(tmp) if callable(text) else text, encoding="utf-8")
        extra = ("--no-progress",) if command == "submit" else ()
        return Invocation([command, str(path), *extra, *args])

    return Case(id, build, field, value)


def _tls(tmp: Path) -> str:
    return sweep_text().replace(
        "cluster: {kind: local, workers: 1}",
        "cluster:\n  kind: address\n  address: tls://127.0.0.1:8786\n"
        "  security: {tls_ca_file: ~nosuchuser/ca.pem, tls_client_cert: ~nosuchuser/c.pem}",
    )


YAML_CASES: list[Case] = [
    # -- anchors and aliases: refused where they appear, before any expansion
    yaml_case("billion laughs", laughs(9) + sweep_text(), field="lol0", value="anchor &l0"),
    yaml_case("alias bomb as the seed list", laughs(9) + sweep_text(seeds="*l9"),
              field="lol0", value="&l0"),
    yaml_case("self-referencing alias", sweep_text(seeds="&s [*s]"), field="grid.seeds",
              value="&s"),
    yaml_case("undefined alias", sweep_text(seeds="*nowhere"), field="grid.seeds",
              value="*nowhere"),
    yaml_case("merge key", "defaults: &d {L: [8]}\n" + sweep_text(), field="defaults",
              value="&d"),
    # -- depth
    yaml_case("lists nested 5000 deep", sweep_text(seeds=nested(5000)), field="grid.seeds",
              value=f"more than {MAX_DEPTH} levels"),
    yaml_case("mappings nested 5000 deep", sweep_text(extra=f"description: {mapping_nested(5000)}"),
              field="description", value=f"more than {MAX_DEPTH} levels"),
    yaml_case("lists nested 40 deep", sweep_text(seeds=nested(40)), field="grid.seeds",
              value=f"more than {MAX_DEPTH} levels"),
    # -- numbers beyond 64 bits
    yaml_case("seed 2**63 in a list", sweep_text(seeds=f"[0, {2**63}]"), field="grid.seeds.1",
              value=str(2**63)),
    yaml_case("seed count 2**63", sweep_text(seeds=str(2**63)), field="grid.seeds",
              value=str(2**63)),
    yaml_case("seed 2**70 in hex", sweep_text(seeds=f"[{hex(2**70)}]"), field="grid.seeds.0",
              value=str(2**70)),
    yaml_case("chunk_steps 10**30", sweep_text(extra=f"chunk_steps: {10**30}"),
              field="chunk_steps", value=str(10**30)),
    # -- strings and paths
    yaml_case("5000-character store path", sweep_text(store="a" * 5000), field="store",
              value="5000 characters"),
    yaml_case("300-byte file name in the store path", sweep_text(store="d/" + "b" * 300),
              field="store", value="name of 300"),
    yaml_case("5000-character description", sweep_text(extra=f"description: {'x' * 5000}"),
              field="description", value="5000 characters"),
    yaml_case("~nosuchuser store", sweep_text(store="~nosuchuser/s.zarr"), field="store",
              value="nosuchuser"),
    yaml_case("~nosuchuser tracking folder",
              sweep_text(extra="tracking: {uri: ~nosuchuser/mlruns}"), field="tracking.uri",
              value="nosuchuser"),
    yaml_case("~nosuchuser --tracking-uri", sweep_text(), field="tracking.uri (--tracking-uri)",
              value="nosuchuser", args=("--tracking-uri", "~nosuchuser/mlruns")),
    yaml_case("~nosuchuser TLS files", _tls, field="cluster.security.tls_ca_file",
              value="nosuchuser"),
    # -- size
    yaml_case("file over the size limit",
              sweep_text(extra="# " + "x" * (MAX_SWEEP_BYTES + 10) + "\n"),
              field="sweep.yaml", value=f"{MAX_SWEEP_BYTES // 1024} KiB"),
]  # fmt: skip


def _as_submit(case: Case) -> Case:
    build: Any = case.build
    return Case(case.id, lambda tmp: build(tmp, "submit"), case.field, case.value)


SUBMIT_YAML_CASES = [_as_submit(c) for c in YAML_CASES]


@pytest.mark.parametrize("case", YAML_CASES, ids=lambda c: c.id)
def test_validate_refuses_hostile_yaml(case: Case, tmp_path: Path) -> None:
    refused_clearly(case, tmp_path)


@pytest.mark.parametrize("case", SUBMIT_YAML_CASES, ids=lambda c: c.id)
def test_submit_refuses_hostile_yaml(case: Case, tmp_path: Path) -> None:
    refused_clearly(case, tmp_path)


def test_the_base_text_is_valid(tmp_path: Path) -> None:
    """The control: the same text without the hostile part is a valid sweep."""
    path = tmp_path / "sweep.yaml"
    path.write_text(sweep_text(seeds="[0, 9223372036854775807]"), encoding="utf-8")
    cfg = load_sweep(path)
    assert cfg.grid.seed_list == [0, 2**63 - 1]
    assert cfg.store == str((tmp_path / "data" / "bad.zarr").resolve())


@pytest.mark.parametrize("levels", [9, 30])
def test_alias_bomb_is_refused_within_two_seconds(levels: int) -> None:
    """9 levels once ran for minutes (x9 per level); 30 would be 9**30 strings."""
    text = laughs(levels) + sweep_text(seeds=f"*l{levels}")
    parse_sweep(sweep_text())  # the schema's first use is not what is timed
    t0 = time.perf_counter()
    with pytest.raises(SweepConfigError, match="anchor &l0"):
        parse_sweep(text)
    assert time.perf_counter() - t0 < 2.0


@pytest.mark.parametrize("depth", [5_000, 100_000])
def test_deep_nesting_is_refused_within_two_seconds(depth: int) -> None:
    parse_sweep(sweep_text())  # the schema's first use is not what is timed
    t0 = time.perf_counter()
    with pytest.raises(SweepConfigError, match=r"grid\.seeds\.0\.0.*levels"):
        parse_sweep(sweep_text(seeds=nested(depth)))
    assert time.perf_counter() - t0 < 2.0


def test_nesting_up_to_the_bound_reaches_the_schema() -> None:
    """Depth MAX_DEPTH is read (the schema then refuses a list of lists as seeds)."""
    with pytest.raises(SweepConfigError) as info:
        parse_sweep(sweep_text(seeds=nested(MAX_DEPTH - 2)))
    assert "levels" not in str(info.value)
    assert "grid.seeds" in str(info.value)


def test_a_seed_list_of_python_ints_is_bounded_too() -> None:
    """The schema bounds seeds itself (a config built in code never meets the YAML loader)."""
    from cascadesweep.sweep.config import Grid

    with pytest.raises(ValueError, match=r"\[0, 2\*\*63\)"):
        Grid(L=[8], eta=[0.2], thresholds=[{"factor": 2.5}], seeds=[2**63])
