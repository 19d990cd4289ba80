"""Set B's numbers: the stress exponent of the rate per friction, and the friction ratio.

Set C reads its grain-size exponent the same way (:func:`exponent_numbers`, against
the radius instead of the stress).  Runs that differ in stress or radius compare by the
rate at one fixed Z, ``rate / Z = rate* sigma / r_min^3`` (docs/model.md 7.1,
derived; :meth:`ipsdem.experiments.common.RunData.rate_per_z`).
"""

from __future__ import annotations

import math

import numpy as np

from ipsdem.analysis.fits import power_law_fit
from ipsdem.experiments.common import SetData, fmt, group_by, number, pick_porosity
from ipsdem.experiments.paper_values import PAPER

__all__ = ["exponent_numbers", "summary_b"]


def _exponent(group, xkey: str, p: float, note: str) -> tuple[np.ndarray, np.ndarray, float,
                                                              float, str]:
    """``(x, rate / Z, exponent, stderr, note)`` of one friction's runs at porosity ``p``.

    The exponent is the least-squares slope of ``log(rate / Z)`` against
    ``log params[xkey]`` (:func:`ipsdem.analysis.fits.power_law_fit`).
    """
    xs = np.array([float(r.param(xkey)) for r in group])
    ys = np.array([r.rate_per_z(p) for r in group]) if math.isfinite(p) else np.full(
        len(group), np.nan)
    value = stderr = math.nan
    try:
        fit = power_law_fit(xs, ys)
        value, stderr = fit.exponent, fit.stderr
    except ValueError as err:
        note = (note + "; " if note else "") + f"no fit: {err}"
    if len(group) == 2 and math.isfinite(value):
        note = (note + "; " if note else "") + "two runs: no standard error"
    return xs, ys, value, stderr, note


def _friction_ratio(data: SetData, by_mu: dict, xkey: str, p: float, note: str,
                    target: float) -> tuple[dict, dict]:
    """The rate ratio of the lowest to the highest friction at equal ``params[xkey]``.

    At each value of ``xkey`` both frictions ran, ``d = mean(log rate_lo) - mean(log
    rate_hi)`` over each friction's samples there; the ratio is ``exp(mean(d))``, the
    geometric mean over the values (equal to that over every pair of runs at equal
    ``xkey`` when each value has the same samples), and its standard error
    ``ratio * sd(d) / sqrt(len(d))`` from the scatter between values (derived), which
    also holds any trend of the ratio with ``xkey`` (exponents that differ between the
    frictions).
    """
    mus = list(by_mu)
    lo_mu, hi_mu = mus[0], mus[-1]
    diffs = []
    if math.isfinite(p):
        lo, hi = group_by(by_mu[lo_mu], xkey), group_by(by_mu[hi_mu], xkey)
        for x in sorted(lo.keys() & hi.keys()):
            a = np.log([r.rate_per_z(p) for r in lo[x]])
            b = np.log([r.rate_per_z(p) for r in hi[x]])
            diffs.append(float(np.mean(a) - np.mean(b)))
    diffs = np.asarray(diffs, dtype=float)
    ratio = stderr = math.nan
    if diffs.size and np.all(np.isfinite(diffs)):
        ratio = float(np.exp(diffs.mean()))
        if diffs.size > 1:
            stderr = ratio * float(diffs.std(ddof=1)) / math.sqrt(diffs.size)
    if math.isfinite(p) and not diffs.size:
        note = (note + "; " if note else "") + f"no {xkey} common to both frictions"
    elif diffs.size == 1:
        note = (note + "; " if note else "") + f"one {xkey} value: no standard error"
    paper_ratio = PAPER[data.set].get("friction_ratio")
    if paper_ratio is not None:
        note = (note + "; " if note else "") + (f"the paper: 'about {paper_ratio:g}x lower' "
                                                "(about half an order of magnitude); "
                                                "approximate")
    n = number("friction_ratio",
               f"rate ratio friction {fmt(lo_mu)} / {fmt(hi_mu)} (geometric mean "
               f"over {diffs.size} {xkey} values)", ratio, paper_ratio, porosity=p,
               paper_porosity=target, stderr=None if math.isnan(stderr) else stderr,
               note=note)
    return n, {"porosity": p, "ratios": np.exp(diffs).tolist()}


