"""Contact forces of one sphere-sphere or sphere-wall contact, as pure scalar kernels.

The kernels take and return scalars only; the loops of :mod:`ipsdem.engine.timestep`
read the arrays, call them, and write the results.  (A compiled call that
takes arrays pays for reference counting on every call; a scalar kernel is
inlined into the loop at no cost.)  The order within a contact is fixed:
normal force on the elastic overlap, then the tangential spring and its
slider (which needs the normal force), then the growth of the dissolved
overlap.

Sign conventions: ``n`` points from ``j`` to ``i`` (from the wall into the
sphere).  Both spheres act at one contact point, the centre of their
intersection circle, at the branch lengths ``l_i = (d^2 + r_i^2 - r_j^2) / (2 d)``
and ``l_j = d - l_i`` from the centres (derived).  The tangential force ``Ft``
acts on ``i`` at ``x_i - l_i n``, so the torque on ``i`` is ``-l_i n x Ft`` and
on ``j`` (force ``-Ft`` at ``x_j + l_j n``) is ``-l_j n x Ft``; the pair exerts
no net couple and angular momentum is conserved.

With ``at_radius`` (``[material] contact_point = "radius"``) the contact point is
taken at each sphere's own radius instead, ``l_i = r_i`` and ``l_j = r_j`` (and at
the sphere's radius for a wall), for the contact point's velocity and the torques,
and the tangential spring is incremented before it is rotated: the conventions of
LAMMPS's ``gran/hooke/history``, which the paper ran.  The pair then exerts a couple
``-(r_i + r_j - d) n x Ft`` of the order of the overlap, so angular momentum is not
exactly conserved; the contact area is the intersection circle's in both.
"""

import math

from ipsdem.engine.contact import (
    dissolved_growth,
    lens_radius_sq_from_branch,
    linear_normal_force,
    plane_radius_sq,
    tangential_spring,
)
from ipsdem.engine.jit import njit


@njit(cache=True, inline="always")
def pair_force(d0, d1, d2, ri, rj, u0, u1, u2, wi0, wi1, wi2, wj0, wj1, wj2,
               s0, s1, s2, delta, kn, ks, mu, law, c, z, dt, rescale, implicit, at_radius):
    """One sphere-sphere contact, separation ``d = x_i - x_j`` (minimum image), relative
    velocity of the centres ``u = v_i - v_j``, angular velocities ``w_i``, ``w_j``.

    ``s`` is the contact's tangential displacement and ``delta`` its dissolved
    overlap (its history); ``dt`` the step over which the history advances
    (0 to evaluate without advancing), ``rescale`` how the spring is rotated
    (see :func:`ipsdem.engine.contact.tangential_spring`), ``implicit`` how delta advances (see
    :func:`ipsdem.engine.contact.dissolution_step`), ``at_radius`` where the contact point lies
    (module docstring).  Returns 15 values:
    ``touch`` (1.0 if the spheres intersect, else 0.0 and everything else 0: the history is
    lost when the contact is, paper section 3.1), ``Fn``, the force on ``i``
    ``F`` (3), ``n x Ft`` (3), the lever arms ``l_i``, ``l_j``, the contact
    area ``A``, the new ``s`` (3) and the new ``delta``.
    """
    dist2 = d0 * d0 + d1 * d1 + d2 * d2
    rsum = ri + rj
    touch = dist2 < rsum * rsum
    # 1/d as d / d^2: the square root and the division run side by side, not one after
    # the other (every later line waits for n)
    dist = math.sqrt(dist2)
    inv = dist * (1.0 / dist2)
    nx = d0 * inv
    ny = d1 * inv
    nz = d2 * inv
    fn = linear_normal_force(kn, rsum - dist, delta)
    branch = 0.5 * (dist2 + ri * ri - rj * rj) * inv
    li = ri if at_radius else branch
    lj = rj if at_radius else dist - branch
    # velocity of i's contact point relative to j's: v_i - v_j - (l_i w_i + l_j w_j) x n
    wr0 = li * wi0 + lj * wj0
    wr1 = li * wi1 + lj * wj1
    wr2 = li * wi2 + lj * wj2
    vc0 = u0 - (wr1 * nz - wr2 * ny)
    vc1 = u1 - (wr2 * nx - wr0 * nz)
    vc2 = u2 - (wr0 * ny - wr1 * nx)
    vn = vc0 * nx + vc1 * ny + vc2 * nz
    s0, s1, s2, t0, t1, t2 = tangential_spring(
        s0, s1, s2, nx, ny, nz, vc0 - vn * nx, vc1 - vn * ny, vc2 - vn * nz, dt, ks, mu * fn,
        rescale, at_radius)
    area = math.pi * lens_radius_sq_from_branch(ri, branch)
    if law != 0:
        delta += dissolved_growth(rsum - dist - delta, area, law, c * z * kn * dt, implicit)
    f0 = fn * nx + t0
    f1 = fn * ny + t1
    f2 = fn * nz + t2
    c0 = ny * t2 - nz * t1
    c1 = nz * t0 - nx * t2
    c2 = nx * t1 - ny * t0
    # apart: everything is computed and then replaced by zero, with one return, so that
    # a loop over pairs can compute several pairs at once in vector registers (a second
    # return of a tuple stops the compiler from vectorising)
    if not touch:
        fn = f0 = f1 = f2 = c0 = c1 = c2 = li = lj = area = s0 = s1 = s2 = delta = 0.0
    return (1.0 if touch else 0.0, fn, f0, f1, f2, c0, c1, c2, li, lj, area, s0, s1, s2, delta)


