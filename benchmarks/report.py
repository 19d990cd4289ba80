"""Write ``benchmarks/RESULTS.md`` from the harness's records.

    python benchmarks/report.py [--records FILE] [--out FILE] [--runs 10] [--include-quick]

The page gives the latest run's figures against the targets of ``cases.toml`` (each ratio
over a baseline measured in the same run, with its range round by round), every figure
of that run, and one line for each earlier run; under 150 lines.  Without records it
says so and points to ``archive.md``, the measurements taken before the harness.  Quick
records (``run.py --quick``: a few steps, no figures) are left out unless
``--include-quick``.
"""

from __future__ import annotations

import argparse
import sys
from collections import defaultdict
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import harness  # noqa: E402

OUT = harness.HERE / "RESULTS.md"
MAX_LINES = 149
HEADER = ("# Benchmark results\n\n"
          "Written by `python benchmarks/report.py` from the records of `benchmarks/run.py` "
          "(`{records}`{count}); do not edit it by hand. The measurements taken before the "
          "harness, with their discussion, are in [archive.md](archive.md).\n")


# --------------------------------------------------------------------------- formatting

def fmt(value, unit: str) -> str:
    if value is None:
        return "-"
    if unit == "particle-steps/s":
        return f"{value / 1e6:.3f} M"
    if unit == "ns":
        return f"{value:.1f} ns"
    if unit == "s":
        return f"{value:.3f} s" if value < 10 else f"{value:.1f} s"
    if unit == "B":
        return f"{value:,.0f} B"
    return f"{value:.4g} {unit}".strip()


def fmt_range(lo, hi, unit: str) -> str:
    if lo is None or hi is None:
        return "-"
    return f"{fmt(lo, unit)} .. {fmt(hi, unit)}"


def fmt_probe(probe) -> str:
    if not probe:
        return "-"
    return f"{probe['port_bound']:.2f}x"


def fmt_load(load) -> str:
    return "-" if not load else f"{load[0]:.2f}"


def machine_line(m: dict) -> str:
    return (f"{m.get('model', '?')} ({m.get('llvm_cpu', '?')}, {m.get('vectors', '?')}), "
            f"{m.get('cores', '?')} cores, {m.get('cpus', '?')} logical CPUs "
            f"({m.get('affinity', '?')} usable), {m.get('memory_gib', '?')} GiB; Python "
            f"{m.get('python', '?')}, numba {m.get('numba', '?')} (threading layer "
            f"{m.get('threading_layer', '?')}), numpy {m.get('numpy', '?')}, ipsdem "
            f"{m.get('ipsdem', '?')}")


# --------------------------------------------------------------------------- runs

def runs_of(records: list[dict]) -> list[list[dict]]:
    """The records grouped by run, oldest first."""
    by_run = defaultdict(list)
    for rec in records:
        by_run[rec["run"]].append(rec)
    return sorted(by_run.values(), key=lambda rs: rs[0]["date"])


def checks_of(run: list[dict]) -> list[tuple[dict, dict]]:
    """``(record, evaluated check)`` for every check of a run's records."""
    index = {(r["case"], r["metric"]): r for r in run}
    out = []
    for rec in run:
        for check in rec.get("checks", []):
            out.append((rec, harness.evaluate_check(rec, check, index)))
    return out


def _met(ev: dict) -> str:
    return {True: "**met**", False: "**missed**", None: ""}[ev["met"]]


def _ratio_text(ev: dict, rec: dict) -> tuple[str, str]:
    """The check's value and its range over the rounds, as text."""
    if ev["value"] is None:
        return "-", ev["note"] or "-"
    if ev["against"]:
        rng = f"{ev['low']:.2f} .. {ev['high']:.2f}" if ev["low"] is not None else "-"
        return f"{ev['value']:.2f}", rng
    return fmt(ev["value"], rec["unit"]), fmt_range(ev["low"], ev["high"], rec["unit"])


