"""The reproduction record's table: every number of every finished set, beside the paper's.

``python reproduction/table.py`` reads each set directory here, computes its summary from
the committed results (``ipsdem.experiments.summary``), and writes ``table.json`` and the
table in ``README.md`` (between the ``table`` markers).  A finished set has a
``manifest.json`` (``ipsdem paper X -o reproduction/X`` writes it when every run has
finished); an unfinished one is read through its complete runs alone
(``ipsdem.experiments.paper.provisional_manifest``), and its numbers are marked
provisional.
``tests/test_reproduction.py`` checks that the committed results still give these numbers.
"""

from __future__ import annotations

import json
import math
import subprocess
from pathlib import Path

from ipsdem.experiments.paper import provisional_manifest
from ipsdem.experiments.presets import plan
from ipsdem.experiments.summary import load_set, summarize

HERE = Path(__file__).resolve().parent
SETS = "ABCDE"
BEGIN, END = "<!-- table -->", "<!-- /table -->"


def manifest_of(set_dir: Path, names=None) -> dict | None:
    """None for a finished set (its ``manifest.json`` is read), else the provisional
    manifest of its complete runs (of those among ``names``, where given: the runs a
    table was written from)."""
    if (set_dir / "manifest.json").exists():
        return None
    manifest = provisional_manifest(plan(set_dir.name), set_dir)
    if names is not None:
        keep = set(names)
        manifest["runs"] = [r for r in manifest["runs"] if r["name"] in keep]
    return manifest


def set_rows(set_dir: Path, manifest: dict | None) -> dict:
    """One set's numbers that the paper gives, its cost and where it came from;
    ``manifest`` as :func:`manifest_of` gives it."""
    data = load_set(set_dir, manifest)
    # an unfinished set's summary is not written: summary.json is the finished set's
    s = summarize(set_dir, data=data, write=manifest is None)
    runs = s["runs"]
    versions = sorted({r.results.version for r in data.runs if r.results is not None})
    numbers = [{k: n[k] for k in ("key", "label", "unit", "value", "stderr", "porosity",
                                  "paper", "paper_says", "paper_porosity", "abs_diff",
                                  "note")}
               for n in s["numbers"] if n["paper"] is not None or n["paper_says"]]
    return {"set": s["set"], "title": s["title"], "numbers": numbers,
            "provisional": manifest is not None,
            "runs_used": None if manifest is None else [r["name"] for r in manifest["runs"]],
            "runs": len(runs) if manifest is None else manifest["provisional"]["planned"],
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
    if unit == "porosity":
        return f"{100 * value:.{digits - 2}f} %"
    if unit == "s":  # a real time: minutes read better than thousands of seconds
        return f"{value / 60:.{digits - 1}g} min"
    return f"{value:.{digits}g}"


def markdown(table: dict) -> str:
    lines = ["| set | number | ipsdem | porosity | paper | difference |",
             "|---|---|---|---|---|---|"]
    for s in table["sets"]:
        name = f"{s['set']} (provisional)" if s["provisional"] else s["set"]
        for n in s["numbers"]:
            ours = _fmt(n["value"], n["unit"])
            if n["stderr"] is not None and math.isfinite(n["stderr"]):
                ours += " +- " + _fmt(n["stderr"], n["unit"], 2 if n["unit"] != "porosity" else 4)
            where = _fmt(n["porosity"], "porosity")
            paper = n["paper_says"] if n["paper"] is None else _fmt(n["paper"], n["unit"])
            lines.append(f"| {name} | {n['label']} | {ours} | {where} | "
                         f"{paper} | {_fmt(n['abs_diff'], n['unit'])} |")
    lines += ["", "| set | runs complete | core time | steps | ipsdem |", "|---|---|---|---|---|"]
    for s in table["sets"]:
        hours = (s["core_seconds"] or 0.0) / 3600
        lines.append(f"| {s['set']} | {s['complete']} of {s['runs']} | {hours:.2f} h "
                     f"(1 thread a run) | {s['steps']:,} | {', '.join(s['ipsdem'])} |")
    lines.append("")
    if any(s["provisional"] for s in table["sets"]):
        lines.append("A provisional set has not finished: its numbers come from its "
                     "complete runs alone, and its time and steps are theirs.")
        lines.append("")
    lines.append(f"Table written from commit {table['commit']}.")
    return "\n".join(lines)


def main() -> None:
    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=HERE,
                                capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        commit = "unknown"
    sets = []
    for key in SETS:
        set_dir = HERE / key
        if not set_dir.is_dir():
            continue
        manifest = manifest_of(set_dir)
        if manifest is None or manifest["runs"]:  # finished, or with a complete run
            sets.append(set_rows(set_dir, manifest))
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
