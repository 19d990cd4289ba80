"""Incremental tangential spring with a Coulomb slider."""

import math

from numba import njit


@njit(cache=True, inline="always")
def tangential_spring(s0, s1, s2, nx, ny, nz, vt0, vt1, vt2, dt, ks, fmax):
    """Advance a contact's tangential spring by one step and return its force.

    ``s`` is the stored tangential displacement of the contact.  It is first
    rotated into the current tangent plane (projected, then rescaled to keep
    its length), then incremented by ``vt * dt``; the force is
    ``Ft = -ks * s`` capped by the slider ``|Ft| <= fmax = mu * Fn``, and on
    sliding ``s`` is reset to ``-Ft / ks`` (paper section 3.1, physics.md
    section 1).

    Returns ``(s0, s1, s2, f0, f1, f2)``: the new displacement and the force.
    """
    sn = s0 * nx + s1 * ny + s2 * nz
    old2 = s0 * s0 + s1 * s1 + s2 * s2
    p0 = s0 - sn * nx
    p1 = s1 - sn * ny
    p2 = s2 - sn * nz
    new2 = p0 * p0 + p1 * p1 + p2 * p2
    if new2 > 0.0:
        scale = math.sqrt(old2 / new2)
        p0 *= scale
        p1 *= scale
        p2 *= scale
    p0 += vt0 * dt
    p1 += vt1 * dt
    p2 += vt2 * dt
    f0 = -ks * p0
    f1 = -ks * p1
    f2 = -ks * p2
    fmag2 = f0 * f0 + f1 * f1 + f2 * f2
    if fmag2 > fmax * fmax:
        if fmax > 0.0:
            ratio = fmax / math.sqrt(fmag2)
            f0 *= ratio
            f1 *= ratio
            f2 *= ratio
            p0 = -f0 / ks
            p1 = -f1 / ks
            p2 = -f2 / ks
        else:
            f0 = 0.0
            f1 = 0.0
            f2 = 0.0
            p0 = 0.0
            p1 = 0.0
            p2 = 0.0
    return p0, p1, p2, f0, f1, f2
