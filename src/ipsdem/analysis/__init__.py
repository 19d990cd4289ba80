"""Analysis of results, and analytical models to plot beside them."""

from ipsdem.analysis.simple_cubic import (
    lattice_porosity,
    lattice_rate_diffusion,
    lattice_rate_interface,
    lattice_strain,
    rate_vs_porosity,
)

__all__ = [
    "lattice_porosity",
    "lattice_rate_diffusion",
    "lattice_rate_interface",
    "lattice_strain",
    "rate_vs_porosity",
]
