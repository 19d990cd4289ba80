"""Set D's numbers: the drop of the log10 rate from the lowest to the highest friction.

The frictions start from one sample (per seed), so their rate* curves (docs/model.md
7.1) compare directly: ``log10 rate*(mu_min) - log10 rate*(mu_max)`` at each
of the paper's porosities (docs/model.md 12), one drop a sample, their mean and
standard error over the samples.
"""

from __future__ import annotations

import math

import numpy as np

from ipsdem.experiments.common import (
    SetData,
    common_range,
    fmt,
    group_by,
    number,
    over_samples,
    pick_porosity,
    seed_of,
)
from ipsdem.experiments.paper_values import FRICTION_POROSITIES, PAPER

__all__ = ["summary_d"]


def _drop(lo_run, hi_run, p_target: float, paper_value: float, ends: str) -> dict:
    """One sample's ``log10 rate*(lo_run) - log10 rate*(hi_run)`` at ``p_target`` (or the
    nearest porosity both reached; the paper's measure, docs/model.md 12)."""
    p, note = pick_porosity(p_target, [lo_run, hi_run], f"the runs at {ends}")
    drop = (float(np.log10(lo_run.rate_star(p)) - np.log10(hi_run.rate_star(p)))
            if math.isfinite(p) else math.nan)
    return number(f"log10_drop_{p_target:.2f}", "", drop, paper_value, porosity=p,
                  paper_porosity=p_target, note=note)


def summary_d(data: SetData) -> tuple[list, dict]:
    """Set D's numbers (the log10 drops) and details (rate* against friction at the
    porosities of the paper's Figure 5b, and the porosity range all runs share)."""
    paper = PAPER["D"]
    runs = [r for r in data.usable if r.param("friction") is not None]
    out, details = [], {}
    by_mu = group_by(runs, "friction")
    if len(by_mu) < 2:
        for p, v in paper["log10_drop"].items():
            out.append(number(f"log10_drop_{p:.2f}", f"log10 rate drop at {100 * p:.0f} %",
                              math.nan, v, porosity=None, paper_porosity=p,
                              note="fewer than two frictions with a rate curve"))
        return out, details
    mus = list(by_mu)
    ends = f"friction {fmt(mus[0])} to {fmt(mus[-1])}"
    lo_paper, hi_paper = paper["frictions"]
    end_note = ("" if (mus[0], mus[-1]) == paper["frictions"] else
                f"the paper compares {lo_paper:g} with {hi_paper:.1f}; "
                f"here {fmt(mus[0])} with {fmt(mus[-1])}")
    # one drop per sample (seed) that has both end frictions
    his = {seed_of(r): r for r in by_mu[mus[-1]]}
    pairs = [(lo, his[seed_of(lo)]) for lo in by_mu[mus[0]] if seed_of(lo) in his]
    for p_target, v in paper["log10_drop"].items():
        each = [_drop(lo_run, hi_run, p_target, v, ends) for lo_run, hi_run in pairs]
        if not each:
            each = [number(f"log10_drop_{p_target:.2f}", "", math.nan, v,
                           paper_porosity=p_target,
                           note="no sample has both end frictions")]
        out.append(over_samples(each, f"log10 rate({fmt(mus[0])}) - log10 rate("
                                f"{fmt(mus[-1])})", note=end_note))
    # rate against friction at every porosity of the paper's figure
    phi = np.asarray(FRICTION_POROSITIES)
    rates = {f"{m:g}": [float(x) for x in np.atleast_1d(by_mu[m][0].rate_star(phi))]
             for m in mus}
    details["rate_star_vs_friction"] = {"porosity": phi.tolist(), "rate_star": rates}
    # the contacts the rates come from: mean contact stress over the applied stress
    details["contact_stress_vs_friction"] = {
        "porosity": phi.tolist(),
        "contact_stress_over_stress": {
            f"{m:g}": [by_mu[m][0].median_near("mean_contact_stress", float(x))
                       / by_mu[m][0].stress for x in phi] for m in mus}}
    lo, hi = common_range(runs)
    details["common_porosity_range"] = [lo, hi]
    return out, details
