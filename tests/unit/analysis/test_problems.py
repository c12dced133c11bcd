"""Problems are data: codes with severities; verdicts read them, messages only explain."""

from __future__ import annotations

import dataclasses

import pytest

from cascadesweep.analysis.problems import (
    SEVERITY,
    Problem,
    ProblemCode,
    Severity,
    is_reliable,
    join_codes,
    join_messages,
    problem_columns,
)


def test_every_code_has_a_severity():
    assert set(SEVERITY) == set(ProblemCode)
    assert {str(s) for s in SEVERITY.values()} == {"warning", "unreliable"}


def test_problem_is_frozen_and_attributable():
    p = Problem.of(ProblemCode.SINGLE_RUN, "a single run at L=[8.0]: no bootstrap error")
    assert p.severity == Severity.UNRELIABLE and p.unreliable and p.source == ""
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.code = ProblemCode.SIGMA_CURVED  # type: ignore[misc]
    q = p.within("size")
    assert (q.code, q.message, q.source) == (p.code, p.message, "size") and p.source == ""
    assert str(q) == "size: a single run at L=[8.0]: no bootstrap error"
    assert Problem(ProblemCode.SINGLE_RUN, "x", "unreliable").unreliable  # plain strings work


def test_reliability_and_joins_read_codes_not_messages():
    warn = Problem.of(ProblemCode.SHORT_FIT_RANGE, "no bootstrap error (in a warning's text)")
    bad = Problem.of(ProblemCode.NO_BOOTSTRAP_ERROR, "anything at all", source="<s>(t)")
    assert is_reliable([warn]) and not is_reliable([warn, bad]) and is_reliable([])
    assert join_messages([warn, bad]) == (
        "no bootstrap error (in a warning's text); <s>(t): anything at all"
    )
    assert join_codes([warn, bad]) == "short_fit_range; <s>(t):no_bootstrap_error"
    assert join_codes([]) == join_messages([]) == ""


def test_problem_columns_name_both_joins_and_read_a_generator_once():
    warn = Problem.of(ProblemCode.SHORT_FIT_RANGE, "fit range short")
    bad = Problem.of(ProblemCode.NO_BOOTSTRAP_ERROR, "no error", source="<s>(t)")
    cols = problem_columns((p for p in (warn, bad)), "m_")
    assert cols == {
        "m_problems": join_messages([warn, bad]),
        "m_problem_codes": join_codes([warn, bad]),
    }
    assert list(cols) == ["m_problems", "m_problem_codes"]  # the order the tables write
    assert problem_columns([]) == {"problems": "", "problem_codes": ""}
