"""Contact forces: the pair loop, the wall contacts and the per-particle sums.

Forces are computed in two passes so that every write has one owner and the
result does not depend on the number of threads:

1. :func:`pair_contact` (one call per listed pair): geometry, normal force on
   the elastic overlap, tangential spring and slider, growth of the dissolved
   overlap.  It stores the force on the first member and ``n x Ft`` (from
   which both torques follow) in per-pair arrays.
2. :func:`particle_forces` (one call per particle): the sum over the pairs
   of the particle in a fixed order, the wall contacts, gravity and the
   local damping.

The sign conventions: ``n`` points from ``j`` to ``i``.  Both spheres act at one
contact point, the centre of their intersection circle, at the branch lengths
``l_i = (d^2 + r_i^2 - r_j^2) / (2 d)`` and ``l_j = d - l_i`` from the centres
(derived).  The tangential force ``Ft`` acts on ``i`` at ``x_i - l_i n``, so that
the torque on ``i`` is ``-l_i n x Ft`` and on ``j`` (force ``-Ft`` at
``x_j + l_j n``) is ``-l_j n x Ft``; the couple of the pair then vanishes and
angular momentum is conserved.
"""

import math

from numba import njit

from ipsdem.contact import (
    lens_radius_sq,
    linear_normal_force,
    plane_radius_sq,
    pressure_solution_rate,
    tangential_spring,
)
from ipsdem.params import (
    DAMPING,
    GRAVITY,
    KN,
    KS,
    KWN,
    KWS,
    LATERAL,
    LATERAL_CYLINDER,
    LATERAL_PERIODIC,
    LX,
    LY,
    MU,
    MUW,
    PS_C,
    PS_LAW,
    PS_WALLS,
    PS_Z,
    RCYL,
    VTOP,
    WALL_BOTTOM,
    WALL_CYLINDER,
    WALL_TOP,
    ZBOT,
    ZTOP,
)
from ipsdem.space import minimum_image


@njit(cache=True, inline="always")
def pair_contact(k, x, v, w, r, pi, pj, hs, hd, pF, pC, pl, pfn, parea, par, box, dt):
    """Force of listed pair ``k``; updates its history in place.

    ``dt`` is the step over which the history advances (zero to evaluate
    forces without changing the state).  Pairs whose spheres do not
    intersect lose their history (paper section 3.1: the contact is gone).
    """
    i = pi[k]
    j = pj[k]
    d0 = x[i, 0] - x[j, 0]
    d1 = x[i, 1] - x[j, 1]
    d2 = x[i, 2] - x[j, 2]
    if int(box[LATERAL]) == LATERAL_PERIODIC:
        d0 = minimum_image(d0, box[LX])
        d1 = minimum_image(d1, box[LY])
    dist2 = d0 * d0 + d1 * d1 + d2 * d2
    ri = r[i]
    rj = r[j]
    rsum = ri + rj
    if dist2 >= rsum * rsum:
        hs[k, 0] = 0.0
        hs[k, 1] = 0.0
        hs[k, 2] = 0.0
        hd[k] = 0.0
        pF[k, 0] = 0.0
        pF[k, 1] = 0.0
        pF[k, 2] = 0.0
        pC[k, 0] = 0.0
        pC[k, 1] = 0.0
        pC[k, 2] = 0.0
        pl[k, 0] = 0.0
        pl[k, 1] = 0.0
        pfn[k] = 0.0
        parea[k] = 0.0
        return
    dist = math.sqrt(dist2)
    nx = d0 / dist
    ny = d1 / dist
    nz = d2 / dist
    overlap = rsum - dist
    fn = linear_normal_force(par[KN], overlap, hd[k])
    li = (dist2 + ri * ri - rj * rj) / (2.0 * dist)
    lj = dist - li
    # velocity of i's contact point relative to j's: v_i - v_j - (l_i w_i + l_j w_j) x n
    wr0 = li * w[i, 0] + lj * w[j, 0]
    wr1 = li * w[i, 1] + lj * w[j, 1]
    wr2 = li * w[i, 2] + lj * w[j, 2]
    vc0 = v[i, 0] - v[j, 0] - (wr1 * nz - wr2 * ny)
    vc1 = v[i, 1] - v[j, 1] - (wr2 * nx - wr0 * nz)
    vc2 = v[i, 2] - v[j, 2] - (wr0 * ny - wr1 * nx)
    vn = vc0 * nx + vc1 * ny + vc2 * nz
    s0, s1, s2, t0, t1, t2 = tangential_spring(
        hs[k, 0], hs[k, 1], hs[k, 2], nx, ny, nz,
        vc0 - vn * nx, vc1 - vn * ny, vc2 - vn * nz,
        dt, par[KS], par[MU] * fn,
    )
    hs[k, 0] = s0
    hs[k, 1] = s1
    hs[k, 2] = s2
    pF[k, 0] = fn * nx + t0
    pF[k, 1] = fn * ny + t1
    pF[k, 2] = fn * nz + t2
    pC[k, 0] = ny * t2 - nz * t1
    pC[k, 1] = nz * t0 - nx * t2
    pC[k, 2] = nx * t1 - ny * t0
    pl[k, 0] = li
    pl[k, 1] = lj
    pfn[k] = fn
    area = math.pi * lens_radius_sq(dist, ri, rj)
    parea[k] = area
    law = int(par[PS_LAW])
    if law != 0:
        hd[k] += pressure_solution_rate(law, par[PS_C], par[PS_Z], fn, area) * dt


