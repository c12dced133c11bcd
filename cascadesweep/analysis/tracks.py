"""The tracked-trajectories analysis behind ``cascadesweep tracks analyse``: its steps.

From a trajectories dataset (:mod:`cascadesweep.io`) to the paper's empirical
results, all thresholds in one pass, in memory; the steps are here, the pipeline
that runs them in turn and times them is
:func:`cascadesweep.jobs.track_pipeline.analyse_tracks`:

1. turning angles (:func:`cascadesweep.analysis.trajectories.turning_angles_from_trajectories`);
2. active counts for every threshold at once and the model's avalanche
   detector (:mod:`cascadesweep.kernels.avalanches`, counting and detection
   both in Numba), with each avalanche's
   initiators and participants, into a catalogue (:func:`tracks_catalogue`);
3. the threshold scan of Fig. 1: P(phi), active counts over time, number of
   avalanches and relative fluctuations sigma/mu of s and t against the
   threshold, and the rule that picks the threshold interval
   (:func:`select_threshold_interval`);
4. the null models: the same detection on turning angles shuffled in time per
   individual, and the analytic null (:mod:`cascadesweep.analysis.nullmodel`);
5. leadership chi_i with its exact Poisson-binomial null
   (:mod:`cascadesweep.analysis.leadership`);
6. exponents in the chosen interval: threshold collapse (Eq. 4) and
   <s>(t) ~ t^m (:func:`fit_track_exponents`).

Writing the results (catalogues, tables, figures) and the MLflow run are the
job's: :mod:`cascadesweep.jobs.tracks`; the figures are :mod:`cascadesweep.plots.tracks`;
the command line's parsing of thresholds is :func:`cascadesweep.cli.tracks.parse_thresholds`.
"""

from __future__ import annotations

import contextlib
import math
import warnings
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import xarray as xr

from cascadesweep.analysis.leadership import avalanche_membership
from cascadesweep.analysis.problems import ProblemCode, problem_columns
from cascadesweep.analysis.trajectories import (
    PreprocessReport,
    TrajectoryWarning,
)
from cascadesweep.catalogue import N_TURNING_BINS, build_catalogue, turning_bin_edges
from cascadesweep.choices import NullForm
from cascadesweep.errors import AnalysisError, InputError
from cascadesweep.kernels.avalanches import (
    REC_DURATION,
    REC_SIZE,
    REC_START,
    count_active_rows,
    detect_avalanches,
)

__all__ = [
    "DEFAULT_THRESHOLDS",
    "TrackAnalysis",
    "TrackSettings",
    "check_tracks",
    "count_active_frames",
    "detect_track_avalanches",
    "fit_track_exponents",
    "select_threshold_interval",
    "threshold_scan",
    "tracks_catalogue",
]

DEFAULT_THRESHOLDS = tuple(float(v) for v in np.round(np.linspace(0.05, 1.5, 30), 6))


