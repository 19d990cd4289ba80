"""Run benchmark cases and append their records (benchmarks/README.md).

    python benchmarks/run.py                          # every default case of cases.toml
    python benchmarks/run.py --cases ipsdem_1t,ipsdem_2t,short_run
    python benchmarks/run.py --cases scaling --repeats 1
    python benchmarks/run.py --quick                  # a few steps each: does it run?
    python benchmarks/run.py --list

Names given to ``--cases`` are case names, their group (a table of ``cases.toml``, e.g.
``scaling`` for every size) or their kind (``lammps``); the cases a selected case is
compared with (its checks' ``against``) run as well, so that its ratios have their
baselines from the same run (``--no-baselines``: not).  The records go to
``benchmarks/records.jsonl`` (``--quick``: ``records-quick.jsonl``, which is not
committed; ``--records FILE``: another file); ``python benchmarks/report.py`` writes
``RESULTS.md`` from them.  Run it on a quiet machine: the load average and the core
probe at the start and the end are in every record.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import harness  # noqa: E402
from cases import build  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cases", default=None,
                    help="comma-separated case names, groups or kinds (default: every case "
                         "not marked default = false)")
    ap.add_argument("--quick", action="store_true",
                    help="the cases' quick sizes (a few steps: checks that they run; the "
                         "records say quick, and report.py leaves them out)")
    ap.add_argument("--records", type=Path, default=None,
                    help=f"records file to append to (default {harness.RECORDS.name}, with "
                         f"--quick {harness.QUICK_RECORDS.name}, in benchmarks/)")
    ap.add_argument("--repeats", type=int, default=None,
                    help="rounds for every case instead of the table's")
    ap.add_argument("--lammps-venv", default=None,
                    help="virtual environment holding LAMMPS (default $LAMMPS_VENV, then "
                         "/tmp/lmpvenv, then lmp on PATH)")
    ap.add_argument("--packing", default=None,
                    help="another reference packing (CSV x,y,z,r with its box in a JSON "
                         "beside it; default benchmarks/data/dense4500.csv)")
    ap.add_argument("--cases-file", type=Path, default=harness.CASES_FILE,
                    help="another case table (default benchmarks/cases.toml)")
    ap.add_argument("--no-baselines", action="store_true",
                    help="run only the cases named, not the ones they are compared with")
    ap.add_argument("--list", action="store_true", help="list the cases and exit")
    args = ap.parse_args(argv)
    if args.repeats is not None and args.repeats < 1:
        ap.error("--repeats must be at least 1")

    specs = harness.expand_cases(harness.read_table(args.cases_file), quick=args.quick)
    if args.list:
        for name, spec in specs.items():
            flag = "" if spec.get("default", True) else "  (only when named)"
            print(f"{name:28} {spec['kind']:11} {spec.get('what', '')}{flag}")
        return 0
    names = [n.strip() for n in args.cases.split(",") if n.strip()] if args.cases else None
    try:
        chosen = harness.select(specs, names, baselines=not args.no_baselines)
    except KeyError as err:
        ap.error(err.args[0])
    records_path = args.records or (harness.QUICK_RECORDS if args.quick else harness.RECORDS)

    ctx = harness.Context(quick=args.quick, lammps_venv=args.lammps_venv, packing=args.packing)
    cases = []
    for name in chosen:
        spec = dict(specs[name])
        if args.repeats is not None:
            spec["repeats"] = args.repeats
        cases.append(build(name, spec, ctx))
    print(f"cases: {', '.join(chosen)}" + (" (quick: not figures)" if args.quick else ""),
          flush=True)
    facts, results = harness.run_cases(
        cases, log=lambda text: print(text, file=sys.stderr, flush=True),
        probe_tries=1 if args.quick else 3)
    records = harness.make_records(cases, facts, results, args.quick)
    harness.append_records(records, records_path)

    from report import figure_lines, relative

    print()
    for line in figure_lines(records):
        print(line)
    print(f"\n{len(records)} record(s) appended to {relative(records_path)}")
    failed = [r["case"] for r in records if r["status"] == "failed"]
    if failed:
        print(f"failed: {', '.join(sorted(set(failed)))}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
