"""Friction of a sheared layer from its time series: steady-state friction per velocity,
``a - b`` from velocity steps, and healing from slide-hold-slide.

These are the standard measures of rock-friction experiments (Dieterich 1972, 1979;
Marone 1998, Annu. Rev. Earth Planet. Sci. 26), computed here from a run's series of
friction ``mu = tau / sigma_n`` and imposed (load-point) velocity ``v``:

* a **segment** is a stretch of constant imposed velocity (a shear phase); a hold is a
  segment at ``v = 0``;
* the **steady-state friction** of a sliding segment is the mean of ``mu`` over its last
  ``fraction`` of samples (after the transient of the step), with the standard error of
  batch means: the samples are correlated, so the error is taken from the scatter of
  the means of ``batches`` consecutive blocks (derived; standard practice for correlated
  series, e.g. Flyvbjerg & Petersen 1989);
* ``a - b = d mu_ss / d ln v`` (Marone 1998, eq. 5): the slope of a weighted least-squares
  line through the steady-state frictions against ``ln v``, with its standard error; the
  **velocity steps** (:func:`velocity_steps`) are the slides that follow another slide,
  the states to fit it through;
* **healing**: after a hold of duration ``t_h`` the friction peaks on reloading;
  ``delta mu = mu_peak - mu_ss`` against the steady state before the hold grows as
  ``beta log10 t_h`` (Marone 1998, eq. 6); ``beta`` is the slope of the least-squares line
  through ``delta mu`` against ``log10 t_h``, with its standard error.

Plain NumPy; each function takes arrays and returns arrays or small named tuples.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np


class Segment(NamedTuple):
    """Samples ``start <= k < stop`` at the constant imposed ``velocity``."""

    start: int
    stop: int
    velocity: float


class Steady(NamedTuple):
    """Steady-state friction of one sliding segment: mean and its standard error."""

    velocity: float
    friction: float
    stderr: float
    samples: int


class Slope(NamedTuple):
    """A fitted slope and its standard error (``a - b``, or the healing rate ``beta``)."""

    value: float
    stderr: float
    points: int


class Heal(NamedTuple):
    """One hold of a slide-hold-slide series."""

    hold_time: float
    peak: float  # largest friction on reloading after the hold
    before: float  # steady-state friction of the slide before the hold
    gain: float  # peak - before


def segments(velocity, rtol: float = 1e-9) -> list[Segment]:
    """Stretches of constant imposed velocity in the sampled series ``velocity``.

    Consecutive samples belong to one segment while their velocities agree to ``rtol``
    relative (absolute for zero).  Every sample is in exactly one segment.
    """
    v = np.asarray(velocity, dtype=float).ravel()
    if v.size == 0:
        return []
    if not np.all(np.isfinite(v)):
        raise ValueError("velocity: every sample must be finite")
    scale = np.maximum(np.abs(v[1:]), np.abs(v[:-1]))
    change = np.abs(np.diff(v)) > rtol * np.where(scale > 0.0, scale, 1.0)
    edges = np.concatenate(([0], np.flatnonzero(change) + 1, [v.size]))
    return [Segment(int(a), int(b), float(v[a])) for a, b in zip(edges[:-1], edges[1:])]


def tail(seg: Segment, fraction: float) -> slice:
    """The samples of the last ``fraction`` of segment ``seg`` (at least one): the window a
    steady state is averaged over, after the transient of the step."""
    return slice(seg.stop - max(1, int(round(fraction * (seg.stop - seg.start)))), seg.stop)


def batch_mean(x, batches: int = 5) -> tuple[float, float]:
    """Mean of ``x`` and its standard error from the means of ``batches`` consecutive blocks.

    ``stderr = std(block means, ddof=1) / sqrt(batches)`` (derived: batch means of a
    correlated series; blocks longer than the correlation time make their means nearly
    independent).  NaN error with fewer than two samples per block.
    """
    x = np.asarray(x, dtype=float).ravel()
    if batches < 2:
        raise ValueError(f"batches must be at least 2 (got {batches})")
    if x.size == 0:
        return float("nan"), float("nan")
    mean = float(np.mean(x))
    if x.size < 2 * batches:
        return mean, float("nan")
    blocks = np.array_split(x, batches)
    means = np.array([b.mean() for b in blocks])
    return mean, float(np.std(means, ddof=1) / math.sqrt(batches))


def steady_friction(friction, velocity, fraction: float = 0.5,
                    batches: int = 5) -> list[Steady]:
    """Steady-state friction of each sliding segment (``v != 0``), in order.

    The mean over the last ``fraction`` of the segment's samples (the first part is the
    transient of the velocity step) with its batch-means standard error
    (:func:`batch_mean`).
    """
    mu = np.asarray(friction, dtype=float).ravel()
    v = np.asarray(velocity, dtype=float).ravel()
    if mu.shape != v.shape:
        raise ValueError(f"friction and velocity differ in length ({mu.size} and {v.size})")
    if not 0.0 < fraction <= 1.0:
        raise ValueError(f"fraction must be in (0, 1] (got {fraction})")
    out = []
    for seg in segments(v):
        if seg.velocity == 0.0:
            continue
        window = mu[tail(seg, fraction)]
        mean, err = batch_mean(window, batches)
        out.append(Steady(seg.velocity, mean, err, int(window.size)))
    return out


def follows_slide(velocity) -> list[bool]:
    """For each sliding segment of ``velocity``, in the order of :func:`steady_friction`'s
    states, whether it directly follows another sliding segment: whether it is a velocity
    step (consecutive segments differ in velocity, so a slide after a slide is a step)."""
    out = []
    previous = 0.0  # the run's start is like a hold: the first slide is the run-in
    for seg in segments(velocity):
        if seg.velocity != 0.0:
            out.append(previous != 0.0)
        previous = seg.velocity
    return out


def velocity_steps(friction, velocity, fraction: float = 0.5,
                   batches: int = 5) -> list[Steady]:
    """The steady states of the velocity steps: the sliding segments that follow a sliding
    segment at another velocity, in order (:func:`follows_slide`).

    The first slide (the run-in from rest) and every slide after a hold are left out: their
    friction carries the run-in's fabric or the hold's healing peak, not the steady rate
    dependence that ``a - b`` measures (Marone 1998, section 3: ``a - b`` from steps between
    steady slides).  Same ``fraction`` and ``batches`` as :func:`steady_friction`.
    """
    return steps_of(steady_friction(friction, velocity, fraction, batches), velocity)


def steps_of(steady: list[Steady], velocity) -> list[Steady]:
    """The velocity steps among ``steady``, the steady states :func:`steady_friction` found
    in ``velocity`` (:func:`velocity_steps` without computing them again)."""
    return [s for s, step in zip(steady, follows_slide(velocity)) if step]


def _line_fit(x, y, sigma=None) -> Slope:
    """Slope of the (weighted) least-squares line through ``(x, y)`` and its standard error.

    With ``sigma`` (the errors of ``y``, all finite and positive) the weights are
    ``1 / sigma^2`` and the error is the slope's from those errors; otherwise it comes from
    the residuals (``n - 2`` degrees of freedom; NaN with two points).  Standard
    least squares (derived).
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    n = x.size
    if n < 2 or np.ptp(x) == 0.0:
        raise ValueError("a slope needs at least two distinct abscissae")
    weighted = sigma is not None and np.all(np.isfinite(sigma)) and np.all(np.asarray(sigma) > 0)
    w = 1.0 / np.asarray(sigma, dtype=float) ** 2 if weighted else np.ones(n)
    xm = np.sum(w * x) / np.sum(w)
    ym = np.sum(w * y) / np.sum(w)
    sxx = np.sum(w * (x - xm) ** 2)
    slope = float(np.sum(w * (x - xm) * (y - ym)) / sxx)
    if weighted:
        err = math.sqrt(1.0 / sxx)
    elif n > 2:
        resid = y - (ym + slope * (x - xm))
        err = math.sqrt(float(np.sum(resid**2)) / (n - 2) / sxx)
    else:
        err = float("nan")
    return Slope(slope, err, n)


