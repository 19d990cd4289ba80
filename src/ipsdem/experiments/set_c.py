"""Set C's numbers: the grain-size exponent of the rate per friction, and the friction ratio.

As set B's (:func:`ipsdem.experiments.set_b.exponent_numbers`), against the radius:
``rate / Z = rate* sigma / r_min^3`` (docs/model.md 7.1, derived) keeps the
``r^-3`` that the dimensionless rate* removes by construction.
"""

from __future__ import annotations

from ipsdem.experiments.common import SetData
from ipsdem.experiments.paper_values import PAPER
from ipsdem.experiments.set_b import exponent_numbers

__all__ = ["summary_c"]


def summary_c(data: SetData) -> tuple[list, dict]:
    """Set C's numbers: the grain-size exponent m of rate ~ radius^m per friction, and the
    friction ratio."""
    return exponent_numbers(data, "radius", "grain_size", PAPER["C"]["grain_size_exponent"],
                            None, "grain-size exponent m of rate ~ radius^m")
