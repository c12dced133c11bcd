"""One verdict per fit, one rule for a cell: ``ok``, ``poor``, ``unreliable``, ``failed``.

A sweep cell (one eta and threshold rule across L) has four fits: the
**moments** (D, tau_s from sizes; z, tau_t from durations), **<s>(t)** (m at the
largest L), the **size collapse** and the **duration collapse**. Each fit gets a
status from the codes of its problems (never from their messages):

``ok``
    The fit was made and has no problem of severity ``unreliable``
    (warnings, such as a short fit range, may be listed beside it).
``poor``
    The fit was made from enough data, but the scaling form describes them
    badly: every ``unreliable`` problem it has is one of the goodness-of-fit
    codes :data:`QUALITY_CODES` (curves that do not collapse, a curved or flat
    sigma(q)). The number exists; read it as an effective exponent.
``unreliable``
    The fit was made, but the data are too few to trust the number or its
    error: any other ``unreliable`` problem (too few avalanches or runs, no
    bootstrap error, a sparse top moment, a narrow q range, non-finite values).
``failed``
    The fit could not be made (code ``fit_failed``): no number.
``-``
    Not attempted (a collapse needs at least two sizes).

A cell's verdict is the worst status of its four fits, in the order
``ok < poor < unreliable < failed``: a cell is ``ok`` only when every fit is.
The console line, the exponents table (columns ``status_moments``,
``status_s_of_t``, ``status_collapse_size``, ``status_collapse_duration``),
the MLflow tags and the report's summary all show the four statuses and the
cell's verdict, and :data:`RULE_TEXT` says this rule in one paragraph.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from enum import StrEnum

from cascadesweep.analysis.problems import Problem, ProblemCode

__all__ = [
    "COLUMNS",
    "FITS",
    "QUALITY_CODES",
    "RULE_TEXT",
    "FitStatus",
    "cell_verdict",
    "fit_status",
    "fit_statuses",
    "scope_note",
    "statuses_text",
]


class FitStatus(StrEnum):
    """The status of one fit (see the module docstring)."""

    OK = "ok"
    POOR = "poor"
    UNRELIABLE = "unreliable"
    FAILED = "failed"
    NOT_RUN = "-"


_ORDER = [FitStatus.NOT_RUN, FitStatus.OK, FitStatus.POOR, FitStatus.UNRELIABLE, FitStatus.FAILED]

#: Each fit of a cell -> the problem sources that belong to it.
FITS: dict[str, tuple[str, ...]] = {
    "moments": ("size", "duration", "sizes", "durations"),
    "<s>(t)": ("<s>(t)",),
    "collapse_size": ("collapse_size",),
    "collapse_duration": ("collapse_duration",),
}

#: Table columns of the fits' statuses.
COLUMNS: dict[str, str] = {
    "moments": "status_moments",
    "<s>(t)": "status_s_of_t",
    "collapse_size": "status_collapse_size",
    "collapse_duration": "status_collapse_duration",
}

#: Unreliable problems that say "the form fits the data badly", not "too little data".
QUALITY_CODES = frozenset(
    {
        ProblemCode.POOR_COLLAPSE,
        ProblemCode.SMALL_OVERLAP,
        ProblemCode.NO_OVERLAP,
        ProblemCode.SIGMA_CURVED,
        ProblemCode.NO_SIZE_DEPENDENCE,
    }
)

RULE_TEXT = (
    "Each cell has four fits (moments: D, τ_s, z, τ_t; `<s>(t)`: m; the size and the duration "
    "collapse), each with one status: `ok` (made, no problem worse than a warning), `poor` "
    "(made from enough data, but the scaling form fits them badly: only goodness-of-fit "
    "problems such as `poor_collapse`, `sigma_curved`; read the number as an effective "
    "exponent), `unreliable` (made, but too few avalanches or runs to trust the number or "
    "its error), `failed` (no number), `-` (not attempted: a collapse needs two sizes). "
    "A cell's verdict is the worst of its four: `ok` only when every fit is."
)


def fit_status(problems: Iterable[Problem], made: bool) -> FitStatus:
    """The status of one fit from its own problems and whether a result exists."""
    problems = list(problems)
    if any(p.code == ProblemCode.FIT_FAILED for p in problems) or not made:
        return FitStatus.FAILED
    bad = [p for p in problems if p.unreliable]
    if not bad:
        return FitStatus.OK
    if all(p.code in QUALITY_CODES for p in bad):
        return FitStatus.POOR
    return FitStatus.UNRELIABLE


def fit_statuses(
    problems: Sequence[Problem], made: Mapping[str, bool | None]
) -> dict[str, FitStatus]:
    """The status of each fit of :data:`FITS`.

    ``made[fit]`` is True when the fit returned a result, False when it was
    tried and gave none, None when it was not attempted (``-``).
    """
    out = {}
    for fit, sources in FITS.items():
        mine = [p for p in problems if p.source in sources]
        if made.get(fit) is None and not mine:
            out[fit] = FitStatus.NOT_RUN
        else:
            out[fit] = fit_status(mine, bool(made.get(fit)))
    return out


def cell_verdict(statuses: Mapping[str, FitStatus]) -> str:
    """The worst of the fits' statuses (``ok`` when every fit is ``ok`` or not attempted)."""
    worst = max(statuses.values(), key=_ORDER.index, default=FitStatus.OK)
    return FitStatus.OK.value if worst is FitStatus.NOT_RUN else worst.value


def statuses_text(statuses: Mapping[str, FitStatus | str]) -> str:
    """``moments ok, <s>(t) failed, collapse_size poor, collapse_duration unreliable``."""
    return ", ".join(f"{fit} {FitStatus(status).value}" for fit, status in statuses.items())


#: Sizes below which a sweep is a demonstration, not a measurement of the exponents.
PAPER_SIZES = 64


def scope_note(L_values: Iterable[float]) -> str | None:
    """What a sweep of small sizes can and cannot show (None at the paper's sizes)."""
    Ls = sorted({int(x) for x in L_values})
    if not Ls or Ls[-1] >= PAPER_SIZES:
        return None
    return (
        f"**What these sizes can show.** This sweep's boxes are L = {Ls[0]}-{Ls[-1]}; the "
        f"paper's go to L = 220. At these sizes the pipeline, the avalanche statistics and "
        "their trends with η and the threshold rule are real, but the exponents are effective "
        "ones, still drifting with L: they are not expected to match the paper's Table I, and "
        "a |Δ|/σ below 2 here is not a reproduction. The fits' statuses say which numbers "
        "rest on too little data. The results at the paper's sizes (L = 16 to 220, every cell "
        "at its avalanche target) are in docs/results.md, from configs/paper/"
        "fss_size_range.yaml and its committed export results/fss_size_range.zip."
    )
