"""Set E's numbers: crossovers between size distributions, and the particle stress PDFs.

Set E compares size distributions of the same mean radius, so its rates are
``rate* (r_mean / r_min)^3``, the rate* of the mean radius (docs/model.md 7.1,
derived; :meth:`ipsdem.experiments.common.RunData.rate_star_mean`).  The numbers
(docs/model.md 12): the porosity where the rate curve of the widest distribution
crosses the narrowest's, the same for the bulk contact parameter omega, their
difference, and how the distribution of the average particle stress shifts and
narrows as porosity falls (docs/model.md 8.3).
"""

from __future__ import annotations

import math

import numpy as np

from ipsdem.analysis.fits import crossover_porosity
from ipsdem.analysis.rates import interp_log_rate, select_samples
from ipsdem.analysis.statistics import (
    largest_share,
    omega_terms,
    particle_stresses,
    shared_bin_pdfs,
    snapshots_at_porosities,
)
from ipsdem.experiments.common import (
    RATE_STEP,
    RunData,
    SetData,
    fmt,
    group_by,
    number,
    over_samples,
    seed_of,
)
from ipsdem.experiments.paper_values import PAPER, PDF_POROSITIES, REFERENCE_POROSITY

__all__ = ["OMEGA_WIDTH", "PDF_PERCENTILE", "omega_curve", "set_stress_pdfs", "summary_e"]

#: Width of the running median of omega over porosity (0.5 %, the paper's sampling).
OMEGA_WIDTH = 5e-3
#: The stress distributions' common bins reach the largest 99.5th percentile of
#: s_j / s_ref over the snapshots (see :func:`ipsdem.analysis.statistics.shared_bin_pdfs`).
PDF_PERCENTILE = 99.5


# ------------------------------------------------------------------ curves and crossings
def omega_curve(run: RunData, step: float = RATE_STEP, width: float = OMEGA_WIDTH):
    """``(porosity (K,), omega (K,))``: running median of omega over porosity windows.

    Over the pressure-solution samples, the median of omega [Pa m^-2] of the
    samples within ``width / 2`` of each porosity on a grid of ``step``
    (geometric median via the log); grid points with no sample are dropped.
    """
    res = run.results
    if res is None or "omega" not in res.timeseries:
        return np.array([]), np.array([])
    mask = select_samples(res)
    phi = np.asarray(res["porosity"], dtype=float)[mask]
    om = np.asarray(res["omega"], dtype=float)[mask]
    ok = np.isfinite(phi) & np.isfinite(om) & (om > 0)
    phi, om = phi[ok], om[ok]
    if phi.size < 2:
        return np.array([]), np.array([])
    grid = np.arange(math.ceil(phi.max() / step), math.floor(phi.min() / step) - 1, -1) * step
    order = np.argsort(phi)
    ps, logs = phi[order], np.log(om[order])
    lo = np.searchsorted(ps, grid - width / 2, side="left")
    hi = np.searchsorted(ps, grid + width / 2, side="right")
    keep = hi > lo
    values = np.array([math.exp(float(np.median(logs[a:b]))) for a, b in zip(lo[keep], hi[keep])])
    return grid[keep], values


def rate_mean_curve(run: RunData):
    """``(porosity (K,), rate* (r_mean / r_min)^3 (K,))`` on the run's rate* curve.

    The rate* of the mean radius (docs/model.md 7.1, derived), so that size
    distributions of the same mean radius compare.
    """
    return run.curve.porosity, run.rate_star_mean(run.curve.porosity)


def _crossover(phi_a, a, phi_b, b, step=RATE_STEP):
    """All crossings (falling porosity) of two curves on their common grid.

    Both curves interpolated in log on the multiples of ``step`` inside the porosity
    range they share, then :func:`ipsdem.analysis.fits.crossover_porosity`.  Returns
    ``(crossings, (lowest, highest) shared porosity)``, NaN where they share none.
    """
    if len(phi_a) < 2 or len(phi_b) < 2:
        return np.array([]), (math.nan, math.nan)
    lo = max(np.min(phi_a), np.min(phi_b))
    hi = min(np.max(phi_a), np.max(phi_b))
    if lo >= hi:
        return np.array([]), (math.nan, math.nan)
    grid = np.arange(math.floor(hi / step), math.ceil(lo / step) - 1, -1) * step
    grid = grid[(grid <= hi + 1e-12) & (grid >= lo - 1e-12)]
    ya = interp_log_rate(phi_a, a, grid)
    yb = interp_log_rate(phi_b, b, grid)
    return crossover_porosity(grid, ya, yb, "all"), (float(lo), float(hi))


