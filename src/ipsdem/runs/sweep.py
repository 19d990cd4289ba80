"""Parameter sweeps: one base configuration, some keys varied, every combination run.

``ipsdem sweep BASE.toml --vary material.friction=0.1,0.6 --vary run.seed=1,2 -o DIR``
expands the cartesian product of the varied values (:func:`expand`), validates
every case before anything runs, and runs the cases as independent tasks on
dask.distributed (:func:`run_sweep`): by default a local cluster of one worker
process per core on 127.0.0.1, or any existing dask scheduler (``--scheduler
tcp://host:port``, e.g. one started by dask-jobqueue; its workers must see
``DIR``).  Each case writes ``DIR/NAME.toml`` (its configuration),
``DIR/NAME.h5`` (its results) and ``DIR/NAME.checkpoint.h5``.

Running the same sweep again continues it: a case whose results are complete
for the same configuration is skipped, a case with a checkpoint of the same
configuration is resumed from it, and any other case starts afresh (replacing
a stale results file).

Ctrl-C stops a sweep without losing what its runs ran: each running case writes its
checkpoint and stops, the cases not started do not start, and the sweep ends once they
have (a second Ctrl-C stops at once, losing what the runs ran since their last
checkpoint).  The request travels as a file, ``DIR/STOP`` (:mod:`ipsdem.runs.sweep_stop`),
which can also be made by hand to stop a sweep on a cluster of one's own.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
import sys
import threading
import time
import tomllib
import uuid
from copy import deepcopy
from dataclasses import dataclass
from itertools import product
from pathlib import Path
from typing import Any

import click

from ipsdem.io.checkpoint import checkpoint_path
from ipsdem.io.results import ResultsError, read_attrs, read_info
from ipsdem.model.config import Config, ConfigError, loads_config, parse_config
from ipsdem.runs.sweep_stop import clear_stop, request_stop, stop_file, worker_plugin

__all__ = ["CaseResult", "SweepError", "SweepInterrupted", "expand", "local_cluster",
           "make_cases", "outcome_table", "parse_vary", "plan_case", "run_case", "run_sweep",
           "sweep_command"]


class SweepError(RuntimeError):
    """The sweep itself cannot go on (no scheduler, bad case names)."""


class SweepInterrupted(KeyboardInterrupt):
    """The sweep was stopped (Ctrl-C) after its running cases wrote their checkpoints;
    ``outcomes`` holds every case's :class:`CaseResult`."""

    def __init__(self, outcomes: list):
        super().__init__("the sweep was stopped; its running cases wrote their checkpoints")
        self.outcomes = outcomes


# --- expanding the variations ---------------------------------------------------
_SEGMENT = r"[A-Za-z_][A-Za-z0-9_-]*(?:\[-?\d+\])*"
_KEY = re.compile(rf"{_SEGMENT}(?:\.{_SEGMENT})*")
_PART = re.compile(r"([A-Za-z_][A-Za-z0-9_-]*)((?:\[-?\d+\])*)")
_BARE = re.compile(r"[A-Za-z_][A-Za-z0-9_.+-]*")
_SAFE = re.compile(r"[A-Za-z0-9._=+-]+")
MAX_NAME = 150


def _split_key(key: str) -> list[tuple[str, list[int]]]:
    """``phase[2].until.steps`` -> ``[("phase", [2]), ("until", []), ("steps", [])]``."""
    if not _KEY.fullmatch(key):
        raise ConfigError(f"--vary {key}: not a key path (dotted keys, with [index] for "
                          "phases: e.g. material.friction, phase[1].stress)")
    parts = []
    for seg in key.split("."):
        name, idx = _PART.fullmatch(seg).groups()
        parts.append((name, [int(i) for i in re.findall(r"-?\d+", idx)]))
    return parts


