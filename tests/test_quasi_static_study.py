"""The quasi-static study of studies/quasi_static.py, end to end on a small sample."""

import json
from pathlib import Path

import h5py
import numpy as np
import pytest
import tomli_w

from conftest import load_study
from ipsdem.model.config import loads_config

SMALL = """
[sample]
source = "random"
count = 300
radius = { distribution = "constant", value = 0.5 }
solid_fraction = 0.3
[domain]
lateral = "periodic"
size = [5.0, 5.0]
bottom = 0.0
[material]
friction = 0.6
[[phase]]
name = "settle"
kind = "settle"
until = { steps = 40000 }
[[phase]]
name = "load"
kind = "load"
stress = 1.0e6
damping = 0.1
until = { settled = 1e-4, steps = 40000 }
[output]
sample_every = 1000
"""


@pytest.fixture(scope="module")
def study():
    return load_study("quasi_static")


def stage_args(study, tmp_path, **settings):
    """The study's arguments for stage lists on the small sample (make config written),
    two levels and a 0.3 % window unless ``settings`` say otherwise."""
    make = tmp_path / "make.toml"
    make.write_text(SMALL)
    args = dict(out=tmp_path, make=make, levels=[0.43, 0.41], window=0.003,
                inertial_number=1e-4, ratio=10.0, fixed_z=None, sample_every=100)
    return study.argparse.Namespace(**(args | settings))


def stage_configs(study, args, seed=3):
    """Each stage's validated config and the stages it waits for, by name, in order."""
    return {name: (loads_config(tomli_w.dumps(cfg)), after)
            for name, cfg, after in study.stages(seed, args)}


def test_every_stage_is_a_valid_config_chained_to_the_one_before(study, tmp_path):
    args = stage_args(study, tmp_path, fixed_z=2e-14)
    stages = study.stages(7, args)
    names = [s[0] for s in stages]
    assert names == ["make", "to0.4300", "w0.4300_I1e-04", "w0.4300_I1e-05", "w0.4300_Z2e-14",
                     "to0.4100", "w0.4100_I1e-04", "w0.4100_I1e-05", "w0.4100_Z2e-14"]
    for name, cfg, after in stages:
        c = loads_config(tomli_w.dumps(cfg))
        if name == "make":
            assert c.run.seed == 7 and after == []
            continue
        assert Path(c.sample.path).name == f"{after[0]}.h5"
        assert c.phase[-1].stress == 1.0e6 and c.material.friction == 0.6
    window = loads_config(tomli_w.dumps(stages[3][1]))
    assert window.pressure_solution.adaptive.inertial_number == pytest.approx(1e-5)
    assert window.phase[0].until.porosity == pytest.approx(0.427)
    fixed = loads_config(tomli_w.dumps(stages[4][1]))
    assert fixed.pressure_solution.scaling == "fixed" and fixed.pressure_solution.z == 2e-14


def test_bad_arguments_name_the_option(study, capsys):
    with pytest.raises(SystemExit):
        study.main(["-o", "x", "--ratio", "0.5"])
    assert "--ratio = 0.5" in capsys.readouterr().err


def test_small_study_runs_resumes_and_tabulates(study, tmp_path, capsys):
    make = tmp_path / "make.toml"
    make.write_text(SMALL)
    argv = ["-o", str(tmp_path / "out"), "--make", str(make), "--seeds", "1", "--levels", "0.43",
            "--window", "0.002", "--workers", "1"]
    assert study.main(argv) == 0
    table = json.loads((tmp_path / "out" / "quasi_static.json").read_text())
    row = table["levels"]["0.4300"]["1"]
    for label in ("I1e-04", "I1e-05"):
        assert row[label]["rate_star"] > 0 and row[label]["steps"] > 0
    # a tenth of the inertial number: about a tenth of Z, many more steps
    assert row["I1e-05"]["steps"] > 3 * row["I1e-04"]["steps"]
    assert row["I1e-05"]["z_median"] < 0.3 * row["I1e-04"]["z_median"]
    out = capsys.readouterr().out
    assert "ratio I1e-04 / I1e-05" in out
    # a second run skips every complete stage and gives the same table
    mtime = (tmp_path / "out" / "seed1" / "make.h5").stat().st_mtime
    assert study.main(argv) == 0
    assert (tmp_path / "out" / "seed1" / "make.h5").stat().st_mtime == mtime
    assert json.loads((tmp_path / "out" / "quasi_static.json").read_text()) == table