def _narrow_of(run: RunData, narrowest: list) -> RunData:
    """The narrowest distribution's run of the same sample (seed) as ``run``, else its first."""
    same = [r for r in narrowest if seed_of(r) == seed_of(run)]
    return (same or narrowest)[0]


def _order(run: RunData, narrow: RunData, span, curve_a, curve_b) -> str:
    """Which of the two curves is above at the top of their shared range (for the notes)."""
    lo, hi = span
    if not math.isfinite(hi):
        return ""
    ra = interp_log_rate(*curve_a, hi - RATE_STEP / 2)
    rb = interp_log_rate(*curve_b, hi - RATE_STEP / 2)
    if not (math.isfinite(ra) and math.isfinite(rb)):
        return "order unknown"
    return (f"cv {fmt(run.param('cv'))} {'faster' if ra > rb else 'slower'} "
            f"than cv {fmt(narrow.param('cv'))}")


def _crossing_number(key, label, crossings, span, paper, faster_first, *, note=""):
    """The first crossing as porosity falls as a summary number (NaN with a note if none)."""
    lo, hi = span
    notes = [note] if note else []
    if not math.isfinite(lo):
        value = math.nan
        notes.append("the curves share no porosity range")
    elif crossings.size == 0:
        value = math.nan
        notes.append(f"no crossing between {100 * hi:.2f} and {100 * lo:.2f} % "
                     f"({faster_first} throughout)")
    else:
        value = float(crossings[0])
        if crossings.size > 1:
            notes.append(f"{crossings.size} crossings (at "
                         + ", ".join(f"{100 * c:.2f}" for c in crossings)
                         + " %); the first as porosity falls is given")
    return number(key, label, value, paper, unit="porosity", note="; ".join(notes))


def _crossing(run: RunData, narrow: RunData, curve, key: str, paper_value: float,
              label: str = "", note: str = "") -> dict:
    """The crossover of ``curve`` (:func:`rate_mean_curve` or :func:`omega_curve`) of
    ``run`` with that of its narrow run, as a summary number."""
    a, b = curve(run), curve(narrow)
    crossings, span = _crossover(*a, *b)
    return _crossing_number(key, label, crossings, span, paper_value,
                            _order(run, narrow, span, a, b), note=note)


def _crossover_numbers(by_cv: dict) -> tuple[list, dict]:
    """The crossovers of the widest distribution (one a sample, against the narrowest
    distribution's run of the same sample), their shift, and those of the other
    distributions: ``(numbers, {"rate": ..., "omega": ...} crossings by cv)``."""
    paper = PAPER["E"]
    cvs = list(by_cv)
    narrowest = by_cv[cvs[0]]
    vs = f"cv {fmt(cvs[-1])} vs {fmt(cvs[0])}"
    rate_each, omega_each = [], []
    for w in by_cv[cvs[-1]]:
        narrow = _narrow_of(w, narrowest)
        rate_each.append(_crossing(w, narrow, rate_mean_curve, "rate_crossover",
                                   paper["rate_crossover"]))
        omega_each.append(_crossing(w, narrow, omega_curve, "omega_crossover",
                                    paper["omega_crossover"]))
    out = [over_samples(rate_each, f"crossover porosity of the rate, {vs}",
                        note=f"the paper: about {100 * paper['rate_crossover']:.0f} %"),
           over_samples(omega_each, f"crossover porosity of omega, {vs}",
                        note=f"the paper: about {100 * paper['crossover_shift']:.0f} % "
                             f"below the rate's, i.e. about "
                             f"{100 * paper['omega_crossover']:.0f} %")]
    shifts = [number("crossover_shift", "", a["value"] - b["value"], paper["crossover_shift"],
                     unit="porosity",
                     note="" if math.isfinite(a["value"] - b["value"])
                     else "a crossover is missing")
              for a, b in zip(rate_each, omega_each)]
    out.append(over_samples(shifts, "rate crossover minus omega crossover"))
    for cv in cvs[1:-1]:
        run = by_cv[cv][0]
        out.append(_crossing(run, _narrow_of(run, narrowest), rate_mean_curve,
                             f"rate_crossover_cv={fmt(cv)}", paper["rate_crossover"],
                             f"crossover porosity of the rate, cv {fmt(cv)} vs {fmt(cvs[0])}",
                             note=f"the paper gives one crossover, about "
                                  f"{100 * paper['rate_crossover']:.0f} %"))
    crossings = {"rate": {}, "omega": {}}
    for cv in cvs[1:]:
        run = by_cv[cv][0]
        narrow = _narrow_of(run, narrowest)
        crossings["rate"][f"{cv:g}"] = _crossover(*rate_mean_curve(run),
                                                  *rate_mean_curve(narrow))[0].tolist()
        crossings["omega"][f"{cv:g}"] = _crossover(*omega_curve(run),
                                                   *omega_curve(narrow))[0].tolist()
    return out, crossings


