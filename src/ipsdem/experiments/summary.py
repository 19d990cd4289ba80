"""The key numbers of a simulation set (A to E), next to the paper's.

A set directory holds ``manifest.json`` (written by the preset runner) and
one results file per run::

    {"set": "B", "quick": true, "title": "...",
     "runs": [{"name": ..., "results": "NAME.h5", "params": {...},
               "status": "complete", "wall_seconds": 123.4, "steps": 456789}],
     "real": {"radius": 31.5e-6, "temperature": 313.15, "material": "halite"}}

:func:`summarize` computes the set's numbers (docs/model.md 12) and
writes ``summary.json`` beside the manifest.  Every number is a dict::

    {"key", "label", "unit" ("porosity": a porosity as a fraction), "value",
     "stderr", "paper", "paper_stderr",
     "abs_diff" (value - paper), "rel_diff" ((value - paper) / |paper|),
     "porosity" (where it was taken), "paper_porosity", "reference",
     "reference_label", "paper_says" (the paper's words where it gives no number,
     such as "falls (< 1)"), "note"}

A number that cannot be computed (a run that did not reach the porosity,
too few runs, a missing file) is NaN in the returned dict and ``null`` in
``summary.json``, and its ``note`` says why.  When a run set did not reach
the paper's porosity, the number is taken at the nearest porosity that all
the runs concerned reached, and the note says so (it is then not strictly
comparable with the paper's).

How rates are compared between runs (derived; docs/model.md 7.1): every
rate is taken from the dimensionless rate* curve,
``rate* = rate r_min^3 / (Z sigma)``, which does not depend on the model's
Z, so runs with adaptive Z compare like runs with one fixed Z.  Where runs
differ in stress or radius (sets B and C), the rate at one fixed Z is
``rate / Z = rate* sigma / r_min^3``; exponents and ratios do not depend on
which Z.  Set E compares size distributions of the same mean radius, so its
rates are ``rate* (r_mean / r_min)^3``, the rate* of the mean radius (the
model rate at fixed Z and stress divided by ``Z sigma / r_mean^3``).

The set's own numbers are computed in one module a set, on top of
:mod:`ipsdem.analysis`: :mod:`~ipsdem.experiments.set_a` to
:mod:`~ipsdem.experiments.set_e`; what they share (reading a set, one
number, the porosity to compare at, the summary file) is in
:mod:`ipsdem.experiments.common`, and the paper's values in
:mod:`ipsdem.experiments.paper_values`.  This module is the entry point:
:func:`summarize`, and the names the figures and scripts import from here.
"""

from __future__ import annotations

from datetime import datetime, timezone
from pathlib import Path

from ipsdem import __version__
from ipsdem.experiments.common import (
    RATE_STEP,
    RATE_WINDOW,
    RunData,
    SetData,
    common_range,
    load_set,
    number,
    pick_porosity,
    run_rows,
    set_settings,
    write_summary,
)
from ipsdem.experiments.paper_values import PAPER, SET_A_REAL
from ipsdem.experiments.set_a import SET_A_POROSITIES, analytical_rates, real_rates, summary_a
from ipsdem.experiments.set_b import summary_b
from ipsdem.experiments.set_c import summary_c
from ipsdem.experiments.set_d import summary_d
from ipsdem.experiments.set_e import OMEGA_WIDTH, omega_curve, set_stress_pdfs, summary_e

__all__ = [
    "OMEGA_WIDTH",
    "PAPER",
    "RATE_STEP",
    "RATE_WINDOW",
    "SET_A_POROSITIES",
    "SET_A_REAL",
    "SUMMARIES",
    "RunData",
    "SetData",
    "analytical_rates",
    "common_range",
    "load_set",
    "number",
    "omega_curve",
    "pick_porosity",
    "real_rates",
    "set_stress_pdfs",
    "summarize",
    "write_summary",
]

#: Each set's numbers: ``data -> (numbers, details)``.
SUMMARIES = {"A": summary_a, "B": summary_b, "C": summary_c, "D": summary_d, "E": summary_e}

#: How the summary's rates were taken (the summary's ``method``).
METHOD = ("rates from the rate* curve (first passage of porosity edges every 0.1 %, "
          "Savitzky-Golay over 0.5 %), interpolated in log rate; runs with different "
          "stress or radius compared as rate/Z = rate* sigma / r_min^3; set E as "
          "rate* (r_mean / r_min)^3")


def _early_note(data: SetData) -> None:
    """Note the runs that stopped above the paper's final porosity short of their own goal."""
    target = PAPER.get(data.set, {}).get("final_porosity")
    if target is None:
        return
    short = [r for r in data.usable if r.min_porosity > target + 1e-3]
    # a run that got to its own end porosity (a quick set's) stopped where it was asked
    early = [r.name for r in short if not r.reached_goal]
    if short:
        data.notes.append(f"{len(short)} of {len(data.usable)} runs stopped above the "
                          f"paper's final porosity of {100 * target:.0f} %"
                          + (": " + ", ".join(early) if early else
                             " (all at their own end porosity)"))


def summarize(set_dir, *, data: SetData | None = None, write: bool = True) -> dict:
    """The set's key numbers next to the paper's, its settings and cost.

    ``set_dir``: a directory with ``manifest.json``; ``data`` an already
    loaded :class:`SetData` (to avoid reading the results twice).  Writes
    ``set_dir/summary.json`` (NaN as null) unless ``write`` is False, and
    returns the dict (NaN kept).
    """
    data = data or load_set(set_dir)
    fn = SUMMARIES.get(data.set)
    numbers, details = ([], {}) if fn is None else fn(data)
    if fn is None:
        data.notes.append(f"unknown set {data.set!r}: no numbers")
    _early_note(data)
    summary = {
        "set": data.set, "title": data.title, "quick": data.quick,
        # the folder by name: the summary lies in it, and a path of the machine that
        # wrote it would mean nothing on the next
        "set_dir": Path(data.set_dir).name, "ipsdem_version": __version__,
        "generated": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "settings": set_settings(data), "runs": run_rows(data), "numbers": numbers,
        "details": details, "notes": list(dict.fromkeys(data.notes)), "method": METHOD,
    }
    if write:
        write_summary(summary, Path(data.set_dir) / "summary.json")
    return summary
