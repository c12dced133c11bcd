"""The simulation driver: :class:`Simulation` and :func:`simulate`, the one door to the kernels.

Parameters live in :mod:`cascadesweep.params` (re-exported here); this module
allocates the kernel state, advances it in chunks, checkpoints it and turns
the kernel's output into a catalogue (:mod:`cascadesweep.catalogue`).
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Mapping
from typing import Any, overload

import numpy as np
import xarray as xr

from cascadesweep.catalogue import N_TURNING_BINS, build_catalogue, turning_bin_edges
from cascadesweep.errors import InputError
from cascadesweep.kernels import cells, rng, vicsek
from cascadesweep.kernels.avalanches import (
    RECORD_COLUMNS,
    STATE_COLUMNS,
    finish_detector,
)
from cascadesweep.kernels.vicsek import (
    Config,
    Counters,
    Detector,
    Particles,
    Reductions,
    Workspace,
)
from cascadesweep.params import (
    NoiseFloorWarning,
    ParameterError,
    PositionUpdate,
    SimulationParams,
    Variant,
    make_params,
)

__all__ = [
    "NoiseFloorWarning",
    "ParameterError",
    "Simulation",
    "SimulationParams",
    "SimulationStateError",
    "Variant",
    "make_params",
    "simulate",
]

# --- simulation --------------------------------------------------------------------------

_VARIANT_CODES = {
    Variant.STANDARD: 0,
    Variant.FIXED_LEADER: 1,
    Variant.PERTURBED_LEADER: 2,
    Variant.SHORT_RANGE_LEADER: 3,
    Variant.SWITCHING_LEADER: 4,
}
_POSITION_CODES = {
    PositionUpdate.CURRENT: vicsek.CURRENT_HEADING,
    PositionUpdate.NEW: vicsek.NEW_HEADING,
}
_SKIN_FRACTION = 0.4  # Verlet skin ~ 0.4 R: rebuild every 7 steps at v0 = 0.03, R = 1
_RECORD_BLOCK = 4096  # avalanches per threshold buffered in the kernel before a drain
_SAMPLE_BLOCK = 4096  # polarization samples buffered in the kernel before a drain
# checkpoint entries: (group attribute, field) -> name in Simulation.state()
_STATE_FIELDS = (
    *(("particles", f) for f in Particles._fields),
    *(("counters", f) for f in Counters._fields),
    ("reductions", "hist"),
    ("reductions", "counts"),
    ("reductions", "prev_counts"),
    ("reductions", "trace"),
    ("detector", "state"),
    ("detector", "dropped"),
)


def _state_name(group: str, name: str) -> str:
    return "det_state" if (group, name) == ("detector", "state") else name


def _sincos(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(sin a, cos a)`` for ``|a| <= 2 pi`` by the kernels' polynomial (same bits on any CPU)."""
    a = np.ascontiguousarray(a, dtype=np.float64)
    out_s, out_c = np.empty_like(a), np.empty_like(a)
    vicsek.sincos_array(a, out_s, out_c)
    return out_s, out_c


def _sin(a: np.ndarray) -> np.ndarray:
    return _sincos(a)[0]


class _StateView:
    """A read-only view of one array of a state group: ``sim.x`` is ``sim.particles.x``."""

    def __init__(self, group: str, doc: str) -> None:
        self.group, self.__doc__ = group, doc
        self.name = ""

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name

    @overload
    def __get__(self, obj: None, objtype: type | None = None) -> _StateView: ...
    @overload
    def __get__(self, obj: object, objtype: type | None = None) -> np.ndarray: ...
    def __get__(self, obj: object, objtype: type | None = None) -> np.ndarray | _StateView:
        if obj is None:
            return self
        return getattr(getattr(obj, self.group), self.name)

    def __set__(self, obj: object, value: object) -> None:
        raise AttributeError(f"{self.name} is a view of the state's {self.group}: read-only")


class SimulationStateError(InputError):
    """A checkpoint does not belong to these parameters, or is incomplete."""