@dataclass(frozen=True)
class TrackSettings:
    """Everything that changes the result of a tracked-data analysis.

    Attributes
    ----------
    thresholds
        Turning thresholds (radians), strictly increasing, in (0, pi).
    max_gap
        Longest interior gap (frames) filled by linear interpolation.
    smooth_window, smooth_order
        Savitzky-Golay window and order (paper: 7, 3).
    min_speed
        Turns are not counted below this speed (space units per second, per
        frame when the frame rate is unknown); None counts all.
    min_duration
        Leadership uses avalanches strictly longer than this (paper: 5).
    level
        Coverage of the leadership null interval (paper: 0.99).
    null_form
        ``"exact"`` or ``"paper"`` leadership null (see
        :mod:`cascadesweep.analysis.leadership`).
    fdr
        If given, flag leadership at this false discovery rate
        (Benjamini-Hochberg over every threshold and individual, two-sided)
        instead of by the uncorrected null interval.
    min_avalanches, min_fluctuation
        The interval rule: thresholds with at least ``min_avalanches``
        avalanches and sigma/mu of both s and t above ``min_fluctuation``
        (paper: 1000 and 1); the longest run of such thresholds is chosen.
    interval
        Fix the threshold interval instead of the rule.
    seed
        Seed of the randomised null.
    trace_frames
        Frames of active counts kept in the catalogue (Fig. 1b).
    """

    thresholds: tuple[float, ...] = DEFAULT_THRESHOLDS
    max_gap: int = 3
    smooth_window: int = 7
    smooth_order: int = 3
    min_speed: float | None = None
    min_duration: int = 5
    level: float = 0.99
    null_form: NullForm = NullForm.EXACT
    fdr: float | None = None
    min_avalanches: int = 1000
    min_fluctuation: float = 1.0
    interval: tuple[float, float] | None = None
    seed: int = 0
    trace_frames: int = 1000

    def __post_init__(self) -> None:
        # a plain string from the API: the option it names (validate() reports any other)
        with contextlib.suppress(ValueError):
            object.__setattr__(self, "null_form", NullForm(self.null_form))

    def validate(self) -> None:
        """Raise :class:`InputError` listing every bad field and value."""
        problems = []
        thr = np.asarray(self.thresholds, dtype=np.float64)
        if thr.size == 0:
            problems.append("thresholds: at least one is needed")
        elif not np.all(np.isfinite(thr)) or thr.min() <= 0 or thr.max() >= math.pi:
            problems.append(f"thresholds must lie in (0, pi), got {thr.tolist()}")
        elif thr.size > 1 and np.any(np.diff(thr) <= 0):
            problems.append(f"thresholds must be strictly increasing, got {thr.tolist()}")
        if self.max_gap < 0:
            problems.append(f"max_gap must be >= 0, got {self.max_gap}")
        if self.smooth_window < 1 or self.smooth_window % 2 == 0:
            problems.append(
                f"smooth_window must be a positive odd integer, got {self.smooth_window}"
            )
        elif self.smooth_window > 1 and not 0 <= self.smooth_order < self.smooth_window:
            problems.append(f"smooth_order must lie in [0, smooth_window), got {self.smooth_order}")
        if self.min_speed is not None and not self.min_speed >= 0:
            problems.append(f"min_speed must be >= 0, got {self.min_speed}")
        if self.min_duration < 0:
            problems.append(f"min_duration must be >= 0, got {self.min_duration}")
        if not 0 < self.level < 1:
            problems.append(f"level must lie in (0, 1), got {self.level}")
        if not isinstance(self.null_form, NullForm):
            choices = ", ".join(repr(f.value) for f in NullForm)
            problems.append(f"null_form must be one of {choices}, got {self.null_form!r}")
        if self.fdr is not None and not 0 < self.fdr < 1:
            problems.append(f"fdr must lie in (0, 1), got {self.fdr}")
        if self.min_avalanches < 1:
            problems.append(f"min_avalanches must be >= 1, got {self.min_avalanches}")
        if self.interval is not None and not (0 < self.interval[0] <= self.interval[1] < math.pi):
            problems.append(f"interval must satisfy 0 < low <= high < pi, got {self.interval}")
        if self.trace_frames < 0:
            problems.append(f"trace_frames must be >= 0, got {self.trace_frames}")
        if problems:
            raise InputError("invalid track analysis settings: " + "; ".join(problems))

    def as_dict(self) -> dict[str, Any]:
        """The settings as plain JSON values (lists, not tuples), for files and attributes."""
        d = asdict(self)
        d["thresholds"] = list(self.thresholds)
        d["interval"] = list(self.interval) if self.interval else None
        d["null_form"] = str(self.null_form)
        return d


def check_tracks(ds: xr.Dataset, settings: TrackSettings) -> xr.Dataset:
    """Validate a trajectories dataset before any compute.

    Individuals without a single position are dropped with a warning naming
    them. Raises :class:`InputError` when fewer than two individuals remain
    or there are too few frames for the smoothing window and the stencils.
    """
    if "position" not in ds or set(ds["position"].dims) != {"time", "individual", "space"}:
        raise InputError("not a trajectories dataset: needs position (time, individual, space)")
    pos = ds["position"].transpose("time", "individual", "space").to_numpy()
    names = [str(n) for n in ds["individual"].values]
    need = max(settings.smooth_window, 5) + 1
    if pos.shape[0] < need:
        raise InputError(
            f"too few frames: {pos.shape[0]}, need at least {need} (Savitzky-Golay window "
            f"{settings.smooth_window}, velocity stencil 5, two velocities per turn)"
        )
    empty = [names[i] for i in range(pos.shape[1]) if np.isnan(pos[:, i, 0]).all()]
    if empty:
        warnings.warn(
            f"individual(s) {empty} have no position in any frame and are left out",
            TrajectoryWarning,
            stacklevel=2,
        )
        ds = ds.sel(individual=[n for n in ds["individual"].values if str(n) not in empty])
    if ds.sizes["individual"] < 2:
        raise InputError(
            f"avalanches and leadership need at least 2 individuals with data, got "
            f"{ds.sizes['individual']} ({[str(n) for n in ds['individual'].values]})"
        )
    return ds


