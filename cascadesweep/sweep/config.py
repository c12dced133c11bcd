"""Sweep files (YAML) -> validated :class:`SweepConfig` objects.

A sweep file names a grid over (L, eta, threshold rule, seed), the model
variant and run length, and where the store, the tracking and the cluster
live. :func:`load_sweep` validates everything before any work and reports
every problem at once, each with the dotted path of its field
(``grid.eta.1: ...``). An example, with every field and its default::

    name: quickstart                 # experiment / store naming, [A-Za-z0-9_.-]
    description: ""
    grid:
      variant: null                  # optional list of model variants (a grid axis);
                                     #   null: the single model.variant
      L: [8, 12]                     # box sides
      eta: [0.1, 0.2]                # noise amplitudes
      thresholds:                    # threshold rules, each one of:
        - factor: 2.5                #   phi_th = c * pi * eta
        - absolute: 0.6              #   phi_th in radians
      seeds: 3                       # a count (0, 1, 2) or an explicit list
      target_avalanches: null        # per cell: add seeds until every rule holds this many
                                     #   *selected* avalanches (analysis.selection); or a
                                     #   mapping per rule label: {c2.5: 10000, c2.8: 5000}
      target_rule: null              # with a number: only this rule (its label, e.g. c2.5)
      max_seeds: 1000                # per (L, eta) when target_avalanches is set
    model:                           # defaults: cascadesweep.params.SimulationParams
      variant: perturbed_leader
      position_update: current      # current: r += v0 e(t) (Eq. 1) | new: r += v0 e(t+1)
      rho: 1.0
      R: 1.0
      v0: 0.03
      leader_weight: 1.0
      perturb_every: 250
      perturb_amplitude: null        # null = Delta ~ U[-pi, pi]
      perturbations: 40              # per run: recorded steps = perturbations * perturb_every
      warmup: 5000                   # steps, or auto: chosen from the run's own stationarity
      warmup_auto: null              #   {cap: 200000, block: 5000, window: 5} (params.WarmupAuto;
                                     #   with a number as warmup, that is the minimum)
      sample_every: 100
      trace_frames: 1000
    analysis:
      selection: all                 # all | induced | first | response (analysis.selection)
      window: auto                   # frames after a perturbation, or auto (from the data)
      min_active: 1                  # active frame: >= this many turn (2+: full trace_frames)
      merge_gap: 0                   # bursts <= this many quiet frames apart: one avalanche
    store: data/quickstart.zarr      # relative to this file, or any fsspec URL
    store_options: {}                # URL stores' fsspec options (endpoint_url, ...; S3 docs)
    tracking:
      uri: null                      # null: sqlite file next to the store (see below); else
                                     #   sqlite:///FILE, file:///DIR, http(s)://HOST:PORT,
                                     #   postgresql://..., databricks, /abs, ./rel or ~/dir
      enabled: true
    cluster:
      kind: local                    # local | address | slurm | pbs
      workers: 2                     # local workers (at most the CPUs, unless --force),
                                     #   or jobqueue jobs
      address: null                  # kind=address: tcp://HOST:PORT or tls://HOST:PORT
      security: null                 # for tls:// only: {tls_ca_file, tls_client_cert,
                                     #   tls_client_key, require_encryption: true}
      jobqueue: {}                   # kind=slurm/pbs: queue, account, cores, memory, ...
    retries: 2                       # re-tries of a failed run task
    chunk_steps: 10000               # simulate() streaming chunk (does not change results)
    max_runs: 100000                 # refuse grids planning more runs (--force skips it)
    scales:                          # optional named overlays, chosen with --scale NAME:
      paper:                         #   mappings merge key by key into the file,
        grid: {L: [64, 128, 220]}    #   anything else replaces (lists included)

Counts and sizes are strict: ``seeds: true`` or ``workers: "4"`` is an error,
not 1 or 4. A key given twice in one mapping is an error (YAML would keep the
last one silently), and so is a file that is not UTF-8 text. The run limit is
checked in O(1) from the grid's list lengths, before anything is expanded.

Scales let one file carry a local and a cluster-sized version of the same sweep
(``cascadesweep submit FILE --scale paper``); without ``--scale`` the file is
used as written and ``scales`` is ignored.

Default tracking: for a local store ``<dir>/<name>.zarr`` the tracking URI is
``sqlite:///<dir>/mlflow.db`` with artifacts in ``<dir>/mlartifacts``; for a
store given as a URL, the same two files sit next to the sweep file.
"""

