"""Bad avalanche definitions (command line, sweep files): exit 2, named, nothing written."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import pytest
import yaml

from tests.fixtures.bad_input import Case, Invocation, refused_clearly, run_case

BASE: dict[str, Any] = {
    "name": "defs",
    "grid": {"L": [8], "eta": [0.2], "thresholds": [{"factor": 2.5}], "seeds": 1},
    "model": {"perturbations": 2, "warmup": 10, "trace_frames": 10, "sample_every": 10},
    "store": "data/defs.zarr",
    "cluster": {"kind": "local", "workers": 1},
    "tracking": {"enabled": False},
}


def _case(id: str, field: str, value: str, *, analysis=None, model=None, args=()) -> Case:
    def build(tmp: Path) -> Invocation:
        data = copy.deepcopy(BASE)
        data.setdefault("analysis", {}).update(analysis or {})
        data["model"].update(model or {})
        path = tmp / "sweep.yaml"
        path.write_text(yaml.safe_dump(data, sort_keys=False))
        command = list(args) or ["validate"]
        return Invocation([command[0], str(path), *command[1:]])

    return Case(id, build, field, value)


CASES = [
    _case("file-merge-gap-negative", "analysis.merge_gap", "-1", analysis={"merge_gap": -1}),
    _case("file-merge-gap-float", "analysis.merge_gap", "1.5", analysis={"merge_gap": 1.5}),
    _case("file-min-active-zero", "analysis.min_active", "0", analysis={"min_active": 0}),
    _case("file-min-active-text", "analysis.min_active", "two", analysis={"min_active": "two"}),
    _case(
        "file-min-active-short-trace", "analysis.min_active", "trace_frames",
        analysis={"min_active": 2}, model={"trace_frames": 10},
    ),
    _case(
        "file-response-no-leader", "analysis.selection", "response",
        analysis={"selection": "response"}, model={"variant": "standard"},
    ),
    _case("cli-merge-gap-negative", "--merge-gap", "-1", args=("aggregate", "--merge-gap", "-1")),
    _case("cli-merge-gap-float", "--merge-gap", "1.5", args=("aggregate", "--merge-gap", "1.5")),
    _case(
        "cli-min-active-zero", "--min-active", "0",
        args=("report", "--out", "r", "--min-active", "0"),
    ),
    _case("cli-status-min-active", "--min-active", "-3", args=("status", "--min-active", "-3")),
    _case(
        "cli-min-active-short-trace", "min_active", "trace_frames",
        args=("aggregate", "--min-active", "2"),
    ),
    _case(
        "cli-response-no-leader", "selection", "response", model={"variant": "standard"},
        args=("aggregate", "--selection", "response"),
    ),
]  # fmt: skip


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.id)
def test_bad_definitions_are_refused_clearly(case: Case, tmp_path: Path) -> None:
    out = refused_clearly(case, tmp_path)
    assert out.code == 2


def test_the_options_are_accepted_by_validate(tmp_path: Path) -> None:
    ok = _case(
        "ok", "", "", analysis={"min_active": 2, "merge_gap": 5, "selection": "response"},
        model={"trace_frames": 500},
    )  # fmt: skip
    out = run_case(ok, tmp_path)
    assert out.code == 0, out.explain()


def test_status_names_the_definition(tmp_path: Path) -> None:
    from tests.fixtures.bad_input import invoke

    case = _case("status", "", "", analysis={"selection": "response"})
    inv = case.build(tmp_path)
    code, out, tb = invoke(["status", inv.args[1], "--merge-gap", "2"], tmp_path)
    assert code == 0 and tb is None, out
    assert "selection response" in out
    assert "min_active 1, merge_gap 2" in out and "upper bound" in out
