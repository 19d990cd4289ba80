"""The paper's sets A-E as presets: valid configs, and each set run end to end in small."""

import json

import numpy as np
import pytest
from click.testing import CliRunner

import ipsdem
from ipsdem.cli import main
from ipsdem.experiments import SETS, plan
from ipsdem.experiments.paper import run_set
from ipsdem.model.config import load_config
from ipsdem.plotting.figures import FIGURES

# spheres per run for the end-to-end runs: as few as each geometry allows
TINY = {"A": 300, "B": 60, "C": 60, "D": 60, "E": 200}


@pytest.mark.parametrize("quick", [False, True], ids=["full", "quick"])
@pytest.mark.parametrize("key", sorted(SETS))
def test_configs_only_writes_valid_configs(tmp_path, key, quick):
    args = ["paper", key, "--configs-only", "-o", str(tmp_path)] + (["--quick"] if quick else [])
    result = CliRunner().invoke(main, args)
    assert result.exit_code == 0, result.output
    assert ("quick" in result.output) == quick
    paths = sorted((tmp_path / "configs").glob("*.toml"))
    assert len(paths) == len(plan(key, quick).runs) >= 1
    for path in paths:
        cfg = load_config(path)  # each one runs as it is with `ipsdem run`
        assert cfg.phase[-1].pressure_solution or cfg.phase[-1].kind == "load"


def test_the_papers_values_have_one_source():
    """The summaries, the analysis defaults, the figures and the presets read the paper's
    values from ipsdem.experiments.paper_values."""
    from ipsdem.analysis import fits, statistics
    from ipsdem.experiments import paper_values as pv
    from ipsdem.experiments import summary
    from ipsdem.plotting import figures

    assert summary.PAPER is pv.PAPER and figures.PAPER is pv.PAPER
    assert summary.SET_A_REAL is pv.SET_A_REAL
    assert fits.FIT_POROSITY == pv.PAPER["B"]["porosity"] == pv.PAPER["C"]["porosity"]
    assert fits.FRICTION_POROSITIES is pv.FRICTION_POROSITIES
    assert statistics.PDF_POROSITIES is pv.PDF_POROSITIES
    assert statistics.REFERENCE_POROSITY is pv.REFERENCE_POROSITY
    assert plan("A").real == pv.SET_A_REAL
    assert plan("A").runs[0].config["pressure_solution"]["real"] == pv.SET_A_REAL
    for key in "ABCE":  # full size: to the paper's end porosity
        for run in plan(key).runs:
            assert run.config["phase"][-1]["until"]["porosity"] == pv.PAPER[key][
                "final_porosity"]
    assert "1.004 +- 0.001 at 30.5 %" in figures.CAPTIONS["fig3"]


def test_quick_presets_run_to_the_papers_porosities():
    """The quick sets end where the paper reads its numbers (B, C 30 %, D 28 %, E 25 %,
    A 30 %), with a step limit so that every run ends; B, C and E run two samples, D
    three, each friction of D from its own sample."""
    goals = {"A": 0.30, "B": 0.30, "C": 0.30, "D": 0.28, "E": 0.25}
    for key, goal in goals.items():
        p = plan(key, quick=True)
        creeps = [r for r in p.runs if r.params.get("role") != "sample"]
        for r in creeps:
            until = r.config["phase"][-1]["until"]
            assert until["porosity"] == goal and until["steps"] > 0, r.name
        if key in "BCDE":
            n = 3 if key == "D" else 2
            assert {r.params["seed"] for r in creeps} == set(range(1, n + 1))
            assert len({r.config["run"]["seed"] for r in p.runs}) == n
            assert len({r.name for r in p.runs}) == len(p.runs)
        if key == "D":  # each sample's frictions start from that sample
            for r in creeps:
                assert r.depends_on == f"D_sample_seed={r.params['seed']}"
                assert r.config["sample"]["path"] == f"{r.depends_on}.h5"


def test_samples_are_made_without_damping_after_settling():
    """The paper turns damping off after settling: cycling and loading run undamped."""
    for key in "ABCDE":
        for r in plan(key).runs:
            for ph in r.config["phase"]:
                if ph["kind"] in ("cycle", "load"):
                    assert ph["damping"] == 0.0, (key, r.name, ph["name"])


