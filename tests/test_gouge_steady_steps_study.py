"""studies/gouge_steady_steps.py: its steps' configuration and its reading of ``a - b``
over seeds, on a synthetic table."""

import math

import pytest

from conftest import load_study
from ipsdem.analysis.friction import Steady
from ipsdem.model.config import parse_config


@pytest.fixture(scope="module")
def study():
    return load_study("gouge_steady_steps")


def _row(ab, steps=(0.40, 0.40, 0.40), mus=(0.4, 0.4, 0.4)):
    return {"steady": [{"velocity": 1.0, "friction": m, "stderr": 0.01, "samples": 10}
                       for m in mus],
            "porosity": [0.4, 0.4], "step_porosity": list(steps),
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


def test_step_porosity_is_the_mean_over_each_slides_second_half(study):
    velocity = [1.0] * 4 + [0.3] * 6 + [1.0] * 4
    porosity = [0.50, 0.50, 0.42, 0.44] + [0.1, 0.1, 0.1, 0.38, 0.39, 0.40] + [0, 0, 0.41, 0.43]
    assert study.step_porosity(porosity, velocity) == pytest.approx([0.43, 0.39, 0.42])


def test_the_slow_steps_offset_is_taken_against_both_fast_steps(study):
    table = {"seed1/ps_steps": _row(0.0, (0.34, 0.31, 0.33), (0.47, 0.50, 0.49)),
             "seed2/ps_steps": _row(0.0, (0.35, 0.33, 0.35), (0.48, 0.49, 0.48)),
             "seed1/dry_steps": _row(0.0, (0.43, 0.43, 0.43))}
    out = study.over_seeds(table)
    assert out["ps_slow_porosity"]["each"] == pytest.approx([-0.025, -0.02])
    assert out["ps_slow_porosity"]["stderr"] == pytest.approx(0.0025)
    assert out["ps_slow_friction"]["each"] == pytest.approx([0.02, 0.01])
    assert out["ps_fast_porosity_change"]["each"] == pytest.approx([-0.01, 0.0])
    assert out["ps_fast_friction_change"]["each"] == pytest.approx([0.02, 0.0])
    assert out["dry_slow_porosity"]["each"] == pytest.approx([0.0])
    # the unweighted three-step slope is the slow step's offset over ln(0.3) (derived)
    steady = [Steady(v, m, float("nan"), 10) for v, m in ((1.0, 0.47), (0.3, 0.50), (1.0, 0.49))]
    assert study.a_minus_b(steady).value == pytest.approx(0.02 / math.log(0.3))
