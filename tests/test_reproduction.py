"""The committed reproduction record (reproduction/): its results still give its table's
numbers, and the report builds from it."""

import json
import math
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

from ipsdem.experiments.report import write_report
from ipsdem.experiments.summary import load_set, summarize

ROOT = Path(__file__).resolve().parents[1] / "reproduction"
TABLE = ROOT / "table.json"
SETS = json.loads(TABLE.read_text())["sets"] if TABLE.exists() else []


def _script(name: str):
    """One of the record's scripts (reproduction/NAME.py), imported."""
    import importlib

    sys.path.insert(0, str(ROOT))
    try:
        return importlib.import_module(name)
    finally:
        sys.path.remove(str(ROOT))


def _table():
    return _script("table")


@pytest.mark.skipif(not SETS, reason="no set in the record has a complete run yet")
@pytest.mark.parametrize("entry", SETS, ids=[s["set"] for s in SETS])
def test_the_record_gives_its_tables_numbers(entry, tmp_path):
    """A finished set's numbers from its manifest, an unfinished one's from its complete
    runs alone; a finished set's report builds."""
    # a copy: the report writes the summary and figures into the set's folder
    set_dir = Path(shutil.copytree(ROOT / entry["set"], tmp_path / entry["set"],
                                   ignore=shutil.ignore_patterns("*.checkpoint.h5")))
    # an unfinished set through the runs its table was written from, so that a run that
    # completes since (in the background) does not change the numbers checked
    manifest = _table().manifest_of(set_dir, entry["runs_used"])
    assert (manifest is not None) == entry["provisional"]
    data = load_set(set_dir, manifest)
    got = {n["key"]: n for n in summarize(set_dir, data=data, write=False)["numbers"]}
    for n in entry["numbers"]:
        value = got[n["key"]]["value"]
        if n["value"] is None:
            assert not math.isfinite(value), n["key"]
        else:
            assert value == pytest.approx(n["value"], rel=1e-9, abs=1e-12), n["key"]
        if n["stderr"] is not None:
            assert got[n["key"]]["stderr"] == pytest.approx(n["stderr"], rel=1e-9)
    if manifest is None:
        page = write_report([set_dir], tmp_path / "report.html")
        assert page.stat().st_size > 1000
    else:
        assert entry["complete"] == len(manifest["runs"]) == len(entry["runs_used"]) \
            < entry["runs"]


@pytest.mark.skipif(not (ROOT / "A" / "manifest.json").exists(), reason="set A not finished")
def test_set_as_real_times_agree_with_its_runs_real_clock():
    """Set A's real time to the experiments' porosity, from t* for the mean Z_d, is the
    time on the run's own real clock (written as it ran, from its [pressure_solution.real]);
    the low and high Z_d scale it by their ratio."""
    from ipsdem.analysis.rates import time_to_porosity
    from ipsdem.experiments.set_a import real_times_to
    from ipsdem.model.kinetics import z_from_material

    data = load_set(ROOT / "A")
    run = data.usable[0]
    times = real_times_to(data, run, 0.3073)
    assert times["mean"] == pytest.approx(time_to_porosity(run.results, 0.3073, "real"),
                                          rel=1e-9)
    z = {est: z_from_material("halite", 313.15, est) for est in times}
    assert times["low"] / times["mean"] == pytest.approx(z["mean"] / z["low"], rel=1e-12)
    assert times["low"] > times["mean"] > times["high"]


def test_the_readme_shows_the_table():
    """table.py writes README.md's table from table.json (they cannot drift apart)."""
    table = _table()
    text = (ROOT / "README.md").read_text()
    if SETS:
        assert table.markdown(json.loads(TABLE.read_text())) in text
    else:
        assert "No set has finished yet." in text


