"""The key numbers of a simulation set (A to E), next to the paper's.

A set directory holds ``manifest.json`` (written by the preset runner) and
one results file per run::

    {"set": "B", "quick": true, "title": "...",
     "runs": [{"name": ..., "results": "NAME.h5", "params": {...},
               "status": "complete", "wall_seconds": 123.4, "steps": 456789}],
     "real": {"radius": 31.5e-6, "temperature": 313.15, "material": "halite"}}

:func:`summarize` computes the set's numbers (physics.md section 6) and
writes ``summary.json`` beside the manifest.  Every number is a dict::

    {"key", "label", "unit" ("porosity": a porosity as a fraction), "value",
     "stderr", "paper", "paper_stderr",
     "abs_diff" (value - paper), "rel_diff" ((value - paper) / |paper|),
     "porosity" (where it was taken), "paper_porosity", "reference",
     "reference_label", "note"}

A number that cannot be computed (a run that did not reach the porosity,
too few runs, a missing file) is NaN in the returned dict and ``null`` in
``summary.json``, and its ``note`` says why.  When a run set did not reach
the paper's porosity, the number is taken at the nearest porosity that all
the runs concerned reached, and the note says so (it is then not strictly
comparable with the paper's).

How rates are compared between runs (derived; physics.md section 3): every
rate is taken from the dimensionless rate* curve,
``rate* = rate r_min^3 / (Z sigma)``, which does not depend on the model's
Z, so runs with adaptive Z compare like runs with one fixed Z.  Where runs
differ in stress or radius (sets B and C), the rate at one fixed Z is
``rate / Z = rate* sigma / r_min^3``; exponents and ratios do not depend on
which Z.  Set E compares size distributions of the same mean radius, so its
rates are ``rate* (r_mean / r_min)^3``, the rate* of the mean radius (the
model rate at fixed Z and stress divided by ``Z sigma / r_mean^3``).
"""

from __future__ import annotations

import json
import math
import tomllib
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from ipsdem import __version__
from ipsdem.analysis.fits import (
    FRICTION_POROSITIES,
    crossover_porosity,
    power_law_fit,
)
from ipsdem.analysis.rates import RateCurve, interp_log_rate, rate_curve, select_samples
from ipsdem.analysis.statistics import (
    PDF_POROSITIES,
    REFERENCE_POROSITY,
    particle_stress_pdf,
    particle_stresses,
    real_rate_from_star,
    snapshots_at_porosities,
)
from ipsdem.analysis.simple_cubic import rate_vs_porosity
from ipsdem.io.results import Results, read_results
from ipsdem.kinetics import z_from_material

__all__ = [
    "PAPER",
    "RunData",
    "SetData",
    "common_range",
    "load_set",
    "omega_curve",
    "pick_porosity",
    "real_rates",
    "set_stress_pdfs",
    "summarize",
    "write_summary",
]

#: Spacing of the porosity edges of every rate curve (0.1 % porosity).
RATE_STEP = 1e-3
#: Savitzky-Golay window (in edges, 0.5 % porosity) of the rate curves; none when shorter.
RATE_WINDOW = 5
#: Width of the running median of omega over porosity (0.5 %, the paper's sampling).
OMEGA_WIDTH = 5e-3
#: Porosities at which set A's real rates are reported (the paper's 30-37 % range).
SET_A_POROSITIES = (0.37, 0.35, 0.32, 0.30)
#: Defaults of set A's real material when the manifest has no "real" entry (physics.md 3, 5).
SET_A_REAL = {"radius": 31.5e-6, "temperature": 313.15, "material": "halite"}

#: The paper's results (physics.md section 6) that the summary compares with.
PAPER = {
    "A": {"start_porosity": 0.404, "final_porosity": 0.30, "sister_spread": 0.01,
          "compare_range": (0.30, 0.37)},
    "B": {"porosity": 0.305, "stress_exponent": 1.004, "stress_exponent_stderr": 0.001,
          "friction_ratio": 3.0, "final_porosity": 0.30},
    "C": {"porosity": 0.305, "grain_size_exponent": -3.0, "final_porosity": 0.30},
    "D": {"log10_drop": {0.34: 0.510, 0.28: 0.472}, "frictions": (0.01, 1.0)},
    "E": {"rate_crossover": 0.32, "omega_crossover": 0.27, "crossover_shift": 0.05,
          "final_porosity": 0.20},
}

#: What the set's runs vary (manifest params), for tables and legends.
SET_KEYS = {"A": ("stress", "friction", "count"), "B": ("stress", "friction"),
            "C": ("radius", "friction"), "D": ("friction",), "E": ("cv",)}


