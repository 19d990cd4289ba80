"""The compiled time-step loop.

One call of :func:`advance` runs many steps without returning to Python.  It
returns early when the neighbour list must be rebuilt (some particle moved
more than half the skin) or when the state blows up.  One step, in order:

1. half kick and drift (velocity Verlet, translation and rotation), periodic
   wrap; the top plane moves by its velocity;
2. pair pass: contact forces and history of every listed pair
   (:func:`ipsdem.forces.pair_force`);
3. particle pass: each particle's sum over its pairs, its wall contacts
   (:func:`ipsdem.forces.wall_force`), gravity, damping, then the second half
   kick;
4. serial pass: wall stresses, the servo's new velocity, the largest
   displacement since the last rebuild, blow-up checks.

The parallel loop runs passes 2 and 3 with ``prange``; each writes only its own
pair or particle, and a particle's pairs are summed in pair order.  The serial
loop instead adds each pair's force to both particles as pass 2 goes, which is
the same order; so the result is bitwise the same for any number of threads.
"""

import math
import types

import numba
import numpy as np
from numba import njit, prange

from ipsdem.forces import local_damping, pair_force, wall_force
from ipsdem.params import (
    AREA,
    DAMPING,
    DT,
    GAIN,
    GRAVITY,
    INTEGRAL_STEPS,
    KN,
    KS,
    KWN,
    KWS,
    LATERAL,
    LATERAL_PERIODIC,
    LX,
    LY,
    MAX_OVERLAP,
    MAX_SPEED,
    MU,
    MUW,
    PS_C,
    PS_LAW,
    PS_WALLS,
    PS_Z,
    RCYL,
    SIGMA_BOT,
    SIGMA_TARGET,
    SIGMA_TOP,
    SKIN,
    TOP_FIXED,
    TOP_MODE,
    TOP_SERVO,
    VFF,
    VMAX,
    VTOP,
    WALL_BOTTOM,
    WALL_TOP,
    ZBOT,
    ZTOP,
)
from ipsdem.space import minimum_image, wrap

# info[]: what a call of advance reports back
INFO_REBUILD = 0  # 1.0 when the neighbour list must be rebuilt before the next step
INFO_SERVO_ERR = 1  # largest |sigma - target| / target seen by the servo (running max)
INFO_BLOWUP = 2  # 0 fine, 1 non-finite or too fast particle, 2 overlap too large
INFO_PARTICLE = 3  # index of the offending particle
INFO_STEP = 4  # step (within the call) at which it happened
INFO_SERVO_SUM = 5  # sum of |sigma - target| / target over the steps since reset
INFO_SERVO_COUNT = 6  # number of steps in that sum
NINFO = 7


def _measure_walls(wfn, box):
    ftop = 0.0
    fbot = 0.0
    for i in range(wfn.shape[0]):
        ftop += wfn[i, WALL_TOP]
        fbot += wfn[i, WALL_BOTTOM]
    box[SIGMA_TOP] = ftop / box[AREA]
    box[SIGMA_BOT] = fbot / box[AREA]


def _servo(box, info):
    """Top-plane velocity for the next step (paper section 3.3; integral part derived).

    Servo: ``v = v_ff - gain * (sigma_target - sigma_measured)``, clipped to
    ``+-vmax``.  The proportional part is the paper's controller (an integral
    controller on the wall position, no static error).  ``v_ff`` follows the
    proportional part with time constant ``INTEGRAL_STEPS`` steps, so that
    steady creep is tracked without a lag error; it is frozen while the
    speed is clipped (no wind-up).
    """
    mode = int(box[TOP_MODE])
    if mode == TOP_SERVO:
        err = box[SIGMA_TARGET] - box[SIGMA_TOP]
        vp = -box[GAIN] * err
        vel = box[VFF] + vp
        if vel > box[VMAX]:
            vel = box[VMAX]
        elif vel < -box[VMAX]:
            vel = -box[VMAX]
        elif box[INTEGRAL_STEPS] > 0.0:
            box[VFF] += vp / box[INTEGRAL_STEPS]
        box[VTOP] = vel
        rel = abs(err) / box[SIGMA_TARGET]
        if rel > info[INFO_SERVO_ERR]:
            info[INFO_SERVO_ERR] = rel
        info[INFO_SERVO_SUM] += rel
        info[INFO_SERVO_COUNT] += 1.0
    elif mode == TOP_FIXED:
        box[VTOP] = 0.0


