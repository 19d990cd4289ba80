"""Set A's numbers: the comparison with wet halite in real units (docs/model.md 12).

Per run: the porosity at the start of pressure solution and the lowest one reached, the
real strain rate for the low, mean and high Z_d of wet halite at porosities in the
paper's 30-37 % range, beside the simple cubic model (docs/model.md 10), and the real time
each Z_d takes to the experiments' final porosity, beside their hour; for sister samples
(runs with the same parameters), the spread of their rates.
"""

from __future__ import annotations

import json
import math

import numpy as np

from ipsdem.analysis.rates import time_to_porosity
from ipsdem.analysis.statistics import ESTIMATES, analytical_curve, real_units_from_star
from ipsdem.experiments.common import RunData, SetData, number, pick_porosity
from ipsdem.experiments.paper_values import PAPER, SET_A_REAL
from ipsdem.model.kinetics import z_from_material

__all__ = ["SET_A_POROSITIES", "analytical_rates", "real_rates", "summary_a"]

#: Porosities at which set A's real rates are reported (in the paper's 30-37 % range).
SET_A_POROSITIES = (0.37, 0.35, 0.32, 0.30)


def _real(data: SetData) -> dict:
    """Set A's real material: the manifest's ``real`` entry over the paper's."""
    return {**SET_A_REAL, **(data.real or {})}


def real_rates(data: SetData, run: RunData, porosities=None) -> dict:
    """Set A in real units: ``{estimate: (porosity, rate [1/s])}`` for low, mean, high Z_d.

    ``rate_real = rate* Z_d(T) sigma / r_real^3`` (docs/model.md 7.1) on the
    run's rate* curve (``porosities`` None) or at ``porosities``
    (:func:`ipsdem.analysis.statistics.real_units_from_star`; the run's stress
    as it is, NaN rates where it is unknown).
    """
    real = _real(data)
    if run.curve is None:
        return {}
    if porosities is None:
        phi, star = run.curve.porosity, run.curve.rate
    else:
        phi = np.asarray(porosities, dtype=float)
        star = run.rate_star(phi)
    return real_units_from_star(phi, star, run.stress, real["radius"], real["temperature"],
                                material=real["material"])


def analytical_rates(data: SetData, run: RunData, porosity) -> dict:
    """The simple cubic model's real rate [1/s] (low, mean, high Z_d) at ``porosity``.

    :func:`ipsdem.analysis.statistics.analytical_curve` (docs/model.md 10).
    Grain radius: the real radius of r_min times ``r_mean / r_min`` of the run.
    """
    real = _real(data)
    radius = real["radius"] * (run.r_mean / run.r_min)
    return analytical_curve(porosity, run.stress, radius, real["temperature"],
                            material=real["material"])


def real_times_to(data: SetData, run: RunData, porosity: float) -> dict:
    """``{estimate: seconds}``: the real time from the start of pressure solution until the
    run's porosity first falls to ``porosity``, for the low, mean and high Z_d:
    ``t_real = t* r_real^3 / (Z_d sigma)`` (docs/model.md 7.1; NaN where not reached)."""
    real = _real(data)
    t_star = time_to_porosity(run.results, porosity, "star")
    return {est: t_star * real["radius"] ** 3
            / (z_from_material(real["material"], real["temperature"], est) * run.stress)
            for est in ESTIMATES}


def _time_numbers(data: SetData, run: RunData, tag: str) -> tuple[list, dict]:
    """The real time to the experiments' final porosity for each Z_d, beside their hour."""
    paper = PAPER["A"]
    target, sd = paper["experiment_porosity"], paper["experiment_porosity_sd"]
    hours = paper["experiment_time"] / 3600.0
    times = real_times_to(data, run, target)
    out = []
    for est, seconds in times.items():
        note = ("" if math.isfinite(seconds) else
                f"not reached: the run went from {100 * run.start_porosity:.2f} to "
                f"{100 * run.min_porosity:.2f} %")
        out.append(number(
            f"real_time_to_{target:.4f}_{est}{tag}",
            f"real time from the start of pressure solution to {100 * target:.2f} %, "
            f"{est} Z_d{tag}", seconds, paper["experiment_time"], unit="s", porosity=target,
            note=note + ("; " if note else "") +
            f"the experiments: {100 * target:.2f} +- {100 * sd:.2f} % after about "
            f"{hours:g} h, from about 43 % (this run: from {100 * run.start_porosity:.2f} %)"))
    return out, {f"{target:.4f}": times}