def _set_path(data: dict, key: str, value: Any) -> None:
    """Set ``key`` (a dotted path) in ``data``; missing tables are created."""
    parts = _split_key(key)
    node: Any = data
    where = ""
    for n, (name, indices) in enumerate(parts):
        last = n == len(parts) - 1
        if not isinstance(node, dict):
            raise ConfigError(f"--vary {key}: {where} is not a table")
        where += ("." if where else "") + name
        if not indices:
            if last:
                node[name] = value
                return
            node = node.setdefault(name, {})
            continue
        child = node.get(name)
        for j, i in enumerate(indices):
            if not isinstance(child, list):
                raise ConfigError(f"--vary {key}: the base configuration has no list {where} "
                                  f"(for [[{name}]] tables)" if j == 0 else
                                  f"--vary {key}: {where} is not a list")
            if not -len(child) <= i < len(child):
                raise ConfigError(f"--vary {key}: {where}[{i}] is out of range; the base "
                                  f"configuration has {len(child)} of them")
            if last and j == len(indices) - 1:
                child[i] = value
                return
            where += f"[{i}]"
            node, child = child, child[i]
        node = child


def _split_items(text: str) -> list[str]:
    """Split at the commas outside quotes, arrays and inline tables."""
    items, depth, quote, start, k = [], 0, None, 0, 0
    while k < len(text):
        c = text[k]
        if quote:
            if c == "\\" and quote == '"':
                k += 1
            elif c == quote:
                quote = None
        elif c in "\"'":
            quote = c
        elif c in "[{":
            depth += 1
        elif c in "]}":
            depth -= 1
        elif c == "," and depth == 0:
            items.append(text[start:k])
            start = k + 1
        k += 1
    items.append(text[start:])
    return [item.strip() for item in items]


def parse_values(key: str, text: str) -> list:
    """``"0.1,0.6"`` -> ``[0.1, 0.6]``: comma-separated TOML values.

    Numbers, booleans, quoted strings, arrays and inline tables are TOML
    values; a bare word (``load``) is taken as a string.
    """
    values = []
    for item in _split_items(text):
        try:
            values.append(tomllib.loads(f"v = {item}")["v"])
        except tomllib.TOMLDecodeError:
            if not _BARE.fullmatch(item):
                raise ConfigError(f"--vary {key}: {item!r} is not a TOML value (numbers, "
                                  "true/false, \"quoted strings\")") from None
            values.append(item)
    return values


def parse_vary(spec: str) -> tuple[str, list]:
    """``"material.friction=0.1,0.6"`` -> ``("material.friction", [0.1, 0.6])``."""
    key, sep, text = spec.partition("=")
    key = key.strip()
    if not sep or not key or not text.strip():
        raise ConfigError(f"--vary {spec}: expected KEY=V1,V2,... (e.g. material.friction=0.1,0.6)")
    _split_key(key)
    values = parse_values(key, text)
    if not values:
        raise ConfigError(f"--vary {spec}: no values")
    return key, values


def _format_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        if not math.isfinite(v):
            return repr(v)
        for p in range(17):
            s = f"{v:.{p}e}"
            if float(s) == v:
                break
        mantissa, exp = s.split("e")
        sci = f"{mantissa}e{int(exp)}"
        plain = repr(v)
        return sci if len(sci) < len(plain) else plain
    if isinstance(v, list):
        return ",".join(_format_value(x) for x in v)
    if isinstance(v, dict):
        return ",".join(f"{k}={_format_value(x)}" for k, x in v.items())
    return str(v)


def case_name(assignments: list[tuple[str, Any]]) -> str:
    """A stable, filesystem-safe name: ``material.friction=0.6__phase.2.stress=1e6``."""
    if not assignments:
        return "base"
    raw = "__".join(f"{k}={_format_value(v)}" for k, v in assignments)
    name = re.sub(r"\[(-?\d+)\]", r".\1", raw)
    name = re.sub(r"[^A-Za-z0-9._=+-]", "_", name)
    if len(name) > MAX_NAME:
        name = name[:MAX_NAME - 10] + "__" + hashlib.sha1(raw.encode()).hexdigest()[:8]
    return name


