"""``a - b`` with pressure solution from a layer near its steady porosity: velocity steps
taken after a long run-in, so that the compaction no longer mixes into them (docs/gouge.md 10).

Each sample is the layer of ``gouge_dry_friction.py`` (846 spheres, 1 MPa), dry and with
the diffusion law at the fixed model Z ``--z`` in every shear phase, as in
``gouge_rate_dependence.py``:

1. ``runin``: sheared at inertial number ``I0`` to the shear strain ``--runin``, by which
   the layer with pressure solution has compacted most of the way to its steady porosity;
2. ``steps``: from the run-in's final state (its checkpoint), ``I0`` for ``--strain / 2``,
   then ``I0 * --ratio`` and ``I0`` again for ``--strain`` each.

``a - b`` is the slope of the three steady frictions against ``ln v``
(``ipsdem.analysis.friction.a_minus_b``, weighted by their standard errors). With two
points at ``I0`` on either side of the slow step, the unweighted slope is the slow step's
friction against the mean of the two, over ``ln 0.3``, from which a drift of the friction
linear in shear strain nearly cancels: the mean strain of the two fast steps' averaging
windows is 1.31 from the start of the steps, the slow step's 1.25 (derived). A drift
linear in time does not: the slow step lasts three times as long.

    python studies/gouge_steady_steps.py --seeds 1,2,3,4,5,6,7,8,9,10 --workers 2

Runs go to ``studies/runs/gouge_steady/`` (``-o``); running again continues them.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

import ipsdem
from gouge_dry_friction import shear_velocity
from gouge_rate_dependence import rate_config
from ipsdem.analysis.friction import a_minus_b, segments, steady_friction, tail
from ipsdem.model.config import parse_config
from ipsdem.runs.sweep import run_sweep


def steps_config(runin: dict, source: str, i0: float, ratio: float, strain: float) -> dict:
    """The run-in's configuration continued from its checkpoint ``source`` through the
    steps ``I0``, ``I0 * ratio``, ``I0``."""
    cfg = {k: v for k, v in runin.items() if k not in ("sample", "domain", "phase")}
    cfg["sample"] = {"source": "checkpoint", "path": source}
    cfg["domain"] = {"lateral": "periodic"}
    shear = runin["phase"][-1]
    v0 = shear["shear_velocity"]
    cfg["phase"] = [dict(shear, name=f"I={i0 * f:g}", shear_velocity=v0 * f,
                         until={"shear_strain": s})
                    for f, s in ((1.0, strain / 2), (ratio, strain), (1.0, strain))]
    return cfg


def step_porosity(porosity, velocity, fraction: float = 0.5) -> list[float]:
    """The mean porosity of each sliding step over the same last ``fraction`` of its
    samples as its steady friction (``steady_friction``)."""
    phi = np.asarray(porosity, dtype=float)
    return [float(phi[tail(seg, fraction)].mean()) for seg in segments(velocity)
            if seg.velocity != 0.0]


def steps_table(path: Path) -> dict:
    res = ipsdem.read_results(path)
    steady = steady_friction(res["friction"], res["load_velocity"])
    ab = a_minus_b(steady) if len(steady) >= 2 else None
    return {"steady": [s._asdict() for s in steady],
            "a_minus_b": None if ab is None else ab._asdict(),
            "porosity": [float(res["porosity"][0]), float(res["porosity"][-1])],
            "step_porosity": step_porosity(res["porosity"], res["load_velocity"])}


def slow_step_offset(values: list[float]) -> float:
    """The slow step's value less the mean of the two fast ones around it (what the
    three-step least-squares slope of ``a - b`` is made of, derived)."""
    fast0, slow, fast1 = values
    return slow - 0.5 * (fast0 + fast1)


def fast_step_change(values: list[float]) -> float:
    """The second fast step's value less the first's: the change at one velocity across
    the slow step (with pressure solution, from a denser layer)."""
    return values[2] - values[0]


def _mean(values: list[float]) -> dict:
    """Mean, standard error over the samples (nan for one), and the values."""
    v = np.asarray(values, dtype=float)
    err = float(v.std(ddof=1) / math.sqrt(v.size)) if v.size > 1 else math.nan
    return {"mean": float(v.mean()), "stderr": err, "samples": int(v.size),
            "each": v.tolist()}


def over_seeds(table: dict) -> dict:
    """``a - b`` of each case over the seeds that have it, and the difference with pressure
    solution minus dry, paired by seed (the two share their sample, so the pairing takes
    the sample's own scatter out of the difference)."""
    by_case: dict[str, dict[str, float]] = {}
    rows_by_case: dict[str, list[dict]] = {}
    for name, row in table.items():
        seed, case = name.split("/")
        case = case.removesuffix("_steps")
        if row["a_minus_b"] is not None:
            by_case.setdefault(case, {})[seed] = row["a_minus_b"]["value"]
        if len(row.get("step_porosity", [])) == 3 and len(row["steady"]) == 3:
            rows_by_case.setdefault(case, []).append(row)
    out = {case: _mean(list(v.values())) for case, v in sorted(by_case.items())}
    both = sorted(set(by_case.get("ps", {})) & set(by_case.get("dry", {})))
    if both:
        out["ps_minus_dry"] = _mean([by_case["ps"][s] - by_case["dry"][s] for s in both])
        out["ps_minus_dry"]["seeds"] = both
    # the response of porosity and friction to the slow step (compaction shows as a
    # negative offset), and their change from the first fast step to the second
    for case, rows in sorted(rows_by_case.items()):
        mus = [[st["friction"] for st in row["steady"]] for row in rows]
        phis = [row["step_porosity"] for row in rows]
        out[f"{case}_slow_porosity"] = _mean([slow_step_offset(p) for p in phis])
        out[f"{case}_slow_friction"] = _mean([slow_step_offset(m) for m in mus])
        out[f"{case}_fast_porosity_change"] = _mean([fast_step_change(p) for p in phis])
        out[f"{case}_fast_friction_change"] = _mean([fast_step_change(m) for m in mus])
    return out


#: the entries of :func:`over_seeds` that are not ``a - b``, with their units' factor
RESPONSES = {"slow_porosity": ("porosity of the slow step less the fast steps' mean", 100.0),
             "slow_friction": ("friction of the slow step less the fast steps' mean", 1.0),
             "fast_porosity_change": ("porosity of the second fast step less the first's",
                                      100.0),
             "fast_friction_change": ("friction of the second fast step less the first's",
                                      1.0)}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--size", type=float, default=8.0)
    ap.add_argument("--i0", type=float, default=1e-3)
    ap.add_argument("--ratio", type=float, default=0.3, help="the slow step's velocity / I0's")
    ap.add_argument("--runin", type=float, default=4.0, help="shear strain of the run-in")
    ap.add_argument("--strain", type=float, default=1.0, help="shear strain of each step")
    ap.add_argument("--z", type=float, default=1e-12)
    ap.add_argument("--seeds", default="1")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("-o", "--out", default=str(Path(__file__).parent / "runs" / "gouge_steady"))
    args = ap.parse_args(argv)
    out = Path(args.out)
    cases, depends = [], {}
    for seed in (int(s) for s in args.seeds.split(",")):
        for label, z in (("dry", None), ("ps", args.z)):
            # the run-in is the rate study's first phase alone (it shears twice --strain)
            runin = rate_config(args.size, args.i0, [1.0], args.runin / 2.0, seed, z)
            name = f"seed{seed}/{label}_runin"
            cases.append((name, parse_config(runin)))
            steps = steps_config(runin, f"{label}_runin.h5", args.i0, args.ratio, args.strain)
            cases.append((f"seed{seed}/{label}_steps", parse_config(steps, base_dir=out / f"seed{seed}")))
            depends[f"seed{seed}/{label}_steps"] = name
    for case in run_sweep(cases, out, workers=args.workers, depends_on=depends):
        print(case.name, case.status, case.detail or case.error or "")
    table = {name: steps_table(out / f"{name}.h5") for name, _ in cases
             if name.endswith("_steps") and (out / f"{name}.h5").exists()}
    summary = over_seeds(table)
    (out / "steady_steps.json").write_text(json.dumps({"runs": table, "over_seeds": summary},
                                                      indent=1))
    v0 = shear_velocity(args.i0)
    print(f"I0 velocity {v0:.4g} m/s, slow step {args.ratio:g} of it; model Z {args.z:g}")
    print("| case | steady friction I0, slow, I0 | a - b | porosity: start; each step |")
    print("|---|---|---|---|")
    for name, row in table.items():
        mus = ", ".join(f"{s['friction']:.4f} +- {s['stderr']:.4f}" for s in row["steady"])
        ab = row["a_minus_b"]
        abs_ = "-" if ab is None else f"{ab['value']:.4f} +- {ab['stderr']:.4f}"
        steps = ", ".join(f"{100 * p:.2f}" for p in row["step_porosity"])
        print(f"| {name} | {mus} | {abs_} | {100 * row['porosity'][0]:.2f}; {steps} % |")
    print("\n| a - b over the seeds | mean +- stderr | samples |")
    print("|---|---|---|")
    for case in ("dry", "ps", "ps_minus_dry"):
        if case in summary:
            row = summary[case]
            print(f"| {case} | {row['mean']:.4f} +- {row['stderr']:.4f} | {row['samples']} |")
    print("\n| over the seeds (porosity in points) | dry | pressure solution |")
    print("|---|---|---|")
    for key, (label, factor) in RESPONSES.items():
        cells = [f"{factor * summary[k]['mean']:.4f} +- {factor * summary[k]['stderr']:.4f}"
                 if k in summary else "-" for k in (f"dry_{key}", f"ps_{key}")]
        print(f"| {label} | {cells[0]} | {cells[1]} |")


if __name__ == "__main__":
    main()