def _kernel_config(params: SimulationParams, nc: int, rebuild_every: int, skin: float) -> Config:
    """The kernel's scalars of a run: sizes, codes, schedule, physics and the Verlet skin."""
    amp = params.perturb_amplitude
    # a warm-up chosen from the state records nothing before its cap (_set_warmup)
    warmup = params.warmup if params.warmup_auto is None else params.warmup_auto.cap
    return Config(
        n=int(params.n_particles),
        nc=int(nc),
        variant=_VARIANT_CODES[params.variant],
        position_update=_POSITION_CODES[params.position_update],
        perturb_every=int(params.perturb_every),
        warmup=int(warmup),
        total=int(warmup + params.steps),
        sample_every=int(params.sample_every),
        seed=int(params.seed),
        rebuild_every=int(rebuild_every),
        L=float(params.L),
        R=float(params.R),
        v0=float(params.v0),
        eta=float(params.eta),
        weight=float(params.leader_weight),
        amplitude=-1.0 if amp is None else float(amp),
        skin=float(skin),
    )


def _initial_particles(params: SimulationParams, nc: int) -> Particles:
    """Uniform positions and headings (rng stream 1), ids in order, an empty cell index."""
    n = params.n_particles
    L = float(params.L)
    x = rng.uniforms(params.seed, rng.STREAM_INIT, 0, n) * L
    y = rng.uniforms(params.seed, rng.STREAM_INIT, 1, n) * L
    theta = np.pi * (2.0 * rng.uniforms(params.seed, rng.STREAM_INIT, 2, n) - 1.0)
    s, c = _sincos(theta)
    return Particles(
        x=x,
        y=y,
        c=c,
        s=s,
        ids=np.arange(n, dtype=np.int64),
        cell_start=np.zeros(nc * nc + 1, np.int64),
    )


def _empty_reductions(params: SimulationParams, thresholds: np.ndarray) -> Reductions:
    """The per-step reductions' arrays: chord thresholds, histogram, counts, trace, samples."""
    k = thresholds.shape[0]
    return Reductions(
        thr_chord2=(2.0 * _sin(thresholds / 2.0)) ** 2,
        edge_chord2=(2.0 * _sin(turning_bin_edges(N_TURNING_BINS) / 2.0)) ** 2,
        hist=np.zeros(N_TURNING_BINS, np.int64),
        counts=np.zeros(k, np.int64),
        prev_counts=np.zeros(k, np.int64),
        trace=np.zeros((k, min(params.trace_frames, params.steps)), np.int64),
        samples=np.zeros(_SAMPLE_BLOCK, np.float64),
        neighbours=np.zeros(_SAMPLE_BLOCK, np.float64),
    )


