"""What the set summaries share: a set directory read into memory, one summary number,
the porosity to compare runs at, and the summary's settings, run table and JSON file.

A set directory holds ``manifest.json`` (written by the preset runner) and one results
file per run (see :mod:`ipsdem.experiments.summary`).  :func:`load_set` reads both into
a :class:`SetData` of :class:`RunData`, each with its rate* curve (docs/model.md 7.1);
the set modules (``set_a`` to ``set_e``) compute their numbers from these with
:func:`number`, :func:`over_samples` and :func:`pick_porosity`.
"""

from __future__ import annotations

import json
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ipsdem.analysis.rates import RateCurve, interp_log_rate, rate_curve, select_samples
from ipsdem.io.results import Results, read_results

__all__ = [
    "RATE_STEP",
    "RATE_WINDOW",
    "RunData",
    "SetData",
    "common_range",
    "fmt",
    "group_by",
    "load_set",
    "number",
    "over_samples",
    "pick_porosity",
    "run_rows",
    "seed_of",
    "set_settings",
    "write_summary",
]

#: Spacing of the porosity edges of every rate curve (0.1 % porosity).
RATE_STEP = 1e-3
#: Savitzky-Golay window (in edges, 0.5 % porosity) of the rate curves; none when shorter.
RATE_WINDOW = 5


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
        """``rate / Z = rate* sigma / r_min^3`` [Pa m^-3]: the rate at any one fixed Z, over Z.

        From ``rate* = rate r_min^3 / (Z sigma)`` (docs/model.md 7.1, derived).
        """
        return self.rate_star(porosities) * self.stress / self.r_min**3

    def median_near(self, column: str, porosity: float, half_width: float = RATE_STEP):
        """The median of a time series over the pressure-solution samples within
        ``half_width`` of ``porosity`` (NaN: no such column or sample)."""
        if self.results is None or column not in self.results.timeseries:
            return math.nan
        mask = select_samples(self.results)
        phi = np.asarray(self.results["porosity"], dtype=float)[mask]
        values = np.asarray(self.results[column], dtype=float)[mask]
        near = np.abs(phi - porosity) <= half_width
        return float(np.median(values[near])) if near.any() else math.nan

    def rate_star_mean(self, porosities):
        """``rate* (r_mean / r_min)^3`` [-]: rate* with the mean radius as the length.

        rate* of docs/model.md 7.1 with ``r_mean`` for ``r_min`` (derived).
        """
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


def load_set(set_dir, manifest: dict | None = None) -> SetData:
    """Read ``set_dir/manifest.json`` (or the ``manifest`` given, such as an unfinished
    set's :func:`ipsdem.experiments.paper.provisional_manifest`) and every run's results
    (missing ones noted)."""
    set_dir = Path(set_dir)
    if manifest is None:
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


# ------------------------------------------------------------------ numbers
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


def number(key: str, label: str, value, paper=None, *, unit: str = "", stderr=None,
           paper_stderr=None, porosity=None, paper_porosity=None, reference=None,
           reference_label: str = "", note: str = "", paper_says: str = "") -> dict:
    """One summary entry; the differences are ``value - paper`` and that over ``|paper|``."""
    value = math.nan if value is None else float(value)
    abs_diff = rel_diff = None
    if paper is not None:
        abs_diff = value - float(paper)
        rel_diff = abs_diff / abs(float(paper)) if float(paper) != 0 else None
    notes = [note] if note else []
    if not math.isfinite(value) and not note:
        notes.append("could not be computed")
    if paper is None and not note and not paper_says:
        notes.append("the paper gives no number for this")
    return {"key": key, "label": label, "unit": unit, "value": value,
            "stderr": None if stderr is None else float(stderr),
            "paper": None if paper is None else float(paper),
            "paper_stderr": None if paper_stderr is None else float(paper_stderr),
            "abs_diff": abs_diff, "rel_diff": rel_diff,
            "porosity": None if porosity is None else float(porosity),
            "paper_porosity": None if paper_porosity is None else float(paper_porosity),
            "reference": None if reference is None else float(reference),
            "reference_label": reference_label, "paper_says": paper_says,
            "note": "; ".join(notes)}


def group_by(runs, key: str) -> dict:
    """``{value of params[key]: [runs]}`` in ascending order of the value."""
    out: dict = {}
    for run in runs:
        out.setdefault(run.param(key), []).append(run)
    return dict(sorted(out.items(), key=lambda kv: (kv[0] is None, kv[0] if kv[0] is not None
                                                     else 0)))


def fmt(x) -> str:
    """A parameter value for labels and keys (``%g`` for numbers)."""
    return f"{x:g}" if isinstance(x, (int, float)) else str(x)


def seed_of(run: RunData):
    """The run's sample (its seed; 1 where the set has one sample)."""
    return run.param("seed", 1)


def over_samples(each: list[dict], label: str, note: str = "") -> dict:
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


# ------------------------------------------------------------------ the summary file
def set_settings(data: SetData) -> dict:
    """The summary's ``settings``: run count, statuses, spheres, steps, wall time, parameters."""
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


def run_rows(data: SetData) -> list:
    """The summary's ``runs``: one row a run of what was read and derived from its results."""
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


def _jsonable(obj):
    """``obj`` with numpy values as Python ones, paths as str and NaN and infinities as None."""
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
