"""Diagnostics of fits as data: a :class:`Problem` is a code, a message and a severity.

Every fit (moment analysis, collapse, ``<s>(t)``) returns the problems it
found as :class:`Problem` objects; whether a result is *reliable*, the status
of a sweep cell and the verdicts of reports are computed from their codes and
severities (:func:`is_reliable`), never by reading the messages. The message
is for people: it names the numbers behind the problem. Tables and JSON
files write both (:func:`join_messages`, :func:`join_codes`; :func:`problem_columns`
names the pair).

Severity
--------
``"warning"``
    The number stands, but look at it (a short fit range, a start close to
    ``tau - 1``, systematic errors larger than statistical ones...).
``"unreliable"``
    The number should not be trusted (too few avalanches or runs, no error
    bar, non-linear ``sigma(q)``, curves that do not collapse...).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, replace
from enum import StrEnum

__all__ = [
    "Problem",
    "ProblemCode",
    "Severity",
    "is_reliable",
    "join_codes",
    "join_messages",
    "problem_columns",
    "unreliable_reasons",
]


class Severity(StrEnum):
    """How much a problem weighs (see the module docstring)."""

    WARNING = "warning"
    UNRELIABLE = "unreliable"


class ProblemCode(StrEnum):
    """What went wrong, one code per kind of problem (values are stable identifiers)."""

    # inputs of a fit
    DRIFTING_STATE = "drifting_state"  # the recording drifts (analysis.stationarity)
    FEW_AVALANCHES = "few_avalanches"  # fewer avalanches per size than asked
    SINGLE_RUN = "single_run"  # a size with one run: no bootstrap error
    FEW_RUNS_PER_CURVE = "few_runs_per_curve"  # collapse curves with < 2 runs
    # moment analysis
    SPARSE_TOP_MOMENT = "sparse_top_moment"  # <s^q> rests on few effective avalanches
    NO_SIZE_DEPENDENCE = "no_size_dependence"  # sigma(q) does not grow with q
    FIT_NEAR_TAU = "fit_near_tau"  # q range starts close to tau - 1
    NARROW_Q_RANGE = "narrow_q_range"
    SIGMA_CURVED = "sigma_curved"  # sigma(q) not linear: corrections to scaling, or multiscaling
    SYSTEMATIC_EXCEEDS_STATISTICAL = "systematic_exceeds_statistical"
    NON_FINITE = "non_finite"  # a non-finite exponent or error
    # collapse
    NO_OVERLAP = "no_overlap"  # no exponents give overlapping curves
    SMALL_OVERLAP = "small_overlap"  # common range narrower than asked
    AMBIGUOUS_OPTIMUM = "ambiguous_optimum"  # other starts collapse equally well
    POOR_COLLAPSE = "poor_collapse"  # normalised quality above the bound
    FEW_BOOTSTRAP_FITS = "few_bootstrap_fits"
    # errors
    NO_BOOTSTRAP_ERROR = "no_bootstrap_error"
    # <s>(t)
    SHORT_FIT_RANGE = "short_fit_range"  # less than a decade of durations
    # selection
    NO_INDUCED_RESPONSE = "no_induced_response"  # a size without a peak after perturbations
    # a fit that could not be made at all (its error's message is the problem's)
    FIT_FAILED = "fit_failed"


#: The severity of each code.
SEVERITY: dict[ProblemCode, Severity] = {
    # the numbers stand for the recording as it was, a time average over a transient
    ProblemCode.DRIFTING_STATE: Severity.WARNING,
    ProblemCode.FEW_AVALANCHES: Severity.UNRELIABLE,
    ProblemCode.SINGLE_RUN: Severity.UNRELIABLE,
    ProblemCode.FEW_RUNS_PER_CURVE: Severity.UNRELIABLE,
    ProblemCode.SPARSE_TOP_MOMENT: Severity.UNRELIABLE,
    ProblemCode.NO_SIZE_DEPENDENCE: Severity.UNRELIABLE,
    ProblemCode.FIT_NEAR_TAU: Severity.WARNING,
    ProblemCode.NARROW_Q_RANGE: Severity.UNRELIABLE,
    ProblemCode.SIGMA_CURVED: Severity.UNRELIABLE,
    ProblemCode.SYSTEMATIC_EXCEEDS_STATISTICAL: Severity.WARNING,
    ProblemCode.NON_FINITE: Severity.UNRELIABLE,
    ProblemCode.NO_OVERLAP: Severity.UNRELIABLE,
    ProblemCode.SMALL_OVERLAP: Severity.UNRELIABLE,
    ProblemCode.AMBIGUOUS_OPTIMUM: Severity.WARNING,
    ProblemCode.POOR_COLLAPSE: Severity.UNRELIABLE,
    ProblemCode.FEW_BOOTSTRAP_FITS: Severity.UNRELIABLE,
    ProblemCode.NO_BOOTSTRAP_ERROR: Severity.UNRELIABLE,
    ProblemCode.SHORT_FIT_RANGE: Severity.WARNING,
    ProblemCode.FIT_FAILED: Severity.UNRELIABLE,
    ProblemCode.NO_INDUCED_RESPONSE: Severity.WARNING,
}


@dataclass(frozen=True)
class Problem:
    """One diagnostic of a fit.

    Attributes
    ----------
    code
        What went wrong (:class:`ProblemCode`).
    message
        The human-readable explanation, with the numbers behind it.
    severity
        ``"warning"`` or ``"unreliable"`` (:meth:`of` takes the code's,
        :data:`SEVERITY`).
    source
        Which fit it comes from when problems of several fits are pooled
        (``"size"``, ``"collapse_size"``, ...); empty inside a single fit.
    """

    code: ProblemCode
    message: str
    severity: Severity
    source: str = ""

    @classmethod
    def of(cls, code: ProblemCode, message: str, source: str = "") -> Problem:
        """A problem with its code's severity."""
        return cls(code=code, message=message, severity=SEVERITY[code], source=source)

    def within(self, source: str) -> Problem:
        """The same problem, attributed to the fit ``source``."""
        return replace(self, source=source)

    @property
    def unreliable(self) -> bool:
        """True when the problem makes the result untrustworthy."""
        return self.severity == Severity.UNRELIABLE

    def __str__(self) -> str:
        return f"{self.source}: {self.message}" if self.source else self.message


def is_reliable(problems: Iterable[Problem]) -> bool:
    """True when none of ``problems`` is of severity ``"unreliable"``."""
    return not any(p.unreliable for p in problems)


def unreliable_reasons(problems: Iterable[Problem]) -> list[tuple[str, str]]:
    """``(source:code, one-line message)`` of each problem that makes a fit not ``ok``."""
    return [
        (f"{p.source}:{p.code}" if p.source else str(p.code), " ".join(p.message.split())[:200])
        for p in problems
        if p.unreliable
    ]


def join_messages(problems: Iterable[Problem]) -> str:
    """The problems' messages (with their sources), ``"; "``-separated, for tables."""
    return "; ".join(str(p) for p in problems)


def join_codes(problems: Iterable[Problem]) -> str:
    """The problems' codes (``source:code`` when attributed), ``"; "``-separated."""
    return "; ".join(f"{p.source}:{p.code}" if p.source else str(p.code) for p in problems)


def problem_columns(problems: Iterable[Problem], prefix: str = "") -> dict[str, str]:
    """A result's two columns of problems: ``{prefix}problems`` (messages) and
    ``{prefix}problem_codes`` (codes), as in tables, JSON files and MLflow."""
    found = list(problems)
    return {f"{prefix}problems": join_messages(found), f"{prefix}problem_codes": join_codes(found)}
