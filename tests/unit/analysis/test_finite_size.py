"""One sweep cell across sizes: failures become problems with codes; the status reads the codes."""

from __future__ import annotations

import numpy as np

from cascadesweep.analysis.finite_size import analyse_cell, cell_status
from cascadesweep.analysis.problems import Problem, ProblemCode, Severity
from cascadesweep.analysis.synthetic import truncated_power_law


def test_analyse_cell_too_few_sizes_is_marked_not_computed():
    smp = truncated_power_law([8, 16], n_runs=3, n_per_run=200, seed=1)
    cell = analyse_cell(smp.size, smp.duration, smp.L, smp.run, n_boot=10, collapse_boot=0)
    assert cell.sizes is None and cell.status.startswith("failed")
    failed = {p.source for p in cell.problems if p.code == ProblemCode.FIT_FAILED}
    assert {"sizes", "durations"} <= failed
    assert any("at least 3 system sizes" in p.message for p in cell.problems)
    row = cell.row()
    assert "sizes:fit_failed" in row["problem_codes"].split("; ")
    assert "sizes: moment analysis needs at least 3 system sizes" in row["problems"]
    empty = analyse_cell(np.zeros(0, int), np.zeros(0, int), np.zeros(0), np.zeros(0, int))
    assert empty.status.startswith("empty") and "D" not in empty.row()


def test_a_good_cell_is_ok_and_its_problems_are_attributed():
    smp = truncated_power_law(
        [8, 16, 32, 64], n_runs=4, n_per_run=3000, seed=1, rounding="rint", duration_noise=0.2
    )
    cell = analyse_cell(smp.size, smp.duration, smp.L, smp.run, n_boot=20, collapse_boot=4)
    assert cell.sizes is not None and cell.sizes.reliable
    # the moments, <s>(t) and the size collapse are ok; the noisy durations do not collapse
    assert cell.fits == {"moments": "ok", "<s>(t)": "ok", "collapse_size": "ok",
                         "collapse_duration": "poor"}  # fmt: skip
    assert cell.status == "poor"  # the worst of the four
    assert cell.row()["status_collapse_duration"] == "poor"
    assert all(p.source for p in cell.problems)  # every pooled problem names its fit
    row = cell.row()
    assert row["size_problem_codes"] == "; ".join(p.code for p in cell.sizes.problems)


def _p(code: ProblemCode, source: str) -> Problem:
    return Problem.of(code, f"message of {code}", source=source)


def test_status_from_codes():
    assert cell_status([]) == "ok"
    # warnings never make a fit or a cell worse than ok
    assert cell_status([_p(ProblemCode.SYSTEMATIC_EXCEEDS_STATISTICAL, "size")]) == "ok"
    # one rule for every fit: a bad fit of the collapses counts as much as of the moments
    assert cell_status([_p(ProblemCode.POOR_COLLAPSE, "collapse_size")]) == "poor"
    assert cell_status([_p(ProblemCode.SIGMA_CURVED, "size")]) == "poor"
    for source in ("size", "duration", "<s>(t)", "collapse_duration"):
        assert cell_status([_p(ProblemCode.SINGLE_RUN, source)]) == "unreliable"
    # too little data outweighs a bad fit; a fit not made outweighs both
    mixed = [_p(ProblemCode.POOR_COLLAPSE, "collapse_size"), _p(ProblemCode.SINGLE_RUN, "size")]
    assert cell_status(mixed) == "unreliable"
    assert cell_status([*mixed, _p(ProblemCode.FIT_FAILED, "<s>(t)")]) == "failed"
    # neither moment analysis made: no exponent at all, the messages say why
    both = [_p(ProblemCode.FIT_FAILED, "sizes"), _p(ProblemCode.FIT_FAILED, "durations")]
    status = cell_status(both)
    assert status.startswith("failed: sizes: message of fit_failed; durations: ")
    # the verdict reads the severity, not the message
    odd = Problem(ProblemCode.SINGLE_RUN, "no bootstrap error, nothing else", Severity.WARNING)
    assert cell_status([odd.within("size")]) == "ok"
