"""One status per fit and one rule for a cell's verdict, read from problem codes; shown on the
console line, in the exponents table and in the report's summary."""

from __future__ import annotations

import csv

import pytest

from cascadesweep.analysis.finite_size import analyse_cell
from cascadesweep.analysis.problems import SEVERITY, Problem, ProblemCode, Severity
from cascadesweep.analysis.synthetic import truncated_power_law
from cascadesweep.analysis.verdicts import (
    FITS,
    QUALITY_CODES,
    RULE_TEXT,
    FitStatus,
    cell_verdict,
    fit_status,
    fit_statuses,
    scope_note,
    statuses_text,
)
from cascadesweep.jobs.aggregate import AggregateReport, write_exponents


def _p(code: ProblemCode, source: str = "") -> Problem:
    return Problem.of(code, f"message of {code}", source=source)


@pytest.mark.parametrize("code", sorted(SEVERITY))  # every code a fit can report
def test_every_code_has_one_meaning(code):
    status = fit_status([_p(code)], made=True)
    problem = _p(code)
    if code == ProblemCode.FIT_FAILED:
        assert status is FitStatus.FAILED
    elif problem.severity == Severity.WARNING:
        assert status is FitStatus.OK
    elif code in QUALITY_CODES:
        assert status is FitStatus.POOR
    else:
        assert status is FitStatus.UNRELIABLE


def test_a_fit_without_result_failed_and_one_not_tried_is_not_counted():
    assert fit_status([], made=False) is FitStatus.FAILED
    made = {"moments": True, "<s>(t)": True, "collapse_size": None, "collapse_duration": None}
    fits = fit_statuses([], made)
    assert fits["collapse_size"] is FitStatus.NOT_RUN
    assert cell_verdict(fits) == "ok"


def test_the_verdict_is_the_worst_fit():
    order = ["ok", "poor", "unreliable", "failed"]
    for i, worst in enumerate(order):
        fits = dict(zip(FITS, [FitStatus(order[j]) for j in (0, i, 0, 0)], strict=True))
        assert cell_verdict(fits) == worst
    text = statuses_text(dict(zip(FITS, map(FitStatus, order), strict=True)))
    assert text == "moments ok, <s>(t) poor, collapse_size unreliable, collapse_duration failed"


def test_problems_are_counted_for_their_own_fit_only():
    problems = [
        _p(ProblemCode.POOR_COLLAPSE, "collapse_duration"),
        _p(ProblemCode.FIT_FAILED, "<s>(t)"),
        _p(ProblemCode.NO_INDUCED_RESPONSE, "selection"),
    ]
    fits = fit_statuses(problems, dict.fromkeys(FITS, True))
    assert fits == {"moments": "ok", "<s>(t)": "failed", "collapse_size": "ok",
                    "collapse_duration": "poor"}  # fmt: skip


def test_the_rule_names_every_status():
    for word in ("`ok`", "`poor`", "`unreliable`", "`failed`", "worst"):
        assert word in RULE_TEXT


def test_small_sizes_say_what_they_can_show_and_where_the_paper_sizes_are():
    note = scope_note([16, 24, 32, 16])
    assert note is not None and "L = 16-32" in note and "docs/results.md" in note
    assert "not expected to match" in note
    assert scope_note([16, 64, 128]) is None


@pytest.fixture(scope="module")
def cell():
    smp = truncated_power_law(
        [8, 16, 32, 64], n_runs=4, n_per_run=3000, seed=1, rounding="rint", duration_noise=0.2
    )
    return analyse_cell(smp.size, smp.duration, smp.L, smp.run, n_boot=20, collapse_boot=4,
                        eta=0.2, rule="c2.5")  # fmt: skip


def test_the_console_line_and_the_table_give_every_fit(cell, tmp_path):
    assert cell.status == "poor"  # the noisy durations do not collapse (quality > 3)
    csv_path, _ = write_exponents([cell], str(tmp_path / "s.zarr"))
    report = AggregateReport(cells=[cell], csv_path=csv_path, json_path="", n_runs=16,
                             tracked=False)  # fmt: skip
    lines = report.lines()
    assert lines[0].startswith(
        "eta=0.2 rule=c2.5 selection=all: poor (moments ok, <s>(t) ok, collapse_size ok, "
        "collapse_duration poor)"
    ), lines[0]
    assert any(line.startswith("    reason collapse_duration:poor_collapse: ") for line in lines)
    with open(csv_path, newline="") as f:
        (values,) = list(csv.DictReader(f))
    assert values["status"] == "poor"
    assert values["status_moments"] == "ok" and values["status_collapse_duration"] == "poor"
    assert values["status_s_of_t"] == "ok" and values["status_collapse_size"] == "ok"
