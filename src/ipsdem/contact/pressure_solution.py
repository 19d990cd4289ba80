"""Rate laws for the growth of the dissolved overlap at a contact."""

from numba import njit

from ipsdem.params import PS_DIFFUSION, PS_INTERFACE


@njit(cache=True, inline="always")
def diffusion_rate(c: float, z: float, fn: float, area: float) -> float:
    """Diffusion-controlled rate ``V_ps = C_d Z_d Fn / A^2`` (physics.md section 2, recon)."""
    return c * z * fn / (area * area)


@njit(cache=True, inline="always")
def interface_rate(c: float, z: float, fn: float, area: float) -> float:
    """Interface-reaction-controlled rate ``V_ps = C_i Z_i Fn / A`` (physics.md section 2, recon)."""
    return c * z * fn / area


@njit(cache=True, inline="always")
def pressure_solution_rate(law: int, c: float, z: float, fn: float, area: float) -> float:
    """Rate of growth of the dissolved overlap [m/s] for the selected law.

    Zero when the law is off, the contact carries no load, or the contact
    area vanishes.  A new law is one more branch here and one more code in
    :mod:`ipsdem.params`.
    """
    if fn <= 0.0 or area <= 0.0:
        return 0.0
    if law == PS_DIFFUSION:
        return diffusion_rate(c, z, fn, area)
    if law == PS_INTERFACE:
        return interface_rate(c, z, fn, area)
    return 0.0
