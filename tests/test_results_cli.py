"""Results files and the command line."""

import numpy as np
import pytest
from click.testing import CliRunner

import ipsdem
from ipsdem.cli import example_text, main
from ipsdem.io.results import SNAPSHOT_CONTACTS, SNAPSHOT_PARTICLES, TIMESERIES, ResultsError
from ipsdem.model.config import loads_config
from ipsdem.model.validation import ConfigError
from ipsdem.runs.simulation import Simulation

from conftest import hold_phase, lattice_config


@pytest.fixture
def small_config(tmp_path):
    path = tmp_path / "small.toml"
    path.write_text(lattice_config(nx=3, ny=3, nz=4, extra_phases=hold_phase(1000, name="hold"),
                                   output="[output]\nsample_every = 100\nsnapshot_every = 500"))
    return path


def test_run_writes_complete_results(small_config, tmp_path):
    out = tmp_path / "out.h5"
    result = CliRunner().invoke(main, ["run", str(small_config), "-o", str(out), "-q"])
    assert result.exit_code == 0, result.output
    assert "complete:" in result.output and "porosity" in result.output
    res = ipsdem.read_results(out)
    assert res.status == "complete" and res.version == ipsdem.__version__
    assert loads_config(res.config) == loads_config(small_config.read_text())
    assert res.phase_names == ["load", "hold"]
    n = len(res["time"])
    assert set(TIMESERIES) <= set(res.timeseries) and n > 10
    assert all(len(v) == n for v in res.timeseries.values())
    assert np.all(np.diff(res["time"]) > 0) and np.all(np.diff(res["step"]) > 0)
    assert set(np.unique(res["phase"])) == {0, 1}
    np.testing.assert_allclose(res["wall_stress"][res["phase"] == 1], 1e6, rtol=1e-4)
    # strain rate is the derivative of the strain between samples
    rate = np.diff(res["axial_strain"]) / np.diff(res["time"])
    np.testing.assert_allclose(res["axial_strain_rate"][1:], rate, rtol=1e-9, atol=1e-15)
    # snapshots: every 500 steps and at the end of each phase
    assert len(res.snapshots) >= 3
    last = res.snapshots[-1]
    for name in SNAPSHOT_PARTICLES + SNAPSHOT_CONTACTS:
        assert name in last
    assert last["position"].shape == (36, 3) and last["normal_force"].shape[1] == 3
    assert last["porosity"] == pytest.approx(res["porosity"][-1])
    assert np.all(last["overlap"] > 0) and np.all(last["contact_area"] > 0)


def test_the_results_object_speaks_briefly_and_names_a_misspelt_series(small_config,
                                                                       tmp_path):
    out = tmp_path / "out.h5"
    Simulation(loads_config(small_config.read_text())).run(out, progress=False)
    res = ipsdem.read_results(out)
    text = repr(res)
    assert len(text) < 300 and "out.h5" in text and "complete" in text
    assert f"{len(res['time'])} samples" in text and f"{len(res.snapshots)} snapshots" in text
    assert set(res.keys()) == set(res.timeseries) and "porosity" in res
    with pytest.raises(KeyError, match="did you mean 'porosity'"):
        res["porosty"]


def test_snapshots_only_where_asked_without_phase_end_ones(small_config, tmp_path):
    """``phase_end_snapshots = false``: the snapshots every 500 steps only, none at the
    phase ends (nor with nothing asked for); the time series are unchanged."""
    text = small_config.read_text()
    runs = {}
    for name, output in (("ends", "snapshot_every = 500"),
                         ("steps", "snapshot_every = 500\nphase_end_snapshots = false"),
                         ("none", "phase_end_snapshots = false")):
        path = tmp_path / f"{name}.toml"
        path.write_text(text.replace("snapshot_every = 500", output))
        Simulation(loads_config(path.read_text())).run(tmp_path / f"{name}.h5", progress=False)
        runs[name] = ipsdem.read_results(tmp_path / f"{name}.h5")
    ends, steps, none = runs["ends"], runs["steps"], runs["none"]
    assert none.snapshots == []
    assert [s["step"] for s in steps.snapshots] == [
        s["step"] for s in ends.snapshots if s["step"] % 500 == 0]
    assert len(steps.snapshots) < len(ends.snapshots)
    np.testing.assert_array_equal(none["porosity"], ends["porosity"])
    with pytest.raises(ConfigError, match="phase_end_snapshots"):
        loads_config(text.replace("snapshot_every = 500", 'phase_end_snapshots = "no"'))


