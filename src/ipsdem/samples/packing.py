"""Random loose packings: non-overlapping spheres placed at random in a laterally bounded region.

:func:`random_packing` performs random sequential addition.  The spheres go
in largest first; each draws trial centres uniformly from the positions that
keep it inside the region, and takes the first one that overlaps no sphere
placed before it.  The region is either a laterally periodic box of
``size = (Lx, Ly)`` (centres in ``[0, Lx) x [0, Ly)``, overlaps through the
minimum image) or the inside of a vertical cylinder of ``radius`` R about the
z axis (every sphere wholly inside, ``sqrt(x^2 + y^2) + r <= R``).  Vertically
it runs from ``bottom`` to a ``top`` chosen so that the spheres fill the
fraction ``solid_fraction`` of it; random sequential addition jams near a
solid fraction of 0.38 for equal spheres, so requests well below that (0.1 to
0.3) place quickly.

The overlap check uses a uniform cell grid in which every placed sphere is
entered in all the cells its bounding box touches.  A trial sphere then only
needs the cells its own bounding box touches, whatever the size ratio, so
small cells suit polydisperse packings (size ratios of 10 and more) as well
as monodisperse ones.  Trial positions come from the caller's NumPy
generator, drawn in blocks and consumed by the compiled kernel, so a packing
is reproducible from the generator's seed.
"""

from __future__ import annotations

import math

import numpy as np

from ipsdem.engine.jit import njit
from ipsdem.engine.space import minimum_image

# kernel status codes
_DONE = 0
_NEED_RANDOMS = 1
_FAILED = 2

# a pair counts as overlapping below (1 + _GAP) (r_i + r_j), and a sphere as
# outside below a margin of _EDGE (relative to the region's size), so that the
# spheres returned are apart and inside also after the round-off of whoever checks
_GAP = 1e-12
_EDGE = 4e-16

DEFAULT_MAX_ATTEMPTS = 100_000


@njit(cache=True, inline="always")
def _axis_range(c, rad, lo, width, nc, wraps):
    """First cell and count of cells along one axis touched by ``[c - rad, c + rad]``.

    The cell of a coordinate is ``floor((c - lo) / width)`` (definition);
    along a periodic axis the count is at most ``nc`` and the cells wrap,
    elsewhere the range is clipped to ``[0, nc)``.
    """
    a = int(math.floor((c - rad - lo) / width))
    b = int(math.floor((c + rad - lo) / width))
    if wraps:
        cnt = b - a + 1
        if cnt >= nc:
            return 0, nc
        return a % nc, cnt
    if a < 0:
        a = 0
    if b > nc - 1:
        b = nc - 1
    return a, max(b - a + 1, 0)


