"""Strain rate against porosity from a run's time series.

The paper reports every rate against porosity, not strain or time
(docs/model.md 8.2).  Porosity falls with noise (the servo makes the top
wall oscillate about its path), so the rate is not taken from the sampled
``axial_strain_rate`` column but from the times at which the porosity first
falls below a set of fixed porosity levels ("edges"):

1. for each edge ``phi_k`` the crossing time ``t_k`` is the first time the
   porosity is at or below ``phi_k``, interpolated linearly between the last
   sample above the edge and the first one at or below it (this is the first
   passage of the running minimum, so ``t_k`` increases strictly as the edges
   fall and noise can never make it go back);
2. the strain at the edge ``e_k`` is the strain series interpolated at the same
   point (or, without a strain series, :func:`strain_from_porosity` at the edge);
3. the rate at an interior edge is the central secant
   ``(e_{k+1} - e_{k-1}) / (t_{k+1} - t_{k-1})`` over its two neighbours (it
   averages the noise of two bins); at the first and last edge a second-order
   one-sided three-point difference;
4. optionally ``log(rate)`` is smoothed with a Savitzky-Golay filter over the
   edges (uniformly spaced in porosity for the default edges; Savitzky &
   Golay 1964).

Steps 1 to 3 are standard numerics chosen here, not the paper's (derived).
Noise of amplitude ``s`` in porosity makes each first passage early by about
``s / |dphi/dt|``; the shift is nearly the same at neighbouring edges, so the
rate is barely biased (mean error < 0.2 % in the tests for noise of 3 % of
the edge spacing), while its scatter is of order ``s / (edge spacing)``,
which the filter reduces.

The clock can be model time [s], dimensionless time ``t*`` or real time [s]
(docs/model.md 7.1), giving rates in 1/s, dimensionless, or real 1/s.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import NamedTuple

import numpy as np
from scipy.signal import savgol_filter

#: The time series column of each clock for :func:`rate_at_porosity`.
CLOCKS = {"model": "time", "star": "time_star", "real": "time_real"}

#: Spacing of the default porosity edges (0.1 % porosity).
DEFAULT_STEP = 1e-3


class RateCurve(NamedTuple):
    """Result of :func:`strain_rate_vs_porosity`, in order of falling porosity (K edges)."""

    porosity: np.ndarray  # (K,) the porosity edges [-]
    rate: np.ndarray  # (K,) d(strain)/d(clock) at each edge [1/clock unit]
    time: np.ndarray  # (K,) time of first crossing of each edge [clock unit]
    strain: np.ndarray  # (K,) strain at each crossing [-]


def strain_from_porosity(phi, phi0):
    """Axial strain from porosity at constant solid volume and constant cross-section.

    ``e = 1 - (1 - phi0) / (1 - phi)`` (derived: the solid volume
    ``(1 - phi) H S`` is conserved, docs/model.md 8.1, and the lateral
    strain is zero, docs/model.md 9.2, so ``H / H0 = (1 - phi0) / (1 - phi)`` and
    ``e = (H0 - H) / H0`` as in the ``axial_strain`` column).

    ``phi`` array or float [-], ``phi0`` the porosity at zero strain [-];
    returns the strain with the shape of ``phi`` [-].
    """
    phi = np.asarray(phi, dtype=float)
    return 1.0 - (1.0 - float(phi0)) / (1.0 - phi)


def porosity_edges(porosity, bins=None) -> np.ndarray:
    """Porosity edges crossed by a porosity series, in falling order.

    ``bins``: ``None`` for edges at every multiple of 0.1 % porosity
    (:data:`DEFAULT_STEP`), a float for another spacing (multiples of it, so
    that runs share edges), an int for that many equally spaced edges below the
    first porosity down to the lowest one, or an array of edges.  Only edges
    strictly below the first porosity and at or above the lowest porosity are
    kept (the others are never crossed).  ``porosity`` (T,) [-]; returns (K,) [-].
    """
    phi = np.asarray(porosity, dtype=float)
    phi = phi[np.isfinite(phi)]
    if phi.size < 2:
        raise ValueError("need at least two finite porosity samples")
    start, low = float(phi[0]), float(phi.min())
    if bins is None or isinstance(bins, float):
        step = DEFAULT_STEP if bins is None else bins
        if not step > 0:
            raise ValueError(f"porosity step must be > 0, got {step}")
        k_hi = math.ceil(start / step)
        k_lo = math.floor(low / step)
        edges = np.arange(k_hi, k_lo - 1, -1, dtype=float) * step
    elif isinstance(bins, (int, np.integer)):
        if bins < 1:
            raise ValueError(f"bins must be >= 1, got {bins}")
        edges = np.linspace(start, low, int(bins) + 1)[1:]
    else:
        edges = np.sort(np.asarray(bins, dtype=float).ravel())[::-1]
    return edges[(edges < start) & (edges >= low)]


def _crossings(phi, values, edges):
    """First-passage interpolation of ``values`` (tuple of (T,) arrays) at each edge."""
    run_min = np.minimum.accumulate(phi)
    n = np.searchsorted(-run_min, -edges, side="left")  # first sample with run_min <= edge
    # edges were filtered to start > edge >= min, so 1 <= n < T and phi[n] <= edge < phi[n-1]
    above, below = phi[n - 1], phi[n]
    frac = (above - edges) / (above - below)
    return tuple(v[n - 1] + frac * (v[n] - v[n - 1]) for v in values)


def _central_rate(strain, time):
    """Central secant ``(e_{k+1} - e_{k-1}) / (t_{k+1} - t_{k-1})`` inside; at the two ends
    the second-order one-sided three-point difference on the uneven grid (``numpy.gradient``
    with ``edge_order=2``; a plain secant when there are only two points)."""
    if strain.size == 2:
        return np.full(2, (strain[1] - strain[0]) / (time[1] - time[0]))
    rate = np.empty_like(strain)
    rate[1:-1] = (strain[2:] - strain[:-2]) / (time[2:] - time[:-2])
    ends = np.gradient(strain, time, edge_order=2)
    rate[0], rate[-1] = ends[0], ends[-1]
    return rate


def smooth_log(rate, window: int, polyorder: int = 2) -> np.ndarray:
    """Savitzky-Golay filter of ``log(rate)`` over the samples, back to rate.

    ``exp(savgol(log rate, window, polyorder))`` (Savitzky & Golay 1964; the
    log keeps the rate positive and treats its relative errors alike).  Points
    with non-positive or non-finite rate are filled by linear interpolation of
    ``log rate`` over their index before filtering.  ``rate`` (K,); ``window``
    odd number of points, ``polyorder < window``; returns (K,), same unit.
    """
    rate = np.asarray(rate, dtype=float)
    if window % 2 == 0 or window <= polyorder:
        raise ValueError(f"window must be odd and > polyorder, got {window} and {polyorder}")
    if window > rate.size:
        raise ValueError(f"smoothing window of {window} points is longer than the curve "
                         f"({rate.size} points): use fewer or wider porosity edges")
    good = np.isfinite(rate) & (rate > 0)
    if good.sum() < 2:
        raise ValueError("fewer than two positive rates to smooth")
    idx = np.arange(rate.size)
    with np.errstate(divide="ignore", invalid="ignore"):
        logr = np.log(rate)
    logr = np.interp(idx, idx[good], logr[good])
    return np.exp(savgol_filter(logr, window, polyorder, mode="interp"))


def strain_rate_vs_porosity(porosity, strain, time, *, bins=None, window: int | None = None,
                            polyorder: int = 2, phi0: float | None = None) -> RateCurve:
    """Strain rate against porosity from a time series (method in the module docstring).

    Parameters
    ----------
    porosity : (T,) porosity samples [-], falling with noise.
    strain : (T,) axial strain ``(H0 - H) / H0`` [-], or ``None`` to use
        ``strain_from_porosity(edge, phi0)`` at the edges (derived, exact for
        constant solid volume and cross-section).
    time : (T,) clock of the samples: model time [s], ``t*`` [-] or real time [s].
    bins : porosity edges, see :func:`porosity_edges` (default every 0.1 %).
    window : Savitzky-Golay window in edges (odd), ``None`` for no smoothing.
    polyorder : polynomial order of the filter.
    phi0 : porosity at zero strain when ``strain`` is None (default ``porosity[0]``).

    Samples with a non-finite value are dropped, and so are samples whose clock
    does not advance beyond all earlier ones.  The rate is the engineering
    strain rate ``d e / d t`` (as the ``axial_strain_rate`` column), in
    1/clock unit.  Returns a :class:`RateCurve` of the K crossed edges.
    """
    phi = np.asarray(porosity, dtype=float).ravel()
    t = np.asarray(time, dtype=float).ravel()
    e = None if strain is None else np.asarray(strain, dtype=float).ravel()
    if t.shape != phi.shape or (e is not None and e.shape != phi.shape):
        raise ValueError("porosity, strain and time must have the same length")
    ok = np.isfinite(phi) & np.isfinite(t)
    if e is not None:
        ok &= np.isfinite(e)
    if phi0 is None and strain is None:
        phi0 = float(phi[ok][0]) if ok.any() else math.nan
    phi, t = phi[ok], t[ok]
    e = e[ok] if e is not None else None
    if t.size:  # keep samples whose clock advances past every earlier one
        prev_max = np.concatenate(([-np.inf], np.maximum.accumulate(t)[:-1]))
        adv = t > prev_max
        phi, t = phi[adv], t[adv]
        e = e[adv] if e is not None else None
    edges = porosity_edges(phi, bins)
    if edges.size < 2:
        raise ValueError(f"the porosity crosses {edges.size} edge(s) "
                         f"(from {phi[0]:.4g} down to {phi.min():.4g}); need at least 2")
    if e is None:
        (t_k,) = _crossings(phi, (t,), edges)
        e_k = strain_from_porosity(edges, phi0)
    else:
        t_k, e_k = _crossings(phi, (t, e), edges)
    rate = _central_rate(e_k, t_k)
    if window is not None:
        rate = smooth_log(rate, window, polyorder)
    return RateCurve(edges, rate, t_k, e_k)


# ---------------------------------------------------------------- results objects
def timeseries_of(source) -> Mapping:
    """The time series mapping of a Results object (``.timeseries``) or a mapping itself."""
    ts = getattr(source, "timeseries", source)
    if not isinstance(ts, Mapping):
        raise TypeError("expected a Results object or a mapping of time series, "
                        f"got {type(source)}")
    return ts


def select_samples(source, phase=None) -> np.ndarray:
    """Boolean mask (T,) of the time-series samples to analyse.

    ``phase``: ``None`` for the samples with pressure solution on
    (``z_model > 0``; all samples when the column is absent), ``"all"`` for
    every sample, an int for that phase index, a str for that phase name
    (needs a Results object with ``phase_names``).
    """
    ts = timeseries_of(source)
    n = len(ts["porosity"])
    if phase is None:
        if "z_model" in ts:
            return np.asarray(ts["z_model"], dtype=float) > 0.0
        return np.ones(n, dtype=bool)
    if isinstance(phase, str) and phase == "all":
        return np.ones(n, dtype=bool)
    if isinstance(phase, str):
        names = list(getattr(source, "phase_names", []))
        if phase not in names:
            raise ValueError(f"no phase named {phase!r}; phases are {names}")
        phase = names.index(phase)
    return np.asarray(ts["phase"]) == int(phase)


def _clock(ts: Mapping, units: str) -> np.ndarray:
    if units not in CLOCKS:
        raise ValueError(f"units must be one of {sorted(CLOCKS)}, got {units!r}")
    name = CLOCKS[units]
    if name not in ts:
        hint = (" (the run had no [pressure_solution.real] section)" if units == "real" else "")
        raise ValueError(f"the time series has no {name!r} column{hint}")
    return np.asarray(ts[name], dtype=float)


def rate_curve(source, units: str = "model", *, bins=None, window: int | None = None,
               polyorder: int = 2, phase=None) -> RateCurve:
    """:func:`strain_rate_vs_porosity` of a Results object (or time-series mapping).

    Uses ``porosity``, ``axial_strain`` and the clock of ``units``: ``"model"``
    (``time``, rate in 1/s), ``"star"`` (``time_star``, rate* dimensionless,
    docs/model.md 7.1) or ``"real"`` (``time_real``, real 1/s; ValueError if
    absent), over the samples of :func:`select_samples` (``phase``).
    """
    ts = timeseries_of(source)
    t = _clock(ts, units)
    mask = select_samples(source, phase)
    if not mask.any():
        raise ValueError("no samples selected (pressure solution never on?); pass phase=")
    return strain_rate_vs_porosity(np.asarray(ts["porosity"], dtype=float)[mask],
                                   np.asarray(ts["axial_strain"], dtype=float)[mask],
                                   t[mask], bins=bins, window=window, polyorder=polyorder)


def window_rate(source, end: float, start: float | None = None, units: str = "star",
                phase=None, reference: float | None = None) -> float:
    """Mean strain rate over a porosity window: ``(e_end - e_start) / (t_end - t_start)``.

    ``start``/``end`` are the first crossings (as in the module docstring) of the
    porosity levels ``start`` (``None``: the first sample) and ``end``; the
    clock is that of ``units`` (see :func:`rate_curve`).  This secant is the
    time average of the rate over the window (derived).  It is the measure to
    compare runs by when compaction goes by grain-scale collapses: a collapse
    adds its strain in a short time, and the secant counts it by that strain,
    while the slope of a fit over the window depends on where in it the
    collapse falls.  Raises ValueError when the run does not reach ``end``.

    The strain is the run's own, relative to its height at its start; a run
    that starts from another run's saved state at a lower porosity measures
    the same compaction as a larger rate, by the ratio of the two heights (3 %
    from 38 % to 36 %).  ``reference``, a porosity, takes the strain relative
    to the height at that porosity instead, so that runs that start at
    different porosities compare: the rate times
    ``H_start / H_ref = (1 - phi_ref) / ((1 - phi) (1 - e))`` at any sample
    (derived, as :func:`strain_from_porosity`).
    """
    if reference is not None and not 0.0 <= reference < 1.0:
        raise ValueError(f"reference = {reference}: a porosity, in [0, 1)")
    ts = timeseries_of(source)
    mask = select_samples(source, phase)
    phi = np.asarray(ts["porosity"], dtype=float)[mask]
    e = np.asarray(ts["axial_strain"], dtype=float)[mask]
    t = _clock(ts, units)[mask]
    ok = np.isfinite(phi) & np.isfinite(e) & np.isfinite(t)
    phi, e, t = phi[ok], e[ok], t[ok]
    if phi.size < 2:
        raise ValueError("need at least two finite samples")
    low = float(phi.min())
    if start is not None and not phi[0] > start >= low:
        raise ValueError(f"start porosity {start} is not crossed: the run goes from "
                         f"{phi[0]:.6g} down to {low:.6g}")
    if not (phi[0] > end >= low):
        raise ValueError(f"end porosity {end} is not crossed: the run goes from "
                         f"{phi[0]:.6g} down to {low:.6g}")
    if start is None:
        t0, e0 = t[0], e[0]
    else:
        if not end < start:
            raise ValueError(f"end porosity {end} must be below start {start}")
        t0, e0 = (float(v[0]) for v in _crossings(phi, (t, e), np.array([start])))
    t1, e1 = (float(v[0]) for v in _crossings(phi, (t, e), np.array([end])))
    scale = 1.0 if reference is None else (1.0 - reference) / ((1.0 - phi[0]) * (1.0 - e[0]))
    return scale * (e1 - e0) / (t1 - t0)


def interp_log_rate(curve_porosity, curve_rate, porosities):
    """``exp`` of ``log(rate)`` interpolated linearly in porosity; NaN outside the curve.

    ``curve_porosity`` (K,) any order, ``curve_rate`` (K,); ``porosities``
    array or float; returns the shape of ``porosities``.
    """
    p = np.asarray(curve_porosity, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        logr = np.log(np.asarray(curve_rate, dtype=float))
    order = np.argsort(p)
    p, logr = p[order], logr[order]
    q = np.asarray(porosities, dtype=float)
    out = np.exp(np.interp(q, p, logr))
    out = np.where((q >= p[0]) & (q <= p[-1]), out, np.nan)
    return float(out) if out.ndim == 0 else out


def rate_at_porosity(source, porosities, units: str = "model", *, bins=None,
                     window: int | None = None, polyorder: int = 2, phase=None):
    """Strain rate at given porosities, interpolated in log rate along the rate curve.

    ``source``: a Results object or time-series mapping (see :func:`rate_curve`
    for ``units``: ``"model"`` 1/s, ``"star"`` dimensionless, ``"real"`` 1/s,
    and ``phase``), or a tuple ``(porosity, strain, time)`` of (T,) arrays
    whose clock is used as given (``strain`` may be None; ``units`` is then
    only checked to be valid).  ``porosities`` float or array [-]; returns the
    same shape, NaN where the run did not pass the porosity.  Edges and
    smoothing as in :func:`strain_rate_vs_porosity`.
    """
    if isinstance(source, (tuple, list)):
        if units not in CLOCKS:
            raise ValueError(f"units must be one of {sorted(CLOCKS)}, got {units!r}")
        phi, strain, t = source
        curve = strain_rate_vs_porosity(phi, strain, t, bins=bins, window=window,
                                        polyorder=polyorder)
    else:
        curve = rate_curve(source, units, bins=bins, window=window, polyorder=polyorder,
                           phase=phase)
    return interp_log_rate(curve.porosity, curve.rate, porosities)


def time_to_porosity(source, porosities, units: str = "star", phase=None):
    """The time on a clock from the first analysed sample until the porosity first falls to
    each of ``porosities`` (the first passage of its running minimum, interpolated as the
    rate's edges are: module docstring, step 1; derived); NaN for a porosity the run did
    not reach or started below.

    ``source`` a Results object or time-series mapping, ``units`` its clock (``"model"`` s,
    ``"star"``, ``"real"`` s), ``phase`` the samples (:func:`select_samples`: by default
    those with pressure solution on).  Returns the shape of ``porosities``.
    """
    ts = timeseries_of(source)
    mask = select_samples(source, phase)
    phi = np.asarray(ts["porosity"], dtype=float)[mask]
    t = _clock(ts, units)[mask]
    q = np.asarray(porosities, dtype=float)
    out = np.full(q.shape, np.nan).ravel()
    if phi.size >= 2:
        flat = q.ravel()
        inside = (flat < phi[0]) & (flat >= np.min(phi))
        if inside.any():
            (at,) = _crossings(phi, (t,), flat[inside])
            out[inside] = at - t[0]
    out = out.reshape(q.shape)
    return float(out) if out.ndim == 0 else out
