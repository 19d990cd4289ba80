"""Neighbour list: the cell list against brute force, its index structure, history carry-over."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from ipsdem.engine import params as P
from ipsdem.engine.neighbors import brute_force_pairs, build_pairs, canonical_keys, carry_history
from ipsdem.model.parameters import Boundary, pack_box

from test_engine_physics import make_box, make_par

SETTINGS = settings(max_examples=50, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])


def lateral_box(boundary: Boundary) -> np.ndarray:
    """The box of ``boundary`` for the pair search, which does not read the planes: they lie
    far below and above every sphere here."""
    return pack_box(boundary, 1e6)


def pair_set(pi, pj):
    return set(zip(np.asarray(pi).tolist(), np.asarray(pj).tolist()))


def unordered(pi, pj):
    """Pairs as (smaller, larger) index: the list stores each by its owner first."""
    return pair_set(np.minimum(pi, pj), np.maximum(pi, pj))


def check_structure(n, box, skin, r, pi, pj, row_ptr, col_ptr, col_pair):
    """Half list in rows by owner (the lower index), each row sorted; the transposed
    index lists, for each particle, exactly the pairs it is the partner in, ascending."""
    npair = len(pi)
    for a in (pi, pj, row_ptr, col_ptr, col_pair):
        assert a.dtype == np.int64
    assert len(pj) == npair and len(row_ptr) == n + 1
    if npair:
        assert np.all(pi < pj), "a pair belongs to its lower index"
        assert pi.min() >= 0 and pj.max() < n
        keys = pi * n + pj
        assert np.all(np.diff(keys) > 0), "rows in particle order, each sorted by partner"
    # rows: pairs row_ptr[i]:row_ptr[i+1] are exactly those with pi == i
    assert row_ptr[0] == 0 and row_ptr[-1] == npair
    assert np.array_equal(np.diff(row_ptr), np.bincount(pi, minlength=n))
    # transposed index: every pair once, under its partner, ascending
    assert len(col_ptr) == n + 1 and col_ptr[0] == 0 and col_ptr[-1] == npair
    assert np.array_equal(np.sort(col_pair), np.arange(npair))
    for i in range(n):
        mine = col_pair[col_ptr[i]:col_ptr[i + 1]]
        assert np.all(np.diff(mine) > 0)
        assert np.array_equal(mine, np.flatnonzero(pj == i))


@st.composite
def periodic_configs(draw):
    """Polydisperse spheres (radii in [1, rmax], rmax <= 4) in a periodic box.

    Box lengths are at least twice the largest cut-off ``2 rmax + skin``, so
    the minimum image is unique.  Positions lie in ``[0, L)``; some are put on
    the box faces (0 and the largest float below L), some duplicated.  The z
    extent is arbitrary (flat to tall).
    """
    n = draw(st.integers(1, 200))
    seed = draw(st.integers(0, 2**32 - 1))
    rmax = draw(st.floats(1.0, 4.0))
    skin = draw(st.sampled_from([0.0, 0.05, 0.3, 1.0, 2.5]))
    fx = draw(st.floats(1.0, 3.0))
    fy = draw(st.floats(1.0, 3.0))
    z0 = draw(st.floats(-1e3, 1e3))
    height = draw(st.sampled_from([0.0, 1.0, 10.0, 40.0, 300.0]))
    n_edge = draw(st.integers(0, 5))
    n_dup = draw(st.integers(0, 3))
    rng = np.random.default_rng(seed)
    r = rng.uniform(1.0, rmax, n)
    cut = 2.0 * r.max() + skin
    lx = 2.0 * cut * fx
    ly = 2.0 * cut * fy
    x = np.column_stack([rng.uniform(0, lx, n), rng.uniform(0, ly, n),
                         z0 + rng.uniform(0, height, n)])
    for _ in range(n_edge):
        i = rng.integers(n)
        axis = rng.integers(2)
        length = (lx, ly)[axis]
        x[i, axis] = 0.0 if rng.uniform() < 0.5 else np.nextafter(length, 0.0)
    for _ in range(n_dup):
        if n > 1:
            i, j = rng.choice(n, 2, replace=False)
            x[j] = x[i]
    box = lateral_box(Boundary.periodic(lx, ly, -1e6))
    return x, r, box, skin


@st.composite
def cylinder_configs(draw):
    """Polydisperse spheres with centres inside a vertical cylinder about the z axis."""
    n = draw(st.integers(1, 200))
    seed = draw(st.integers(0, 2**32 - 1))
    rmax = draw(st.floats(1.0, 4.0))
    skin = draw(st.sampled_from([0.0, 0.05, 0.3, 1.0]))
    fr = draw(st.floats(0.1, 4.0))
    z0 = draw(st.floats(-1e3, 1e3))
    height = draw(st.sampled_from([0.0, 5.0, 30.0, 200.0]))
    rng = np.random.default_rng(seed)
    r = rng.uniform(1.0, rmax, n)
    rcyl = fr * (2.0 * r.max() + skin)  # from a single column of cells to several
    rad = rcyl * np.sqrt(rng.uniform(0, 1, n))
    ang = rng.uniform(0, 2 * math.pi, n)
    x = np.column_stack([rad * np.cos(ang), rad * np.sin(ang), z0 + rng.uniform(0, height, n)])
    box = lateral_box(Boundary.cylinder(rcyl, -1e6))
    box[P.LX] = 1.0  # stray lengths, which must be ignored: no periodicity with the cylinder
    box[P.LY] = 1.0
    return x, r, box, skin


def check_against_brute_force(x, r, box, skin):
    """The cell list holds exactly the pairs of the brute-force search, each once, in the
    list's structure (:func:`check_structure`)."""
    lst = build_pairs(x, r, box, skin)
    pi, pj = lst[:2]
    bi, bj = brute_force_pairs(x, r, box, skin)
    assert unordered(pi, pj) == pair_set(bi, bj)
    assert len(pi) == len(bi)  # no duplicates
    check_structure(len(r), box, skin, r, *lst)