@njit(cache=True, inline="always")
def _wall_geometry(slot, x0, x1, x2, zbot, ztop, vtop, rcyl):
    """Distance from the centre to wall ``slot``, the wall's normal into the sphere, and
    the wall's z velocity: bottom plane (+z), top plane (-z), cylinder (towards the axis)."""
    if slot == WALL_BOTTOM:
        return x2 - zbot, 0.0, 0.0, 1.0, 0.0
    if slot == WALL_TOP:
        return ztop - x2, 0.0, 0.0, -1.0, vtop
    rho = math.sqrt(x0 * x0 + x1 * x1)
    if rho == 0.0:
        return rcyl, 1.0, 0.0, 0.0, 0.0
    return rcyl - rho, -x0 / rho, -x1 / rho, 0.0, 0.0


def advance(nsteps, x, v, w, f, t, disp, r, m, inv_m, inv_i,
            pi, pj, row_ptr, col_ptr, col_idx, hs, hd, pF, pC, pl, pfn, parea,
            ws, wd, wfn, par, box, guard, info, evaluate, scatter):
    """Advance up to ``nsteps`` steps; return the number of steps taken.

    ``scatter`` (serial loop only) adds each pair's force to both particles
    as the pair is computed, instead of summing per particle in a second
    pass; both add in pair order, so the results are bitwise the same.

    With ``evaluate`` true, only compute the forces, torques and wall
    stresses of the current state, leaving it unchanged (tangential springs
    are rotated into the current tangent plane and capped by the slider, as
    the next step would do) and return 0.

    Arrays: positions ``x``, velocities ``v``, angular velocities ``w``,
    forces ``f`` and torques ``t`` (N, 3); ``disp`` (N, 3) displacement since
    the last rebuild; ``r``, ``m``, ``inv_m``, ``inv_i`` (N,).  Pair arrays
    as built by :func:`ipsdem.neighbors.build_pairs`, with history ``hs``
    (P, 3) tangential displacement and ``hd`` (P,) dissolved overlap, and
    outputs ``pF`` (P, 3: force on i), ``pfn``, ``parea`` (P,), and for the
    two-pass (parallel) loop ``pC`` (P, 3: n x Ft) and the branch lengths ``pl``
    (P, 2).  Wall-contact history ``ws`` (N, 3
    walls, 3), ``wd`` and normal forces ``wfn`` (N, 3).  ``par`` and ``box``
    as in :mod:`ipsdem.params`; ``guard`` (N,) the largest elastic overlap of
    each sphere over its radius; ``info`` (NINFO,) reports.

    Velocity Verlet: ``v += dt/2 F/m; x += dt v; F = F(x, v); v += dt/2 F/m``
    (and likewise for rotation; derived, standard DEM practice).
    """
    n = x.shape[0]
    npair = pi.shape[0]
    dt = par[DT]
    hist_dt = 0.0 if evaluate else dt
    half = 0.5 * dt
    periodic = int(box[LATERAL]) == LATERAL_PERIODIC
    nwall = 2 if periodic else 3
    lx = box[LX]
    ly = box[LY]
    lim2 = (0.5 * par[SKIN]) ** 2
    vmax2 = par[MAX_SPEED] ** 2
    omax = par[MAX_OVERLAP]
    kn = par[KN]
    ks = par[KS]
    mu = par[MU]
    kwn = par[KWN]
    kws = par[KWS]
    muw = par[MUW]
    gravity = par[GRAVITY]
    alpha = par[DAMPING]
    law = int(par[PS_LAW])
    wall_law = law if par[PS_WALLS] != 0.0 else 0
    c = par[PS_C]
    z = par[PS_Z]
    rcyl = box[RCYL]
    zbot = box[ZBOT]
    for step in range(max(nsteps, 1) if evaluate else nsteps):
        if not evaluate:
            for i in prange(n):
                for d in range(3):
                    v[i, d] += half * f[i, d] * inv_m[i]
                    w[i, d] += half * t[i, d] * inv_i[i]
                    dd = v[i, d] * dt
                    x[i, d] += dd
                    disp[i, d] += dd
                    if scatter:  # the pair pass adds into f and t
                        f[i, d] = 0.0
                        t[i, d] = 0.0
                if scatter:
                    guard[i] = 0.0
                if periodic:
                    x[i, 0] = wrap(x[i, 0], lx)
                    x[i, 1] = wrap(x[i, 1], ly)
            box[ZTOP] += box[VTOP] * dt
        ztop = box[ZTOP]
        vtop = box[VTOP]
        if scatter and evaluate:
            for i in range(n):
                for d in range(3):
                    f[i, d] = 0.0
                    t[i, d] = 0.0
                guard[i] = 0.0
        # pair pass: each pair writes only its own entries (and, serially, its particles')
        for k in prange(npair):
            i = pi[k]
            j = pj[k]
            d0 = x[i, 0] - x[j, 0]
            d1 = x[i, 1] - x[j, 1]
            d2 = x[i, 2] - x[j, 2]
            if periodic:
                d0 = minimum_image(d0, lx)
                d1 = minimum_image(d1, ly)
            (touch, fn, F0, F1, F2, C0, C1, C2, li, lj, area, s0, s1, s2, dl) = pair_force(
                d0, d1, d2, r[i], r[j], v[i, 0], v[i, 1], v[i, 2], v[j, 0], v[j, 1], v[j, 2],
                w[i, 0], w[i, 1], w[i, 2], w[j, 0], w[j, 1], w[j, 2],
                hs[k, 0], hs[k, 1], hs[k, 2], hd[k], kn, ks, mu, law, c, z, hist_dt)
            hs[k, 0] = s0
            hs[k, 1] = s1
            hs[k, 2] = s2
            hd[k] = dl
            pF[k, 0] = F0
            pF[k, 1] = F1
            pF[k, 2] = F2
            if not scatter:  # read back by the particle pass
                pC[k, 0] = C0
                pC[k, 1] = C1
                pC[k, 2] = C2
                pl[k, 0] = li
                pl[k, 1] = lj
            pfn[k] = fn
            parea[k] = area
            if scatter:  # serial loop only: add to both particles at once, in pair order
                f[i, 0] += F0
                f[i, 1] += F1
                f[i, 2] += F2
                f[j, 0] -= F0
                f[j, 1] -= F1
                f[j, 2] -= F2
                t[i, 0] += li * C0
                t[i, 1] += li * C1
                t[i, 2] += li * C2
                t[j, 0] += lj * C0
                t[j, 1] += lj * C1
                t[j, 2] += lj * C2
                guard[i] = max(guard[i], fn)
                guard[j] = max(guard[j], fn)
        # particle pass: sums over the particle's pairs in pair order, walls, gravity
        for i in prange(n):
            if scatter:
                f0 = f[i, 0]
                f1 = f[i, 1]
                f2 = f[i, 2]
                c0 = t[i, 0]
                c1 = t[i, 1]
                c2 = t[i, 2]
                fmax = guard[i]
            else:
                f0 = 0.0
                f1 = 0.0
                f2 = 0.0
                c0 = 0.0
                c1 = 0.0
                c2 = 0.0
                fmax = 0.0
                # pairs where i is second come first in pair order (their first member is
                # smaller), then its own row: the order in which the serial loop adds them
                for q in range(col_ptr[i], col_ptr[i + 1]):
                    k = col_idx[q]
                    fmax = max(fmax, pfn[k])
                    f0 -= pF[k, 0]
                    f1 -= pF[k, 1]
                    f2 -= pF[k, 2]
                    arm = pl[k, 1]
                    c0 += arm * pC[k, 0]
                    c1 += arm * pC[k, 1]
                    c2 += arm * pC[k, 2]
                for k in range(row_ptr[i], row_ptr[i + 1]):
                    fmax = max(fmax, pfn[k])
                    f0 += pF[k, 0]
                    f1 += pF[k, 1]
                    f2 += pF[k, 2]
                    arm = pl[k, 0]
                    c0 += arm * pC[k, 0]
                    c1 += arm * pC[k, 1]
                    c2 += arm * pC[k, 2]
            t0 = -c0
            t1 = -c1
            t2 = -c2
            ri = r[i]
            wmax = 0.0
            for slot in range(nwall):
                h, nx, ny, nz, vz = _wall_geometry(slot, x[i, 0], x[i, 1], x[i, 2], zbot, ztop,
                                                   vtop, rcyl)
                (fn, a0, a1, a2, b0, b1, b2, s0, s1, s2, dl) = wall_force(
                    h, nx, ny, nz, ri, v[i, 0], v[i, 1], v[i, 2], w[i, 0], w[i, 1], w[i, 2], vz,
                    ws[i, slot, 0], ws[i, slot, 1], ws[i, slot, 2], wd[i, slot],
                    kwn, kws, muw, wall_law, c, z, hist_dt)
                ws[i, slot, 0] = s0
                ws[i, slot, 1] = s1
                ws[i, slot, 2] = s2
                wd[i, slot] = dl
                wfn[i, slot] = fn
                wmax = max(wmax, fn)
                f0 += a0
                f1 += a1
                f2 += a2
                t0 += b0
                t1 += b1
                t2 += b2
            f2 -= m[i] * gravity
            if alpha > 0.0:
                f0 = local_damping(f0, v[i, 0], alpha)
                f1 = local_damping(f1, v[i, 1], alpha)
                f2 = local_damping(f2, v[i, 2], alpha)
                t0 = local_damping(t0, w[i, 0], alpha)
                t1 = local_damping(t1, w[i, 1], alpha)
                t2 = local_damping(t2, w[i, 2], alpha)
            guard[i] = max(fmax / kn, wmax / kwn) / ri
            f[i, 0] = f0
            f[i, 1] = f1
            f[i, 2] = f2
            t[i, 0] = t0
            t[i, 1] = t1
            t[i, 2] = t2
            if not evaluate:
                for d in range(3):
                    v[i, d] += half * f[i, d] * inv_m[i]
                    w[i, d] += half * t[i, d] * inv_i[i]
        _measure_walls(wfn, box)
        if evaluate:
            return 0
        _servo(box, info)
        maxd = 0.0
        for i in range(n):
            sp = v[i, 0] * v[i, 0] + v[i, 1] * v[i, 1] + v[i, 2] * v[i, 2]
            if not sp <= vmax2 or not math.isfinite(x[i, 2]):
                info[INFO_BLOWUP] = 1.0
                info[INFO_PARTICLE] = i
                info[INFO_STEP] = step
                return step + 1
            if guard[i] > omax:
                info[INFO_BLOWUP] = 2.0
                info[INFO_PARTICLE] = i
                info[INFO_STEP] = step
                return step + 1
            dd = disp[i, 0] ** 2 + disp[i, 1] ** 2 + disp[i, 2] ** 2
            if dd > maxd:
                maxd = dd
        if maxd > lim2:
            info[INFO_REBUILD] = 1.0
            return step + 1
    return nsteps


def new_info() -> np.ndarray:
    return np.zeros(NINFO)


# One source, two compiled loops: prange runs as range in the serial one.
# Small systems are faster serial (a parallel region costs microseconds to
# start); results are bitwise equal either way.
def _variant(func, suffix):
    """A copy of ``func`` under its own name, so that each variant has its own cache entry."""
    copy = types.FunctionType(func.__code__, func.__globals__, func.__name__ + suffix,
                              func.__defaults__, func.__closure__)
    copy.__qualname__ = func.__qualname__ + suffix
    copy.__doc__ = func.__doc__
    return copy


_measure_walls = njit(cache=True, inline="always")(_measure_walls)
_servo = njit(cache=True, inline="always")(_servo)
advance_serial = njit(cache=True)(_variant(advance, "_serial"))
advance_parallel = njit(cache=True, parallel=True)(_variant(advance, "_parallel"))

#: particles from which the parallel loop is used when more than one thread is set
PARALLEL_MIN_PARTICLES = 2000


def kernel(n_particles: int):
    """The compiled loop to use for a system of this size, and whether it scatters."""
    if n_particles >= PARALLEL_MIN_PARTICLES and numba.get_num_threads() > 1:
        return advance_parallel, False
    return advance_serial, True