# ------------------------------------------------------------------ loading
@dataclass
class RunData:
    """One run of a set: its manifest entry, its results and its rate* curve."""

    name: str
    params: dict
    status: str
    wall_seconds: float | None
    steps: int | None
    path: Path
    results: Results | None = None
    curve: RateCurve | None = None  # rate* against porosity (pressure-solution samples)
    error: str | None = None  # why there are no results or no curve
    r_min: float = math.nan  # smallest radius (the scaling length) [m, model]
    r_mean: float = math.nan  # mean radius [m, model]
    stress: float = math.nan  # applied axial stress [Pa]
    spheres: int | None = None
    start_porosity: float = math.nan  # first porosity with pressure solution on
    min_porosity: float = math.nan  # lowest porosity with pressure solution on

    @property
    def usable(self) -> bool:
        return self.curve is not None

    @property
    def goal_porosity(self) -> float:
        """The porosity the run's last phase was to stop at (NaN: none, or unknown)."""
        if self.results is None or not self.results.config:
            return math.nan
        try:
            phases = tomllib.loads(self.results.config).get("phase", [])
        except tomllib.TOMLDecodeError:
            return math.nan
        until = (phases[-1].get("until") or {}) if phases else {}
        return float(until.get("porosity", math.nan))

    @property
    def reached_goal(self) -> bool:
        """The run got down to its own end porosity."""
        return self.min_porosity <= self.goal_porosity + 1e-3

    def param(self, key: str, default=None):
        value = self.params.get(key, default)
        return default if value is None else value

    @property
    def label(self) -> str:
        return self.name

    def rate_star(self, porosities):
        """rate* [-] at ``porosities`` (NaN outside the run's curve)."""
        if self.curve is None:
            return np.full(np.shape(porosities), np.nan) if np.ndim(porosities) else math.nan
        return interp_log_rate(self.curve.porosity, self.curve.rate, porosities)

    def rate_per_z(self, porosities):
        """``rate / Z = rate* sigma / r_min^3`` [Pa m^-3]: the rate at any one fixed Z, over Z."""
        return self.rate_star(porosities) * self.stress / self.r_min**3

    def rate_star_mean(self, porosities):
        """``rate* (r_mean / r_min)^3`` [-]: rate* with the mean radius as the length."""
        return self.rate_star(porosities) * (self.r_mean / self.r_min) ** 3


@dataclass
class SetData:
    """A set directory read into memory."""

    set_dir: Path
    manifest: dict
    set: str
    title: str
    quick: bool | None
    runs: list[RunData] = field(default_factory=list)
    real: dict | None = None
    notes: list[str] = field(default_factory=list)

    @property
    def usable(self) -> list[RunData]:
        return [r for r in self.runs if r.usable]


def _config_sample(res: Results) -> dict:
    try:
        return tomllib.loads(res.config).get("sample", {}) if res.config else {}
    except tomllib.TOMLDecodeError:
        return {}


def _geometry(run: RunData, res: Results) -> None:
    """Radii and sphere count from a snapshot, else from the params or the config."""
    sample = _config_sample(res)
    radius = None
    for snap in res.snapshots:
        if "radius" in snap and len(snap["radius"]):
            radius = np.asarray(snap["radius"], dtype=float)
            break
    if radius is not None:
        run.r_min, run.r_mean, run.spheres = float(radius.min()), float(radius.mean()), radius.size
        return
    if sample.get("source") == "lattice":
        run.spheres = int(sample["nx"] * sample["ny"] * sample["nz"])
        run.r_min = run.r_mean = float(sample["radius"])
    elif sample.get("source") == "random":
        run.spheres = int(sample.get("count", 0)) or None
        dist = sample.get("radius", {})
        mean = dist.get("value", dist.get("mean", dist.get("median")))
        lo = dist.get("value", dist.get("min"))
        if lo is None and mean is not None and "cv" in dist:
            lo = mean * (1.0 - dist.get("clip", 2.0) * dist["cv"])
        run.r_min = float(lo) if lo is not None else math.nan
        run.r_mean = float(mean) if mean is not None else run.r_min
    if run.spheres is None and run.params.get("count") is not None:
        run.spheres = int(run.params["count"])
    if not math.isfinite(run.r_min) and run.params.get("radius") is not None:
        run.r_min = run.r_mean = float(run.params["radius"])
    if not math.isfinite(run.r_min):
        run.r_min = run.r_mean = 1.0
        run.error = (run.error or "") + "radius unknown (no snapshot): r_min = 1 assumed; "


def _star_curve(res: Results) -> RateCurve:
    """rate* against porosity, smoothed over 0.5 % when the curve is long enough."""
    try:
        return rate_curve(res, "star", bins=RATE_STEP, window=RATE_WINDOW)
    except ValueError as err:
        if "smoothing window" not in str(err) and "fewer than two positive" not in str(err):
            raise
    return rate_curve(res, "star", bins=RATE_STEP)


def _load_run(set_dir: Path, entry: dict) -> RunData:
    path = set_dir / str(entry.get("results", f"{entry.get('name', 'run')}.h5"))
    run = RunData(name=str(entry.get("name", path.stem)), params=dict(entry.get("params") or {}),
                  status=str(entry.get("status", "unknown")),
                  wall_seconds=entry.get("wall_seconds"), steps=entry.get("steps"), path=path)
    if not path.exists():
        run.error = f"results file {path.name} is missing"
        return run
    try:
        res = read_results(path)
    except Exception as err:  # unreadable file: reported, not fatal
        run.error = f"cannot read {path.name}: {err}"
        return run
    run.results = res
    if run.status == "unknown":
        run.status = res.status
    if run.status != "complete":
        run.error = f"status {run.status}: its results so far are used; "
    for warning in res.warnings:  # a phase that ended on a safety limit short of its goal
        run.error = (run.error or "") + warning + "; "
    if run.steps is None and "step" in res.timeseries and len(res["step"]):
        run.steps = int(res["step"][-1])
    _geometry(run, res)
    ts = res.timeseries
    try:
        mask = select_samples(res)
    except (KeyError, ValueError):
        mask = np.zeros(len(ts.get("porosity", [])), dtype=bool)
    if "z_model" not in ts or not mask.any():
        run.error = (run.error or "") + ("sample-making run (no pressure solution)"
                                         if run.params.get("role") == "sample"
                                         else "no pressure-solution samples")
        return run
    phi = np.asarray(ts["porosity"], dtype=float)[mask]
    run.start_porosity, run.min_porosity = float(phi[0]), float(np.nanmin(phi))
    if run.params.get("stress") is not None:
        run.stress = float(run.params["stress"])
    elif "wall_stress" in ts:
        run.stress = float(np.median(np.asarray(ts["wall_stress"], dtype=float)[mask]))
    try:
        run.curve = _star_curve(res)
    except (ValueError, KeyError) as err:
        run.error = (run.error or "") + f"no rate curve: {err}"
        z = np.asarray(ts["z_model"], dtype=float)[mask]
        if z.size and z.min() < 1e-6 * z.max():
            run.error += (f" (samples whose t* does not advance are dropped; the model Z went "
                          f"from {z.max():.3g} down to {z.min():.3g})")
    return run


