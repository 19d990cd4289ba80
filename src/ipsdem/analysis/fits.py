"""Power-law fits and comparisons between runs (simulation sets B to E).

The paper's results these reproduce (docs/model.md 12; the numbers are in
:data:`ipsdem.experiments.paper_values.PAPER`): set B, strain rate
proportional to stress (the log-log slope at 30.5 % porosity); set C, rate
proportional to radius^-3; set D, the drop of the log10 rate from friction
0.01 to 1.0 at 34 and 28 %; set E, a crossover of the rate curves of
different size distributions.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import NamedTuple

import numpy as np

# where the paper fits its exponents (sets B, C; re-exported) and compares frictions (set D)
from ipsdem.experiments.paper_values import FIT_POROSITY, FRICTION_POROSITIES  # noqa: F401


class PowerLawFit(NamedTuple):
    """Result of :func:`power_law_fit`: ``exponent, stderr, prefactor = ...``."""

    exponent: float  # b in y = a x^b
    stderr: float  # standard error of b (NaN for two points)
    prefactor: float  # a, the fitted y at x = 1 [unit of y / unit of x^b]


def power_law_fit(x, y) -> PowerLawFit:
    """Least-squares fit of ``log y = log a + b log x``.

    Ordinary least squares on the logs (Gauss-Markov; e.g. Press et al.,
    Numerical Recipes, section 15.2): with ``u = log x``, ``v = log y``,
    ``b = S_uv / S_uu``, ``log a = mean(v) - b mean(u)`` and the slope's
    standard error ``se(b) = sqrt(sum(res^2) / (n - 2) / S_uu)``, the same
    as ``scipy.stats.linregress(log x, log y).stderr`` (independent of the
    base of the logarithm).  With two points there are no degrees of freedom
    left and ``se(b)`` is NaN.

    ``x``, ``y`` (n,) positive; pairs with a non-finite member are dropped
    (a run that did not reach the porosity gives NaN).  Raises ValueError for
    non-positive values, fewer than two pairs or all ``x`` equal.
    """
    x = np.asarray(x, dtype=float).ravel()
    y = np.asarray(y, dtype=float).ravel()
    if x.shape != y.shape:
        raise ValueError(f"x and y differ in length ({x.size} and {y.size})")
    ok = np.isfinite(x) & np.isfinite(y)
    x, y = x[ok], y[ok]
    if np.any(x <= 0) or np.any(y <= 0):
        raise ValueError("a power-law fit needs positive x and y")
    n = x.size
    if n < 2:
        raise ValueError(f"need at least two finite pairs, got {n}")
    u, v = np.log(x), np.log(y)
    um, vm = u.mean(), v.mean()
    suu = float(np.sum((u - um) ** 2))
    if suu == 0.0:
        raise ValueError("all x are equal: the exponent is undefined")
    b = float(np.sum((u - um) * (v - vm))) / suu
    log_a = vm - b * um
    if n > 2:
        res = v - (log_a + b * u)
        stderr = math.sqrt(float(np.sum(res**2)) / (n - 2) / suu)
    else:
        stderr = math.nan
    return PowerLawFit(b, stderr, math.exp(log_a))


def stress_exponent(stresses, rates) -> PowerLawFit:
    """Exponent ``n`` of ``rate ~ sigma^n`` (set B; model law 1, the paper's in ``PAPER["B"]``).

    ``stresses`` (n,) [Pa], ``rates`` (n,) at one porosity, any unit.
    """
    return power_law_fit(stresses, rates)


def grain_size_exponent(radii, rates) -> PowerLawFit:
    """Exponent ``m`` of ``rate ~ r^m`` (set C; diffusion law -3, the paper's in ``PAPER["C"]``).

    ``radii`` (n,) [m], ``rates`` (n,) at one porosity in model time units
    (the dimensionless rate* removes the r^-3 by construction).
    """
    return power_law_fit(radii, rates)


class FrictionEffect(NamedTuple):
    """Result of :func:`friction_effect` (F frictions, P porosities)."""

    porosity: np.ndarray  # (P,) [-], falling
    friction: np.ndarray  # (F,) ascending
    rate: np.ndarray  # (F, P) rate at each friction and porosity
    log10_drop: np.ndarray  # (P,) log10 rate(lowest friction) - log10 rate(highest friction)


def _is_run(obj) -> bool:
    return hasattr(obj, "timeseries") or (isinstance(obj, Mapping) and "porosity" in obj)


def friction_effect(frictions, rates_by_porosity, porosities=None, *,
                    units: str = "star", **rate_kw) -> FrictionEffect:
    """Rate against friction at porosities 28 to 34 % (set D), and its drop in log10.

    ``log10_drop = log10 rate(mu_min) - log10 rate(mu_max)`` at each porosity
    (docs/model.md 12; the paper's drops for mu 0.01 to 1.0 in ``PAPER["D"]``).

    ``frictions`` (F,); ``rates_by_porosity`` one of
    - a mapping ``{porosity: (F,) rates}``;
    - an (F, P) array of rates with ``porosities`` (P,);
    - a sequence of F runs (Results objects or time-series mappings), whose
      rates at ``porosities`` (default :data:`FRICTION_POROSITIES`) come from
      :func:`ipsdem.analysis.rates.rate_at_porosity` with ``units`` and ``rate_kw``.
    Porosities are returned falling and frictions ascending.
    """
    mu = np.asarray(frictions, dtype=float).ravel()
    if isinstance(rates_by_porosity, Mapping) and not _is_run(rates_by_porosity):
        phi = np.asarray(sorted(rates_by_porosity, reverse=True), dtype=float)
        rate = np.column_stack([np.asarray(rates_by_porosity[p], dtype=float).ravel()
                                for p in sorted(rates_by_porosity, reverse=True)])
    elif (isinstance(rates_by_porosity, (list, tuple))
          and rates_by_porosity and _is_run(rates_by_porosity[0])):
        from ipsdem.analysis.rates import rate_at_porosity

        phi = np.asarray(FRICTION_POROSITIES if porosities is None else porosities, dtype=float)
        rate = np.array([np.atleast_1d(rate_at_porosity(run, phi, units, **rate_kw))
                         for run in rates_by_porosity], dtype=float)
    else:
        if porosities is None:
            raise ValueError("give the porosities of the rate array's columns")
        phi = np.asarray(porosities, dtype=float).ravel()
        rate = np.asarray(rates_by_porosity, dtype=float)
        if rate.ndim == 1:
            rate = rate[:, None]
    if rate.shape != (mu.size, phi.size):
        raise ValueError(f"rates have shape {rate.shape}, expected ({mu.size}, {phi.size}) "
                         "(frictions x porosities)")
    if mu.size < 2:
        raise ValueError("need at least two frictions")
    order_mu = np.argsort(mu, kind="stable")
    order_phi = np.argsort(-phi, kind="stable")
    mu, phi = mu[order_mu], phi[order_phi]
    rate = rate[order_mu][:, order_phi]
    with np.errstate(divide="ignore", invalid="ignore"):
        drop = np.log10(rate[0]) - np.log10(rate[-1])
    return FrictionEffect(phi, mu, rate, drop)


def crossover_porosity(phi, curve_a, curve_b, which: str = "first"):
    """Porosity where two positive curves (rates or omega) cross (set E).

    The crossings are the sign changes of ``g = log(a / b)`` between adjacent
    points, located by linear interpolation of ``g`` in porosity,
    ``phi* = phi_k + g_k (phi_{k+1} - phi_k) / (g_k - g_{k+1})`` (derived;
    exact zeros between opposite signs give one crossing at the first zero; a
    curve that touches without changing sign does not cross).
    Points where either curve is non-positive or non-finite are dropped.

    ``phi`` (K,) [-] any order; ``curve_a``, ``curve_b`` (K,) same unit.
    ``which``: ``"first"`` the first crossing met as porosity falls (highest
    porosity) as a float, ``"last"`` the lowest one, NaN if none for both;
    ``"all"`` an array of all crossings in falling order (empty if none).
    """
    if which not in ("first", "last", "all"):
        raise ValueError(f"which must be 'first', 'last' or 'all', got {which!r}")
    p = np.asarray(phi, dtype=float).ravel()
    a = np.asarray(curve_a, dtype=float).ravel()
    b = np.asarray(curve_b, dtype=float).ravel()
    if not (p.shape == a.shape == b.shape):
        raise ValueError("phi, curve_a and curve_b must have the same length")
    ok = np.isfinite(p) & np.isfinite(a) & np.isfinite(b) & (a > 0) & (b > 0)
    p, a, b = p[ok], a[ok], b[ok]
    order = np.argsort(-p, kind="stable")
    p, g = p[order], np.log(a[order]) - np.log(b[order])
    found = []
    nz = np.flatnonzero(g != 0.0)  # points with a sign
    for k0, k1 in zip(nz[:-1], nz[1:]):
        if g[k0] * g[k1] > 0.0:
            continue
        if k1 == k0 + 1:  # sign change between adjacent points
            found.append(float(p[k0] + g[k0] * (p[k1] - p[k0]) / (g[k0] - g[k1])))
        else:  # exact zero(s) between opposite signs: the first zero is the crossing
            found.append(float(p[k0 + 1]))
    if which == "all":
        return np.asarray(found, dtype=float)
    if not found:
        return math.nan
    return found[0] if which == "first" else found[-1]