@njit(cache=True)
def _place(r, x, k, attempts, u, used, head, nxt, who, nent, geo, nc, max_attempts):
    """Place the spheres ``k, k+1, ...`` of ``r`` (sorted, largest first) into ``x``.

    ``u`` holds uniform random numbers, consumed three per trial from ``used``;
    the cell lists ``head`` / ``nxt`` / ``who`` (``nent`` entries) persist
    between calls.  ``geo`` = (periodic, Lx, Ly, R, bottom, top, cell width
    x, y, z, grid origin x, y, z).  Returns ``(status, k, attempts, used,
    nent)``: status 0 all placed, 1 out of random numbers (call again with
    more; ``attempts`` is the count for the current sphere so far), 2 sphere
    ``k`` not placed within ``max_attempts`` trials.
    """
    n = r.shape[0]
    periodic = geo[0] != 0.0
    lx, ly, rcyl = geo[1], geo[2], geo[3]
    bottom, top = geo[4], geo[5]
    w0, w1, w2 = geo[6], geo[7], geo[8]
    o0, o1, o2 = geo[9], geo[10], geo[11]
    nc0, nc1, nc2 = nc[0], nc[1], nc[2]
    height = top - bottom
    edge_z = _EDGE * max(abs(bottom), abs(top), height)
    edge_r = _EDGE * rcyl
    nu = u.shape[0]
    while k < n:
        ri = r[k]
        pad = 1e-9 * ri  # bounding boxes a little larger than the spheres: round-off in the cells
        placed = False
        while attempts < max_attempts:
            if used + 3 > nu:
                return _NEED_RANDOMS, k, attempts, used, nent
            u0 = u[used]
            u1 = u[used + 1]
            u2 = u[used + 2]
            used += 3
            attempts += 1
            # trial centre: uniform over the positions that keep the sphere in the region
            if periodic:
                # x = u Lx, y = u' Ly (definition of a uniform position in the cell)
                px = u0 * lx
                py = u1 * ly
                if px >= lx:
                    px = 0.0
                if py >= ly:
                    py = 0.0
            else:
                # uniform in the disc of radius R - r:
                # rho = (R - r) sqrt(u), phi = 2 pi u' (derived: area element rho d rho d phi)
                rho = (rcyl - ri) * math.sqrt(u0)
                phi = 2.0 * math.pi * u1
                px = rho * math.cos(phi)
                py = rho * math.sin(phi)
                if math.sqrt(px * px + py * py) + ri > rcyl - edge_r:
                    continue
            # z uniform on [bottom + r, top - r] (definition)
            pz = bottom + ri + u2 * (height - 2.0 * ri)
            if pz - ri < bottom + edge_z or pz + ri > top - edge_z:
                continue
            a0, n0 = _axis_range(px, ri + pad, o0, w0, nc0, periodic)
            a1, n1 = _axis_range(py, ri + pad, o1, w1, nc1, periodic)
            a2, n2 = _axis_range(pz, ri + pad, o2, w2, nc2, False)
            hit = False
            for s0 in range(n0):
                c0 = (a0 + s0) % nc0
                for s1 in range(n1):
                    c1 = (a1 + s1) % nc1
                    for s2 in range(n2):
                        q = (c0 * nc1 + c1) * nc2 + a2 + s2
                        e = head[q]
                        while e >= 0:
                            j = who[e]
                            d0 = px - x[j, 0]
                            d1 = py - x[j, 1]
                            d2 = pz - x[j, 2]
                            if periodic:
                                d0 = minimum_image(d0, lx)
                                d1 = minimum_image(d1, ly)
                            cut = (ri + r[j]) * (1.0 + _GAP)
                            if d0 * d0 + d1 * d1 + d2 * d2 < cut * cut:
                                hit = True
                                break
                            e = nxt[e]
                        if hit:
                            break
                    if hit:
                        break
                if hit:
                    break
            if hit:
                continue
            x[k, 0] = px
            x[k, 1] = py
            x[k, 2] = pz
            for s0 in range(n0):
                c0 = (a0 + s0) % nc0
                for s1 in range(n1):
                    c1 = (a1 + s1) % nc1
                    for s2 in range(n2):
                        q = (c0 * nc1 + c1) * nc2 + a2 + s2
                        who[nent] = k
                        nxt[nent] = head[q]
                        head[q] = nent
                        nent += 1
            placed = True
            break
        if not placed:
            return _FAILED, k, attempts, used, nent
        k += 1
        attempts = 0
    return _DONE, k, attempts, used, nent


def _check_radii(r) -> np.ndarray:
    r = np.asarray(r, dtype=np.float64)
    if r.ndim != 1 or r.size == 0:
        raise ValueError(f"r must be a non-empty 1-D array of radii (got shape {r.shape})")
    if not np.all(np.isfinite(r)) or not np.all(r > 0.0):
        raise ValueError("every radius must be finite and > 0")
    return r


