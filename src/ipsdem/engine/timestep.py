"""The compiled time-step loop.

One call of :func:`advance` runs many steps without returning to Python.  It
returns early when the neighbour list must be picked again (some particle
moved more than half the inner list's margin, or of the skin where there is no
inner list: :func:`ipsdem.engine.neighbors.trigger_distance`) or when the state blows
up.  One step, in order:

1. half kick and drift (velocity Verlet, translation and rotation), periodic
   wrap; the top plane moves by its velocity;
2. pair pass (:func:`_pair_pass`): every listed pair on its own, its force,
   torque parts, area and history (:func:`ipsdem.engine.forces.pair_force`), into
   per-pair arrays.  In pieces of the list: a loop of scalar loads gathers the
   pairs' inputs from the spheres' packed records (:func:`_pack`) into a small
   buffer, then a loop computes several pairs at once in vector registers;
3. particle pass: its forces summed over the pairs of its row and then over
   the pairs it is the partner in (see :mod:`ipsdem.engine.neighbors`), its wall
   contacts (:func:`ipsdem.engine.forces.wall_force`), gravity, damping, then the
   second half kick, the blow-up checks and the next step's half kick and
   drift;
4. serial: wall stresses and the servo's new velocity; with a shear cell, the plates'
   forces and the top plate's new velocity, which its glued spheres take
   (:func:`_plates`).

The parallel loop runs passes 1 to 3 with ``prange``.  Each pair is computed
alone and each particle gathers its own forces, in an order set by the
neighbour list alone, so the serial and parallel loops give the same result
bit for bit, for any number of threads.
"""

import math
import types

import numpy as np
from numba.core.compiler import Compiler

from ipsdem.engine.forces import local_damping, pair_force, wall_force
from ipsdem.engine.jit import njit, prange
from ipsdem.engine.neighbors import trigger_distance
from ipsdem.engine.params import (
    AREA,
    CONTACT_POINT,
    CONTACT_RADIUS,
    DAMPING,
    DT,
    FREE,
    FX_BOT,
    FX_TOP,
    GAIN,
    GLUED_BOTTOM,
    GLUED_TOP,
    GRAVITY,
    INTEGRAL_STEPS,
    KN,
    KS,
    KWN,
    KLOAD,
    KWS,
    LATERAL,
    LATERAL_PERIODIC,
    LX,
    LY,
    MARGIN,
    MAX_OVERLAP,
    MAX_SPEED,
    MPLATE,
    MU,
    MUW,
    PLATES,
    PS_C,
    PS_LAW,
    PS_UPDATE,
    PS_UPDATE_IMPLICIT,
    PS_WALLS,
    PS_Z,
    RCYL,
    ROTATE_RESCALE,
    ROTATION,
    SHEAR_MODE,
    SHEAR_SPRING,
    SHEAR_VELOCITY,
    SIGMA_BOT,
    SIGMA_TARGET,
    SIGMA_TOP,
    SKIN,
    TOP_FIXED,
    TOP_MODE,
    TOP_SERVO,
    VFF,
    VLOAD,
    VMAX,
    VTOP,
    VXTOP,
    WALL_BOTTOM,
    WALL_TOP,
    XLOAD,
    XTOP,
    ZBOT,
    ZTOP,
)
from ipsdem.engine.prefetch import prefetch
from ipsdem.engine.space import wrap, wrapped_image

# info[]: what a call of advance reports back
INFO_REBUILD = 0  # 1.0 when the neighbour list must be rebuilt before the next step
INFO_SERVO_ERR = 1  # largest |sigma - target| / target seen by the servo (running max)
INFO_BLOWUP = 2  # 0 fine, 1 non-finite or too fast particle, 2 overlap too large
INFO_PARTICLE = 3  # index of the offending particle
INFO_STEP = 4  # step (within the call) at which it happened
INFO_SERVO_SUM = 5  # sum of |sigma - target| / target over the steps since reset
INFO_SERVO_COUNT = 6  # number of steps in that sum
INFO_DRIFTED = 7  # 1.0 when the next step's half kick and drift are done (forces pending)
NINFO = 8