def expand(base: dict, vary: dict[str, list], base_dir: Path | None = None
           ) -> list[tuple[str, dict]]:
    """Every combination of the ``vary`` values applied to ``base``, as ``(name, data)``.

    Keys are dotted paths into the TOML tables (``phase[k]`` for the k-th
    phase).  Every case is validated with :func:`~ipsdem.model.config.parse_config`
    here; a bad one raises :class:`ConfigError` naming the case and the keys.
    """
    keys = list(vary)
    for key in keys:
        _split_key(key)
        if not isinstance(vary[key], (list, tuple)) or not vary[key]:
            raise ConfigError(f"--vary {key}: give a non-empty list of values")
    cases, seen = [], {}
    for combo in product(*(vary[k] for k in keys)):
        assignments = list(zip(keys, combo))
        name = case_name(assignments)
        if name in seen:
            seen[name] += 1
            name = f"{name}__{seen[name]}"
        seen.setdefault(name, 1)
        data = deepcopy(base)
        for key, value in assignments:
            _set_path(data, key, deepcopy(value))
        try:
            parse_config(data, base_dir=base_dir)
        except ConfigError as err:
            given = ", ".join(f"{k} = {_format_value(v)}" for k, v in assignments)
            raise ConfigError(f"sweep case {name} ({given or 'the base configuration'}): "
                              f"{err}") from None
        cases.append((name, data))
    return cases


def make_cases(base: dict, vary: dict[str, list], base_dir: Path | None = None
               ) -> list[tuple[str, Config]]:
    """:func:`expand`, with each case as a validated :class:`Config`."""
    return [(name, parse_config(data, base_dir=base_dir))
            for name, data in expand(base, vary, base_dir)]


# --- one case, on a worker -------------------------------------------------------
def _comparable(cfg: Config) -> dict:
    """A config as data, less what does not change the results (``run.threads``)."""
    data = cfg.model_dump(mode="json")
    data["run"].pop("threads", None)
    return data


def _same_config(toml_text: str, cfg: Config) -> bool:
    try:
        return _comparable(loads_config(toml_text)) == _comparable(cfg)
    except ConfigError:
        return False


def plan_case(results: str | Path, cfg: Config) -> tuple[str, str]:
    """What to do with a case whose results file is ``results``: (action, reason).

    ``"skip"``: the results file is complete and holds the same configuration;
    ``"resume"``: a readable checkpoint of the same configuration stands part
    way through the run (whatever the results file says: running, interrupted
    or failed); ``"run"``: anything else, from the start, replacing the stale
    results and checkpoint.
    """
    from ipsdem import __version__

    results = Path(results)
    # the two attributes only, through io (None where missing or unreadable): a plan
    # reads no data, so a file whose data is damaged is planned as before
    res = read_attrs(results, ("status", "config"))
    if res is not None and res.get("status") == "complete":
        if _same_config(res.get("config", ""), cfg):
            return "skip", "already complete"
    ck = read_attrs(checkpoint_path(results), ("config", "progress", "ipsdem_version"))
    if ck is not None and _same_config(ck.get("config", ""), cfg):
        version = ck.get("ipsdem_version", "")
        try:
            progress = json.loads(ck.get("progress", ""))["progress"]
            phase, step = int(progress["phase"]), progress.get("phase_steps", 0)
        except (ValueError, KeyError, TypeError):
            progress = None
        if version.split(".")[:2] != __version__.split(".")[:2]:
            return "run", f"checkpoint of ipsdem {version} cannot be resumed"
        if progress is not None and phase < len(cfg.phase):
            return "resume", f"from checkpoint (phase {phase + 1}/{len(cfg.phase)}, " \
                             f"step {step} of the phase)"
    if res is None and not results.exists():
        return "run", "new"
    if res is None:
        return "run", "unreadable results replaced"
    if res.get("status") == "complete":
        return "run", "complete for another configuration; replaced"
    return "run", f"{res.get('status', 'unknown')} without a usable checkpoint; restarted"


def _to_client(topic: str | None, name: str):
    """A function that sends the sweep's client a message about case ``name`` from this
    worker (None: no progress wanted, or not on a worker)."""
    if topic is None:
        return None
    try:
        from distributed import get_worker

        worker = get_worker()
    except Exception:  # noqa: BLE001 - not on a worker
        return None
    return lambda **msg: worker.log_event(topic, {"case": name} | msg)


