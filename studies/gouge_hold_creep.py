"""Does a sheared layer compact during a hold as an unsheared sample creeps? The strain
rate against porosity of a hold with pressure solution after dry shear, against the creep
of the same layer never sheared (docs/gouge.md 10).

Each sample is the layer of ``gouge_dry_friction.py`` (radius uniform in [0.4, 0.6] m,
particle friction 0.5, 1 MPa), made and loaded dry. Three cases follow from the loaded
layer, all with the diffusion law at one fixed model Z (``--z``), each for the
dimensionless time ``--time-star``:

- ``creep``: the creep test of the paper's sets (a ``hold`` phase: the top plane on the
  servo, no plates), the creep law the engine's exact solutions validate;
- ``plates``: the same creep with the plates glued (a ``shear`` phase at zero velocity), to
  separate the plates' effect from the shear's;
- ``sheared``: the layer sheared dry at inertial number ``--inertial`` to the shear strain
  ``--strain``, then held (the plate stopped) with pressure solution on.

The rate is the true axial strain rate ``-d ln H / dt*`` (``H`` the distance between the
planes) against porosity, from the first passages of porosity levels
(``ipsdem.analysis.rates``), so that cases starting at different porosities compare.

    python studies/gouge_hold_creep.py --seeds 1,2 --workers 2

Runs go to ``studies/runs/gouge_hold/`` (``-o``); running again continues them.  Six runs
of 846 spheres, about 8 minutes each on one core (Z 1e-13, t* 3e-4).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

import ipsdem
from gouge_dry_friction import STRESS, case_config, shear_velocity
from ipsdem.analysis.rates import rate_at_porosity
from ipsdem.model.config import parse_config
from ipsdem.runs.sweep import run_sweep

CASES = ("creep", "plates", "sheared")


def hold_config(case: str, size: float, inertial: float, strain: float, seed: int,
                z: float, time_star: float) -> dict:
    """One case's configuration: the loaded layer, then (``sheared``) a dry shear, then
    the creep with pressure solution for ``time_star``."""
    cfg = case_config(size, [inertial] if case == "sheared" else [], strain / 2.0, seed)
    cfg["pressure_solution"] = {"law": "diffusion", "z": z, "scaling": "fixed"}
    hold = {"name": "hold", "stress": STRESS, "pressure_solution": True,
            "until": {"time_star": time_star}}
    if case == "creep":
        hold["kind"] = "hold"
    else:
        hold.update(kind="shear", shear_velocity=0.0, plate_depth=1.0)
    cfg["phase"].append(hold)
    return cfg


def hold_rates(path: Path, porosities: np.ndarray) -> dict:
    """The hold's porosity range and its true strain rate ``-d ln H / dt*`` at
    ``porosities`` (NaN where the hold did not pass them)."""
    res = ipsdem.read_results(path)
    sel = np.asarray(res["phase"]) == len(res.phase_names) - 1
    phi = np.asarray(res["porosity"])[sel]
    log_strain = -np.log1p(-np.asarray(res["axial_strain"])[sel])
    rate = rate_at_porosity((phi, log_strain, np.asarray(res["time_star"])[sel]), porosities,
                            units="star", window=9)
    return {"porosity_start": float(phi[0]), "porosity_end": float(phi.min()),
            "time_star": float(res["time_star"][sel][-1] - res["time_star"][sel][0]),
            "rate_star": [None if not np.isfinite(r) else float(r) for r in rate]}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--size", type=float, default=8.0)
    ap.add_argument("--inertial", type=float, default=1e-3)
    ap.add_argument("--strain", type=float, default=1.0, help="shear strain before the hold")
    ap.add_argument("--z", type=float, default=1e-13, help="model Z_d")
    ap.add_argument("--time-star", type=float, default=3e-4, help="length of the hold, t*")
    ap.add_argument("--porosities", default="0.405,0.40,0.395,0.39,0.385,0.38,0.375,0.37,0.365")
    ap.add_argument("--seeds", default="1,2")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("-o", "--out", default=str(Path(__file__).parent / "runs" / "gouge_hold"))
    args = ap.parse_args(argv)
    porosities = np.array([float(s) for s in args.porosities.split(",")])
    out = Path(args.out)
    cases = [(f"{case}_seed{seed}",
              parse_config(hold_config(case, args.size, args.inertial, args.strain, seed,
                                       args.z, args.time_star)))
             for seed in (int(s) for s in args.seeds.split(",")) for case in CASES]
    for case in run_sweep(cases, out, workers=args.workers):
        print(case.name, case.status, case.detail or case.error or "")
    table = {name: hold_rates(out / f"{name}.h5", porosities) for name, _ in cases
             if (out / f"{name}.h5").exists()}
    (out / "hold.json").write_text(json.dumps({"porosities": porosities.tolist(),
                                               "cases": table}, indent=1))
    v = shear_velocity(args.inertial)
    print(f"shear velocity {v:.4g} m/s before the hold; model Z {args.z:g}")
    print("| case | porosity, start -> end | " + " | ".join(
        f"{100 * p:.1f} %" for p in porosities) + " |")
    print("|---|---|" + "---|" * len(porosities))
    for name, row in table.items():
        rates = " | ".join("-" if r is None else f"{r:.3g}" for r in row["rate_star"])
        print(f"| {name} | {100 * row['porosity_start']:.2f} -> "
              f"{100 * row['porosity_end']:.2f} % | {rates} |")
    print("\nrate ratios at equal porosity, against the unsheared layer between plates:")
    print("| ratio | " + " | ".join(f"{100 * p:.1f} %" for p in porosities) + " |")
    print("|---|" + "---|" * len(porosities))
    for seed in args.seeds.split(","):
        base = table.get(f"plates_seed{seed}")
        for case in ("sheared", "creep"):
            row = table.get(f"{case}_seed{seed}")
            if base is None or row is None:
                continue
            ratios = " | ".join("-" if a is None or b is None else f"{a / b:.2f}"
                                for a, b in zip(row["rate_star"], base["rate_star"]))
            print(f"| {case} / plates, seed {seed} | {ratios} |")


if __name__ == "__main__":
    main()
