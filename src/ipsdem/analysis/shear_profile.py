"""The velocity profile across a sheared layer, and the width of the zone that carries the shear.

A layer between two plates normal to z, sheared along x: the bottom plate at rest (or at
``base_velocity``), the top one at ``plate_velocity``.  From one snapshot's particles
(centres ``x``, velocities ``v``, radii ``r``):

* the **velocity profile** is the mean x-velocity in bins of height ``z``, each sphere
  counted in the bin of its centre and weighted by its volume,

      u_k = sum_(i in k) V_i v_x,i / sum_(i in k) V_i,     V_i = 4/3 pi r_i^3      (derived)

  For spheres of one density this is the mass-weighted (Favre) mean velocity: the ratio
  of momentum to mass density that coarse graining gives with a kernel that is a top-hat
  of the bin's height in z and uniform over the periodic x-y plane, each sphere's mass
  taken at its centre (Goldhirsch 2010, Granular Matter 12, 239; Weinhart et al. 2012,
  Granular Matter 14, 289).  ``weighting="number"`` counts each sphere once instead.
  The normalised profile is ``(u - v_base) / (v_plate - v_base)``: 0 at the bottom plate,
  1 at the top one when neither slips;
* the **shear band** is measured by the heights ``z_10`` and ``z_90`` at which the
  normalised profile reaches 0.1 and 0.9.  Its *extent* is ``z_90 - z_10`` and its
  *width* ``w = (z_90 - z_10) / 0.8``, so that a profile linear across a band of width
  ``w`` and flat outside it has width exactly ``w`` (derived: in such a band
  ``u = (z - z_0) / w``, so ``z_u = z_0 + u w`` and ``z_90 - z_10 = 0.8 w``).  A linear
  profile across the whole layer has the layer's thickness; a step (all the slip between
  two bins) has one bin's height, the resolution of the profile; a Gaussian band of
  strain rate (``u = (1 + erf((z - z_0) / (sqrt(2) s))) / 2``) has extent
  ``2 * 1.2816 s = 2.563 s`` (1.2816: the 90 % point of the standard normal).  For a
  profile that increases with z, the 10-90 extent is also the height of the band that
  holds the central 80 % of the integral of the velocity gradient (derived: the gradient
  integrates to ``u(z_90) - u(z_10) = 0.8`` over it).

  Measured profiles are noisy and need not increase everywhere; the crossings are taken
  on the profile's increasing rearrangement (the bin values sorted, each keeping its
  height), which is the profile itself where it increases, and otherwise the increasing
  profile that spends the same height below every level (derived; the monotone
  rearrangement, e.g. Chernozhukov, Fernandez-Val & Galichon 2009, Biometrika 96, 559).
  ``z_u`` is then the bottom of the layer plus the height over which the profile lies
  below ``u``, interpolated linearly between bin centres.

* the **inertial number** ``I = gamma_dot d sqrt(rho / P)`` (GDR MiDi 2004, Eur. Phys. J. E
  14, 341; da Cruz et al. 2005, Phys. Rev. E 72, 021309) measures how far a flow is from
  quasi-static; ``I < 1e-3`` is the quasi-static regime (GDR MiDi 2004).

Plain NumPy; arrays in, arrays and named tuples out.  SI units.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ipsdem.engine.params import GLUED_TOP

__all__ = [
    "QUASI_STATIC_INERTIAL_NUMBER",
    "ShearBand",
    "VelocityProfile",
    "inertial_number",
    "nominal_shear_rate",
    "plate_velocity",
    "shear_band",
    "snapshot_profile",
    "velocity_profile",
]

#: the inertial number below which a dense granular flow is quasi-static (GDR MiDi 2004)
QUASI_STATIC_INERTIAL_NUMBER = 1e-3

#: the levels of the normalised velocity between which the band is measured
BAND_LEVELS = (0.1, 0.9)


class VelocityProfile(NamedTuple):
    """The mean x-velocity in bins of z (see the module's docstring)."""

    z: np.ndarray  # bin centres [m]
    edges: np.ndarray  # bin edges, one more than bins [m]
    velocity: np.ndarray  # weighted mean x-velocity per bin [m/s]; NaN in an empty bin
    normalised: np.ndarray  # (velocity - base) / (plate - base) [-]; all NaN without a plate
    weight: np.ndarray  # total weight per bin: sphere volume [m^3] or number of spheres
    count: np.ndarray  # number of sphere centres per bin


class ShearBand(NamedTuple):
    """Where the normalised velocity rises from ``levels[0]`` to ``levels[1]``."""

    width: float  # extent / (levels[1] - levels[0]): the width of the equivalent linear band [m]
    extent: float  # upper - lower [m]
    lower: float  # z at which the profile reaches levels[0] [m]
    upper: float  # z at which the profile reaches levels[1] [m]
    centre: float  # z at which it reaches the mean of the two levels [m]


def _finite_positive(name: str, value: float) -> float:
    value = float(value)
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"{name} must be finite and positive (got {value})")
    return value


