"""Equivalents of the paper's Figures 2 to 7 from a set directory.

:func:`make_figures` reads a set directory (``manifest.json`` and the runs'
results, see :mod:`ipsdem.experiments.summary`) and writes the set's
figures as ``figures/figN.png`` and ``figures/figN.pdf``:

- set A: Figure 2, real strain rate against porosity for the low, mean and
  high Z_d of wet halite, with the simple cubic analytical model;
- set B: Figure 3, rate against stress at one porosity, both frictions;
- set C: Figure 4, rate against radius at one porosity, both frictions;
- set D: Figure 5, (a) porosity against time per friction, (b) rate against
  friction at porosities 28-34 %;
- set E: Figure 6, (a) rate against porosity per size distribution,
  (b) omega against porosity; Figure 7, particle stress PDFs.

Figures are drawn with matplotlib's Agg canvas (no display is needed).
Porosity axes fall to the right (compaction proceeds left to right).  A
curve or point a run did not reach is left out and the figure says so; a
figure without any data is still written, with a message.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ipsdem.analysis.fits import power_law_fit
from ipsdem.experiments.paper_values import (
    FRICTION_POROSITIES,
    PAPER,
    PDF_POROSITIES,
    REFERENCE_POROSITY,
)
from ipsdem.experiments.summary import (
    RATE_STEP,
    SET_A_REAL,
    SetData,
    analytical_rates,
    common_range,
    load_set,
    omega_curve,
    pick_porosity,
    real_rates,
    set_stress_pdfs,
    summarize,
)

__all__ = ["CAPTIONS", "FIGURES", "make_figures", "new_figure", "save_figure"]

#: The figures of each set.
FIGURES = {"A": ("fig2",), "B": ("fig3", "rates"), "C": ("fig4", "rates"),
           "D": ("fig5", "rates"), "E": ("fig6", "fig7")}

_A, _B, _C, _D, _E = (PAPER[k] for k in "ABCDE")
_A_RANGE = "-".join(f"{100 * p:.0f}" for p in _A["compare_range"])  # "30-37"

#: What each figure shows (for the report), after the paper's captions.
CAPTIONS = {
    "fig2": ("Figure 2 equivalent (set A): strain rate against porosity in real units for wet "
             "halite (1.08 MPa, 40 C), for the low, mean and high estimates of Z_d (solid), "
             "beside the simple cubic analytical model with the same kinetics (dashed). The "
             "paper compares with its experiments and with the Pluymakers & Spiers (2014) "
             f"model D3; neither is available here. Shaded: {_A_RANGE} %, where the paper "
             "finds that the Z_d end-members bracket the experiments."),
    "fig3": ("Figure 3 equivalent (set B): strain rate at one porosity against applied stress, "
             "for both friction coefficients, normalised by the rate at the highest stress and "
             "highest friction; dashed lines are least-squares power laws (slope +- standard "
             f"error). The paper: slope {_B['stress_exponent']:g} +- "
             f"{_B['stress_exponent_stderr']:g} at {100 * _B['porosity']:.1f} %, the same at "
             f"mu = 0.6 with rates about {_B['friction_ratio']:g}x lower."),
    "rates": ("The curves behind the set's figure: the strain rate at one fixed Z (rate / Z = "
              "rate* sigma / r_min^3) against porosity for every run, one colour per run, "
              "solid at the lower friction and dashed at the higher where the set has two. "
              "Vertical lines: the porosities the paper reads its numbers at."),
    "fig4": ("Figure 4 equivalent (set C): strain rate at one porosity against particle radius, "
             "for both friction coefficients, normalised by the rate at the largest radius and "
             "highest friction, with power-law fits. The paper: slope close to "
             f"{_C['grain_size_exponent']:g} for both."),
    "fig5": ("Figure 5 equivalent (set D): (a) porosity against dimensionless time t* per "
             "friction coefficient (top axis: model time at the paper's Z = 1e-13); (b) rate* "
             f"against friction at porosities {100 * min(FRICTION_POROSITIES):.0f}-"
             f"{100 * max(FRICTION_POROSITIES):.0f} %. The paper: the log10 rate falls by "
             + " and ".join(f"{v:.3f} ({100 * p:.0f} %)" for p, v in _D["log10_drop"].items())
             + f" from mu = {_D['frictions'][0]:g} to {_D['frictions'][1]:.1f}."),
    "fig6": ("Figure 6 equivalent (set E): (a) strain rate (rate* with the mean radius as the "
             "length) against porosity per width of the size distribution (cv); (b) the bulk "
             "contact parameter omega against porosity. Vertical lines: the crossover of the "
             "widest and narrowest distributions found here (dashed) and the paper's (dotted; "
             f"about {100 * _E['rate_crossover']:.0f} % for the rate, about "
             f"{100 * _E['omega_crossover']:.0f} % for omega)."),
    "fig7": ("Figure 7 equivalent (set E): probability density of the average particle stress "
             "s_j / s_ref at " + ", ".join(f"{100 * p:.0f}" for p in PDF_POROSITIES[:-1])
             + f" and {100 * PDF_POROSITIES[-1]:.0f} % porosity (s_ref: the mean at "
             f"{100 * REFERENCE_POROSITY:.0f} %), one panel "
             "per size distribution. The paper: the distributions shift to lower stress and "
             "narrow as porosity falls."),
}

ESTIMATE_COLOURS = {"low": "tab:blue", "mean": "black", "high": "tab:red"}
FRICTION_STYLE = [("tab:blue", "o"), ("tab:red", "^"), ("tab:green", "s"), ("tab:purple", "D")]


# ------------------------------------------------------------------ helpers
def new_figure(width: float = 6.4, height: float = 4.8) -> Figure:
    """A matplotlib Figure on the Agg canvas (no display, no pyplot state)."""
    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def save_figure(fig: Figure, out_dir, name: str, dpi: int = 150) -> list[Path]:
    """Write ``out_dir/name.png`` and ``out_dir/name.pdf`` (without a creation date, so that
    a figure drawn again from the same results is the same file); returns both paths."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = [out_dir / f"{name}.png", out_dir / f"{name}.pdf"]
    fig.savefig(paths[0], dpi=dpi)
    # no creation date, so that the same figure drawn again gives the same file
    fig.savefig(paths[1], metadata={"CreationDate": None})
    return paths


