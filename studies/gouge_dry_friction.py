"""Dry friction of a sheared layer of frictional spheres against the literature, and its
convergence as the inertial number falls (docs/gouge.md).

Each case is a layer of spheres (radius uniform in [0.4, 0.6] m, particle friction 0.5, no
rolling resistance, frictionless planes) made by random insertion, settling and a dry load
to 1 MPa, then sheared between glued plates through velocity steps of falling inertial
number ``I = gamma_dot d sqrt(rho / P)`` (``gamma_dot = V / H``): each step to the shear
strain ``--strain`` (the first one twice that, as the run-in). The steady friction of each
step is the mean over its second half with the standard error of batch means
(``ipsdem.analysis.friction.steady_friction``). Two lateral sizes at one thickness test
that the friction does not depend on the layer's size.

    python studies/gouge_dry_friction.py --sizes 8,11 --seeds 1,2,3,4 --inertial 1e-2,3e-3,1e-3,3e-4 --workers 2

Runs go to ``studies/runs/gouge_dry/`` (``-o``); running again continues them. The table
printed at the end is what studies/README.md quotes.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

import ipsdem
from ipsdem.analysis.friction import steady_friction
from ipsdem.model.config import parse_config
from ipsdem.runs.sweep import run_sweep

DENSITY = 2100.0
STRESS = 1.0e6
R_MIN, R_MAX = 0.4, 0.6
THICKNESS = 12.0  # m, the layer's height after loading, about 12 mean diameters
SOLID = 0.6  # the solid fraction of the loaded layer, for the sphere count


def shear_velocity(inertial: float) -> float:
    """The plate velocity [m/s] of inertial number ``inertial`` over the loaded layer,
    ``V = I H / (d sqrt(rho / P))`` with ``d`` the mean diameter (docs/gouge.md 3)."""
    return inertial / ((R_MIN + R_MAX) * math.sqrt(DENSITY / STRESS)) * THICKNESS


def case_config(size: float, inertial: list[float], strain: float, seed: int) -> dict:
    """The configuration of one layer ``size`` x ``size`` m sheared at each ``inertial``."""
    r_mean = 0.5 * (R_MIN + R_MAX)
    sphere = 4.0 / 3.0 * math.pi * r_mean**3 * (1.0 + (R_MAX - R_MIN) ** 2 / (4 * r_mean**2))
    count = int(round(SOLID * size * size * THICKNESS / sphere))
    d = 2.0 * r_mean
    phases = [
        {"name": "settle", "kind": "settle", "until": {"steps": 400000}},
        {"name": "load", "kind": "load", "stress": STRESS, "damping": 0.1,
         "until": {"settled": 1e-5, "steps": 300000}},
    ]
    for k, i_number in enumerate(inertial):
        velocity = shear_velocity(i_number)
        phases.append({"name": f"I={i_number:g}", "kind": "shear", "stress": STRESS,
                       "shear_velocity": velocity, "plate_depth": d,
                       "until": {"shear_strain": strain * (2.0 if k == 0 else 1.0)}})
    return {
        "sample": {"source": "random", "count": count, "solid_fraction": 0.3,
                   "radius": {"distribution": "uniform", "min": R_MIN, "max": R_MAX}},
        "domain": {"lateral": "periodic", "size": [size, size], "bottom": 0.0},
        "material": {"density": DENSITY, "normal_stiffness": 2.65e9, "friction": 0.5},
        "walls": {"stiffness": 2.65e9, "friction": 0.0},
        "phase": phases,
        "output": {"sample_every": 500, "checkpoint_minutes": 5.0},
        "run": {"seed": seed, "threads": 1},
    }


def steady_table(path: Path, inertial: list[float]) -> list[dict]:
    """The steady friction of each shear phase of a finished (or partial) run."""
    res = ipsdem.read_results(path)
    rows = []
    for k, i_number in enumerate(inertial):
        sel = res["phase"] == k + 2
        if np.count_nonzero(sel) < 20:
            continue
        (st,) = steady_friction(res["friction"][sel], res["load_velocity"][sel])
        rows.append({"inertial": i_number, "friction": st.friction, "error": st.stderr,
                     "normal_stress_mean": float(np.mean(res["wall_stress"][sel])),
                     "samples": int(np.count_nonzero(sel))})
    return rows


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", default="8,11", help="lateral sizes [m], comma-separated")
    ap.add_argument("--inertial", default="1e-2,3e-3,1e-3,3e-4",
                    help="inertial numbers, falling")
    ap.add_argument("--strain", type=float, default=1.0, help="shear strain of each step")
    ap.add_argument("--seeds", default="1,2", help="samples, comma-separated")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("-o", "--out", default=str(Path(__file__).parent / "runs" / "gouge_dry"))
    args = ap.parse_args(argv)
    sizes = [float(s) for s in args.sizes.split(",")]
    inertial = [float(s) for s in args.inertial.split(",")]
    out = Path(args.out)
    seeds = [int(s) for s in args.seeds.split(",")]
    cases = [(f"size{size:g}_seed{seed}",
              parse_config(case_config(size, inertial, args.strain, seed)))
             for size in sizes for seed in seeds]
    for case in run_sweep(cases, out, workers=args.workers):
        print(case.name, case.status, case.detail or case.error or "")
    table = {name: steady_table(out / f"{name}.h5", inertial) for name, _ in cases
             if (out / f"{name}.h5").exists()}
    (out / "friction.json").write_text(json.dumps(table, indent=1))
    print("| layer | spheres | I | steady friction | normal stress / target |")
    print("|---|---|---|---|---|")
    for (name, cfg) in cases:
        for row in table.get(name, []):
            print(f"| {name} | {cfg.sample.count} | {row['inertial']:g} | "
                  f"{row['friction']:.4f} +- {row['error']:.4f} | "
                  f"{row['normal_stress_mean'] / STRESS:.5f} |")


if __name__ == "__main__":
    main()
