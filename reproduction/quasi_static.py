"""Is the record quasi-static?  Runs of the record again at a tenth of adaptive Z's target.

    python reproduction/quasi_static.py [--checks B,EW] [--workers 2] [--analyse-only]
    python reproduction/quasi_static.py --keep-states EW      # beside ipsdem paper E

Adaptive Z sets the model's Z so that the contacts' approach keeps a target inertial number
(``[pressure_solution.adaptive] inertial_number``, 1e-4 in the presets).  The record is
quasi-static if its rates do not change when that target falls.  Two designs:

- **A whole run** (``B``): one run of the record, as its set's config has it, again with
  only the target ten times smaller (the same seed, so the same sample bit for bit up to
  the start of creep), into ``reproduction/quasi_static/NAME_I<target>.h5``; rate* (the
  set's own rate curve: :data:`ipsdem.experiments.common.RATE_STEP` bins smoothed over
  :data:`~ipsdem.experiments.common.RATE_WINDOW`) of the two compared at porosities through
  the creep.  Compaction goes by grain-scale collapses, so a single run's rate* is noisy:
  the scale against which a ratio means something is the same run's other seed at the
  default target, which the table gives beside it.  Set B at 1 MPa and friction 0.01, seed
  1 (about 3.5 M creep steps at the smaller target, an hour on one core); its other seed,
  seed 2.
- **Windows from the record's own states** (``EW``): set E at cv = 0.4, seed 1, whose whole
  run at the smaller target would take some 20 M steps of 10,000 spheres (a day on a core).
  As the record's run creeps past each of :data:`WINDOWS`'s porosity levels, ``--keep-states``
  keeps its checkpoint (``quasi_static/states/``, committed).  From each state a run at the
  tenth of the target creeps through a window of :data:`WIDTH` porosity; since the record
  continues from that same state bit for bit, its own time series is the window at the
  default target.  Both windows' mean rate* (:func:`ipsdem.analysis.rates.window_rate`,
  strain over t* from :data:`LEAD` below the state's porosity to :data:`WIDTH` further
  down) are compared.  Both start from one state, so the ratio measures the target alone.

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
import os
import shutil
import time
import tomllib
from pathlib import Path

import numpy as np

from ipsdem.analysis.rates import interp_log_rate, rate_curve, window_rate
from ipsdem.experiments.common import RATE_STEP, RATE_WINDOW
from ipsdem.io.results import ResultsError, read_info, read_results
from ipsdem.model.config import parse_config

HERE = Path(__file__).resolve().parent
OUT = HERE / "quasi_static"
BEGIN, END = "<!-- quasi-static -->", "<!-- /quasi-static -->"
#: each check: (set, the run checked, the same setting's other seed)
CHECKS = {
    "B": ("B", "B_stress=1e+06_friction=0.01_seed=1", "B_stress=1e+06_friction=0.01_seed=2"),
}
#: each windows check: (set, the run whose states start the windows, the porosity levels)
WINDOWS = {"EW": ("E", "E_cv=0.4_seed=1", (0.35, 0.30, 0.25))}
#: the target divided by this in the check
RATIO = 10.0
#: a window: from LEAD below the state's porosity down WIDTH further
LEAD, WIDTH = 0.001, 0.005
STATES = OUT / "states"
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


def state_path(name: str, level: float) -> Path:
    return STATES / f"{name}_at{level:.2f}.checkpoint.h5"


def creep_state(path: Path) -> tuple[int, float, float] | None:
    """``(step, porosity, model Z)`` of a checkpoint's last sample, where pressure solution
    was on in it (None: not yet creeping, or no checkpoint)."""
    import h5py

    try:
        with h5py.File(path, "r", locking=False) as h5:
            ts = h5["timeseries"]
            if not len(ts["step"]) or not ts["z_model"][-1] > 0.0:
                return None
            return int(ts["step"][-1]), float(ts["porosity"][-1]), float(ts["z_model"][-1])
    except (OSError, KeyError):
        return None


def keep_once(key: str, seen=None):
    """One look at the record's checkpoint: where it lies below levels of the check that
    have no state yet, keep it (a copy, made atomically) for the lowest of them, the
    nearest; a higher one it passed without a state is missed.  Returns ``(the
    checkpoint's stamp, whether nothing is left to keep)``; ``seen``, the stamp of the last
    look, skips a checkpoint already looked at."""
    set_key, name, levels = WINDOWS[key]
    ckpt = HERE / set_key / f"{name}.checkpoint.h5"
    kept = [lv for lv in levels if state_path(name, lv).exists()]
    # the levels still to come: below the lowest kept (a higher one without a state was
    # passed before the look that kept it: missed, not to be filled from further down)
    pending = [lv for lv in levels if not kept or lv < min(kept)]
    try:
        done = read_info(HERE / set_key / f"{name}.h5").status == "complete"
    except ResultsError:
        done = False
    if not pending or done:
        return seen, True
    stamp = ckpt.stat().st_mtime_ns if ckpt.exists() else None
    if stamp is None or stamp == seen:
        return seen, False
    STATES.mkdir(parents=True, exist_ok=True)
    tmp = STATES / f".{name}.tmp"
    shutil.copyfile(ckpt, tmp)  # the run replaces its checkpoint atomically
    state = creep_state(tmp)
    if state is None:  # not creeping yet
        tmp.unlink()
        return stamp, False
    passed = [lv for lv in pending if state[1] < lv]
    if passed:
        # kept for the nearest level it passed; the higher ones it passed are missed
        os.replace(tmp, state_path(name, min(passed)))
        print(f"{name}: kept step {state[0]:,} at {100 * state[1]:.2f} % for "
              f"{100 * min(passed):.0f} %", flush=True)
    else:
        tmp.unlink()
    return stamp, not [lv for lv in pending if lv <= state[1]]


def keep_states(key: str, poll: float = 30.0) -> None:
    """Beside the record's run: :func:`keep_once` every ``poll`` seconds until every level
    has its state or the run is complete."""
    seen, done = None, False
    while not done:
        seen, done = keep_once(key, seen)
        if not done:
            time.sleep(poll)
    _, name, levels = WINDOWS[key]
    print(f"{name}: states kept for " + (", ".join(
        f"{100 * lv:.0f} %" for lv in levels if state_path(name, lv).exists()) or "none"))


def window_config(key: str, level: float) -> tuple[str, dict, float] | None:
    """(the window's run name, its config, the state's porosity) from the state kept for
    ``level``: the record's config, with the state as its sample, one creep phase through
    the window, the target and the starting Z (the state's) divided by :data:`RATIO`
    (None: no state kept yet)."""
    set_key, name, _ = WINDOWS[key]
    path = state_path(name, level)
    state = creep_state(path) if path.exists() else None
    if state is None:
        return None
    _, porosity, z = state
    whole_run, data, _ = check_config(set_key, name)  # the target already divided
    data["pressure_solution"]["z"] = z / RATIO
    # relative to the folder the window's config is written to, so that the record names
    # no machine's path (parse it with ``base_dir=OUT``)
    data["sample"] = {"source": "checkpoint",
                      "path": (path.relative_to(OUT).as_posix() if path.is_relative_to(OUT)
                               else str(path))}
    creep = dict(data["phase"][-1])
    creep["until"] = {"porosity": round(porosity - LEAD - WIDTH - 0.5 * LEAD, 6)}
    data["phase"] = [creep]
    return f"{name}_at{level:.2f}{whole_run[len(name):]}", data, porosity


def window_ratio(reference, check, state_step: int, start: float) -> dict:
    """The windows' mean rate* from ``start - LEAD`` down :data:`WIDTH`: the record's
    (``reference``, a time-series mapping, from the state's step on) and the check's (a
    run from that state), both on the height at ``start`` (derived; see
    :func:`ipsdem.analysis.rates.window_rate`)."""
    step = np.asarray(reference["step"])
    ref = {k: np.asarray(v)[step >= state_step] for k, v in reference.items()}
    a, b = start - LEAD, start - LEAD - WIDTH
    rate_ref = window_rate(ref, b, start=a, units="star", reference=start)
    rate_chk = window_rate(check, b, start=a, units="star", reference=start)
    return {"reference": rate_ref, "check": rate_chk, "check_over_reference": rate_chk / rate_ref}


def _steps_to(series, first: int, end: float) -> int | None:
    """The steps from step ``first`` until the porosity of ``series`` first lies at or below
    ``end`` (None: not yet)."""
    s, p = np.asarray(series["step"]), np.asarray(series["porosity"], dtype=float)
    passed = s[(s >= first) & (p <= end)]
    return int(passed[0]) - first if passed.size else None


def compare_windows(key: str) -> dict | None:
    """One windows check's table: for each level with a state of the record's run and a
    finished window, the two mean rates* and their ratio.  A state the record does not
    pass through (one kept from an earlier run of it) is listed as stale, not compared;
    a window the record has not yet crept through waits."""
    set_key, name, levels = WINDOWS[key]
    record = HERE / set_key / f"{name}.h5"
    if not record.exists():
        return None
    ref = read_results(record)
    step, phi = np.asarray(ref["step"]), np.asarray(ref["porosity"], dtype=float)
    rows, stale = [], []
    for level in levels:
        made = window_config(key, level)
        if made is None:
            continue
        check_name, _, porosity = made
        path = OUT / f"{check_name}.h5"
        if not path.exists() or (chk := read_results(path)).status != "complete":
            continue
        state_step = creep_state(state_path(name, level))[0]
        at = np.flatnonzero(step == state_step)
        if not at.size or phi[at[0]] != porosity:
            stale.append(level)
            continue
        try:
            r = window_ratio(ref.timeseries, chk.timeseries, state_step, porosity)
        except ValueError:  # the record has not crept through the window yet
            continue
        end = porosity - LEAD - WIDTH
        rows.append({"level": level, "porosity": porosity, "state_step": state_step,
                     **{k: _finite(v) for k, v in r.items()}, "check_run": check_name,
                     "check_steps": _steps_to(chk, 0, end),
                     "reference_steps": _steps_to(ref, state_step, end)})
    rows = [r for r in rows if r["check_over_reference"] is not None]
    if not rows and not stale:
        return None
    logs = np.log10([r["check_over_reference"] for r in rows])
    return {"check": key, "kind": "windows", "set": set_key, "run": name,
            "target": check_config(set_key, name)[2] * RATIO,
            "lead": LEAD, "width": WIDTH, "rows": rows, "stale_levels": stale,
            "mean_log10_ratio": _finite(float(np.mean(logs))) if logs.size else None,
            "sd_log10_ratio": _finite(float(np.std(logs, ddof=1))) if logs.size > 1 else None}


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
        if c.get("kind") == "windows":
            lines += _windows_markdown(c)
            continue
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


def _windows_markdown(c: dict) -> list[str]:
    lines = [f"**{c['set']}: windows from the states of `{c['run']}`**, at I = "
             f"{c['target']:.0e} (the record, from each state on) against I = "
             f"{c['target'] / RATIO:.0e}; mean rate* from {100 * c['lead']:.1f} % below the "
             f"state's porosity down {100 * c['width']:.1f} % further.", "",
             "| level | state's porosity | rate* | rate* at I/10 | ratio | steps | steps at I/10 |",
             "|---|---|---|---|---|---|---|"]
    for r in c["rows"]:
        lines.append(f"| {100 * r['level']:.0f} % | {100 * r['porosity']:.2f} % | "
                     f"{_g(r['reference'])} | {_g(r['check'])} | "
                     f"{r['check_over_reference']:.3f} | {_g(r['reference_steps'], '{:,}')} | "
                     f"{_g(r['check_steps'], '{:,}')} |")
    if c.get("stale_levels"):
        lines += ["", "Stale states (not on the record's run; keep them again): " + ", ".join(
            f"{100 * lv:.0f} %" for lv in c["stale_levels"])]
    lines += ["", f"Mean log10 ratio {_g(c['mean_log10_ratio'], '{:+.3f}')} (sd "
              f"{_g(c['sd_log10_ratio'], '{:.3f}')} over the windows).", ""]
    return lines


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
    tables = [compare(k) if k in CHECKS else compare_windows(k) for k in keys]
    return {"ratio": RATIO, "checks": [t for t in tables if t is not None]}


def run(keys, workers: int | None) -> None:
    from ipsdem.runs.sweep import outcome_table, run_sweep

    cases = []
    for key in keys:
        if key in CHECKS:
            set_key, name, _ = CHECKS[key]
            check_name, data, _ = check_config(set_key, name)
            cases.append((check_name, parse_config(data)))
            continue
        for level in WINDOWS[key][2]:
            made = window_config(key, level)
            if made is None:
                print(f"{key}: no state kept for {100 * level:.0f} % yet "
                      "(--keep-states beside the record's run)")
                continue
            cases.append((made[0], parse_config(made[1], base_dir=OUT)))
    if cases:
        print(outcome_table(run_sweep(cases, OUT, workers=workers, progress=True)))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    every = [*CHECKS, *WINDOWS]
    ap.add_argument("--checks", default=",".join(every),
                    help=f"which checks (of {', '.join(every)}), comma-separated")
    ap.add_argument("--keep-states", metavar="CHECK", choices=sorted(WINDOWS),
                    help="run nothing: keep the record's states for a windows check as "
                         "its run creeps (beside ipsdem paper), then stop")
    ap.add_argument("--workers", type=int, default=None,
                    help="worker processes (one run each; default one per core)")
    ap.add_argument("--analyse-only", action="store_true", help="run nothing; the table only")
    args = ap.parse_args(argv)
    if args.keep_states:
        keep_states(args.keep_states)
        return 0
    keys = [k.strip().upper() for k in args.checks.split(",") if k.strip()]
    unknown = [k for k in keys if k not in every]
    if unknown:
        ap.error(f"--checks: {', '.join(unknown)} unknown; choose from {', '.join(every)}")
    if not args.analyse_only:
        try:
            run(keys, args.workers)
        except KeyboardInterrupt:
            print("stopped; run the same command again to continue the checks")
            return 130
    table = analyse(every)
    write(table)
    print(markdown(table))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
