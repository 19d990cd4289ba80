"""Figures of a sheared layer's friction, from :mod:`ipsdem.analysis.friction`.

- :func:`plot_friction_series`: friction, and where given layer thickness and porosity,
  against time, with each segment of constant imposed velocity shaded (holds grey);
- :func:`plot_steady_friction`: the steady-state friction of each velocity against the
  velocity (log axis) with its standard error, and the ``a - b`` line with its error
  through the velocity steps;
- :func:`plot_healing`: the friction gain after each hold against the hold time (log
  axis), and the ``beta`` line with its error;
- :func:`plot_velocity_profile`: the normalised x-velocity across the layer from plate to
  plate, with the shear band's 10-90 % heights (:mod:`ipsdem.analysis.shear_profile`);
- :func:`friction_figures`: all four from a run (a results object, whose last snapshot
  taken while the plate slides gives the profile, or a mapping of time series with
  ``time``, ``friction``, ``load_velocity``, ``thickness``, ``porosity``, the names a
  shear run writes; any of them may be missing), written as PNG and PDF.

The figures take arrays and the named tuples of :mod:`ipsdem.analysis.friction`, so they
need no results file.  Drawn on matplotlib's Agg canvas (no display) with
:func:`ipsdem.plotting.figures.new_figure`; written with
:func:`~ipsdem.plotting.figures.save_figure`.

The fitted lines pass through the (weighted) centroid of the points, as every
least-squares line does, with the weights the fit used; the shaded band is the line with
its slope at +- one standard error, pivoted about that centroid (the slope's error only,
not the intercept's).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from ipsdem.analysis.friction import (
    Heal,
    Segment,
    Slope,
    Steady,
    a_minus_b,
    healing_rate,
    holds,
    segments,
    steady_friction,
    steps_of,
)
from ipsdem.analysis.shear_profile import (
    ShearBand,
    VelocityProfile,
    plate_velocity,
    shear_band,
    snapshot_profile,
)
from ipsdem.plotting.figures import new_figure, save_figure

__all__ = ["friction_figures", "plot_friction_series", "plot_healing",
           "plot_steady_friction", "plot_velocity_profile"]

#: the figures :func:`friction_figures` writes
NAMES = ("friction_series", "steady_friction", "healing", "velocity_profile")
SLIDE_COLOURS = ("#dbe9f6", "#fbe3d0")  # alternate sliding segments
HOLD_COLOUR = "0.85"
FIT_COLOUR = "tab:red"
#: at most this many segments get a velocity label (more would overlap)
MAX_LABELS = 12
MIN_LABEL_SHARE = 0.06


def _message(ax, text: str) -> None:
    ax.text(0.5, 0.5, text, transform=ax.transAxes, ha="center", va="center", wrap=True,
            fontsize=10, color="0.3")


def _series(name: str, values, n: int | None):
    """``values`` as a float array of length ``n`` (None stays None)."""
    if values is None:
        return None
    a = np.asarray(values, dtype=float).ravel()
    if n is not None and a.size != n:
        raise ValueError(f"{name} must have one value per sample ({n}) (got {a.size})")
    return a


def _shade(ax, time, segs: list[Segment], label: bool) -> None:
    """Shade each segment over its time span; holds grey, slides in alternating tints."""
    last = time.size - 1
    # a label needs room: segments narrower than this share of the axis go unlabelled
    room = MIN_LABEL_SHARE * float(time[-1] - time[0])
    slide = 0
    for seg in segs:
        t0, t1 = time[seg.start], time[min(seg.stop, last)]
        if seg.velocity == 0.0:
            ax.axvspan(t0, t1, color=HOLD_COLOUR, lw=0, zorder=0)
            text = "hold"
        else:
            ax.axvspan(t0, t1, color=SLIDE_COLOURS[slide % 2], lw=0, zorder=0)
            slide += 1
            text = f"{seg.velocity:.2g}"
        if label and len(segs) <= MAX_LABELS and t1 - t0 >= room:
            ax.text(0.5 * (t0 + t1), 1.0, text, transform=ax.get_xaxis_transform(),
                    ha="center", va="bottom", fontsize=7, color="0.3")


def plot_friction_series(time, friction, *, velocity=None, thickness=None, porosity=None,
                         segs: list[Segment] | None = None, title: str | None = None
                         ) -> Figure:
    """Friction (and thickness [m], porosity [-] where given) against time [s], stacked
    on one time axis, with the segments of constant imposed ``velocity`` [m/s] shaded
    and labelled with their velocity (or the given ``segs``; none without either)."""
    t = _series("time", time, None)
    n = t.size
    mu = _series("friction", friction, n)
    v = _series("velocity", velocity, n)
    panels = [("friction [-]", mu)]
    panels += [(lab, a) for lab, a in (("layer thickness [m]", _series("thickness",
                                                                       thickness, n)),
                                        ("porosity [%]", _series("porosity", porosity, n)))
               if a is not None]
    if segs is None:
        segs = segments(v) if v is not None else []
    fig = new_figure(7.0, 2.0 + 1.6 * len(panels))
    axes = np.atleast_1d(fig.subplots(len(panels), 1, sharex=True, squeeze=False)).ravel()
    for k, (ax, (lab, a)) in enumerate(zip(axes, panels)):
        if n:
            _shade(ax, t, segs, label=(k == 0))
            ax.plot(t, 100 * a if lab.startswith("porosity") else a, color="k", lw=0.8)
        else:
            _message(ax, "no samples")
        ax.set_ylabel(lab)
    axes[-1].set_xlabel("time [s]")
    if title:
        fig.suptitle(title)
    elif segs:
        fig.suptitle("shaded: segments of constant load-point velocity [m/s]; grey: holds",
                     fontsize=9)
    return fig


def _centroid(x, y, sigma=None) -> tuple[float, float]:
    """The point every (weighted) least-squares line passes through: weights ``1 / sigma^2``
    where every sigma is finite and positive (as :func:`~ipsdem.analysis.friction.a_minus_b`
    weighs), else equal."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    w = np.ones_like(x)
    if sigma is not None:
        s = np.asarray(sigma, float)
        if np.all(np.isfinite(s)) and np.all(s > 0):
            w = 1.0 / s**2
    return float(np.sum(w * x) / np.sum(w)), float(np.sum(w * y) / np.sum(w))


