"""Figures: the paper's Figures 2-7 from a set directory, and plots of one run.

Drawn on matplotlib's Agg canvas (no display needed); every figure is
written as PNG and PDF.
"""

from ipsdem.plotting.figures import CAPTIONS, FIGURES, make_figures
from ipsdem.plotting.run_plot import plot_run

__all__ = ["CAPTIONS", "FIGURES", "make_figures", "plot_run"]