@njit(cache=True, inline="always")
def _wall_contact(i, slot, h, nx, ny, nz, vwall_z, x, v, w, r, ws, wd, wfn, par, dt):
    """One sphere-wall contact: returns its force and torque on the sphere (6 values).

    ``h`` is the distance from the centre to the wall and ``n`` the wall's
    normal pointing into the sphere; the contact point lies on the wall, at
    the branch length ``h``.  Same laws as between spheres, with the wall's
    stiffness and friction (paper section 3.1).
    """
    overlap = r[i] - h
    arm = h
    if overlap <= 0.0:
        ws[i, slot, 0] = 0.0
        ws[i, slot, 1] = 0.0
        ws[i, slot, 2] = 0.0
        wd[i, slot] = 0.0
        wfn[i, slot] = 0.0
        return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    fn = linear_normal_force(par[KWN], overlap, wd[i, slot])
    vc0 = v[i, 0] - arm * (w[i, 1] * nz - w[i, 2] * ny)
    vc1 = v[i, 1] - arm * (w[i, 2] * nx - w[i, 0] * nz)
    vc2 = v[i, 2] - arm * (w[i, 0] * ny - w[i, 1] * nx) - vwall_z
    vn = vc0 * nx + vc1 * ny + vc2 * nz
    s0, s1, s2, t0, t1, t2 = tangential_spring(
        ws[i, slot, 0], ws[i, slot, 1], ws[i, slot, 2], nx, ny, nz,
        vc0 - vn * nx, vc1 - vn * ny, vc2 - vn * nz,
        dt, par[KWS], par[MUW] * fn,
    )
    ws[i, slot, 0] = s0
    ws[i, slot, 1] = s1
    ws[i, slot, 2] = s2
    wfn[i, slot] = fn
    law = int(par[PS_LAW])
    if law != 0 and par[PS_WALLS] != 0.0:
        area = math.pi * plane_radius_sq(r[i], h)
        wd[i, slot] += pressure_solution_rate(law, par[PS_C], par[PS_Z], fn, area) * dt
    return (fn * nx + t0, fn * ny + t1, fn * nz + t2,
            -arm * (ny * t2 - nz * t1), -arm * (nz * t0 - nx * t2), -arm * (nx * t1 - ny * t0))


@njit(cache=True, inline="always")
def _damp(f, vel, alpha):
    """Local non-viscous damping ``F - alpha |F| sign(v)`` (Cundall & Strack 1979; derived)."""
    if vel > 0.0:
        return f - alpha * abs(f)
    if vel < 0.0:
        return f + alpha * abs(f)
    return f