def _porosity_axis(ax) -> None:
    ax.set_xlabel("porosity [%]")
    if not ax.xaxis_inverted():
        ax.invert_xaxis()


def _message(ax, text: str) -> None:
    ax.text(0.5, 0.5, text, transform=ax.transAxes, ha="center", va="center", wrap=True,
            fontsize=10, color="0.3")


def _footnote(fig: Figure, lines) -> None:
    """Notes under the axes, in a strip that the constrained layout keeps free."""
    lines = [s for s in lines if s]
    if not lines:
        return
    height = fig.get_figheight()
    strip = min(0.4, (0.13 * len(lines) + 0.08) / height)  # 7 pt lines, in figure fraction
    engine = fig.get_layout_engine()
    if engine is not None and hasattr(engine, "set"):
        engine.set(rect=(0.0, strip, 1.0, 1.0 - strip))
    fig.text(0.01, 0.01, "\n".join(lines), fontsize=7, color="0.35", va="bottom", ha="left")


def _missing(data: SetData) -> str:
    """A note naming the runs (other than sample making) that have no rate curve."""
    names = [r.name for r in data.runs if not r.usable and r.params.get("role") != "sample"]
    return ("left out (no rate curve, see the summary notes): " + ", ".join(names)) if names else ""


def _quick_tag(data: SetData) -> str:
    return " (quick)" if data.quick else ""


def _fmt(x) -> str:
    return f"{x:g}" if isinstance(x, (int, float)) else str(x)


def _by(runs, key):
    out: dict = {}
    for r in runs:
        if r.param(key) is not None:
            out.setdefault(r.param(key), []).append(r)
    return dict(sorted(out.items()))


def _ps_time_star(run):
    """``(t* since pressure solution started, porosity)`` of the run's pressure-solution samples."""
    ts = run.results.timeseries
    on = np.asarray(ts["z_model"], dtype=float) > 0
    t = np.asarray(ts["time_star"], dtype=float)[on]
    return t - t[0], np.asarray(ts["porosity"], dtype=float)[on]


