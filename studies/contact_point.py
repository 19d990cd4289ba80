"""Does the contact point (``[material] contact_point``) change set D's friction effect?

Runs set D (``--quick`` size unless ``--full``) twice, once with each choice of
``contact_point`` ("plane": on the intersection plane, ipsdem's default; "radius": at each
sphere's own radius with LAMMPS's order of the tangential-spring update), each into its own
set directory, and prints the log10 rate drop from friction 0.01 to 1.0 at the paper's 34 %
and 28 % beside the paper's 0.510 and 0.472, and the rate* of every friction at those
porosities.  Each set is a ``ipsdem paper D`` directory (manifest, summary, report): run
again, the study continues where it stopped.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ipsdem.experiments.paper import _analyse, run_set
from ipsdem.experiments.presets import plan
from ipsdem.experiments.summary import load_set, summarize

HERE = Path(__file__).resolve().parent
CHOICES = ("plane", "radius")


def set_dir(root: Path, choice: str, quick: bool) -> Path:
    return root / f"D{'-quick' if quick else ''}_contact_point={choice}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--full", action="store_true", help="the paper's 4,500 spheres")
    ap.add_argument("--dir", type=Path, default=HERE / "runs" / "contact_point")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--table", type=Path, default=None, help="write the numbers as JSON here")
    args = ap.parse_args()
    quick = not args.full
    table = {}
    for choice in CHOICES:
        p = plan("D", quick)
        for run in p.runs:
            run.config["material"]["contact_point"] = choice
        out = set_dir(args.dir, choice, quick)
        run_set(p, out, workers=args.workers, progress=False)
        _analyse(out)
        summary = summarize(out, data=load_set(out), write=False)
        drops = {n["key"]: {"value": n["value"], "stderr": n["stderr"],
                            "porosity": n["porosity"], "paper": n["paper"], "note": n["note"]}
                 for n in summary["numbers"] if n["key"].startswith("log10_drop")}
        table[choice] = {"log10_drop": drops,
                         "rate_star_vs_friction": summary["details"].get("rate_star_vs_friction"),
                         "wall_seconds": sum(r.get("wall_seconds") or 0.0
                                             for r in summary["runs"])}
        for key, d in drops.items():
            se = "" if d["stderr"] is None else f" +- {d['stderr']:.3f}"
            print(f"contact_point={choice}: {key} = {d['value']:.3f}{se} at "
                  f"{100 * d['porosity']:.1f} % (paper {d['paper']:.3f}) {d['note']}", flush=True)
    if args.table is not None:
        args.table.write_text(json.dumps(table, indent=2))


if __name__ == "__main__":
    main()