def load_set(set_dir) -> SetData:
    """Read ``set_dir/manifest.json`` and every run's results (missing ones noted)."""
    set_dir = Path(set_dir)
    manifest_path = set_dir / "manifest.json"
    if not manifest_path.exists():
        raise FileNotFoundError(f"{manifest_path} does not exist (not a set directory)")
    manifest = json.loads(manifest_path.read_text())
    name = str(manifest.get("set", "?")).upper()
    data = SetData(set_dir=set_dir, manifest=manifest, set=name,
                   title=str(manifest.get("title", f"Set {name}")),
                   quick=manifest.get("quick"), real=manifest.get("real"))
    data.runs = [_load_run(set_dir, entry) for entry in manifest.get("runs", [])]
    for run in data.runs:
        if run.error and run.params.get("role") != "sample":
            data.notes.append(f"{run.name}: {run.error.rstrip('; ')}")
    return data


# ------------------------------------------------------------------ helpers
def common_range(runs) -> tuple[float, float]:
    """``(lowest, highest)`` porosity on every run's rate curve; NaN when none or disjoint."""
    curves = [r.curve for r in runs if r.curve is not None]
    if not curves:
        return math.nan, math.nan
    lo = max(float(c.porosity.min()) for c in curves)
    hi = min(float(c.porosity.max()) for c in curves)
    return (lo, hi) if lo <= hi else (math.nan, math.nan)


def pick_porosity(target: float, runs, what: str = "the runs") -> tuple[float, str]:
    """The porosity to compare ``runs`` at: ``target`` if all reached it, else the nearest.

    Returns ``(porosity, note)``; the nearest porosity lies one edge (0.1 %)
    inside the common range, so that no run's rate comes from the end of its
    curve.  NaN (with a note) when the runs share no porosity range.
    """
    lo, hi = common_range(runs)
    if not math.isfinite(lo):
        return math.nan, f"{what} share no porosity range with a rate: not computed"
    if lo <= target <= hi:
        return target, ""
    if target < lo:
        p = lo + RATE_STEP if lo + RATE_STEP <= hi else lo
        return p, (f"the paper's {100 * target:.1f} % was not reached by all of {what} "
                   f"(lowest common porosity {100 * lo:.2f} %); taken at {100 * p:.1f} %")
    p = hi - RATE_STEP if hi - RATE_STEP >= lo else hi
    return p, (f"{what} started below the paper's {100 * target:.1f} % "
               f"(highest common porosity {100 * hi:.2f} %); taken at {100 * p:.1f} %")


def _finite(x) -> bool:
    return x is not None and isinstance(x, (int, float, np.floating)) and math.isfinite(x)


def number(key: str, label: str, value, paper=None, *, unit: str = "", stderr=None,
           paper_stderr=None, porosity=None, paper_porosity=None, reference=None,
           reference_label: str = "", note: str = "") -> dict:
    """One summary entry; the differences are ``value - paper`` and that over ``|paper|``."""
    value = math.nan if value is None else float(value)
    abs_diff = rel_diff = None
    if paper is not None:
        abs_diff = value - float(paper)
        rel_diff = abs_diff / abs(float(paper)) if float(paper) != 0 else None
    notes = [note] if note else []
    if not math.isfinite(value) and not note:
        notes.append("could not be computed")
    if paper is None and not note:
        notes.append("the paper gives no number for this")
    return {"key": key, "label": label, "unit": unit, "value": value,
            "stderr": None if stderr is None else float(stderr),
            "paper": None if paper is None else float(paper),
            "paper_stderr": None if paper_stderr is None else float(paper_stderr),
            "abs_diff": abs_diff, "rel_diff": rel_diff,
            "porosity": None if porosity is None else float(porosity),
            "paper_porosity": None if paper_porosity is None else float(paper_porosity),
            "reference": None if reference is None else float(reference),
            "reference_label": reference_label, "note": "; ".join(notes)}


def _groups(runs, key: str) -> dict:
    """``{value of params[key]: [runs]}`` in ascending order of the value."""
    out: dict = {}
    for run in runs:
        out.setdefault(run.param(key), []).append(run)
    return dict(sorted(out.items(), key=lambda kv: (kv[0] is None, kv[0] if kv[0] is not None
                                                     else 0)))


def _fmt(x) -> str:
    return f"{x:g}" if isinstance(x, (int, float)) else str(x)


def _seed(run: RunData):
    """The run's sample (its seed; 1 where the set has one sample)."""
    return run.param("seed", 1)


