"""Command-line interface: ``ipsdem run``, ``ipsdem demo``, ``ipsdem example``."""

from __future__ import annotations

import sys
from importlib import resources
from pathlib import Path

import click

from ipsdem import __version__
from ipsdem.config import ConfigError, load_config, loads_config
from ipsdem.io.results import ResultsError
from ipsdem.state import BlowUpError

EXAMPLES = ("lattice", "cylinder")


def example_text(name: str) -> str:
    return resources.files("ipsdem").joinpath("examples", f"{name}.toml").read_text()


def _run(cfg, output: Path, quiet: bool) -> None:
    from ipsdem.simulation import Simulation

    try:
        sim = Simulation(cfg)
        summary = sim.run(results=output, progress=not quiet)
    except (ConfigError, ResultsError) as err:
        raise click.ClickException(str(err)) from None
    except BlowUpError as err:
        raise click.ClickException(f"{err} (results so far are in {output})") from None
    except KeyboardInterrupt:
        click.echo(f"interrupted; results so far are in {output}", err=True)
        sys.exit(130)
    click.echo(summary.line())
    click.echo(f"results: {output}")


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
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
def run(config: Path, output: Path | None, quiet: bool, threads: int | None) -> None:
    """Run the simulation described by CONFIG and write its results."""
    try:
        cfg = load_config(config)
    except ConfigError as err:
        raise click.ClickException(f"{config}: {err}") from None
    if threads is not None:
        cfg = cfg.model_copy(update={"run": cfg.run.model_copy(update={"threads": threads})})
    _run(cfg, output or config.with_suffix(".h5"), quiet)


@main.command()
@click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=Path),
              default=Path("demo.h5"), show_default=True, help="Results file (HDF5).")
@click.option("-q", "--quiet", is_flag=True, help="No progress bar.")
def demo(output: Path, quiet: bool) -> None:
    """Run the built-in small default case (the 'lattice' example)."""
    _run(loads_config(example_text("lattice")), output, quiet)


@main.command()
@click.argument("name", type=click.Choice(EXAMPLES))
def example(name: str) -> None:
    """Print the example configuration NAME (TOML) to standard output."""
    click.echo(example_text(name), nl=False)


@main.command()
@click.argument("config", type=click.Path(exists=True, dir_okay=False, path_type=Path))
def check(config: Path) -> None:
    """Validate CONFIG without running it; print the full configuration with defaults."""
    try:
        cfg = load_config(config)
    except ConfigError as err:
        raise click.ClickException(f"{config}: {err}") from None
    click.echo(cfg.to_toml(), nl=False)


if __name__ == "__main__":  # pragma: no cover
    main()