# ------------------------------------------------------------------ set A
def fig2(data: SetData, summary: dict) -> Figure:
    fig = new_figure(6.8, 5.0)
    ax = fig.add_subplot()
    real = {**SET_A_REAL, **(data.real or {})}
    lo, hi = PAPER["A"]["compare_range"]
    ax.axvspan(100 * lo, 100 * hi, color="0.92", zorder=0,
               label=f"{_A_RANGE} % (paper's comparison range)")
    runs = data.usable
    styles = ["-", "-.", ":"]
    lo_all, hi_all = [], []
    for k, run in enumerate(runs):
        tag = f" ({run.name})" if len(runs) > 1 else ""
        for est, (phi, rate) in real_rates(data, run).items():
            ax.plot(100 * phi, rate, styles[k % 3], color=ESTIMATE_COLOURS[est],
                    label=f"DEM, {est} Z_d{tag}")
        lo_all.append(run.curve.porosity.min())
        hi_all.append(run.curve.porosity.max())
    if runs:
        hi = min(max(max(hi_all), 0.40), 0.46)
        grid = np.linspace(min(lo_all) - 0.005, hi, 200)
        for est, rate in analytical_rates(data, runs[0], grid).items():
            ax.plot(100 * grid, rate, "--", color=ESTIMATE_COLOURS[est], lw=1.0,
                    label=f"simple cubic model, {est} Z_d")
        ax.set_yscale("log")
        ax.legend(fontsize=7, loc="best")
    else:
        _message(ax, "no run with a rate curve")
    _porosity_axis(ax)
    ax.set_ylabel("axial strain rate [1/s] (real units)")
    ax.set_title(f"Set A{_quick_tag(data)}: wet halite, "
                 f"r_min = {1e6 * real['radius']:.1f} um, T = {real['temperature'] - 273.15:.0f} C")
    _footnote(fig, ["experiments of the paper not included", _missing(data)] +
              [f"{r.name}: rates from {100 * r.curve.porosity.max():.1f} to "
               f"{100 * r.curve.porosity.min():.1f} %" for r in runs])
    return fig


# ------------------------------------------------------------------ sets B and C
def _exponent_figure(data: SetData, key: str, xlabel: str, xscale: float, theory: float,
                     what: str, ref_label) -> Figure:
    fig = new_figure(6.4, 5.0)
    ax = fig.add_subplot()
    runs = [r for r in data.usable if r.param(key) is not None]
    target = PAPER[data.set]["porosity"]
    p, note = pick_porosity(target, runs, "the runs")
    by_mu = _by(runs, "friction")
    if not runs or not math.isfinite(p):
        _message(ax, "no rates to show: " + (note or "no run with a rate curve"))
        ax.set_xlabel(xlabel)
        ax.set_ylabel("normalised strain rate [-]")
        _footnote(fig, [_missing(data)])
        return fig
    # reference: the largest x at the highest friction (the paper: sigma = 1 MPa or r = 1, mu 0.6)
    ref_group = by_mu[max(by_mu)]
    ref_run = max(ref_group, key=lambda r: r.param(key))
    ref = ref_run.rate_per_z(p)
    xs_all = []
    for n, (mu, group) in enumerate(by_mu.items()):
        colour, marker = FRICTION_STYLE[n % len(FRICTION_STYLE)]
        x = np.array([float(r.param(key)) for r in group])
        y = np.array([r.rate_per_z(p) for r in group]) / ref
        xs_all.extend(x)
        ok = np.isfinite(y) & (y > 0)
        label = f"mu = {_fmt(mu)}"
        try:
            fit = power_law_fit(x, y)
            err = "" if math.isnan(fit.stderr) else f" +- {fit.stderr:.2g}"
            label += f": slope {fit.exponent:.3f}{err}"
            xx = np.geomspace(x[ok].min(), x[ok].max(), 50)
            ax.plot(xx * xscale, fit.prefactor * xx**fit.exponent, "--", color=colour, lw=1)
        except ValueError:
            label += ": no fit"
        ax.plot(x[ok] * xscale, y[ok], marker, color=colour, ls="none", ms=7, label=label)
    xs_all = np.array(xs_all)
    xx = np.geomspace(xs_all.min(), xs_all.max(), 20)
    ax.plot(xx * xscale, (xx / float(ref_run.param(key))) ** theory, ":", color="0.5",
            label=f"slope {theory:g} ({what})")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(f"strain rate / rate at {ref_label(ref_run.param(key))}, "
                  f"mu = {_fmt(ref_run.param('friction'))} [-]")
    ax.set_title(f"Set {data.set}{_quick_tag(data)}: rate at {100 * p:.1f} % porosity")
    ax.legend(fontsize=8)
    _footnote(fig, [note, "rates at one fixed Z: rate* sigma / r_min^3", _missing(data)])
    return fig


