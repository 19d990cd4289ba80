"""``ipsdem paper A|B|C|D|E``: run one of the paper's simulation sets, then analyse it.

The set's runs are written as plain TOML configs (``DIR/configs``), run as a
sweep on dask.distributed (a run that another starts from goes first), and
listed in ``DIR/manifest.json`` with their parameters, outcome and cost;
then the summary (``summary.json``), the figures (``figures/``) and the set's HTML
report (``report.html``, the page ``ipsdem report DIR`` writes) are made.
Re-running the same command skips complete runs and resumes interrupted ones.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import click
import tomli_w

from ipsdem.experiments.presets import SETS, SetPlan, plan
from ipsdem.model.config import ConfigError, drop_none, parse_config


def write_configs(p: SetPlan, out_dir: Path) -> list[Path]:
    """The set's runs as TOML files in ``out_dir/configs`` (paths relative to ``out_dir``)."""
    cdir = out_dir / "configs"
    cdir.mkdir(parents=True, exist_ok=True)
    paths = []
    for run in p.runs:
        cfg = dict(run.config)
        if cfg["sample"].get("source") == "checkpoint":  # relative to the configs folder
            cfg = {**cfg, "sample": {**cfg["sample"], "path": f"../{cfg['sample']['path']}"}}
        parse_config(cfg, base_dir=cdir)  # every preset is a valid configuration
        path = cdir / f"{run.name}.toml"
        header = (f"# ipsdem paper {p.key}{' --quick' if p.quick else ''}: {p.title}\n"
                  f"# run: {run.name}; parameters: {json.dumps(run.params)}\n")
        path.write_text(header + tomli_w.dumps(drop_none(cfg)))
        paths.append(path)
    return paths


def _recorded(results: Path, info=None) -> tuple[int | None, float | None]:
    """A results file's last step and its run's wall time over all its calls (None where
    the file, or the attribute, is missing); ``info``, its :func:`read_info` where already
    read."""
    from ipsdem.io.results import ResultsError, read_info

    if info is None:
        try:  # through io: the last step and the attribute, not the time series
            info = read_info(results)
        except ResultsError:
            return None, None
    if info.steps is None:  # no step series: as a file without it always was, unknown
        return None, None
    return info.steps, info.wall_seconds


def _earlier_walls(out_dir: Path) -> dict:
    """The wall times of an earlier manifest of the set, by run name."""
    try:
        runs = json.loads((out_dir / "manifest.json").read_text())["runs"]
        return {r["name"]: r.get("wall_seconds") for r in runs}
    except (OSError, ValueError, KeyError, TypeError):
        return {}


def _wall(res, earlier: float | None) -> float:
    """A run's wall time where its results file recorded none: an earlier manifest's
    where this call only found it complete, else this call's."""
    if res is None:
        return 0.0
    if res.action == "skip" and earlier:
        return float(earlier)
    return res.seconds


def _entry(r, out_dir: Path, status: str, error, wall: float, info=None) -> dict:
    """One run's line of the manifest; its wall time over all its calls is the one its
    results file recorded, else ``wall`` (``info``: the file's, where already read)."""
    results = out_dir / f"{r.name}.h5"
    steps, recorded = _recorded(results, info)
    return {"name": r.name, "results": results.name, "params": r.params, "status": status,
            "error": error, "wall_seconds": recorded if recorded is not None else wall,
            "steps": steps}


def set_manifest(p: SetPlan, out_dir: Path, outcomes: dict, earlier: dict) -> dict:
    """The manifest of a set whose sweep has ended: each run's parameters, outcome
    (``outcomes``: the sweep's results by name) and cost."""
    from ipsdem.runs.sweep import NOT_RUN

    runs = []
    for r in p.runs:
        res = outcomes.get(r.name)
        status = ("not run (its sample failed)" if res is None or res.status == NOT_RUN
                  else res.status)
        runs.append(_entry(r, out_dir, status, res.error if res is not None else None,
                           _wall(res, earlier.get(r.name))))
    return {"set": p.key, "quick": p.quick, "title": p.title, "runs": runs,
            "real": p.real, "written": time.strftime("%Y-%m-%d %H:%M:%S")}


def provisional_manifest(p: SetPlan, out_dir: Path) -> dict:
    """The manifest of an unfinished set, to read its numbers before it finishes: only
    the runs whose results file is complete, and ``provisional`` (how many of the set's
    runs that is).  Nothing is run or written."""
    from ipsdem.io.results import ResultsError, read_info

    runs = []
    for r in p.runs:
        try:
            info = read_info(out_dir / f"{r.name}.h5")
        except ResultsError:  # not started
            continue
        if info.status == "complete":
            runs.append(_entry(r, out_dir, info.status, None, 0.0, info))
    return {"set": p.key, "quick": p.quick, "title": p.title, "runs": runs, "real": p.real,
            "provisional": {"complete": len(runs), "planned": len(p.runs)}}


