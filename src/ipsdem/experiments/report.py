"""One self-contained HTML page of simulation sets against the paper.

``ipsdem report DIR [DIR ...] [-o report.html]``: for each set directory
(``manifest.json`` and its runs' results) the summary numbers are computed
(:func:`ipsdem.experiments.summary.summarize`, which also writes
``summary.json``) and the figures drawn
(:func:`ipsdem.plotting.figures.make_figures`, ``figures/``); the page holds
the set's title, whether it is a quick (smaller) or full-size run, a table of
each number beside the paper's with the difference, the run settings and
cost, and the figures embedded as base64 PNG (no other files needed).
"""

from __future__ import annotations

import base64
import html
import math
from datetime import datetime, timezone
from pathlib import Path

import click

from ipsdem import __version__

__all__ = ["render_set", "report_command", "write_report"]

PAPER_REF = ("van den Ende, Marketos, Niemeijer &amp; Spiers (2018), J. Geophys. Res. Solid "
             "Earth, doi:10.1002/2017JB014440")

STYLE = """
body { font-family: sans-serif; max-width: 1150px; margin: 2em auto; padding: 0 1em;
       color: #222; line-height: 1.4; }
h1 { font-size: 1.6em; } h2 { border-bottom: 2px solid #ccc; padding-bottom: .2em;
     margin-top: 2em; } h3 { font-size: 1.1em; margin-top: 1.5em; }
table { border-collapse: collapse; margin: .5em 0 1em; font-size: .88em; }
th, td { border: 1px solid #ccc; padding: .25em .5em; text-align: left; vertical-align: top; }
th { background: #f0f0f0; } td.num { text-align: right; font-family: monospace;
     white-space: nowrap; }
tr.nan td { background: #fff6e0; }
.mode { display: inline-block; padding: .1em .6em; border-radius: .3em; font-size: .85em;
        background: #e8eef8; } .mode.quick { background: #fdeecf; }
figure { margin: 1em 0 2em; } figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-size: .88em; color: #444; } .note { color: #555; font-size: .88em; }
.error { color: #a00; }
"""


# ------------------------------------------------------------------ formatting
def _num(x, digits: int = 4) -> str:
    if x is None:
        return "unknown"
    if isinstance(x, float) and not math.isfinite(x):
        return "NaN"
    if isinstance(x, int):
        return str(x)
    return f"{x:.{digits}g}"


def _pct(p, digits: int = 1) -> str:
    return "" if p is None or not math.isfinite(p) else f"{100 * p:.{digits}f} %"


def _is_porosity(n: dict) -> bool:
    return n.get("unit") == "porosity"


def _value(n: dict) -> str:
    if _is_porosity(n):
        return _pct(n["value"], 2) if math.isfinite(n["value"]) else "NaN"
    v = _num(n["value"])
    if n.get("stderr") is not None and math.isfinite(n["stderr"]):
        v += f" &plusmn; {_num(n['stderr'], 2)}"
    return v


def _paper(n: dict) -> str:
    if n.get("paper") is None:
        return html.escape(n.get("paper_says") or "") or "&ndash;"
    if _is_porosity(n):
        return _pct(n["paper"], 2)
    v = _num(n["paper"])
    if n.get("paper_stderr") is not None:
        v += f" &plusmn; {_num(n['paper_stderr'], 2)}"
    return v


def _difference(n: dict) -> str:
    if n.get("paper") is None:
        return "&ndash;"
    if n.get("abs_diff") is None or not math.isfinite(n["abs_diff"]):
        return "not computed"
    out = (f"{100 * n['abs_diff']:+.2f} points" if _is_porosity(n)
           else f"{n['abs_diff']:+.3g}")
    if n.get("rel_diff") is not None and math.isfinite(n["rel_diff"]):
        out += f" ({100 * n['rel_diff']:+.1f} %)"
    return out


