"""Does the friction peak grow with hold time over holds decades longer? Slide-hold-slide
with holds at adaptive Z (``[[phase]] scaling = "adaptive"``), between slides at the
paper's fixed Z (docs/gouge.md 10).

The gouge example (``ipsdem example gouge``: 500 spheres of halite at 2 MPa, sheared at the
paper's model Z of 1e-13 fixed, holds through a stiff spring) with its three holds replaced
by four, each ten times longer than the one before in dimensionless time (t* = 2e-6, 2e-5,
2e-4 and 2e-3, from about 1 to 1,000 model seconds at the slides' Z).  A hold does not
slide, so its Z may adapt: the layer compacts quasi-statically at adaptive Z's target
inertial number, and the longest hold takes some 10^5 steps where a fixed Z would take
10^7.  The hold times are read on the real clock (halite at 40 C, grains of 33.5 um).  With
pressure solution off (``dry``) the holds last 0.1, 1, 10 and 100 model seconds, which in a
dry layer only lets it come to rest: its gains are the reference of reloading alone.

For each hold: its length, the porosity change over it, and the friction gain on reloading
(``ipsdem.analysis.friction.holds``); ``beta`` (``healing_rate``) fitted to every sample's
gains at once, and the gain's slope against the hold's compaction.  ``--quasi-static``
also runs the holds with pressure solution at a tenth of the target inertial number
(``ps-slow``, about ten times the holds' steps).

    python studies/gouge_long_holds.py --seeds 1,2,3,4 --workers 2
    python studies/gouge_long_holds.py --seeds 1,2 --quasi-static --workers 2

Runs go to ``studies/runs/gouge_long_holds/`` (``-o``); running again continues them.
About five minutes a run on one core.
"""

from __future__ import annotations

import argparse
import json
import math
import tomllib
from importlib import resources
from pathlib import Path

import numpy as np
from scipy.stats import linregress

import ipsdem
from ipsdem.analysis.friction import Heal, healing_rate, holds
from ipsdem.model.config import parse_config
from ipsdem.runs.sweep import run_sweep

#: the holds' lengths with pressure solution: dimensionless time t*
HOLDS_T_STAR = (2e-6, 2e-5, 2e-4, 2e-3)
#: and without: model seconds
HOLDS_DRY = (0.1, 1.0, 10.0, 100.0)
#: the holds' target inertial number in the quasi-static check (adaptive Z's default 1e-4)
SLOW = 1e-5


def long_holds_config(seed: int, pressure_solution: bool,
                      inertial_number: float | None = None) -> dict:
    """The gouge example for ``seed``, its holds replaced by :data:`HOLDS_T_STAR` at
    adaptive Z (or :data:`HOLDS_DRY` without pressure solution); ``inertial_number`` the
    holds' target (default adaptive Z's)."""
    cfg = tomllib.loads(resources.files("ipsdem").joinpath("examples", "gouge.toml")
                        .read_text())
    cfg["run"]["seed"] = seed
    if inertial_number is not None:
        cfg["pressure_solution"]["adaptive"] = {"inertial_number": inertial_number}
    cfg["run"]["threads"] = 1
    phases = [p for p in cfg["phase"] if not p["name"].startswith(("hold", "slide"))]
    slide = next(p for p in cfg["phase"] if p["name"] == "slide-1")
    lengths = HOLDS_T_STAR if pressure_solution else HOLDS_DRY
    for k, length in enumerate(lengths):
        phases.append(dict(slide, name=f"slide-{k + 1}"))
        hold = dict(slide, name=f"hold-{k + 1}", shear_velocity=0.0)
        if pressure_solution:
            hold |= {"scaling": "adaptive", "until": {"time_star": length}}
        else:
            hold["until"] = {"time": length}
        phases.append(hold)
    phases.append(dict(slide, name=f"slide-{len(lengths) + 1}"))
    for phase in phases:
        if phase["kind"] == "shear":
            phase["pressure_solution"] = pressure_solution
            if not pressure_solution:
                phase.pop("scaling", None)
    cfg["phase"] = phases
    return cfg


