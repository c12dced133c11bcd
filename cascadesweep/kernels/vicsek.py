"""Vicsek model with a (perturbed) global leader: one step and the run loop (Numba, pure).

The step (docs/concepts/model.md, "One step"; the paper's Methods, "Vicsek model with
leadership"), from ``(r(t), theta(t))`` to ``t + 1``:

1. on a perturbation step the leader's heading turns by Delta (switching:
   a random particle becomes the leader first and turns from its own heading);
2. every follower ``i``: ``V_i = sum_{|r_j - r_i| <= R} v_j`` (minimum image,
   ``i`` included) plus ``w v_L`` for the leader: a global leader is counted
   once (with weight ``w``) whether or not it is a neighbour, a short-range
   leader only when it is one; ``theta_i(t+1) = angle(V_i) + eta xi_i`` with
   ``xi_i ~ U[-pi, pi]``. The leader keeps its heading;
3. ``r_i(t+1) = r_i(t) + v0 e_i(t)`` (velocity at t, the paper's Eq. 1:
   ``position_update = "current"``, the default) or ``r_i(t+1) = r_i(t) +
   v0 e_i(t+1)`` (the new heading, as in Gregoire and Chate and the published
   Vicsek codes of one of the paper's authors: ``"new"``), mod L. The leader
   moves with the heading it keeps, the same under both;
4. turning angle of every follower ``phi_i = |wrap(theta_i(t+1) - theta_i(t))|``.

How it is computed (results agree with a direct O(N^2) evaluation within 1e-12,
``tests/unit/kernels/test_vicsek.py``):

* headings are stored as unit vectors ``(c, s) = (cos theta, sin theta)``, so
  the neighbour sums need no transcendental function;
* neighbours come from half Verlet lists of radius ``R + skin``
  (:mod:`cascadesweep.kernels.cells`), rebuilt and the particles re-sorted
  into cell order every ``k`` steps on the global step count, where ``2 (k -
  1) v0 <= skin`` (every particle moves exactly ``v0`` per step). Pairs are
  added in ascending slot order, so the sums do not depend on the lists'
  content, only on the true neighbours: a run gives the same bits however it
  is chunked or resumed;
* the pair loop indexes with unsigned integers (no negative-index
  wraparound code per access) and draws the step's noise for each particle
  as it goes (integer hashing that overlaps the floating-point pair work);
* ``angle(V) + eta xi`` is a rotation of ``V / |V|`` by the noise angle, whose
  sine and cosine come from a Taylor polynomial accurate to the last bit
  (:func:`sincos`; without its quadrant reduction when ``eta < 1/4``, same
  bits), in a branch-free pass the compiler vectorises;
* the turning angle is compared through its squared chord:
  ``phi > phi_th`` iff ``|e(t+1) - e(t)|^2 > 4 sin^2(phi_th / 2)``; its
  histogram bin comes from a polynomial estimate of ``phi``, settled by exact
  squared-chord comparisons where the estimate is near a bin edge; counts,
  histogram and polarization sums share one pass.

Per particle and step at L = 64 (one core of the 2-core AMD EPYC these were
tuned on, ~50 ns in all from a uniform start): pair loop and noise ~18 ns,
heading pass ~16, list rebuilds and re-sorts ~10, reductions ~3.5. The pair
loop and the rebuilds grow with the neighbours per particle; condensed
states cost more.

Variant codes: see ``STANDARD`` ... ``SWITCHING_LEADER`` below.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from cascadesweep.kernels.avalanches import advance_detector, censor_open
from cascadesweep.kernels.cells import build_verlet, min_image, sort_into_cells
from cascadesweep.kernels.rng import (
    STREAM_NOISE,
    STREAM_PERTURB,
    stream_key,
    uniform,
    uniform_bits,
)

STANDARD = 0
FIXED_LEADER = 1
PERTURBED_LEADER = 2
SHORT_RANGE_LEADER = 3
SWITCHING_LEADER = 4

CURRENT_HEADING = 0  # r(t+1) = r(t) + v0 e(t)
NEW_HEADING = 1  # r(t+1) = r(t) + v0 e(t+1)


class Particles(NamedTuple):
    """Particle state, stored in cell order (the kernel re-sorts it in place)."""

    x: np.ndarray  # float64[N], positions in [0, L)
    y: np.ndarray  # float64[N]
    c: np.ndarray  # float64[N], heading unit vector (cos theta, sin theta)
    s: np.ndarray  # float64[N]
    ids: np.ndarray  # int64[N], particle id of each slot
    cell_start: np.ndarray  # int64[nc * nc + 1], first slot of each cell at the last re-sort


class Counters(NamedTuple):
    """Run counters, one-element arrays that the kernel updates."""

    step: np.ndarray  # int64[1], global step (warm-up included) of the next step to take
    leader_slot: np.ndarray  # int64[1], storage slot of the leader, -1 without leader
    leader_id: np.ndarray  # int64[1], particle id of the leader, -1 without leader
    last_perturb: np.ndarray  # int64[1], global step of the last perturbation, -1 if none
    n_samples: np.ndarray  # int64[1], polarization samples in the current buffer
    pol_sum: np.ndarray  # float64[1], sum of the recorded frames' polarization


class Config(NamedTuple):
    """Constants of a run (scalars)."""

    n: int  # particles
    nc: int  # cells per side of the list grid
    variant: int  # STANDARD ... SWITCHING_LEADER
    position_update: int  # CURRENT_HEADING (the paper's Eq. 1) or NEW_HEADING
    perturb_every: int
    warmup: int
    total: int  # warm-up + recorded steps
    sample_every: int  # polarization sampling period (recorded frames)
    seed: int
    rebuild_every: int  # re-sort and rebuild the Verlet lists every this many steps
    L: float
    R: float
    v0: float
    eta: float
    weight: float  # leader weight w
    amplitude: float  # fixed |Delta|, or -1 for Delta ~ U[-pi, pi]
    skin: float  # Verlet skin


class Workspace(NamedTuple):
    """Scratch arrays (contents irrelevant between calls; ``leader_flag`` all zero)."""

    vx: np.ndarray  # float64[N], alignment sums
    vy: np.ndarray  # float64[N]
    chord2: np.ndarray  # float64[N], squared chord of each turn
    approx: np.ndarray  # float64[N], bin estimate of each turn
    bits: np.ndarray  # uint64[N], the step's noise bits (read as float64 in [1, 2))
    leader_flag: np.ndarray  # uint8[N], 1 where the leader is within R


class Reductions(NamedTuple):
    """Thresholds, streaming reductions and their output buffers."""

    thr_chord2: np.ndarray  # float64[K], 4 sin^2(phi_th / 2) of the thresholds, ascending
    edge_chord2: np.ndarray  # float64[B + 1], squared chords of the histogram's bin edges
    hist: np.ndarray  # int64[B], turning-angle histogram of the followers (recorded frames)
    counts: np.ndarray  # int64[K], active counts of the last frame
    prev_counts: np.ndarray  # int64[K], active counts of the last warm-up frame
    trace: np.ndarray  # int64[K, T], active counts of the first T recorded frames
    samples: np.ndarray  # float64[S], polarization samples (Counters.n_samples filled)
    neighbours: np.ndarray  # float64[S], mean neighbours within R per particle, same frames


class Detector(NamedTuple):
    """Streaming avalanche detector (:mod:`cascadesweep.kernels.avalanches`)."""

    state: np.ndarray  # int64[K, STATE_COLUMNS]
    records: np.ndarray  # int64[K, capacity, RECORD_COLUMNS], closed avalanches
    n_records: np.ndarray  # int64[K], records in the buffer per threshold
    dropped: np.ndarray  # int64[K], censored avalanches per threshold


# atan(t) ~ t (P1 + P3 t^2 + ... + P9 t^8) on [0, 1] to 1.3e-5 (least squares fit on
# Chebyshev nodes): a turn's bin estimate, within 0.0083 bins of the true phi * B / pi.
_P1, _P3, _P5, _P7, _P9 = 0.99987874, -0.33040552, 0.18041246, -0.08540795, 0.02093163
_BIN_MARGIN = 0.02  # estimates this close to an edge are checked exactly

_TWO_OVER_PI = 2.0 / math.pi
_PIO2_HI = 1.5707963267948966  # nearest double to pi/2
_PIO2_LO = 6.123233995736766e-17  # pi/2 - _PIO2_HI
# Taylor coefficients of sin and cos; on |r| <= pi/4 the first omitted terms
# are below 1e-19, so the polynomial error is far under one ulp.
_S3, _S5, _S7, _S9, _S11, _S13, _S15, _S17 = (
    (-1.0) ** k / math.factorial(2 * k + 1) for k in range(1, 9)
)
_C4, _C6, _C8, _C10, _C12, _C14, _C16, _C18 = (
    (-1.0) ** k / math.factorial(2 * k) for k in range(2, 10)
)


@njit(cache=True, inline="always")
def _sincos_poly(r):
    """Taylor polynomials (Horner) of ``(sin r, cos r)`` for ``|r| <= pi/4``."""
    r2 = r * r
    ps = _S13 + r2 * (_S15 + r2 * _S17)
    ps = _S7 + r2 * (_S9 + r2 * (_S11 + r2 * ps))
    ps = _S3 + r2 * (_S5 + r2 * ps)
    pc = _C14 + r2 * (_C16 + r2 * _C18)
    pc = _C8 + r2 * (_C10 + r2 * (_C12 + r2 * pc))
    pc = _C4 + r2 * (_C6 + r2 * pc)
    return r + r * r2 * ps, 1.0 - 0.5 * r2 + r2 * r2 * pc


@njit(cache=True, inline="always")
def sincos(a):
    """``(sin a, cos a)`` for ``|a| <= 2 pi``, within ~1 ulp of libm; branch-free."""
    # np.floor stays a float (math.floor returns an int: a scalar round trip per lane)
    k = np.floor(a * _TWO_OVER_PI + 0.5)
    r = (a - k * _PIO2_HI) - k * _PIO2_LO
    sp, cp = _sincos_poly(r)
    q = k - 4.0 * np.floor(0.25 * k)  # quadrant 0, 1, 2, 3 (as a float)
    odd = q == 1.0 or q == 3.0
    s1 = cp if odd else sp
    c1 = sp if odd else cp
    s1 = -s1 if q >= 2.0 else s1
    c1 = -c1 if (q == 1.0 or q == 2.0) else c1
    return s1, c1


# |a| <= pi/4 (1 - 1e-9) rounds to quadrant k = 0 in sincos: there r = a exactly
_QUARTER_SAFE = 0.25 * math.pi * (1.0 - 1e-9)


@njit(cache=True, inline="always")
def sincos_quarter(a):
    """:func:`sincos` for ``|a| <= _QUARTER_SAFE``: the same bits, no quadrant reduction."""
    return _sincos_poly(a)


@njit(cache=True)
def sincos_array(a, out_sin, out_cos):
    """Vector form of :func:`sincos` (initial headings, threshold chords, tests)."""
    for i in range(a.shape[0]):
        out_sin[i], out_cos[i] = sincos(a[i])


@njit(cache=True)
def sincos_quarter_array(a, out_sin, out_cos):
    """Vector form of :func:`sincos_quarter` (tests)."""
    for i in range(a.shape[0]):
        out_sin[i], out_cos[i] = sincos_quarter(a[i])


@njit(cache=True, inline="always")
def perturbation_delta(seed, step, amplitude):
    """Leader rotation Delta at ``step``: U[-pi, pi], or +-amplitude when ``amplitude >= 0``."""
    key = stream_key(seed, STREAM_PERTURB, step)
    u = uniform(key, 0)
    if amplitude < 0.0:
        return math.pi * (2.0 * u - 1.0)
    if u < 0.5:
        return amplitude
    return -amplitude


@njit(cache=True, inline="always")
def switching_leader_id(seed, step, n):
    """Id of the particle that becomes the leader at a perturbation ``step`` (switching)."""
    key = stream_key(seed, STREAM_PERTURB, step)
    k = int(uniform(key, 1) * n)
    if k >= n:
        k = n - 1
    return k


@njit(cache=True, inline="always")
def _is_perturbation(step, variant, warmup, every):
    if variant < PERTURBED_LEADER:
        return False
    d = (step - warmup) % every
    if d < 0:
        d += every
    return d == 0


@njit(cache=True, nogil=True)
def _neighbour_sums(x, y, c, s, nb_start, nb, interior, L, R2, vx, vy, ids, key, bits):
    """Pass 1: the neighbour part of ``V_i`` of every particle into ``vx, vy``.

    Half lists: each pair is tested once, from its lower slot, and added to
    both ends, so every particle's neighbours are summed in ascending slot
    order (own term at its place), the same order a full list would give.

    Also draws the noise of this step (``bits[i]``, the bits of ``1 + u`` for
    particle ``ids[i]`` under ``key``): integer hashing that runs beside the
    floating-point pair loop almost for free, where a separate pass costs
    more (the vectorised 64-bit multiplies are slow on AVX2).
    """
    n = x.shape[0]
    half_L = 0.5 * L
    for i in range(n):
        vx[i] = 0.0
        vy[i] = 0.0
    for i in range(n):
        bits[i] = uniform_bits(key, ids[i])
        xi = x[i]
        yi = y[i]
        ci = c[i]
        si = s[i]
        ax = vx[i] + ci
        ay = vy[i] + si
        if interior[i]:  # no pair of i can wrap: the minimum image is the identity
            for e in range(nb_start[i], nb_start[i + 1]):  # unsigned: no wraparound
                j = nb[e]
                dx = x[j] - xi
                dy = y[j] - yi
                # a 0/1 factor, not a conditional add: compiles branch-free, and
                # adding 0 * c leaves a sum's bits unchanged
                m = 1.0 if dx * dx + dy * dy <= R2 else 0.0
                ax += m * c[j]
                ay += m * s[j]
                vx[j] += m * ci
                vy[j] += m * si
        else:
            for e in range(nb_start[i], nb_start[i + 1]):  # unsigned: no wraparound
                j = nb[e]
                dx = min_image(x[j] - xi, L, half_L)
                dy = min_image(y[j] - yi, L, half_L)
                m = 1.0 if dx * dx + dy * dy <= R2 else 0.0
                ax += m * c[j]
                ay += m * s[j]
                vx[j] += m * ci
                vy[j] += m * si
        vx[i] = ax
        vy[i] = ay


@njit(cache=True, nogil=True)
def count_neighbours(x, y, nb_start, nb, interior, L, R2):
    """Mean number of neighbours within R per particle (self excluded), from the half lists.

    The stationarity probe of a run: a condensing flock's count grows. The
    same squared-distance test as the pair loop; called on sampled frames only
    (once every ``sample_every``), so it costs about 1/sample_every of a step.
    """
    n = x.shape[0]
    half_L = 0.5 * L
    pairs = 0
    for i in range(n):
        xi = x[i]
        yi = y[i]
        if interior[i]:
            for e in range(nb_start[i], nb_start[i + 1]):
                j = nb[e]
                dx = x[j] - xi
                dy = y[j] - yi
                pairs += 1 if dx * dx + dy * dy <= R2 else 0
        else:
            for e in range(nb_start[i], nb_start[i + 1]):
                j = nb[e]
                dx = min_image(x[j] - xi, L, half_L)
                dy = min_image(y[j] - yi, L, half_L)
                pairs += 1 if dx * dx + dy * dy <= R2 else 0
    return 2.0 * pairs / n


@njit(cache=True, nogil=True)
def _leader_candidates(x, y, ls, L, r_list, cand):
    """Slots within ``r_list`` of the leader (brute force, once per list build)."""
    half_L = 0.5 * L
    r2 = r_list * r_list
    xl = x[ls]
    yl = y[ls]
    m = 0
    for i in range(x.shape[0]):
        dx = min_image(xl - x[i], L, half_L)
        dy = min_image(yl - y[i], L, half_L)
        cand[m] = i
        m += 1 if dx * dx + dy * dy <= r2 else 0
    return m


@njit(cache=True, inline="always")
def _wrap(v, L):
    """A coordinate moved by less than L back into [0, L) (branch-free selects)."""
    v = v + L if v < 0.0 else v
    return v - L if v >= L else v


@njit(cache=True, inline="always")
def _update_one(i, x, y, c, s, vx, vy, leader_flag, lead, sa, ca, consts, chord2, approx):
    """Particle ``i`` of pass 2, given the sine and cosine of its noise angle."""
    cl, sl, w_in, w_out = lead
    v0, L, bin_scale, new_heading = consts
    w = w_in if leader_flag[i] else w_out
    ax = vx[i] + w * cl
    ay = vy[i] + w * sl
    norm2 = ax * ax + ay * ay
    nonzero = norm2 > 0.0
    inv = 1.0 / math.sqrt(norm2 if nonzero else 1.0)
    ux = ax * inv if nonzero else 1.0  # angle(0) = 0, as atan2(0, 0)
    uy = ay * inv if nonzero else 0.0
    cnew = ux * ca - uy * sa
    snew = uy * ca + ux * sa
    ci = c[i]
    si = s[i]
    ddc = cnew - ci
    dds = snew - si
    chord2[i] = ddc * ddc + dds * dds
    # phi = atan2(|e x e'|, e . e') from an octant-reduced polynomial (Estrin's scheme:
    # a shorter dependency chain than Horner's; only the bin estimate uses it)
    dot = ci * cnew + si * snew
    crs = abs(ci * snew - si * cnew)
    adot = abs(dot)
    low = crs <= adot
    num = crs if low else adot
    den = adot if low else crs
    tq = num / (den if den > 0.0 else 1.0)
    t2 = tq * tq
    t4 = t2 * t2
    p = tq * ((_P1 + t2 * _P3) + t4 * ((_P5 + t2 * _P7) + t4 * _P9))
    base = p if low else 0.5 * math.pi - p
    phi = math.pi - base if dot < 0.0 else base
    approx[i] = phi * bin_scale
    mx = cnew if new_heading else ci  # a select: the loop stays branch-free
    my = snew if new_heading else si
    x[i] = _wrap(x[i] + v0 * mx, L)
    y[i] = _wrap(y[i] + v0 * my, L)
    c[i] = cnew
    s[i] = snew


@njit(cache=True, nogil=True)
def _update(x, y, c, s, vx, vy, leader_flag, lead, u1, noise_scale, consts, chord2, approx):
    """Pass 2 (branch-free, vectorised): leader term, new headings, turns, moves.

    ``lead = (cos, sin, w_in, w_out)``: the leader's heading and the weight it
    is added with to ``V_i`` where ``leader_flag[i]`` is set (it is a
    neighbour, already counted once: ``w - 1``) or not (``w`` for a global
    leader, 0 for a short-range one or none); adding 0 leaves the sum's bits.

    ``chord2[i] = |e(t+1) - e(t)|^2 = 4 sin^2(phi / 2)`` (exact, monotone in
    phi); ``approx[i]`` estimates ``phi * bin_scale`` to within 1.3e-5 bin_scale.

    Noise angles up to pi/4 (``eta < 1/4``) take :func:`sincos_quarter`, the
    same bits as :func:`sincos` there without its quadrant reduction.
    ``consts = (v0, L, bin_scale, new_heading)``: the speed, the box side, the
    scale of the turn-angle bins and whether to move with ``e(t+1)`` instead of ``e(t)``.
    """
    n = x.shape[0]
    if noise_scale <= _QUARTER_SAFE:
        for i in range(n):
            sa, ca = sincos_quarter(noise_scale * (2.0 * (u1[i] - 1.0) - 1.0))
            _update_one(i, x, y, c, s, vx, vy, leader_flag, lead, sa, ca, consts, chord2, approx)
    else:
        for i in range(n):
            sa, ca = sincos(noise_scale * (2.0 * (u1[i] - 1.0) - 1.0))
            _update_one(i, x, y, c, s, vx, vy, leader_flag, lead, sa, ca, consts, chord2, approx)


@njit(cache=True, inline="always")
def _mark_leader_neighbours(x, y, cand, n_cand, ls, L, R2, leader_flag):
    """Set ``leader_flag[i] = 1`` for every ``i`` that has the leader within R."""
    half_L = 0.5 * L
    xl = x[ls]
    yl = y[ls]
    for e in range(n_cand):
        i = cand[e]
        # the same squared distance as the pair test of pass 1 (folding is symmetric)
        dx = min_image(xl - x[i], L, half_L)
        dy = min_image(yl - y[i], L, half_L)
        if dx * dx + dy * dy <= R2:
            leader_flag[i] = 1


@njit(cache=True, nogil=True)
def _frame_reductions(c, s, chord2, approx, ls, thr_chord2, counts, edge_chord2, hist, histogram):
    """Pass 3: polarization sums, active counts and (if ``histogram``) the turning histogram.

    Returns ``(sum cos, sum sin)`` over every particle. ``counts[k]`` becomes
    the number of followers (not slot ``ls``) with ``chord2 > thr_chord2[k]``
    (thresholds ascending). Histogram: ``approx`` estimates ``phi B / pi`` to
    within 0.0083 bins; only where it lies within ``_BIN_MARGIN`` of an edge
    is the bin settled by exact comparisons of the squared chord with the
    edges' squared chords ``4 sin^2(edge / 2)`` (``edge_chord2[0] = 0``: no
    turn falls below bin 0). Written out in the loop: a helper function here
    costs six times as much.
    """
    n_thr = thr_chord2.shape[0]
    for k in range(n_thr):
        counts[k] = 0
    top = hist.shape[0] - 0.5
    last = hist.shape[0] - 1
    sum_c = 0.0
    sum_s = 0.0
    for i in range(c.shape[0]):
        sum_c += c[i]
        sum_s += s[i]
        if i == ls:  # the leader's own turn never counts
            continue
        ch = chord2[i]
        for k in range(n_thr):
            if ch > thr_chord2[k]:
                counts[k] += 1
            else:
                break
        if histogram:
            a = min(max(approx[i], 0.0), top)
            b = int(a)
            frac = a - b
            if frac < _BIN_MARGIN or frac > 1.0 - _BIN_MARGIN:
                if ch < edge_chord2[b]:
                    b -= 1
                elif b < last and ch >= edge_chord2[b + 1]:
                    b += 1
            hist[np.uint64(b)] += 1  # unsigned: no wraparound code
    return sum_c, sum_s


@njit(cache=True, nogil=True)
def run_chunk(particles, counters, cfg, work, red, det, max_steps):
    """Advance the simulation by up to ``max_steps`` steps; return the number taken.

    Stops early (returning fewer) when the run is complete, when a threshold's
    record buffer could overflow in the next step, or when the polarization
    sample buffer is full; the caller drains the buffers and calls again.

    Parameters
    ----------
    particles : Particles
        Positions, headings, ids and cell starts, in cell order (updated in place).
    counters : Counters
        Step, leader and sample counters (updated in place).
    cfg : Config
        The run's constants.
    work : Workspace
        Scratch arrays.
    red : Reductions
        Thresholds, histogram, active counts, activity trace, polarization samples.
    det : Detector
        Avalanche detector state and record buffers.
    max_steps : int
        Most steps to take.

    Notes
    -----
    Each group may also be passed as a plain tuple in its fields' order
    (``tuple(group)``), which is what :class:`cascadesweep.model.Simulation`
    does: Numba types a plain tuple of arrays from a cached fingerprint but a
    NamedTuple field by field in Python (~25 us per call for these groups,
    more than a whole step of a small school). The kernel names the fields
    again on entry.
    """
    particles = Particles(*particles)
    counters = Counters(*counters)
    cfg = Config(*cfg)
    work = Workspace(*work)
    red = Reductions(*red)
    det = Detector(*det)
    x, y, c, s, ids, cell_start = particles
    thr_chord2, edge_chord2, hist, counts, prev_counts, trace, samples, nbr_samples = red
    det_state, records, n_records, dropped = det
    vx, vy, chord2, approx, bits, leader_flag = work
    n = cfg.n
    nc = cfg.nc
    variant = cfg.variant
    new_heading = cfg.position_update == NEW_HEADING
    every = cfg.perturb_every
    warmup = cfg.warmup
    total = cfg.total
    sample_every = cfg.sample_every
    rebuild_every = cfg.rebuild_every
    seed = cfg.seed
    n_trace = trace.shape[1]
    L = cfg.L
    R2 = cfg.R * cfg.R
    r_list = cfg.R + cfg.skin
    v0 = cfg.v0
    noise_scale = math.pi * cfg.eta
    weight = cfg.weight
    amplitude = cfg.amplitude
    n_thr = thr_chord2.shape[0]
    n_bins = hist.shape[0]
    cap_records = records.shape[1]
    cap_samples = samples.shape[0]
    has_leader = variant != STANDARD
    mode = 0
    if has_leader:
        mode = 2 if variant == SHORT_RANGE_LEADER else 1

    bin_scale = n_bins / math.pi
    consts = (v0, L, bin_scale, new_heading)  # pass 2's constants (see _update)
    u1 = bits.view(np.float64)
    nb_start = np.zeros(n + 1, np.uint64)  # unsigned offsets and slots (cells.py)
    nb = np.empty(8 * n + 64, np.uint32)
    interior = np.zeros(n, np.uint8)
    margin = r_list + 2.0 * cfg.skin
    cand = np.empty(n, np.int64)
    n_cand = 0
    lists_ok = False

    taken = 0
    while taken < max_steps:
        step = counters.step[0]
        if step >= total:
            break
        if counters.n_samples[0] >= cap_samples:
            break
        full = False
        for k in range(n_thr):
            if n_records[k] >= cap_records:
                full = True
        if full:
            break
        frame = step - warmup
        recording = frame >= 0

        # neighbour lists: re-sort and rebuild on the global schedule (and on entry)
        scheduled = step % rebuild_every == 0
        if scheduled:
            sort_into_cells(x, y, c, s, ids, L, nc, cell_start)
            lid = counters.leader_id[0]
            if lid >= 0:
                for q in range(n):
                    if ids[q] == lid:
                        counters.leader_slot[0] = q
                        break
        if scheduled or not lists_ok:
            got = build_verlet(x, y, L, nc, cell_start, r_list, nb_start, nb, interior, margin)
            while got < 0:
                nb = np.empty(2 * (-got) + 64, np.uint32)
                got = build_verlet(x, y, L, nc, cell_start, r_list, nb_start, nb, interior, margin)
            lists_ok = True
            if has_leader:
                n_cand = _leader_candidates(x, y, counters.leader_slot[0], L, r_list, cand)

        sampled = recording and frame % sample_every == 0
        nbr = count_neighbours(x, y, nb_start, nb, interior, L, R2) if sampled else 0.0

        # 1. leader perturbation
        ls = counters.leader_slot[0]
        if has_leader and _is_perturbation(step, variant, warmup, every):
            if variant == SWITCHING_LEADER:
                new_id = switching_leader_id(seed, step, n)
                for q in range(n):
                    if ids[q] == new_id:
                        ls = q
                        break
                counters.leader_slot[0] = ls
                counters.leader_id[0] = new_id
                n_cand = _leader_candidates(x, y, ls, L, r_list, cand)
            delta = perturbation_delta(seed, step, amplitude)
            sd, cd = sincos(delta)  # the kernel's own polynomial: the same bits on every CPU
            c0 = c[ls]
            s0 = s[ls]
            c[ls] = c0 * cd - s0 * sd
            s[ls] = s0 * cd + c0 * sd
            counters.last_perturb[0] = step

        # 2. alignment sums, noise, new headings; 3. moves
        cl = 0.0
        sl = 0.0
        if has_leader:
            cl = c[ls]
            sl = s[ls]
            _mark_leader_neighbours(x, y, cand, n_cand, ls, L, R2, leader_flag)
        noise_key = stream_key(seed, STREAM_NOISE, step)
        _neighbour_sums(x, y, c, s, nb_start, nb, interior, L, R2, vx, vy, ids, noise_key, bits)
        lead = (cl, sl, weight - 1.0, weight if mode == 1 else 0.0)
        xl = 0.0
        yl = 0.0
        if has_leader and new_heading:  # its own e(t+1) is the heading it keeps
            xl = x[ls] + v0 * cl
            yl = y[ls] + v0 * sl
        _update(x, y, c, s, vx, vy, leader_flag, lead, u1, noise_scale, consts, chord2, approx)
        if has_leader and new_heading:
            x[ls] = _wrap(xl, L)
            y[ls] = _wrap(yl, L)
        for e in range(n_cand):  # clear the flags (positions have moved: no distance test)
            leader_flag[cand[e]] = 0
        if has_leader:  # the leader keeps its heading
            c[ls] = cl
            s[ls] = sl

        # 4. turning angles of the followers and the streaming reductions
        sum_c, sum_s = _frame_reductions(
            c, s, chord2, approx, ls, thr_chord2, counts, edge_chord2, hist, recording
        )

        if recording:
            if frame == 0 and warmup > 0:
                censor_open(det_state, prev_counts)
            pol = math.sqrt(sum_c * sum_c + sum_s * sum_s) / n
            counters.pol_sum[0] += pol
            if sampled:
                ns = counters.n_samples[0]
                samples[ns] = pol
                nbr_samples[ns] = nbr
                counters.n_samples[0] = ns + 1
            if frame < n_trace:
                for k in range(n_thr):
                    trace[k, frame] = counts[k]
            last = counters.last_perturb[0]
            since = step - last if last >= 0 else -1
            advance_detector(counts, frame, since, det_state, records, n_records, dropped)
        elif frame == -1:
            for k in range(n_thr):
                prev_counts[k] = counts[k]
        counters.step[0] = step + 1
        taken += 1
    return taken