def _run_numbers(data: SetData, run: RunData, tag: str) -> tuple[list, dict]:
    """One run's start and end porosity and its real rates: ``(numbers, details)``."""
    paper = PAPER["A"]
    final = paper["final_porosity"]
    lo_range, hi_range = paper["compare_range"]
    out = [number(f"start_porosity{tag}", f"porosity at the start of pressure solution{tag}",
                  run.start_porosity, paper["start_porosity"], unit="porosity",
                  note=f"the paper: about {100 * paper['start_porosity']:.1f} % "
                       f"(its text: 41 %)")]
    reached = run.min_porosity
    note = ("" if reached <= final + 1e-3 else
            f"the run stopped at {100 * reached:.2f} %, above the paper's ~{100 * final:.0f} %")
    out.append(number(f"final_porosity{tag}", f"lowest porosity reached{tag}", reached,
                      final, unit="porosity",
                      note=note or f"the paper ran to about {100 * final:.0f} %"))
    rates = real_rates(data, run, SET_A_POROSITIES)
    ana = analytical_rates(data, run, np.asarray(SET_A_POROSITIES))
    lo, hi = float(run.curve.porosity.min()), float(run.curve.porosity.max())
    for est in ESTIMATES:
        for k, p in enumerate(SET_A_POROSITIES):
            value = float(rates[est][1][k])
            note = ("" if math.isfinite(value) else
                    f"not reached: the run's rates span {100 * lo:.2f}-{100 * hi:.2f} %")
            out.append(number(f"real_rate_{est}_{p:.2f}{tag}",
                              f"real strain rate, {est} Z_d, at {100 * p:.0f} %{tag}",
                              value, None, unit="1/s", porosity=p,
                              reference=float(ana[est][k]),
                              reference_label="simple cubic model (docs/model.md 10)",
                              note=note + ("; " if note else "") +
                              "the paper shows these as curves against the experiments "
                              "(Figure 2), which they bracket at "
                              f"{100 * lo_range:.0f}-{100 * hi_range:.0f} %"))
    details = {"real_rates": {est: {f"{p:.2f}": float(v) for p, v in
                                    zip(SET_A_POROSITIES, rates[est][1])}
                              for est in rates},
               "simple_cubic": {est: {f"{p:.2f}": float(v) for p, v in
                                      zip(SET_A_POROSITIES, ana[est])}
                                for est in ana}}
    times, details["real_time_to"] = _time_numbers(data, run, tag)
    return out + times, details


def _sister_numbers(runs) -> list:
    """The spread of the rate between sister samples (runs with the same parameters):
    ``(max - min) / mean`` of their rate* at one porosity (docs/model.md 12)."""
    paper = PAPER["A"]
    at = paper["sister_porosity"]
    groups: dict = {}
    for run in runs:
        groups.setdefault(json.dumps(run.params, sort_keys=True, default=str), []).append(run)
    out = []
    for group in groups.values():
        if len(group) < 2:
            continue
        p, note = pick_porosity(at, group, "the sister samples")
        vals = np.array([r.rate_star(p) for r in group]) if math.isfinite(p) else np.array([])
        spread = (float((vals.max() - vals.min()) / vals.mean())
                  if vals.size and np.all(np.isfinite(vals)) else math.nan)
        out.append(number("sister_spread", f"spread of the rate between {len(group)} sister "
                          f"samples, (max - min) / mean", spread, paper["sister_spread"],
                          unit="-", porosity=p, paper_porosity=at,
                          note=(note + "; " if note else "")
                          + f"the paper: within {100 * paper['sister_spread']:.0f} %"))
    return out


def summary_a(data: SetData) -> tuple[list, dict]:
    """Set A's numbers and details (the real rates and the simple cubic model's, per run)."""
    runs = data.usable
    out, details = [], {}
    if not data.real:
        data.notes.append(f"the manifest has no 'real' entry: real units use "
                          f"r = {1e6 * SET_A_REAL['radius']:g} um, "
                          f"T = {SET_A_REAL['temperature']:g} K, {SET_A_REAL['material']} "
                          f"(docs/model.md 4)")
    for run in runs:
        tag = f" ({run.name})" if len(runs) > 1 else ""
        numbers, details[run.name] = _run_numbers(data, run, tag)
        out.extend(numbers)
    out.extend(_sister_numbers(runs))
    if not runs:
        out.append(number("real_rate", "real strain rate", math.nan, None, unit="1/s",
                          note="no run with a rate curve"))
    return out, details