from __future__ import annotations

import hashlib
import math
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    PrivateAttr,
    StrictFloat,
    StrictInt,
    ValidationError,
    field_validator,
    model_validator,
)

from cascadesweep.analysis.definitions import trace_problem
from cascadesweep.choices import Selection
from cascadesweep.errors import InputError
from cascadesweep.locations import is_url, resolve_location
from cascadesweep.params import (
    PositionUpdate,
    SimulationParams,
    Variant,
    WarmupAuto,
    absolute_label,
    factor_label,
)
from cascadesweep.preflight import check_protocol
from cascadesweep.sweep.analysis_settings import AnalysisSettings
from cascadesweep.sweep.document import (
    SweepConfigError,
    apply_scale,
    format_errors,
    read_sweep_text,
    read_yaml,
)
from cascadesweep.sweep.grid_checks import check_grid_points, check_run_count
from cascadesweep.sweep.overrides import apply_overrides, name_overrides, parse_override
from cascadesweep.sweep.settings import (
    ClusterKind,
    ClusterSettings,
    StoreOptions,
    TrackingSettings,
    credential_warnings,
)

__all__ = [
    "MAX_RUNS",
    "Grid",
    "ModelSettings",
    "SweepConfig",
    "ThresholdRule",
    "load_sweep",
    "parse_sweep",
]

#: Default limit on the runs a sweep file may plan (``max_runs`` raises it, ``--force`` skips it).
MAX_RUNS = 100_000

_NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,99}$")


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class ThresholdRule(_Strict):
    """One threshold rule: ``factor`` c (phi_th = c pi eta) or ``absolute`` (radians)."""

    factor: StrictFloat | None = Field(default=None, gt=0.0, description="c in c*pi*eta")
    absolute: StrictFloat | None = Field(default=None, ge=0.0, lt=math.pi, description="radians")

    @model_validator(mode="after")
    def _exactly_one(self) -> ThresholdRule:
        if (self.factor is None) == (self.absolute is None):
            raise ValueError("give exactly one of 'factor' (c*pi*eta) or 'absolute' (radians)")
        return self

    @property
    def label(self) -> str:
        """Short stable name used in status tables, MLflow tags and metric names."""
        if self.factor is not None:
            return factor_label(self.factor)
        assert self.absolute is not None
        return absolute_label(self.absolute)

    def value(self, eta: float) -> float:
        """The threshold in radians at noise ``eta``."""
        if self.factor is not None:
            return self.factor * math.pi * eta
        assert self.absolute is not None
        return self.absolute


_Count = Annotated[StrictInt, Field(ge=1)]