def _over_samples(each: list[dict], label: str, note: str = "") -> dict:
    """One number from the same number of several samples: their mean and its standard
    error (std / sqrt(n), ddof 1), over the samples where it could be computed.

    ``each``: :func:`number` dicts of one key, one a sample; the notes of a single sample
    are kept, several samples' values are listed.
    """
    first = each[0]
    values = np.array([d["value"] for d in each], dtype=float)
    ok = np.isfinite(values)
    notes = [note] if note else []
    if len(each) == 1:
        notes += [first["note"]] if first["note"] else []
        value, stderr = float(values[0]), None
    else:
        value = float(values[ok].mean()) if ok.any() else math.nan
        stderr = float(values[ok].std(ddof=1) / math.sqrt(ok.sum())) if ok.sum() >= 2 else None
        scale = 100.0 if first["unit"] == "porosity" else 1.0
        notes.append(f"mean of {ok.sum()} of {len(each)} samples ("
                     + ", ".join("-" if not math.isfinite(v) else f"{scale * v:.3g}"
                                 for v in values) + ")")
        notes += [f"sample {k + 1}: {d['note']}" for k, d in enumerate(each)
                  if not math.isfinite(d["value"]) and d["note"]]
    return number(first["key"], label, value, first["paper"], unit=first["unit"],
                  stderr=stderr, porosity=first["porosity"],
                  paper_porosity=first["paper_porosity"], note="; ".join(notes))


# ------------------------------------------------------------------ set A
def real_rates(data: SetData, run: RunData, porosities=None) -> dict:
    """Set A in real units: ``{estimate: (porosity, rate [1/s])}`` for low, mean, high Z_d.

    ``rate_real = rate* Z_d(T) sigma / r_real^3`` (physics.md section 3) on the
    run's rate* curve (``porosities`` None) or at ``porosities``.
    """
    real = {**SET_A_REAL, **(data.real or {})}
    if run.curve is None:
        return {}
    if porosities is None:
        phi, star = run.curve.porosity, run.curve.rate
    else:
        phi = np.asarray(porosities, dtype=float)
        star = run.rate_star(phi)
    return {est: (phi, real_rate_from_star(star, z_from_material(real["material"],
                                                                 real["temperature"], est),
                                           run.stress, real["radius"]))
            for est in ("low", "mean", "high")}


def analytical_rates(data: SetData, run: RunData, porosity) -> dict:
    """The simple cubic model's real rate [1/s] (low, mean, high Z_d) at ``porosity``.

    Grain radius: the real radius of r_min times ``r_mean / r_min`` of the run.
    """
    real = {**SET_A_REAL, **(data.real or {})}
    radius = real["radius"] * (run.r_mean / run.r_min)
    return {est: rate_vs_porosity(porosity, run.stress, radius, real["temperature"],
                                  real["material"], est)
            for est in ("low", "mean", "high")}


def _summary_a(data: SetData) -> tuple[list, dict]:
    paper = PAPER["A"]
    runs = data.usable
    out, details = [], {}
    if not data.real:
        data.notes.append("the manifest has no 'real' entry: real units use r = 31.5 um, "
                          "T = 313.15 K, halite (physics.md)")
    for run in runs:
        tag = f" ({run.name})" if len(runs) > 1 else ""
        out.append(number(f"start_porosity{tag}",
                          f"porosity at the start of pressure solution{tag}",
                          run.start_porosity, paper["start_porosity"], unit="porosity",
                          note="the paper: about 40.4 % (its text: 41 %)"))
        reached = run.min_porosity
        note = ("" if reached <= paper["final_porosity"] + 1e-3 else
                f"the run stopped at {100 * reached:.2f} %, above the paper's ~30 %")
        out.append(number(f"final_porosity{tag}", f"lowest porosity reached{tag}", reached,
                          paper["final_porosity"], unit="porosity",
                          note=note or "the paper ran to about 30 %"))
        rates = real_rates(data, run, SET_A_POROSITIES)
        ana = analytical_rates(data, run, np.asarray(SET_A_POROSITIES))
        lo, hi = float(run.curve.porosity.min()), float(run.curve.porosity.max())
        for est in ("low", "mean", "high"):
            for k, p in enumerate(SET_A_POROSITIES):
                value = float(rates[est][1][k])
                note = ("" if math.isfinite(value) else
                        f"not reached: the run's rates span {100 * lo:.2f}-{100 * hi:.2f} %")
                out.append(number(f"real_rate_{est}_{p:.2f}{tag}",
                                  f"real strain rate, {est} Z_d, at {100 * p:.0f} %{tag}",
                                  value, None, unit="1/s", porosity=p,
                                  reference=float(ana[est][k]),
                                  reference_label="simple cubic model (physics.md 7)",
                                  note=note + ("; " if note else "") +
                                  "the paper shows these as curves against the experiments "
                                  "(Figure 2), which they bracket at 30-37 %"))
        details[run.name] = {"real_rates": {est: {f"{p:.2f}": float(v) for p, v in
                                                  zip(SET_A_POROSITIES, rates[est][1])}
                                            for est in rates},
                             "simple_cubic": {est: {f"{p:.2f}": float(v) for p, v in
                                                    zip(SET_A_POROSITIES, ana[est])}
                                              for est in ana}}
    # sister samples: runs with the same parameters
    groups: dict = {}
    for run in runs:
        groups.setdefault(json.dumps(run.params, sort_keys=True, default=str), []).append(run)
    for key, group in groups.items():
        if len(group) < 2:
            continue
        p, note = pick_porosity(0.32, group, "the sister samples")
        vals = np.array([r.rate_star(p) for r in group]) if math.isfinite(p) else np.array([])
        spread = (float((vals.max() - vals.min()) / vals.mean())
                  if vals.size and np.all(np.isfinite(vals)) else math.nan)
        out.append(number("sister_spread", f"spread of the rate between {len(group)} sister "
                          f"samples, (max - min) / mean", spread, paper["sister_spread"],
                          unit="-", porosity=p, paper_porosity=0.32,
                          note=(note + "; " if note else "") + "the paper: within 1 %"))
    if not runs:
        out.append(number("real_rate", "real strain rate", math.nan, None, unit="1/s",
                          note="no run with a rate curve"))
    return out, details