# ------------------------------------------------------------------ stress distributions
def _spread_snapshots(res, count: int = 4) -> dict | None:
    """Up to ``count`` pressure-solution snapshots spread evenly (by rank) over the
    porosity range reached, ``{porosity: snapshot}`` falling; None if fewer than two."""
    snaps = list(snapshots_at_porosities(
        res, [float(s["porosity"]) for s in res.snapshots], tol=1e-12).values())
    snaps = sorted({id(s): s for s in snaps if s is not None}.values(),
                   key=lambda s: -float(s["porosity"]))
    if len(snaps) < 2:
        return None
    pick = np.unique(np.linspace(0, len(snaps) - 1, min(count, len(snaps))).round()
                     .astype(int))
    return {float(snaps[k]["porosity"]): snaps[k] for k in pick}


def set_stress_pdfs(run: RunData, targets=PDF_POROSITIES, bins=40, tol: float = 0.005,
                    fallback: bool = True):
    """Particle stress PDFs of a run at ``targets``: ``({porosity: StressPDF or None}, note)``.

    ``s_ref`` is the mean particle stress of the snapshot nearest 35 %
    (docs/model.md 8.3); without one within ``tol``, the pressure-solution
    snapshot of highest porosity, and the note says so.  With ``fallback``,
    a run that passed fewer than two of the ``targets`` gets up to four of
    its pressure-solution snapshots spread over the porosity range it
    reached instead (keyed by their porosities; the note says so).

    The distributions are those of
    :func:`ipsdem.analysis.statistics.shared_bin_pdfs`: ``bins`` equal bins up
    to the largest 99.5th percentile (:data:`PDF_PERCENTILE`), and a snapshot
    without loaded contacts gives None, not an error.
    """
    picked, s_ref, note = pdf_snapshots(run, targets, tol, fallback)
    if not math.isfinite(s_ref):
        return {t: None for t in targets}, note
    out = shared_bin_pdfs(picked, s_ref, int(bins), percentile=PDF_PERCENTILE, errors="none")
    missing = [t for t, v in out.items() if v is None]
    if missing:
        note = (note + "; " if note else "") + "no snapshot at " + ", ".join(
            f"{100 * t:.0f} %" for t in missing)
    return out, note


def pdf_snapshots(run: RunData, targets=PDF_POROSITIES, tol: float = 0.005,
                  fallback: bool = True) -> tuple[dict, float, str]:
    """The snapshots :func:`set_stress_pdfs` reads: ``({porosity: snapshot or None}, s_ref,
    note)``, ``s_ref`` NaN (and the note saying why) where there is no reference."""
    res = run.results
    if res is None or not res.snapshots:
        return {t: None for t in targets}, math.nan, "no snapshots"
    ref = snapshots_at_porosities(res, (REFERENCE_POROSITY,), tol)[REFERENCE_POROSITY]
    note = ""
    if ref is None:
        # nearest to porosity 1 within 1: the pressure-solution snapshot of highest porosity
        ref = snapshots_at_porosities(res, (1.0,), tol=1.0)[1.0]
        if ref is None:
            return {t: None for t in targets}, math.nan, "no pressure-solution snapshot"

        note = (f"no snapshot near {100 * REFERENCE_POROSITY:.0f} %: s_ref from the snapshot "
                f"at {100 * float(ref['porosity']):.2f} %")
    try:
        # the mean s_j, as analysis.statistics.reference_stress, except that a reference
        # without loaded contacts gives NaN here (so no distribution at all) and no error
        s_ref = float(particle_stresses(ref).mean())
    except (ValueError, KeyError):
        return ({t: None for t in targets}, math.nan,
                "the reference snapshot has no loaded contacts")
    picked = snapshots_at_porosities(res, targets, tol)
    if fallback and sum(v is not None for v in picked.values()) < 2:
        # the run did not pass two of the targets: up to four snapshots over the range reached
        spread = _spread_snapshots(res)
        if spread is not None:
            picked = spread
            note = (note + "; " if note else "") + (
                "fewer than two of " + ", ".join(f"{100 * t:.0f}" for t in targets)
                + " % reached: distributions at " + ", ".join(f"{100 * t:.1f}" for t in picked)
                + " % instead")
    return picked, s_ref, note