def fig3(data: SetData, summary: dict) -> Figure:
    return _exponent_figure(data, "stress", "axial stress [MPa]", 1e-6, 1.0, "theory",
                            lambda s: f"{s / 1e6:g} MPa")


def fig4(data: SetData, summary: dict) -> Figure:
    return _exponent_figure(data, "radius", "particle radius [m, model units]", 1.0, -3.0,
                            "theory", lambda r: f"r = {r:g}")


# ------------------------------------------------------------------ set D
def fig5(data: SetData, summary: dict) -> Figure:
    fig = new_figure(11.0, 4.6)
    ax1, ax2 = fig.subplots(1, 2)
    by_mu = _by(data.usable, "friction")
    notes = []
    if not by_mu:
        for ax in (ax1, ax2):
            _message(ax, "no run with a rate curve")
    from matplotlib import colormaps

    cmap = colormaps["viridis"]
    mus = list(by_mu)
    colours = {m: cmap(k / max(len(mus) - 1, 1)) for k, m in enumerate(mus)}
    for mu, group in by_mu.items():
        t, phi = _ps_time_star(group[0])
        ax1.plot(t, 100 * phi, color=colours[mu], label=f"mu = {_fmt(mu)}")
    ax1.set_xlabel("dimensionless time t* since pressure solution started [-]")
    ax1.set_ylabel("porosity [%]")
    ax1.set_title(f"(a) Set D{_quick_tag(data)}: porosity against time")
    if by_mu:
        ax1.legend(fontsize=8)
        run = by_mu[mus[0]][0]
        scale = run.r_min**3 / (1e-13 * run.stress)  # model seconds per unit t* at Z = 1e-13
        top = ax1.secondary_xaxis("top", functions=(lambda t: t * scale, lambda s: s / scale))
        top.set_xlabel("model time at Z = 1e-13 [s]")
    # (b) rate* against friction at fixed porosities: the paper's, or if no run got
    # there, three porosities inside the range all runs share
    phis = np.asarray(FRICTION_POROSITIES)
    runs = [g[0] for g in by_mu.values()]
    if runs and not any(np.isfinite(r.rate_star(p)) for r in runs for p in phis):
        lo, hi = common_range(runs)
        if math.isfinite(lo) and hi - lo > 2 * RATE_STEP:
            phis = np.round(np.linspace(hi - RATE_STEP, lo + RATE_STEP, 3), 4)
            notes.append("the paper's 28-34 % not reached: rates at porosities all runs reached")
    pcols = colormaps["plasma"]
    missing = []
    for k, p in enumerate(phis):
        y = np.array([by_mu[m][0].rate_star(p) for m in mus])
        ok = np.isfinite(y) & (y > 0)
        if not ok.any():
            missing.append(p)
            continue
        ax2.plot(np.array(mus)[ok], y[ok], "o-", color=pcols(k / max(len(phis) - 1, 1)),
                 label=f"{100 * p:.1f} %" + ("" if ok.all() else " (not all runs)"))
    if missing:
        notes.append("not reached: " + ", ".join(f"{100 * p:.0f} %" for p in missing))
    if len(missing) < len(phis):
        ax2.set_yscale("log")
        ax2.legend(fontsize=8, title="porosity")
    elif by_mu:
        _message(ax2, "no run reached 28-34 % porosity")
    ax2.set_xlabel("interparticle friction coefficient mu [-]")
    ax2.set_ylabel("strain rate* [-] (dimensionless)")
    ax2.set_title("(b) rate against friction")
    _footnote(fig, notes + [_missing(data)])
    return fig