def count_active_frames(phi: np.ndarray, thresholds: np.ndarray) -> np.ndarray:
    """Active individuals per frame and threshold, ``(T, K)`` int64 (NaN never active).

    ``phi`` is ``(T, N)``; ``thresholds`` ascending (the kernel,
    :func:`cascadesweep.kernels.avalanches.count_active_rows`, relies on it).
    """
    phi = np.ascontiguousarray(phi, dtype=np.float64)
    thr = np.ascontiguousarray(thresholds, dtype=np.float64)
    if phi.ndim != 2:
        raise InputError(f"phi must be 2-D (frames, individuals), got shape {phi.shape}")
    if thr.ndim != 1 or (thr.size > 1 and np.any(np.diff(thr) < 0)):
        raise InputError(f"thresholds must be a 1-D ascending array, got {thr.tolist()}")
    counts = np.zeros((phi.shape[0], thr.shape[0]), np.int64)
    count_active_rows(phi, thr, counts)
    return counts


def detect_track_avalanches(
    phi: np.ndarray, thresholds: np.ndarray, *, membership: bool = True
) -> tuple[list[np.ndarray], np.ndarray, np.ndarray, list[tuple[np.ndarray, np.ndarray]]]:
    """Avalanches of tracked data for every threshold, from one pass over the frames.

    Returns
    -------
    records
        Per threshold ``(n_k, 5)``: size, duration, start (row), since (-1),
        n_initiators (as :func:`cascadesweep.kernels.avalanches.detect_avalanches`).
    dropped
        Avalanches still open at the end, per threshold.
    counts
        ``(T, K)`` active counts.
    members
        Per threshold, ``(initiators, participants)`` boolean ``(n_k, N)``
        (empty list when ``membership`` is False).
    """
    thr = np.asarray(thresholds, dtype=np.float64)
    counts = count_active_frames(phi, thr)
    records, dropped = detect_avalanches(counts)
    members: list[tuple[np.ndarray, np.ndarray]] = []
    if membership:
        for k, rec in enumerate(records):
            members.append(
                avalanche_membership(phi > thr[k], rec[:, REC_START], rec[:, REC_DURATION])
            )
    return records, dropped, counts, members


def _rel_fluct(x: np.ndarray) -> tuple[float, float, float]:
    if x.size == 0:
        return float("nan"), float("nan"), float("nan")
    mu = float(x.mean())
    sd = float(x.std())
    return mu, sd, sd / mu if mu > 0 else float("nan")


def threshold_scan(
    thresholds: np.ndarray,
    records: Sequence[np.ndarray],
    dropped: np.ndarray,
    null_records: Sequence[np.ndarray] | None = None,
) -> xr.Dataset:
    """Per-threshold statistics of Fig. 1: counts and relative fluctuations of s and t."""
    thr = np.asarray(thresholds, dtype=np.float64)
    out: dict[str, Any] = {}
    sets = {"": records}
    if null_records is not None:
        sets["null_"] = null_records
    for prefix, recs in sets.items():
        n = np.array([len(r) for r in recs], np.int64)
        stats = np.array(
            [
                (
                    *_rel_fluct(r[:, REC_SIZE].astype(float)),
                    *_rel_fluct(r[:, REC_DURATION].astype(float)),
                )
                for r in recs
            ]
        ).reshape(len(recs), 6)
        out[f"{prefix}n_avalanches"] = ("threshold", n)
        for j, name in enumerate(
            (
                "mean_size",
                "std_size",
                "rel_fluct_size",
                "mean_duration",
                "std_duration",
                "rel_fluct_duration",
            )
        ):
            out[f"{prefix}{name}"] = ("threshold", stats[:, j])
    out["dropped"] = ("threshold", np.asarray(dropped, np.int64))
    return xr.Dataset(out, coords={"threshold": thr})


def select_threshold_interval(
    scan: xr.Dataset, min_avalanches: int = 1000, min_fluctuation: float = 1.0
) -> tuple[float, float] | None:
    """The paper's rule for the threshold interval.

    A threshold qualifies when it gives at least ``min_avalanches``
    avalanches and relative fluctuations sigma/mu above ``min_fluctuation``
    for both sizes and durations; the interval is the longest run of
    consecutive qualifying thresholds (the lowest such run on ties). None
    when no threshold qualifies.
    """
    ok = (
        (scan["n_avalanches"].values >= min_avalanches)
        & (scan["rel_fluct_size"].values > min_fluctuation)
        & (scan["rel_fluct_duration"].values > min_fluctuation)
    )
    best: tuple[int, int] | None = None
    k = 0
    while k < ok.size:
        if ok[k]:
            j = k
            while j + 1 < ok.size and ok[j + 1]:
                j += 1
            if best is None or j - k > best[1] - best[0]:
                best = (k, j)
            k = j + 1
        else:
            k += 1
    if best is None:
        return None
    thr = scan["threshold"].values
    return float(thr[best[0]]), float(thr[best[1]])


