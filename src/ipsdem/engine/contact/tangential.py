"""Incremental tangential spring with a Coulomb slider."""

import math

from ipsdem.engine.jit import njit

#: relative squared normal part of ``s`` below which projecting changes ``|s|`` by less
#: than half an ulp (``1 - sqrt(1 - e)`` ~ ``e / 2`` < 2**-53 for ``e`` < 1e-16)
ROUNDOFF = 1e-16


@njit(cache=True, inline="always")
def tangential_spring(s0, s1, s2, nx, ny, nz, vt0, vt1, vt2, dt, ks, fmax, rescale,
                      increment_first):
    """Advance a contact's tangential spring by one step and return its force.

    ``s`` is the stored tangential displacement of the contact.  It is first
    rotated into the current tangent plane: projected onto it (as LAMMPS's
    ``gran/hooke/history``, which the paper used; this shortens ``s`` by a
    factor ``cos(theta)`` for a rotation ``theta`` of the normal in one step,
    second order in ``dt``), and with ``rescale`` then stretched back to its
    old length; then it is incremented by ``vt * dt``.  With ``increment_first`` the
    increment comes before the rotation, LAMMPS's order (``gran/hooke/history``: the two
    orders agree but for rounding, since ``vt`` lies in the tangent plane).  The force is
    ``Ft = -ks * s`` capped by the slider ``|Ft| <= fmax = mu * Fn``, and on
    sliding ``s`` is reset to ``-Ft / ks`` (paper section 3.1, docs/model.md
    2.3).

    Returns ``(s0, s1, s2, f0, f1, f2)``: the new displacement and the force.
    """
    if increment_first:
        s0 += vt0 * dt
        s1 += vt1 * dt
        s2 += vt2 * dt
    sn = s0 * nx + s1 * ny + s2 * nz
    p0 = s0 - sn * nx
    p1 = s1 - sn * ny
    p2 = s2 - sn * nz
    if rescale:
        old2 = s0 * s0 + s1 * s1 + s2 * s2
        new2 = p0 * p0 + p1 * p1 + p2 * p2
        # below ROUNDOFF the projection shortens s by less than half an ulp: no rescale
        if new2 > 0.0 and sn * sn > ROUNDOFF * old2:
            scale = math.sqrt(old2 / new2)
            p0 *= scale
            p1 *= scale
            p2 *= scale
    if not increment_first:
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
            p0 *= ratio  # -Ft / ks
            p1 *= ratio
            p2 *= ratio
        else:
            f0 = 0.0
            f1 = 0.0
            f2 = 0.0
            p0 = 0.0
            p1 = 0.0
            p2 = 0.0
    return p0, p1, p2, f0, f1, f2
