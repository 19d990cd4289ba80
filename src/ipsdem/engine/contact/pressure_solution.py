"""Rate laws for the growth of the dissolved overlap at a contact, and its growth over a step."""

from ipsdem.engine.jit import njit

from ipsdem.engine.params import PS_DIFFUSION, PS_INTERFACE


@njit(cache=True, inline="always")
def diffusion_rate(c: float, z: float, fn: float, area: float) -> float:
    """Diffusion-controlled rate ``V_ps = C_d Z_d Fn / A^2`` (docs/model.md 3.1, recon)."""
    return c * z * fn / (area * area)


@njit(cache=True, inline="always")
def interface_rate(c: float, z: float, fn: float, area: float) -> float:
    """Interface-reaction-controlled rate ``V_ps = C_i Z_i Fn / A`` (docs/model.md 3.1, recon)."""
    return c * z * fn / area


@njit(cache=True, inline="always")
def pressure_solution_rate(law: int, c: float, z: float, fn: float, area: float) -> float:
    """Rate of growth of the dissolved overlap [m/s] for the selected law.

    Zero when the law is off, the contact carries no load, or the contact
    area vanishes.  The engine does not call this: it calls :func:`dissolved_growth`,
    the same rate and step in one division; this form and :func:`dissolution_step` are
    the reference the tests hold it to.  A new law needs a code in :mod:`ipsdem.engine.params`,
    a branch here and one in :func:`dissolved_growth` (or, for a law not proportional to
    ``Fn``, its own step: the backward-Euler form of docs/model.md 3.3 relies on it).
    """
    if fn <= 0.0 or area <= 0.0:
        return 0.0
    if law == PS_DIFFUSION:
        return diffusion_rate(c, z, fn, area)
    if law == PS_INTERFACE:
        return interface_rate(c, z, fn, area)
    return 0.0


@njit(cache=True, inline="always")
def dissolution_step(rate: float, dt: float, fn: float, kn: float, implicit: bool) -> float:
    """Growth of the dissolved overlap over one step of ``dt`` at the rate ``V_ps``.

    ``implicit``: ``V_ps dt / (1 + V_ps dt kn / Fn)``.  For either law ``V_ps`` is
    proportional to ``Fn = kn (dx - delta)``, so at the step's contact area the elastic
    overlap relaxes as ``d delta / dt = (dx - delta) / tau``; this is that equation's
    backward-Euler step, which never takes delta past the total overlap ``dx`` (derived).
    Otherwise ``V_ps dt``, the explicit update of paper section 3.1: where ``V_ps dt``
    exceeds ``Fn / kn`` it dissolves more than the elastic overlap and opens a gap in a
    loaded contact.  That happens at every contact of area below ``sqrt(C Z kn dt)``
    (diffusion), so at every contact as it forms, where the gap it opens does not shrink
    with ``dt`` (derived; ``benchmarks/archive.md``).
    """
    growth = rate * dt
    if implicit and growth > 0.0:
        elastic = fn / kn
        return growth * elastic / (elastic + growth)
    return growth


@njit(cache=True, inline="always")
def dissolved_growth(elastic: float, area: float, law: int, k: float, implicit: bool) -> float:
    """Growth of the dissolved overlap over one step: :func:`dissolution_step` of
    :func:`pressure_solution_rate`, in one division instead of three.

    With ``Fn = kn e`` (``e`` the elastic overlap) either law's rate is
    ``V_ps = e K / (dt A^p)``, ``K = C Z kn dt``, ``p = 2`` (diffusion) or ``1``
    (interface); so the explicit growth ``V_ps dt`` is ``e K / A^p`` and the implicit
    ``V_ps dt / (1 + V_ps dt kn / Fn)`` is ``e K / (A^p + K)`` (derived from docs/model.md
    3.3): the same as a law's rate put through :func:`dissolution_step`, to rounding.
    ``k`` is ``K`` (``c * z * kn * dt``), ``law`` one of the two laws (not off).  Zero where
    the contact carries no load or has no area.
    """
    ap = area * area if law == PS_DIFFUSION else area
    den = ap + k if implicit else ap
    if elastic > 0.0 and area > 0.0:
        # the fraction first: implicit, it rounds to at most 1, so the growth never
        # exceeds e, not even by rounding
        return elastic * (k / den)
    return 0.0