def run_set(p: SetPlan, out_dir: Path, scheduler=None, workers=None,
            progress: bool = True) -> dict:
    """Run the set's runs, each that starts from another's results once that one has
    finished (one sweep: :func:`ipsdem.runs.sweep.run_sweep` with ``depends_on``); write and
    return the manifest."""
    from ipsdem.runs.sweep import run_sweep

    out_dir.mkdir(parents=True, exist_ok=True)
    write_configs(p, out_dir)
    earlier = _earlier_walls(out_dir)
    # a dependent's config names its sample's results file, which does not exist yet:
    # parse_config checks only the text here; the run itself checks the file when it starts
    cases = [(r.name, parse_config(r.config, base_dir=out_dir)) for r in p.runs]
    depends = {r.name: r.depends_on for r in p.runs if r.depends_on is not None}
    outcomes = {res.name: res for res in run_sweep(cases, out_dir, scheduler=scheduler,
                                                   workers=workers, progress=progress,
                                                   depends_on=depends)}
    manifest = set_manifest(p, out_dir, outcomes, earlier)
    (out_dir / "manifest.json").write_text(json.dumps(manifest, indent=2))
    return manifest


@click.command("paper")
@click.argument("set_key", metavar="SET", type=click.Choice(sorted(SETS), case_sensitive=False))
@click.option("--quick", is_flag=True,
              help="The same set smaller (fewer spheres, fewer settings, two samples of "
                   "each, three for D) to the paper's end porosities: minutes.")
@click.option("-o", "--output", "out_dir", type=click.Path(file_okay=False, path_type=Path),
              default=None, help="Directory for configs, results, figures and summary "
                                 "(default: paper-SET or paper-SET-quick).")
@click.option("--configs-only", is_flag=True,
              help="Only write the set's TOML configs (to run or change by hand).")
@click.option("--scheduler", default=None,
              help="Address of an existing dask scheduler (default: a local cluster).")
@click.option("--workers", type=click.IntRange(min=1), default=None,
              help="Worker processes of the local cluster (default: one per core).")
@click.option("-q", "--quiet", is_flag=True, help="No progress bar.")
def paper_command(set_key: str, quick: bool, out_dir: Path | None, configs_only: bool,
                  scheduler: str | None, workers: int | None, quiet: bool) -> None:
    """Run one of the paper's simulation sets A-E, then its summary and figures."""
    from ipsdem.runs.sweep import SweepInterrupted

    p = plan(set_key, quick)
    out_dir = out_dir or Path(f"paper-{p.key}{'-quick' if quick else ''}")
    mode = "quick (smaller than the paper's)" if quick else "full size (the paper's)"
    try:
        if configs_only:
            paths = write_configs(p, out_dir)
            click.echo(f"{p.title}, {mode}: wrote {len(paths)} configs to {out_dir / 'configs'}")
            return
        click.echo(f"{p.title}: {len(p.runs)} runs, {mode}, into {out_dir}")
        manifest = run_set(p, out_dir, scheduler=scheduler, workers=workers,
                           progress=not quiet)
    except ConfigError as err:
        raise click.ClickException(str(err)) from None
    except KeyboardInterrupt as err:
        kept = ("the running ones wrote their checkpoints" if isinstance(err, SweepInterrupted)
                else "the running ones lost what they ran since their last checkpoint")
        click.echo(f"stopped ({kept}); run the same command again to continue the set in "
                   f"{out_dir}: complete runs are skipped, the others resume", err=True)
        sys.exit(130)
    failed = [r for r in manifest["runs"] if r["status"] != "complete"]
    report = _analyse(out_dir)
    click.echo(f"{len(manifest['runs']) - len(failed)} of {len(manifest['runs'])} runs complete "
               f"({mode}); manifest, summary and figures in {out_dir}; report: {report}")
    if failed:
        for r in failed:
            click.echo(f"  {r['name']}: {r['status']} {r['error'] or ''}", err=True)
        raise SystemExit(1)


def _analyse(out_dir: Path) -> Path:
    """Summary, figures and the HTML report of a set directory; returns the report's path."""
    from ipsdem.experiments.report import write_report

    return write_report([out_dir], out_dir / "report.html")