def test_each_phase_says_what_ended_it_and_a_goal_out_of_reach_ends_with_a_warning(
        small_config, tmp_path, monkeypatch):
    """The results file and the summary line name the condition that ended each phase; a
    load with a porosity goal it cannot reach stops once it is at rest (not after millions
    of steps), and a phase that ends on its step limit before its goal is a warning."""
    out = tmp_path / "out.h5"
    result = CliRunner().invoke(main, ["run", str(small_config), "-o", str(out), "-q"])
    assert result.exit_code == 0, result.output
    res = ipsdem.read_results(out)
    assert res.phase_ends == [{"phase": "load", "ended_by": "settled"},
                              {"phase": "hold", "ended_by": "steps"}]
    assert "phases ended by: load: settled, hold: steps" in result.output
    assert res.warnings == []
    from ipsdem.runs import simulation

    monkeypatch.setattr(simulation, "STALL_STEPS", 3000)
    text = small_config.read_text().replace("until = { settled = 1e-7, steps = 200000 }",
                                            "until = { porosity = 0.05 }")
    stalled = tmp_path / "stalled.toml"
    stalled.write_text(text)
    out2 = tmp_path / "stalled.h5"
    result = CliRunner().invoke(main, ["run", str(stalled), "-o", str(out2), "-q"])
    assert result.exit_code == 0, result.output
    res = ipsdem.read_results(out2)
    assert res.phase_ends[0]["ended_by"] == "stalled"
    assert res["step"][res["phase"] == 0][-1] < 200000
    assert "porosity 0.05" in res.warnings[0] and "without pressure solution" in res.warnings[0]
    assert "warning: phase 'load' stopped" in result.output
    short = tmp_path / "short.toml"
    short.write_text(small_config.read_text().replace(
        "until = { settled = 1e-7, steps = 200000 }", "until = { settled = 1e-12, steps = 50 }"))
    Simulation(loads_config(short.read_text())).run(tmp_path / "short.h5", progress=False)
    res = ipsdem.read_results(tmp_path / "short.h5")
    assert res.phase_ends[0]["ended_by"] == "steps"
    assert "step limit (50) before its goal (settled 1e-12)" in res.warnings[0]