class Grid(_Strict):
    """The sweep grid; every list must be non-empty and free of duplicates."""

    variant: list[Variant] | None = Field(
        default=None, min_length=1, description="model variants (default: model.variant)"
    )
    L: list[Annotated[StrictInt, Field(ge=2, le=4096)]] = Field(min_length=1)
    eta: list[Annotated[StrictFloat, Field(ge=0.0, le=1.0)]] = Field(min_length=1)
    thresholds: list[ThresholdRule] = Field(min_length=1)
    seeds: StrictInt | list[StrictInt] = Field(default=1, description="a count or an explicit list")
    target_avalanches: _Count | dict[str, _Count] | None = Field(
        default=None,
        description="selected avalanches per cell: one number, or one per rule label",
    )
    target_rule: str | None = Field(
        default=None, description="label of the rule the target counts (default: every rule)"
    )
    max_seeds: StrictInt = Field(default=1000, ge=1)

    @field_validator("L", "eta", "variant")
    @classmethod
    def _unique(cls, values: list[Any] | None) -> list[Any] | None:
        if values is not None and len(set(values)) != len(values):
            raise ValueError(f"duplicate values in {values}")
        return values

    @field_validator("seeds")
    @classmethod
    def _seeds(cls, value: int | list[int]) -> int | list[int]:
        if isinstance(value, int):
            if value < 1:
                raise ValueError(f"a seed count must be at least 1 (got {value})")
            return value
        if not value:
            raise ValueError("the seed list is empty")
        if any(not 0 <= s < 2**63 for s in value):
            raise ValueError(f"seeds must lie in [0, 2**63) (got {value})")
        if len(set(value)) != len(value):
            raise ValueError(f"duplicate seeds in {value}")
        return value

    @model_validator(mode="after")
    def _rules_unique(self) -> Grid:
        labels = [r.label for r in self.thresholds]
        if len(set(labels)) != len(labels):
            raise ValueError(f"thresholds: duplicate rules {labels}")
        if self.target_rule is not None and self.target_rule not in labels:
            raise ValueError(f"target_rule {self.target_rule!r} is not one of the rules {labels}")
        if isinstance(self.target_avalanches, dict):
            unknown = sorted(set(self.target_avalanches) - set(labels))
            if unknown:
                raise ValueError(f"target_avalanches: {unknown} are not rules of the grid {labels}")
            if not self.target_avalanches:
                raise ValueError("target_avalanches: the mapping is empty")
            if self.target_rule is not None:
                raise ValueError("target_rule: give it only with a single target number")
        return self

    def targets(self) -> dict[str, int]:
        """Selected avalanches each rule label must reach per cell (empty: no target)."""
        target = self.target_avalanches
        if target is None:
            return {}
        if isinstance(target, dict):
            return dict(target)
        labels = [r.label for r in self.thresholds]
        chosen = [self.target_rule] if self.target_rule is not None else labels
        return {label: int(target) for label in chosen}

    @property
    def seed_list(self) -> list[int]:
        """The initial seeds of every (L, eta): the list, or range(count)."""
        return list(range(self.seeds)) if isinstance(self.seeds, int) else list(self.seeds)


_SIM = SimulationParams.model_fields


def _like(name: str, **overrides: Any) -> Any:
    """A sweep field with the default, bounds and description of ``SimulationParams.<name>``."""
    info = _SIM[name]
    kwargs: dict[str, Any] = {"default": info.default, "description": info.description}
    for meta in info.metadata:
        for bound in ("ge", "gt", "le", "lt"):
            if getattr(meta, bound, None) is not None:
                kwargs[bound] = getattr(meta, bound)
    kwargs.update(overrides)
    return Field(**kwargs)


class ModelSettings(_Strict):
    """Model variant and run length, shared by every run of the sweep.

    Every field is the :class:`~cascadesweep.params.SimulationParams` field of
    the same name, with its default, except the run length: a sweep gives
    ``perturbations`` per run (recorded steps = ``perturbations *
    perturb_every``) so that every run holds whole perturbation periods.
    """

    variant: Variant = _like("variant")
    position_update: PositionUpdate = _like("position_update")
    rho: StrictFloat = _like("rho")
    R: StrictFloat = _like("R")
    v0: StrictFloat = _like("v0")
    leader_weight: StrictFloat = _like("leader_weight")
    perturb_every: StrictInt = _like("perturb_every")
    perturb_amplitude: StrictFloat | None = _like("perturb_amplitude")
    perturbations: StrictInt = Field(default=40, ge=1, description="leader perturbations per run")
    warmup: StrictInt | Literal["auto"] = Field(
        default=_SIM["warmup"].default,
        description="steps before recording, or auto (chosen from the run's stationarity)",
    )
    warmup_auto: WarmupAuto | None = _like("warmup_auto")
    sample_every: StrictInt = _like("sample_every")
    trace_frames: StrictInt = _like("trace_frames")

    @field_validator("warmup", mode="after")
    @classmethod
    def _warmup(cls, value: int | str) -> int | str:
        if isinstance(value, int) and not 0 <= value <= 10**12:
            raise ValueError(f"warmup must be auto or a step count in [0, 10^12], got {value}")
        return value

    @property
    def steps(self) -> int:
        """Recorded steps per run."""
        return self.perturbations * self.perturb_every