@SETTINGS
@given(periodic_configs())
def test_periodic_pairs_match_brute_force(cfg):
    check_against_brute_force(*cfg)


@SETTINGS
@given(cylinder_configs())
def test_cylinder_pairs_match_brute_force(cfg):
    check_against_brute_force(*cfg)


def test_brute_force_reference_is_minimum_image():
    """The reference itself: a pair across the periodic face is found, one outside the cut is not."""
    box = lateral_box(Boundary.periodic(20.0, 20.0, -1e6))
    r = np.ones(3)
    x = np.array([[0.2, 5.0, 0.0], [19.0, 5.0, 0.0], [10.0, 5.0, 0.0]])
    assert pair_set(*brute_force_pairs(x, r, box, 0.1)) == {(0, 1)}  # distance 1.2 < 2.1
    assert unordered(*build_pairs(x, r, box, 0.1)[:2]) == {(0, 1)}
    box = lateral_box(Boundary.cylinder(20.0, -1e6))
    box[P.LX] = box[P.LY] = 20.0  # the periodic lengths left in: a cylinder ignores them
    assert pair_set(*brute_force_pairs(x, r, box, 0.1)) == set()  # distance 18.8 without images
    assert unordered(*build_pairs(x, r, box, 0.1)[:2]) == set()


def test_periodic_pairs_for_positions_outside_the_box():
    """The same periodic configuration written with other images must give the same pairs."""
    box = lateral_box(Boundary.periodic(20.0, 20.0, -1e6))
    r = np.ones(2)
    x = np.array([[2.5, 5.0, 0.0], [4.3, 5.0, 0.0]])  # touching: distance 1.8 < 2
    assert unordered(*build_pairs(x, r, box, 0.2)[:2]) == {(0, 1)}
    shifted = x.copy()
    shifted[0, 0] += 20.0  # the image of particle 0 one box length along +x
    assert pair_set(*brute_force_pairs(shifted, r, box, 0.2)) == {(0, 1)}
    assert unordered(*build_pairs(shifted, r, box, 0.2)[:2]) == {(0, 1)}


@st.composite
def history_cases(draw):
    """An old and a new half list over the same N, drawn from all pairs i < j."""
    n = draw(st.integers(2, 60))
    seed = draw(st.integers(0, 2**32 - 1))
    p_old = draw(st.floats(0.0, 1.0))
    p_new = draw(st.floats(0.0, 1.0))
    rng = np.random.default_rng(seed)
    ii, jj = np.triu_indices(n, 1)
    old = rng.uniform(size=len(ii)) < p_old
    new = rng.uniform(size=len(ii)) < p_new
    return n, ii[old], jj[old], ii[new], jj[new], rng


@SETTINGS
@given(history_cases())
def test_carry_history_follows_keys(case):
    n, oi, oj, ni, nj, rng = case
    old_keys = (oi * n + oj).astype(np.int64)  # sorted, as triu_indices gives row-major order
    old_s = rng.normal(size=(len(oi), 3))
    old_d = rng.uniform(size=len(oi))
    ids = np.arange(n, dtype=np.int64)
    s, d = carry_history(old_keys, old_s, old_d, ni.astype(np.int64), nj.astype(np.int64), ids, n)
    assert s.shape == (len(ni), 3) and d.shape == (len(ni),)
    lookup = {int(k): q for q, k in enumerate(old_keys)}
    for k in range(len(ni)):
        q = lookup.get(int(ni[k] * n + nj[k]))
        if q is None:  # new contact: no history
            assert np.all(s[k] == 0.0) and d[k] == 0.0
        else:  # surviving contact: its history, bit for bit
            assert np.array_equal(s[k], old_s[q]) and d[k] == old_d[q]


