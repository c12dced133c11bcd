"""Cell lists and Verlet neighbour lists on the periodic L x L box (Numba, pure).

Cells
    The box is cut into ``nc x nc`` square cells of side ``L / nc >= r_list``
    (``nc = floor(L / r_list)``; a single cell when that is below 3). Particles
    are *stored in cell order* (cell ``cy * nc + cx``, row by row): the
    particles of cell ``q`` are slots ``cell_start[q] .. cell_start[q + 1] - 1``.
    Three horizontally adjacent cells of a row are one contiguous slice, so the
    3 x 3 stencil of a cell is at most 6 slices, returned sorted by slot.

Verlet lists (half lists)
    ``nb[nb_start[i] : nb_start[i + 1]]`` holds every slot ``j > i`` within
    ``r_list`` of ``i`` by the minimum image, in ascending slot order. Built
    with ``r_list = R + skin`` they stay valid for every step until the
    particles have moved ``skin / 2`` each. Walking ``i`` upwards and adding
    each pair that passes ``d <= R`` to both ends adds the neighbours of every
    particle in ascending slot order whatever the list radius, which makes the
    results independent of when the lists were built.

Unsigned indices
    The lists are stored as ``uint64`` offsets and ``uint32`` slots, and the
    pair loops index with unsigned integers: Numba then emits no
    negative-index wraparound per array access, which otherwise costs about
    as much as the pair arithmetic itself (measured: the neighbour sums take
    40% less time).

Minimum image
    ``dx = x[j] - x[i]`` folded once into [-L/2, L/2] (:func:`min_image`);
    the same expression everywhere, so "j is a neighbour of i" is decided
    identically wherever it is asked.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

MAX_RANGES = 6  # 3 rows x at most 2 slices


def grid_size(L: float, r_list: float) -> int:
    """Cells per side for a list radius: ``floor(L / r_list)``, or 1 when that is below 3."""
    nc = math.floor(L / r_list)
    return nc if nc >= 3 else 1


@njit(cache=True, inline="always")
def cell_of(x, y, inv_h, nc):
    """Cell index ``cy * nc + cx`` of a position in [0, L)^2 (``inv_h = nc / L``)."""
    cx = int(x * inv_h)
    cy = int(y * inv_h)
    if cx >= nc:
        cx = nc - 1
    if cy >= nc:
        cy = nc - 1
    return cy * nc + cx


@njit(cache=True, inline="always")
def min_image(d, L, half_L):
    """Fold a coordinate difference of two positions in [0, L) into [-L/2, L/2].

    Written as two selects rather than branches so that inlined pair loops
    stay branch-free.
    """
    d = d - L if d > half_L else d
    return d + L if d < -half_L else d


@njit(cache=True)
def stencil_slices(q, nc, cell_start, lo, hi):
    """Slot slices of the 3 x 3 stencil of cell ``q``, sorted by first slot.

    Fills ``lo[r] .. hi[r]`` (half-open) and returns the number of slices.
    With a single cell (``nc == 1``) the stencil is every particle.
    """
    if nc == 1:
        lo[0] = cell_start[0]
        hi[0] = cell_start[1]
        return 1
    cx = q % nc
    cy = q // nc
    n = 0
    for dy in range(-1, 2):
        ry = cy + dy
        if ry < 0:
            ry += nc
        elif ry >= nc:
            ry -= nc
        base = ry * nc
        if cx == 0:
            lo[n] = cell_start[base]
            hi[n] = cell_start[base + 2]
            lo[n + 1] = cell_start[base + nc - 1]
            hi[n + 1] = cell_start[base + nc]
            n += 2
        elif cx == nc - 1:
            lo[n] = cell_start[base + nc - 2]
            hi[n] = cell_start[base + nc]
            lo[n + 1] = cell_start[base]
            hi[n + 1] = cell_start[base + 1]
            n += 2
        else:
            lo[n] = cell_start[base + cx - 1]
            hi[n] = cell_start[base + cx + 2]
            n += 1
    # insertion sort by first slot (slices are disjoint)
    for a in range(1, n):
        vlo = lo[a]
        vhi = hi[a]
        b = a - 1
        while b >= 0 and lo[b] > vlo:
            lo[b + 1] = lo[b]
            hi[b + 1] = hi[b]
            b -= 1
        lo[b + 1] = vlo
        hi[b + 1] = vhi
    return n


@njit(cache=True)
def sort_into_cells(x, y, c, s, ids, L, nc, cell_start):
    """Stable counting sort of the particle arrays into cell order, in place.

    Fills ``cell_start`` (int64[nc * nc + 1]) and returns ``order`` (uint64)
    with ``new[k] = old[order[k]]``.
    """
    n = x.shape[0]
    inv_h = nc / L
    ncell = nc * nc
    cells = np.empty(n, np.uint64)
    count = np.zeros(ncell + 1, np.int64)
    for i in range(n):
        q = cell_of(x[i], y[i], inv_h, nc)
        cells[i] = q
        count[q + 1] += 1
    for q in range(ncell):
        count[q + 1] += count[q]
    for q in range(ncell + 1):
        cell_start[q] = count[q]
    order = np.empty(n, np.uint64)
    for i in range(n):
        q = cells[i]
        order[count[q]] = i
        count[q] += 1
    tmp = np.empty(n, np.float64)
    for arr in (x, y, c, s):
        for k in range(n):
            tmp[k] = arr[order[k]]
        arr[:] = tmp
    tmp_i = np.empty(n, np.int64)
    for k in range(n):
        tmp_i[k] = ids[order[k]]
    ids[:] = tmp_i
    return order


@njit(cache=True)
def build_verlet(x, y, L, nc, cell_start, r_list, nb_start, nb, interior, margin):
    """Fill half Verlet lists (``j > i`` only) of radius ``r_list`` from a cell list.

    ``nb_start`` is uint64[N + 1] and ``nb`` uint32 (see "Unsigned indices").

    ``cell_start`` may be stale by less than ``(cell side - r_list) / 2`` per
    particle. ``interior[i]`` is set to 1 where ``i`` lies at least ``margin``
    from every box edge: with ``margin >= r_list + 2 skin`` no pair of its list
    can need the minimum image before the next rebuild. Returns the number of
    entries, or ``-needed`` (an upper bound of the capacity required) when
    ``nb`` is too small; then the lists are invalid.
    """
    n = x.shape[0]
    half_L = 0.5 * L
    r2 = r_list * r_list
    cap = nb.shape[0]
    one = np.uint64(1)
    zero = np.uint64(0)
    lo = np.empty(MAX_RANGES, np.int64)
    hi = np.empty(MAX_RANGES, np.int64)
    pos = np.int64(0)
    overflow = False
    for q in range(nc * nc):
        a0 = cell_start[q]
        a1 = cell_start[q + 1]
        if a0 == a1:
            continue
        nr = stencil_slices(q, nc, cell_start, lo, hi)
        width = 0
        for r in range(nr):
            width += hi[r] - lo[r]
        for i in range(a0, a1):
            nb_start[i] = pos
            if pos + width > cap:
                overflow = True
                pos += width
                continue
            xi = x[i]
            yi = y[i]
            inner = margin <= xi <= L - margin and margin <= yi <= L - margin
            interior[i] = 1 if inner else 0
            upos = np.uint64(pos)
            for r in range(nr):
                for j in range(np.uint64(max(lo[r], i + 1)), np.uint64(hi[r])):
                    dx = min_image(x[j] - xi, L, half_L)
                    dy = min_image(y[j] - yi, L, half_L)
                    nb[upos] = j
                    upos += one if dx * dx + dy * dy <= r2 else zero
            pos = np.int64(upos)
    nb_start[n] = pos
    if overflow:
        return -pos
    return pos