def random_packing(r, lateral: str, size=None, radius: float | None = None,
                   bottom: float = 0.0, solid_fraction: float = 0.1, rng=None,
                   max_attempts: int = DEFAULT_MAX_ATTEMPTS):
    """Random non-overlapping positions for spheres of radii ``r``.

    Parameters
    ----------
    r : array (N,)
        Sphere radii (> 0).  The positions come back in the same order.
    lateral : "periodic" or "cylinder"
        Laterally periodic box of ``size = (Lx, Ly)`` (centres in ``[0, Lx) x
        [0, Ly)``; each length at least twice the largest diameter), or a rigid
        vertical cylinder of ``radius`` R about the z axis.
    bottom : float
        The lowest point of the region; every sphere has ``z - r >= bottom``.
    solid_fraction : float in (0, 1)
        Sum of the sphere volumes over the volume of the region, which fixes
        its height.
    rng : numpy Generator or int seed
        Source of the trial positions; the same seed gives the same packing.
    max_attempts : int
        Trials allowed per sphere before giving up with a ValueError.

    Returns
    -------
    x : array (N, 3)
        Sphere centres, apart (``|x_i - x_j| >= r_i + r_j``, minimum image
        when periodic) and inside the region.
    top : float
        The top of the region, ``bottom + sum(4/3 pi r^3) / (A solid_fraction)``
        with ``A = Lx Ly`` or ``pi R^2``; every sphere has ``z + r <= top``.
    """
    r = _check_radii(r)
    n = r.size
    solid_fraction = float(solid_fraction)
    if not 0.0 < solid_fraction < 1.0:
        raise ValueError(f"solid_fraction must be in (0, 1) (got {solid_fraction!r})")
    max_attempts = int(max_attempts)
    if max_attempts < 1:
        raise ValueError(f"max_attempts must be >= 1 (got {max_attempts})")
    bottom = float(bottom)
    if not math.isfinite(bottom):
        raise ValueError(f"bottom must be finite (got {bottom!r})")
    r_max = float(r.max())
    r_min = float(r.min())

    if lateral == "periodic":
        if radius is not None:
            raise ValueError("radius applies to lateral='cylinder'; a periodic box takes size")
        if size is None:
            raise ValueError("a periodic box needs size = (Lx, Ly)")
        if len(size) != 2:
            raise ValueError(f"size must be (Lx, Ly) (got {size!r})")
        lx, ly = (float(v) for v in size)
        for axis, length in (("x", lx), ("y", ly)):
            if not math.isfinite(length) or length < 4.0 * r_max:
                raise ValueError(
                    f"size: the {axis} length {length!r} is below twice the largest diameter "
                    f"4 r_max = {4.0 * r_max:.6g}; a periodic box must be at least that wide")
        # A = Lx Ly (definition)
        area = lx * ly
        rcyl = 0.0
        origin = (0.0, 0.0)
        extent = (lx, ly)
    elif lateral == "cylinder":
        if size is not None:
            raise ValueError("size applies to lateral='periodic'; a cylinder takes radius")
        if radius is None:
            raise ValueError("a cylinder needs radius R")
        rcyl = float(radius)
        if not math.isfinite(rcyl) or rcyl <= r_max:
            raise ValueError(f"radius: the cylinder radius {rcyl!r} must exceed the largest "
                             f"sphere radius {r_max:.6g}")
        lx = ly = 0.0
        # A = pi R^2 (definition)
        area = math.pi * rcyl**2
        origin = (-rcyl, -rcyl)
        extent = (2.0 * rcyl, 2.0 * rcyl)
    else:
        raise ValueError(f"lateral must be 'periodic' or 'cylinder' (got {lateral!r})")

    solid = float(np.sum(4.0 / 3.0 * math.pi * r**3))  # sphere volumes 4/3 pi r^3 (definition)
    # H = V_s / (A phi), so that V_s / (A H) = phi (definition of the solid fraction)
    height = solid / (area * solid_fraction)
    top = bottom + height
    if top - bottom < 2.0 * r_max * (1.0 + 1e-9):
        raise ValueError(
            f"the region would be {top - bottom:.6g} high, less than the largest diameter "
            f"{2.0 * r_max:.6g}; lower solid_fraction (now {solid_fraction}) or make the "
            "region narrower")

    # cells: no smaller than the smallest diameter, and no more than ~4 cells per sphere
    volume = area * height if lateral == "periodic" else (2.0 * rcyl) ** 2 * height
    cell = max(2.0 * r_min, (volume / (4.0 * n)) ** (1.0 / 3.0))
    nc = np.array([max(1, int(extent[0] / cell)), max(1, int(extent[1] / cell)),
                   max(1, int(height / cell))], dtype=np.int64)
    width = np.array([extent[0] / nc[0], extent[1] / nc[1], height / nc[2]])
    geo = np.array([1.0 if lateral == "periodic" else 0.0, lx, ly, rcyl, bottom, top,
                    width[0], width[1], width[2], origin[0], origin[1], bottom])

    # capacity of the cell lists: the most cells any sphere's bounding box can touch
    span = np.minimum(nc[None, :], np.floor(2.0 * r[:, None] * (1.0 + 1e-8) / width[None, :])
                      .astype(np.int64) + 2)
    capacity = int(np.prod(span, axis=1).sum())
    head = np.full(int(nc.prod()), -1, dtype=np.int64)
    nxt = np.empty(capacity, dtype=np.int64)
    who = np.empty(capacity, dtype=np.int64)

    rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    order = np.argsort(-r, kind="stable")
    rs = np.ascontiguousarray(r[order])
    xs = np.empty((n, 3))
    block = 3 * (4 * n + 1024)
    k = attempts = nent = 0
    while True:
        u = rng.random(block)
        status, k, attempts, _, nent = _place(rs, xs, k, attempts, u, 0, head, nxt, who, nent,
                                              geo, nc, max_attempts)
        if status == _DONE:
            break
        if status == _FAILED:
            raise ValueError(
                f"random_packing placed {k} of {n} spheres: sphere {k + 1} (radius "
                f"{rs[k]:.6g}, placed in order of decreasing size) found no free position in "
                f"{max_attempts} attempts; lower solid_fraction (now {solid_fraction}) or "
                "raise max_attempts")
        block = min(2 * block, 3 * 2**22)
    x = np.empty_like(xs)
    x[order] = xs
    return x, top


__all__ = ["DEFAULT_MAX_ATTEMPTS", "random_packing"]