def test_tidy_keeps_the_checkpoints_that_runs_start_from(tmp_path):
    """A complete run's checkpoint goes, unless another run's sample is that checkpoint."""
    import h5py

    tidy = _script("tidy")
    d = tmp_path / "D"
    (d / "configs").mkdir(parents=True)
    (d / "configs" / "D_friction=1.toml").write_text(
        '[sample]\nsource = "checkpoint"\npath = "../D_sample.h5"\n')
    for name in ("D_sample", "D_friction=1"):
        with h5py.File(d / f"{name}.h5", "w") as h5:
            h5.create_group("timeseries")
            h5.create_group("snapshots")
            h5.attrs.update(config="", ipsdem_version="0", phase_names=["a"],
                            status="complete")
        (d / f"{name}.checkpoint.h5").write_bytes(b"")
    assert tidy.finished_checkpoints(tmp_path) == [d / "D_friction=1.checkpoint.h5"]


def _quasi_static():
    return _script("quasi_static")


QS_TABLE = ROOT / "quasi_static" / "quasi_static.json"


@pytest.mark.skipif(not QS_TABLE.exists(), reason="no quasi-static check in the record yet")
def test_the_quasi_static_check_gives_its_table():
    """The committed check runs give the quasi-static table, and README.md shows it."""
    qs = _quasi_static()
    table = json.loads(QS_TABLE.read_text())
    again = json.loads(json.dumps(qs.analyse([*qs.CHECKS, *qs.WINDOWS]),
                                  allow_nan=False))
    assert [c["check"] for c in again["checks"]] == [c["check"] for c in table["checks"]]
    for got, kept in zip(again["checks"], table["checks"]):
        assert [r["porosity"] for r in got["rows"]] == [r["porosity"] for r in kept["rows"]]
        for a, b in zip(got["rows"], kept["rows"]):
            for k, value in b.items():
                exact = value is None or isinstance(value, str)
                assert a[k] == (value if exact else pytest.approx(value, rel=1e-9)), k
        assert got.get("runs") == kept.get("runs")
    assert qs.markdown(table) in (ROOT / "README.md").read_text()


def test_the_quasi_static_check_changes_only_the_target():
    """Each check's config is its record run's with the target inertial number divided by
    the ratio, nothing else; the run compared with is the same setting's other seed."""
    import tomllib

    qs = _quasi_static()
    for key, (set_key, name, other) in qs.CHECKS.items():
        ref = tomllib.loads((ROOT / set_key / "configs" / f"{name}.toml").read_text())
        check_name, data, target = qs.check_config(set_key, name)
        assert check_name == f"{name}_I1e-05"
        assert target == pytest.approx(ref["pressure_solution"]["adaptive"]["inertial_number"]
                                       / qs.RATIO)
        data["pressure_solution"]["adaptive"]["inertial_number"] = \
            ref["pressure_solution"]["adaptive"]["inertial_number"]
        assert data == ref
        assert (ROOT / set_key / "configs" / f"{other}.toml").exists()
        theirs = tomllib.loads((ROOT / set_key / "configs" / f"{other}.toml").read_text())
        theirs["run"]["seed"] = ref["run"]["seed"]
        assert theirs == ref  # the other seed differs by its seed only


def _fake_checkpoint(path, steps, porosity, z):
    import h5py

    with h5py.File(path, "w") as h5:
        ts = h5.create_group("timeseries")
        ts.create_dataset("step", data=np.asarray(steps))
        ts.create_dataset("porosity", data=np.asarray(porosity, dtype=float))
        ts.create_dataset("z_model", data=np.asarray(z, dtype=float))


