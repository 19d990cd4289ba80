"""Is the record quasi-static?  Runs of the record again at a tenth of adaptive Z's target.

    python reproduction/quasi_static.py [--checks B,E] [--workers 2] [--analyse-only]

Adaptive Z sets the model's Z so that the contacts' approach keeps a target inertial number
(``[pressure_solution.adaptive] inertial_number``, 1e-4 in the presets).  The record is
quasi-static if its rates do not change when that target falls.  Each check takes one run
of the record, as its set's config has it, and runs it again with only the target ten times
smaller (the same seed, so the same sample bit for bit up to the start of creep), into
``reproduction/quasi_static/NAME_I<target>.h5``; and compares rate* (the set's own rate
curve: :data:`ipsdem.experiments.common.RATE_STEP` bins smoothed over
:data:`~ipsdem.experiments.common.RATE_WINDOW`) of the two at porosities through the creep.

Compaction goes by grain-scale collapses, so a single run's rate* is noisy: the scale
against which a ratio means something is the same run's other seed at the default target
(``reference`` against ``other``), which the table gives beside it.

- ``B``: set B at 1 MPa and friction 0.01, seed 1 (the cheapest set-B run; about 3.5 M
  creep steps at the smaller target, an hour on one core); its other seed, seed 2.
- ``E``: set E at cv = 0.4, seed 1 (its widest distribution, never checked before); seed 2.

The runs go through :func:`ipsdem.runs.sweep.run_sweep`: a re-run skips a complete run,
resumes one with a checkpoint, and Ctrl-C stops them after their checkpoints.  The table
is written to ``quasi_static/quasi_static.json`` and, between the ``quasi-static``
markers, to ``README.md``; ``tests/test_reproduction.py`` checks that the committed results
still give it.
"""

from __future__ import annotations

import argparse
import json
import math
import tomllib
from pathlib import Path

import numpy as np

from ipsdem.analysis.rates import interp_log_rate, rate_curve
from ipsdem.experiments.common import RATE_STEP, RATE_WINDOW
from ipsdem.io.results import read_results
from ipsdem.model.config import parse_config

HERE = Path(__file__).resolve().parent
OUT = HERE / "quasi_static"
BEGIN, END = "<!-- quasi-static -->", "<!-- /quasi-static -->"
#: each check: (set, the run checked, the same setting's other seed)
CHECKS = {
    "B": ("B", "B_stress=1e+06_friction=0.01_seed=1", "B_stress=1e+06_friction=0.01_seed=2"),
    "E": ("E", "E_cv=0.4_seed=1", "E_cv=0.4_seed=2"),
}
#: the target divided by this in the check
RATIO = 10.0
#: the porosities the table reads rate* at (those within every run's creep)
POROSITIES = (0.36, 0.35, 0.34, 0.33, 0.32, 0.31, 0.305, 0.30, 0.28, 0.25, 0.22, 0.20)


def check_config(set_key: str, name: str) -> tuple[str, dict, float]:
    """(the check's run name, its config, its target): the record's config of ``name``
    with the target inertial number divided by :data:`RATIO`."""
    data = tomllib.loads((HERE / set_key / "configs" / f"{name}.toml").read_text())
    adaptive = data["pressure_solution"]["adaptive"]
    target = float(adaptive["inertial_number"]) / RATIO
    adaptive["inertial_number"] = target
    return f"{name}_I" + f"{target:.0e}".replace("+", ""), data, target


def star_curve(path: Path):
    """rate* against porosity as the set's summary makes it (None: no such results, or a
    run that has not crept yet)."""
    if not path.exists():
        return None
    res = read_results(path)
    for window in (RATE_WINDOW, None):  # unsmoothed where the curve is too short
        try:
            return res, rate_curve(res, "star", bins=RATE_STEP, window=window)
        except ValueError:
            continue
    return None