def _announce(topic: str | None, name: str, end: bool = False) -> None:
    """Tell the sweep's client that a case started (or ended) on this worker."""
    send = _to_client(topic, name)
    if send is None:
        return
    try:
        send(end=end)
    except Exception:  # noqa: BLE001 - an old scheduler: progress only
        pass


def _reporter(topic: str | None, name: str):
    """Where the case's run stands, sent to the sweep's client every so often (None: not
    on a worker, or no progress wanted)."""
    send = _to_client(topic, name)
    return None if send is None else (lambda where: send(where=where))


def _error_message(err: BaseException, results: Path) -> str:
    from ipsdem.engine.stepping import BlowUpError

    if isinstance(err, (ConfigError, ResultsError)):
        return str(err)
    if isinstance(err, BlowUpError):
        from ipsdem.io.checkpoint import what_is_kept

        return f"{err} ({what_is_kept(results, names_only=True)})"
    return f"{type(err).__name__}: {err}"


def _complete_line(results: Path) -> str:
    """The last sample of a complete results file, in the words of a run's summary."""
    try:  # the last sample of each column through io, not the whole series
        last = read_info(results).last
        return (f"complete: {int(last['step'])} steps, model time {last['time']:.6g} s, "
                f"porosity {100 * last['porosity']:.3f} %, "
                f"wall stress {last['wall_stress']:.6g} Pa")
    except Exception:  # noqa: BLE001 - only words for the table
        return "complete"


#: the status of a case stopped by the sweep's stop request (it resumes when run again)
INTERRUPTED = "interrupted"


def run_case(name: str, config_toml: str, results: str, topic: str | None = None,
             stop: str | None = None) -> dict:
    """Run (skip, resume or start) one case; never raises: failures come back as data.

    Once the file ``stop`` exists the run writes its checkpoint and stops (status
    ``"interrupted"``); a case asked to stop before it starts does not start."""
    import numba

    t0 = time.perf_counter()
    results = Path(results)
    _announce(topic, name)
    out = {"name": name, "action": "run", "status": "failed", "detail": "", "error": None,
           "seconds": 0.0}
    try:
        numba.set_num_threads(1)
        cfg = loads_config(config_toml)
        action, reason = plan_case(results, cfg)
        out["action"] = action
        if action == "skip":
            out["status"], out["detail"] = "complete", _complete_line(results)
        elif stop is not None and Path(stop).exists():
            out["action"], out["status"] = "none", INTERRUPTED
            out["detail"] = "not started: the sweep was asked to stop"
        elif action == "resume":
            from ipsdem.runs.simulation import resume

            summary = resume(results, progress=False, stop_file=stop,
                             report=_reporter(topic, name))
            out["status"], out["detail"] = summary.status, f"resumed {reason}; {summary.line()}"
        else:
            from ipsdem.runs.simulation import Simulation

            checkpoint_path(results).unlink(missing_ok=True)
            summary = Simulation(cfg).run(results=results, progress=False, stop_file=stop,
                                          report=_reporter(topic, name))
            out["status"], out["detail"] = summary.status, summary.line()
    except Exception as err:  # noqa: BLE001 - one failed case must not stop the sweep
        from ipsdem.runs.simulation import Interrupted

        if isinstance(err, Interrupted):
            out["status"], out["detail"] = INTERRUPTED, f"checkpointed at step {_step(results)}"
        else:
            out["status"], out["error"] = "failed", _error_message(err, results)
    out["seconds"] = time.perf_counter() - t0
    _announce(topic, name, end=True)
    return out


#: the status of a case whose dependency did not complete
NOT_RUN = "not run"


def _step(results: Path) -> str:
    """The step of a run's checkpoint, for the table ('?' where it cannot be read)."""
    import h5py

    try:
        with h5py.File(checkpoint_path(results), "r", locking=False) as h5:
            return f"{int(h5.attrs['step']):,}"
    except Exception:  # noqa: BLE001 - only words for the table
        return "?"