# ------------------------------------------------------------------ sets B and C
def _exponent_numbers(data: SetData, xkey: str, xname: str, paper_value, paper_stderr,
                      label: str) -> tuple[list, dict]:
    """Power-law exponent of rate/Z against params[xkey] per friction (sets B, C)."""
    target = PAPER[data.set]["porosity"]
    out, details = [], {}
    runs = [r for r in data.usable if r.param(xkey) is not None]
    by_mu = _groups(runs, "friction")
    # one porosity for all runs (frictions alike), so that the ratios compare too
    p_all, note_all = pick_porosity(target, runs, "the runs")
    for mu, group in by_mu.items():
        p, note = p_all, note_all
        if not math.isfinite(p_all):  # the frictions do not overlap: each at its own porosity
            p, note = pick_porosity(target, group, f"the runs at friction {_fmt(mu)}")
            note = "; ".join(s for s in ("the frictions share no porosity range, so this "
                                         "friction's runs are compared at their own", note) if s)
        xs = np.array([float(r.param(xkey)) for r in group])
        ys = np.array([r.rate_per_z(p) for r in group]) if math.isfinite(p) else np.full(
            len(group), np.nan)
        value = stderr = math.nan
        try:
            fit = power_law_fit(xs, ys)
            value, stderr = fit.exponent, fit.stderr
        except ValueError as err:
            note = (note + "; " if note else "") + f"no fit: {err}"
        if len(group) == 2 and math.isfinite(value):
            note = (note + "; " if note else "") + "two runs: no standard error"
        extra = ("" if mu == min(by_mu) or paper_stderr is None else
                 "the paper: the same slope as at friction 0.01 (no separate value)")
        out.append(number(f"{xname}_exponent_mu={_fmt(mu)}",
                          f"{label}, friction {_fmt(mu)} ({len(group)} "
                          f"run{'s' if len(group) != 1 else ''})", value,
                          paper_value, stderr=stderr, paper_stderr=paper_stderr, porosity=p,
                          paper_porosity=target,
                          note="; ".join(s for s in (note, extra) if s)))
        details[f"friction={_fmt(mu)}"] = {
            "porosity": p, xkey: xs.tolist(), "rate_per_z": ys.tolist(),
            "exponent": value, "stderr": stderr}
    if not by_mu:
        out.append(number(f"{xname}_exponent", label, math.nan, paper_value,
                          note="no run with a rate curve"))
    # the effect of friction at equal x
    if len(by_mu) >= 2:
        mus = list(by_mu)
        lo_mu, hi_mu = mus[0], mus[-1]
        pairs = []
        p, note = p_all, note_all
        if math.isfinite(p):
            for a in by_mu[lo_mu]:
                for b in by_mu[hi_mu]:
                    if a.param(xkey) == b.param(xkey):
                        pairs.append(a.rate_per_z(p) / b.rate_per_z(p))
        pairs = np.asarray(pairs, dtype=float)
        ratio = float(np.exp(np.mean(np.log(pairs)))) if pairs.size and np.all(
            np.isfinite(pairs)) and np.all(pairs > 0) else math.nan
        if math.isfinite(p) and not pairs.size:
            note = (note + "; " if note else "") + f"no {xkey} common to both frictions"
        paper_ratio = PAPER[data.set].get("friction_ratio")
        if paper_ratio is not None:
            note = (note + "; " if note else "") + ("the paper: 'about 3x lower' (about half "
                                                    "an order of magnitude); approximate")
        out.append(number("friction_ratio",
                          f"rate ratio friction {_fmt(lo_mu)} / {_fmt(hi_mu)} (geometric mean "
                          f"over {pairs.size} {xkey} values)", ratio, paper_ratio, porosity=p,
                          paper_porosity=target, note=note))
        details["friction_ratio"] = {"porosity": p, "ratios": pairs.tolist()}
    return out, details


def _summary_b(data: SetData):
    paper = PAPER["B"]
    return _exponent_numbers(data, "stress", "stress", paper["stress_exponent"],
                             paper["stress_exponent_stderr"],
                             "stress exponent n of rate ~ stress^n")


def _summary_c(data: SetData):
    return _exponent_numbers(data, "radius", "grain_size", PAPER["C"]["grain_size_exponent"],
                             None, "grain-size exponent m of rate ~ radius^m")


# ------------------------------------------------------------------ set D
def _summary_d(data: SetData):
    paper = PAPER["D"]
    runs = [r for r in data.usable if r.param("friction") is not None]
    out, details = [], {}
    by_mu = _groups(runs, "friction")
    if len(by_mu) < 2:
        for p, v in paper["log10_drop"].items():
            out.append(number(f"log10_drop_{p:.2f}", f"log10 rate drop at {100 * p:.0f} %",
                              math.nan, v, porosity=None, paper_porosity=p,
                              note="fewer than two frictions with a rate curve"))
        return out, details
    mus = list(by_mu)
    ends = f"friction {_fmt(mus[0])} to {_fmt(mus[-1])}"
    end_note = ("" if (mus[0], mus[-1]) == paper["frictions"] else
                f"the paper compares 0.01 with 1.0; here {_fmt(mus[0])} with {_fmt(mus[-1])}")
    # one drop per sample (seed) that has both end frictions
    his = {_seed(r): r for r in by_mu[mus[-1]]}
    pairs = [(lo, his[_seed(lo)]) for lo in by_mu[mus[0]] if _seed(lo) in his]
    for p_target, v in paper["log10_drop"].items():
        each = []
        for lo_run, hi_run in pairs:
            p, note = pick_porosity(p_target, [lo_run, hi_run], f"the runs at {ends}")
            drop = (float(np.log10(lo_run.rate_star(p)) - np.log10(hi_run.rate_star(p)))
                    if math.isfinite(p) else math.nan)
            each.append(number(f"log10_drop_{p_target:.2f}", "", drop, v, porosity=p,
                               paper_porosity=p_target, note=note))
        if not each:
            each = [number(f"log10_drop_{p_target:.2f}", "", math.nan, v,
                           paper_porosity=p_target,
                           note="no sample has both end frictions")]
        out.append(_over_samples(each, f"log10 rate({_fmt(mus[0])}) - log10 rate("
                                 f"{_fmt(mus[-1])})", note=end_note))
    # rate against friction at every porosity of the paper's figure
    phi = np.asarray(FRICTION_POROSITIES)
    rates = {f"{m:g}": [float(x) for x in np.atleast_1d(by_mu[m][0].rate_star(phi))]
             for m in mus}
    details["rate_star_vs_friction"] = {"porosity": phi.tolist(), "rate_star": rates}
    lo, hi = common_range(runs)
    details["common_porosity_range"] = [lo, hi]
    return out, details


