"""Contact area of two intersecting spheres, or of a sphere cut by a plane."""

from ipsdem.engine.jit import njit


@njit(cache=True, inline="always")
def lens_radius_sq(d: float, r1: float, r2: float) -> float:
    """Squared radius of the circle where two spheres intersect.

    ``a^2 = (4 d^2 r1^2 - (d^2 - r2^2 + r1^2)^2) / (4 d^2)`` with ``d`` the
    centre distance (docs/model.md 2.5, derived; exact for unequal radii).
    Computed with the total overlap; zero when the spheres do not intersect.
    """
    d2 = d * d
    s = d2 - r2 * r2 + r1 * r1
    a2 = (4.0 * d2 * r1 * r1 - s * s) / (4.0 * d2)
    if a2 > 0.0:
        return a2
    return 0.0


@njit(cache=True, inline="always")
def lens_radius_sq_from_branch(r1: float, l1: float) -> float:
    """Squared radius of the intersection circle from sphere 1's branch length.

    ``a^2 = r1^2 - l1^2``, ``l1 = (d^2 + r1^2 - r2^2) / (2 d)`` the distance from
    centre 1 to the plane of the circle (derived; the same as
    :func:`lens_radius_sq`, without its division).
    """
    a2 = r1 * r1 - l1 * l1
    if a2 > 0.0:
        return a2
    return 0.0


@njit(cache=True, inline="always")
def plane_radius_sq(r: float, h: float) -> float:
    """Squared radius of the circle where a plane cuts a sphere.

    ``a^2 = r^2 - h^2`` with ``h`` the distance from the centre to the plane
    (docs/model.md 2.5).  Used for the cylinder wall too, treating the wall
    as locally flat (derived; the error is of order a/R_cylinder).
    """
    a2 = r * r - h * h
    if a2 > 0.0:
        return a2
    return 0.0