def test_presets_put_the_contact_point_where_the_papers_code_did():
    """The paper ran granular LAMMPS: the tangential force acts at each sphere's radius."""
    for key in "ABCDE":
        for quick in (False, True):
            for r in plan(key, quick).runs:
                assert r.config["material"]["contact_point"] == "radius", (key, r.name)


def test_presets_follow_the_paper():
    """Particle numbers, stresses, radii and frictions of the paper's sets (docs/model.md 9.3)."""
    b = plan("B")
    assert {r.params["stress"] for r in b.runs} == {1e5, 1.8e5, 3.2e5, 5.6e5, 1e6}
    assert {r.params["friction"] for r in b.runs} == {0.01, 0.6}
    assert all(r.config["sample"]["count"] == 4500 for r in b.runs)
    c = plan("C")
    assert {r.params["radius"] for r in c.runs} == {0.1, 0.18, 0.32, 0.56, 1.0}
    assert all(r.config["pressure_solution"]["z"] == 1e-14 for r in c.runs)
    d = plan("D")
    creeps = [r for r in d.runs if r.depends_on]
    assert {r.params["friction"] for r in creeps} == {0.01, 0.05, 0.1, 0.2, 0.3, 0.5, 0.7, 1.0}
    assert all(r.config["sample"]["source"] == "checkpoint" for r in creeps)
    e = plan("E")
    assert {r.params["cv"] for r in e.runs} == {0.0, 0.1, 0.2, 0.3, 0.4}
    assert all(r.config["sample"]["count"] == 10000 for r in e.runs)
    a = plan("A").runs[0].config
    assert a["sample"]["count"] == 20000 and a["domain"]["radius"] == 34.127
    assert a["material"]["friction"] == 0.6 and a["walls"]["friction"] == 0.1


def test_full_size_sets_run_two_samples_of_b_and_of_es_ends_and_keep_small_files():
    """Issue's record: B two samples a setting, E two of cv 0 and 0.4 (one of the others);
    the files keep the time series and only the snapshots the analysis reads."""
    b = plan("B")
    assert len(b.runs) == 20 and {r.params["seed"] for r in b.runs} == {1, 2}
    assert len({r.name for r in b.runs}) == 20
    e = plan("E")
    per_cv = {cv: sorted(r.params["seed"] for r in e.runs if r.params["cv"] == cv)
              for cv in (0.0, 0.1, 0.2, 0.3, 0.4)}
    assert per_cv == {0.0: [1, 2], 0.1: [1], 0.2: [1], 0.3: [1], 0.4: [1, 2]}
    for key in "BCDE":
        for r in plan(key).runs:
            out = r.config["output"]
            assert out["phase_end_snapshots"] is False, r.name
            assert out.get("snapshot_porosity") == (0.05 if key == "E" else None), r.name
    assert plan("A").runs[0].config["output"]["phase_end_snapshots"] is True
    for key in "ABCDE":  # the quick sets keep every snapshot, for the figures of a run
        for r in plan(key, quick=True).runs:
            assert r.config["output"]["snapshot_porosity"] == 0.005


def test_a_sets_manifest_keeps_each_runs_wall_time_when_run_again(tmp_path):
    """A run's wall time comes from its results file; a run found complete without one
    keeps the earlier manifest's figure, not the seconds it took to skip it."""
    from types import SimpleNamespace

    import h5py

    from ipsdem.experiments.paper import _entry, _recorded, _wall
    from ipsdem.runs.sweep import CaseResult

    run = SimpleNamespace(name="r", params={"seed": 1})
    path = tmp_path / "r.h5"
    with h5py.File(path, "w") as h5:
        h5.create_dataset("timeseries/step", data=[0, 100, 250])
        h5.attrs["wall_seconds"] = 123.5
    skip = CaseResult(name="r", action="skip", status="complete", results=path, seconds=0.01)
    assert _recorded(path) == (250, 123.5)
    line = _entry(run, tmp_path, "complete", None, _wall(skip, 99.0))
    assert (line["wall_seconds"], line["steps"], line["results"]) == (123.5, 250, "r.h5")
    with h5py.File(path, "w") as h5:
        h5.create_dataset("timeseries/step", data=[0, 100, 250])
        h5.attrs["status"] = "complete"
    assert _recorded(path) == (250, None)
    assert _entry(run, tmp_path, "complete", None, _wall(skip, 99.0))["wall_seconds"] == 99.0
    ran = CaseResult(name="r", action="run", status="complete", results=path, seconds=42.0)
    assert _entry(run, tmp_path, "complete", None, _wall(ran, 99.0))["wall_seconds"] == 42.0
    assert _recorded(tmp_path / "missing.h5") == (None, None)