def run_case_after(name: str, config_toml: str, results: str, topic: str | None,
                   stop: str | None, *dependencies: dict) -> dict:
    """:func:`run_case`, once the cases this one depends on have finished
    (``dependencies``: their outcomes, which dask hands over when they are done); not run
    where one of them did not complete (its results are this one's input)."""
    for dep in dependencies:
        if dep.get("status") == INTERRUPTED:
            return {"name": name, "action": "none", "status": INTERRUPTED,
                    "detail": "not started: the sweep was asked to stop", "error": None,
                    "seconds": 0.0}
        if dep.get("status") != "complete":
            why = dep.get("error") or dep.get("status")
            return {"name": name, "action": "none", "status": NOT_RUN, "detail": "",
                    "error": f"its dependency {dep.get('name')} did not complete ({why})",
                    "seconds": 0.0}
    return run_case(name, config_toml, results, topic, stop)


def _as_names(deps) -> tuple[str, ...]:
    """One dependency's name, or several, as a tuple."""
    return (deps,) if isinstance(deps, str) else tuple(deps)


def dependency_order(names: list[str], depends_on: dict) -> list[str]:
    """``names`` with every case after the cases it depends on (``depends_on``: a name, or
    a list of names, for each case that has any; otherwise in the given order); a
    SweepError for a dependency that is not a case of the sweep, or a cycle."""
    known = set(names)
    deps = {name: _as_names(d) for name, d in depends_on.items()}
    for name, these in deps.items():
        if name not in known:
            raise SweepError(f"depends_on names {name!r}, which is not a case of the sweep")
        for dep in these:
            if dep not in known:
                raise SweepError(f"case {name!r} depends on {dep!r}, which is not a case of "
                                 "the sweep")
    order, placed = [], set()
    while len(order) < len(names):
        ready = [n for n in names if n not in placed
                 and all(d in placed for d in deps.get(n, ()))]
        if not ready:
            rest = sorted(known - placed)
            raise SweepError(f"the dependencies of {', '.join(rest)} form a cycle")
        order += ready
        placed.update(ready)
    return order


# --- the sweep -------------------------------------------------------------------
@dataclass
class CaseResult:
    """The outcome of one case of a sweep."""

    name: str
    action: str  # "skip" (already complete), "resume" or "run"
    status: str  # "complete", "failed", "interrupted" (stopped after a checkpoint) or
    # "not run" (its dependency did not complete)
    results: Path
    detail: str = ""  # the run's summary line
    error: str | None = None  # why it failed
    seconds: float = 0.0

    @property
    def ok(self) -> bool:
        return self.status == "complete"


def _sweep_config(cfg: Config) -> Config:
    """The case's config as run: one compiled-kernel thread per task."""
    return cfg.with_threads(1)


def local_cluster(workers: int | None = None, threads_per_worker: int = 1):
    """A dask LocalCluster for sweeps: ``workers`` processes (default one per core) on
    127.0.0.1, no dashboard; its scheduler's small HTTP server (health checks)
    listens on a free loopback port, so nothing listens beyond 127.0.0.1."""
    from distributed import LocalCluster

    return LocalCluster(n_workers=workers or os.cpu_count() or 1,
                        threads_per_worker=threads_per_worker, processes=True,
                        host="127.0.0.1", dashboard_address=None,
                        scheduler_kwargs={"dashboard_address": "127.0.0.1:0"})


def _client(scheduler, workers: int | None, threads_per_worker: int):
    """(client, things to close): a local cluster, or a connection to a scheduler."""
    from distributed import Client

    if scheduler is not None and hasattr(scheduler, "submit"):
        return scheduler, []  # a Client: the caller owns it
    if scheduler is not None:
        address = getattr(scheduler, "scheduler_address", scheduler)
        try:
            client = Client(address, set_as_default=False, timeout="20s")
        except (OSError, TimeoutError) as err:
            raise SweepError(f"cannot connect to the dask scheduler at {address}: {err}") from None
        return client, [client]
    cluster = local_cluster(workers, threads_per_worker)
    try:
        client = Client(cluster, set_as_default=False)
    except BaseException:
        cluster.close()
        raise
    return client, [client, cluster]


