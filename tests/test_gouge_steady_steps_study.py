"""studies/gouge_steady_steps.py: its steps' configuration and its reading of ``a - b``
over seeds, on a synthetic table."""

import math

import pytest

from conftest import load_study
from ipsdem.model.config import parse_config


@pytest.fixture(scope="module")
def study():
    return load_study("gouge_steady_steps")


def _row(ab):
    return {"steady": [], "porosity": [0.4, 0.4],
            "a_minus_b": None if ab is None else {"value": ab, "stderr": 0.01, "points": 3}}


def test_a_minus_b_over_seeds_pairs_the_difference_by_seed(study):
    table = {"seed1/dry_steps": _row(-0.02), "seed1/ps_steps": _row(-0.01),
             "seed2/dry_steps": _row(0.00), "seed2/ps_steps": _row(0.02),
             "seed3/dry_steps": _row(0.01), "seed3/ps_steps": _row(None)}
    out = study.over_seeds(table)
    assert out["dry"]["samples"] == 3 and out["ps"]["samples"] == 2
    assert out["dry"]["mean"] == pytest.approx(-0.01 / 3)
    assert out["dry"]["stderr"] == pytest.approx(math.sqrt(
        ((-0.02 + 0.01 / 3) ** 2 + (0.01 / 3) ** 2 + (0.01 + 0.01 / 3) ** 2) / 2 / 3))
    diff = out["ps_minus_dry"]
    # seed 3 has no steps with pressure solution: only seeds 1 and 2 pair
    assert diff["seeds"] == ["seed1", "seed2"] and diff["each"] == pytest.approx([0.01, 0.02])
    assert diff["mean"] == pytest.approx(0.015)
    assert diff["stderr"] == pytest.approx(0.005)


def test_one_seed_has_no_standard_error(study):
    out = study.over_seeds({"seed1/dry_steps": _row(0.003)})
    assert out["dry"]["mean"] == 0.003 and math.isnan(out["dry"]["stderr"])
    assert "ps_minus_dry" not in out


def test_the_steps_continue_the_run_in_at_three_velocities(study):
    runin = study.rate_config(8.0, 1e-3, [1.0], 2.0, 1, 1e-12)
    cfg = study.steps_config(runin, "ps_runin.h5", 1e-3, 0.3, 1.0)
    v0 = runin["phase"][-1]["shear_velocity"]
    assert [p["shear_velocity"] for p in cfg["phase"]] == pytest.approx([v0, 0.3 * v0, v0])
    assert [p["until"]["shear_strain"] for p in cfg["phase"]] == [0.5, 1.0, 1.0]
    assert cfg["sample"] == {"source": "checkpoint", "path": "ps_runin.h5"}
    parse_config(runin)