def _fit_band(ax, xs, x_fit, xm, ym, fit: Slope, label: str) -> None:
    """The line ``ym + slope (x_fit - xm)`` drawn against ``xs``, with the slope +- stderr."""
    ax.plot(xs, ym + fit.value * (x_fit - xm), "-", color=FIT_COLOUR, lw=1.2, label=label)
    if math.isfinite(fit.stderr):
        lo = ym + (fit.value - fit.stderr) * (x_fit - xm)
        hi = ym + (fit.value + fit.stderr) * (x_fit - xm)
        ax.fill_between(xs, np.minimum(lo, hi), np.maximum(lo, hi), color=FIT_COLOUR,
                        alpha=0.15, lw=0, label="slope +- standard error")


def _fmt_slope(fit: Slope) -> str:
    err = "" if math.isnan(fit.stderr) else f" +- {fit.stderr:.2g}"
    return f"{fit.value:.3g}{err}"


def _log_axes(xlabel: str, ylabel: str, title: str):
    """A figure with one axes, its x axis logarithmic."""
    fig = new_figure(6.4, 4.8)
    ax = fig.add_subplot()
    ax.set_xscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    return fig, ax


def plot_steady_friction(steady: list[Steady], fit: Slope | None = None, *,
                         steps: list[Steady] | None = None,
                         title: str | None = None) -> Figure:
    """Steady-state friction against load-point velocity (log axis) with the standard
    errors, and the line ``mu_ss = mu_c + (a - b) ln(v / v_c)`` through the centroid
    ``(ln v_c, mu_c)`` of the fit (Marone 1998, eq. 5).

    ``fit``: the ``a - b`` of :func:`~ipsdem.analysis.friction.a_minus_b`; computed from
    ``steps`` (or, without them, from ``steady``) when None and there are two velocities
    at least.  ``steps``: the velocity steps among ``steady``
    (:func:`~ipsdem.analysis.friction.velocity_steps`); drawn filled, the other slides
    (run-in, reloading after holds) open, outside the fit.
    """
    fig, ax = _log_axes("load-point velocity [m/s]", "steady-state friction [-]",
                        title or "Steady-state friction against velocity")
    if not steady:
        _message(ax, "no sliding segment")
        return fig
    fitted = steady if steps is None else steps
    # matched on what identifies a segment's state: a NaN error (a short segment) would
    # make a state unequal to itself
    step_keys = {(s.velocity, s.friction, s.samples) for s in fitted}
    others = [] if steps is None else [s for s in steady
                                       if (s.velocity, s.friction, s.samples) not in step_keys]
    for states, face, label in ((fitted, "k", "steady state +- standard error"
                                 if steps is None else "velocity steps (fitted)"),
                                (others, "none", "run-in and slides after holds")):
        if states:
            err = np.array([s.stderr for s in states])
            ax.errorbar(np.abs([s.velocity for s in states]),
                        [s.friction for s in states],
                        yerr=np.where(np.isfinite(err), err, 0.0), fmt="o", color="k",
                        mfc=face, ms=5, capsize=3, label=label)
    if not fitted:
        ax.legend(fontsize=8)
        return fig
    v = np.abs([s.velocity for s in fitted])
    mu = np.array([s.friction for s in fitted])
    err = np.array([s.stderr for s in fitted])
    if fit is None and len(fitted) >= 2 and np.unique(v).size >= 2:
        fit = a_minus_b(fitted)
    if fit is not None:
        xm, ym = _centroid(np.log(v), mu, err)
        vs = np.geomspace(v.min(), v.max(), 50) if v.max() > v.min() else v
        _fit_band(ax, vs, np.log(vs), xm, ym, fit,
                  f"a - b = {_fmt_slope(fit)} (per e-fold of v; n = {fit.points})")
    ax.legend(fontsize=8)
    return fig