def a_minus_b(steady: list[Steady]) -> Slope:
    """``a - b = d mu_ss / d ln v`` through the steady states of a velocity-step series.

    A weighted least-squares line through ``(ln |v|, mu_ss)`` with weights from the
    steady states' standard errors where every one is known, else unweighted
    (Marone 1998, eq. 5).  Positive: velocity strengthening; negative: weakening.
    """
    if len(steady) < 2:
        raise ValueError(f"a - b needs steady states at two velocities at least "
                         f"(got {len(steady)})")
    x = np.log(np.abs([s.velocity for s in steady]))
    y = np.array([s.friction for s in steady])
    sig = np.array([s.stderr for s in steady])
    return _line_fit(x, y, sig if np.all(np.isfinite(sig)) and np.all(sig > 0) else None)


def holds(time, friction, velocity, fraction: float = 0.5) -> list[Heal]:
    """Each hold (a ``v = 0`` segment between two sliding ones) of a slide-hold-slide series.

    The hold time is the time from the hold's first sample to the first sample of the
    slide after it; the peak is the largest friction in that slide; the friction before
    is the steady state of the slide before the hold (:func:`steady_friction`'s mean over
    its last ``fraction``).
    """
    t = np.asarray(time, dtype=float).ravel()
    mu = np.asarray(friction, dtype=float).ravel()
    v = np.asarray(velocity, dtype=float).ravel()
    if not (t.shape == mu.shape == v.shape):
        raise ValueError("time, friction and velocity must have one length")
    segs = segments(v)
    out = []
    for k in range(1, len(segs) - 1):
        before, hold, after = segs[k - 1], segs[k], segs[k + 1]
        if hold.velocity != 0.0 or before.velocity == 0.0 or after.velocity == 0.0:
            continue
        ref = float(np.mean(mu[tail(before, fraction)]))
        peak = float(np.max(mu[after.start:after.stop]))
        out.append(Heal(float(t[after.start] - t[hold.start]), peak, ref, peak - ref))
    return out


def healing_rate(heals: list[Heal]) -> Slope:
    """``beta = d (delta mu) / d log10 t_h``: the least-squares slope of the friction gain
    after a hold against the log of its duration (Marone 1998, eq. 6)."""
    if len(heals) < 2:
        raise ValueError(f"a healing rate needs two holds at least (got {len(heals)})")
    return _line_fit(np.log10([h.hold_time for h in heals]), [h.gain for h in heals])
