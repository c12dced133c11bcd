"""The sweep file's ``analysis`` section: which avalanches count and what counts as one.

``selection`` and ``window`` choose the avalanches (:mod:`cascadesweep.analysis.selection`);
``min_active`` and ``merge_gap`` define them (:mod:`cascadesweep.analysis.definitions`,
docs/avalanche_definitions.md). The command line's ``--selection``, ``--window``,
``--min-active`` and ``--merge-gap`` override them
(:meth:`cascadesweep.sweep.config.SweepConfig.with_overrides`).
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, StrictInt, field_validator

from cascadesweep.analysis.definitions import AvalancheDefinition
from cascadesweep.choices import Selection

__all__ = ["AnalysisSettings"]


class AnalysisSettings(BaseModel):
    """Which avalanches the analysis (and ``target_avalanches``) counts, and what one is."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    selection: Selection = Field(default=Selection.ALL, description="all, induced, first, response")
    window: StrictInt | Literal["auto"] = Field(
        default="auto", description="frames after a perturbation, or auto (from the data)"
    )
    min_active: StrictInt = Field(
        default=1, ge=1, description="a frame is active when at least this many followers turn"
    )
    merge_gap: StrictInt = Field(
        default=0, ge=0, description="bursts at most this many quiet frames apart: one avalanche"
    )

    @property
    def definition(self) -> AvalancheDefinition:
        """What counts as one avalanche (:mod:`cascadesweep.analysis.definitions`)."""
        return AvalancheDefinition(self.min_active, self.merge_gap)

    @field_validator("window")
    @classmethod
    def _window(cls, value: int | str) -> int | str:
        if isinstance(value, int) and value < 1:
            raise ValueError(f"window must be at least 1 frame (got {value})")
        return value