def heals(path: Path, pressure_solution: bool) -> list[dict]:
    """Each hold of a run: its length (real seconds with pressure solution, model seconds
    without), the porosity change over it and the friction gain after it."""
    res = ipsdem.read_results(path)
    phase = np.asarray(res["phase"])
    porosity = np.asarray(res["porosity"])
    shearing = phase >= 2  # settle and load come first
    clock = res["time_real"] if pressure_solution else res["time"]
    found = holds(clock[shearing], res["friction"][shearing], res["load_velocity"][shearing])
    names = res.phase_names
    out = []
    for k, heal in enumerate(found):
        sel = phase == names.index(f"hold-{k + 1}")
        out.append({"hold_time": heal.hold_time, "gain": heal.gain, "peak": heal.peak,
                    "before": heal.before,
                    "compaction": float(porosity[sel][0] - porosity[sel][-1]),
                    "porosity": float(porosity[sel][-1])})
    return out


def _slope(x, y) -> dict | None:
    """The least-squares slope of ``y`` on ``x`` with its standard error."""
    if len(x) < 3 or np.ptp(x) == 0:
        return None
    fit = linregress(x, y)
    return {"value": float(fit.slope), "stderr": float(fit.stderr), "n": len(x)}


def summarize(rows: dict) -> dict:
    """The mean of each hold over the samples, beta, and the gain's slope against the
    compaction of the hold."""
    by_hold = np.array([[h["gain"] for h in hs] for hs in rows.values()])
    n = by_hold.shape[0]
    every = [Heal(h["hold_time"], h["peak"], h["before"], h["gain"])
             for hs in rows.values() for h in hs]
    compaction = [h["compaction"] for hs in rows.values() for h in hs]
    out = {
        "samples": n,
        "hold_time_mean": np.mean([[h["hold_time"] for h in hs]
                                   for hs in rows.values()], axis=0).tolist(),
        "compaction_mean": np.mean([[h["compaction"] for h in hs]
                                    for hs in rows.values()], axis=0).tolist(),
        "gain_mean": by_hold.mean(axis=0).tolist(),
        "gain_stderr": (by_hold.std(axis=0, ddof=1) / math.sqrt(n)).tolist() if n > 1 else None,
        "beta": healing_rate(every)._asdict() if min(h.hold_time for h in every) > 0 else None,
        "gain_per_compaction": _slope(compaction, [h.gain for h in every]),
        "by_seed": rows,
    }
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", default="1,2,3,4")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--analyse-only", action="store_true")
    ap.add_argument("--quasi-static", action="store_true",
                    help=f"also run the holds with pressure solution at a target inertial "
                         f"number of {SLOW:g}, a tenth of adaptive Z's default (ps-slow)")
    ap.add_argument("-o", "--out",
                    default=str(Path(__file__).parent / "runs" / "gouge_long_holds"))
    args = ap.parse_args(argv)
    seeds = [int(s) for s in args.seeds.split(",")]
    out = Path(args.out)
    labels = ("ps", "dry") + (("ps-slow",) if args.quasi_static else ())
    if not args.analyse_only:
        cases = [(f"{label}_seed{seed}",
                  parse_config(long_holds_config(seed, label != "dry",
                                                 SLOW if label == "ps-slow" else None)))
                 for seed in seeds for label in labels]
        for case in run_sweep(cases, out, workers=args.workers):
            print(case.name, case.status, case.detail or case.error or "")
    table = {}
    for label in labels:
        rows = {}
        for seed in seeds:
            path = out / f"{label}_seed{seed}.h5"
            if path.exists() and ipsdem.read_results(path).status == "complete":
                rows[str(seed)] = heals(path, label != "dry")
        if rows:
            table[label] = summarize(rows)
    out.mkdir(parents=True, exist_ok=True)
    (out / "long_holds.json").write_text(json.dumps(table, indent=1))
    for label, row in table.items():
        unit = "s model" if label == "dry" else "s real"
        print(f"\n{label}: {row['samples']} samples")
        print(f"| hold ({unit}) | compaction (points) | gain (mean +- standard error) |")
        print("|---|---|---|")
        err = row["gain_stderr"] or [float("nan")] * len(row["gain_mean"])
        for t, c, g, e in zip(row["hold_time_mean"], row["compaction_mean"], row["gain_mean"],
                              err):
            print(f"| {t:.3g} | {100 * c:.2f} | {g:.3f} +- {e:.3f} |")
        if row["beta"]:
            print(f"beta = {row['beta']['value']:.4f} +- {row['beta']['stderr']:.4f} per decade")
        if row["gain_per_compaction"]:
            s = row["gain_per_compaction"]
            print(f"gain per point of compaction = {s['value'] / 100:.4f} +- "
                  f"{s['stderr'] / 100:.4f}")


if __name__ == "__main__":
    main()
