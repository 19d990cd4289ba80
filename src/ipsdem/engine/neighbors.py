"""Neighbour search: a cell list with a Verlet skin, and contact history carried by pair key.

The list is a half list: each pair appears once, in the row of its owner (its
first member ``pi``), rows in compressed-row form (``row_ptr``), each row sorted
by partner index.  A pair is listed when its centres are closer than
``r_i + r_j + skin``; the list stays valid until some particle has moved more
than half the skin.  Periodic pairs use the minimum image, so a pair has one
key whichever image it is seen through; this needs box lengths of at least
twice the largest cut-off, which the configuration checks.

Each particle also has the list of pairs in which it is the partner
(``col_ptr``, ``col_pair``: the transposed index, ascending within each
particle).  The step computes every pair on its own, then sums each
particle's forces over its row and then over its partner pairs, a gather
with no writes shared between particles (derived): the parallel loop needs
no atomic writes, and every particle's forces are added in an order fixed
by the list alone, the same bit for bit for any number of threads.

Two lists, one inside the other (a two-level Verlet list, derived).  The
step computes every pair it is given in full, so a pair that is listed but
apart costs as much as a contact; in a dense packing a third of the pairs
within the skin are apart.  :func:`build_pairs` lists the pairs within the
skin (the outer list); :func:`inner_pairs` picks from it those closer than
``r_i + r_j + margin`` with ``margin`` below the skin, and those with contact
history, and the step is given only these.  While no particle has moved more
than ``margin / 2`` since the inner list was picked, a pair left out cannot
touch: its centres were at least ``r_i + r_j + margin`` apart.  The outer list
stays valid while no particle has moved more than ``skin / 2`` since it was
built; an inner list is picked again from it only while every particle's
displacement since then is at most ``(skin - margin) / 2``
(:func:`outer_list_holds`), so that it covers the next inner period too.  A
pair left out is apart, with zero history and zero force, so the step gives
the same forces, summed in the same order, as with the outer list.  The outer
list is rebuilt once a displacement passes ``(skin - margin) / 2`` at a pick,
earlier than one list alone would be.  Rows are sorted, so that changes
nothing until the spheres are re-sorted at a rebuild (systems of
``stepping.SORT_MIN_PARTICLES`` and more): from then on they are stored, and their
forces summed, in another order than with one list, and the results differ
from one list's by rounding, which a granular run amplifies as it does any
change of summation order.
"""

import math

import numpy as np

from ipsdem.engine.jit import njit, prange
from ipsdem.engine.params import LATERAL, LATERAL_PERIODIC, LX, LY, RCYL
from ipsdem.engine.space import minimum_image