def _spread(values: np.ndarray) -> float:
    """The robust relative width of a distribution: interquartile range over median
    (derived; one particle whose fresh contact has a tiny area can reach 20 times the
    mean stress and dominate the standard deviation, not the quartiles)."""
    q1, q2, q3 = np.percentile(values, [25.0, 50.0, 75.0])
    return float((q3 - q1) / q2)


def _pdf_numbers(cv, run: RunData) -> tuple[list, dict]:
    """The ratios of the mean and relative width (std/mean, and interquartile range over
    median) of the particle stress from the first to the last snapshot porosity of one
    distribution: ``(numbers, details)``."""
    pdfs, note = set_stress_pdfs(run)
    stats = {f"{t:.4f}": (None if pdf is None else
                          {"mean": float(pdf.values.mean()),
                           "cv": float(pdf.values.std() / pdf.values.mean()),
                           "iqr_over_median": _spread(pdf.values),
                           "max_over_mean": float(pdf.values.max() / pdf.values.mean()),
                           "particles": int(pdf.values.size)})
             for t, pdf in pdfs.items()}
    details = {"stats": stats, "note": note}
    have = [(t, pdf) for t, pdf in pdfs.items() if pdf is not None]
    if len(have) >= 2:
        (_, p0), (t1, p1) = have[0], have[-1]
        m = float(p1.values.mean() / p0.values.mean())
        w = float((p1.values.std() / p1.values.mean()) / (p0.values.std() / p0.values.mean()))
        q = _spread(p1.values) / _spread(p0.values)
        porosity = t1
    else:
        m = w = q = math.nan
        porosity = None
        note = (note + "; " if note else "") + "fewer than two snapshot porosities"
    span = (f" from {100 * have[0][0]:.1f} to {100 * have[-1][0]:.1f} %"
            if len(have) >= 2 else "")
    out = [number(f"pdf_mean_ratio_cv={fmt(cv)}",
                  f"mean particle stress, ratio{span}, cv {fmt(cv)}", m, None,
                  porosity=porosity, note=note, paper_says="falls (< 1)"),
           number(f"pdf_width_ratio_cv={fmt(cv)}",
                  f"relative width (std/mean) of particle stress, ratio{span}, "
                  f"cv {fmt(cv)}", w, None, porosity=porosity, note=note,
                  paper_says="narrows (< 1)"),
           number(f"pdf_spread_ratio_cv={fmt(cv)}",
                  f"interquartile range / median of particle stress, ratio{span}, "
                  f"cv {fmt(cv)}", q, None, porosity=porosity, note=note,
                  paper_says="narrows (< 1)")]
    return out, details


def _omega_tail(run: RunData, count: int = 10) -> dict:
    """How few contacts make omega, at the snapshots of the stress distributions
    (:func:`pdf_snapshots`):
    ``{porosity: {"contacts", "largest_share" (of the sum, the ``count`` largest terms),
    "median_over_mean"}}``.  A mean that a handful of contacts makes (fresh contacts,
    whose tiny area gives ``Fn,z / A^2`` thousands of times the median) crosses another
    run's many times over: this says how much."""
    out = {}
    for t, snap in pdf_snapshots(run)[0].items():
        if snap is None:
            continue
        w = omega_terms(snap)
        if w.size:
            out[f"{t:.4f}"] = {"contacts": int(w.size),
                               "largest_share": largest_share(w, count),
                               "median_over_mean": float(np.median(w) / w.mean())}
    return out


# ------------------------------------------------------------------ the set
def summary_e(data: SetData) -> tuple[list, dict]:
    """Set E's numbers and details (every distribution's crossings, and its stress
    distributions' statistics)."""
    paper = PAPER["E"]
    runs = [r for r in data.usable if r.param("cv") is not None]
    out, details = [], {}
    by_cv = group_by(runs, "cv")
    if len(by_cv) < 2:
        out.append(number("rate_crossover", "crossover porosity of the rate, widest vs "
                          "narrowest distribution", math.nan, paper["rate_crossover"],
                          note="fewer than two size distributions with a rate curve"))
        out.append(number("omega_crossover", "crossover porosity of omega", math.nan,
                          paper["omega_crossover"], note="fewer than two size distributions"))
        return out, details
    out, details["crossings"] = _crossover_numbers(by_cv)
    # the stress distributions: shift to lower stress and narrow as porosity falls
    details["stress_pdf"], details["omega_terms"] = {}, {}
    for cv, group in by_cv.items():
        numbers, details["stress_pdf"][f"{cv:g}"] = _pdf_numbers(cv, group[0])
        out.extend(numbers)
        details["omega_terms"][f"{cv:g}"] = _omega_tail(group[0])
    return out, details