def _by_sample(group, xkey: str, p: float) -> dict:
    """With several samples, the exponent of each alone, ``{seed: {"exponent", "stderr"}}``
    (empty with one): what a set of one sample a setting, as the paper's, would give; the
    spread between them is the scatter its fit's error does not hold."""
    seeds = group_by(group, "seed")
    if len(seeds) < 2:
        return {}
    out = {}
    for seed, runs in seeds.items():
        if len(runs) >= 2:
            _, _, value, stderr, _ = _exponent(runs, xkey, p, "")
            out[f"{seed}"] = {"exponent": value, "stderr": stderr}
    return out


def _contact_state(group, p: float) -> dict:
    """Where the runs stand, the mean over them: the porosity they started creep from, and
    at the porosity ``p`` they are compared at the mean contact stress over the applied
    stress and the coordination number, each the median of the samples within 0.1 %.  Runs
    whose samples were made otherwise (looser, at another friction) reach ``p`` with other
    contacts, and so at another rate."""
    def mean(values):
        values = [v for v in values if math.isfinite(v)]
        return float(np.mean(values)) if values else math.nan

    if not math.isfinite(p):
        return {}
    return {"start_porosity": mean([r.start_porosity for r in group]),
            "contact_stress_over_stress": mean([r.median_near("mean_contact_stress", p)
                                                / r.stress for r in group]),
            "coordination": mean([r.median_near("coordination", p) for r in group])}


def exponent_numbers(data: SetData, xkey: str, xname: str, paper_value, paper_stderr,
                     label: str) -> tuple[list, dict]:
    """Power-law exponent of rate/Z against params[xkey] per friction (sets B, C).

    All runs are compared at one porosity (the paper's, or the nearest that all
    reached), so that the friction ratio compares too; when the frictions share
    no porosity range, each friction's runs at their own.
    """
    target = PAPER[data.set]["porosity"]
    out, details = [], {}
    runs = [r for r in data.usable if r.param(xkey) is not None]
    by_mu = group_by(runs, "friction")
    p_all, note_all = pick_porosity(target, runs, "the runs")
    for mu, group in by_mu.items():
        p, note = p_all, note_all
        if not math.isfinite(p_all):  # the frictions do not overlap: each at its own porosity
            p, note = pick_porosity(target, group, f"the runs at friction {fmt(mu)}")
            note = "; ".join(s for s in ("the frictions share no porosity range, so this "
                                         "friction's runs are compared at their own", note) if s)
        xs, ys, value, stderr, note = _exponent(group, xkey, p, note)
        extra = ("" if mu == min(by_mu) or paper_stderr is None else
                 "the paper: the same slope as at friction 0.01 (no separate value)")
        out.append(number(f"{xname}_exponent_mu={fmt(mu)}",
                          f"{label}, friction {fmt(mu)} ({len(group)} "
                          f"run{'s' if len(group) != 1 else ''})", value,
                          paper_value, stderr=stderr, paper_stderr=paper_stderr, porosity=p,
                          paper_porosity=target,
                          note="; ".join(s for s in (note, extra) if s)))
        details[f"friction={fmt(mu)}"] = {
            "porosity": p, xkey: xs.tolist(), "rate_per_z": ys.tolist(),
            "exponent": value, "stderr": stderr, **_contact_state(group, p),
            "by_sample": _by_sample(group, xkey, p)}
    if not by_mu:
        out.append(number(f"{xname}_exponent", label, math.nan, paper_value,
                          note="no run with a rate curve"))
    if len(by_mu) >= 2:  # the effect of friction at equal x
        n, details["friction_ratio"] = _friction_ratio(data, by_mu, xkey, p_all, note_all,
                                                       target)
        out.append(n)
    return out, details


def summary_b(data: SetData) -> tuple[list, dict]:
    """Set B's numbers: the stress exponent n of rate ~ stress^n per friction, and the
    friction ratio."""
    paper = PAPER["B"]
    return exponent_numbers(data, "stress", "stress", paper["stress_exponent"],
                            paper["stress_exponent_stderr"],
                            "stress exponent n of rate ~ stress^n")