class SweepConfig(_Strict):
    """A validated sweep.

    ``store`` and ``tracking_uri`` are resolved: local paths are absolute, the
    tracking default is filled in. Build with :func:`load_sweep`.
    """

    name: str
    description: str = ""
    grid: Grid
    model: ModelSettings = Field(default_factory=ModelSettings)
    analysis: AnalysisSettings = Field(default_factory=AnalysisSettings)
    store: str
    store_options: StoreOptions = Field(default_factory=dict)
    tracking: TrackingSettings = Field(default_factory=TrackingSettings)
    cluster: ClusterSettings = Field(default_factory=ClusterSettings)
    retries: StrictInt = Field(default=2, ge=0, le=100)
    chunk_steps: StrictInt = Field(default=10_000, ge=1)
    max_runs: StrictInt = Field(
        default=MAX_RUNS, ge=1, description="refuse grids planning more runs (see --force)"
    )

    _source_path: Path | None = PrivateAttr(default=None)
    _source_text: str = PrivateAttr(default="")
    _scale: str | None = PrivateAttr(default=None)
    _sets: tuple[str, ...] = PrivateAttr(default=())
    _force: bool = PrivateAttr(default=False)

    @field_validator("store")
    @classmethod
    def _store(cls, value: str) -> str:
        if not value.strip():
            raise ValueError(f"empty store path (got {value!r})")
        if is_url(value):
            try:
                check_protocol(value, "store", importable=False)  # the machine: pre-flight
            except InputError as exc:
                raise ValueError(str(exc).removeprefix("store: ")) from None
        return value

    @model_validator(mode="after")
    def _selection_fits(self) -> SweepConfig:
        sel, window = self.analysis.selection, self.analysis.window
        if sel is not Selection.ALL:
            unperturbed = [v.value for v in self.variants if not v.perturbed]
            if unperturbed:
                raise ValueError(
                    f"analysis.selection: {sel.value!r} needs leader perturbations; variant "
                    f"{', '.join(unperturbed)} has none (use 'all')"
                )
        if self.store.startswith("memory://"):
            raise ValueError(
                f"store: {self.store!r} lives in the memory of one process, and the sweep's "
                "workers are other processes: their runs would be lost; use a directory or an "
                "object store"
            )
        if self.store_options and not is_url(self.store):
            raise ValueError(
                "store_options: only URL stores (s3://..., gs://...) take fsspec options; "
                f"the store {self.store!r} is a local path"
            )
        if trace := trace_problem(
            self.analysis.min_active, self.model.trace_frames, self.model.steps
        ):
            raise ValueError(trace)
        if isinstance(window, int) and window > self.model.perturb_every:
            raise ValueError(
                f"analysis.window: {window} frames is longer than the perturbation period "
                f"model.perturb_every={self.model.perturb_every}"
            )
        return self

    @field_validator("name")
    @classmethod
    def _name(cls, value: str) -> str:
        if not _NAME_RE.match(value):
            raise ValueError(
                f"name must be 1-100 characters of letters, digits, '_', '.', '-' (got {value!r})"
            )
        return value

    @property
    def tracking_uri(self) -> str:
        """The MLflow tracking URI (explicit, or the SQLite default next to the store)."""
        if self.tracking.uri is not None:
            return self.tracking.uri
        return f"sqlite:///{self.tracking_dir / 'mlflow.db'}"

    @property
    def tracking_dir(self) -> Path:
        """Directory of the default SQLite tracking file and its artifacts."""
        if not is_url(self.store):
            return Path(self.store).parent
        if self._source_path is not None:
            return self._source_path.parent
        return Path.cwd()

    @property
    def forced(self) -> bool:
        """True when loaded with ``force`` (limits on runs and local workers lifted)."""
        return self._force

    @property
    def source_path(self) -> Path | None:
        """The sweep file this config came from (``None`` when built in memory)."""
        return self._source_path

    @property
    def scale(self) -> str | None:
        """The scale merged in from the file's ``scales`` section, if any."""
        return self._scale

    @property
    def sets(self) -> tuple[str, ...]:
        """The ``--set KEY=VALUE`` overrides merged into the file, in order."""
        return self._sets

    @property
    def source_text(self) -> str:
        """The sweep file's text, as logged to MLflow."""
        return self._source_text

    @property
    def digest(self) -> str:
        """SHA-256 of the resolved config (changes whenever the sweep's meaning does)."""
        return hashlib.sha256(self.model_dump_json().encode()).hexdigest()

    def with_overrides(
        self,
        *,
        scheduler: str | None = None,
        workers: int | None = None,
        tracking_uri: str | None = None,
        track: bool | None = None,
        selection: str | None = None,
        window: int | str | None = None,
        min_active: int | None = None,
        merge_gap: int | None = None,
    ) -> SweepConfig:
        """A copy with command-line overrides applied (validated like the file)."""
        data = self.model_dump(mode="json")
        for name, value in (("min_active", min_active), ("merge_gap", merge_gap)):
            data["analysis"][name] = data["analysis"][name] if value is None else value
        if selection is not None:
            data["analysis"]["selection"] = str(selection)
        if window is not None:
            data["analysis"]["window"] = window
        if scheduler is not None:
            data["cluster"]["kind"] = ClusterKind.ADDRESS.value
            data["cluster"]["address"] = scheduler
        if workers is not None:
            data["cluster"]["workers"] = workers
        if tracking_uri is not None:
            data["tracking"]["uri"] = tracking_uri
        if track is not None:
            data["tracking"]["enabled"] = track
        options = {
            "cluster.address": "--scheduler" if scheduler is not None else None,
            "cluster.workers": "--workers" if workers is not None else None,
            "tracking.uri": "--tracking-uri" if tracking_uri is not None else None,
            "analysis.min_active": "--min-active" if min_active is not None else None,
            "analysis.merge_gap": "--merge-gap" if merge_gap is not None else None,
        }
        data["store_options"] = dict(self.store_options)  # excluded from dumps
        try:
            new = _validate(data, self._source_path, force=self._force)
        except SweepConfigError as exc:
            text = str(exc)
            for field, option in options.items():
                if option is not None:
                    text = text.replace(f"  {field}: ", f"  {field} ({option}): ")
            raise SweepConfigError(text) from None
        new._source_text, new._scale, new._sets = self._source_text, self._scale, self._sets
        return new

    @property
    def planned_runs_bound(self) -> int:
        """Runs the grid plans before any ``target_avalanches`` top-up, in O(1).

        The product of the grid's list lengths (variants, L, eta) times the
        seeds; thresholds do not multiply runs (one run records every rule).
        """
        g = self.grid
        seeds = g.seeds if isinstance(g.seeds, int) else len(g.seeds)
        return len(self.variants) * len(g.L) * len(g.eta) * seeds

    @property
    def variants(self) -> list[Variant]:
        """The model variants of the sweep: ``grid.variant``, or ``[model.variant]``."""
        return list(self.grid.variant) if self.grid.variant else [self.model.variant]

    @property
    def multi_variant(self) -> bool:
        """True when the variant is a grid axis with more than one value."""
        return len(self.variants) > 1

    def simulation_params(
        self, L: int, eta: float, seed: int, variant: Variant | str | None = None
    ) -> SimulationParams:
        """The :class:`SimulationParams` of one run of this sweep (default: first variant)."""
        m = self.model
        factors = sorted({r.factor for r in self.grid.thresholds if r.factor is not None})
        absolute = sorted({r.absolute for r in self.grid.thresholds if r.absolute is not None})
        return SimulationParams(
            L=L,
            eta=eta,
            rho=m.rho,
            R=m.R,
            v0=m.v0,
            variant=Variant(variant) if variant is not None else self.variants[0],
            position_update=m.position_update,
            leader_weight=m.leader_weight,
            perturb_every=m.perturb_every,
            perturb_amplitude=m.perturb_amplitude,
            steps=m.steps,
            warmup=0 if m.warmup == "auto" else m.warmup,
            warmup_auto=m.warmup_auto or WarmupAuto() if m.warmup == "auto" else m.warmup_auto,
            thresholds=tuple(absolute),
            threshold_factors=tuple(factors),
            seed=seed,
            sample_every=m.sample_every,
            trace_frames=m.trace_frames,
        )

    def warnings(self) -> list[str]:
        """Non-fatal remarks (thresholds under the noise floor), one per (L, eta, threshold)."""
        out: list[str] = []
        for L in self.grid.L:
            for eta in self.grid.eta:
                params = self.simulation_params(L, eta, 0)
                out.extend(f"grid L={L} eta={eta}: {w}" for w in params.noise_floor_warnings())
        out.extend(credential_warnings(self.store_options))
        return out