@njit(cache=True, inline="always")
def particle_forces(i, x, v, w, r, m, f, t, row_ptr, col_ptr, col_idx, pF, pC, pl, pfn,
                    ws, wd, wfn, par, box, dt, guard):
    """Total force and torque on particle ``i`` into ``f[i]`` and ``t[i]``.

    ``guard[i]`` becomes the largest elastic overlap of the particle's
    contacts as a fraction of its radius (``Fn / (k r)``), for the blow-up check.
    """
    f0 = 0.0
    f1 = 0.0
    f2 = 0.0
    c0 = 0.0
    c1 = 0.0
    c2 = 0.0
    fmax = 0.0
    for k in range(row_ptr[i], row_ptr[i + 1]):
        if pfn[k] > fmax:
            fmax = pfn[k]
        f0 += pF[k, 0]
        f1 += pF[k, 1]
        f2 += pF[k, 2]
        arm = pl[k, 0]
        c0 += arm * pC[k, 0]
        c1 += arm * pC[k, 1]
        c2 += arm * pC[k, 2]
    for q in range(col_ptr[i], col_ptr[i + 1]):
        k = col_idx[q]
        if pfn[k] > fmax:
            fmax = pfn[k]
        f0 -= pF[k, 0]
        f1 -= pF[k, 1]
        f2 -= pF[k, 2]
        arm = pl[k, 1]
        c0 += arm * pC[k, 0]
        c1 += arm * pC[k, 1]
        c2 += arm * pC[k, 2]
    t0 = -c0
    t1 = -c1
    t2 = -c2
    a0, a1, a2, b0, b1, b2 = _wall_contact(i, WALL_BOTTOM, x[i, 2] - box[ZBOT], 0.0, 0.0, 1.0,
                                           0.0, x, v, w, r, ws, wd, wfn, par, dt)
    f0 += a0
    f1 += a1
    f2 += a2
    t0 += b0
    t1 += b1
    t2 += b2
    a0, a1, a2, b0, b1, b2 = _wall_contact(i, WALL_TOP, box[ZTOP] - x[i, 2], 0.0, 0.0, -1.0,
                                           box[VTOP], x, v, w, r, ws, wd, wfn, par, dt)
    f0 += a0
    f1 += a1
    f2 += a2
    t0 += b0
    t1 += b1
    t2 += b2
    if int(box[LATERAL]) == LATERAL_CYLINDER:
        rho = math.sqrt(x[i, 0] * x[i, 0] + x[i, 1] * x[i, 1])
        if rho > 0.0:
            a0, a1, a2, b0, b1, b2 = _wall_contact(
                i, WALL_CYLINDER, box[RCYL] - rho, -x[i, 0] / rho, -x[i, 1] / rho, 0.0,
                0.0, x, v, w, r, ws, wd, wfn, par, dt)
            f0 += a0
            f1 += a1
            f2 += a2
            t0 += b0
            t1 += b1
            t2 += b2
    wmax = max(wfn[i, WALL_BOTTOM], wfn[i, WALL_TOP], wfn[i, WALL_CYLINDER])
    guard[i] = max(fmax / par[KN], wmax / par[KWN]) / r[i]
    f2 -= m[i] * par[GRAVITY]
    alpha = par[DAMPING]
    if alpha > 0.0:
        f0 = _damp(f0, v[i, 0], alpha)
        f1 = _damp(f1, v[i, 1], alpha)
        f2 = _damp(f2, v[i, 2], alpha)
        t0 = _damp(t0, w[i, 0], alpha)
        t1 = _damp(t1, w[i, 1], alpha)
        t2 = _damp(t2, w[i, 2], alpha)
    f[i, 0] = f0
    f[i, 1] = f1
    f[i, 2] = f2
    t[i, 0] = t0
    t[i, 1] = t1
    t[i, 2] = t2