# ------------------------------------------------------------------ set E
def _number(summary: dict, key: str):
    for n in summary.get("numbers", []):
        if n["key"] == key:
            return n["value"]
    return math.nan


def fig6(data: SetData, summary: dict) -> Figure:
    fig = new_figure(11.0, 4.6)
    ax1, ax2 = fig.subplots(1, 2)
    by_cv = _by(data.usable, "cv")
    from matplotlib import colormaps

    cmap = colormaps["viridis"]
    cvs = list(by_cv)
    colours = {c: cmap(k / max(len(cvs) - 1, 1)) for k, c in enumerate(cvs)}
    any_omega = False
    for cv, group in by_cv.items():
        run = group[0]
        phi = run.curve.porosity
        ax1.plot(100 * phi, run.rate_star_mean(phi), color=colours[cv], label=f"cv = {_fmt(cv)}")
        p_om, om = omega_curve(run)
        if p_om.size:
            any_omega = True
            ax2.plot(100 * p_om, om, color=colours[cv], label=f"cv = {_fmt(cv)}")
    for ax, key, paper, name in ((ax1, "rate_crossover", PAPER["E"]["rate_crossover"], "rate"),
                                 (ax2, "omega_crossover", PAPER["E"]["omega_crossover"],
                                  "omega")):
        value = _number(summary, key)
        lines = ax.get_lines()
        xs = np.concatenate([ln.get_xdata() for ln in lines]) if lines else np.array([])
        if math.isfinite(value):
            ax.axvline(100 * value, color="k", ls="--", lw=1,
                       label=f"crossover here: {100 * value:.1f} %")
        if xs.size and xs.min() <= 100 * paper <= xs.max():
            ax.axvline(100 * paper, color="0.5", ls=":", lw=1,
                       label=f"paper: about {100 * paper:.0f} %")
        else:  # outside the range reached: named, not drawn (it would squeeze the curves)
            ax.plot([], [], color="0.5", ls=":", lw=1,
                    label=f"paper: about {100 * paper:.0f} % (outside the range reached)")
    if by_cv:
        ax1.set_yscale("log")
        ax1.legend(fontsize=8)
    else:
        _message(ax1, "no run with a rate curve")
    if any_omega:
        ax2.set_yscale("log")
        ax2.legend(fontsize=8)
    else:
        _message(ax2, "no omega samples")
    for ax in (ax1, ax2):
        _porosity_axis(ax)
    ax1.set_ylabel("strain rate* with r_mean as the length [-]")
    ax1.set_title(f"(a) Set E{_quick_tag(data)}: rate against porosity")
    ax2.set_ylabel("omega = <Fn,z / A^2> [Pa/m^2] (model units)")
    ax2.set_title("(b) contact parameter omega")
    lows = [f"cv {_fmt(c)} to {100 * by_cv[c][0].curve.porosity.min():.1f} %" for c in cvs]
    _footnote(fig, (["lowest porosity reached: " + ", ".join(lows)] if lows else [])
              + [_missing(data)])
    return fig


