"""Typed, validated model parameters and :func:`simulate`, the one door to the kernels.

Everything that changes a run's result is a field of :class:`SimulationParams`;
:meth:`SimulationParams.canonical` gives the canonical mapping that the run key
hashes (``cascadesweep.sweep.plan``).
"""

from __future__ import annotations

import math
import warnings
from enum import StrEnum
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from cascadesweep.catalogue import SCHEMA_VERSION
from cascadesweep.errors import InputError


class Variant(StrEnum):
    """Model variants (DESIGN.md, "The model")."""

    STANDARD = "standard"  # no leader
    FIXED_LEADER = "fixed_leader"  # leader never perturbed
    PERTURBED_LEADER = "perturbed_leader"  # global leader rotated every perturb_every steps
    SHORT_RANGE_LEADER = "short_range_leader"  # perturbed, felt only within R
    SWITCHING_LEADER = "switching_leader"  # role passed to a random particle at each perturbation


class ParameterError(InputError):
    """Invalid simulation parameters; the message names every bad field and value."""


class NoiseFloorWarning(UserWarning):
    """A threshold lies below what the noise alone produces (2 pi eta)."""


class SimulationParams(BaseModel):
    """Parameters of one simulation run.

    Thresholds are given absolutely (``thresholds``, radians) and/or relative to
    the noise (``threshold_factors`` c, giving phi_th = c pi eta); the run
    records avalanches for the union, sorted ascending (:attr:`threshold_values`).
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    L: int = Field(ge=2, le=4096, description="box side (integer, >= 2R)")
    eta: float = Field(ge=0.0, le=1.0, description="noise amplitude in [0, 1]")
    rho: float = Field(default=1.0, gt=0.0, le=64.0)
    R: float = Field(default=1.0, gt=0.0)
    v0: float = Field(default=0.03, gt=0.0)
    variant: Variant = Variant.PERTURBED_LEADER
    leader_weight: float = Field(default=1.0, gt=0.0, description="leader counted w times")
    perturb_every: int = Field(default=250, ge=1)
    perturb_amplitude: float | None = Field(
        default=None,
        ge=0.0,
        le=math.pi,
        description="fixed |Delta| (random sign); None = Delta ~ U[-pi, pi]",
    )
    steps: int = Field(default=100_000, ge=1, le=10**12, description="recorded steps")
    warmup: int = Field(default=10_000, ge=0, le=10**12, description="steps before recording")
    thresholds: tuple[float, ...] = Field(default=(), description="absolute thresholds (rad)")
    threshold_factors: tuple[float, ...] = Field(
        default=(2.5,), description="c in phi_th = c pi eta"
    )
    seed: int = Field(default=0, ge=0, lt=2**63)
    sample_every: int = Field(default=100, ge=1, description="polarization sampling period")
    trace_frames: int = Field(default=10_000, ge=0, description="frames kept in the trace")

    @model_validator(mode="after")
    def _check_consistency(self) -> SimulationParams:
        problems = []
        if self.L < 2 * self.R:
            problems.append(f"L={self.L} must be at least 2R={2 * self.R}")
        if self.R > self.L / 3:
            problems.append(f"R={self.R} must be at most L/3={self.L / 3:.3g} for cell lists")
        if self.v0 >= self.R:
            problems.append(f"v0={self.v0} must be smaller than R={self.R}")
        for th in self.thresholds:
            if not 0.0 <= th < math.pi:
                problems.append(f"thresholds: {th} must lie in [0, pi)")
        for c in self.threshold_factors:
            if c <= 0:
                problems.append(f"threshold_factors: {c} must be positive")
            elif c * math.pi * self.eta >= math.pi:
                problems.append(
                    f"threshold_factors: c={c} gives c*pi*eta={c * math.pi * self.eta:.4g} "
                    f">= pi at eta={self.eta}"
                )
        if not self.thresholds and not self.threshold_factors:
            problems.append("thresholds: give at least one threshold or threshold factor")
        if self.n_particles < 2:
            problems.append(f"rho*L^2={self.rho * self.L**2:g} gives fewer than 2 particles")
        if problems:
            raise ValueError("; ".join(problems))
        return self

    @property
    def n_particles(self) -> int:
        """N = round(rho L^2)."""
        return round(self.rho * self.L * self.L)

    @property
    def has_leader(self) -> bool:
        return self.variant is not Variant.STANDARD

    @property
    def threshold_values(self) -> tuple[float, ...]:
        """All thresholds in radians, ascending, duplicates removed."""
        vals = set(self.thresholds)
        vals.update(c * math.pi * self.eta for c in self.threshold_factors)
        return tuple(sorted(vals))

    def canonical(self) -> dict[str, Any]:
        """Canonical mapping of everything that changes the result (for run keys)."""
        data = self.model_dump(mode="json")
        data["schema_version"] = SCHEMA_VERSION
        return data

    def noise_floor_warnings(self) -> list[str]:
        """Thresholds below 2 pi eta, which the noise alone can exceed."""
        floor = 2 * math.pi * self.eta
        return [
            f"threshold {th:.4g} rad is below the noise floor 2*pi*eta={floor:.4g}: "
            "noise alone produces turns this large, avalanches will not be leader-driven"
            for th in self.threshold_values
            if th < floor
        ]


def make_params(**kwargs: Any) -> SimulationParams:
    """Build :class:`SimulationParams`, turning validation errors into one clear message.

    Raises
    ------
    ParameterError
        Listing every bad field with its value. Emits :class:`NoiseFloorWarning`
        for thresholds below 2 pi eta.
    """
    try:
        params = SimulationParams(**kwargs)
    except ValidationError as exc:
        raise ParameterError(format_validation_error(exc)) from None
    for msg in params.noise_floor_warnings():
        warnings.warn(msg, NoiseFloorWarning, stacklevel=2)
    return params


def format_validation_error(exc: ValidationError) -> str:
    """One line per problem: ``field.path: message (got value)``."""
    lines = []
    for err in exc.errors():
        loc = ".".join(str(p) for p in err["loc"]) or "parameters"
        got = (
            f" (got {err['input']!r})"
            if "input" in err and not isinstance(err["input"], dict)
            else ""
        )
        lines.append(f"{loc}: {err['msg']}{got}")
    return "invalid parameters:\n  " + "\n  ".join(lines)
