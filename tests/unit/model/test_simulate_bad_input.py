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
    sim_case("L too small", "--L", "1", field="L", value="1"),
    sim_case("L negative", "--L", "-8", field="L", value="-8"),
    sim_case("L not a number", "--L", "eight", field="--L", value="eight"),
    sim_case("L fractional", "--L", "8.5", field="--L", value="8.5"),
    sim_case("eta above 1", "--eta", "1.5", field="eta", value="1.5"),
    sim_case("eta negative", "--eta", "-0.1", field="eta", value="-0.1"),
    sim_case("eta NaN", "--eta", "nan", field="eta", value="nan"),
    sim_case("zero density", "--rho", "0", field="rho", value="0"),
    sim_case("negative radius", "--R", "-1", field="R", value="-1"),
    sim_case("zero speed", "--v0", "0", field="v0", value="0"),
    sim_case("infinite speed", "--v0", "inf", field="v0", value="inf"),
    sim_case("unknown variant", "--variant", "nosuch", field="variant", value="nosuch"),
    sim_case("zero leader weight", "--leader-weight", "0", field="leader_weight", value="0"),
    sim_case("zero perturb-every", "--perturb-every", "0", field="perturb_every", value="0"),
    sim_case("amplitude above pi", "--perturb-amplitude", "4", field="perturb_amplitude",
             value="4"),
    sim_case("zero steps", "--steps", "0", field="steps", value="0"),
    sim_case("negative warmup", "--warmup", "-1", field="warmup", value="-1"),
    sim_case("negative threshold", "--threshold", "-1", field="threshold", value="-1"),
    sim_case("threshold beyond pi", "--threshold", "4", field="threshold", value="4"),
    sim_case("zero threshold factor", "--threshold-factor", "0", field="threshold_factor",
             value="0"),
    sim_case("negative seed", "--seed", "-1", field="seed", value="-1"),
    sim_case("zero sample-every", "--sample-every", "0", field="sample_every", value="0"),
    sim_case("negative trace-frames", "--trace-frames", "-1", field="trace_frames", value="-1"),
    sim_case("zero chunk-steps", "--chunk-steps", "0", field="chunk_steps", value="0"),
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