def _measure_walls(wfn, f, plate, box):
    """The axial stresses on the top and bottom planes, and with plates the forces of the
    contacts on each plate's glued spheres (docs/model.md 6.4): the top plate's axial
    stress is its planes's and its spheres' upward force over the area, its x force
    ``FX_TOP`` the sum of its spheres' x forces (and likewise the bottom plate's).  Summed
    in particle order, serially: the same for any number of threads."""
    ftop = 0.0
    fbot = 0.0
    for i in range(wfn.shape[0]):
        ftop += wfn[i, WALL_TOP]
        fbot += wfn[i, WALL_BOTTOM]
    if box[PLATES] != 0.0:
        fxt = 0.0
        fxb = 0.0
        for i in range(plate.shape[0]):
            if plate[i] == GLUED_TOP:
                ftop += f[i, 2]
                fxt += f[i, 0]
            elif plate[i] == GLUED_BOTTOM:
                fbot -= f[i, 2]
                fxb += f[i, 0]
        box[FX_TOP] = fxt
        box[FX_BOT] = fxb
    box[SIGMA_TOP] = ftop / box[AREA]
    box[SIGMA_BOT] = fbot / box[AREA]


def _plates(pk, plate, box, dt, drifted, periodic, lx, ly, lim2):
    """The top plate's x velocity for the next step, given to its glued spheres with the
    servo's z velocity; the number of them that have now moved more than half the margin.

    Set velocity: ``v_x = V``.  Spring: ``M dv_x/dt = k (x_load - x_plate) + F_x`` with the
    contacts' x force ``F_x`` on the plate (docs/model.md 6.4), as a leapfrog step
    (``v`` at half steps, as the spheres'; derived).  With ``drifted``, the glued spheres
    have already drifted by their old velocity this step: they are moved on by the
    difference, so that they drift as the plane does.
    """
    if box[PLATES] == 0.0:
        return 0
    mode = int(box[SHEAR_MODE])
    if mode == SHEAR_VELOCITY:
        box[VXTOP] = box[VLOAD]
    elif mode == SHEAR_SPRING:
        force = box[KLOAD] * (box[XLOAD] - box[XTOP]) + box[FX_TOP]
        box[VXTOP] += dt * force / box[MPLATE]
    else:
        box[VXTOP] = 0.0
    vx = box[VXTOP]
    vz = box[VTOP]
    moved = 0
    for i in range(plate.shape[0]):
        if plate[i] != GLUED_TOP:
            continue
        if drifted:
            moved += _displace(i, pk, (vx - pk[i, Q_V]) * dt, -pk[i, Q_V + 1] * dt,
                               (vz - pk[i, Q_V + 2]) * dt, periodic, lx, ly, lim2)
        pk[i, Q_V] = vx
        pk[i, Q_V + 1] = 0.0
        pk[i, Q_V + 2] = vz
    return moved


def _move_planes(box, dt):
    """The top plane, the top plate and the load point move by their velocities."""
    box[ZTOP] += box[VTOP] * dt
    if box[PLATES] != 0.0:
        box[XTOP] += box[VXTOP] * dt
        box[XLOAD] += box[VLOAD] * dt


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


#: a sphere's packed record, the loop's working copy of it during a call (the arrays are
#: copied in at its start and out before it returns): x (3), r, v (3), 1/m in the first
#: cache line, w (3), 1/I, the displacement since the last rebuild (3), m in the second.
#: The pair gather reads its first eleven values; the particle pass touches the record's
#: two cache lines and nothing else of the sphere but its wall contacts and (on the last
#: step) force and torque.
PACKED = 16
Q_X = 0
Q_R = 3
Q_V = 4
Q_IM = 7
Q_W = 8
Q_II = 11
Q_D = 12
Q_M = 15


@njit(cache=True, inline="always")
def _pack(i, q, x, v, w, disp, r, m, inv_m, inv_i):
    """Particle ``i``'s packed record from the arrays."""
    for d in range(3):
        q[i, Q_X + d] = x[i, d]
        q[i, Q_V + d] = v[i, d]
        q[i, Q_W + d] = w[i, d]
        q[i, Q_D + d] = disp[i, d]
    q[i, Q_R] = r[i]
    q[i, Q_IM] = inv_m[i]
    q[i, Q_II] = inv_i[i]
    q[i, Q_M] = m[i]