def run_sweep(cases: list[tuple[str, Config]], out_dir: str | Path, scheduler=None,
              workers: int | None = None, threads_per_worker: int = 1,
              progress: bool = True,
              depends_on: dict | None = None) -> list[CaseResult]:
    """Run every case as a task on dask.distributed; return their outcomes.

    ``depends_on`` maps a case to the case (a name) or cases (a list) whose results it
    starts from (``[sample] source = "checkpoint"``): dask runs it once those have
    finished, and not at all (status ``"not run"``) where one did not complete; the
    others run as soon as a worker is free.  A case name may hold folders
    (``"seed1/creep"``: ``out_dir/seed1/creep.h5``), each part a safe file name.

    ``scheduler``: None starts a local cluster (``workers`` processes, default
    one per core, on 127.0.0.1, no dashboard) for the sweep; an address
    (``"tcp://host:port"``), a cluster object or a :class:`distributed.Client`
    uses that cluster instead.  Case ``NAME`` writes ``out_dir/NAME.toml``,
    ``out_dir/NAME.h5`` and its checkpoint; see :func:`plan_case` for how a
    re-run skips, resumes or restarts each.  A failed case is reported in its
    :class:`CaseResult` and does not stop the others.
    """
    from distributed import as_completed
    from tqdm import tqdm

    names = [name for name, _ in cases]
    for name in names:
        parts = name.split("/")
        if len(name) > 200 or not all(_SAFE.fullmatch(part) and part not in (".", "..")
                                      for part in parts):
            raise SweepError(f"case name {name!r} is not a safe file name")
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise SweepError(f"case names repeat: {', '.join(dup)}")
    depends_on = {name: _as_names(d) for name, d in (depends_on or {}).items()}
    order = dependency_order(names, depends_on)
    out_dir = Path(out_dir).resolve()
    out_dir.mkdir(parents=True, exist_ok=True)
    jobs = []
    for name, cfg in cases:
        text = _sweep_config(cfg).to_toml()
        toml_path = out_dir / f"{name}.toml"
        toml_path.parent.mkdir(parents=True, exist_ok=True)
        if not toml_path.exists() or toml_path.read_text() != text:
            toml_path.write_text(text)
        jobs.append((name, text, str(out_dir / f"{name}.h5")))

    outcomes: dict[str, CaseResult] = {}
    if not jobs:
        return []
    client, owned = _client(scheduler, workers, threads_per_worker)
    lock = threading.Lock()
    started: set[str] = set()
    ended: set[str] = set()  # by the workers' word, before the result arrives
    finished: set[str] = set()
    failed = 0
    bar = tqdm(total=len(jobs), desc="sweep", unit="run", disable=not progress,
               dynamic_ncols=True, file=sys.stderr)

    where: dict[str, str] = {}  # where each running case stands, by its own word

    def show(refresh=True):
        running = started - ended - finished
        text = f"running={len(running)} failed={failed}"
        stands = [f"{name}: {where[name]}" for name in sorted(running) if name in where]
        bar.set_postfix_str("; ".join([text] + stands), refresh=refresh)

    def on_start(event):
        msg = event[1] if isinstance(event, tuple) else event
        if not isinstance(msg, dict):
            return
        with lock:
            if "where" in msg:
                w = msg["where"]
                where[msg.get("case")] = (f"{w.get('phase')} {100 * w.get('porosity', 0):.2f} %"
                                          f" (step {w.get('step', 0):,})")
            else:
                (ended if msg.get("end") else started).add(msg.get("case"))
            show()

    topic = f"ipsdem-sweep-{uuid.uuid4().hex}"
    stop = str(stop_file(out_dir))
    futures = {}

    def outcome(fut, name: str, path: str) -> CaseResult:
        try:
            r = fut.result()
            return CaseResult(name=name, action=r["action"], status=r["status"],
                              results=Path(path), detail=r["detail"], error=r["error"],
                              seconds=r["seconds"])
        except Exception as err:  # noqa: BLE001 - e.g. the worker died (KilledWorker)
            failed_deps = [outcomes[d] for d in depends_on.get(name, ())
                           if d in outcomes and not outcomes[d].ok]
            dep = failed_deps[0] if failed_deps else None
            if dep is not None:  # the error is its dependency's
                return CaseResult(name=name, action="none", status=NOT_RUN,
                                  results=Path(path),
                                  error=f"its dependency {dep.name} did not complete "
                                        f"({dep.error or dep.status})")
            return CaseResult(name=name, action="run", status="failed", results=Path(path),
                              error=f"{type(err).__name__}: {err}")

    def collect() -> None:
        nonlocal failed
        # by `finished`, set with the rest of a case's bookkeeping: a Ctrl-C between its
        # outcome and that leaves it to the next call, which finds its future done
        waiting = [fut for fut, (name, _) in futures.items() if name not in finished]
        for fut in as_completed(waiting, loop=client.loop):
            name, path = futures[fut]
            res = outcome(fut, name, path)
            with lock:
                outcomes[name] = res
                finished.add(name)
                if not res.ok and res.status != INTERRUPTED:
                    failed += 1
                    bar.write(f"{res.status}: {name}: {res.error}", file=sys.stderr)
                show(refresh=False)
                bar.update(1)

    def submit() -> None:
        clear_stop(out_dir)  # an earlier sweep's request must not stop this one
        if any(thing is not client for thing in owned):  # a local cluster of our own
            try:
                client.register_plugin(worker_plugin())
            except Exception:  # noqa: BLE001 - then Ctrl-C loses the runs' last minutes
                pass
        if progress:
            try:
                client.subscribe_topic(topic, on_start)
            except Exception:  # noqa: BLE001 - progress is a nicety
                pass
        by_name = {name: (text, path) for name, text, path in jobs}
        future_of = {}
        for name in order:  # a case's dependency is submitted before it
            text, path = by_name[name]
            key = f"ipsdem-case-{name.replace('/', '.')}-{uuid.uuid4().hex[:8]}"
            t = topic if progress else None
            if name in depends_on:
                fut = client.submit(run_case_after, name, text, path, t, stop,
                                    *[future_of[d] for d in depends_on[name]], key=key,
                                    pure=False)
            else:
                fut = client.submit(run_case, name, text, path, t, stop, key=key, pure=False)
            future_of[name] = fut
            futures[fut] = (name, path)
        with lock:
            show()

    stopped = False
    try:
        try:
            submit()
            collect()
        except KeyboardInterrupt:
            stopped = True
            request_stop(out_dir)
            bar.write("stopping: each running case writes its checkpoint and stops "
                      "(Ctrl-C again to stop at once, losing what they ran since their last "
                      "checkpoint)", file=sys.stderr)
            collect()
        if stopped or any(res.status == INTERRUPTED for res in outcomes.values()):
            # stopped by Ctrl-C, or by a stop file made by hand
            clear_stop(out_dir)
            raise SweepInterrupted([outcomes[name] for name in names if name in outcomes])
    except BaseException as err:
        if futures and not isinstance(err, SweepInterrupted):
            try:
                client.cancel(list(futures))
            except Exception:  # noqa: BLE001
                pass
        raise
    finally:
        bar.close()
        if progress:
            try:
                client.unsubscribe_topic(topic)
            except Exception:  # noqa: BLE001
                pass
        for thing in owned:
            try:
                thing.close()
            except Exception:  # noqa: BLE001
                pass
    return [outcomes[name] for name in names]