# ------------------------------------------------------------------ set E
def omega_curve(run: RunData, step: float = RATE_STEP, width: float = OMEGA_WIDTH):
    """``(porosity (K,), omega (K,))``: running median of omega over porosity windows.

    Over the pressure-solution samples, the median of omega [Pa m^-2] of the
    samples within ``width / 2`` of each porosity on a grid of ``step``
    (geometric median via the log); grid points with no sample are dropped.
    """
    res = run.results
    if res is None or "omega" not in res.timeseries:
        return np.array([]), np.array([])
    mask = select_samples(res)
    phi = np.asarray(res["porosity"], dtype=float)[mask]
    om = np.asarray(res["omega"], dtype=float)[mask]
    ok = np.isfinite(phi) & np.isfinite(om) & (om > 0)
    phi, om = phi[ok], om[ok]
    if phi.size < 2:
        return np.array([]), np.array([])
    grid = np.arange(math.ceil(phi.max() / step), math.floor(phi.min() / step) - 1, -1) * step
    order = np.argsort(phi)
    ps, logs = phi[order], np.log(om[order])
    lo = np.searchsorted(ps, grid - width / 2, side="left")
    hi = np.searchsorted(ps, grid + width / 2, side="right")
    keep = hi > lo
    values = np.array([math.exp(float(np.median(logs[a:b]))) for a, b in zip(lo[keep], hi[keep])])
    return grid[keep], values


def _crossover(phi_a, a, phi_b, b, step=RATE_STEP):
    """All crossings (falling porosity) of two curves on their common grid."""
    if len(phi_a) < 2 or len(phi_b) < 2:
        return np.array([]), (math.nan, math.nan)
    lo = max(np.min(phi_a), np.min(phi_b))
    hi = min(np.max(phi_a), np.max(phi_b))
    if lo >= hi:
        return np.array([]), (math.nan, math.nan)
    grid = np.arange(math.floor(hi / step), math.ceil(lo / step) - 1, -1) * step
    grid = grid[(grid <= hi + 1e-12) & (grid >= lo - 1e-12)]
    ya = interp_log_rate(phi_a, a, grid)
    yb = interp_log_rate(phi_b, b, grid)
    return crossover_porosity(grid, ya, yb, "all"), (float(lo), float(hi))


def _crossing_number(key, label, crossings, span, paper, faster_first, *, note=""):
    lo, hi = span
    notes = [note] if note else []
    if not math.isfinite(lo):
        value = math.nan
        notes.append("the curves share no porosity range")
    elif crossings.size == 0:
        value = math.nan
        notes.append(f"no crossing between {100 * hi:.2f} and {100 * lo:.2f} % "
                     f"({faster_first} throughout)")
    else:
        value = float(crossings[0])
        if crossings.size > 1:
            notes.append(f"{crossings.size} crossings (at "
                         + ", ".join(f"{100 * c:.2f}" for c in crossings)
                         + " %); the first as porosity falls is given")
    return number(key, label, value, paper, unit="porosity", note="; ".join(notes))


def set_stress_pdfs(run: RunData, targets=PDF_POROSITIES, bins=40, tol: float = 0.005,
                    fallback: bool = True):
    """Particle stress PDFs of a run at ``targets``: ``({porosity: StressPDF or None}, note)``.

    ``s_ref`` is the mean particle stress of the snapshot nearest 35 %
    (physics.md section 4); without one within ``tol``, the pressure-solution
    snapshot of highest porosity, and the note says so.  With ``fallback``,
    a run that passed fewer than two of the ``targets`` gets up to four of
    its pressure-solution snapshots spread over the porosity range it
    reached instead (keyed by their porosities; the note says so).
    """
    res = run.results
    if res is None or not res.snapshots:
        return {t: None for t in targets}, "no snapshots"
    ref = snapshots_at_porosities(res, (REFERENCE_POROSITY,), tol)[REFERENCE_POROSITY]
    note = ""
    if ref is None:
        # nearest to porosity 1 within 1: the pressure-solution snapshot of highest porosity
        ref = snapshots_at_porosities(res, (1.0,), tol=1.0)[1.0]
        if ref is None:
            return {t: None for t in targets}, "no pressure-solution snapshot"

        note = (f"no snapshot near 35 %: s_ref from the snapshot at "
                f"{100 * float(ref['porosity']):.2f} %")
    try:
        s_ref = float(particle_stresses(ref).mean())
    except (ValueError, KeyError):
        return {t: None for t in targets}, "the reference snapshot has no loaded contacts"
    picked = snapshots_at_porosities(res, targets, tol)
    if fallback and sum(v is not None for v in picked.values()) < 2:
        # the run did not pass two of the targets: up to four snapshots over the range reached
        snaps = list(snapshots_at_porosities(
            res, [float(s["porosity"]) for s in res.snapshots], tol=1e-12).values())
        snaps = sorted({id(s): s for s in snaps if s is not None}.values(),
                       key=lambda s: -float(s["porosity"]))
        if len(snaps) >= 2:
            pick = np.unique(np.linspace(0, len(snaps) - 1, min(4, len(snaps))).round()
                             .astype(int))
            picked = {float(snaps[k]["porosity"]): snaps[k] for k in pick}
            note = (note + "; " if note else "") + (
                "fewer than two of " + ", ".join(f"{100 * t:.0f}" for t in targets)
                + " % reached: distributions at " + ", ".join(f"{100 * t:.1f}" for t in picked)
                + " % instead")
            targets = tuple(picked)
    xmax = 0.0
    for s in picked.values():
        if s is not None:
            v = particle_stresses(s)
            if v.size:
                xmax = max(xmax, float(np.percentile(v, 99.5)) / s_ref)
    edges = np.linspace(0.0, xmax if xmax > 0 else 1.0, int(bins) + 1)
    out = {}
    for t, s in picked.items():
        try:
            out[t] = None if s is None else particle_stress_pdf(s, s_ref, edges)
        except ValueError:
            out[t] = None
    missing = [t for t, v in out.items() if v is None]
    if missing:
        note = (note + "; " if note else "") + "no snapshot at " + ", ".join(
            f"{100 * t:.0f} %" for t in missing)
    return out, note