@njit(cache=True, inline="always")
def _unpack(i, q, x, v, w, disp):
    """Particle ``i``'s position, velocity, spin and displacement back into the arrays."""
    for d in range(3):
        x[i, d] = q[i, Q_X + d]
        v[i, d] = q[i, Q_V + d]
        w[i, d] = q[i, Q_W + d]
        disp[i, d] = q[i, Q_D + d]


@njit(cache=True, inline="always")
def _half_kick(i, q, f0, f1, f2, t0, t1, t2, half):
    """Half a step's kick of particle ``i`` (its packed record ``q``) by force ``f`` and
    torque ``t``: ``v += dt/2 F/m``, ``w += dt/2 T/I``."""
    q[i, Q_V] += half * f0 * q[i, Q_IM]
    q[i, Q_V + 1] += half * f1 * q[i, Q_IM]
    q[i, Q_V + 2] += half * f2 * q[i, Q_IM]
    q[i, Q_W] += half * t0 * q[i, Q_II]
    q[i, Q_W + 1] += half * t1 * q[i, Q_II]
    q[i, Q_W + 2] += half * t2 * q[i, Q_II]


@njit(cache=True, inline="always")
def _kick_drift(i, q, f0, f1, f2, t0, t1, t2, half, dt, periodic, lx, ly, lim2):
    """First half kick (force ``f``, torque ``t``) and drift of particle ``i`` (its packed
    record ``q``); 1 if it has now moved more than ``sqrt(lim2)`` (half the margin) since
    the list was picked, else 0."""
    _half_kick(i, q, f0, f1, f2, t0, t1, t2, half)
    return _displace(i, q, q[i, Q_V] * dt, q[i, Q_V + 1] * dt, q[i, Q_V + 2] * dt, periodic,
                     lx, ly, lim2)


@njit(cache=True, inline="always")
def _displace(i, q, d0, d1, d2, periodic, lx, ly, lim2):
    """Move particle ``i`` (its packed record ``q``) by ``d``, wrapped into the periodic
    box; 1 if it has now moved more than ``sqrt(lim2)`` (half the margin) since the list
    was picked, else 0."""
    q[i, Q_X] += d0
    q[i, Q_D] += d0
    q[i, Q_X + 1] += d1
    q[i, Q_D + 1] += d1
    q[i, Q_X + 2] += d2
    q[i, Q_D + 2] += d2
    if periodic:
        q[i, Q_X] = wrap(q[i, Q_X], lx)
        q[i, Q_X + 1] = wrap(q[i, Q_X + 1], ly)
    if q[i, Q_D] ** 2 + q[i, Q_D + 1] ** 2 + q[i, Q_D + 2] ** 2 > lim2:
        return 1
    return 0


@njit(cache=True, inline="always")
def _speed_ok(q, i, vmax2):
    """Whether particle ``i`` is finite and within the speed limit."""
    sp = q[i, Q_V] * q[i, Q_V] + q[i, Q_V + 1] * q[i, Q_V + 1] + q[i, Q_V + 2] * q[i, Q_V + 2]
    return sp <= vmax2 and math.isfinite(q[i, Q_X + 2])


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


#: pairs per piece of the pair pass: a thread's gathered inputs for a piece (``NGATHER`` x
#: ``PIECE`` doubles) stay in its fastest caches between the two loops
PIECE = 2048
#: padding of each row of the gathered inputs: rows a multiple of 4 KiB apart would all fall
#: into the same cache sets (measured 6x slower)
PIECE_PAD = 8
#: pairs ahead whose partner's record the gather asks the cache for
AHEAD = 16
#: inputs of a pair gathered from its two spheres: ``d = x_i - x_j`` (3), ``r_i``,
#: ``r_j``, ``v_i - v_j`` (3), ``w_i`` (3), ``w_j`` (3)
NGATHER = 14
#: distance between two inputs' rows in a thread's flat gather buffer: a compile-time
#: constant, so that all 14 rows are addressed from one register (a 2-D buffer's rows each
#: take a pointer of their own, which the vectorised loop spills: 1-5 % of a step on a
#: 4-wide AVX2 machine, benchmarks/archive.md)
GROW = PIECE + PIECE_PAD