def _duration(seconds) -> str:
    if seconds is None:
        return "unknown"
    s = int(round(seconds))
    h, rem = divmod(s, 3600)
    m, s = divmod(rem, 60)
    return f"{h}:{m:02d}:{s:02d} ({seconds:.0f} s)"


def _numbers_table(numbers: list) -> str:
    rows = ["<table><tr><th>number</th><th>this run</th><th>paper</th>"
            "<th>difference (this &minus; paper)</th><th>porosity (this / paper)</th>"
            "<th>note</th></tr>"]
    for n in numbers:
        nan = not (isinstance(n["value"], float) and math.isfinite(n["value"]))
        poro = _pct(n.get("porosity"))
        if n.get("paper_porosity") is not None:
            poro += f" / {_pct(n['paper_porosity'])}"
        note = html.escape(n.get("note") or "")
        if n.get("reference") is not None:
            ref = f"{html.escape(n.get('reference_label') or 'reference')}: {_num(n['reference'])}"
            note = ref + ("; " + note if note else "")
        unit = (f" [{html.escape(n['unit'])}]"
                if n.get("unit") and n["unit"] not in ("-", "porosity") else "")
        cls = ' class="nan"' if nan else ""
        rows.append(f"<tr{cls}><td>{html.escape(n['label'])}{unit}</td>"
                    f'<td class="num">{_value(n)}</td><td class="num">{_paper(n)}</td>'
                    f'<td class="num">{_difference(n)}</td><td class="num">{poro}</td>'
                    f'<td class="note">{note}</td></tr>')
    rows.append("</table>")
    return "\n".join(rows)


def _settings_table(summary: dict) -> str:
    s = summary["settings"]
    status = ", ".join(f"{v} {html.escape(str(k))}" for k, v in s["status"].items())
    params = "; ".join(
        html.escape(k) + ": " + ", ".join(html.escape(v if isinstance(v, str) else _num(v))
                                          for v in vals)
        for k, vals in s["parameters"].items())
    rows = [("runs", f"{s['runs']} ({status}); {s['runs_with_rates']} with a rate curve"),
            ("spheres per run", ", ".join(str(n) for n in s["spheres_per_run"]) or "unknown"),
            ("spheres, all runs", str(s["spheres_total"])),
            ("time steps, all runs", _num(s["total_steps"]) if s["total_steps"] is not None
             else "unknown"),
            ("wall time, all runs (sum)", _duration(s["wall_seconds"])),
            ("parameters", params or "&ndash;")]
    return ("<table>" + "".join(f"<tr><th>{k}</th><td>{v}</td></tr>" for k, v in rows)
            + "</table>")


def _runs_table(summary: dict) -> str:
    rows = ["<table><tr><th>run</th><th>parameters</th><th>status</th><th>spheres</th>"
            "<th>steps</th><th>wall time</th><th>porosity: start &rarr; lowest</th>"
            "<th>remark</th></tr>"]
    for r in summary["runs"]:
        params = ", ".join(f"{k} = {v if isinstance(v, str) else _num(v)}"
                           for k, v in r["params"].items())
        rows.append(
            f"<tr><td>{html.escape(r['name'])}</td><td>{html.escape(params)}</td>"
            f"<td>{html.escape(str(r['status']))}</td><td class=\"num\">{_num(r['spheres'])}</td>"
            f"<td class=\"num\">{_num(r['steps'])}</td>"
            f"<td class=\"num\">{_duration(r['wall_seconds'])}</td>"
            f"<td class=\"num\">{_pct(r['start_porosity'])} &rarr; {_pct(r['min_porosity'])}</td>"
            f"<td class=\"note\">{html.escape(r['error'] or '')}</td></tr>")
    rows.append("</table>")
    return "\n".join(rows)


def _embed(path: Path, caption: str) -> str:
    data = base64.b64encode(Path(path).read_bytes()).decode("ascii")
    return (f"<figure><img alt=\"{html.escape(path.stem)}\" src=\"data:image/png;base64,{data}\">"
            f"<figcaption>{html.escape(caption)}</figcaption></figure>")


