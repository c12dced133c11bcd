"""Malformed ``cascadesweep simulate`` calls: exit 2, the option and value named, nothing written.

The base call is a valid, tiny simulation; each case changes one option (the
last value given wins) and must be refused before any compute, with nothing
written to ``--out`` or the working folder. The harness is in
``tests/fixtures/bad_input.py``.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest
from bad_input import Case, Invocation, refused_clearly, run_case
from readonly import readonly_dir

BASE = ["simulate", "--L", "8", "--eta", "0.2", "--steps", "200", "--warmup", "10",
        "--perturb-every", "50", "--no-progress"]  # fmt: skip


def sim_case(
    id: str,
    *options: str,
    field: str,
    value: str,
    out: Callable[[Path], str] | None = None,
) -> Case:
    def build(tmp: Path) -> Invocation:
        extra = ["--out", out(tmp)] if out is not None else []
        return Invocation([*BASE, *options, *extra])

    return Case(id, build, field, value)


def bad_value(id: str, option: str, value: str) -> Case:
    """One option given a bad value: refused naming the option's field and the value."""
    field = option.removeprefix("--").replace("-", "_")
    return sim_case(id, option, value, field=field, value=value)


def _taken_file(tmp: Path) -> str:
    (tmp / "taken").write_text("x")
    return str(tmp / "taken")


def _under_file(tmp: Path) -> str:
    (tmp / "taken").write_text("x")
    return str(tmp / "taken" / "run.zarr")


def _taken_dir(tmp: Path) -> str:
    (tmp / "run.zarr").mkdir()
    return str(tmp / "run.zarr")


def _readonly(tmp: Path) -> str:
    where = readonly_dir(tmp)
    if where is None:
        pytest.skip("no folder that this process cannot write into")
    return str(where / "run.zarr")


SIMULATE_CASES: list[Case] = [
    bad_value("L too small", "--L", "1"),
    bad_value("L negative", "--L", "-8"),
    sim_case("L not a number", "--L", "eight", field="--L", value="eight"),
    sim_case("L fractional", "--L", "8.5", field="--L", value="8.5"),
    bad_value("eta above 1", "--eta", "1.5"),
    bad_value("eta negative", "--eta", "-0.1"),
    bad_value("eta NaN", "--eta", "nan"),
    bad_value("zero density", "--rho", "0"),
    bad_value("negative radius", "--R", "-1"),
    bad_value("zero speed", "--v0", "0"),
    bad_value("infinite speed", "--v0", "inf"),
    bad_value("unknown variant", "--variant", "nosuch"),
    bad_value("zero leader weight", "--leader-weight", "0"),
    bad_value("zero perturb-every", "--perturb-every", "0"),
    bad_value("amplitude above pi", "--perturb-amplitude", "4"),
    bad_value("zero steps", "--steps", "0"),
    bad_value("negative warmup", "--warmup", "-1"),
    bad_value("negative threshold", "--threshold", "-1"),
    bad_value("threshold beyond pi", "--threshold", "4"),
    bad_value("zero threshold factor", "--threshold-factor", "0"),
    bad_value("negative seed", "--seed", "-1"),
    bad_value("zero sample-every", "--sample-every", "0"),
    bad_value("negative trace-frames", "--trace-frames", "-1"),
    bad_value("zero chunk-steps", "--chunk-steps", "0"),
    sim_case("--out is a file", field="--out", value="taken", out=_taken_file),
    sim_case("--out exists", field="--out", value="run.zarr", out=_taken_dir),
    sim_case("--out under a file", field="--out", value="taken", out=_under_file),
    sim_case("--out read-only", field="--out", value="run.zarr", out=_readonly),
    sim_case("--out empty", field="--out", value="''", out=lambda tmp: ""),
    sim_case("--out unknown protocol", field="--out", value="nosuchproto",
             out=lambda tmp: "nosuchproto://bucket/run.zarr"),
]  # fmt: skip


@pytest.mark.parametrize("case", SIMULATE_CASES, ids=lambda c: c.id)
def test_simulate_refuses_clearly(case: Case, tmp_path: Path) -> None:
    refused_clearly(case, tmp_path)


def test_the_base_call_runs(tmp_path: Path) -> None:
    """The control: the base call, with a fresh --out, simulates and writes."""
    case = sim_case("base", field="", value="", out=lambda tmp: str(tmp / "run.zarr"))
    out = run_case(case, tmp_path)
    assert out.code == 0, out.explain()
    assert (tmp_path / "run.zarr" / "zarr.json").exists()


def test_there_are_at_least_twenty_cases() -> None:
    assert len(SIMULATE_CASES) >= 20
