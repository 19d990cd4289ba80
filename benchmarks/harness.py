"""The benchmark harness: cases from ``cases.toml``, timed in interleaved rounds, as records.

    python benchmarks/run.py [--cases NAME,...] [--quick]      # the command (run.py)

A *case* (``cases.toml``) names a *kind* (a class of ``cases.py``) and its parameters. The
harness

1. notes the machine (:func:`machine_facts`: CPU model, the compiler's CPU and widest
   vectors, cores, logical and usable CPUs, memory, versions, numba's threading layer),
   the load average and whether two threads have a physical core each
   (``core_probe.py``), all at the start;
2. sets each case up and warms it (untimed: packings built, kernels compiled or loaded
   from numba's cache, LAMMPS found; a case that cannot run here, LAMMPS absent for
   instance, is *skipped* with the reason);
3. times the cases in rounds: each round runs every case that still needs a repetition
   once, in the table's order, so that a drift of the machine's speed hits all of them
   alike and a figure's ratio to another case's can be taken round by round;
4. notes the load average and the core probe again at the end;
5. gives each case's figures as the median of its repetitions with their range
   (:func:`summarise`), one record per case and metric (:func:`make_records`), appended
   as JSON lines to ``records.jsonl`` (:func:`append_records`).

A record holds: ``case``, ``metric``, ``value`` (the median), ``unit``, ``better``
(``higher`` or ``lower``), ``repeats``, ``min``, ``max``, ``values`` (each round's, in
order), ``status`` (``ok``, ``skipped`` or ``failed``, with ``note``), ``kind``, ``what``,
``params`` (the case's parameters and facts of the system: spheres, steps, threads),
``checks`` (the case's targets, below), ``quick``, ``run`` (one id for all records of one
run: baselines are taken within it), ``commit`` and ``dirty`` (the git state of the
repository), ``host``, ``date`` (UTC), ``machine``, ``load_start``, ``load_end``,
``cores_start``, ``cores_end`` (the probe: ``port_bound`` and ``latency_bound``, 2.0
where two threads have a core each).

A check (``[[case.NAME.check]]``) compares a metric with a target: on its own (``min`` or
``max``), or, with ``against``, as the ratio of the case's figure to the best figure of
the listed cases in the same run (the fastest for a rate, the shortest for a time), with
its range over the rounds.  ``report.py`` writes ``RESULTS.md`` from the records.
"""

from __future__ import annotations

import copy
import itertools
import json
import os
import platform
import subprocess
import time
import tomllib
import traceback
from collections import defaultdict
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
CASES_FILE = HERE / "cases.toml"
RECORDS = HERE / "records.jsonl"
#: where ``--quick`` records go unless told otherwise (not committed: no figures)
QUICK_RECORDS = HERE / "records-quick.jsonl"

#: keys of a case's table that are not parameters of its kind
CASE_KEYS = ("kind", "what", "default", "repeats", "check", "quick", "expand", "name",
             "group")


class Skip(Exception):
    """A case that cannot run on this machine (the message says why)."""


class Metric:
    """One figure a kind measures: its name, unit and which way is better."""

    def __init__(self, name: str, unit: str, better: str = "higher"):
        if better not in ("higher", "lower"):
            raise ValueError(better)
        self.name, self.unit, self.better = name, unit, better


class Case:
    """A benchmark case: a kind (subclass) with its parameters.

    A kind sets ``metrics`` and implements :meth:`setup` (untimed; raises :class:`Skip`
    where it cannot run), :meth:`warm` (untimed) and :meth:`once` (one timed repetition:
    ``{metric: value}``); :meth:`facts` adds facts of the system to the record's
    ``params``.
    """

    metrics: tuple[Metric, ...] = ()

    def __init__(self, name: str, spec: dict, ctx: "Context"):
        self.name = name
        self.spec = spec
        self.ctx = ctx
        self.params = {k: v for k, v in spec.items() if k not in CASE_KEYS}
        self.repeats = int(spec.get("repeats", 1))
        self.what = spec.get("what", "")
        self.checks = list(spec.get("check", []))

    def setup(self) -> None:
        pass

    def warm(self) -> None:
        pass

    def once(self) -> dict[str, float]:
        raise NotImplementedError

    def facts(self) -> dict:
        return {}

    def close(self) -> None:
        pass