def figure_lines(run: list[dict]) -> list[str]:
    """The targets and the figures of one run (markdown tables)."""
    lines = ["### Against the targets", ""]
    evaluated = checks_of(run)
    if evaluated:
        lines += ["Ratios are over the baseline named, the best of the cases listed in "
                  "`cases.toml`, measured in the same run; their range is round by round.",
                  "", "| check | case | value | range | baseline | target | |",
                  "|---|---|---|---|---|---|---|"]
    else:
        lines.append("No case of this run has a target.")
    for rec, ev in evaluated:
        value, rng = _ratio_text(ev, rec)
        lines.append(f"| {ev['what']} | `{rec['case']}` | {value} | {rng} | "
                     f"{'`' + ev['against'] + '`' if ev['against'] else ''} | "
                     f"{ev['target'] or '-'} | {_met(ev)} |")
    lines += ["", "### Figures", "",
              "Median over the rounds, with the range; a ratio is over the case's first "
              "baseline in this run.", "",
              "| case | what | metric | median | min .. max | rounds | ratio |",
              "|---|---|---|---|---|---|---|"]
    checks = {(r["case"], r["metric"]): ev for r, ev in evaluated if ev["against"]}
    missing = defaultdict(list)  # (status, reason) -> cases that did not run
    for rec in run:
        if rec["status"] != "ok":
            cases = missing[(rec["status"], harness.short_note(rec["note"], 200))]
            if rec["case"] not in cases:
                cases.append(rec["case"])
            continue
        ev = checks.get((rec["case"], rec["metric"]))
        ratio = f"{ev['value']:.2f} (`{ev['against']}`)" if ev else ""
        n = rec["params"].get("n")
        what = rec["what"] + (f" (N = {n:,})" if n and rec["kind"] in ("scaling", "memory")
                              else "")
        lines.append(f"| `{rec['case']}` | {what} | {rec['metric']} | "
                     f"{fmt(rec['value'], rec['unit'])} | "
                     f"{fmt_range(rec['min'], rec['max'], rec['unit'])} | {rec['repeats']} | "
                     f"{ratio} |")
    if missing:
        lines.append("")
    for (status, why), cases in missing.items():
        lines.append(f"- {status}: {', '.join(f'`{c}`' for c in cases)}"
                     + (f" ({why})" if why else ""))
    return lines


def run_facts(run: list[dict]) -> list[str]:
    r = run[0]
    dirty = " (with uncommitted changes)" if r.get("dirty") else ""
    quick = " **Quick run: a few steps a case, not figures.**" if r.get("quick") else ""
    return [f"{r['date']} on `{r['host']}`, commit `{r['commit'][:12]}`{dirty}.{quick}",
            "",
            f"Machine: {machine_line(r.get('machine', {}))}.",
            "",
            f"Load average (1 min) at the start {fmt_load(r.get('load_start'))}, at the end "
            f"{fmt_load(r.get('load_end'))} (above about 0.3 at the start, other work shared "
            "the CPUs). Core probe, 2 threads over 1 on a port-bound loop (2.0: a core "
            f"each): {fmt_probe(r.get('cores_start'))} at the start, "
            f"{fmt_probe(r.get('cores_end'))} at the end."]


def history_lines(runs: list[list[dict]], limit: int) -> list[str]:
    lines = ["| date | commit | CPU | load | probe start / end | targets met | missed |",
             "|---|---|---|---|---|---|---|"]
    for run in reversed(runs[-limit:]):
        r = run[0]
        evs = [(rec, ev) for rec, ev in checks_of(run) if ev["met"] is not None]
        missed = [f"`{rec['case']}` {rec['metric']}" for rec, ev in evs if not ev["met"]]
        m = r.get("machine", {})
        lines.append(f"| {r['date']} | `{r['commit'][:8]}`{'+' if r.get('dirty') else ''} | "
                     f"{m.get('llvm_cpu', '?')}, {m.get('vectors', '?')} | "
                     f"{fmt_load(r.get('load_start'))} | {fmt_probe(r.get('cores_start'))} / "
                     f"{fmt_probe(r.get('cores_end'))} | {sum(bool(ev['met']) for _, ev in evs)} "
                     f"of {len(evs)} | {', '.join(missed)} |")
    return lines


# --------------------------------------------------------------------------- the page