def plot_healing(heals: list[Heal], fit: Slope | None = None, *,
                 title: str | None = None) -> Figure:
    """The friction gain ``delta mu`` after each hold against the hold time (log axis), and
    the line ``delta mu = dmu_c + beta (log10 t_h - log10 t_c)`` through the centroid of
    the holds (Marone 1998, eq. 6).

    ``fit``: ``beta`` from :func:`~ipsdem.analysis.friction.healing_rate`; computed from
    ``heals`` when None and there are two holds at least.
    """
    fig, ax = _log_axes("hold time [s]", "friction gain on reloading, delta mu [-]",
                        title or "Healing: friction gain against hold time")
    if not heals:
        _message(ax, "no hold between two slides")
        return fig
    th = np.array([h.hold_time for h in heals])
    gain = np.array([h.gain for h in heals])
    ax.plot(th, gain, "o", color="k", ms=5, label="holds")
    if fit is None and len(heals) >= 2 and np.unique(th).size >= 2:
        fit = healing_rate(heals)
    if fit is not None:
        xm, ym = _centroid(np.log10(th), gain)
        ts = np.geomspace(th.min(), th.max(), 50) if th.max() > th.min() else th
        _fit_band(ax, ts, np.log10(ts), xm, ym, fit,
                  f"beta = {_fmt_slope(fit)} per decade (n = {fit.points})")
    ax.legend(fontsize=8)
    return fig