@SETTINGS
@given(history_cases())
def test_carry_history_follows_identity_and_orientation(case):
    """Particles stored in another order: history follows identities; springs flip sign
    when a pair is stored the other way round."""
    n, oi, oj, ni, nj, rng = case
    ids = rng.permutation(n).astype(np.int64)  # identity of the particle at each position
    old_s = rng.normal(size=(len(oi), 3))
    old_d = rng.uniform(size=len(oi))
    # the old list in canonical orientation, keyed by identity (here: positions = identities)
    old_keys = (oi * n + oj).astype(np.int64)
    # the new list: positions whose identities form the pairs (ni, nj) of identities
    where = np.argsort(ids)  # position of each identity
    a, b = where[ni], where[nj]
    pi, pj = np.minimum(a, b).astype(np.int64), np.maximum(a, b).astype(np.int64)
    s, d = carry_history(old_keys, old_s, old_d, pi, pj, ids, n)
    keys, sign = canonical_keys(pi, pj, ids, n)
    lookup = {int(k): q for q, k in enumerate(old_keys)}
    for k in range(len(pi)):
        q = lookup.get(int(keys[k]))
        if q is None:
            assert np.all(s[k] == 0.0) and d[k] == 0.0
        else:
            assert np.array_equal(s[k], sign[k] * old_s[q]) and d[k] == old_d[q]


@pytest.mark.parametrize("sort", [False, True], ids=["stored-order", "cell-sorted"])
def test_state_rebuild_carries_history_by_key(sort, monkeypatch):
    """End to end: stepping.rebuild keeps the history of pairs that stay listed."""
    from ipsdem.engine import stepping

    if sort:  # re-sort the particles in cell order at every rebuild
        monkeypatch.setattr(stepping, "SORT_MIN_PARTICLES", 0)

    # frictionless linear springs, one list (skin 0.5), no pressure solution; the state is
    # built and its lists rebuilt, no step taken (so neither the guards nor the time step act)
    par = make_par(skin=0.5)
    box = make_box(lx=30.0, ly=30.0)
    rng = np.random.default_rng(5)
    x = np.column_stack([rng.uniform(0, 30, 150), rng.uniform(0, 30, 150), rng.uniform(0, 6, 150)])
    stt = stepping.create(x, rng.uniform(1.0, 2.0, 150), 1000.0, par, box)
    p, lists = stt.particles, stt.lists
    assert len(lists.pi) > 20
    lists.hs = rng.normal(size=lists.hs.shape)
    lists.hd = rng.uniform(size=lists.hd.shape)
    keys, sign = canonical_keys(lists.pi, lists.pj, p.ids, p.n)
    before = {int(k): (sign[q] * lists.hs[q], lists.hd[q]) for q, k in enumerate(keys)}
    # move a third of the particles far away: some pairs vanish, others appear
    movers = rng.choice(150, 50, replace=False)
    p.x[movers, 0] = (p.x[movers, 0] + 13.7) % 30.0
    stepping.rebuild(stt)
    if sort:
        assert not np.array_equal(p.ids, np.arange(150))
    bi, bj = brute_force_pairs(p.x, p.r, box, par[P.SKIN])
    assert unordered(lists.pi, lists.pj) == pair_set(bi, bj)
    kept = 0
    keys, sign = canonical_keys(lists.pi, lists.pj, p.ids, p.n)
    for q, k in enumerate(keys):
        if int(k) in before:
            kept += 1
            assert np.array_equal(sign[q] * lists.hs[q], before[int(k)][0])
            assert lists.hd[q] == before[int(k)][1]
        else:
            assert np.all(lists.hs[q] == 0.0) and lists.hd[q] == 0.0
    assert 0 < kept < len(lists.pi)


# ---------------------------------------------------------------- periodic arithmetic of the step
@SETTINGS
@given(st.floats(1e-3, 1e3), st.floats(0.0, 1.0, exclude_max=True),
       st.floats(0.0, 1.0, exclude_max=True))
@example(1.0, 0.5, 0.0)  # ties at +-L/2: both give -L/2
@example(3.0, 0.25, 0.75)
def test_wrapped_image_equals_minimum_image_inside_the_box(length, a, b):
    """For two positions in ``[0, L)`` the branch form used by the force loop gives the
    minimum image exactly (bit for bit)."""
    from ipsdem.engine.space import minimum_image, wrapped_image

    d = a * length - b * length
    assert wrapped_image(d, length) == minimum_image(d, length)


@SETTINGS
@given(st.floats(1e-3, 1e3), st.floats(-1.0, 2.0))
def test_wrap_folds_into_the_box(length, u):
    """``wrap`` returns a position in ``[0, L)`` that differs from the input by a whole
    number of box lengths (to round-off), whether or not it took the fast path."""
    from ipsdem.engine.space import wrap

    x = u * length
    y = wrap(x, length)
    assert 0.0 <= y < length
    k = round((x - y) / length)
    assert abs(x - y - k * length) <= 4 * np.spacing(max(abs(x), length))