def _particle_arrays(positions, velocities, radii):
    x = np.asarray(positions, dtype=float)
    v = np.asarray(velocities, dtype=float)
    r = np.asarray(radii, dtype=float).ravel()
    if x.ndim != 2 or x.shape[1] != 3:
        raise ValueError(f"positions must have shape (N, 3) (got {x.shape})")
    if v.shape != x.shape:
        raise ValueError(f"velocities must have the shape of positions, {x.shape} "
                         f"(got {v.shape})")
    if r.shape != (x.shape[0],):
        raise ValueError(f"radii must have one value per particle, {x.shape[0]} "
                         f"(got {r.size})")
    if x.shape[0] == 0:
        raise ValueError("positions: a profile needs at least one particle (got 0)")
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(v))):
        raise ValueError("positions and velocities must be finite")
    if not (np.all(np.isfinite(r)) and np.all(r > 0.0)):
        raise ValueError(f"radii must be finite and positive (smallest {r.min()})")
    return x, v, r


def _bin_edges(z, radii, bins, z_range) -> np.ndarray:
    if bins is not None and np.ndim(bins) == 1:
        if z_range is not None:
            raise ValueError("give either bin edges or z_range, not both")
        edges = np.asarray(bins, dtype=float)
        if edges.size < 2 or not np.all(np.isfinite(edges)) or np.any(np.diff(edges) <= 0):
            raise ValueError(f"bins: edges must be at least two finite, strictly "
                             f"increasing heights (got {edges.size} edges)")
        return edges
    if z_range is None:
        lo, hi = float(z.min()), float(z.max())
    else:
        if np.size(z_range) != 2:
            raise ValueError(f"z_range must be (bottom, top) (got {z_range!r})")
        lo, hi = (float(h) for h in np.ravel(z_range))
    if not (math.isfinite(lo) and math.isfinite(hi) and hi > lo):
        raise ValueError(f"z_range must be two finite heights, low < high (got {lo}, {hi})")
    if bins is None:
        # one bin per mean diameter: the coarse-graining scale of a granular profile
        n = max(1, int(round((hi - lo) / (2.0 * float(np.mean(radii))))))
    else:
        n = int(bins)
        if n != bins or n < 1:
            raise ValueError(f"bins must be a positive whole number or an array of edges "
                             f"(got {bins!r})")
    return np.linspace(lo, hi, n + 1)


