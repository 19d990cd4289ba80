"""Geometry of the sample space: periodic images, walls and the sample volume."""

import math

from ipsdem.engine.jit import njit

from ipsdem.engine.params import AREA, LATERAL, LATERAL_PERIODIC, LX, LY, RCYL, ZBOT, ZTOP


@njit(cache=True, inline="always")
def minimum_image(d: float, length: float) -> float:
    """Shortest periodic separation along one axis: ``d - L * round(d / L)`` (derived)."""
    return d - length * math.floor(d / length + 0.5)


@njit(cache=True, inline="always")
def wrapped_image(d: float, length: float) -> float:
    """Shortest periodic separation of two positions that both lie in ``[0, L)``, so that
    ``|d| < L``: ``d -+ L`` beyond ``+-L/2`` (derived; equals :func:`minimum_image` there,
    without its division and floor, and like it gives ``-L/2`` for a tie at ``+-L/2``)."""
    if d >= 0.5 * length:
        return d - length
    if d < -0.5 * length:
        return d + length
    return d


@njit(cache=True, inline="always")
def wrap(x: float, length: float) -> float:
    """Position folded into ``[0, L)`` (derived)."""
    if 0.0 <= x < length:  # nearly always: a particle moves little in one step
        return x
    y = x - length * math.floor(x / length)
    if y >= length:  # round-off when x is a tiny negative number
        y -= length
    return y


def top_area(box) -> float:
    """Area of the top and bottom planes: ``Lx * Ly`` (periodic) or ``pi R^2`` (cylinder)."""
    if int(box[LATERAL]) == LATERAL_PERIODIC:
        return float(box[LX] * box[LY])
    return float(math.pi * box[RCYL] ** 2)


def sample_volume(box) -> float:
    """Volume bounded by the walls (and the periodic box): area times wall gap (docs/model.md 8.1)."""
    return float(box[AREA] * (box[ZTOP] - box[ZBOT]))