def test_crossover_stages_settle_at_the_smaller_setting_then_run_both(study, tmp_path):
    args = stage_args(study, tmp_path, crossover=0.002, crossover_levels=[0.41])
    stages = stage_configs(study, args)
    assert [n for n in stages if n[0] in "sx"] == ["s0.4100", "x0.4100_I1e-04",
                                                    "x0.4100_I1e-05"]
    settle, after = stages["s0.4100"]
    assert after == ["to0.4100"] and Path(settle.sample.path).name == "to0.4100.h5"
    assert settle.pressure_solution.adaptive.inertial_number == pytest.approx(1e-5)
    assert settle.phase[0].until.porosity == pytest.approx(0.408)
    for label, inertial in (("I1e-04", 1e-4), ("I1e-05", 1e-5)):
        c, after = stages[f"x0.4100_{label}"]
        assert after == ["s0.4100"] and Path(c.sample.path).name == "s0.4100.h5"
        assert c.pressure_solution.adaptive.inertial_number == pytest.approx(inertial)
        assert c.phase[0].until.porosity == pytest.approx(0.405)


def test_quiet_stages_creep_on_for_a_time_star_then_run_each_setting_to_a_strain(study,
                                                                                  tmp_path):
    args = stage_args(study, tmp_path, fixed_z=2e-14, quiet=1e-7, quiet_levels=[0.43])
    stages = stage_configs(study, args)
    assert [n for n in stages if n[0] in "qu"] == ["q0.4300", "u0.4300_I1e-04",
                                                    "u0.4300_I1e-05", "u0.4300_Z2e-14"]
    quiet, after = stages["q0.4300"]
    assert after == ["to0.4300"] and quiet.phase[0].until.time_star == 1e-7
    assert quiet.phase[0].until.porosity is None
    assert quiet.pressure_solution.adaptive.inertial_number == pytest.approx(1e-4)
    for label in ("I1e-04", "I1e-05", "Z2e-14"):
        c, after = stages[f"u0.4300_{label}"]
        assert after == ["q0.4300"] and Path(c.sample.path).name == "q0.4300.h5"
        assert c.phase[0].until.strain == pytest.approx(0.003 / 0.57)
        assert c.phase[0].until.porosity is None


def test_keep_complete_runs_only_missing_windows_and_the_states_they_need(study, tmp_path):
    args = stage_args(study, tmp_path, crossover=0.002, crossover_levels=[0.41])
    todo = study.stages(3, args)
    d = tmp_path / "seed3"
    d.mkdir()
    # the state at 41 % and every plain window are there (made by hand, say): the make
    # and the creep to 43 % are not, and must not run
    for name in ["to0.4100"] + [n for n, _, _ in todo if n.startswith("w")]:
        with h5py.File(d / f"{name}.h5", "w") as h5:
            h5.attrs["status"] = "complete"
    with h5py.File(d / "s0.4100.h5", "w") as h5:
        h5.attrs["status"] = "interrupted"
    assert [n for n, _, _ in study._needed(todo, d)] == ["s0.4100", "x0.4100_I1e-04",
                                                         "x0.4100_I1e-05"]


def test_small_crossover_study_tabulates_both_designs(study, tmp_path, capsys):
    make = tmp_path / "make.toml"
    make.write_text(SMALL)
    argv = ["-o", str(tmp_path / "out"), "--make", str(make), "--seeds", "2", "--levels", "0.43",
            "--window", "0.002", "--workers", "1", "--crossover", "0.001", "--quiet", "1e-7"]
    assert study.main(argv) == 0
    table = json.loads((tmp_path / "out" / "quasi_static.json").read_text())
    for design in ("crossover", "quiet"):
        row = table[design]["levels"]["0.4300"]["2"]
        for label in ("I1e-04", "I1e-05"):
            assert row[label]["rate_star"] > 0 and row[label]["steps"] > 0
    # a quiet window creeps at the rate Z sets, so a tenth of the inertial number takes many
    # times the steps; a crossover window may instead hold a collapse of this small sample
    # (a change of rounding once gave one at I = 1e-5, at 20 times the rate*), so no such
    # bound holds for it
    row = table["quiet"]["levels"]["0.4300"]["2"]
    assert row["I1e-05"]["steps"] > 3 * row["I1e-04"]["steps"]
    # a quiet window starts below the level and runs down by about the window's width
    for label in ("I1e-04", "I1e-05"):
        start, end = table["quiet"]["levels"]["0.4300"]["2"][label]["porosity"]
        assert start < 0.43 and start - end == pytest.approx(0.002, rel=0.1)
    out = capsys.readouterr().out
    assert "crossover" in out and "(42.90-42.70 %)" in out and "both geometric mean" in out
    assert "quiet windows" in out
    with pytest.raises(SystemExit):
        study.main(argv + ["--crossover-levels", "0.41"])
    assert "--crossover-levels = [0.41]" in capsys.readouterr().err