@dataclass
class TrackAnalysis:
    """Everything :func:`cascadesweep.jobs.track_pipeline.analyse_tracks` computes (in memory)."""

    settings: TrackSettings
    source: dict[str, Any]
    individuals: list[str]
    phi: xr.DataArray
    report: PreprocessReport
    catalogue: xr.Dataset
    null_catalogue: xr.Dataset
    scan: xr.Dataset
    null_model: xr.Dataset
    leadership: xr.Dataset
    interval: tuple[float, float] | None
    exponents: dict[str, Any] = field(default_factory=dict)
    timings: dict[str, float] = field(default_factory=dict)

    def flagged_individuals(self) -> list[str]:
        """Names of the individuals whose chi differs from the null at some threshold.

        With ``settings.fdr``: flagged at that false discovery rate; else: chi
        outside the null interval (no correction for the many tests).
        """
        var = "fdr_flag" if "fdr_flag" in self.leadership else "outside"
        outside = np.asarray(self.leadership[var].values, dtype=bool).any(axis=0)
        return [self.individuals[i] for i in np.flatnonzero(outside)]

    def leadership_tests(self) -> tuple[int, int, float]:
        """``(tests, outside, expected)``: (threshold, individual) pairs with a null interval,
        those outside it, and how many would be outside by chance (``(1 - level) * tests``)."""
        lead = self.leadership
        tested = np.isfinite(np.asarray(lead["chi_null_low"].values, dtype=float))
        tested &= np.isfinite(np.asarray(lead["chi"].values, dtype=float))
        n_out = int((np.asarray(lead["outside"].values, dtype=bool) & tested).sum())
        return int(tested.sum()), n_out, (1.0 - float(lead.attrs["level"])) * int(tested.sum())


def _turning_hist(phi: np.ndarray) -> np.ndarray:
    vals = phi[np.isfinite(phi)]
    hist, _ = np.histogram(vals, bins=turning_bin_edges(N_TURNING_BINS))
    return hist.astype(np.int64)


def _polarization(velocity: np.ndarray) -> np.ndarray:
    with np.errstate(invalid="ignore", divide="ignore"):
        speed = np.hypot(velocity[..., 0], velocity[..., 1])
        unit = velocity / speed[..., None]
        ok = np.isfinite(unit[..., 0]) & (speed > 0)
        unit = np.where(ok[..., None], unit, 0.0)
        n = ok.sum(axis=1)
        mean = unit.sum(axis=1) / np.maximum(n, 1)[:, None]
        pol = np.hypot(mean[:, 0], mean[:, 1])
    return np.where(n >= 2, pol, np.nan)


def _split_members(
    members: list[tuple[np.ndarray, np.ndarray]], which: int
) -> list[list[np.ndarray]]:
    out = []
    for pair in members:
        mat = pair[which]
        _, cols = np.nonzero(mat)
        bounds = np.cumsum(mat.sum(axis=1))[:-1]
        out.append(np.split(cols.astype(np.int64), bounds) if mat.shape[0] else [])
    return out


def tracks_catalogue(
    thr: np.ndarray,
    records: list[np.ndarray],
    dropped: np.ndarray,
    counts: np.ndarray,
    phi: np.ndarray,
    velocity: np.ndarray,
    members: list[tuple[np.ndarray, np.ndarray]] | None,
    attrs: dict[str, Any],
    trace_frames: int,
) -> xr.Dataset:
    """The catalogue of avalanches detected in tracked turning angles, at every threshold.

    ``records``, ``dropped``, ``counts`` and ``members`` are what
    :func:`detect_track_avalanches` returns for ``phi`` and the thresholds ``thr``;
    ``velocity`` gives the group's polarization, ``trace_frames`` how many frames
    of active counts the catalogue keeps (:func:`cascadesweep.catalogue.build_catalogue`).
    """
    pol = _polarization(velocity)
    return build_catalogue(
        thresholds=thr,
        records=records,
        dropped=dropped,
        turning_hist=_turning_hist(phi),
        polarization=pol,
        sample_every=1,
        polarization_mean=float(np.nanmean(pol)) if np.isfinite(pol).any() else float("nan"),
        activity=counts[:trace_frames].T,
        attrs=attrs,
        initiators=_split_members(members, 0) if members else None,
        participants=_split_members(members, 1) if members else None,
    )


# --- exponents ------------------------------------------------------------------------


