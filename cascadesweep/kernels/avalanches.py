"""Streaming avalanche detector, shared by the model kernels and tracked data.

One frame at a time, for ``K`` thresholds at once, the detector turns active
counts into avalanche records (docs/concepts/model.md, "Avalanches"):

* a frame is *active* for threshold ``k`` when ``counts[k] > 0``;
* an avalanche is a maximal run of active frames; its duration is the number
  of frames, its size the sum of the counts, its initiators the count of its
  first frame;
* an avalanche still open when recording stops is dropped and counted, and so
  is one that was already open when recording started (left-censored) and
  goes on into the first recorded frame.

The model counts active followers inside its step (:func:`count_active`, one
frame); tracked data are counted offline, a whole recording at once
(:func:`count_active_rows`), and detected with :func:`detect_avalanches`.

Numba only: arrays in, arrays out, no allocation in the per-frame path.

State layout, ``state[k, :]`` (int64):

====  ===========================================================
col   meaning
====  ===========================================================
0     0 = quiet, 1 = open avalanche, 2 = open but left-censored
1     start frame
2     size so far
3     duration so far
4     number of initiators (count of the first frame)
5     frames since the last perturbation at the first frame
====  ===========================================================
"""

from __future__ import annotations

import numpy as np
from numba import njit

QUIET = 0
OPEN = 1
CENSORED = 2
# Detector state columns (module docstring): phase, start, size, duration, n_initiators, since.
STATE_FIELDS = ("phase", "start", "size", "duration", "n_initiators", "since_perturbation")
STATE_COLUMNS = len(STATE_FIELDS)
STATE_PHASE, STATE_START, STATE_SIZE, STATE_DURATION, STATE_NINIT, STATE_SINCE = range(
    STATE_COLUMNS
)
# Output record columns: size, duration, start, since_perturbation, n_initiators.
RECORD_FIELDS = ("size", "duration", "start", "since_perturbation", "n_initiators")
RECORD_COLUMNS = len(RECORD_FIELDS)
REC_SIZE, REC_DURATION, REC_START, REC_SINCE, REC_NINIT = range(RECORD_COLUMNS)


def new_detector_state(n_thresholds: int, previous_counts: np.ndarray | None = None) -> np.ndarray:
    """Allocate detector state; frames active before recording start are censored.

    Parameters
    ----------
    n_thresholds
        Number of thresholds ``K``.
    previous_counts
        Active counts of the frame just before recording starts (``K``), or
        ``None`` when there is no such frame (its avalanches cannot be
        complete only if the first recorded frame is active and the data start
        there; such a start is treated as quiet before).
    """
    state = np.zeros((n_thresholds, STATE_COLUMNS), dtype=np.int64)
    if previous_counts is not None:
        censor_open(state, np.ascontiguousarray(previous_counts, dtype=np.int64))
    return state


@njit(cache=True, nogil=True)
def censor_open(state, previous_counts):
    """Mark thresholds whose frame before recording was active as left-censored.

    Such an avalanche is dropped (and counted in ``dropped``) if it goes on into
    the recorded frames; if the first recorded frame is quiet it ended before
    recording and leaves no trace.
    """
    for k in range(state.shape[0]):
        if previous_counts[k] > 0:
            state[k, STATE_PHASE] = CENSORED
            state[k, STATE_DURATION] = 0


def records_capacity(n_frames: int) -> int:
    """Most avalanches that ``n_frames`` frames can close (one every two frames)."""
    return n_frames // 2 + 2


@njit(cache=True, nogil=True)
def advance_detector(counts, frame, since, state, records, n_records, dropped):
    """Feed one frame to the detector for every threshold.

    Parameters
    ----------
    counts : int64[K]
        Active individuals in this frame, per threshold.
    frame : int
        Frame index (recorded frames, counted from 0).
    since : int
        Frames since the last leader perturbation (-1 where none).
    state : int64[K, STATE_COLUMNS]
        Detector state (see module docstring), updated in place.
    records : int64[K, capacity, RECORD_COLUMNS]
        Closed avalanches, appended at ``n_records[k]``.
    n_records : int64[K]
        Records written so far per threshold, updated in place.
    dropped : int64[K]
        Avalanches dropped (censored), updated in place.
    """
    n_thresholds = counts.shape[0]
    for k in range(n_thresholds):
        c = counts[k]
        s = state[k, STATE_PHASE]
        if c > 0:
            if s == QUIET:
                state[k, STATE_PHASE] = OPEN
                state[k, STATE_START] = frame
                state[k, STATE_SIZE] = c
                state[k, STATE_DURATION] = 1
                state[k, STATE_NINIT] = c
                state[k, STATE_SINCE] = since
            else:
                state[k, STATE_SIZE] += c
                state[k, STATE_DURATION] += 1
        elif s == OPEN:
            j = n_records[k]
            records[k, j, REC_SIZE] = state[k, STATE_SIZE]
            records[k, j, REC_DURATION] = state[k, STATE_DURATION]
            records[k, j, REC_START] = state[k, STATE_START]
            records[k, j, REC_SINCE] = state[k, STATE_SINCE]
            records[k, j, REC_NINIT] = state[k, STATE_NINIT]
            n_records[k] = j + 1
            state[k, STATE_PHASE] = QUIET
        elif s == CENSORED:
            if state[k, STATE_DURATION] > 0:  # it reached into the recorded frames
                dropped[k] += 1
            state[k, STATE_PHASE] = QUIET