def _finite(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def compare(key: str) -> dict | None:
    """One check's table: rate* of the run, its other seed and the check at each porosity."""
    set_key, name, other = CHECKS[key]
    check_name, _, target = check_config(set_key, name)
    runs = {"reference": HERE / set_key / f"{name}.h5", "other": HERE / set_key / f"{other}.h5",
            "check": OUT / f"{check_name}.h5"}
    curves = {role: star_curve(path) for role, path in runs.items()}
    if curves["reference"] is None or curves["check"] is None:
        return None
    rows = []
    for phi in POROSITIES:
        rate = {role: (float(interp_log_rate(c[1].porosity, c[1].rate, phi))
                       if c is not None else math.nan) for role, c in curves.items()}
        if not (math.isfinite(rate["reference"]) and math.isfinite(rate["check"])):
            continue
        rows.append({"porosity": phi, **{k: _finite(v) for k, v in rate.items()},
                     "check_over_reference": rate["check"] / rate["reference"],
                     "other_over_reference": _finite(rate["other"] / rate["reference"])})
    logs = np.log10([r["check_over_reference"] for r in rows])
    spread = np.log10([r["other_over_reference"] for r in rows
                       if r["other_over_reference"] is not None])
    info = {role: ({"status": c[0].status, "steps": int(c[0]["step"][-1]),
                    "wall_seconds": c[0].wall_seconds,
                    "lowest_porosity": float(np.nanmin(c[0]["porosity"]))}
                   if c is not None else None) for role, c in curves.items()}
    return {"check": key, "set": set_key, "run": name, "other": other, "check_run": check_name,
            "target": target * RATIO, "check_target": target, "runs": info, "rows": rows,
            "mean_log10_ratio": _finite(float(np.mean(logs))) if logs.size else None,
            "sd_log10_ratio": _finite(float(np.std(logs, ddof=1))) if logs.size > 1 else None,
            "mean_log10_seed_ratio": _finite(float(np.mean(spread))) if spread.size else None,
            "sd_log10_seed_ratio": (_finite(float(np.std(spread, ddof=1)))
                                    if spread.size > 1 else None)}


def _g(x, fmt="{:.3g}") -> str:
    return "-" if x is None else fmt.format(x)


def markdown(table: dict) -> str:
    lines = []
    for c in table["checks"]:
        ref, chk = c["runs"]["reference"], c["runs"]["check"]
        lines += [f"**{c['set']}: `{c['run']}`** at I = {c['target']:.0e} against I = "
                  f"{c['check_target']:.0e} (`{c['check_run']}`, {chk['status']}, "
                  f"{chk['steps']:,} steps against {ref['steps']:,}); beside it the other "
                  f"seed `{c['other']}` at I = {c['target']:.0e}.", "",
                  "| porosity | rate* | rate* at I/10 | ratio | other seed's ratio |",
                  "|---|---|---|---|---|"]
        for r in c["rows"]:
            lines.append(f"| {100 * r['porosity']:.1f} % | {_g(r['reference'])} | "
                         f"{_g(r['check'])} | {r['check_over_reference']:.3f} | "
                         f"{_g(r['other_over_reference'], '{:.3f}')} |")
        lines += ["", f"Mean log10 ratio {_g(c['mean_log10_ratio'], '{:+.3f}')} (sd "
                  f"{_g(c['sd_log10_ratio'], '{:.3f}')} over the porosities); between the "
                  f"seeds {_g(c['mean_log10_seed_ratio'], '{:+.3f}')} (sd "
                  f"{_g(c['sd_log10_seed_ratio'], '{:.3f}')}).", ""]
    if not lines:
        lines = ["No check has run yet.", ""]
    return "\n".join(lines).rstrip()


def write(table: dict) -> None:
    OUT.mkdir(exist_ok=True)
    (OUT / "quasi_static.json").write_text(json.dumps(table, indent=2, allow_nan=False) + "\n")
    readme = HERE / "README.md"
    text = readme.read_text()
    if BEGIN in text:
        head, rest = text.split(BEGIN, 1)
        _, tail = rest.split(END, 1)
        readme.write_text(f"{head}{BEGIN}\n{markdown(table)}\n{END}{tail}")


def analyse(keys) -> dict:
    return {"ratio": RATIO, "checks": [t for t in map(compare, keys) if t is not None]}


def run(keys, workers: int | None) -> None:
    from ipsdem.runs.sweep import outcome_table, run_sweep

    cases = []
    for key in keys:
        set_key, name, _ = CHECKS[key]
        check_name, data, _ = check_config(set_key, name)
        cases.append((check_name, parse_config(data)))
    print(outcome_table(run_sweep(cases, OUT, workers=workers, progress=True)))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--checks", default=",".join(CHECKS),
                    help=f"which checks (of {', '.join(CHECKS)}), comma-separated")
    ap.add_argument("--workers", type=int, default=None,
                    help="worker processes (one run each; default one per core)")
    ap.add_argument("--analyse-only", action="store_true", help="run nothing; the table only")
    args = ap.parse_args(argv)
    keys = [k.strip().upper() for k in args.checks.split(",") if k.strip()]
    unknown = [k for k in keys if k not in CHECKS]
    if unknown:
        ap.error(f"--checks: {', '.join(unknown)} unknown; choose from {', '.join(CHECKS)}")
    if not args.analyse_only:
        try:
            run(keys, args.workers)
        except KeyboardInterrupt:
            print("stopped; run the same command again to continue the checks")
            return 130
    table = analyse(list(CHECKS))
    write(table)
    print(markdown(table))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