def _resolve_location(value: Any, base: Path | None, field: str, problems: list[str]) -> Any:
    if not isinstance(value, str):
        return value
    try:
        return resolve_location(value, base)
    except InputError as exc:
        problems.append(f"{field}: {exc} (got {value[:200]!r})")
        return value


def _validate(data: Any, source: Path | None, force: bool = False) -> SweepConfig:
    where = f" {source}" if source is not None else ""
    if data is None:
        raise SweepConfigError(f"sweep file{where} is empty: expected a YAML mapping")
    if not isinstance(data, dict):
        raise SweepConfigError(
            f"invalid sweep file{where}: expected a mapping at the top level, "
            f"got {type(data).__name__}"
        )
    data = dict(data)
    base = source.parent if source is not None else None
    problems: list[str] = []
    if "store" in data:
        data["store"] = _resolve_location(data["store"], base, "store", problems)
    cluster = data.get("cluster")
    if isinstance(cluster, dict) and isinstance(cluster.get("security"), dict):
        security = dict(cluster["security"])
        for k in [k for k in security if k.startswith("tls_")]:
            security[k] = _resolve_location(security[k], base, f"cluster.security.{k}", problems)
        data["cluster"] = {**cluster, "security": security}
    tracking = data.get("tracking")
    if isinstance(tracking, dict) and isinstance(tracking.get("uri"), str):
        uri = tracking["uri"]
        if uri.startswith("sqlite:///") and not uri.startswith("sqlite:////"):
            # sqlite:///relative.db is relative to the sweep file, like the store
            rel = _resolve_location(uri[len("sqlite:///") :], base, "tracking.uri", problems)
            data["tracking"] = {**tracking, "uri": f"sqlite:///{rel}"}
        elif uri.startswith(("./", "../", "~")):
            uri = _resolve_location(uri, base, "tracking.uri", problems)
            data["tracking"] = {**tracking, "uri": uri}
    cfg: SweepConfig | None = None
    try:
        cfg = SweepConfig.model_validate(data)
    except ValidationError as exc:
        problems.extend(format_errors(exc, model=SweepConfig))
    if cfg is not None:
        too_many = None if force else check_run_count(cfg)
        if too_many:
            problems.append(too_many)
        else:
            problems.extend(check_grid_points(cfg))
    if problems:
        raise SweepConfigError(
            f"invalid sweep file{where} ({len(problems)} problem{'s' * (len(problems) > 1)}):\n  "
            + "\n  ".join(problems)
        )
    assert cfg is not None
    cfg._source_path = source
    cfg._force = force
    return cfg