class Context:
    """What the cases of one run share: the mode, LAMMPS's place, the packings built so far
    (a crop takes seconds to load again) and a cache (LAMMPS, once found)."""

    def __init__(self, quick: bool = False, lammps_venv: str | None = None,
                 packing: str | None = None):
        self.quick = quick
        self.lammps_venv = lammps_venv
        self.packing_path = packing
        self._packings: dict = {}
        self.cache: dict = {}

    def packing(self, size: int | None = None):
        """The reference packing, or (``size``) a tiling or crop of it of about that many
        spheres (``common.packing_of_size``), built once per run."""
        from common import packing_of_size, reference_packing

        if None not in self._packings:
            self._packings[None] = reference_packing(self.packing_path)
        ref = self._packings[None]
        if size is None or size == ref.n:
            return ref
        if size not in self._packings:
            self._packings[size] = packing_of_size(ref, int(size))
        return self._packings[size]


# --------------------------------------------------------------------------- the table

def read_table(path: Path = CASES_FILE) -> dict:
    with open(path, "rb") as fh:
        return tomllib.load(fh)


def expand_cases(table: dict, quick: bool = False) -> dict[str, dict]:
    """Every case of the table by name, in order: ``quick`` values replace the full ones
    with ``quick``; a case with ``expand`` (lists of values) becomes one case for each
    combination, named by its ``name`` template (``{key}`` for each expanded key), and
    ``{key}`` in its checks' ``against`` is filled in likewise; a check against the
    case itself is dropped.  Each spec gets ``group`` (its table key)."""
    out: dict[str, dict] = {}
    for group, spec in table.get("case", {}).items():
        spec = copy.deepcopy(spec)
        if quick and "quick" in spec:
            spec.update(copy.deepcopy(spec["quick"]))
        spec.pop("quick", None)
        expand = spec.pop("expand", None)
        if not expand:
            spec["group"] = group
            out[group] = spec
            continue
        keys = list(expand)
        template = spec.pop("name", group + "_" + "_".join(f"{{{k}}}" for k in keys))
        for combo in itertools.product(*(expand[k] for k in keys)):
            values = dict(zip(keys, combo))
            name = template.format(**values)
            one = copy.deepcopy(spec) | values
            one["group"] = group
            one["what"] = spec.get("what", "").format(**values)
            checks = []
            for check in one.get("check", []):
                check = dict(check)
                if "against" in check:
                    check["against"] = [a.format(**values) for a in check["against"]]
                    if check["against"] == [name]:
                        continue
                checks.append(check)
            one["check"] = checks
            out[name] = one
    return out


def select(cases: dict[str, dict], names: list[str] | None,
           baselines: bool = True) -> list[str]:
    """The cases to run, in the table's order: those named (a case's name, its group or
    its kind), else every case whose ``default`` is not false; with ``baselines`` also
    every case a selected case's check is taken against."""
    if not names:
        chosen = {n for n, s in cases.items() if s.get("default", True)}
    else:
        chosen = set()
        for want in names:
            hit = {n for n, s in cases.items() if want in (n, s["group"], s["kind"])}
            if not hit:
                raise KeyError(f"no case named {want!r} (python benchmarks/run.py --list)")
            chosen |= hit
    if baselines:
        for n in list(chosen):
            for check in cases[n].get("check", []):
                chosen |= {a for a in check.get("against", []) if a in cases}
    return [n for n in cases if n in chosen]


# --------------------------------------------------------------------------- statistics

def summarise(values) -> dict:
    """Median, range and count of a case's repetitions."""
    v = [float(x) for x in values]
    if not v:
        return {"value": None, "min": None, "max": None, "repeats": 0}
    return {"value": float(np.median(v)), "min": min(v), "max": max(v), "repeats": len(v)}


# --------------------------------------------------------------------------- the machine

def load_average() -> list[float] | None:
    try:
        return [round(v, 2) for v in os.getloadavg()]
    except OSError:
        return None


def core_probe(tries: int = 3) -> dict:
    """``core_probe.core_sharing``: 2-thread over 1-thread speed of a port-bound and a
    latency-bound loop (2.0: a core each); ``{}`` where 2 threads cannot run."""
    from core_probe import core_sharing

    return core_sharing(tries)