def _pair_gather(k0, k1, pi, pj, q, g):
    """Gather the inputs of pairs ``k0 <= k < k1`` from their spheres' packed records ``q``
    into the flat buffer ``g``: input ``r`` of pair ``k`` at ``g[r * GROW + k - k0]``.

    Compiled without the no-alias flag, so that it stays a loop of scalar loads:
    on the machines measured these beat the vector gather instructions the
    compiler would otherwise use (see ``benchmarks/archive.md``).  It prefetches
    the records of the partners ``AHEAD`` pairs on: in large systems they are
    not in the caches, and the loop would otherwise wait for each.
    """
    npair = pj.shape[0]
    for k in range(k0, k1):
        if k + AHEAD < npair:  # the partner's record some pairs ahead, both its lines
            jn = pj[k + AHEAD]
            prefetch(q, jn, Q_X)
            prefetch(q, jn, Q_W)
        i = pi[k]
        j = pj[k]
        c = k - k0
        g[c] = q[i, Q_X] - q[j, Q_X]
        g[GROW + c] = q[i, Q_X + 1] - q[j, Q_X + 1]
        g[2 * GROW + c] = q[i, Q_X + 2] - q[j, Q_X + 2]
        g[3 * GROW + c] = q[i, Q_R]
        g[4 * GROW + c] = q[j, Q_R]
        g[5 * GROW + c] = q[i, Q_V] - q[j, Q_V]
        g[6 * GROW + c] = q[i, Q_V + 1] - q[j, Q_V + 1]
        g[7 * GROW + c] = q[i, Q_V + 2] - q[j, Q_V + 2]
        g[8 * GROW + c] = q[i, Q_W]
        g[9 * GROW + c] = q[i, Q_W + 1]
        g[10 * GROW + c] = q[i, Q_W + 2]
        g[11 * GROW + c] = q[j, Q_W]
        g[12 * GROW + c] = q[j, Q_W + 1]
        g[13 * GROW + c] = q[j, Q_W + 2]


def _pair_loop(k0, k1, g, hs, hd, pF, pti, ptj, pfn, parea, kn, ks, mu, law, c, z, hist_dt,
               rescale, implicit, at_radius, periodic, lx, ly, evaluate, last, fn_limit):
    """Pairs ``k0 <= k < k1`` on their own, from their gathered inputs ``g``: the force on
    the owner ``pF``, the parts ``l_i n x Ft`` ``pti`` and ``l_j n x Ft`` ``ptj`` of the
    two torques (each sphere's torque is minus the sum of its parts), the normal force,
    (on the ``last`` step only: nothing else reads it) the area, and (unless
    ``evaluate``) the new history.  Returns the number of pairs whose elastic overlap
    exceeds the blow-up limit: a normal force above ``fn_limit`` (``max_overlap * kn``)
    times the smaller radius.  (So the particle pass need not read the normal forces:
    the overlap guard of a sphere is only computed in full on a blow-up, by
    :func:`_overlap_guard`.)

    The arrays are (k, P), one component per row, so that the compiled loop
    computes several pairs at once in vector registers.
    """
    base = np.uint64(k0)
    over = 0
    for q in range(k1 - k0):
        # an unsigned index: no wrap-around code for negative indices, which would stop
        # the compiler from loading and storing several pairs at once
        k = base + np.uint64(q)
        d0 = g[q]
        d1 = g[GROW + q]
        if periodic:
            d0 = wrapped_image(d0, lx)
            d1 = wrapped_image(d1, ly)
        ri = g[3 * GROW + q]
        rj = g[4 * GROW + q]
        (touch, fn, F0, F1, F2, C0, C1, C2, li, lj, area, s0, s1, s2, dl) = pair_force(
            d0, d1, g[2 * GROW + q], ri, rj,
            g[5 * GROW + q], g[6 * GROW + q], g[7 * GROW + q],
            g[8 * GROW + q], g[9 * GROW + q], g[10 * GROW + q],
            g[11 * GROW + q], g[12 * GROW + q], g[13 * GROW + q],
            hs[0, k], hs[1, k], hs[2, k], hd[k], kn, ks, mu, law, c, z, hist_dt, rescale,
            implicit, at_radius)
        if not evaluate:
            hs[0, k] = s0
            hs[1, k] = s1
            hs[2, k] = s2
            hd[k] = dl
        pF[0, k] = F0
        pF[1, k] = F1
        pF[2, k] = F2
        pti[0, k] = li * C0
        pti[1, k] = li * C1
        pti[2, k] = li * C2
        ptj[0, k] = lj * C0
        ptj[1, k] = lj * C1
        ptj[2, k] = lj * C2
        pfn[k] = fn
        if last:
            parea[k] = area
        over += fn > fn_limit * min(ri, rj)
    return over