def outcome_table(results: list[CaseResult]) -> str:
    """The outcomes as a plain-text table: case, action, status, seconds, detail."""
    action = {"skip": "skipped", "resume": "resumed", "run": "ran", "none": "-"}
    rows = [("case", "action", "status", "seconds", "detail")]
    for r in results:
        detail = r.error if r.error else r.detail
        detail = " ".join(detail.split())  # one line
        rows.append((r.name, action.get(r.action, r.action), r.status, f"{r.seconds:.1f}",
                     detail))
    widths = [max(len(row[k]) for row in rows) for k in range(4)]
    lines = ["  ".join(cell.ljust(w) for cell, w in zip(row[:4], widths)) + "  " + row[4]
             for row in rows]
    n_ok = sum(r.ok for r in results)
    n_skipped = sum(r.status == NOT_RUN for r in results)
    n_stopped = sum(r.status == INTERRUPTED for r in results)
    n_failed = len(results) - n_ok - n_skipped - n_stopped
    lines.append(f"{n_ok} of {len(results)} cases complete"
                 + (f", {n_stopped} stopped (run the sweep again to continue them)"
                    if n_stopped else "")
                 + (f", {n_failed} failed" if n_failed else "")
                 + (f", {n_skipped} not run (their dependency did not complete)"
                    if n_skipped else ""))
    return "\n".join(line.rstrip() for line in lines)