def _block_labels(start: np.ndarray, n_frames: int, n_blocks: int) -> np.ndarray:
    """Label avalanches by the block of consecutive frames they start in (block bootstrap)."""
    return np.minimum(start * n_blocks // max(n_frames, 1), n_blocks - 1).astype(np.int64)


def fit_track_exponents(
    catalogue: xr.Dataset,
    interval: tuple[float, float],
    *,
    n_blocks: int = 10,
    n_boot: int = 50,
    seed: int = 0,
) -> dict[str, Any]:
    """Exponents of Eq. 4 and of <s>(t) ~ t^m for the thresholds in ``interval``.

    The collapse is :func:`cascadesweep.analysis.collapse.collapse_ccdfs` with the
    threshold convention. Errors come from a block bootstrap: the recording is
    cut into ``n_blocks`` blocks of consecutive frames, the independent units,
    resampled jointly for all thresholds.

    Returns a flat dict (``tau_s``, ``sigma_s``, ``tau_t``, ``sigma_t``, ``m``,
    their ``*_err``, quality flags, and the problems as messages, ``*_problems``,
    and codes, ``*_problem_codes``); values are NaN with a problem of code
    ``fit_failed`` when a fit cannot be made. The fits' result objects are
    under the private keys ``_collapse_s``, ``_collapse_t`` and ``_average_size``
    (for the figures; never written).
    """
    from cascadesweep.analysis.collapse import collapse_ccdfs

    thr_all = catalogue["threshold_value"].values
    lo, hi = interval
    chosen = [float(t) for t in thr_all if lo - 1e-12 <= t <= hi + 1e-12]
    out: dict[str, Any] = {"interval_low": lo, "interval_high": hi, "n_thresholds": len(chosen)}
    n_frames = int(catalogue.attrs.get("n_frames", 1))
    thr_col = catalogue["threshold"].values
    sizes, durs, labels = [], [], []
    for t in chosen:
        sel = np.isclose(thr_col, t)
        sizes.append(catalogue["size"].values[sel])
        durs.append(catalogue["duration"].values[sel])
        labels.append(_block_labels(catalogue["start"].values[sel], n_frames, n_blocks))
    for key, samples in (("s", sizes), ("t", durs)):
        try:
            res = collapse_ccdfs(
                samples, chosen, labels, convention="threshold", n_boot=n_boot, seed=seed
            )
            out.update(
                {
                    f"tau_{key}": res.tau,
                    f"tau_{key}_err": res.tau_err,
                    f"sigma_{key}": res.exponent,
                    f"sigma_{key}_err": res.exponent_err,
                    f"collapse_{key}_quality": res.quality,
                    f"collapse_{key}_reliable": bool(res.reliable),
                    **problem_columns(res.problems, f"collapse_{key}_"),
                }
            )
            out[f"_collapse_{key}"] = res
        except (AnalysisError, InputError) as exc:
            out.update({f"tau_{key}": np.nan, f"sigma_{key}": np.nan})
            out[f"collapse_{key}_problems"] = str(exc)
            out[f"collapse_{key}_problem_codes"] = str(ProblemCode.FIT_FAILED)
    out.update(_fit_mean_size(sizes, durs, labels, n_boot, seed))
    ts, tt = out.get("tau_s", np.nan), out.get("tau_t", np.nan)
    out["m_predicted"] = (tt - 1.0) / (ts - 1.0) if np.isfinite(ts) and ts != 1 else np.nan
    return out


def _fit_mean_size(
    sizes: list[np.ndarray],
    durs: list[np.ndarray],
    labels: list[np.ndarray],
    n_boot: int,
    seed: int,
) -> dict[str, Any]:
    """<s>(t) ~ t^m over the pooled thresholds of the interval (block bootstrap)."""
    from cascadesweep.analysis.scaling import fit_average_size

    failed = str(ProblemCode.FIT_FAILED)
    if not sizes:
        return {
            "m": np.nan,
            "m_err": np.nan,
            "m_problems": "no thresholds in the interval",
            "m_problem_codes": failed,
        }
    try:
        res = fit_average_size(
            np.concatenate(sizes),
            np.concatenate(durs),
            np.concatenate(labels),
            n_boot=max(n_boot, 2),
            seed=seed,
        )
    except (AnalysisError, InputError) as exc:
        return {"m": np.nan, "m_err": np.nan, "m_problems": str(exc), "m_problem_codes": failed}
    return {
        "m": res.m,
        "m_err": res.m_err,
        "m_reliable": bool(res.reliable),
        **problem_columns(res.problems, "m_"),
        "_average_size": res,
    }