def fig7(data: SetData, summary: dict) -> Figure:
    by_cv = _by(data.usable, "cv")
    cvs = list(by_cv)
    n = max(len(cvs), 1)
    ncols = 2 if n <= 4 else 3
    nrows = math.ceil(n / ncols)
    fig = new_figure(4.2 * ncols, 3.4 * nrows + 0.4)
    axes = np.atleast_1d(fig.subplots(nrows, ncols, squeeze=False)).ravel()
    from matplotlib import colormaps

    cmap = colormaps["plasma"]
    notes = []
    if not cvs:
        _message(axes[0], "no run with snapshots")
    for ax, cv in zip(axes, cvs):
        pdfs, note = set_stress_pdfs(by_cv[cv][0])
        drawn = False
        standard = set(pdfs) <= set(PDF_POROSITIES)
        for k, (t, pdf) in enumerate(pdfs.items()):
            if pdf is None:
                continue
            ax.plot(pdf.x, pdf.density, color=cmap(0.85 * k / max(len(pdfs) - 1, 1)),
                    label=f"{100 * t:.0f} %" if standard else f"{100 * t:.1f} %")
            drawn = True
        if drawn:
            ax.legend(fontsize=8, title="porosity")
        else:
            _message(ax, "no snapshot at 35-20 % porosity")
        ax.set_title(f"cv = {_fmt(cv)}")
        ax.set_xlabel("particle stress s_j / s_ref [-]")
        ax.set_ylabel("probability density P(x) [-]")
        if note:
            notes.append(f"cv {_fmt(cv)}: {note}")
    for ax in axes[len(cvs):] if cvs else axes[1:]:
        ax.set_visible(False)
    fig.suptitle(f"Set E{_quick_tag(data)}: distribution of the average particle stress")
    _footnote(fig, notes + [_missing(data)])
    return fig


# ------------------------------------------------------------------ every set's curves
def rates(data: SetData, summary: dict) -> Figure:
    """rate / Z against porosity for every run of the set (the data behind Figures 3-5)."""
    from matplotlib import colormaps

    fig = new_figure(7.0, 5.0)
    ax = fig.add_subplot()
    runs = data.usable
    if not runs:
        _message(ax, "no run with a rate curve")
    vary = {"B": "stress", "C": "radius", "D": "friction"}.get(data.set)
    mus = sorted({r.param("friction") for r in runs if r.param("friction") is not None})
    cmap = colormaps["viridis"]
    for k, run in enumerate(runs):
        c = run.curve
        ok = np.isfinite(c.rate) & (c.rate > 0)
        style = "--" if data.set != "D" and len(mus) > 1 and run.param("friction") == mus[-1] \
            else "-"
        label = (f"{vary} = {_fmt(run.param(vary))}" if vary and data.set != "D" else run.name)
        if data.set != "D" and len(mus) > 1:
            label += f", mu = {_fmt(run.param('friction'))}"
        ax.plot(100 * c.porosity[ok], c.rate[ok] * run.stress / run.r_min**3, style,
                color=cmap(k / max(len(runs) - 1, 1)), lw=1.2, label=label)
    target = PAPER.get(data.set, {}).get("porosity")
    marks = [target] if target else list(PAPER.get(data.set, {}).get("log10_drop", {}))
    for p in marks:
        ax.axvline(100 * p, color="0.5", ls=":", lw=1)
    _porosity_axis(ax)
    ax.set_yscale("log")
    ax.set_ylabel("strain rate / Z = rate* sigma / r_min^3 [Pa m^-3]")
    ax.set_title(f"Set {data.set}{_quick_tag(data)}: strain rate against porosity, every run")
    if runs:
        ax.legend(fontsize=7, ncol=2)
    _footnote(fig, [_missing(data)])
    return fig


DRAW = {"rates": rates, "fig2": fig2, "fig3": fig3, "fig4": fig4, "fig5": fig5, "fig6": fig6, "fig7": fig7}


def make_figures(set_dir, *, data: SetData | None = None, summary: dict | None = None,
                 out_dir=None) -> list[Path]:
    """Write the set's figures (PNG and PDF) to ``set_dir/figures``; returns their paths.

    ``data``: an already loaded :class:`~ipsdem.experiments.summary.SetData`;
    ``summary``: its :func:`~ipsdem.experiments.summary.summarize` dict (for
    the crossovers marked in Figure 6; computed, not written, when None).
    """
    data = data or load_set(set_dir)
    out_dir = Path(out_dir) if out_dir is not None else Path(data.set_dir) / "figures"
    names = FIGURES.get(data.set, ())
    if summary is None and "fig6" in names:
        summary = summarize(data.set_dir, data=data, write=False)
    paths: list[Path] = []
    for name in names:
        fig = DRAW[name](data, summary or {})
        paths.extend(save_figure(fig, out_dir, name))
    return paths