def _pair_compute(k0, k1, g, hs, hd, pF, pti, ptj, pfn, parea, kn, ks, mu, law, c, z, hist_dt,
                  rescale, implicit, at_radius, periodic, lx, ly, evaluate, last, fn_limit):
    """:func:`_pair_loop` with ``rescale`` as a constant: a copy of the loop for each
    value, so that the vectorised loop does not compute the rescaling it does not use
    (it computes both sides of a branch and selects)."""
    if rescale:
        return _pair_loop(k0, k1, g, hs, hd, pF, pti, ptj, pfn, parea, kn, ks, mu, law, c, z,
                          hist_dt, True, implicit, at_radius, periodic, lx, ly, evaluate, last,
                          fn_limit)
    return _pair_loop(k0, k1, g, hs, hd, pF, pti, ptj, pfn, parea, kn, ks, mu, law, c, z,
                      hist_dt, False, implicit, at_radius, periodic, lx, ly, evaluate, last,
                      fn_limit)


def _pair_pass(pi, pj, q, g, hs, hd, pF, pti, ptj, pfn, parea, kn, ks, mu, law, c, z,
               hist_dt, rescale, implicit, at_radius, periodic, lx, ly, evaluate, last, omax):
    """Every listed pair on its own (:func:`_pair_compute`), in pieces of ``PIECE`` pairs
    whose inputs are first gathered (:func:`_pair_gather`); ``g`` (T, NGATHER * GROW)
    holds one piece for each of the ``T`` threads, which share the list
    equally.  Returns the number of pairs over the blow-up limit (``omax``, the largest
    elastic overlap over the radius)."""
    npair = pj.shape[0]
    nt = g.shape[0]
    over = 0
    for t in prange(nt):
        gt = g[t]
        for k0 in range((t * npair) // nt, ((t + 1) * npair) // nt, PIECE):
            k1 = min(k0 + PIECE, ((t + 1) * npair) // nt)
            _pair_gather(k0, k1, pi, pj, q, gt)
            over += _pair_compute(k0, k1, gt, hs, hd, pF, pti, ptj, pfn, parea, kn, ks, mu,
                                  law, c, z, hist_dt, rescale, implicit, at_radius, periodic,
                                  lx, ly, evaluate, last, omax * kn)
    return over


def _overlap_guard(pi, pj, pfn, wfn, q, kn, kwn, nwall, guard):
    """Each sphere's largest elastic overlap over its radius, over its walls and its listed
    pairs, into ``guard`` (on a blow-up only: the step itself checks the walls in the
    particle pass and counts the pairs' excess in the pair pass)."""
    for i in range(guard.shape[0]):
        wmax = 0.0
        for slot in range(nwall):
            wmax = max(wmax, wfn[i, slot])
        guard[i] = (wmax / kwn) / q[i, Q_R]
    for k in range(pj.shape[0]):
        a = pfn[k] / kn
        guard[pi[k]] = max(guard[pi[k]], a / q[pi[k], Q_R])
        guard[pj[k]] = max(guard[pj[k]], a / q[pj[k], Q_R])


def _unpack_all(q, x, v, w, disp):
    """Every particle's record back into the arrays (before the loop returns)."""
    for i in prange(x.shape[0]):
        _unpack(i, q, x, v, w, disp)


def advance(nsteps, x, v, w, f, t, disp, r, m, inv_m, inv_i, pk,
            pi, pj, row_ptr, col_ptr, col_pair, g, hs, hd, pF, pti, ptj, pfn, parea,
            ws, wd, wfn, par, box, guard, plate, info, evaluate):
    """Advance up to ``nsteps`` steps; return the number of steps taken.

    With ``evaluate`` true, only compute the forces, torques and wall
    stresses of the current state and return 0; the forces use the
    tangential springs as the next step would (rotated into the current
    tangent plane, capped by the slider), but no history is written.

    Arrays: positions ``x``, velocities ``v``, angular velocities ``w``,
    forces ``f`` and torques ``t`` (N, 3); ``disp`` (N, 3) displacement since
    the list was picked; ``r``, ``m``, ``inv_m``, ``inv_i`` (N,); ``pk`` (N, PACKED)
    scratch: the loop's working copy of the spheres (see ``PACKED``).  The (inner) list as
    picked by :func:`ipsdem.engine.neighbors.inner_pairs` (owners ``pi``, partners
    ``pj``, rows ``row_ptr``, the transposed index ``col_ptr``, ``col_pair``), with
    history ``hs`` (3, P) tangential displacement and ``hd`` (P,) dissolved
    overlap; ``g`` scratch for the pair pass (see :func:`_pair_pass`); the pair
    arrays ``pF`` (3, P: force on the owner), ``pti`` and ``ptj`` (3, P: ``l_i n x
    Ft`` and ``l_j n x Ft``), ``pfn`` and ``parea`` (P,) hold the last step's values
    (``f``, ``t`` and ``parea`` are written on a call's last step only).  Wall-contact
    history ``ws`` (N, 3 walls, 3), ``wd`` and normal forces ``wfn`` (N, 3).  ``par``
    and ``box`` as in :mod:`ipsdem.engine.params`; ``guard`` (N,) the largest
    elastic overlap of each sphere over its radius (written on a step that blew up,
    for the report); ``plate`` (N,) each sphere's plate (``FREE``, ``GLUED_BOTTOM``,
    ``GLUED_TOP``: a glued sphere has ``inv_m = inv_i = 0``, moves with its plate, does not
    touch its own plate's plane, and its contact force is written to ``f`` on every step,
    for the plates' forces); ``info`` (NINFO,) reports.

    Velocity Verlet: ``v += dt/2 F/m; x += dt v; F = F(x, v); v += dt/2 F/m``
    (and likewise for rotation; derived, standard DEM practice).
    """
    n = x.shape[0]
    dt = par[DT]
    hist_dt = 0.0 if evaluate else dt
    half = 0.5 * dt
    periodic = int(box[LATERAL]) == LATERAL_PERIODIC
    nwall = 2 if periodic else 3
    lx = box[LX]
    ly = box[LY]
    lim2 = (0.5 * trigger_distance(par[SKIN], par[MARGIN])) ** 2
    vmax2 = par[MAX_SPEED] ** 2
    omax = par[MAX_OVERLAP]
    kn = par[KN]
    ks = par[KS]
    mu = par[MU]
    rescale = int(par[ROTATION]) == ROTATE_RESCALE
    implicit = int(par[PS_UPDATE]) == PS_UPDATE_IMPLICIT
    at_radius = int(par[CONTACT_POINT]) == CONTACT_RADIUS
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
    if nsteps <= 0 and not evaluate:
        return 0
    # the packed records from the arrays, which may have changed since the last call
    for i in prange(n):
        _pack(i, pk, x, v, w, disp, r, m, inv_m, inv_i)
    # a call that returned for a rebuild has done the next step's half kick and drift
    drifted = info[INFO_DRIFTED] != 0.0 and not evaluate
    if not evaluate:
        info[INFO_DRIFTED] = 0.0
    for step in range(max(nsteps, 1) if evaluate else nsteps):
        if step == 0:  # later steps drift in the particle pass of the step before
            moved = 0  # particles that have moved more than half the margin since the pick
            if not evaluate and not drifted:
                for i in prange(n):
                    moved += _kick_drift(i, pk, f[i, 0], f[i, 1], f[i, 2], t[i, 0], t[i, 1],
                                         t[i, 2], half, dt, periodic, lx, ly, lim2)
                _move_planes(box, dt)
                if moved > 0:  # rebuild before computing forces
                    info[INFO_REBUILD] = 1.0
                    info[INFO_DRIFTED] = 1.0
                    _unpack_all(pk, x, v, w, disp)
                    return step
        last = evaluate or step == nsteps - 1
        ztop = box[ZTOP]
        vtop = box[VTOP]
        # pair pass: each pair on its own, gathered then computed in vector registers
        over = _pair_pass(pi, pj, pk, g, hs, hd, pF, pti, ptj, pfn, parea, kn, ks, mu, law, c,
                          z, hist_dt, rescale, implicit, at_radius, periodic, lx, ly, evaluate,
                          last, omax)
        # particle pass: walls, gravity, damping, second half kick; then, but for the
        # last step, the next step's first half kick and drift
        bad = 0  # particles too fast, not finite, or overlapping too much
        moved = 0
        for i in prange(n):
            # the pairs it owns, then those it is the partner in, each in list order
            f0 = 0.0
            f1 = 0.0
            f2 = 0.0
            t0 = 0.0
            t1 = 0.0
            t2 = 0.0
            for k in range(row_ptr[i], row_ptr[i + 1]):
                f0 += pF[0, k]
                f1 += pF[1, k]
                f2 += pF[2, k]
                t0 -= pti[0, k]
                t1 -= pti[1, k]
                t2 -= pti[2, k]
            for q in range(col_ptr[i], col_ptr[i + 1]):
                k = col_pair[q]
                f0 -= pF[0, k]
                f1 -= pF[1, k]
                f2 -= pF[2, k]
                t0 -= ptj[0, k]
                t1 -= ptj[1, k]
                t2 -= ptj[2, k]
            ri = pk[i, Q_R]
            wmax = 0.0
            pl = plate[i]
            for slot in range(nwall):
                if slot == pl - 1:  # a glued sphere and its own plate's plane
                    continue
                h, nx, ny, nz, vz = _wall_geometry(slot, pk[i, Q_X], pk[i, Q_X + 1],
                                                   pk[i, Q_X + 2], zbot, ztop, vtop, rcyl)
                if h >= ri and wfn[i, slot] == 0.0 and wd[i, slot] == 0.0:
                    continue  # apart now and before: the history is zero and stays so
                (fn, a0, a1, a2, b0, b1, b2, s0, s1, s2, dl) = wall_force(
                    h, nx, ny, nz, ri, pk[i, Q_V], pk[i, Q_V + 1], pk[i, Q_V + 2],
                    pk[i, Q_W], pk[i, Q_W + 1], pk[i, Q_W + 2], vz,
                    ws[i, slot, 0], ws[i, slot, 1], ws[i, slot, 2], wd[i, slot],
                    kwn, kws, muw, wall_law, c, z, hist_dt, rescale, implicit, at_radius)
                if not evaluate:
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
            if pl != FREE:  # the contacts' force on the plate (moves with it: no kick)
                f[i, 0] = f0
                f[i, 1] = f1
                f[i, 2] = f2
            elif gravity != 0.0:
                f2 -= pk[i, Q_M] * gravity
            if alpha > 0.0 and pl == FREE:
                f0 = local_damping(f0, pk[i, Q_V], alpha)
                f1 = local_damping(f1, pk[i, Q_V + 1], alpha)
                f2 = local_damping(f2, pk[i, Q_V + 2], alpha)
                t0 = local_damping(t0, pk[i, Q_W], alpha)
                t1 = local_damping(t1, pk[i, Q_W + 1], alpha)
                t2 = local_damping(t2, pk[i, Q_W + 2], alpha)
            ratio = (wmax / kwn) / ri  # the walls' part; the pairs' is counted in ``over``
            if last:  # else only the next half kick needs them, and it comes below
                f[i, 0] = f0
                f[i, 1] = f1
                f[i, 2] = f2
                t[i, 0] = t0
                t[i, 1] = t1
                t[i, 2] = t2
            if not evaluate:
                _half_kick(i, pk, f0, f1, f2, t0, t1, t2, half)
                if not _speed_ok(pk, i, vmax2) or ratio > omax:
                    bad += 1  # left as it is, for the report
                elif not last:  # the next step's half kick and drift
                    moved += _kick_drift(i, pk, f0, f1, f2, t0, t1, t2, half, dt, periodic, lx,
                                         ly, lim2)
        _measure_walls(wfn, f, plate, box)
        if evaluate:
            return 0
        _servo(box, info)
        moved += _plates(pk, plate, box, dt, not last, periodic, lx, ly, lim2)
        if bad + over > 0:
            _overlap_guard(pi, pj, pfn, wfn, pk, kn, kwn, nwall, guard)
            for i in range(n):
                if not _speed_ok(pk, i, vmax2):
                    info[INFO_BLOWUP] = 1.0
                    info[INFO_PARTICLE] = i
                    info[INFO_STEP] = step
                    _unpack_all(pk, x, v, w, disp)
                    return step + 1
                if guard[i] > omax:
                    info[INFO_BLOWUP] = 2.0
                    info[INFO_PARTICLE] = i
                    info[INFO_STEP] = step
                    _unpack_all(pk, x, v, w, disp)
                    return step + 1
        if not last:
            _move_planes(box, dt)
            if moved > 0:  # drifted already: rebuild before computing forces
                info[INFO_REBUILD] = 1.0
                info[INFO_DRIFTED] = 1.0
                _unpack_all(pk, x, v, w, disp)
                return step + 1
    _unpack_all(pk, x, v, w, disp)
    return nsteps


def new_info() -> np.ndarray:
    return np.zeros(NINFO)


# One source, two compiled loops: prange runs as range in the serial one.
# Small systems are faster serial (a parallel region costs microseconds to
# start); results are bitwise equal either way.  From PARALLEL_MIN_PARTICLES
# on, the parallel loop is used even on one thread: each of its passes is a
# function of its own, which the compiler optimises better than the one long
# serial loop (about 10 % faster on the benchmark packing).
def _variant(func, suffix, **names):
    """A copy of ``func`` under its own name, so that each variant has its own cache entry;
    ``names`` rebinds globals it calls."""
    scope = {**func.__globals__, **names} if names else func.__globals__
    copy = types.FunctionType(func.__code__, scope, func.__name__ + suffix,
                              func.__defaults__, func.__closure__)
    copy.__qualname__ = func.__qualname__ + suffix
    copy.__doc__ = func.__doc__
    return copy


class _NoAliasCompiler(Compiler):
    """Numba's compiler, telling LLVM that no two array arguments overlap.

    Without it the compiler must assume that a store into, say, ``hs`` may
    change ``x``, and it computes the pair pass one pair at a time; with it
    the pass runs several pairs per vector register.  :func:`advance` is only
    ever called with distinct arrays (the roles of :class:`ipsdem.engine.state.State` own
    them).  (Numba marks the loops of ``prange`` so by itself; this does the same for
    the serial loop.)
    """

    def __init__(self, typingctx, targetctx, library, args, return_type, flags, locals):
        if hasattr(type(flags), "noalias"):  # a numba without the option compiles plainly
            flags = flags.copy()
            flags.noalias = True
        super().__init__(typingctx, targetctx, library, args, return_type, flags, locals)


_measure_walls = njit(cache=True, inline="always")(_measure_walls)
_unpack_all = njit(cache=True, inline="always")(_unpack_all)
_overlap_guard = njit(cache=True)(_overlap_guard)
_servo = njit(cache=True, inline="always")(_servo)
_plates = njit(cache=True)(_plates)
_move_planes = njit(cache=True, inline="always")(_move_planes)
# no fastmath, not even fused multiply-adds: the two loops would then round differently
# and the results would depend on the number of threads
# error_model="numpy": a division by zero gives inf or NaN (which the blow-up check
# reports) instead of raising, so that the loop has no branch out of it and vectorises
_pair_gather = njit(cache=True, error_model="numpy")(_pair_gather)
_pair_loop = njit(cache=True, error_model="numpy", inline="always")(_pair_loop)
_pair_compute = njit(cache=True, error_model="numpy", pipeline_class=_NoAliasCompiler)(
    _pair_compute)
_pair_pass_serial = njit(cache=True, error_model="numpy")(_variant(_pair_pass, "_serial"))
_pair_pass_parallel = njit(cache=True, parallel=True, error_model="numpy")(
    _variant(_pair_pass, "_parallel"))
advance_serial = njit(cache=True, error_model="numpy", pipeline_class=_NoAliasCompiler)(
    _variant(advance, "_serial", _pair_pass=_pair_pass_serial))
advance_parallel = njit(cache=True, parallel=True, error_model="numpy",
                        pipeline_class=_NoAliasCompiler)(
    _variant(advance, "_parallel", _pair_pass=_pair_pass_parallel))

#: particles from which the parallel loop is used when more than one thread is set
PARALLEL_MIN_PARTICLES = 2000


def kernel(n_particles: int):
    """The compiled loop to use for a system of this size (the results are the same)."""
    if n_particles >= PARALLEL_MIN_PARTICLES:
        return advance_parallel
    return advance_serial
