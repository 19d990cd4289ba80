"""The paper's simulation sets A to E as runnable presets (``ipsdem paper``)."""

from ipsdem.experiments.presets import SETS, plan

__all__ = ["SETS", "plan"]
