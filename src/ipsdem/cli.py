"""Command-line interface: ``ipsdem run``, ``ipsdem demo``, ``ipsdem example``."""

from __future__ import annotations

import importlib
import sys
from importlib import resources
from pathlib import Path

import click

from ipsdem import __version__

# Each command imports what it needs when it is called, so that ``ipsdem --help`` and the
# argument errors import neither numba nor h5py nor pydantic (about 0.5 s together).
EXAMPLES = ("compaction", "lattice", "cylinder", "gouge")
#: commands whose modules are imported only when the command is called: ``plot``
#: (matplotlib) and the others would add about a second to every start, ``ipsdem run`` too;
#: with the line ``ipsdem --help`` shows for each, so that the listing imports none of them
#: (a test checks that these are the commands' own short help)
LAZY_COMMANDS = {
    "paper": ("ipsdem.experiments.paper:paper_command",
              "Run one of the paper's simulation sets A-E, then its summary and figures."),
    "plot": ("ipsdem.plotting.run_plot:plot_command",
             "Plot one run: porosity against time, strain rate against porosity, sample "
             "slices."),
    "report": ("ipsdem.experiments.report:report_command",
               "Write one self-contained HTML report of set directories (from 'ipsdem "
               "paper')."),
    "sweep": ("ipsdem.runs.sweep:sweep_command",
              "Run BASE once for each combination of the --vary values, in parallel "
              "(dask)."),
}


class _LazyGroup(click.Group):
    """A command group that imports the modules of ``LAZY_COMMANDS`` on first use."""

    def list_commands(self, ctx):
        return sorted({*super().list_commands(ctx), *LAZY_COMMANDS})

    def get_command(self, ctx, name):
        if name in LAZY_COMMANDS and name not in self.commands:
            module, attr = LAZY_COMMANDS[name][0].split(":")
            self.add_command(getattr(importlib.import_module(module), attr), name)
        return super().get_command(ctx, name)

    def format_commands(self, ctx, formatter):
        """The listing of ``--help``, with the lazy commands' stored lines."""
        names = self.list_commands(ctx)
        limit = formatter.width - 6 - max(map(len, names), default=0)  # as click's own
        rows = []
        for name in names:
            if name in LAZY_COMMANDS and name not in self.commands:
                stand_in = click.Command(name, help=LAZY_COMMANDS[name][1])
                rows.append((name, stand_in.get_short_help_str(limit)))
            else:
                cmd = self.get_command(ctx, name)
                if cmd is not None and not cmd.hidden:
                    rows.append((name, cmd.get_short_help_str(limit)))
        if rows:
            with formatter.section("Commands"):
                formatter.write_dl(rows)


def example_text(name: str) -> str:
    return resources.files("ipsdem").joinpath("examples", f"{name}.toml").read_text()


def _guarded(work, output: Path):
    """Run ``work()``; turn the run's failures into clear messages and exit codes."""
    from ipsdem.engine.stepping import BlowUpError
    from ipsdem.io.checkpoint import what_is_kept
    from ipsdem.io.results import ResultsError
    from ipsdem.model.config import ConfigError
    from ipsdem.runs.simulation import Interrupted

    try:
        summary = work()
    except (ConfigError, ResultsError) as err:
        raise click.ClickException(str(err)) from None
    except BlowUpError as err:
        raise click.ClickException(f"{err}\n{what_is_kept(output)}") from None
    except Interrupted as err:
        click.echo(f"{err}".replace("RESULTS.h5", str(output)), err=True)
        sys.exit(130)
    except KeyboardInterrupt:
        click.echo(f"interrupted; results so far are in {output}", err=True)
        sys.exit(130)
    click.echo(summary.line())
    for note in summary.notes:
        click.echo(f"note: {note}")
    for warning in summary.warnings:
        click.echo(f"warning: {warning}", err=True)
    click.echo(f"results: {output}")


def _announcer(quiet: bool):
    """Where a run says that it compiles its kernels first: standard error, as the
    progress bar; nothing with ``-q``."""
    return None if quiet else (lambda line: click.echo(line, err=True))


def _run(cfg, output: Path, quiet: bool, overwrite: bool = True) -> None:
    from ipsdem.io.results import check_writable
    from ipsdem.runs.simulation import Simulation

    if output.exists() and not overwrite:
        raise click.ClickException(
            f"{output} exists; choose another -o, pass --overwrite, or continue it with "
            f"'ipsdem resume {output}'")

    def work():
        check_writable(output)  # before the sample is built and the kernels compiled
        return Simulation(cfg, announce=_announcer(quiet)).run(results=output,
                                                                progress=not quiet)

    _guarded(work, output)


@click.group(cls=_LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="ipsdem")
def main() -> None:
    """Compaction of granular aggregates by intergranular pressure solution (DEM).

    Runs are described by a TOML configuration file (see docs/config.md);
    `ipsdem example NAME` prints a complete one to start from.
    """


@main.command()
@click.argument("config", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=Path),
              default=None, help="Results file (HDF5). Default: CONFIG with suffix .h5.")
@click.option("-q", "--quiet", is_flag=True, help="No progress bar.")
@click.option("--threads", type=click.IntRange(min=1), default=None,
              help="Worker threads for the compiled kernels (overrides run.threads).")