@njit(cache=True)
def _grid(x, r, box, skin):
    periodic = int(box[LATERAL]) == LATERAL_PERIODIC
    cs = 2.0 * r.max() + skin
    if periodic:
        lo0, lo1 = 0.0, 0.0
        ext0, ext1 = box[LX], box[LY]
    else:
        lo0, lo1 = -box[RCYL], -box[RCYL]
        ext0, ext1 = 2.0 * box[RCYL], 2.0 * box[RCYL]
    lo2 = x[:, 2].min()
    ext2 = x[:, 2].max() - lo2
    nc0 = max(1, int(ext0 / cs))
    nc1 = max(1, int(ext1 / cs))
    nc2 = max(1, int(ext2 / cs))
    # a few spheres far apart in z must not make the grid huge: at most ~8 cells a sphere
    nc2 = min(nc2, max(1, (8 * x.shape[0]) // (nc0 * nc1)))
    lo = np.array([lo0, lo1, lo2])
    size = np.array([ext0 / nc0, ext1 / nc1, max(ext2 / nc2, cs)])
    nc = np.array([nc0, nc1, nc2])
    return periodic, lo, size, nc


@njit(cache=True)
def _cell_of(x, lo, size, nc, periodic):
    n = x.shape[0]
    cell = np.empty((n, 3), dtype=np.int64)
    for i in range(n):
        for d in range(3):
            c = int(math.floor((x[i, d] - lo[d]) / size[d]))
            if periodic and d < 2:
                c = c % nc[d]
            elif c < 0:
                c = 0
            elif c >= nc[d]:
                c = nc[d] - 1
            cell[i, d] = c
    return cell


@njit(cache=True, inline="always")
def _neighbour_cells(c, n, wraps):
    """The distinct cells c-1, c, c+1 along one axis (wrapped or clipped)."""
    out = np.empty(3, dtype=np.int64)
    k = 0
    for off in (-1, 0, 1):
        q = c + off
        if wraps:
            q = q % n
        elif q < 0 or q >= n:
            continue
        dup = False
        for m in range(k):
            if out[m] == q:
                dup = True
        if not dup:
            out[k] = q
            k += 1
    return out[:k]


@njit(cache=True, inline="always")
def _within(x, r, i, j, periodic, lx, ly, skin):
    d0 = x[i, 0] - x[j, 0]
    d1 = x[i, 1] - x[j, 1]
    d2 = x[i, 2] - x[j, 2]
    if periodic:
        d0 = minimum_image(d0, lx)
        d1 = minimum_image(d1, ly)
    cut = r[i] + r[j] + skin
    return d0 * d0 + d1 * d1 + d2 * d2 < cut * cut


@njit(cache=True, parallel=True)
def _scan(x, r, box, skin, cell, start, order, nc, periodic, row_ptr, out_j, fill):
    """Count (fill=False) or write (fill=True) the partners of every particle i in
    the pairs it owns (those with a higher index)."""
    n = x.shape[0]
    lx = box[LX]
    ly = box[LY]
    counts = np.zeros(n, dtype=np.int64)
    for i in prange(n):
        c0 = _neighbour_cells(cell[i, 0], nc[0], periodic)
        c1 = _neighbour_cells(cell[i, 1], nc[1], periodic)
        c2 = _neighbour_cells(cell[i, 2], nc[2], False)
        k = 0
        base = row_ptr[i] if fill else 0
        for a in c0:
            for b in c1:
                for c in c2:
                    q = (a * nc[1] + b) * nc[2] + c
                    for s in range(start[q], start[q + 1]):
                        j = order[s]
                        if j > i and _within(
                                x, r, i, j, periodic, lx, ly, skin):
                            if fill:
                                out_j[base + k] = j
                            k += 1
        counts[i] = k
        if fill:  # insertion sort of the row: keys then come out sorted
            for u in range(base + 1, base + k):
                v = out_j[u]
                w = u - 1
                while w >= base and out_j[w] > v:
                    out_j[w + 1] = out_j[w]
                    w -= 1
                out_j[w + 1] = v
    return counts


@njit(cache=True)
def _starts(key, nbucket):
    """Where each bucket of ``key`` (in ``[0, nbucket)``) starts once the indices are sorted
    by it (``nbucket + 1`` offsets, the last the count)."""
    start = np.zeros(nbucket + 1, dtype=np.int64)
    for i in range(key.shape[0]):
        start[key[i] + 1] += 1
    for q in range(nbucket):
        start[q + 1] += start[q]
    return start


@njit(cache=True)
def _bucket(key, nbucket):
    """Counting sort of the indices by ``key`` (in ``[0, nbucket)``): the start of each
    bucket and the indices bucket by bucket, ascending within each."""
    start = _starts(key, nbucket)
    members = np.empty(key.shape[0], dtype=np.int64)
    slot = start[:-1].copy()
    for i in range(key.shape[0]):
        members[slot[key[i]]] = i
        slot[key[i]] += 1
    return start, members


@njit(cache=True)
def build_pairs(x, r, box, skin):
    """Half neighbour list of all pairs closer than ``r_i + r_j + skin``, and its transpose.

    Returns ``(pi, pj, row_ptr, col_ptr, col_pair)``: pair members (int64;
    ``pi`` the owner, the lower index, rows in particle order, each sorted by
    ``pj``), the row pointer of each owner, and the pairs in which each
    particle is the partner (``col_pair[col_ptr[i]:col_ptr[i + 1]]``, ascending).
    """
    n = x.shape[0]
    periodic, lo, size, nc = _grid(x, r, box, skin)
    cell = _cell_of(x, lo, size, nc, periodic)
    ncell = nc[0] * nc[1] * nc[2]
    flat = (cell[:, 0] * nc[1] + cell[:, 1]) * nc[2] + cell[:, 2]
    start, order = _bucket(flat, ncell)
    row_ptr = np.zeros(n + 1, dtype=np.int64)
    dummy = np.empty(0, dtype=np.int64)
    counts = _scan(x, r, box, skin, cell, start, order, nc, periodic, row_ptr, dummy, False)
    for i in range(n):
        row_ptr[i + 1] = row_ptr[i] + counts[i]
    npair = row_ptr[n]
    pj = np.empty(npair, dtype=np.int64)
    _scan(x, r, box, skin, cell, start, order, nc, periodic, row_ptr, pj, True)
    pi = np.empty(npair, dtype=np.int64)
    for i in range(n):
        for k in range(row_ptr[i], row_ptr[i + 1]):
            pi[k] = i
    col_ptr, col_pair = _bucket(pj, n)
    return pi, pj, row_ptr, col_ptr, col_pair


#: the inner list's margin as a fraction of the skin, unless the configuration sets it
#: (``run.list_margin``): on the dense benchmark packing it keeps 75 % of the outer list's
#: pairs where only the touching 68 % must be kept, and a smaller one picks more often
#: than it saves (the pair counts and the cost of a pick: ``benchmarks/archive.md``)
MARGIN_OF_SKIN = 0.1


@njit(cache=True, inline="always")
def trigger_distance(skin, margin):
    """The displacement after which the pairs the step is given must be picked again: the
    inner list's margin if it is set and below the skin, else the skin (one list)."""
    if 0.0 < margin < skin:
        return margin
    return skin


@njit(cache=True, parallel=True)
def _near(x, r, periodic, lx, ly, opi, opj, margin, keep):
    near = np.empty(opi.shape[0], dtype=np.bool_)
    for k in prange(opi.shape[0]):
        near[k] = keep[k] or _within(x, r, opi[k], opj[k], periodic, lx, ly, margin)
    return near


@njit(cache=True)
def inner_pairs(x, r, box, opi, opj, margin, keep):
    """The pairs of the outer list ``opi``, ``opj`` closer than ``r_i + r_j + margin``, or
    with ``keep`` set (those with contact history), in the outer list's order.

    Returns ``(sel, pi, pj, row_ptr, col_ptr, col_pair)``: the index of each picked pair in
    the outer list, then the picked list in the form of :func:`build_pairs`.
    """
    n = x.shape[0]
    periodic = int(box[LATERAL]) == LATERAL_PERIODIC
    near = _near(x, r, periodic, box[LX], box[LY], opi, opj, margin, keep)
    sel = np.flatnonzero(near)
    pi = opi[sel]
    pj = opj[sel]
    row_ptr = _starts(pi, n)  # the owners are in order: their buckets are the rows
    col_ptr, col_pair = _bucket(pj, n)
    return sel, pi, pj, row_ptr, col_ptr, col_pair


@njit(cache=True, parallel=True)
def outer_list_holds(odisp, skin, margin):
    """Whether the outer list covers one more inner period: every particle's displacement
    since it was built at most ``(skin - margin) / 2`` (see the module's notes)."""
    lim = 0.5 * (skin - margin)
    lim2 = lim * lim
    worst = 0.0
    for i in prange(odisp.shape[0]):
        worst = max(worst, odisp[i, 0] ** 2 + odisp[i, 1] ** 2 + odisp[i, 2] ** 2)
    return worst <= lim2


@njit(cache=True)
def canonical_keys(pi, pj, ids, n):
    """History keys of listed pairs by particle identity: ``min(id) * N + max(id)``.

    Also returns the sign of each pair's orientation relative to the
    canonical one (``+1`` when ``ids[pi] < ids[pj]``): the tangential spring
    of a pair flips sign when the pair is stored the other way round.
    """
    npair = pi.shape[0]
    keys = np.empty(npair, dtype=np.int64)
    sign = np.empty(npair)
    for k in range(npair):
        a = ids[pi[k]]
        b = ids[pj[k]]
        if a < b:
            keys[k] = a * n + b
            sign[k] = 1.0
        else:
            keys[k] = b * n + a
            sign[k] = -1.0
    return keys, sign


@njit(cache=True, parallel=True)
def carry_history(old_keys, old_s, old_delta, pi, pj, ids, n):
    """Contact history of a new list, looked up by pair key in the old one.

    ``old_keys`` (sorted) are canonical keys (see :func:`canonical_keys`) and
    ``old_s`` the tangential springs in canonical orientation.  Pairs new to
    the list start with zero history.  The springs come back as (P, 3) stored
    column by column, the layout the step reads.
    """
    npair = pi.shape[0]
    s = np.zeros((3, npair))
    delta = np.zeros(npair)
    nold = old_keys.shape[0]
    for k in prange(npair):
        a = ids[pi[k]]
        b = ids[pj[k]]
        key = a * n + b if a < b else b * n + a
        flip = 1.0 if a < b else -1.0
        q = np.searchsorted(old_keys, key)
        if q < nold and old_keys[q] == key:
            s[0, k] = flip * old_s[q, 0]
            s[1, k] = flip * old_s[q, 1]
            s[2, k] = flip * old_s[q, 2]
            delta[k] = old_delta[q]
    return s.T, delta


@njit(cache=True)
def spatial_order(x, r, box, skin):
    """A permutation of the particles in cell order (the neighbour grid's cells,
    x slowest, z fastest), so that neighbours in space are near in memory."""
    periodic, lo, size, nc = _grid(x, r, box, skin)
    cell = _cell_of(x, lo, size, nc, periodic)
    flat = (cell[:, 0] * nc[1] + cell[:, 1]) * nc[2] + cell[:, 2]
    return np.argsort(flat, kind="mergesort")


def brute_force_pairs(x, r, box, skin):
    """All pairs closer than ``r_i + r_j + skin`` by direct comparison (for tests)."""
    x = np.asarray(x)
    d = x[:, None, :] - x[None, :, :]
    if int(box[LATERAL]) == LATERAL_PERIODIC:
        for axis, length in ((0, box[LX]), (1, box[LY])):
            d[..., axis] -= length * np.floor(d[..., axis] / length + 0.5)
    dist2 = (d**2).sum(-1)
    cut = r[:, None] + r[None, :] + skin
    i, j = np.nonzero(np.triu(dist2 < cut**2, k=1))
    return i.astype(np.int64), j.astype(np.int64)
