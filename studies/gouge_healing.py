"""Does the friction peak after a hold grow with the hold's length, with pressure solution
and without? The slide-hold-slide of ``ipsdem example gouge`` over several samples
(docs/gouge.md 10).

Each case is the example as it is (500 spheres of halite at 2 MPa, the paper's model Z of
1e-13 fixed, holds of 0.1, 1 and 10 model seconds through a stiff spring), for one seed,
with pressure solution on in every shear phase (``ps``) or off (``dry``). The friction
gain on reloading after each hold (``ipsdem.analysis.friction.holds``) is averaged over the
samples with its standard error, and ``beta`` (``healing_rate``) is fitted to every
sample's gains at once, its error from their scatter.

    python studies/gouge_healing.py --seeds 1,2,3,4 --workers 2

Runs go to ``studies/runs/gouge_healing/`` (``-o``); running again continues them.
"""

from __future__ import annotations

import argparse
import json
import math
import tomllib
from importlib import resources
from pathlib import Path

import numpy as np

import ipsdem
from ipsdem.analysis.friction import Heal, healing_rate, holds
from ipsdem.model.config import parse_config
from ipsdem.runs.sweep import run_sweep


def healing_config(seed: int, pressure_solution: bool) -> dict:
    """The gouge example for ``seed``, pressure solution on or off in its shear phases."""
    cfg = tomllib.loads(resources.files("ipsdem").joinpath("examples", "gouge.toml")
                        .read_text())
    cfg["run"]["seed"] = seed
    cfg["run"]["threads"] = 1
    for phase in cfg["phase"]:
        if phase["kind"] == "shear":
            phase["pressure_solution"] = pressure_solution
    return cfg


def gains(path: Path) -> list[Heal]:
    """The holds of one run's shear phases."""
    res = ipsdem.read_results(path)
    shearing = np.asarray(res["phase"]) >= 2  # settle and load come first
    return holds(res["time"][shearing], res["friction"][shearing],
                 res["load_velocity"][shearing])


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", default="1,2,3,4")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("-o", "--out", default=str(Path(__file__).parent / "runs" / "gouge_healing"))
    args = ap.parse_args(argv)
    seeds = [int(s) for s in args.seeds.split(",")]
    out = Path(args.out)
    cases = [(f"{label}_seed{seed}", parse_config(healing_config(seed, label == "ps")))
             for seed in seeds for label in ("ps", "dry")]
    for case in run_sweep(cases, out, workers=args.workers):
        print(case.name, case.status, case.detail or case.error or "")
    table = {}
    for label in ("ps", "dry"):
        heals = {seed: gains(out / f"{label}_seed{seed}.h5") for seed in seeds
                 if (out / f"{label}_seed{seed}.h5").exists()}
        if not heals:
            continue
        every = [h for hs in heals.values() for h in hs]
        by_hold = np.array([[h.gain for h in hs] for hs in heals.values()])
        n = by_hold.shape[0]
        fit = healing_rate(every)
        table[label] = {
            "samples": n,
            "hold_time": [h.hold_time for h in next(iter(heals.values()))],
            "gain": {str(seed): [h.gain for h in hs] for seed, hs in heals.items()},
            "gain_mean": by_hold.mean(axis=0).tolist(),
            "gain_stderr": (by_hold.std(axis=0, ddof=1) / math.sqrt(n)).tolist()
            if n > 1 else None,
            "beta": fit._asdict()}
    (out / "healing.json").write_text(json.dumps(table, indent=1))
    print("| case | samples | gain after 0.1 / 1 / 10 s (mean +- standard error) | beta |")
    print("|---|---|---|---|")
    for label, row in table.items():
        err = row["gain_stderr"] or [float("nan")] * len(row["gain_mean"])
        g = ", ".join(f"{m:.3f} +- {e:.3f}" for m, e in zip(row["gain_mean"], err))
        b = row["beta"]
        print(f"| {label} | {row['samples']} | {g} | {b['value']:.3f} +- {b['stderr']:.3f} |")


if __name__ == "__main__":
    main()
