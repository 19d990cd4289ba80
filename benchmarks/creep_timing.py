"""Time to solution: a paper set's creep run, timed as a user runs it, against its target.

    python benchmarks/creep_timing.py [--set B] [--threads 2] [--dir DIR]
                                      [--sample PATH] [--creep-steps N] [--json FILE]

Runs ``ipsdem run`` on ``time_to_solution/make_X.toml`` (the sample: skipped when DIR
already holds ``made_X.h5``, or when ``--sample`` gives one) and then on
``creep_X.toml``, each in a process of its own, in DIR (default
``time_to_solution/runs``). Prints the machine, the load average and whether the two
threads had a core each (``core_probe.py``) before and after, and for each run its
steps, the run's own wall time (the results file's ``wall_seconds``, the summary line's
figure) and the whole process's. The targets (``cases.toml``; the history in
``archive.md``): set B's creep, 42 % to 30 %, within 5 minutes; set A's creep from 40 %
to 30 % within 30 minutes, counted as its share of the run's steps from the first sample
at or below 40 %. ``--creep-steps N`` stops the creep after N steps (a check that the
script runs; no target applies). The harness runs the same as its cases ``creep_B`` and
``creep_A`` (``cases.toml``).
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
import tomli_w
from common import describe_machine, load_average, machine_info
from core_probe import core_sharing, describe

import ipsdem
from ipsdem.io.checkpoint import checkpoint_path

HERE = Path(__file__).resolve().parent
CONFIGS = HERE / "time_to_solution"
#: seconds allowed, and the porosity the timed part starts at (None: the whole run)
TARGETS = {"B": (300.0, None), "A": (1800.0, 0.40)}
SUMMARY = re.compile(r"complete: (\d+) steps, .*, ([0-9.]+) s wall")


def run_ipsdem(config: Path, output: Path, threads: int | None) -> dict:
    """``ipsdem run CONFIG -o OUTPUT`` in a process of its own: its steps and wall times.

    ``run_seconds`` is the run's own wall time (the results file's ``wall_seconds``, the
    summary line's figure to full precision), ``whole_seconds`` the whole process's;
    ``threads`` None leaves the config's ``run.threads``."""
    cmd = [sys.executable, "-m", "ipsdem.cli", "run", str(config), "-o", str(output),
           "-q", "--overwrite"]
    if threads is not None:
        cmd += ["--threads", str(threads)]
    t0 = time.perf_counter()
    out = subprocess.run(cmd, cwd=output.parent, capture_output=True, text=True)
    whole = time.perf_counter() - t0
    if out.returncode != 0:
        raise SystemExit(f"{' '.join(cmd[2:])} failed:\n{out.stdout[-2000:]}{out.stderr[-2000:]}")
    m = SUMMARY.search(out.stdout)
    if m is None:
        raise SystemExit(f"no summary line in the output of {config.name}:\n{out.stdout[-2000:]}")
    run_seconds = ipsdem.read_results(output).wall_seconds
    return {"steps": int(m.group(1)),
            "run_seconds": float(m.group(2)) if run_seconds is None else float(run_seconds),
            "whole_seconds": whole}


def timed_share(results: Path, start_porosity: float | None) -> tuple[float, int | None]:
    """The share of the run's steps from its first sample at or below ``start_porosity``."""
    if start_porosity is None:
        return 1.0, None
    res = ipsdem.read_results(results)
    step, phi = np.asarray(res["step"]), np.asarray(res["porosity"])
    below = np.flatnonzero(phi <= start_porosity)
    if below.size == 0 or step[-1] == step[0]:
        return 0.0, None
    first = int(step[below[0]])
    return (step[-1] - first) / (step[-1] - step[0]), first


