"""The compiled time-step loop.

One call of :func:`advance` runs many steps without returning to Python.  It
returns early when the neighbour list must be rebuilt (some particle moved
more than half the skin) or when the state blows up.  One step, in order:

1. half kick and drift (velocity Verlet, translation and rotation), periodic
   wrap; the top plane moves by its velocity;
2. pair pass: contact forces and history of every listed pair
   (:func:`ipsdem.forces.pair_contact`);
3. particle pass: sums over pairs, wall contacts, gravity, damping
   (:func:`ipsdem.forces.particle_forces`), then the second half kick;
4. serial pass: wall stresses, the servo's new velocity, the largest
   displacement since the last rebuild, blow-up checks.

Passes 2 and 3 run in parallel; each writes only its own pair or particle, in
a fixed order, so the result is bitwise the same for any number of threads.
"""

import math
import types

import numba
import numpy as np
from numba import njit, prange

from ipsdem.forces import pair_contact, particle_forces
from ipsdem.params import (
    AREA,
    DT,
    GAIN,
    INTEGRAL_STEPS,
    LATERAL,
    LATERAL_PERIODIC,
    LX,
    LY,
    MAX_OVERLAP,
    MAX_SPEED,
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
    ZTOP,
)
from ipsdem.space import wrap

# info[]: what a call of advance reports back
INFO_REBUILD = 0  # 1.0 when the neighbour list must be rebuilt before the next step
INFO_SERVO_ERR = 1  # largest |sigma - target| / target seen by the servo (running max)
INFO_BLOWUP = 2  # 0 fine, 1 non-finite or too fast particle, 2 overlap too large
INFO_PARTICLE = 3  # index of the offending particle
INFO_STEP = 4  # step (within the call) at which it happened
INFO_SERVO_SUM = 5  # sum of |sigma - target| / target over the steps since reset
INFO_SERVO_COUNT = 6  # number of steps in that sum
NINFO = 7


def evaluate_forces(x, v, w, f, t, r, m, pi, pj, row_ptr, col_ptr, col_idx,
                    hs, hd, pF, pC, pl, pfn, parea, ws, wd, wfn, par, box, guard):
    """Forces and torques of the current state, leaving the history unchanged."""
    for k in prange(pi.shape[0]):
        pair_contact(k, x, v, w, r, pi, pj, hs, hd, pF, pC, pl, pfn, parea, par, box, 0.0)
    for i in prange(x.shape[0]):
        particle_forces(i, x, v, w, r, m, f, t, row_ptr, col_ptr, col_idx, pF, pC, pl, pfn,
                        ws, wd, wfn, par, box, 0.0, guard)
    _measure_walls(wfn, box)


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


def advance(nsteps, x, v, w, f, t, disp, r, m, inv_m, inv_i,
            pi, pj, row_ptr, col_ptr, col_idx, hs, hd, pF, pC, pl, pfn, parea,
            ws, wd, wfn, par, box, guard, info):
    """Advance up to ``nsteps`` steps; return the number of steps taken.

    Arrays: positions ``x``, velocities ``v``, angular velocities ``w``,
    forces ``f`` and torques ``t`` (N, 3); ``disp`` (N, 3) displacement since
    the last rebuild; ``r``, ``m``, ``inv_m``, ``inv_i`` (N,).  Pair arrays
    as built by :func:`ipsdem.neighbors.build_pairs`, with history ``hs``
    (P, 3) tangential displacement and ``hd`` (P,) dissolved overlap, and
    outputs ``pF``, ``pC`` (P, 3), branch lengths ``pl`` (P, 2), ``pfn``, ``parea`` (P,).  Wall-contact
    history ``ws`` (N, 3 walls, 3), ``wd`` and normal forces ``wfn`` (N, 3).
    ``par`` and ``box`` as in :mod:`ipsdem.params`; ``guard`` (N,) scratch for
    the overlap check; ``info`` (NINFO,) reports.

    Velocity Verlet: ``v += dt/2 F/m; x += dt v; F = F(x, v); v += dt/2 F/m``
    (and likewise for rotation; derived, standard DEM practice).
    """
    n = x.shape[0]
    npair = pi.shape[0]
    dt = par[DT]
    half = 0.5 * dt
    periodic = int(box[LATERAL]) == LATERAL_PERIODIC
    lx = box[LX]
    ly = box[LY]
    lim2 = (0.5 * par[SKIN]) ** 2
    vmax2 = par[MAX_SPEED] ** 2
    omax = par[MAX_OVERLAP]
    for step in range(nsteps):
        for i in prange(n):
            for d in range(3):
                v[i, d] += half * f[i, d] * inv_m[i]
                w[i, d] += half * t[i, d] * inv_i[i]
                dd = v[i, d] * dt
                x[i, d] += dd
                disp[i, d] += dd
            if periodic:
                x[i, 0] = wrap(x[i, 0], lx)
                x[i, 1] = wrap(x[i, 1], ly)
        box[ZTOP] += box[VTOP] * dt
        for k in prange(npair):
            pair_contact(k, x, v, w, r, pi, pj, hs, hd, pF, pC, pl, pfn, parea, par, box, dt)
        for i in prange(n):
            particle_forces(i, x, v, w, r, m, f, t, row_ptr, col_ptr, col_idx, pF, pC, pl, pfn,
                            ws, wd, wfn, par, box, dt, guard)
            for d in range(3):
                v[i, d] += half * f[i, d] * inv_m[i]
                w[i, d] += half * t[i, d] * inv_i[i]
        _measure_walls(wfn, box)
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
evaluate_forces_serial = njit(cache=True)(_variant(evaluate_forces, "_serial"))
evaluate_forces_parallel = njit(cache=True, parallel=True)(_variant(evaluate_forces, "_parallel"))
advance_serial = njit(cache=True)(_variant(advance, "_serial"))
advance_parallel = njit(cache=True, parallel=True)(_variant(advance, "_parallel"))

#: particles from which the parallel loop is used when more than one thread is set
PARALLEL_MIN_PARTICLES = 2000


def kernels(n_particles: int):
    """The (advance, evaluate_forces) pair to use for a system of this size."""
    if n_particles >= PARALLEL_MIN_PARTICLES and numba.get_num_threads() > 1:
        return advance_parallel, evaluate_forces_parallel
    return advance_serial, evaluate_forces_serial
