"""The paper's numbers, in one place (van den Ende et al. 2018; docs/model.md 12).

Everything in ipsdem that compares with the paper, or reads a number where the paper
reads it, takes the number from here: the set summaries (``experiments/set_a.py`` to
``set_e.py``), the defaults of :mod:`ipsdem.analysis.fits` and
:mod:`ipsdem.analysis.statistics`, the presets' end porosities and set A's real
material (:mod:`ipsdem.experiments.presets`) and the figures' captions
(:mod:`ipsdem.plotting.figures`).  The module imports nothing from ipsdem, so any
layer may read it.
"""

from __future__ import annotations

#: Porosity at which the paper fits the stress and grain-size exponents (sets B, C).
FIT_POROSITY = 0.305
#: Porosities of the paper's friction comparison, set D (Figure 5b, 34 down to 28 %).
FRICTION_POROSITIES = (0.34, 0.33, 0.32, 0.31, 0.30, 0.29, 0.28)
#: The porosities of the paper's particle stress distributions (Figure 7, every 5 %).
PDF_POROSITIES = (0.35, 0.30, 0.25, 0.20)
#: Porosity of the reference stress s_ref (docs/model.md 8.3).
REFERENCE_POROSITY = 0.35
#: Set A's real material: r_min stands for 31.5 um of wet halite at 40 C (docs/model.md 7.1, 9;
#: the paper's Table 1).
SET_A_REAL = {"radius": 31.5e-6, "temperature": 313.15, "material": "halite"}

#: The paper's results (docs/model.md 12) that the summaries compare with, by set.
#: A: porosity at the start of pressure solution, the end porosity, the spread of the rate
#: between sister samples ((max - min) / mean) at ``sister_porosity``, and the porosity
#: range over which the Z_d end-members bracket the experiments; B: the stress exponent
#: +- its standard error at ``porosity``, the rate ratio of friction 0.01 to 0.6 ("about
#: 3x lower"); C: the grain-size exponent; D: the drop of the log10 rate from
#: ``frictions[0]`` to ``frictions[1]`` at each porosity; E: the crossover porosities of
#: the rate and of omega between the widest and narrowest size distributions, and their
#: difference.  ``final_porosity``: where the paper's runs end.
PAPER = {
    "A": {"start_porosity": 0.404, "final_porosity": 0.30, "sister_spread": 0.01,
          "sister_porosity": 0.32, "compare_range": (0.30, 0.37),
          # the six experiments: 30.73 +- 2.02 % after about 1 h, from about 43 % (paper 4)
          "experiment_porosity": 0.3073, "experiment_porosity_sd": 0.0202,
          "experiment_time": 3600.0},
    "B": {"porosity": FIT_POROSITY, "stress_exponent": 1.004, "stress_exponent_stderr": 0.001,
          "friction_ratio": 3.0, "final_porosity": 0.30},
    "C": {"porosity": FIT_POROSITY, "grain_size_exponent": -3.0, "final_porosity": 0.30},
    "D": {"log10_drop": {0.34: 0.510, 0.28: 0.472}, "frictions": (0.01, 1.0)},
    "E": {"rate_crossover": 0.32, "omega_crossover": 0.27, "crossover_shift": 0.05,
          "final_porosity": 0.20},
}

__all__ = ["FIT_POROSITY", "FRICTION_POROSITIES", "PAPER", "PDF_POROSITIES",
           "REFERENCE_POROSITY", "SET_A_REAL"]