def git_state() -> tuple[str, bool]:
    """The repository's commit and whether its tracked files differ from it."""
    try:
        sha = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True,
                             text=True, timeout=30).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain",
                                "--untracked-files=no"], capture_output=True, text=True,
                               timeout=30).stdout.strip()
        return sha or "?", bool(dirty)
    except (OSError, subprocess.SubprocessError):
        return "?", False


def machine_facts() -> dict:
    """``common.machine_info`` (CPU model, the compiler's CPU and widest vectors, cores,
    logical and usable CPUs, versions) with the memory and numba's threads."""
    import numba

    from common import machine_info

    info = machine_info()
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemTotal:"):
                    info["memory_gib"] = round(int(line.split()[1]) / 2**20, 1)
                    break
    except OSError:
        pass
    info["numba_threads"] = numba.config.NUMBA_NUM_THREADS
    return info


def threading_layer() -> str:
    import numba

    try:
        return numba.threading_layer()
    except ValueError:  # no parallel region has run yet
        return "?"


def describe_probe(probe: dict | None) -> str:
    from core_probe import describe

    return describe(probe or {})


# --------------------------------------------------------------------------- a run

def now_utc() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="seconds").replace("+00:00", "Z")


def run_cases(cases: list[Case], log=print, probe_tries: int = 3) -> tuple[dict, dict]:
    """Set up, warm and time ``cases`` in interleaved rounds; return the run's facts and,
    by case name, ``{"status", "note", "values": {metric: [...]}}``."""
    facts = {"date": now_utc(), "host": platform.node()}
    facts["commit"], facts["dirty"] = git_state()
    facts["machine"] = machine_facts()
    facts["load_start"] = load_average()
    facts["cores_start"] = core_probe(probe_tries)
    log(f"machine: {describe_machine(facts['machine'])}")
    log(f"load average at start: {facts['load_start']} (1, 5, 15 min)")
    log(f"cores at start: {describe_probe(facts['cores_start'])}")
    out = {c.name: {"status": "ok", "note": "", "values": {m.name: [] for m in c.metrics}}
           for c in cases}
    active = []
    for case in cases:
        t0 = time.perf_counter()
        try:
            case.setup()
            case.warm()
        except Skip as why:
            out[case.name].update(status="skipped", note=str(why))
            log(f"{case.name}: skipped: {why}")
            continue
        except (Exception, SystemExit) as err:  # noqa: BLE001 - a failed case, not the run
            out[case.name].update(status="failed", note=_error(err))
            log(f"{case.name}: failed while set up:\n{traceback.format_exc()}")
            continue
        active.append(case)
        log(f"{case.name}: set up and warmed in {time.perf_counter() - t0:.1f} s")
    rounds = max((c.repeats for c in active), default=0)
    for rnd in range(rounds):
        for case in active:
            res = out[case.name]
            if res["status"] != "ok" or rnd >= case.repeats:
                continue
            try:
                got = case.once()
            except (Exception, SystemExit) as err:  # noqa: BLE001
                res.update(status="failed", note=_error(err))
                log(f"{case.name}: failed in round {rnd + 1}:\n{traceback.format_exc()}")
                continue
            for m in case.metrics:
                res["values"][m.name].append(float(got[m.name]))
        log(f"round {rnd + 1}/{rounds} done")
    for case in cases:
        try:
            out[case.name]["facts"] = case.facts()
        except Exception:  # noqa: BLE001 - facts of a case that did not run
            out[case.name]["facts"] = {}
        case.close()
    facts["machine"]["threading_layer"] = threading_layer()
    facts["load_end"] = load_average()
    facts["cores_end"] = core_probe(probe_tries)
    log(f"load average at end: {facts['load_end']} (above ~0.3 at the start: other work "
        "shared the CPUs)")
    log(f"cores at end: {describe_probe(facts['cores_end'])}")
    return facts, out


def _error(err: BaseException) -> str:
    text = f"{type(err).__name__}: {err}"
    return text if len(text) < 600 else text[:600] + " ..."


def describe_machine(info: dict) -> str:
    from common import describe_machine as describe

    return describe(info)