@click.option("--overwrite", is_flag=True, help="Replace an existing results file.")
def run(config: Path, output: Path | None, quiet: bool, threads: int | None,
        overwrite: bool) -> None:
    """Run the simulation described by CONFIG and write its results.

    A checkpoint (RESULTS.checkpoint.h5) is kept beside the results; Ctrl-C
    writes one and stops, and 'ipsdem resume RESULTS' continues the run.
    """
    from ipsdem.model.config import ConfigError, load_config

    try:
        cfg = load_config(config)
    except ConfigError as err:
        raise click.ClickException(f"{config}: {err}") from None
    if threads is not None:
        cfg = cfg.with_threads(threads)
    _run(cfg, output or config.with_suffix(".h5"), quiet, overwrite)


@main.command()
@click.argument("results", type=click.Path(dir_okay=False, path_type=Path))
@click.option("-q", "--quiet", is_flag=True, help="No progress bar.")
@click.option("--threads", type=click.IntRange(min=1), default=None,
              help="Worker threads for the compiled kernels (overrides run.threads; the "
                   "results are the same for any number).")
def resume(results: Path, quiet: bool, threads: int | None) -> None:
    """Continue an interrupted or killed run from its last checkpoint.

    A finished run whose results file was lost or damaged has it rebuilt from
    its final checkpoint.
    """
    from ipsdem.runs.simulation import resume as resume_run

    _guarded(lambda: resume_run(results, progress=not quiet, threads=threads,
                                announce=_announcer(quiet)), results)


def rate_table(results_path: Path, step: float = 0.005) -> str:
    """Strain rate against porosity of the pressure-solution part of a run, as text."""
    import numpy as np

    from ipsdem import read_results
    from ipsdem.analysis import rate_at_porosity

    res = read_results(results_path)
    on = res["z_model"] > 0
    if on.sum() < 3:
        return "no pressure-solution stage: no strain rates to show"
    phi = res["porosity"][on]
    levels = np.arange(np.floor(phi[0] / step) * step, phi.min(), -step)[1:]
    units = ["model", "star"] + (["real"] if "time_real" in res.timeseries else [])
    columns = {u: rate_at_porosity(res, levels, units=u, bins=step / 2) for u in units}
    head = {"model": "rate [1/s]", "star": "rate* [-]", "real": "real rate [1/s]"}
    lines = ["porosity [%]  " + "  ".join(f"{head[u]:>15}" for u in units)]
    for k, p in enumerate(levels):
        if all(np.isnan(columns[u][k]) for u in units):
            continue
        lines.append(f"{100 * p:12.2f}  " + "  ".join(f"{columns[u][k]:15.4g}" for u in units))
    return "\n".join(lines)


@main.command()
@click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=Path),
              default=Path("demo.h5"), show_default=True, help="Results file (HDF5).")
@click.option("-q", "--quiet", is_flag=True, help="No progress bar.")
def demo(output: Path, quiet: bool) -> None:
    """Run the built-in default case: a small pressure-solution compaction.

    250 random spheres settle, are loaded to 1 MPa and creep by pressure
    solution (the 'compaction' example, about a minute); prints the strain
    rate against porosity in model, dimensionless and real (halite) units.
    """
    from ipsdem.model.config import loads_config

    _run(loads_config(example_text("compaction")), output, quiet)
    click.echo(rate_table(output))


@main.command()
@click.argument("name", type=click.Choice(EXAMPLES))
def example(name: str) -> None:
    """Print the example configuration NAME (TOML) to standard output."""
    click.echo(example_text(name), nl=False)


@main.command()
@click.argument("results", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.option("--vtk", "vtk_dir", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Write every snapshot as VTK files (particles, contacts, .pvd series) here.")
@click.option("--lammps", "lammps_file", type=click.Path(dir_okay=False, path_type=Path),
              default=None, help="Write one snapshot as a LAMMPS data file (atom_style sphere).")
@click.option("--snapshot", "snapshots", type=int, multiple=True,
              help="Snapshot index (negative counts from the end); repeat for several. "
                   "Default: all for --vtk, the last for --lammps.")
def export(results: Path, vtk_dir: Path | None, lammps_file: Path | None,
           snapshots: tuple[int, ...]) -> None:
    """Export snapshots of RESULTS for ParaView (--vtk) or LAMMPS (--lammps)."""
    from ipsdem.io.lammps import export_lammps
    from ipsdem.io.results import ResultsError
    from ipsdem.io.vtk import export_vtk
    from ipsdem.model.config import ConfigError

    if vtk_dir is None and lammps_file is None:
        raise click.UsageError("give --vtk DIR and/or --lammps FILE")
    try:
        if vtk_dir is not None:
            paths = export_vtk(results, vtk_dir, list(snapshots) or None)
            click.echo(f"wrote {len(paths)} VTK files to {vtk_dir}")
        if lammps_file is not None:
            export_lammps(results, lammps_file, snapshots[-1] if snapshots else -1)
            click.echo(f"wrote {lammps_file}")
    except (ResultsError, ConfigError, IndexError) as err:
        raise click.ClickException(str(err)) from None


@main.command()
@click.argument("config", type=click.Path(exists=True, dir_okay=False, path_type=Path))
def check(config: Path) -> None:
    """Validate CONFIG without running it; print the full configuration with defaults.

    Each phase is shown with the keys that apply to its kind, at their effective values;
    the values the run sets from the sample (time step, skin, servo gain, ...) follow as
    comments.
    """
    from ipsdem.model.config import ConfigError, load_config
    from ipsdem.runs.simulation import describe_derived, prepare

    try:
        cfg = load_config(config)
        # the sample and the geometry, as ``run`` reads them before its work
        _, _, r, box, derived = prepare(cfg)
    except ConfigError as err:
        raise click.ClickException(f"{config}: {err}") from None
    click.echo(cfg.to_effective_toml() + describe_derived(cfg, r, box, derived), nl=False)


if __name__ == "__main__":  # pragma: no cover
    main()