# ------------------------------------------------------------------ sections
def render_set(set_dir) -> str:
    """The HTML section of one set directory (computes its summary and figures)."""
    from ipsdem.experiments.summary import load_set, summarize
    from ipsdem.plotting.figures import CAPTIONS, make_figures

    set_dir = Path(set_dir)
    try:
        data = load_set(set_dir)
    except (FileNotFoundError, ValueError) as err:
        return (f"<section><h2>{html.escape(str(set_dir))}</h2>"
                f"<p class=\"error\">not included: {html.escape(str(err))}</p></section>")
    summary = summarize(set_dir, data=data)
    try:
        figures = [p for p in make_figures(set_dir, data=data, summary=summary)
                   if p.suffix == ".png"]
        fig_error = ""
    except Exception as err:  # a figure that fails must not lose the tables
        figures, fig_error = [], f"the figures could not be drawn: {err}"
    quick = summary.get("quick")
    mode = ("<span class=\"mode quick\">quick: smaller and shorter than the paper's runs</span>"
            if quick else "<span class=\"mode\">full size (the paper's settings)</span>"
            if quick is False else "<span class=\"mode\">mode not stated</span>")
    parts = [f"<section><h2>{html.escape(summary['title'])}</h2>",
             f"<p>{mode} &nbsp; directory: <code>{html.escape(str(set_dir))}</code></p>",
             "<h3>Numbers against the paper</h3>"]
    if summary["numbers"]:
        parts.append(_numbers_table(summary["numbers"]))
    else:
        parts.append("<p>no numbers for this set</p>")
    parts.append("<p class=\"note\">Difference: this run minus the paper's value, and that "
                 "relative to the paper's value (porosities: in percentage points). NaN: not "
                 "computed (the note says why). A number taken at another porosity than the "
                 "paper's is not strictly comparable; the note says so. Method: "
                 + html.escape(summary.get("method", "")) + ".</p>")
    if summary.get("notes"):
        parts.append("<h3>Notes</h3><ul>" + "".join(f"<li>{html.escape(n)}</li>"
                                                   for n in summary["notes"]) + "</ul>")
    parts += ["<h3>Run settings and cost</h3>", _settings_table(summary), _runs_table(summary),
              "<h3>Figures</h3>"]
    if fig_error:
        parts.append(f"<p class=\"error\">{html.escape(fig_error)}</p>")
    for p in figures:
        parts.append(_embed(p, CAPTIONS.get(p.stem, p.stem)))
    parts.append("</section>")
    return "\n".join(parts)


def write_report(dirs, out_html="report.html") -> Path:
    """Write one self-contained HTML page for the set directories ``dirs``; returns its path."""
    dirs = [Path(d) for d in ([dirs] if isinstance(dirs, (str, Path)) else dirs)]
    out = Path(out_html)
    sections = [render_set(d) for d in dirs]
    now = datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    page = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<title>ipsdem: simulation sets against the paper</title>
<style>{STYLE}</style></head>
<body>
<h1>ipsdem: simulation sets against the paper</h1>
<p>The runs below reproduce simulation sets of {PAPER_REF}, with ipsdem {html.escape(__version__)}.
Each table gives the numbers found here beside the paper's, and by how much they differ.
Written {now}.</p>
{''.join(sections)}
</body></html>
"""
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(page, encoding="utf-8")
    return out


@click.command("report")
@click.argument("dirs", nargs=-1, required=True,
                type=click.Path(exists=True, file_okay=False, path_type=Path))
@click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=Path),
              default=Path("report.html"), show_default=True, help="The HTML file to write.")
def report_command(dirs: tuple[Path, ...], output: Path) -> None:
    """Write one self-contained HTML report of set directories (from 'ipsdem paper')."""
    path = write_report(list(dirs), output)
    click.echo(f"report: {path}")