def parse_sweep(
    text: str,
    source: Path | None = None,
    scale: str | None = None,
    *,
    force: bool = False,
    sets: Sequence[str] = (),
) -> SweepConfig:
    """Validate a sweep from YAML text (paths relative to ``source``'s directory).

    ``scale`` names an entry of the file's ``scales`` section to merge in
    first, then each ``KEY=VALUE`` of ``sets`` (:mod:`cascadesweep.sweep.overrides`);
    ``force`` skips the ``max_runs`` limit.
    """
    overrides = [parse_override(s) for s in sets]
    data = apply_overrides(apply_scale(read_yaml(text, source), scale, source), overrides)
    try:
        cfg = _validate(data, source, force=force)
    except SweepConfigError as exc:
        raise SweepConfigError(name_overrides(str(exc), overrides)) from None
    cfg._source_text, cfg._scale, cfg._sets = text, scale, tuple(sets)
    return cfg


def load_sweep(
    path: str | Path, scale: str | None = None, *, force: bool = False, sets: Sequence[str] = ()
) -> SweepConfig:
    """Read and validate a sweep file.

    Parameters
    ----------
    path
        The YAML sweep file.
    scale
        Name of an entry of its ``scales`` section to merge in (default: none).
    force
        Accept a grid that plans more than ``max_runs`` runs.
    sets
        ``KEY=VALUE`` overrides (``grid.eta=[0.2]``), merged after the scale.

    Returns
    -------
    SweepConfig
        With ``store`` resolved to an absolute path (or URL) and
        ``tracking_uri`` filled in.

    Raises
    ------
    SweepConfigError
        (an :class:`~cascadesweep.errors.InputError`) listing every problem,
        each with its field path, before anything is submitted or written.
    """
    p = Path(path)
    text = read_sweep_text(p)
    return parse_sweep(text, p.resolve(), scale, force=force, sets=sets)
