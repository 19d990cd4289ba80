"""Does pressure solution change a sheared layer's rate dependence ``a - b``? Velocity steps
of a layer with pressure solution off (dry) and on at one fixed model Z (docs/gouge.md).

Each case is the layer of ``gouge_dry_friction.py`` (radius uniform in [0.4, 0.6] m,
particle friction 0.5, 1 MPa), sheared at inertial number ``I0`` to the run-in strain, then
through velocity steps down and up again (``--steps``, in units of ``I0``'s velocity), each
to the shear strain ``--strain``; with pressure solution on, the diffusion law at the fixed
model Z ``--z`` acts in every shear phase. ``a - b`` is the slope of the steady friction of
the steps against ``ln v`` (``ipsdem.analysis.friction.a_minus_b``), with its standard error.

    python studies/gouge_rate_dependence.py --z 1e-12 --seeds 1,2 --workers 2

Runs go to ``studies/runs/gouge_rate/`` (``-o``); running again continues them.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

import ipsdem
from gouge_dry_friction import case_config, shear_velocity
from ipsdem.analysis.friction import a_minus_b, steady_friction
from ipsdem.model.config import parse_config
from ipsdem.runs.sweep import run_sweep


def rate_config(size: float, i0: float, steps: list[float], strain: float, seed: int,
                z: float | None) -> dict:
    """The layer sheared at ``i0``'s velocity times each of ``steps``; pressure solution
    on at model Z ``z`` (None: dry)."""
    cfg = case_config(size, [i0 * f for f in steps], strain, seed)
    if z is not None:
        cfg["pressure_solution"] = {"law": "diffusion", "z": z, "scaling": "fixed"}
        for phase in cfg["phase"][2:]:
            phase["pressure_solution"] = True
    return cfg


def steps_table(path: Path, steps: list[float]) -> dict:
    """The steady friction of every step after the run-in, and ``a - b`` through them."""
    res = ipsdem.read_results(path)
    out = []
    for k in range(1, len(steps)):
        sel = res["phase"] == k + 2
        if np.count_nonzero(sel) < 20:
            continue
        (st,) = steady_friction(res["friction"][sel], res["load_velocity"][sel])
        out.append(st)
    ab = a_minus_b(out) if len(out) >= 2 else None
    return {"steady": [s._asdict() for s in out],
            "a_minus_b": None if ab is None else ab._asdict(),
            "porosity_end": float(res["porosity"][-1])}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--size", type=float, default=8.0)
    ap.add_argument("--i0", type=float, default=1e-3, help="inertial number of the run-in")
    ap.add_argument("--steps", default="1,0.3,1,0.3",
                    help="velocities of the run-in and the steps, in units of the run-in's")
    ap.add_argument("--strain", type=float, default=0.4, help="shear strain of each step")
    ap.add_argument("--z", type=float, default=1e-12, help="model Z_d with pressure solution")
    ap.add_argument("--seeds", default="1,2")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("-o", "--out", default=str(Path(__file__).parent / "runs" / "gouge_rate"))
    args = ap.parse_args(argv)
    steps = [float(s) for s in args.steps.split(",")]
    out = Path(args.out)
    cases = []
    for seed in [int(s) for s in args.seeds.split(",")]:
        for label, z in (("dry", None), ("ps", args.z)):
            cfg = rate_config(args.size, args.i0, steps, args.strain, seed, z)
            cases.append((f"{label}_seed{seed}", parse_config(cfg)))
    for case in run_sweep(cases, out, workers=args.workers):
        print(case.name, case.status, case.detail or case.error or "")
    table = {name: steps_table(out / f"{name}.h5", steps) for name, _ in cases
             if (out / f"{name}.h5").exists()}
    (out / "rate.json").write_text(json.dumps(table, indent=1))
    v0 = shear_velocity(args.i0)
    print(f"run-in velocity {v0:.4g} m/s; model Z with pressure solution {args.z:g}")
    print("| case | steady friction of the steps | a - b | porosity at the end |")
    print("|---|---|---|---|")
    for name, row in table.items():
        mus = ", ".join(f"{s['friction']:.4f}" for s in row["steady"])
        ab = row["a_minus_b"]
        abs_ = "-" if ab is None else f"{ab['value']:.4f} +- {ab['stderr']:.4f}"
        print(f"| {name} | {mus} | {abs_} | {100 * row['porosity_end']:.2f} % |")


if __name__ == "__main__":
    main()
