"""The committed reproduction record (reproduction/): its results still give its table's
numbers, and the report builds from it."""

import json
import math
import shutil
import sys
from pathlib import Path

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
    manifest = _table().manifest_of(set_dir)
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
        assert entry["complete"] == len(manifest["runs"]) < entry["runs"]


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
    again = json.loads(json.dumps(qs.analyse(list(qs.CHECKS)), allow_nan=False))
    assert [c["check"] for c in again["checks"]] == [c["check"] for c in table["checks"]]
    for got, kept in zip(again["checks"], table["checks"]):
        assert [r["porosity"] for r in got["rows"]] == [r["porosity"] for r in kept["rows"]]
        for a, b in zip(got["rows"], kept["rows"]):
            for k, value in b.items():
                assert a[k] == (value if value is None else pytest.approx(value, rel=1e-9)), k
        assert got["runs"] == kept["runs"]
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