def velocity_profile(positions, velocities, radii, *, bins=None, z_range=None,
                     plate_velocity: float | None = None, base_velocity: float = 0.0,
                     weighting: str = "volume") -> VelocityProfile:
    """The mean x-velocity of the spheres in bins of height (module docstring).

    ``positions``, ``velocities``: (N, 3) [m], [m/s]; ``radii``: (N,) [m].  ``bins``: the
    number of equal bins over ``z_range`` (default: one per mean sphere diameter), or
    the bin edges themselves; ``z_range``: ``(bottom, top)`` [m], by default the lowest
    and highest centre (pass the plates' heights, ``snap.box.bottom`` and
    ``snap.box.top``, for a profile from plate to plate).  Spheres whose centres lie
    outside the edges are left out; the top edge belongs to the top bin.

    ``u_k = sum V_i v_x,i / sum V_i`` over the centres in bin k, ``V_i = 4/3 pi r_i^3``
    (derived; the mass-weighted mean for one density), or the plain mean with
    ``weighting="number"``.  ``normalised = (u - base_velocity) / (plate_velocity -
    base_velocity)`` (derived), all NaN without ``plate_velocity``.
    """
    x, v, r = _particle_arrays(positions, velocities, radii)
    if weighting not in ("volume", "number"):
        raise ValueError(f"weighting must be 'volume' or 'number' (got {weighting!r})")
    z = x[:, 2]
    edges = _bin_edges(z, r, bins, z_range)
    nb = edges.size - 1
    k = np.searchsorted(edges, z, side="right") - 1
    k[z == edges[-1]] = nb - 1  # the top edge closes the top bin
    inside = (k >= 0) & (k < nb)
    k = k[inside]
    w = (4.0 / 3.0 * math.pi) * r[inside] ** 3 if weighting == "volume" else \
        np.ones(k.size)
    weight = np.bincount(k, weights=w, minlength=nb)
    momentum = np.bincount(k, weights=w * v[inside, 0], minlength=nb)
    count = np.bincount(k, minlength=nb)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(weight > 0.0, momentum / np.where(weight > 0.0, weight, 1.0), np.nan)
    if plate_velocity is None:
        normalised = np.full(nb, np.nan)
    else:
        span = float(plate_velocity) - float(base_velocity)
        if not (math.isfinite(span) and span != 0.0):
            raise ValueError(f"plate_velocity must be finite and differ from base_velocity "
                             f"({base_velocity}) (got {plate_velocity})")
        normalised = (mean - float(base_velocity)) / span
    return VelocityProfile(0.5 * (edges[:-1] + edges[1:]), edges, mean, normalised,
                           weight, count)


def plate_velocity(snap) -> float | None:
    """The top plate's x-velocity at a snapshot: the mean x-velocity of the spheres glued
    to it (``snap["plate"] == GLUED_TOP``), which move rigidly with it (docs/model.md 6.4);
    None for a snapshot without glued spheres.  Under a spring drive this is the plate's
    own velocity, not the load point's."""
    plate = snap.get("plate") if hasattr(snap, "get") else None
    if plate is None:
        return None
    top = np.asarray(plate) == GLUED_TOP
    if not top.any():
        return None
    return float(np.mean(np.asarray(snap["velocity"], dtype=float)[top, 0]))


def snapshot_profile(snap, *, bins=None, plate_velocity: float | None = None,
                     base_velocity: float = 0.0, weighting: str = "volume") -> VelocityProfile:
    """:func:`velocity_profile` of a results file's snapshot (``position``, ``velocity``,
    ``radius``), from plate to plate where the snapshot holds its box (``snap["box"]``),
    else over the spheres' centres."""
    box = snap.get("box") if hasattr(snap, "get") else None
    z_range = (box.bottom, box.top) if box is not None and np.ndim(bins) != 1 else None
    return velocity_profile(snap["position"], snap["velocity"], snap["radius"], bins=bins,
                            z_range=z_range, plate_velocity=plate_velocity,
                            base_velocity=base_velocity, weighting=weighting)