@njit(cache=True, inline="always")
def wall_force(h, nx, ny, nz, r, v0, v1, v2, w0, w1, w2, vwall_z, s0, s1, s2, delta,
               kn, ks, mu, law, c, z, dt, rescale, implicit, at_radius):
    """One sphere-wall contact: centre at distance ``h`` from the wall, normal ``n``
    pointing from the wall into the sphere; the wall moves at ``vwall_z`` along z.

    Same laws as between spheres, with the wall's stiffness and friction
    (paper section 3.1); the contact point lies on the wall, at the branch
    length ``h`` (with ``at_radius``, at the sphere's radius ``r``); ``law`` is 0 unless
    pressure solution acts at walls, with the area of the circle where the plane cuts the
    sphere.  Returns 11
    values: ``Fn``, the force ``F`` (3) and torque (3) on the sphere, the new
    ``s`` (3) and ``delta`` (all zero when out of contact).
    """
    overlap = r - h
    if overlap <= 0.0:
        return (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    fn = linear_normal_force(kn, overlap, delta)
    arm = r if at_radius else h
    vc0 = v0 - arm * (w1 * nz - w2 * ny)
    vc1 = v1 - arm * (w2 * nx - w0 * nz)
    vc2 = v2 - arm * (w0 * ny - w1 * nx) - vwall_z
    vn = vc0 * nx + vc1 * ny + vc2 * nz
    s0, s1, s2, t0, t1, t2 = tangential_spring(
        s0, s1, s2, nx, ny, nz, vc0 - vn * nx, vc1 - vn * ny, vc2 - vn * nz, dt, ks, mu * fn,
        rescale, at_radius)
    if law != 0:
        area = math.pi * plane_radius_sq(r, h)
        delta += dissolved_growth(overlap - delta, area, law, c * z * kn * dt, implicit)
    return (fn, fn * nx + t0, fn * ny + t1, fn * nz + t2,
            -arm * (ny * t2 - nz * t1), -arm * (nz * t0 - nx * t2), -arm * (nx * t1 - ny * t0),
            s0, s1, s2, delta)


@njit(cache=True, inline="always")
def local_damping(f, vel, alpha):
    """Local non-viscous damping ``F - alpha |F| sign(v)`` (Cundall & Strack 1979; derived)."""
    if vel > 0.0:
        return f - alpha * abs(f)
    if vel < 0.0:
        return f + alpha * abs(f)
    return f