def test_rate_after_leaves_out_a_collapse_at_the_start(study):
    # a collapse first (0.1 % of porosity in no t*), then creep at a steady rate*
    t = np.concatenate([np.zeros(5) + 1e-12 * np.arange(5), 1e-7 * np.arange(1, 41)])
    creep = 2.0e3  # strain per unit t*
    e = np.concatenate([0.0002 * np.arange(5), 0.0008 + creep * 1e-7 * np.arange(1, 41)])
    phi = 0.32 - 0.9 * e  # porosity falls with strain
    ts = {"porosity": phi, "axial_strain": e, "time_star": t}
    rate, skipped = study.rate_after(ts, 0.32 - 0.9 * 0.004, 5e-8)
    assert rate == pytest.approx(creep, rel=1e-9)
    assert skipped == pytest.approx(0.9 * (0.0008 + creep * 1e-7), rel=1e-9)
    whole, none = study.rate_after(ts, 0.32 - 0.9 * 0.004, 0.0)
    assert none == 0.0 and whole > 1.2 * creep
    with pytest.raises(ValueError, match="ends before the skip"):
        study.rate_after(ts, 0.31, 1.0)


def test_update_option_reaches_every_creep_run(study, tmp_path):
    args = stage_args(study, tmp_path, levels=[0.43], update="explicit")
    stages = stage_configs(study, args)
    creeps = [cfg for name, (cfg, _) in stages.items() if name != "make"]
    assert len(creeps) == 3
    assert all(c.pressure_solution.update == "explicit" for c in creeps)
    # by default the adaptive scaling's update, in every run of the study
    default = stage_configs(study, stage_args(study, tmp_path, levels=[0.43], fixed_z=3e-14))
    assert all(cfg.pressure_solution.update == "implicit"
               for name, (cfg, _) in default.items() if name != "make")


def test_sample_rate_setting_runs_the_target_with_the_sample_rate_bound(study, tmp_path):
    args = stage_args(study, tmp_path, levels=[0.43], sample_rate=True)
    stages = {name: cfg for name, (cfg, _) in stage_configs(study, args).items()}
    assert list(stages)[-1] == "w0.4300_I1e-04sr"
    adaptive = stages["w0.4300_I1e-04sr"].pressure_solution.adaptive
    assert adaptive.sample_rate and adaptive.inertial_number == 1e-4
    assert not stages["w0.4300_I1e-04"].pressure_solution.adaptive.sample_rate


def test_bin_rates_give_each_bins_window_mean_and_none_past_the_run(study):
    # porosity falls by 0.02 with strain at constant solid volume; rate* 1 above 37 %, 3 below
    phi = np.linspace(0.38, 0.36, 2001)
    e = (0.38 - phi) / 0.62
    mid = 0.5 * (phi[1:] + phi[:-1])  # each step's rate*, by where it lies
    t = np.concatenate([[0.0], np.cumsum(np.diff(e) / np.where(mid > 0.37, 1.0, 3.0))])
    ts = {"porosity": phi, "axial_strain": e, "time_star": t}
    got = study.bin_rates(ts, 0.38, 0.03, 0.01)
    assert got[0] == pytest.approx(1.0, rel=1e-9) and got[1] == pytest.approx(3.0, rel=1e-9)
    assert got[2] is None  # the run stops at 36 %
    # a skip moves only the first bin's start: its rate stays the bin's own
    skipped = study.bin_rates(ts, 0.38, 0.02, 0.01, skip=0.002)
    assert skipped == pytest.approx([1.0, 3.0], rel=1e-9)


def test_merge_adds_earlier_seeds_keeps_own_and_refuses_other_measures(study):
    def w(rate):
        return {"rate_star": rate, "steps": 1.0, "z_median": 1e-13, "skipped": 0.0}

    def table(rows):
        return {"levels": {"0.3800": rows}, "settings": ["I1e-04", "I1e-05"], "window": 0.005,
                "seeds": sorted(rows), "skip_time_star": 2e-7, "bins": None}

    here = table({0: {"I1e-04": w(2.0), "I1e-05": w(1.0)}, 1: {"I1e-04": None, "I1e-05": None}})
    # as written to quasi_static.json: seed keys become strings
    earlier = json.loads(json.dumps(table({0: {"I1e-04": w(9.0), "I1e-05": w(1.0)},
                                           1: {"I1e-04": w(3.0), "I1e-05": w(2.0)},
                                           7: {"I1e-04": w(4.0), "I1e-05": w(2.0)}})))
    study.merge_table(here, earlier, "earlier.json")
    rows = here["levels"]["0.3800"]
    assert rows[0]["I1e-04"]["rate_star"] == 2.0  # its own windows stay
    assert rows[1]["I1e-04"]["rate_star"] == 3.0 and rows[7]["I1e-05"]["rate_star"] == 2.0
    assert sorted(here["seeds"]) == [0, 1, 7]
    assert here["merged"] == [{"table": "earlier.json", "version": None, "seeds": [1, 7]}]
    other = dict(earlier, skip_time_star=0.0)
    with pytest.raises(ValueError, match="skip_time_star"):
        study.merge_table(here, other, "other.json")
    # a table without "update" is from before 0.4.0, whose studies ran the explicit update
    with pytest.raises(ValueError, match="update"):
        study.merge_table(dict(here, update="implicit"), earlier, "earlier.json")