def shear_band(edges, normalised, *, levels=BAND_LEVELS, rescale: bool = False) -> ShearBand:
    """The heights at which the normalised profile reaches ``levels``, and the band's width.

    ``edges``: the bins' edges (``len(normalised) + 1``) [m]; ``normalised``: the profile
    in units of the plate velocity (:attr:`VelocityProfile.normalised`).  Empty bins (NaN)
    inside the layer take the value interpolated from their neighbours; those at its top
    or bottom are left out.  With ``rescale`` the profile is first mapped onto [0, 1]
    between its lowest and highest value (for a layer that slips at a plate).

    The crossings are taken on the increasing rearrangement of the profile (module
    docstring): ``z_u = z_bottom + (height over which the profile lies below u)``,
    interpolated linearly between bin centres (derived).  ``width = (z_hi - z_lo) /
    (levels[1] - levels[0])`` (derived: exact for a linear band).  Every field is NaN
    where the profile does not reach a level inside the layer: the shear lies at or
    beyond a plate (plug flow), or is narrower than the profile resolves.
    """
    e = np.asarray(edges, dtype=float).ravel()
    u = np.asarray(normalised, dtype=float).ravel()
    if e.size != u.size + 1:
        raise ValueError(f"edges must have one more value than normalised ({u.size + 1}) "
                         f"(got {e.size})")
    if not np.all(np.isfinite(e)) or np.any(np.diff(e) <= 0):
        raise ValueError("edges must be finite and strictly increasing")
    lo_level, hi_level = (float(c) for c in levels)
    if not 0.0 <= lo_level < hi_level <= 1.0:
        raise ValueError(f"levels must satisfy 0 <= low < high <= 1 (got {levels})")
    nan = ShearBand(*(5 * [float("nan")]))
    good = np.flatnonzero(np.isfinite(u))
    if good.size < 2:
        return nan
    first, last = good[0], good[-1]
    u = u[first:last + 1]
    e = e[first:last + 2]
    centres = 0.5 * (e[:-1] + e[1:])
    holes = ~np.isfinite(u)
    if holes.any():
        u = u.copy()
        u[holes] = np.interp(centres[holes], centres[~holes], u[~holes])
    if rescale:
        span = float(u.max() - u.min())
        if span <= 1e-12 * max(1.0, float(np.abs(u).max())):  # flat to rounding: no shear
            return nan
        u = (u - u.min()) / span
    order = np.argsort(u, kind="stable")
    heights = np.diff(e)[order]
    # the rearranged bins stacked from the bottom of the layer, each at its own height
    stacked = e[0] + np.cumsum(heights) - 0.5 * heights
    values = u[order]

    def crossing(level: float) -> float:
        if level < values[0] or level > values[-1]:
            return float("nan")
        return float(np.interp(level, values, stacked))

    lower, upper = crossing(lo_level), crossing(hi_level)
    centre = crossing(0.5 * (lo_level + hi_level))
    extent = upper - lower
    return ShearBand(extent / (hi_level - lo_level), extent, lower, upper, centre)


def nominal_shear_rate(plate_velocity: float, thickness: float,
                       base_velocity: float = 0.0) -> float:
    """``gamma_dot = |v_plate - v_base| / H``: the layer's mean shear rate [1/s], as if the
    shear were spread evenly over its thickness ``H`` [m] (derived)."""
    thickness = _finite_positive("thickness", thickness)
    rate = abs(float(plate_velocity) - float(base_velocity)) / thickness
    if not math.isfinite(rate):
        raise ValueError(f"plate_velocity must be finite (got {plate_velocity})")
    return rate


def inertial_number(shear_rate, diameter, density, pressure):
    """``I = gamma_dot d sqrt(rho / P)`` (GDR MiDi 2004; da Cruz et al. 2005, eq. 2).

    ``shear_rate`` [1/s] (its magnitude is used), ``diameter`` [m] (the mean grain
    diameter), ``density`` [kg/m^3] (the grains'), ``pressure`` [Pa] (the confining
    pressure, here the normal stress on the plates); arrays broadcast.  ``I <
    QUASI_STATIC_INERTIAL_NUMBER`` (1e-3) is the quasi-static regime (GDR MiDi 2004).
    """
    d = np.asarray(diameter, dtype=float)
    rho = np.asarray(density, dtype=float)
    p = np.asarray(pressure, dtype=float)
    for name, a in (("diameter", d), ("density", rho), ("pressure", p)):
        if not (np.all(np.isfinite(a)) and np.all(a > 0.0)):
            raise ValueError(f"{name} must be finite and positive (got {a})")
    out = np.abs(np.asarray(shear_rate, dtype=float)) * d * np.sqrt(rho / p)
    return float(out) if out.ndim == 0 else out