# --- the command -----------------------------------------------------------------
@click.command("sweep")
@click.argument("base", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.option("--vary", "vary", multiple=True, required=True, metavar="KEY=V1,V2,...",
              help="A key of BASE (dotted path, [k] for the k-th phase, e.g. material.friction "
                   "or phase[1].stress) and its values (TOML: numbers, true/false, quoted "
                   "strings). Repeat for more keys; every combination is run.")
@click.option("-o", "--output", "out_dir", required=True,
              type=click.Path(file_okay=False, path_type=Path),
              help="Folder for the cases' configs (NAME.toml), results (NAME.h5) and "
                   "checkpoints. Running the same sweep into it again skips complete cases "
                   "and resumes interrupted ones.")
@click.option("--scheduler", default=None, metavar="ADDRESS",
              help="Use the dask scheduler at ADDRESS (tcp://host:port, e.g. one started by "
                   "dask-jobqueue; its workers must see the output folder) instead of a local "
                   "cluster.")
@click.option("--workers", type=click.IntRange(min=1), default=None,
              help="Worker processes of the local cluster (one run each). Default: one per "
                   "core.")
@click.option("-q", "--quiet", is_flag=True,
              help="No progress bar; the outcome table is still printed.")
def sweep_command(base: Path, vary: tuple[str, ...], out_dir: Path, scheduler: str | None,
                  workers: int | None, quiet: bool) -> None:
    """Run BASE once for each combination of the --vary values, in parallel (dask).

    Every case is validated before any runs. Prints a table of the outcomes;
    the exit status is 1 if any case failed (the others still run). Ctrl-C (or a file
    OUTPUT/STOP) stops the sweep: each running case writes its checkpoint and stops, and
    the same command continues it.
    """
    if scheduler is not None and workers is not None:
        raise click.UsageError("--workers sizes the local cluster; it does not apply with "
                               "--scheduler")
    try:
        data = tomllib.loads(base.read_text())
    except (OSError, tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise click.ClickException(f"{base}: configuration is not valid TOML: {err}") from None
    try:
        varied: dict[str, list] = {}
        for spec in vary:
            key, values = parse_vary(spec)
            if key in varied:
                raise ConfigError(f"--vary {key}: given twice; list all its values in one --vary")
            varied[key] = values
        cases = make_cases(data, varied, base_dir=base.parent.resolve())
    except ConfigError as err:
        raise click.ClickException(f"{base}: {err}") from None
    if not quiet:
        click.echo(f"{len(cases)} case{'s' if len(cases) != 1 else ''} -> {out_dir}", err=True)
    try:
        results = run_sweep(cases, out_dir, scheduler=scheduler, workers=workers,
                            progress=not quiet)
    except (SweepError, ResultsError, OSError) as err:
        raise click.ClickException(str(err)) from None
    except SweepInterrupted as stopped:
        click.echo(outcome_table(stopped.outcomes))
        click.echo(f"stopped; run the same command again to continue the sweep in {out_dir} "
                   "(complete cases are skipped, the others resume from their checkpoints)",
                   err=True)
        sys.exit(130)
    except KeyboardInterrupt:
        click.echo(f"interrupted; run the same command again to continue the sweep in "
                   f"{out_dir} (complete cases are skipped, the others resume from their "
                   "checkpoints)", err=True)
        sys.exit(130)
    click.echo(outcome_table(results))
    n_failed = sum(not r.ok for r in results)
    if n_failed:
        raise click.ClickException(f"{n_failed} of {len(results)} cases failed")