@njit(cache=True, nogil=True)
def finish_detector(state, dropped):
    """Stop recording: every avalanche still open is dropped and counted."""
    for k in range(state.shape[0]):
        phase = state[k, STATE_PHASE]
        if phase == OPEN or (phase == CENSORED and state[k, STATE_DURATION] > 0):
            dropped[k] += 1
        state[k, STATE_PHASE] = QUIET


@njit(cache=True, nogil=True)
def count_active(phi, thresholds, counts):
    """Count values of ``phi`` strictly above each threshold.

    ``thresholds`` must be sorted ascending; ``counts`` (int64[K]) is
    overwritten. NaN never counts as active. Cost is one comparison per value
    below the smallest threshold.
    """
    n_thresholds = thresholds.shape[0]
    for k in range(n_thresholds):
        counts[k] = 0
    for i in range(phi.shape[0]):
        p = phi[i]
        for k in range(n_thresholds):
            if p > thresholds[k]:
                counts[k] += 1
            else:
                break


@njit(cache=True, nogil=True)
def count_active_rows(phi, thresholds, counts):
    """:func:`count_active` for every frame of a recording (offline counting of tracked data).

    Parameters
    ----------
    phi : float64[T, N]
        Turning angles per frame and individual (NaN never active).
    thresholds : float64[K]
        Thresholds, sorted ascending.
    counts : int64[T, K]
        Overwritten with the active individuals per frame and threshold.
    """
    row = np.zeros(thresholds.shape[0], np.int64)
    for t in range(phi.shape[0]):
        count_active(phi[t], thresholds, row)
        for k in range(thresholds.shape[0]):
            counts[t, k] = row[k]


@njit(cache=True, nogil=True)
def _detect_offline(counts, since, state, records, n_records, dropped):
    for t in range(counts.shape[0]):
        advance_detector(counts[t], t, since[t], state, records, n_records, dropped)
    finish_detector(state, dropped)


def detect_avalanches(
    counts: np.ndarray, since: np.ndarray | None = None
) -> tuple[list[np.ndarray], np.ndarray]:
    """Detect avalanches in a whole sequence of active counts (offline use).

    Parameters
    ----------
    counts
        Active counts, shape ``(T, K)`` (frames x thresholds), non-negative.
    since
        Frames since the last perturbation for each frame (``T``), or None.

    Returns
    -------
    records
        One int64 array ``(n_k, 5)`` per threshold with columns size,
        duration, start, since_perturbation, n_initiators, in start order.
    dropped
        Avalanches dropped per threshold (open at the end of the data).
        An avalanche active in frame 0 is kept: nothing is known before it.
    """
    counts = np.ascontiguousarray(counts, dtype=np.int64)
    if counts.ndim != 2:
        raise ValueError(f"counts must be 2-D (frames, thresholds), got shape {counts.shape}")
    if counts.size and counts.min() < 0:
        raise ValueError("counts must be non-negative")
    n_frames, n_thresholds = counts.shape
    if since is None:
        since_arr = np.full(n_frames, -1, dtype=np.int64)
    else:
        since_arr = np.ascontiguousarray(since, dtype=np.int64)
        if since_arr.shape != (n_frames,):
            raise ValueError(f"since must have shape ({n_frames},), got {since_arr.shape}")
    state = new_detector_state(n_thresholds)
    records = np.zeros((n_thresholds, records_capacity(n_frames), RECORD_COLUMNS), np.int64)
    n_records = np.zeros(n_thresholds, np.int64)
    dropped = np.zeros(n_thresholds, np.int64)
    _detect_offline(counts, since_arr, state, records, n_records, dropped)
    return [records[k, : n_records[k]].copy() for k in range(n_thresholds)], dropped