def plot_velocity_profile(profile: VelocityProfile | None, band: ShearBand | None = None,
                          *, title: str | None = None) -> Figure:
    """The normalised x-velocity of each bin (``profile.normalised``: 0 at the bottom
    plate, 1 at the top one) against height, from plate to plate, with the heights at
    which it reaches 0.1 and 0.9 (``band``) and the band's width in the legend.
    ``profile`` None gives a figure that says there is no snapshot of a sliding plate."""
    fig = new_figure(4.8, 5.6)
    ax = fig.add_subplot()
    ax.set_xlabel("x-velocity / plate velocity [-]")
    ax.set_ylabel("height z [m]")
    ax.set_title(title or "Velocity profile across the layer")
    if profile is None:
        _message(ax, "no snapshot while a plate slides")
        return fig
    ax.plot(profile.normalised, profile.z, "o-", color="k", ms=3, lw=0.8,
            label="bin mean (volume-weighted)")
    ax.axvline(0.0, color="0.6", lw=0.6)
    ax.axvline(1.0, color="0.6", lw=0.6)
    ax.set_ylim(profile.edges[0], profile.edges[-1])
    if band is not None and math.isfinite(band.width):
        ax.axhspan(band.lower, band.upper, color=FIT_COLOUR, alpha=0.15, lw=0,
                   label=f"0.1 to 0.9: width {band.width:.3g} m")
    ax.legend(fontsize=8, loc="upper left")
    return fig


def sliding_profile(results) -> tuple[VelocityProfile, ShearBand] | None:
    """The profile and shear band of the last snapshot taken while the top plate slides
    (its glued spheres' mean x-velocity non-zero), of a results object or a list of
    snapshots; None without one."""
    snapshots = getattr(results, "snapshots", results)
    for snap in reversed(snapshots if isinstance(snapshots, list) else []):
        v = plate_velocity(snap)
        if v is not None and v != 0.0:
            profile = snapshot_profile(snap, plate_velocity=v)
            return profile, shear_band(profile.edges, profile.normalised)
    return None


def _get(results, name: str):
    """The time series ``name`` of a results object or a mapping, or None where absent."""
    series = getattr(results, "timeseries", results)
    try:
        return series[name] if name in series else None
    except TypeError:
        return None


def friction_figures(results, out_dir, *, fraction: float = 0.5, batches: int = 5,
                     snapshots=None) -> list[Path]:
    """Write the four figures (``friction_series``, ``steady_friction``, ``healing``,
    ``velocity_profile``; PNG and PDF) of a run to ``out_dir``; returns their paths.

    ``results``: a :class:`~ipsdem.io.results.Results` or a mapping of time series.  It
    needs ``time`` and ``friction`` (nothing is written without them); ``load_velocity``
    (the imposed velocity of each phase) gives the segments, the steady states and the holds;
    ``thickness`` and ``porosity`` are drawn where present; the velocity profile is that of
    :func:`sliding_profile` of ``snapshots`` (by default the results object's own; pass
    them with a mapping of time series).  ``fraction`` and
    ``batches``: as in :func:`~ipsdem.analysis.friction.steady_friction`.
    """
    t, mu = _get(results, "time"), _get(results, "friction")
    if t is None or mu is None:
        return []
    v = _get(results, "load_velocity")
    paths = save_figure(plot_friction_series(t, mu, velocity=v,
                                             thickness=_get(results, "thickness"),
                                             porosity=_get(results, "porosity")),
                        out_dir, NAMES[0])
    steady = steady_friction(mu, v, fraction, batches) if v is not None else []
    steps = steps_of(steady, v) if v is not None else []
    paths += save_figure(plot_steady_friction(steady, steps=steps), out_dir, NAMES[1])
    heals = holds(t, mu, v, fraction) if v is not None else []
    paths += save_figure(plot_healing(heals), out_dir, NAMES[2])
    found = sliding_profile(results if snapshots is None else list(snapshots))
    paths += save_figure(plot_velocity_profile(*(found or (None,))), out_dir, NAMES[3])
    return paths