def test_an_unfinished_sets_provisional_manifest_lists_its_complete_runs(tmp_path):
    """Only the runs whose results file is complete; the planned count beside them."""
    import h5py

    from ipsdem.experiments.paper import provisional_manifest

    p = plan("B", quick=True)
    done, running = p.runs[0], p.runs[1]
    for r, status in ((done, "complete"), (running, "running")):
        with h5py.File(tmp_path / f"{r.name}.h5", "w") as h5:
            h5.create_dataset("timeseries/step", data=[0, 500])
            h5.attrs.update(status=status, wall_seconds=7.0)
    m = provisional_manifest(p, tmp_path)
    assert [e["name"] for e in m["runs"]] == [done.name]
    assert m["runs"][0]["params"] == done.params
    assert (m["runs"][0]["status"], m["runs"][0]["steps"], m["runs"][0]["wall_seconds"]) \
        == ("complete", 500, 7.0)
    assert m["provisional"] == {"complete": 1, "planned": len(p.runs)}
    assert (m["set"], m["quick"]) == ("B", True)
    assert not (tmp_path / "manifest.json").exists()


def shrink(p, count):
    """The quick plan with fewer spheres, one sample of each setting and a short creep."""
    p.runs = [run for run in p.runs if run.params.get("seed", 1) == 1]
    for run in p.runs:
        cfg = run.config
        if cfg["sample"]["source"] == "random":
            full = cfg["sample"]["count"]
            cfg["sample"]["count"] = count
            dom = cfg["domain"]
            if dom["lateral"] == "periodic":
                dom["size"] = [s * (count / full) ** (1 / 3) for s in dom["size"]]
            else:  # a narrow cylinder: insert less densely
                dom["radius"] *= (count / full) ** 0.5
                cfg["sample"]["solid_fraction"] = 0.15
        for ph in cfg["phase"]:
            if ph["kind"] == "cycle":
                ph["max_cycles"] = 1
            if ph.get("pressure_solution"):
                ph["until"] = {"strain": 0.03, "steps": 300000}
    return p


@pytest.mark.slow
@pytest.mark.parametrize("key", sorted(SETS))
def test_each_set_runs_end_to_end_in_small(tmp_path, key):
    p = shrink(plan(key, quick=True), TINY[key])
    manifest = run_set(p, tmp_path, workers=2, progress=False)
    assert all(r["status"] == "complete" for r in manifest["runs"]), manifest["runs"]
    from ipsdem.experiments.paper import _analyse

    report = _analyse(tmp_path)
    assert report == tmp_path / "report.html"
    page = report.read_text()
    assert page.count("data:image/png;base64") == len(FIGURES[key])
    assert {p.stem for p in (tmp_path / "figures").glob("*.png")} == set(FIGURES[key])
    assert json.loads((tmp_path / "manifest.json").read_text())["set"] == key
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["set"] == key and summary["numbers"]
    for n in summary["numbers"]:  # a number, or a note that says why not
        assert n["value"] is not None or n["note"]
    slowing = []
    for r in manifest["runs"]:
        if r["params"].get("role") == "sample":
            continue
        res = ipsdem.read_results(tmp_path / r["results"])
        creep = res["z_model"] > 0
        strain, tstar = res["axial_strain"][creep], res["time_star"][creep]
        third = len(strain) // 3
        # mean rate* over the first and the last third of the creep (tiny samples are
        # noisy at the scale of a sample interval): compaction, slowing as it goes
        first = (strain[third] - strain[0]) / (tstar[third] - tstar[0])
        last = (strain[-1] - strain[-third]) / (tstar[-1] - tstar[-third])
        assert first > 0 and last > 0, (first, last)
        slowing.append(np.log(last / first))
        assert res["porosity"][creep][-1] < res["porosity"][creep][0]
    # compaction slows as porosity falls, across the set (a single tiny run can be
    # dominated by one rearrangement)
    assert np.mean(slowing) < 0, slowing
