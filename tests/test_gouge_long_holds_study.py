"""studies/gouge_long_holds.py: its configurations (adaptive holds between fixed-Z slides)
and its reading of the holds, on a synthetic series."""

import numpy as np
import pytest

from conftest import load_study
from ipsdem.model.config import effective_phase, parse_config


@pytest.fixture(scope="module")
def study():
    return load_study("gouge_long_holds")


def test_the_holds_adapt_and_the_slides_keep_the_papers_z(study):
    cfg = parse_config(study.long_holds_config(3, True))
    assert cfg.run.seed == 3 and cfg.pressure_solution.scaling == "fixed"
    holds = [p for p in cfg.phase if p.name.startswith("hold")]
    slides = [p for p in cfg.phase if p.name.startswith("slide")]
    assert [p.until.time_star for p in holds] == list(study.HOLDS_T_STAR)
    assert len(slides) == len(holds) + 1
    for p in holds:
        assert p.shear_velocity == 0.0 and p.scaling == "adaptive" and p.pressure_solution
    for k, p in enumerate(cfg.phase):
        if p.kind == "shear" and p.shear_velocity:
            assert effective_phase(cfg, k)["scaling"] == "fixed"
    # each hold sits between two slides at the example's velocity
    names = [p.name for p in cfg.phase]
    for k, p in enumerate(holds):
        i = names.index(p.name)
        assert names[i - 1] == f"slide-{k + 1}" and names[i + 1] == f"slide-{k + 2}"
    slow = parse_config(study.long_holds_config(3, True, study.SLOW))
    assert slow.pressure_solution.adaptive.inertial_number == study.SLOW


def test_the_dry_holds_are_timed_in_model_seconds_without_pressure_solution(study):
    cfg = parse_config(study.long_holds_config(1, False))
    holds = [p for p in cfg.phase if p.name.startswith("hold")]
    assert [p.until.time for p in holds] == list(study.HOLDS_DRY)
    assert not any(p.pressure_solution or p.scaling for p in cfg.phase)


def test_summarize_fits_beta_and_the_gain_per_compaction(study):
    """Gains that grow by 0.01 a decade of hold time and by 0.02 a point of compaction."""
    t = np.array([1.0, 10.0, 100.0, 1000.0])
    rows = {}
    for seed, offset in (("1", 0.0), ("2", 0.004)):
        compaction = 0.005 * np.log10(t)  # half a point a decade
        gain = 0.05 + offset + 0.01 * np.log10(t)
        rows[seed] = [{"hold_time": float(a), "gain": float(g), "peak": float(g) + 0.4,
                       "before": 0.4, "compaction": float(c), "porosity": 0.35}
                      for a, g, c in zip(t, gain, compaction)]
    s = study.summarize(rows)
    assert s["samples"] == 2
    assert s["beta"]["value"] == pytest.approx(0.01)
    assert s["gain_per_compaction"]["value"] == pytest.approx(0.01 / 0.005)
    np.testing.assert_allclose(s["gain_mean"], 0.052 + 0.01 * np.log10(t))
    np.testing.assert_allclose(s["gain_stderr"], 0.002)