class Simulation:
    """One run of the model, advanced in chunks, checkpointable.

    Parameters
    ----------
    params
        Validated parameters (:func:`make_params`).

    Notes
    -----
    The run takes ``params.warmup + params.steps`` steps; frames are recorded
    from step ``warmup`` on (frame 0). Leader perturbations fall on the global
    steps ``warmup + k * perturb_every`` for every integer ``k`` with a
    non-negative step, so they run through the warm-up (the system warms up
    into the perturbed steady state) and recorded frame 0 is a perturbation.

    Random numbers (:mod:`cascadesweep.kernels.rng`) are a counter-based hash
    of ``(seed, stream, step, particle id)``: initial positions and headings
    (stream 1), the angular noise of every particle at every step (stream 2),
    the perturbation angle and the new leader of a switching step (stream 3).
    Nothing random is carried in the state, so a run is bit-identical however
    it is chunked and when resumed from :meth:`state` (on the same platform
    and versions of NumPy/Numba).
    """

    def __init__(self, params: SimulationParams) -> None:
        self.params = params
        n = params.n_particles
        # Verlet lists with a skin: every particle moves exactly v0 per step, so lists
        # of radius R + 2 (k - 1) v0 stay valid for k steps (plus a rounding margin).
        self._rebuild_every = 1 + math.floor(_SKIN_FRACTION * params.R / (2.0 * params.v0))
        self._skin = 2.0 * (self._rebuild_every - 1) * params.v0 + 1e-9 * max(params.L, 1.0)
        self._nc = cells.grid_size(params.L, params.R + self._skin)
        thresholds = np.asarray(params.threshold_values, dtype=np.float64)
        self.thresholds = thresholds
        k = thresholds.shape[0]
        self.config = _kernel_config(params, self._nc, self._rebuild_every, self._skin)
        self.particles = _initial_particles(params, self._nc)
        self.counters = Counters(
            step=np.zeros(1, np.int64),
            leader_slot=np.full(1, -1, np.int64),
            leader_id=np.full(1, -1, np.int64),
            last_perturb=np.full(1, -1, np.int64),
            n_samples=np.zeros(1, np.int64),
            pol_sum=np.zeros(1, np.float64),
        )
        self.reductions = _empty_reductions(params, thresholds)
        self.detector = Detector(
            state=np.zeros((k, STATE_COLUMNS), np.int64),
            records=np.zeros((k, _RECORD_BLOCK, RECORD_COLUMNS), np.int64),
            n_records=np.zeros(k, np.int64),
            dropped=np.zeros(k, np.int64),
        )
        scratch = np.zeros((4, n), np.float64)
        self.work = Workspace(
            vx=scratch[0],
            vy=scratch[1],
            chord2=scratch[2],
            approx=scratch[3],
            bits=np.zeros(n, np.uint64),
            leader_flag=np.zeros(n, np.uint8),
        )
        self._records: list[list[np.ndarray]] = [[] for _ in range(k)]
        self._samples: list[np.ndarray] = []
        self._neighbours: list[np.ndarray] = []
        self.kernel_seconds = 0.0
        #: the warm-up in steps (None until a warm-up chosen from the state has ended)
        self.warmup_steps: int | None = params.warmup if params.warmup_auto is None else None
        self.warmup_reached = True  # False: a chosen warm-up hit its cap
        self.warmup_probes: list[tuple[int, float, float]] = []  # (step, neighbours, pol)
        self._set_leader(0 if params.has_leader else -1)
        self._bind_kernel_args()

    def _bind_kernel_args(self) -> None:
        # the groups as plain tuples (fast to type for Numba; see vicsek.run_chunk); the
        # arrays are only ever updated in place, so these stay valid
        groups = (
            self.particles,
            self.counters,
            self.config,
            self.work,
            self.reductions,
            self.detector,
        )
        self._kernel_args: tuple[tuple[Any, ...], ...] = tuple(tuple(g) for g in groups)

    # -- views of the state ----------------------------------------------------------------
    x = _StateView(
        "particles", "Positions (x) in storage (cell) order; ``ids`` maps slots to particle ids."
    )
    y = _StateView("particles", "Positions (y) in storage (cell) order.")
    c = _StateView("particles", "``cos theta`` in storage order.")
    s = _StateView("particles", "``sin theta`` in storage order.")
    ids = _StateView("particles", "Particle id of each storage slot.")
    counts = _StateView("reductions", "Active followers of the last step, per threshold.")
    hist = _StateView(
        "reductions", "Turning-angle histogram of the followers over the recorded frames so far."
    )

    @property
    def leader_id(self) -> int:
        """Id of the current leader, -1 without one."""
        return int(self.counters.leader_id[0])

    # -- set-up helpers -------------------------------------------------------------------
    def _set_leader(self, leader_id: int) -> None:
        """Sort into cell order and place the leader (id) in the state."""

        p = self.particles
        cells.sort_into_cells(
            p.x, p.y, p.c, p.s, p.ids, float(self.params.L), self._nc, p.cell_start
        )
        slot = -1 if leader_id < 0 else int(np.flatnonzero(p.ids == leader_id)[0])
        self.counters.leader_slot[0] = slot
        self.counters.leader_id[0] = leader_id

    @classmethod
    def from_configuration(
        cls,
        params: SimulationParams,
        x: np.ndarray,
        y: np.ndarray,
        theta: np.ndarray,
        *,
        leader: int = 0,
        step: int = 0,
    ) -> Simulation:
        """Start from given positions and headings (particle ``i`` has id ``i``).

        Parameters
        ----------
        params
            Parameters; ``n_particles`` must equal ``len(x)``.
        x, y, theta
            Positions in [0, L) and headings (radians).
        leader
            Id of the leader (ignored for the standard variant).
        step
            Global step to start at (perturbations and noise follow it).
        """
        sim = cls(params)
        n = params.n_particles
        arrays = [np.asarray(a, dtype=np.float64).reshape(-1) for a in (x, y, theta)]
        for name, a in zip(("x", "y", "theta"), arrays, strict=True):
            if a.shape != (n,):
                raise ParameterError(f"{name}: expected {n} values, got {a.shape[0]}")
        for name, a in zip(("x", "y"), arrays[:2], strict=True):
            if a.min() < 0.0 or a.max() >= params.L:
                raise ParameterError(f"{name}: positions must lie in [0, L={params.L})")
        if params.has_leader and not 0 <= leader < n:
            raise ParameterError(f"leader: must be a particle id in [0, {n}), got {leader}")
        if not 0 <= step < params.warmup + params.steps:
            raise ParameterError(f"step: must lie in [0, warmup + steps), got {step}")
        p = sim.particles
        p.x[:], p.y[:] = arrays[0], arrays[1]
        theta = np.mod(arrays[2] + np.pi, 2.0 * np.pi) - np.pi  # into the kernel sincos' range
        p.s[:], p.c[:] = _sincos(theta)
        p.ids[:] = np.arange(n, dtype=np.int64)
        sim.counters.step[0] = step
        sim._set_leader(leader if params.has_leader else -1)
        return sim

    # -- running --------------------------------------------------------------------------
    @property
    def total_steps(self) -> int:
        """Warm-up plus recorded steps (with a warm-up still being chosen: its cap)."""
        return int(self.config.total)

    @property
    def done_steps(self) -> int:
        """Steps taken so far (warm-up included)."""

        return int(self.counters.step[0])

    @property
    def complete(self) -> bool:
        return self.done_steps >= self.total_steps

    def advance(self, n_steps: int) -> int:
        """Take up to ``n_steps`` steps (fewer at the end of the run); return how many."""

        if n_steps < 0:
            raise ValueError(f"n_steps must be >= 0, got {n_steps}")
        taken = 0
        while taken < n_steps and not self.complete:
            if self.warmup_steps is None:
                taken += self._auto_warmup(n_steps - taken)
            else:
                taken += self._run_kernel(n_steps - taken)
        return taken

    def _run_kernel(self, n_steps: int) -> int:
        t0 = time.perf_counter()
        particles, counters, config, work, reductions, detector = self._kernel_args
        done = vicsek.run_chunk(particles, counters, config, work, reductions, detector, n_steps)
        self.kernel_seconds += time.perf_counter() - t0
        self._drain()
        return int(done)

    # -- warm-up chosen from the state (SimulationParams.warmup_auto) ----------------------
    def _set_warmup(self, warmup: int) -> None:
        """Fix the warm-up: recording starts at global step ``warmup``."""
        self.warmup_steps = int(warmup)
        self.config = self.config._replace(
            warmup=int(warmup), total=int(warmup + self.params.steps)
        )
        self._bind_kernel_args()

    def probe(self) -> tuple[float, float]:
        """(mean neighbours within R per particle, polarization) of the current state."""
        from scipy.spatial import cKDTree

        L = float(self.params.L)
        p = self.particles
        tree = cKDTree(np.column_stack([p.x, p.y]), boxsize=L)
        nbr = 2.0 * len(tree.query_pairs(self.params.R)) / p.x.shape[0]
        pol = math.hypot(float(p.c.sum()), float(p.s.sum())) / p.x.shape[0]
        return nbr, pol

    def _auto_warmup(self, budget: int) -> int:
        """Advance the warm-up toward its next probe; end it when the probes stop drifting."""
        from cascadesweep.drift import drift

        auto = self.params.warmup_auto
        assert auto is not None
        start, every = self.params.warmup, max(1, auto.block // 10)
        done = self.done_steps
        if done < start:
            return self._run_kernel(min(budget, start - done))
        to_probe = every - (done - start) % every
        taken = self._run_kernel(min(budget, to_probe))
        done = self.done_steps
        if (done - start) % every == 0:
            self.warmup_probes.append((done, *self.probe()))
        # the detector censors what is open at recording start against the last warm-up
        # frame's counts, which the kernel keeps only at the warm-up it was given: copy them
        if done >= auto.cap:
            self._set_warmup(auto.cap)
            self.warmup_reached = False
        elif (done - start) % auto.block == 0:
            per_block = auto.block // every
            probes = np.asarray(self.warmup_probes, np.float64)
            n_blocks = probes.shape[0] // per_block
            if n_blocks >= auto.window:
                blocks = probes[: n_blocks * per_block].reshape(n_blocks, per_block, 3)
                means = blocks[-auto.window :].mean(axis=1)
                if not any(drift(means[:, j]).drifts for j in (1, 2)):
                    self.reductions.prev_counts[:] = self.reductions.counts
                    self._set_warmup(done)
                    self.warmup_reached = True
        return taken

    def _drain(self) -> None:

        det = self.detector
        for k in range(self.thresholds.shape[0]):
            m = int(det.n_records[k])
            if m:
                self._records[k].append(det.records[k, :m].copy())
                det.n_records[k] = 0
        ns = int(self.counters.n_samples[0])
        if ns:
            self._samples.append(self.reductions.samples[:ns].copy())
            self._neighbours.append(self.reductions.neighbours[:ns].copy())
            self.counters.n_samples[0] = 0

    def records(self) -> list[np.ndarray]:
        """Closed avalanches so far, per threshold: int64 ``(n_k, RECORD_COLUMNS)`` arrays."""
        return [
            np.concatenate(r, axis=0) if r else np.zeros((0, RECORD_COLUMNS), np.int64)
            for r in self._records
        ]

    def polarization_samples(self) -> np.ndarray:
        """Polarization sampled every ``sample_every`` recorded frames so far."""
        return np.concatenate(self._samples) if self._samples else np.zeros(0)

    def neighbour_samples(self) -> np.ndarray:
        """Mean neighbours within R per particle, on the frames of the polarization samples."""
        return np.concatenate(self._neighbours) if self._neighbours else np.zeros(0)

    # -- checkpoints ----------------------------------------------------------------------
    def state(self) -> dict[str, np.ndarray]:
        """Everything needed to resume, as NumPy arrays (``np.savez``-able, no pickle)."""
        out = {
            _state_name(group, name): np.array(getattr(getattr(self, group), name), copy=True)
            for group, name in _STATE_FIELDS
        }
        for k, rec in enumerate(self.records()):
            out[f"records_{k}"] = rec
        out["samples"] = self.polarization_samples()
        out["neighbour_samples"] = self.neighbour_samples()
        out["kernel_seconds"] = np.array(self.kernel_seconds)
        out["warmup_steps"] = np.array(-1 if self.warmup_steps is None else self.warmup_steps)
        out["warmup_reached"] = np.array(self.warmup_reached)
        out["warmup_probes"] = np.asarray(self.warmup_probes, np.float64).reshape(-1, 3)
        out["params_json"] = np.array(json.dumps(self.params.canonical(), sort_keys=True))
        return out

    @classmethod
    def from_state(cls, params: SimulationParams, state: Mapping[str, np.ndarray]) -> Simulation:
        """Resume from :meth:`state`; the parameters must be those of the checkpoint."""
        want = json.dumps(params.canonical(), sort_keys=True)
        got = str(np.asarray(state.get("params_json", "")))
        if got != want:
            raise SimulationStateError(
                f"checkpoint belongs to other parameters: {got[:200]!r} vs {want[:200]!r}"
            )
        sim = cls(params)
        k = sim.thresholds.shape[0]
        names = [_state_name(group, name) for group, name in _STATE_FIELDS]
        missing = [n for n in (*names, "samples") if n not in state]
        missing += [f"records_{j}" for j in range(k) if f"records_{j}" not in state]
        if missing:
            raise SimulationStateError(f"checkpoint lacks {missing}")
        for (group, name), key in zip(_STATE_FIELDS, names, strict=True):
            ref = getattr(getattr(sim, group), name)
            arr = np.asarray(state[key], dtype=ref.dtype)
            if arr.shape != ref.shape:
                raise SimulationStateError(f"{key}: shape {arr.shape}, expected {ref.shape}")
            ref[...] = arr  # in place: the kernel's groups keep their arrays
        sim._records = [
            [np.asarray(state[f"records_{j}"], np.int64).reshape(-1, RECORD_COLUMNS)]
            for j in range(k)
        ]
        sim._samples = [np.asarray(state["samples"], np.float64)]
        # checkpoints written before the neighbour probe lack it: NaN for those samples
        nbr = state.get("neighbour_samples")
        nbr = np.full(sim._samples[0].shape, np.nan) if nbr is None else nbr
        sim._neighbours = [np.asarray(nbr, np.float64).reshape(sim._samples[0].shape)]
        sim.kernel_seconds = float(state["kernel_seconds"])
        if params.warmup_auto is not None:
            probes = np.asarray(state.get("warmup_probes", np.zeros((0, 3))), np.float64)
            sim.warmup_probes = [(int(r[0]), float(r[1]), float(r[2])) for r in probes]
            sim.warmup_reached = bool(state.get("warmup_reached", True))
            chosen = int(state.get("warmup_steps", -1))
            if chosen >= 0:
                sim._set_warmup(chosen)
        return sim

    # -- output ---------------------------------------------------------------------------
    def catalogue(self, run_key: str = "") -> xr.Dataset:
        """The run's catalogue (:func:`cascadesweep.catalogue.build_catalogue`); run complete."""
        from cascadesweep import __version__

        if not self.complete:
            raise SimulationStateError(
                f"run incomplete: {self.done_steps} of {self.total_steps} steps taken"
            )
        det = self.detector.state.copy()
        dropped = self.detector.dropped.copy()
        finish_detector(det, dropped)
        p = self.params
        updates = float(p.n_particles) * self.total_steps
        attrs: dict[str, Any] = dict(p.canonical())
        attrs.update(
            run_key=run_key,
            seed=p.seed,
            package_version=__version__,
            kernel_seconds=self.kernel_seconds,
            particle_updates_per_second=updates / self.kernel_seconds
            if self.kernel_seconds > 0
            else float("nan"),
            n_particles=p.n_particles,
            leader_id_final=self.leader_id,
            position_update=str(p.position_update),
            warmup_steps=self.warmup_steps,
            warmup_reached=int(self.warmup_reached),
        )
        return build_catalogue(
            thresholds=self.thresholds,
            rules=p.rule_labels,
            records=self.records(),
            dropped=dropped,
            turning_hist=self.reductions.hist,
            polarization=self.polarization_samples(),
            neighbours=self.neighbour_samples(),
            sample_every=p.sample_every,
            polarization_mean=float(self.counters.pol_sum[0]) / p.steps,
            activity=self.reductions.trace,
            attrs=attrs,
        )


def simulate(
    params: SimulationParams,
    run_key: str = "",
    chunk_steps: int = 10_000,
    progress: Callable[[int, int], None] | None = None,
) -> xr.Dataset:
    """Run the model and return its avalanche catalogue.

    Parameters
    ----------
    params
        Validated parameters (:func:`make_params`).
    run_key
        Stored in the catalogue's attrs (the sweep's content hash).
    chunk_steps
        Steps per kernel call; the result does not depend on it.
    progress
        Called as ``progress(done_steps, total_steps)`` after every chunk, with
        steps counted from the start of the warm-up (``total_steps = warmup +
        steps``).

    Returns
    -------
    xarray.Dataset
        The catalogue (docs/concepts/catalogue.md). Its data are bit-identical
        for the same parameters; ``kernel_seconds`` and
        ``particle_updates_per_second`` in the attrs are timings.

    Notes
    -----
    See :class:`Simulation` for the perturbation schedule and the random-number
    scheme.
    """
    if not isinstance(params, SimulationParams):
        raise ParameterError(f"params: expected SimulationParams, got {type(params).__name__}")
    if isinstance(chunk_steps, bool) or not isinstance(chunk_steps, int) or chunk_steps < 1:
        raise ParameterError(f"chunk_steps: must be a positive integer, got {chunk_steps!r}")
    sim = Simulation(params)
    while not sim.complete:
        sim.advance(chunk_steps)
        if progress is not None:
            progress(sim.done_steps, sim.total_steps)
    return sim.catalogue(run_key)


def prepare_kernels(params: SimulationParams) -> float:
    """Compile (or load from Numba's cache) the kernels ``params`` needs, once per process.

    The first kernel call of a process pays for Numba's compilation or cache
    load; a rate measured over it is not the kernel's. This runs a tiny model
    of the same variant first, so that what :func:`simulate` times afterwards
    excludes it. Returns the seconds it took (0.0 when already compiled).
    """
    if vicsek.run_chunk.signatures:
        return 0.0
    t0 = time.perf_counter()
    tiny = make_params(
        L=4,
        eta=0.2,
        variant=params.variant,
        steps=20,
        warmup=0,
        perturb_every=10,
        sample_every=10,
        trace_frames=10,
        leader_weight=params.leader_weight,
    )
    simulate(tiny, chunk_steps=20)
    return time.perf_counter() - t0
