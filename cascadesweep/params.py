"""Model parameters: the one definition of every model field and its default.

:class:`SimulationParams` is what a run is: everything that changes its result
is a field, and :meth:`SimulationParams.canonical` is the mapping that the run
key hashes (``cascadesweep.sweep.plan``). The sweep file's ``model`` section
and the ``simulate`` command take their fields and defaults from here. This
module is light (pydantic only): it does not import the kernels.

Threshold rules keep their identity: a threshold given as a factor ``c`` of
``pi eta`` is the rule ``c<c>`` (``c2.5``), an absolute one in radians is
``abs<value>`` (``abs0.35``). The label travels with the avalanches (the
catalogue's ``rule`` coordinate), so no analysis recovers it from a float.
"""

from __future__ import annotations

import math
import warnings
from enum import StrEnum
from typing import Any, NamedTuple

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from cascadesweep.errors import InputError
from cascadesweep.kernels import RESULTS_VERSION

#: Version of the catalogue layout (``cascadesweep.catalogue``), part of every run key.
SCHEMA_VERSION = 2
MAX_PARTICLES = 20_000_000  # ~4 GB of kernel state


class Variant(StrEnum):
    """Model variants (docs/concepts/model.md)."""

    STANDARD = "standard"  # no leader
    FIXED_LEADER = "fixed_leader"  # leader never perturbed
    PERTURBED_LEADER = "perturbed_leader"  # global leader rotated every perturb_every steps
    SHORT_RANGE_LEADER = "short_range_leader"  # perturbed, felt only within R
    SWITCHING_LEADER = "switching_leader"  # role passed to a random particle at each perturbation

    @property
    def has_leader(self) -> bool:
        return self is not Variant.STANDARD

    @property
    def perturbed(self) -> bool:
        """True when the leader is perturbed on a schedule (induced avalanches exist)."""
        return self not in (Variant.STANDARD, Variant.FIXED_LEADER)


class PositionUpdate(StrEnum):
    """Which heading moves a particle (docs/concepts/model.md, step 3).

    ``current``: ``r(t+1) = r(t) + v0 e(t)``, the paper's Eq. 1 (the default:
    every run stored before the option existed is of this model). ``new``:
    ``r(t+1) = r(t) + v0 e(t+1)``, the update of Gregoire and Chate and of the
    published Vicsek codes of one of the paper's authors.
    """

    CURRENT = "current"
    NEW = "new"


