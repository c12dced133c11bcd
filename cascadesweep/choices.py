"""Named choices of the analysis and the tracked-data commands, importable without numpy.

Each option set is a :class:`~enum.StrEnum`; a string from a user becomes one
at the boundary (config, CLI, public function: :func:`parse_choice`) and
travels further as the enum. The model's choices
(:class:`cascadesweep.params.Variant`, :class:`cascadesweep.params.PositionUpdate`)
live beside the model's parameters; every analysis option lives here.
"""

from __future__ import annotations

from enum import StrEnum
from typing import TypeVar

from cascadesweep.errors import InputError

__all__ = ["Convention", "NullForm", "Quantity", "Selection", "TrackFormat", "parse_choice"]


E = TypeVar("E", bound=StrEnum)


def parse_choice(kind: type[E], value: object, name: str) -> E:
    """``value`` as a member of ``kind``; an :class:`~cascadesweep.errors.InputError` naming
    the field, the value and the choices for anything else."""
    if isinstance(value, kind):
        return value
    try:
        return kind(str(value))
    except ValueError:
        choices = ", ".join(repr(m.value) for m in kind)
        raise InputError(f"{name} must be one of {choices}, got {value!r}") from None


class Quantity(StrEnum):
    """What an analysis measures: sizes (``D``, ``tau_s``) or durations (``z``, ``tau_t``)."""

    SIZE = "size"
    DURATION = "duration"


class Convention(StrEnum):
    """The sign convention of a collapse's cutoff (:mod:`cascadesweep.analysis.collapse`)."""

    SIZE = "size"  # s_c = L**D (Eq. 6)
    THRESHOLD = "threshold"  # s_c = phi**-sigma (Eq. 4)
    GENERIC = "generic"  # s_c = lambda**c


class TrackFormat(StrEnum):
    """Tracker outputs :func:`cascadesweep.io.load_trajectories` reads."""

    TREX = "trex"
    IDTRACKERAI = "idtrackerai"
    ARRAY = "array"
    CSV = "csv"
    MOVEMENT = "movement"


class NullForm(StrEnum):
    """The leadership null model (:mod:`cascadesweep.analysis.leadership`)."""

    EXACT = "exact"  # the exact Poisson-binomial null of each avalanche
    PAPER = "paper"  # the paper's approximation, exact as Q -> 1


class Selection(StrEnum):
    """Which avalanches an analysis counts (:mod:`cascadesweep.analysis.selection`).

    Importable without the analysis (numpy-free), so that sweep files and the
    command line can name it.
    """

    ALL = "all"
    INDUCED = "induced"
    FIRST = "first"
    RESPONSE = "response"  # the whole response to one perturbation (inside its window) as one event