def creep_config(key: str, workdir: Path, steps: int | None) -> Path:
    """The set's creep config in ``workdir``; with ``steps``, stopped after that many."""
    src = CONFIGS / f"creep_{key}.toml"
    if steps is None:
        dst = workdir / src.name
        shutil.copyfile(src, dst)
        return dst
    cfg = tomllib.loads(src.read_text())
    for phase in cfg["phase"]:
        phase.setdefault("until", {})["steps"] = steps
    dst = workdir / f"creep_{key}_{steps}.toml"
    dst.write_text(tomli_w.dumps(cfg))
    return dst


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--set", dest="key", choices=sorted(TARGETS), default="B")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--dir", type=Path, default=CONFIGS / "runs",
                    help="where the sample and the runs are written")
    ap.add_argument("--sample", type=Path, default=None,
                    help="a sample to start from (a results file with its checkpoint beside it)")
    ap.add_argument("--creep-steps", type=int, default=None,
                    help="stop the creep after this many steps (no target applies)")
    ap.add_argument("--json", type=Path, default=None, help="also write the figures here")
    args = ap.parse_args()
    if args.threads < 1:
        ap.error(f"--threads must be at least 1, got {args.threads}")
    if args.creep_steps is not None and args.creep_steps < 1:
        ap.error(f"--creep-steps must be at least 1, got {args.creep_steps}")

    key, workdir = args.key, args.dir.resolve()
    workdir.mkdir(parents=True, exist_ok=True)
    sample = workdir / f"made_{key}.h5"
    print(f"machine: {describe_machine(machine_info())}")
    print(f"load average at start: {load_average()} (1, 5, 15 min)")
    print(f"cores at start: {describe(core_sharing())}")
    result = {"set": key, "threads": args.threads}
    if args.sample is not None:
        for src, dst in ((args.sample, sample),
                         (checkpoint_path(args.sample), checkpoint_path(sample))):
            if not src.is_file():
                raise SystemExit(f"--sample: {src} does not exist")
            if src.resolve() != dst.resolve():
                shutil.copyfile(src, dst)
        print(f"sample: {args.sample}")
    elif sample.is_file() and checkpoint_path(sample).is_file():
        print(f"sample: {sample} (made before; delete it to make it again)")
    else:
        shutil.copyfile(CONFIGS / f"make_{key}.toml", workdir / f"make_{key}.toml")
        made = run_ipsdem(workdir / f"make_{key}.toml", sample, args.threads)
        result["sample"] = made
        print(f"sample: {made['steps']:,} steps, {made['run_seconds']:.1f} s "
              f"({made['whole_seconds']:.1f} s the whole process)")
    config = creep_config(key, workdir, args.creep_steps)
    creep = run_ipsdem(config, workdir / f"creep_{key}.h5", args.threads)
    limit, start = TARGETS[key]
    share, first = timed_share(workdir / f"creep_{key}.h5", start)
    creep.update(timed_share=share, timed_from_step=first,
                 timed_seconds=share * creep["run_seconds"])
    result["creep"] = creep
    print(f"creep ({config.name}, {args.threads} thread{'s' if args.threads != 1 else ''}): {creep['steps']:,} steps, "
          f"{creep['run_seconds']:.1f} s ({creep['whole_seconds']:.1f} s the whole process)")
    if start is not None:
        print(f"  from {100 * start:.0f} % (step {first}): {share:.3f} of its steps, about "
              f"{creep['timed_seconds']:.0f} s")
    if args.creep_steps is None:
        result["target_seconds"] = limit
        met = creep["timed_seconds"] <= limit
        print(f"target: at most {limit:.0f} s; {creep['timed_seconds']:.1f} s is "
              f"{creep['timed_seconds'] / limit:.2f} of it: {'met' if met else 'missed'}")
    else:
        print("a shortened run (--creep-steps): no target applies")
    print(f"load average at end: {load_average()} (a load above ~0.3 before the start means "
          "other work shared the CPUs)")
    print(f"cores at end: {describe(core_sharing())}")
    if args.json is not None:
        args.json.write_text(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