def _summary_e(data: SetData):
    paper = PAPER["E"]
    runs = [r for r in data.usable if r.param("cv") is not None]
    out, details = [], {}
    by_cv = _groups(runs, "cv")
    if len(by_cv) < 2:
        out.append(number("rate_crossover", "crossover porosity of the rate, widest vs "
                          "narrowest distribution", math.nan, paper["rate_crossover"],
                          note="fewer than two size distributions with a rate curve"))
        out.append(number("omega_crossover", "crossover porosity of omega", math.nan,
                          paper["omega_crossover"], note="fewer than two size distributions"))
        return out, details
    cvs = list(by_cv)
    narrowest = by_cv[cvs[0]]

    def narrow_of(run):
        """The narrowest distribution's run of the same sample (seed), else its first."""
        same = [r for r in narrowest if _seed(r) == _seed(run)]
        return (same or narrowest)[0]

    def rate_pair(run):
        return run.curve.porosity, run.rate_star_mean(run.curve.porosity)

    def rate_cross(run):
        return _crossover(*rate_pair(run), *rate_pair(narrow_of(run)))

    def omega_cross(run):
        return _crossover(*omega_curve(run), *omega_curve(narrow_of(run)))

    def who_first(run, span, f):
        lo, hi = span
        if not math.isfinite(hi):
            return ""
        pa, a = f(run)
        pb, b = f(narrow_of(run))
        ra = interp_log_rate(pa, a, hi - RATE_STEP / 2)
        rb = interp_log_rate(pb, b, hi - RATE_STEP / 2)
        if not (math.isfinite(ra) and math.isfinite(rb)):
            return "order unknown"
        return (f"cv {_fmt(run.param('cv'))} {'faster' if ra > rb else 'slower'} "
                f"than cv {_fmt(cvs[0])}")

    # one crossing per sample (seed) of the widest distribution against the narrowest
    wides = by_cv[cvs[-1]]
    vs = f"cv {_fmt(cvs[-1])} vs {_fmt(cvs[0])}"
    rate_each, omega_each = [], []
    for w in wides:
        crossings, span = rate_cross(w)
        rate_each.append(_crossing_number("rate_crossover", "", crossings, span,
                                          paper["rate_crossover"],
                                          who_first(w, span, rate_pair)))
        crossings, span = omega_cross(w)
        omega_each.append(_crossing_number("omega_crossover", "", crossings, span,
                                           paper["omega_crossover"],
                                           who_first(w, span, omega_curve)))
    out.append(_over_samples(rate_each, f"crossover porosity of the rate, {vs}",
                             note="the paper: about 32 %"))
    out.append(_over_samples(omega_each, f"crossover porosity of omega, {vs}",
                             note="the paper: about 5 % below the rate's, i.e. about 27 %"))
    shifts = [number("crossover_shift", "", a["value"] - b["value"], paper["crossover_shift"],
                     unit="porosity",
                     note="" if math.isfinite(a["value"] - b["value"])
                     else "a crossover is missing")
              for a, b in zip(rate_each, omega_each)]
    out.append(_over_samples(shifts, "rate crossover minus omega crossover"))
    details["crossings"] = {"rate": {}, "omega": {}}
    for cv in cvs[1:-1]:
        run = by_cv[cv][0]
        c, span = rate_cross(run)
        out.append(_crossing_number(f"rate_crossover_cv={_fmt(cv)}",
                                    f"crossover porosity of the rate, cv {_fmt(cv)} vs "
                                    f"{_fmt(cvs[0])}", c, span, paper["rate_crossover"],
                                    who_first(run, span, rate_pair),
                                    note="the paper gives one crossover, about 32 %"))
    for cv in cvs[1:]:
        run = by_cv[cv][0]
        details["crossings"]["rate"][f"{cv:g}"] = rate_cross(run)[0].tolist()
        details["crossings"]["omega"][f"{cv:g}"] = omega_cross(run)[0].tolist()
    # the stress distributions: shift to lower stress and narrow as porosity falls
    details["stress_pdf"] = {}
    for cv in cvs:
        run = by_cv[cv][0]
        pdfs, note = set_stress_pdfs(run)
        stats = {f"{t:.4f}": (None if pdf is None else
                              {"mean": float(pdf.values.mean()),
                               "cv": float(pdf.values.std() / pdf.values.mean()),
                               "particles": int(pdf.values.size)})
                 for t, pdf in pdfs.items()}
        details["stress_pdf"][f"{cv:g}"] = {"stats": stats, "note": note}
        have = [(t, pdf) for t, pdf in pdfs.items() if pdf is not None]
        if len(have) >= 2:
            (_, p0), (t1, p1) = have[0], have[-1]
            m = float(p1.values.mean() / p0.values.mean())
            w = float((p1.values.std() / p1.values.mean()) / (p0.values.std() / p0.values.mean()))
            porosity = t1
        else:
            m = w = math.nan
            porosity = None
            note = (note + "; " if note else "") + "fewer than two snapshot porosities"
        span = (f" from {100 * have[0][0]:.1f} to {100 * have[-1][0]:.1f} %"
                if len(have) >= 2 else "")
        out.append(number(f"pdf_mean_ratio_cv={_fmt(cv)}",
                          f"mean particle stress, ratio{span}, cv {_fmt(cv)}", m, None,
                          porosity=porosity,
                          note=(note + "; " if note else "") + "the paper: falls (< 1)"))
        out.append(number(f"pdf_width_ratio_cv={_fmt(cv)}",
                          f"relative width (std/mean) of particle stress, ratio{span}, "
                          f"cv {_fmt(cv)}", w, None, porosity=porosity,
                          note=(note + "; " if note else "") + "the paper: narrows (< 1)"))
    return out, details