def test_a_window_from_a_kept_state_changes_the_sample_phases_target_and_z(tmp_path,
                                                                           monkeypatch):
    """The window's config is the record run's with the state as its sample, one creep
    phase to below the window, the target and the state's Z divided by the ratio."""
    import tomllib

    qs = _quasi_static()
    monkeypatch.setattr(qs, "STATES", tmp_path)
    set_key, name, levels = qs.WINDOWS["EW"]
    assert qs.window_config("EW", levels[0]) is None  # no state kept yet
    _fake_checkpoint(qs.state_path(name, 0.35), [100, 200], [0.3512, 0.3497], [2e-12, 3e-12])
    check_name, data, porosity = qs.window_config("EW", 0.35)
    qs.parse_config(data)  # a valid configuration
    assert check_name == f"{name}_at0.35_I1e-05" and porosity == 0.3497
    ref = tomllib.loads((ROOT / set_key / "configs" / f"{name}.toml").read_text())
    assert data["pressure_solution"]["z"] == pytest.approx(3e-12 / qs.RATIO)
    assert data["pressure_solution"]["adaptive"]["inertial_number"] == pytest.approx(
        ref["pressure_solution"]["adaptive"]["inertial_number"] / qs.RATIO)
    assert data["sample"] == {"source": "checkpoint", "path": str(qs.state_path(name, 0.35))}
    # a state under the record's folder is named relative to it, as the windows' configs
    # are committed
    monkeypatch.setattr(qs, "STATES", qs.OUT / "states")
    kept = qs.state_path(name, 0.35)
    assert kept.exists()  # committed with the record
    _, data, _ = qs.window_config("EW", 0.35)
    assert data["sample"]["path"] == "states/" + kept.name
    assert Path(qs.parse_config(data, base_dir=qs.OUT).sample.path) == kept
    (creep,) = data["phase"]
    assert creep["until"]["porosity"] < porosity - qs.LEAD - qs.WIDTH
    assert {k: v for k, v in creep.items() if k != "until"} == \
        {k: v for k, v in ref["phase"][-1].items() if k != "until"}
    for key in ("sample", "phase", "pressure_solution"):
        data.pop(key), ref.pop(key)
    assert data == ref


def test_states_are_kept_once_for_each_level_as_the_run_creeps(tmp_path, monkeypatch):
    import os

    qs = _quasi_static()
    set_key, name, levels = qs.WINDOWS["EW"]
    monkeypatch.setattr(qs, "HERE", tmp_path)
    monkeypatch.setattr(qs, "STATES", tmp_path / "states")
    (tmp_path / set_key).mkdir()
    ckpt = tmp_path / set_key / f"{name}.checkpoint.h5"

    looks = []

    def look(steps, porosity, z, seen):
        _fake_checkpoint(ckpt, steps, porosity, z)
        looks.append(len(looks) + 1)
        os.utime(ckpt, ns=(looks[-1], looks[-1]))  # a new stamp each time
        return qs.keep_once("EW", seen)

    seen, done = look([1], [0.40], [0.0], None)  # loading: no pressure solution yet
    assert not done and not any((tmp_path / "states").glob("*.h5"))
    seen, done = look([1, 2], [0.40, 0.36], [0.0, 1e-12], seen)  # creeping, above 35 %
    assert not done and not any((tmp_path / "states").glob("*.h5"))
    assert qs.keep_once("EW", seen) == (seen, False)  # the same checkpoint: not read again
    # below 35 and 30 % at once: kept for the nearer level, 30 %; 35 % is missed
    seen, done = look([1, 2, 3], [0.40, 0.36, 0.2995], [0.0, 1e-12, 2e-12], seen)
    assert qs.state_path(name, 0.30).exists() and not qs.state_path(name, 0.35).exists()
    assert qs.creep_state(qs.state_path(name, 0.30)) == (3, 0.2995, 2e-12) and not done
    seen, done = look([1, 2, 3, 3], [0.40, 0.36, 0.2995, 0.2990], [0, 1e-12, 2e-12, 2e-12],
                      seen)
    assert not qs.state_path(name, 0.35).exists()  # missed: not filled from further down
    seen, done = look([1, 2, 3, 4], [0.4, 0.36, 0.2995, 0.2497], [0, 1e-12, 2e-12, 3e-12],
                      seen)
    assert qs.state_path(name, 0.25).exists() and done  # no level left below
    assert qs.creep_state(qs.state_path(name, 0.30))[0] == 3  # kept states stay as kept
    assert not list((tmp_path / "states").glob(".*"))  # no copy left behind