def test_bad_config_fails_before_work(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(lattice_config().replace("friction = 0.6", "friction = -1"))
    out = tmp_path / "never.h5"
    result = CliRunner().invoke(main, ["run", str(path), "-o", str(out)])
    assert result.exit_code != 0
    assert "material.friction" in result.output and "-1" in result.output
    assert not out.exists()


def test_unwritable_output_is_a_clear_error(small_config, tmp_path, monkeypatch):
    """A results path under a regular file (which fails as root too): one line that names
    the path and why, no h5py internals, before the sample is built and the kernels are
    compiled."""
    from ipsdem.io.results import ResultsWriter
    from ipsdem.runs import simulation

    blocker = tmp_path / "file"
    blocker.write_text("x")

    def no_work(*args, **kwargs):
        raise AssertionError("the sample was built before the output path was checked")

    monkeypatch.setattr(simulation, "prepare", no_work)
    for target in (blocker / "r.h5", blocker / "sub" / "r.h5"):
        result = CliRunner().invoke(main, ["run", str(small_config), "-o", str(target)])
        assert result.exit_code == 1 and isinstance(result.exception, SystemExit)
        assert result.output == (f"Error: cannot write results to {target}: {blocker} is a "
                                 "file, not a folder\n")
    # and where the writer itself meets it (a resume, a sweep)
    with pytest.raises(ResultsError) as info:
        ResultsWriter(blocker / "r.h5", "", ["p"])
    assert str(info.value) == (f"cannot write results to {blocker / 'r.h5'}: {blocker} is a "
                               "file, not a folder")


def test_reading_a_non_results_file_is_a_clear_error(tmp_path):
    path = tmp_path / "junk.h5"
    path.write_bytes(b"not hdf5")
    with pytest.raises(ResultsError, match="cannot read results file"):
        ipsdem.read_results(path)
    # in words, not h5py's internals ('errno = 2, ..., flags = 0, o_flags = 0')
    for name, content, why in (("junk.h5", b"not hdf5", "not an HDF5 file"),
                               ("nosuch.h5", None, "it does not exist"),
                               ("empty.h5", b"", "an empty file")):
        if content is not None:
            (tmp_path / name).write_bytes(content)
        with pytest.raises(ResultsError) as info:
            ipsdem.read_results(tmp_path / name)
        assert str(info.value) == f"cannot read results file {tmp_path / name}: {why}"


def test_example_check_and_help():
    runner = CliRunner()
    result = runner.invoke(main, ["example", "lattice"])
    assert result.exit_code == 0 and result.output == example_text("lattice")
    result = runner.invoke(main, ["--help"])
    for cmd in ("run", "demo", "example", "check"):
        assert cmd in result.output


@pytest.mark.slow
def test_demo_runs_a_pressure_solution_compaction(tmp_path):
    """The README's main job: settle, load, creep; prints strain rate against porosity."""
    out = tmp_path / "demo.h5"
    result = CliRunner().invoke(main, ["demo", "-o", str(out), "-q"])
    assert result.exit_code == 0, result.output
    res = ipsdem.read_results(out)
    creep = res["phase"] == 2
    assert res.status == "complete" and creep.sum() > 10
    assert res["porosity"][creep][-1] < res["porosity"][creep][0] - 0.02  # it compacted
    assert np.median(np.abs(res["wall_stress"][creep] / 1e6 - 1)) < 1e-2  # at 1 MPa
    lines = result.output.splitlines()
    head = next(k for k, line in enumerate(lines) if line.startswith("porosity [%]"))
    rows = [[float(v) for v in line.split()] for line in lines[head + 1:] if line.strip()]
    assert len(rows) >= 3 and "real rate" in lines[head]
    rows = np.array(rows)
    assert np.all(np.isfinite(rows)) and np.all(rows[:, 1:] > 0)
    assert np.all(np.diff(rows[:, 0]) < 0)  # porosity falls down the table
    assert rows[-1, 2] < rows[0, 2]  # and rate* with it


# ---------------------------------------------------------------- batched sample writes
def _sample(k):
    rec = {name: float(k) + 0.25 for name in TIMESERIES}
    rec["step"], rec["phase"] = 100 * k, k % 2
    return rec


def _timeseries(path):
    import h5py

    with h5py.File(path, "r", locking=False) as h5:
        return {name: ds[()] for name, ds in h5["timeseries"].items()}


def test_batched_samples_equal_samples_written_one_by_one(tmp_path, monkeypatch):
    from ipsdem.io import results

    paths = {}
    for label, seconds in (("batched", 1e9), ("one by one", 0.0)):
        monkeypatch.setattr(results, "WRITE_SECONDS", seconds)
        paths[label] = tmp_path / f"{label}.h5"
        w = results.ResultsWriter(paths[label], "", ["a", "b"])
        for k in range(7):
            w.append(_sample(k))
        if label == "batched":  # still in memory, the file on disk without them
            assert len(_timeseries(paths[label])["time"]) == 0
            assert len(w.pending) == 7
        else:
            assert len(_timeseries(paths[label])["time"]) == 7 and not w.pending
        w.close()
    a, b = _timeseries(paths["batched"]), _timeseries(paths["one by one"])
    assert set(a) == set(b) == set(TIMESERIES)
    for name in TIMESERIES:
        assert a[name].dtype == b[name].dtype and np.array_equal(a[name], b[name]), name
    assert np.array_equal(a["step"], 100 * np.arange(7)) and a["step"].dtype == np.int64


def test_waiting_samples_reach_checkpoints_snapshots_and_a_failed_run(tmp_path, monkeypatch):
    from ipsdem.io import results

    monkeypatch.setattr(results, "WRITE_SECONDS", 1e9)
    path = tmp_path / "r.h5"
    w = results.ResultsWriter(path, "", ["a"])
    w.append(_sample(0))
    # what a checkpoint stores: every sample so far
    assert np.array_equal(w.arrays("timeseries")["step"], [0]) and not w.pending
    w.append(_sample(1))
    parts = {"position": np.zeros((1, 3)), "radius": np.ones(1), "velocity": np.zeros((1, 3))}
    contacts = {name: np.zeros(0) for name in SNAPSHOT_CONTACTS}
    w.snapshot(parts, contacts, {"time": 1.25, "porosity": 0.4, "step": 100, "phase": 1})
    # a snapshot never runs ahead of the samples in the file
    assert np.array_equal(_timeseries(path)["step"], [0, 100])
    w.append(_sample(2))
    with pytest.raises(RuntimeError), w:
        raise RuntimeError("a crash in the run")
    res = ipsdem.read_results(path)
    assert res.status == "failed" and np.array_equal(res["step"], [0, 100, 200])


def test_samples_older_than_the_interval_are_written(tmp_path, monkeypatch):
    from ipsdem.io import results

    clock = [0.0]
    monkeypatch.setattr(results.time, "monotonic", lambda: clock[0])
    w = results.ResultsWriter(tmp_path / "r.h5", "", ["a"])
    for k in range(3):
        w.append(_sample(k))
        clock[0] += 0.4 * results.WRITE_SECONDS
    assert len(w.pending) == 3  # 0.8 of the interval had passed at the third
    w.append(_sample(3))  # 1.2 of it now: all four written
    assert not w.pending and np.array_equal(_timeseries(w.path)["step"], [0, 100, 200, 300])
    w.close()


def test_commands_load_their_modules_on_first_use():
    import subprocess
    import sys

    # a fresh interpreter: what `ipsdem run` pays at its start (numba itself loads scipy's
    # top package, which is quick)
    code = ("import sys, ipsdem.cli; print(sorted(set(sys.modules) & "
            "{'scipy.stats', 'scipy.integrate', 'scipy.special', 'matplotlib'}))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "[]"
    # nor does the listing of ``ipsdem --help``, nor numba, h5py or pydantic (half a second)
    code = ("import sys; from ipsdem.cli import main\n"
            "try:\n    main(['--help'])\nexcept SystemExit:\n    pass\n"
            "print(sorted(set(sys.modules) & {'matplotlib', 'dask', 'ipsdem.runs.sweep', "
            "'ipsdem.experiments.paper', 'ipsdem.experiments.report', 'scipy.signal', "
            "'numba', 'h5py', 'pydantic'}))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip().splitlines()[-1] == "[]"
    runner = CliRunner()
    listing = runner.invoke(main, ["--help"])
    assert listing.exit_code == 0
    # the stored lines are the commands' own
    import importlib

    from ipsdem.cli import LAZY_COMMANDS
    for name, (locator, line) in LAZY_COMMANDS.items():
        module, attr = locator.split(":")
        assert getattr(importlib.import_module(module), attr).get_short_help_str(10**6) == line
    for name in ("paper", "plot", "report", "sweep", "run", "resume"):
        assert f"  {name} " in listing.output, name
        result = runner.invoke(main, [name, "--help"])
        assert result.exit_code == 0 and "Usage:" in result.output, (name, result.output)
    assert runner.invoke(main, ["nosuch"]).exit_code != 0


BAD_BEFORE_RUN = [
    # (what to change in a lattice config, the key the message names)
    ('[sample]\nsource = "file"\npath = "nosuch.csv"', "sample.path"),
    ('[sample]\nsource = "file"\npath = "."', "sample.path"),
    ('[sample]\nsource = "checkpoint"\npath = "nosuch.h5"', "sample.path"),
    ("cylinder", "domain.radius"),
    ("top", "domain.top"),
    ("margin", "list_margin"),
    # an absurd stiffness or time step (1e300 N/m ran 'complete' to 1.9e-147 s)
    ("[material]\nnormal_stiffness = 1e300", "material.normal_stiffness"),
    ("[walls]\nstiffness = 1e-300", "walls.stiffness"),
    ("[run]\ndt = 1.0", "run.dt"),
    ("[run]\ndt = 1e-300", "run.dt"),
    # a sphere of the file far outside the periodic box (it would be wrapped in silence)
    ("outside", "sample.path"),
]


@pytest.mark.parametrize("change,key", BAD_BEFORE_RUN)
def test_check_refuses_what_run_would_refuse(tmp_path, change, key):
    """`ipsdem check` reads the sample and the geometry as `run` does: a config it passes
    is one that `run` starts; the message names the key, and there is no traceback."""
    text = lattice_config(nx=3, ny=3, nz=3)
    if change == "cylinder":
        text = text.replace('lateral = "periodic"', 'lateral = "cylinder"\nradius = 0.5')
    elif change == "top":
        text = text.replace('lateral = "periodic"', 'lateral = "periodic"\nbottom = 5.0\ntop = 1.0')
    elif change == "margin":
        text += "\n[run]\nskin = 0.1\nlist_margin = 0.5\n"
    elif change.startswith("[material]"):
        text = text.replace("[material]", change)
    elif change.startswith(("[walls]", "[run]")):
        text += "\n" + change + "\n"
    elif change == "outside":
        (tmp_path / "s.csv").write_text("x,y,z,r\n1,1,1,1\n50,2,1,1\n")
        head, rest = text.split("[domain]", 1)
        text = ('[sample]\nsource = "file"\npath = "s.csv"\n\n[domain]'
                + rest.replace('lateral = "periodic"', 'lateral = "periodic"\nsize = [6.0, 6.0]'))
    else:
        head, rest = text.split("[domain]", 1)
        text = change + "\n\n[domain]" + rest
    path = tmp_path / "bad.toml"
    path.write_text(text)
    for command in (["check", str(path)], ["run", str(path), "-o", str(tmp_path / "o.h5"),
                                          "-q"]):
        result = CliRunner().invoke(main, command)
        assert result.exit_code != 0, (command, result.output)
        assert isinstance(result.exception, SystemExit), result.exception  # no traceback
        assert key in result.output, result.output


def test_a_run_without_its_kernels_cached_says_once_that_it_compiles_them(
        small_config, tmp_path, monkeypatch):
    """Only where numba's cache lacks a kernel the run needs (here: made to lack them
    all), once, on standard error; not with -q, not where they are cached (in this
    process they are compiled already)."""
    from ipsdem.runs import simulation

    runner = CliRunner()
    out = tmp_path / "o.h5"
    cached = runner.invoke(main, ["run", str(small_config), "-o", str(out), "--overwrite"])
    assert cached.exit_code == 0, cached.output
    assert "compiling the kernels" not in cached.output
    asked = []

    def not_cached(kernel):
        asked.append(kernel)
        return False

    # a run cut short at its start, to resume (its kernels compile in its first step)
    cut = tmp_path / "cut.h5"

    def crash(self, k, progress):
        raise RuntimeError("the machine went down")

    with monkeypatch.context() as m:
        m.setattr(Simulation, "run_phase", crash)
        with pytest.raises(RuntimeError):
            Simulation(loads_config(small_config.read_text())).run(cut, progress=False)

    monkeypatch.setattr(simulation, "cached", not_cached)
    for command in (["run", str(small_config), "-o", str(out), "--overwrite"],
                    ["resume", str(cut)]):
        result = runner.invoke(main, command)
        assert result.exit_code == 0, result.output
        assert result.stderr.count("compiling the kernels (once, about a minute") == 1, \
            result.output
        assert "compiling" not in result.stdout
    assert "advance_serial" in {k.py_func.__name__ for k in asked}  # the step loop's
    quiet = runner.invoke(main, ["run", str(small_config), "-o", str(out), "--overwrite",
                                 "-q"])
    assert quiet.exit_code == 0 and "compiling" not in quiet.output
    # rebuilding a finished run's results takes no step: nothing to compile, nothing said
    out.unlink()
    rebuilt = runner.invoke(main, ["resume", str(out)])
    assert rebuilt.exit_code == 0 and "rebuilt" in rebuilt.stdout
    assert "compiling" not in rebuilt.output


def test_the_summary_gives_the_kernels_time_apart_from_the_steps():
    from ipsdem.runs.simulation import Summary

    base = dict(steps=10000, model_time=1.0, porosity=0.4, wall_stress=1e6,
                coordination=4.0, wall_seconds=2.0)
    compiled = Summary(**base, kernel_seconds=61.04, kernels_compiled=True).line()
    assert "2.0 s wall (5000 steps/s)" in compiled  # the steps' time alone
    assert "kernels compiled in 61.0 s (apart from the wall time)" in compiled
    loaded = Summary(**base, kernel_seconds=0.8).line()
    assert "kernels loaded from the cache in 0.8 s" in loaded
    assert "kernels" not in Summary(**base, kernel_seconds=0.01).line()  # in memory


def test_check_shows_each_phase_with_the_keys_of_its_kind_at_their_values(tmp_path):
    """A settle phase its gravity, damping and tolerance defaults, a cycle phase its own;
    no cycle-only key in the others; the values a phase takes from [material] and
    [walls]; and the printout reads back as the same run."""
    import tomllib

    from ipsdem.model.config import effective_phase

    text = lattice_config(nx=3, ny=3, nz=3, friction=0.3).replace('''[[phase]]
name = "load"''', '''[walls]
friction = 0.2

[[phase]]
kind = "settle"

[[phase]]
kind = "cycle"
stress = 1e5
max_cycles = 2

[[phase]]
kind = "move"
velocity = -0.01
until = { steps = 10 }

[[phase]]
name = "load"''').replace("damping = 0.1\n", "damping = 0.1\nnormal_stiffness = 1e9\n")
    path = tmp_path / "phases.toml"
    path.write_text(text)
    result = CliRunner().invoke(main, ["check", str(path)])
    assert result.exit_code == 0, result.output
    settle, cycle, move, load = tomllib.loads(result.output)["phase"]
    cycle_only = {"low", "high", "max_cycles", "settle_tolerance"}
    assert settle["name"] == "0:settle" and settle["gravity"] == 9.81
    assert settle["damping"] == 0.1 and settle["tolerance"] == 1e-5
    assert not cycle_only & set(settle) and "approach" not in settle and "stress" not in settle
    assert cycle["tolerance"] == 1e-3 and cycle["gravity"] == 0.0 and cycle["damping"] == 0.0
    assert cycle_only <= set(cycle) and cycle["max_cycles"] == 2 and cycle["approach"] is True
    assert not cycle_only & set(move) and "tolerance" not in move and move["velocity"] == -0.01
    assert not cycle_only & set(load) and "tolerance" not in load and "velocity" not in load
    for phase in (settle, cycle, move, load):
        assert phase["friction"] == 0.3 and phase["wall_friction"] == 0.2
        assert phase["shear_stiffness"] == phase["normal_stiffness"]
    assert load["normal_stiffness"] == 1e9 and settle["normal_stiffness"] == 2.65e9
    original, shown = loads_config(text), loads_config(result.output)
    assert [effective_phase(shown, k) for k in range(4)] == \
        [effective_phase(original, k) for k in range(4)]
    assert shown.model_copy(update={"phase": original.phase}) == original


def test_check_shows_what_the_run_sets_from_the_sample(tmp_path):
    """The time step, skin and servo gain depend on the sample: `ipsdem check` prints them
    as comments after the configuration, at the values the run uses, and the output
    still reads back as the same configuration."""
    text = lattice_config(nx=3, ny=3, nz=3)
    path = tmp_path / "c.toml"
    path.write_text(text)
    result = CliRunner().invoke(main, ["check", str(path)])
    assert result.exit_code == 0, result.output
    sim = Simulation(loads_config(text))
    d = sim.derived
    comments = [line for line in result.output.splitlines() if line.startswith("#")]
    shown = "\n".join(comments)
    assert "27 spheres" in shown
    assert f"run.dt = {d.dt:.6g} s" in shown and f"run.skin = {d.skin:.6g} m" in shown
    assert f"servo.integral_steps = {d.integral_steps}" in shown
    # the comments close the output, which reads back as a configuration
    assert result.output.rstrip().splitlines()[-len(comments):] == comments
    assert loads_config(result.output) == loads_config(loads_config(text).to_effective_toml())