SUMMARIES = {"A": _summary_a, "B": _summary_b, "C": _summary_c, "D": _summary_d,
             "E": _summary_e}


# ------------------------------------------------------------------ the summary
def _settings(data: SetData) -> dict:
    runs = data.runs
    spheres = [r.spheres for r in runs if r.spheres]
    steps = [int(r.steps) for r in runs if r.steps is not None]
    walls = [float(r.wall_seconds) for r in runs if r.wall_seconds is not None]
    statuses: dict = {}
    for r in runs:
        statuses[r.status] = statuses.get(r.status, 0) + 1
    keys = sorted({k for r in runs for k in r.params})
    params = {k: sorted({r.params[k] for r in runs if r.params.get(k) is not None},
                        key=lambda v: (isinstance(v, str), v)) for k in keys}
    return {"runs": len(runs), "runs_with_rates": len(data.usable), "status": statuses,
            "spheres_per_run": sorted(set(spheres)), "spheres_total": int(sum(spheres)),
            "total_steps": int(sum(steps)) if steps else None,
            "wall_seconds": float(sum(walls)) if walls else None,
            "parameters": params}


def _run_rows(data: SetData) -> list:
    rows = []
    for r in data.runs:
        rows.append({"name": r.name, "params": r.params, "status": r.status,
                     "results": str(r.path.name), "steps": r.steps,
                     "wall_seconds": r.wall_seconds, "spheres": r.spheres,
                     "r_min": r.r_min, "r_mean": r.r_mean, "stress": r.stress,
                     "start_porosity": r.start_porosity, "min_porosity": r.min_porosity,
                     "rate_porosity_range": ([float(r.curve.porosity.min()),
                                              float(r.curve.porosity.max())]
                                             if r.curve is not None else None),
                     "error": r.error})
    return rows


def summarize(set_dir, *, data: SetData | None = None, write: bool = True) -> dict:
    """The set's key numbers next to the paper's, its settings and cost.

    ``set_dir``: a directory with ``manifest.json``; ``data`` an already
    loaded :class:`SetData` (to avoid reading the results twice).  Writes
    ``set_dir/summary.json`` (NaN as null) unless ``write`` is False, and
    returns the dict (NaN kept).
    """
    data = data or load_set(set_dir)
    fn = SUMMARIES.get(data.set)
    numbers, details = ([], {}) if fn is None else fn(data)
    if fn is None:
        data.notes.append(f"unknown set {data.set!r}: no numbers")
    target = PAPER.get(data.set, {}).get("final_porosity")
    if target is not None:
        short = [r for r in data.usable if r.min_porosity > target + 1e-3]
        # a run that got to its own end porosity (a quick set's) stopped where it was asked
        early = [r.name for r in short if not r.reached_goal]
        if short:
            data.notes.append(f"{len(short)} of {len(data.usable)} runs stopped above the "
                              f"paper's final porosity of {100 * target:.0f} %"
                              + (": " + ", ".join(early) if early else
                                 " (all at their own end porosity)"))
    summary = {
        "set": data.set, "title": data.title, "quick": data.quick,
        "set_dir": str(data.set_dir), "ipsdem_version": __version__,
        "generated": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "settings": _settings(data), "runs": _run_rows(data), "numbers": numbers,
        "details": details, "notes": list(dict.fromkeys(data.notes)),
        "method": ("rates from the rate* curve (first passage of porosity edges every 0.1 %, "
                   "Savitzky-Golay over 0.5 %), interpolated in log rate; runs with different "
                   "stress or radius compared as rate/Z = rate* sigma / r_min^3; set E as "
                   "rate* (r_mean / r_min)^3"),
    }
    if write:
        write_summary(summary, Path(data.set_dir) / "summary.json")
    return summary


def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return [_jsonable(v) for v in obj.tolist()]
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return float(obj) if math.isfinite(obj) else None
    if isinstance(obj, Path):
        return str(obj)
    return obj


def write_summary(summary: dict, path) -> Path:
    """Write ``summary`` as strict JSON (NaN and infinities as null)."""
    path = Path(path)
    path.write_text(json.dumps(_jsonable(summary), indent=2, allow_nan=False) + "\n")
    return path