def target_list(cases_file: Path = harness.CASES_FILE) -> list[str]:
    """The targets of the case table, one line for each (a group of expanded cases once):
    no figures."""
    from cases import KINDS

    lines = []
    for group, spec in harness.read_table(cases_file).get("case", {}).items():
        kind = KINDS.get(spec.get("kind"))
        units = {m.name: m.unit for m in kind.metrics} if kind else {}
        first = kind.metrics[0].name if kind and kind.metrics else ""
        name = f"`{spec.get('name', group)}`"
        if spec.get("expand"):
            name += " (" + "; ".join(f"{k} {', '.join(map(str, v))}"
                                     for k, v in spec["expand"].items()) + ")"
        for check in spec.get("check", []):
            target = harness.target_text(check, units.get(check.get("metric", first), ""))
            if not target:
                continue
            over = (" (over the best of " + ", ".join(f"`{a}`" for a in check["against"])
                    + " in the same run)" if "against" in check else "")
            lines.append(f"- {name}: {check.get('what', '')}{over}: {target}")
    return lines


def no_records_page(records_path: Path, quick_only: bool = False) -> str:
    where = (f"`{relative(records_path)}` holds only quick ones, which are not figures"
             if quick_only else f"`{relative(records_path)}` holds none"
             if Path(records_path).exists() else f"there is no `{relative(records_path)}` yet")
    return (HEADER.format(records=relative(records_path), count="") + "\n"
            f"**No records have been taken with this harness yet**: {where}. "
            "Run `python benchmarks/run.py` "
            "on a quiet machine, then `python benchmarks/report.py` to write this page from "
            "the records (`benchmarks/README.md`). Until then the figures are those of "
            "[archive.md](archive.md): throughput against LAMMPS, scaling and memory, time "
            "to solution, each with the machine and the day it was measured on.\n\n"
            "The targets the harness checks (`cases.toml`):\n\n"
            + "\n".join(target_list()) + "\n")


def render(records: list[dict], records_path: Path, runs: int = 10,
           include_quick: bool = False) -> str:
    chosen = [r for r in records if include_quick or not r.get("quick")]
    if not chosen:
        return no_records_page(records_path, quick_only=bool(records))
    all_runs = runs_of(chosen)
    latest = all_runs[-1]
    head = HEADER.format(records=relative(records_path),
                         count=f": {len(chosen)} records of {len(all_runs)} "
                         f"run{'s' if len(all_runs) != 1 else ''}").splitlines()
    body = head + ["", "## Latest run", ""] + run_facts(latest) + [""] + figure_lines(latest)
    earlier = all_runs[:-1]
    if earlier:
        room = MAX_LINES - len(body) - 6
        shown = max(0, min(runs, room, len(earlier)))
        if shown:
            body += ["", "## Earlier runs", "",
                     f"Latest first ({shown} of {len(earlier)}); a target's figures are in "
                     "the records.", ""]
            body += history_lines(earlier, shown)
    if len(body) > MAX_LINES:
        body = body[:MAX_LINES - 1] + ["", "(cut here to keep the page short: the records "
                                       "hold the rest)"]
    return "\n".join(body) + "\n"


def relative(path: Path) -> str:
    path = Path(path).resolve()
    try:
        return str(path.relative_to(harness.ROOT))
    except ValueError:
        return str(path)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--records", type=Path, default=harness.RECORDS,
                    help="records file (default benchmarks/records.jsonl)")
    ap.add_argument("--out", type=Path, default=OUT,
                    help="page to write (default benchmarks/RESULTS.md); - for stdout")
    ap.add_argument("--runs", type=int, default=10, help="earlier runs listed (10)")
    ap.add_argument("--include-quick", action="store_true",
                    help="also the quick records (a few steps: not figures)")
    args = ap.parse_args(argv)
    text = render(harness.read_records(args.records), args.records, args.runs,
                  args.include_quick)
    if str(args.out) == "-":
        sys.stdout.write(text)
    else:
        args.out.write_text(text)
        print(f"wrote {relative(args.out)} ({len(text.splitlines())} lines)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