def _creep(phi0, rate, t0, e0, n=400, drop=0.01):
    phi = np.linspace(phi0, phi0 - drop, n)
    e = e0 + (1 - (1 - phi0) / (1 - phi)) * (1 - e0)  # strain on the creep's first height
    return phi, e, t0 + (e - e0) / ((1 - e0) * rate)


def _record_and_check(drop=0.01):
    """A record with a fast start to its state at step 1000 (porosity 0.35), then rate* 50
    down ``drop``; a check from that state at rate* 45."""
    phi_a = np.linspace(0.40, 0.35, 50, endpoint=False)
    e_a = 1 - (1 - 0.40) / (1 - phi_a)
    t_a = np.linspace(0.0, 1e-3, 50, endpoint=False)
    e_s = 1 - (1 - 0.40) / (1 - 0.35)
    phi_b, e_b, t_b = _creep(0.35, 50.0, 1e-3, e_s, drop=drop)
    record = {"step": np.r_[np.arange(50) * 20, 1000 + np.arange(400) * 5],
              "porosity": np.r_[phi_a, phi_b], "axial_strain": np.r_[e_a, e_b],
              "time_star": np.r_[t_a, t_b], "z_model": np.ones(450)}
    phi_c, e_c, t_c = _creep(0.35, 45.0, 0.0, 0.0, n=3000)
    check = {"step": np.arange(3000), "porosity": phi_c, "axial_strain": e_c,
             "time_star": t_c, "z_model": np.ones(3000)}
    return record, check


def test_the_window_ratio_compares_the_records_window_with_the_checks():
    """From one state, a check that creeps at 0.9 times the record's rate* over the window
    gives a ratio of 0.9, whatever the record did before the state."""
    qs = _quasi_static()
    record, check = _record_and_check()
    r = qs.window_ratio(record, check, 1000, 0.35)
    assert r["reference"] == pytest.approx(50.0, rel=1e-3)
    assert r["check"] == pytest.approx(45.0, rel=1e-3)
    assert r["check_over_reference"] == pytest.approx(0.9, rel=1e-3)


def test_windows_compare_only_states_on_the_records_run_and_windows_it_crept_through(
        tmp_path, monkeypatch):
    """A window row from a state the record passes through; a state kept from another run
    of the record is stale; a window the record has not yet crept through waits."""
    import shutil

    qs = _quasi_static()
    set_key, name, _ = qs.WINDOWS["EW"]
    for attr, path in (("HERE", tmp_path), ("OUT", tmp_path / "qs"),
                       ("STATES", tmp_path / "qs" / "states")):
        monkeypatch.setattr(qs, attr, path)
    (tmp_path / set_key / "configs").mkdir(parents=True)
    shutil.copy(ROOT / set_key / "configs" / f"{name}.toml", tmp_path / set_key / "configs")
    (tmp_path / "qs" / "states").mkdir(parents=True)
    _fake_checkpoint(qs.state_path(name, 0.35), [1000], [0.35], [1e-12])
    check_name = qs.window_config("EW", 0.35)[0]

    class Res(dict):
        status = "complete"
        timeseries = property(lambda self: self)

    def table_with(record):
        files = {f"{name}.h5": Res(record), f"{check_name}.h5": Res(check)}
        for f in files:
            (tmp_path / set_key / f if f == f"{name}.h5" else tmp_path / "qs" / f).touch()
        monkeypatch.setattr(qs, "read_results", lambda path: files[Path(path).name])
        return qs.compare_windows("EW")

    record, check = _record_and_check()
    (row,) = table_with(record)["rows"]
    assert row["check_over_reference"] == pytest.approx(0.9, rel=1e-3)
    assert row["reference_steps"] == pytest.approx(5 * 0.006 / 0.01 * 399, abs=6)
    assert table_with({**record, "porosity": record["porosity"] + 1e-4})["stale_levels"] \
        == [0.35]
    short, _ = _record_and_check(drop=0.004)  # not yet down to the window's end
    assert table_with(short) is None