def make_records(cases: list[Case], facts: dict, results: dict, quick: bool) -> list[dict]:
    """One record per case and metric (one per case for a case that did not run)."""
    run_id = f"{facts['date']} {facts['host']}"
    common = {"quick": bool(quick), "run": run_id, **facts}
    records = []
    for case in cases:
        res = results[case.name]
        params = dict(case.params) | res.get("facts", {})
        for m in case.metrics:
            values = res["values"].get(m.name, [])
            status = res["status"]
            if status == "ok" and not values:
                status = "failed"
            if status != "ok":
                values = []
            checks = [c for c in case.checks if c.get("metric", case.metrics[0].name) == m.name]
            records.append({
                "case": case.name, "metric": m.name, **summarise(values), "unit": m.unit,
                "better": m.better, "values": values, "status": status, "note": res["note"],
                "kind": case.spec["kind"], "group": case.spec.get("group", case.name),
                "what": case.what, "params": params, "checks": checks, **common})
    return records


def append_records(records: list[dict], path: Path = RECORDS) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a") as fh:
        for rec in records:
            fh.write(json.dumps(rec, default=_plain) + "\n")
    return path


def _plain(obj):
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.floating,)):
        return float(obj)
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"{type(obj).__name__} is not JSON serialisable")


def read_records(path: Path = RECORDS) -> list[dict]:
    """Every record of a records file (none where it does not exist)."""
    path = Path(path)
    if not path.exists():
        return []
    records = []
    with open(path) as fh:
        for n, line in enumerate(fh, 1):
            line = line.strip()
            if not line:
                continue
            try:
                records.append(json.loads(line))
            except json.JSONDecodeError as err:
                raise ValueError(f"{path}:{n}: not a JSON record: {err}") from None
    return records


# --------------------------------------------------------------------------- checks

def best(values: list[float], better: str) -> float:
    return max(values) if better == "higher" else min(values)


def evaluate_check(rec: dict, check: dict, run: dict[str, dict]) -> dict:
    """A check of record ``rec`` among the records of its run (by case, of the same
    metric): ``{"what", "value", "low", "high", "against", "target", "met"}``; a
    ratio's low and high are its range round by round (interleaved rounds), its
    ``against`` the baseline case taken (the best of those listed, by median)."""
    out = {"what": check.get("what", ""), "value": None, "low": None, "high": None,
           "against": None, "target": target_text(check, rec.get("unit", "")), "met": None,
           "note": ""}
    if rec.get("status") != "ok" or rec.get("value") is None:
        out["note"] = f"{rec['case']} {rec.get('status')}"
        return out
    value, values = rec["value"], rec.get("values") or []
    if "against" in check:
        metric = check.get("against_metric", rec["metric"])
        found = [run.get((a, metric)) for a in check["against"]]
        ok = [b for b in found if b and b.get("status") == "ok" and b.get("value")]
        if not ok:
            why = defaultdict(list)
            for a, b in zip(check["against"], found):
                why["not run" if not b else
                    b["status"] + (f": {short_note(b['note'])}" if b.get("note") else "")
                    ].append(a)
            out["note"] = "no baseline: " + "; ".join(f"{', '.join(names)} {reason}"
                                                      for reason, names in why.items())
            return out
        better = rec.get("better", "higher")
        base = (max if better == "higher" else min)(ok, key=lambda b: b["value"])
        out["against"] = base["case"]
        out["value"] = value / base["value"]
        n = min([len(values)] + [len(b.get("values") or []) for b in ok])
        if n:
            per = [values[k] / best([b["values"][k] for b in ok], better) for k in range(n)]
            out["low"], out["high"] = min(per), max(per)
    else:
        out["value"] = value
        out["low"], out["high"] = rec.get("min"), rec.get("max")
    met = True
    if "min" in check:
        met &= out["value"] >= check["min"]
    if "max" in check:
        met &= out["value"] <= check["max"]
    out["met"] = bool(met) if ("min" in check or "max" in check) else None
    return out


def short_note(note: str, width: int = 60) -> str:
    """A skip's or failure's reason cut to its first clause."""
    first = note.split(";")[0].split("\n")[0].strip()
    return first if len(first) <= width else first[:width - 3] + "..."


def target_text(check: dict, unit: str = "") -> str:
    """A check's target as text: ``>= 1.5`` (a ratio), ``<= 0.5 s``."""
    unit = "" if "against" in check or not unit else f" {unit}"
    parts = []
    if "min" in check:
        parts.append(f">= {check['min']:g}{unit}")
    if "max" in check:
        parts.append(f"<= {check['max']:g}{unit}")
    return ", ".join(parts)
