"""The reproduction record's table: every number of every finished set, beside the paper's.

``python reproduction/table.py`` reads each set directory here that has a ``manifest.json``
(``ipsdem paper X -o reproduction/X`` writes it when the set has finished), computes its
summary from the committed results (``ipsdem.experiments.summary``), and writes
``table.json`` and the table in ``README.md`` (between the ``table`` markers).
``tests/test_reproduction.py`` checks that the committed results still give these numbers.
"""

from __future__ import annotations

import json
import math
import subprocess
from pathlib import Path

from ipsdem.experiments.summary import load_set, summarize

HERE = Path(__file__).resolve().parent
SETS = "ABCDE"
BEGIN, END = "<!-- table -->", "<!-- /table -->"


def set_rows(set_dir: Path) -> dict:
    """One set's numbers that the paper gives, its cost and where it came from."""
    data = load_set(set_dir)
    s = summarize(set_dir, data=data, write=True)
    runs = s["runs"]
    versions = sorted({r.results.version for r in data.runs if r.results is not None})
    numbers = [{k: n[k] for k in ("key", "label", "unit", "value", "stderr", "porosity",
                                  "paper", "paper_porosity", "abs_diff", "note")}
               for n in s["numbers"] if n["paper"] is not None]
    return {"set": s["set"], "title": s["title"], "numbers": numbers, "runs": len(runs),
            "complete": sum(r["status"] == "complete" for r in runs),
            "core_seconds": s["settings"]["wall_seconds"],
            "steps": s["settings"]["total_steps"], "ipsdem": versions,
            "notes": s["notes"]}


def _clean(x):
    """NaN as None, for strict JSON."""
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_clean(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def _fmt(value, unit: str, digits: int = 4) -> str:
    if value is None or not math.isfinite(value):
        return "-"
    return f"{100 * value:.{digits - 2}f} %" if unit == "porosity" else f"{value:.{digits}g}"


def markdown(table: dict) -> str:
    lines = ["| set | number | ipsdem | porosity | paper | difference |",
             "|---|---|---|---|---|---|"]
    for s in table["sets"]:
        for n in s["numbers"]:
            ours = _fmt(n["value"], n["unit"])
            if n["stderr"] is not None and math.isfinite(n["stderr"]):
                ours += " +- " + _fmt(n["stderr"], n["unit"], 2 if n["unit"] != "porosity" else 4)
            where = _fmt(n["porosity"], "porosity")
            lines.append(f"| {s['set']} | {n['label']} | {ours} | {where} | "
                         f"{_fmt(n['paper'], n['unit'])} | {_fmt(n['abs_diff'], n['unit'])} |")
    lines += ["", "| set | runs complete | core time | steps | ipsdem |", "|---|---|---|---|---|"]
    for s in table["sets"]:
        hours = (s["core_seconds"] or 0.0) / 3600
        lines.append(f"| {s['set']} | {s['complete']} of {s['runs']} | {hours:.2f} h "
                     f"(1 thread a run) | {s['steps']:,} | {', '.join(s['ipsdem'])} |")
    lines.append("")
    lines.append(f"Table written from commit {table['commit']}.")
    return "\n".join(lines)


def main() -> None:
    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=HERE,
                                capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        commit = "unknown"
    sets = [set_rows(HERE / k) for k in SETS if (HERE / k / "manifest.json").exists()]
    table = _clean({"commit": commit, "sets": sets})
    (HERE / "table.json").write_text(json.dumps(table, indent=2, allow_nan=False) + "\n")
    readme = HERE / "README.md"
    text = readme.read_text()
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    readme.write_text(f"{head}{BEGIN}\n{markdown(table)}\n{END}{tail}")
    print(markdown(table))


if __name__ == "__main__":
    main()