class WarmupAuto(BaseModel):
    """A warm-up chosen from the run's own state (``warmup: auto`` in sweep files).

    From step ``SimulationParams.warmup`` on, the run is probed every
    ``block // 10`` steps (neighbours within R per particle, polarization);
    the warm-up ends at the first block boundary where the last ``window``
    block means of both show no drift
    (:func:`cascadesweep.analysis.stationarity.drift`), and at ``cap`` steps at
    the latest. Deterministic: the same parameters always stop at the same step
    (the run's catalogue records it as ``warmup_steps``, with
    ``warmup_reached``: whether the criterion was met before the cap).
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    cap: int = Field(default=200_000, ge=1, le=10**9, description="most warm-up steps")
    block: int = Field(default=5_000, ge=10, le=10**8, description="steps per probe block")
    window: int = Field(default=5, ge=3, le=100, description="blocks the drift test looks at")


class ParameterError(InputError):
    """Invalid simulation parameters; the message names every bad field and value."""


class NoiseFloorWarning(UserWarning):
    """A threshold lies below what the noise alone produces (2 pi eta)."""


def factor_label(c: float) -> str:
    """Label of the relative threshold rule phi_th = c pi eta, e.g. ``c2.5``."""
    return f"c{c:g}"


def absolute_label(value: float) -> str:
    """Label of an absolute threshold rule (radians), e.g. ``abs0.35``."""
    return f"abs{value:g}"


class Rule(NamedTuple):
    """A threshold rule of a run: its label and its value in radians."""

    label: str
    value: float


def format_validation_error(
    exc: ValidationError, prefix: str = "", root: str = "parameters"
) -> list[str]:
    """One line per problem of a pydantic error: ``field.path: message (got value)``.

    Parameters
    ----------
    exc
        The validation error.
    prefix
        Prepended to every field path (``"grid."`` for a nested section).
    root
        The name of a problem of the whole object (no field path).
    """
    lines = []
    for err in exc.errors():
        loc = ".".join(str(p) for p in err["loc"])
        loc = f"{prefix}{loc}" if loc else (prefix.rstrip(".") or root)
        msg = "unknown key" if err["type"] == "extra_forbidden" else err["msg"]
        got = ""
        if "input" in err and not isinstance(err["input"], dict | list):
            got = f" (got {err['input']!r})"
        lines.append(f"{loc}: {msg}{got}")
    return lines


class SimulationParams(BaseModel):
    """Parameters of one simulation run.

    Thresholds are given absolutely (``thresholds``, radians) and/or relative to
    the noise (``threshold_factors`` c, giving phi_th = c pi eta); the run
    records avalanches for every rule, ordered by value (:attr:`rules`). Two
    rules with the same value are refused.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    L: int = Field(ge=2, le=4096, description="box side (integer, >= 2R)")
    eta: float = Field(ge=0.0, le=1.0, description="noise amplitude in [0, 1]")
    rho: float = Field(default=1.0, gt=0.0, le=64.0, description="density N / L^2")
    R: float = Field(default=1.0, gt=0.0, description="interaction radius")
    v0: float = Field(default=0.03, gt=0.0, description="speed")
    variant: Variant = Field(default=Variant.PERTURBED_LEADER, description="model variant")
    position_update: PositionUpdate = Field(
        default=PositionUpdate.CURRENT,
        description="heading that moves a particle: current (e(t), Eq. 1) or new (e(t+1))",
    )
    leader_weight: float = Field(default=1.0, gt=0.0, description="leader counted w times")
    perturb_every: int = Field(default=250, ge=1, description="steps between perturbations")
    perturb_amplitude: float | None = Field(
        default=None,
        ge=0.0,
        le=math.pi,
        description="fixed |Delta| (random sign); None = Delta ~ U[-pi, pi]",
    )
    steps: int = Field(default=100_000, ge=1, le=10**12, description="recorded steps")
    warmup: int = Field(default=5_000, ge=0, le=10**12, description="steps before recording")
    warmup_auto: WarmupAuto | None = Field(
        default=None, description="choose the warm-up from the run's stationarity (min: warmup)"
    )
    thresholds: tuple[float, ...] = Field(default=(), description="absolute thresholds (rad)")
    threshold_factors: tuple[float, ...] = Field(
        default=(2.5,), description="c in phi_th = c pi eta"
    )
    seed: int = Field(default=0, ge=0, lt=2**63, description="random seed")
    sample_every: int = Field(default=100, ge=1, description="polarization sampling period")
    trace_frames: int = Field(default=1_000, ge=0, description="frames kept in the trace")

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
        auto = self.warmup_auto
        if auto is not None:
            every = self.perturb_every
            if self.variant.perturbed and (auto.block % every or auto.cap % every):
                problems.append(
                    f"warmup_auto: block={auto.block} and cap={auto.cap} must be multiples of "
                    f"perturb_every={every} (the perturbations keep their schedule)"
                )
            if auto.cap < self.warmup + auto.window * auto.block:
                problems.append(
                    f"warmup_auto: cap={auto.cap} is below warmup + window * block = "
                    f"{self.warmup + auto.window * auto.block}: the drift test could never run"
                )
        if not self.thresholds and not self.threshold_factors:
            problems.append("thresholds: give at least one threshold or threshold factor")
        labels = self._rule_list()
        by_value: dict[float, list[str]] = {}
        for rule in labels:
            by_value.setdefault(rule.value, []).append(rule.label)
        for value, names in by_value.items():
            if len(names) > 1:
                problems.append(
                    f"thresholds: rules {', '.join(sorted(names))} give the same threshold "
                    f"{value:.6g} rad at eta={self.eta}"
                )
        if self.n_particles < 2:
            problems.append(f"rho*L^2={self.rho * self.L**2:g} gives fewer than 2 particles")
        if self.n_particles > MAX_PARTICLES:
            problems.append(
                f"rho*L^2={self.rho * self.L**2:g} particles is more than {MAX_PARTICLES:,} "
                f"(L={self.L}, rho={self.rho}): too large for one run's memory"
            )
        if problems:
            raise ValueError("; ".join(problems))
        return self

    def _rule_list(self) -> list[Rule]:
        rules = {factor_label(c): c * math.pi * self.eta for c in self.threshold_factors}
        rules.update({absolute_label(a): float(a) for a in self.thresholds})
        return [Rule(label, value) for label, value in rules.items()]

    @property
    def rules(self) -> tuple[Rule, ...]:
        """The run's threshold rules (label, radians), ascending by value."""
        return tuple(sorted(self._rule_list(), key=lambda r: (r.value, r.label)))

    @property
    def rule_labels(self) -> tuple[str, ...]:
        """Labels of :attr:`rules`, in the same order."""
        return tuple(r.label for r in self.rules)

    @property
    def threshold_values(self) -> tuple[float, ...]:
        """Values of :attr:`rules` in radians, ascending."""
        return tuple(r.value for r in self.rules)

    @property
    def n_particles(self) -> int:
        """N = round(rho L^2)."""
        return round(self.rho * self.L * self.L)

    @property
    def has_leader(self) -> bool:
        return self.variant.has_leader

    def canonical(self) -> dict[str, Any]:
        """Canonical mapping of everything that changes the result (for run keys).

        The parameters (``position_update`` only when not the default
        ``current``, ``warmup_auto`` only when set), the catalogue's schema
        version and the kernels' results version
        (:data:`cascadesweep.kernels.RESULTS_VERSION`).
        """
        data = self.model_dump(mode="json")
        # defaults added after runs were stored are left out, so those runs keep their keys
        if self.position_update is PositionUpdate.CURRENT:
            del data["position_update"]
        if self.warmup_auto is None:
            del data["warmup_auto"]
        data["schema_version"] = SCHEMA_VERSION
        data["results_version"] = RESULTS_VERSION
        return data

    def noise_floor_warnings(self) -> list[str]:
        """Thresholds below 2 pi eta, which the noise alone can exceed."""
        floor = 2 * math.pi * self.eta
        return [
            f"threshold {rule.label} = {rule.value:.4g} rad is below the noise floor "
            f"2*pi*eta={floor:.4g}: noise alone produces turns this large, avalanches will "
            "not be leader-driven"
            for rule in self.rules
            if rule.value < floor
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
        raise ParameterError(
            "invalid parameters:\n  " + "\n  ".join(format_validation_error(exc))
        ) from None
    for msg in params.noise_floor_warnings():
        warnings.warn(msg, NoiseFloorWarning, stacklevel=2)
    return params


def model_defaults() -> dict[str, Any]:
    """Every model field with a default, as ``{name: default}`` (CLI and sweep files)."""
    return {
        name: field.default
        for name, field in SimulationParams.model_fields.items()
        if not field.is_required()
    }
