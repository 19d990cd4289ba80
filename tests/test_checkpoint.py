"""Checkpoints, resume after SIGKILL or Ctrl-C, and failure handling."""

import errno
import json
import os
import signal
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest
from click.testing import CliRunner

import ipsdem
from ipsdem.cli import main
from ipsdem.engine import params as P
from ipsdem.engine.stepping import BlowUpError
from ipsdem.io import checkpoint as ckmod
from ipsdem.io.checkpoint import checkpoint_path, read_checkpoint, write_checkpoint
from ipsdem.io.results import ResultsError
from ipsdem.model.config import ConfigError, loads_config
from ipsdem.runs.simulation import Interrupted, Simulation, resume

from conftest import checkpoint_sample, creep_phase, hold_phase

LATTICE_LOADED = """
[sample]
source = "lattice"
nx = 4
ny = 4
nz = 6
radius = 1.0
[domain]
lateral = "periodic"
[[phase]]
kind = "load"
stress = 1e6
damping = 0.1
until = { settled = 1e-6, steps = 50000 }
"""


def run_config(steps: int) -> str:
    """The lattice loaded to 1 MPa, then ``steps`` steps of creep at adaptive Z; samples
    every 100 steps, snapshots every 10,000, checkpoints every 5,000."""
    return (LATTICE_LOADED + creep_phase(steps, z=1e-11, scaling="adaptive")
            + "[output]\nsample_every = 100\nsnapshot_every = 10000\ncheckpoint_every = 5000\n")


def creep(steps: int) -> str:
    """``steps`` steps of creep at Z = 1e-10, sampled every 10 steps (after
    ``LATTICE_LOADED``, or from a checkpoint)."""
    return creep_phase(steps, z=1e-10) + "[output]\nsample_every = 10\n"


def assert_same_results(a_path, b_path):
    a, b = ipsdem.read_results(a_path), ipsdem.read_results(b_path)
    assert a.status == b.status == "complete"
    assert set(a.timeseries) == set(b.timeseries)
    for name in a.timeseries:
        assert np.array_equal(a[name], b[name], equal_nan=True), name
    assert a.phase_ends == b.phase_ends and len(a.phase_ends) == 2
    assert len(a.snapshots) == len(b.snapshots)
    for sa, sb in zip(a.snapshots, b.snapshots):
        for name, value in sa.items():
            assert np.array_equal(value, sb[name]), name


def cli(*args):
    return [sys.executable, "-m", "ipsdem.cli", *args]


def wait_for_checkpoint(path, proc, phase=1, timeout=240):
    """Wait until the run's checkpoint is in ``phase`` part way (not at its start)."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        assert proc.poll() is None, "the run ended before it could be stopped"
        try:
            with h5py.File(path, "r") as h5:
                pr = json.loads(h5.attrs["progress"])["progress"]
            if pr["phase"] == phase and pr["started"] and pr["phase_steps"] > 0:
                return pr
        except (OSError, KeyError):
            pass
        time.sleep(0.05)
    raise AssertionError("no mid-phase checkpoint appeared")


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    d = tmp_path_factory.mktemp("ref")
    (d / "run.toml").write_text(run_config(120000))
    Simulation(loads_config(run_config(120000))).run(d / "ref.h5", progress=False)
    return d


def test_sigkill_mid_phase_then_resume_is_bitwise_identical(reference, tmp_path):
    out = tmp_path / "killed.h5"
    proc = subprocess.Popen(cli("run", str(reference / "run.toml"), "-o", str(out), "-q"),
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    pr = wait_for_checkpoint(checkpoint_path(out), proc)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert pr["phase_steps"] < 120000
    # on another thread count than the first run's (all cores): the same results
    ck = read_checkpoint(checkpoint_path(out))
    before, wall_before = ck.state.step, ck.progress["progress"]["wall_seconds"]
    result = CliRunner().invoke(main, ["resume", str(out), "-q", "--threads", "1"])
    assert result.exit_code == 0, result.output
    assert_same_results(reference / "ref.h5", out)
    # the results file's wall time counts the killed call up to its checkpoint too
    assert ipsdem.read_results(out).wall_seconds > wall_before > 0
    # its speed counts the steps since the resume only
    steps = int(ipsdem.read_results(out)["step"][-1])
    assert f"over the {steps - before} steps since the resume" in result.output


def test_a_crash_before_any_timed_checkpoint_resumes_from_the_built_sample(
        reference, tmp_path, monkeypatch):
    """The checkpoint written as the run starts: a crash in the first phase, before any
    other checkpoint, resumes to the same results as a run that never stopped."""
    out = tmp_path / "crashed.h5"
    cfg = loads_config(run_config(120000).replace("checkpoint_every = 5000", ""))

    def crash(self, k, progress):
        raise RuntimeError("the machine went down")

    with monkeypatch.context() as m:
        m.setattr(Simulation, "run_phase", crash)
        with pytest.raises(RuntimeError):
            Simulation(cfg).run(out, progress=False)
    ck = read_checkpoint(checkpoint_path(out))
    assert ck.progress["progress"]["phase"] == 0 and ck.state.step == 0
    resume(out, progress=False)
    assert_same_results(reference / "ref.h5", out)


def test_ctrl_c_writes_checkpoint_and_exits_cleanly(reference, tmp_path):
    out = tmp_path / "stopped.h5"
    proc = subprocess.Popen(cli("run", str(reference / "run.toml"), "-o", str(out), "-q"),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    wait_for_checkpoint(checkpoint_path(out), proc)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "interrupted" in err and "ipsdem resume" in err and "Traceback" not in err
    assert ipsdem.read_results(out).status == "interrupted"
    ck = read_checkpoint(checkpoint_path(out))
    assert ck.progress["progress"]["phase"] == 1
    resume(out, progress=False)
    assert_same_results(reference / "ref.h5", out)


def test_a_stop_file_stops_the_run_after_a_checkpoint_and_it_resumes_bit_for_bit(
        reference, tmp_path):
    """The way a sweep stops its runs on workers, which no signal reaches: once the stop
    file exists the run writes its checkpoint and stops; resumed, it gives the results of a
    run that never stopped."""
    out, stop = tmp_path / "stopped.h5", tmp_path / "STOP"
    stop.write_text("")
    sim = Simulation(loads_config(run_config(120000)))
    with pytest.raises(Interrupted):
        sim.run(out, progress=False, stop_file=stop)
    assert ipsdem.read_results(out).status == "interrupted"
    ck = read_checkpoint(checkpoint_path(out))
    assert ck.state.step == sim.state.step > 0  # the checkpoint is the state it stopped in
    with pytest.raises(Interrupted):  # a resumed run obeys the file too
        resume(out, progress=False, stop_file=stop)
    stop.unlink()
    resume(out, progress=False, stop_file=stop)
    assert_same_results(reference / "ref.h5", out)


#: the arrays of a checkpoint's ``state`` group, by the role of the state that owns each
#: (``None``: the state itself); the group holds them flat under these names, as it did
#: before the state was split by role, so that those checkpoints resume
STATE_LAYOUT = {
    "particles": ("x", "v", "w", "r", "m", "f", "t", "ws", "wd", "wfn", "guard", "ids",
                  "inv_m", "inv_i", "plate"),
    "lists": ("opi", "opj", "osel", "odisp", "pi", "pj", "row_ptr", "col_ptr", "col_pair", "hs",
              "hd", "disp"),
    "work": ("pF", "pfn", "parea", "info"),
    None: ("par", "box"),
}
#: and its attributes: the state's clock and the lists' counters among them
CHECKPOINT_ATTRS = ("config", "ipsdem_version", "picks", "progress", "rebuilds", "step", "time")


def test_a_checkpoint_holds_the_datasets_and_attributes_of_earlier_versions(tmp_path):
    """The ``state`` group holds exactly the datasets a checkpoint had before the state was
    split by role (the pair pass's scratch is not saved), and reading it back gives each
    role its own arrays."""
    out = tmp_path / "r.h5"
    sim = Simulation(loads_config(run_config(200)))
    sim.run(out, progress=False)
    names = sorted(
        "box col_pair col_ptr disp f guard hd hs ids info inv_i inv_m m odisp opi opj osel pF "
        "par parea pfn pi pj r row_ptr t v w wd wfn ws x".split() + ["plate"])  # plate: 0.7.2
    assert sorted(n for group in STATE_LAYOUT.values() for n in group) == names
    with h5py.File(checkpoint_path(out), "r") as h5:
        assert sorted(h5["state"]) == names
        assert sorted(h5.attrs) == sorted(CHECKPOINT_ATTRS)
        saved = {name: h5["state"][name][()] for name in names}
        assert (h5.attrs["step"], h5.attrs["time"]) == (sim.state.step, sim.state.time)
        assert (h5.attrs["rebuilds"], h5.attrs["picks"]) == (sim.state.lists.rebuilds,
                                                             sim.state.lists.picks)
    st = read_checkpoint(checkpoint_path(out)).state
    for role, group in STATE_LAYOUT.items():
        owner = st if role is None else getattr(st, role)
        for name in group:
            assert np.array_equal(getattr(owner, name), saved[name]), name
    assert (st.step, st.time, st.lists.rebuilds, st.lists.picks) == (
        sim.state.step, sim.state.time, sim.state.lists.rebuilds, sim.state.lists.picks)


def test_a_checkpoint_of_0_7_1_without_plates_resumes_to_the_same_results(
        reference, tmp_path, monkeypatch):
    """A checkpoint as 0.7.1 wrote it (no ``plate`` array, a box record of 16 slots) resumes
    with no sphere glued, to the results of a run that never stopped: the full-size runs
    of the reproduction continue across the shear cell's addition."""
    out = tmp_path / "old.h5"
    cfg = loads_config(run_config(120000))

    def crash(self, k, progress):
        if k == 1:
            raise RuntimeError("the machine went down")
        return real(self, k, progress)

    real = Simulation.run_phase
    with monkeypatch.context() as m:
        m.setattr(Simulation, "run_phase", crash)
        with pytest.raises(RuntimeError):
            Simulation(cfg).run(out, progress=False)
    with h5py.File(checkpoint_path(out), "r+") as h5:
        del h5["state/plate"]
        box = h5["state/box"][()]
        assert np.all(box[P.NBOX_COMPACTION:] == 0.0)
        del h5["state/box"]
        h5["state/box"] = box[:P.NBOX_COMPACTION]
    st = read_checkpoint(checkpoint_path(out)).state
    assert st.box.shape == (P.NBOX,) and np.all(st.particles.plate == P.FREE)
    resume(out, progress=False)
    assert_same_results(reference / "ref.h5", out)


def test_resume_refuses_complete_missing_corrupt_and_foreign(tmp_path):
    out = tmp_path / "r.h5"
    Simulation(loads_config(run_config(1000))).run(out, progress=False)
    with pytest.raises(ConfigError, match="already complete"):
        resume(out)
    with pytest.raises(ResultsError, match="no checkpoint"):
        resume(tmp_path / "other.h5")
    ck = checkpoint_path(out)
    with h5py.File(ck, "a") as h5:
        h5.attrs["ipsdem_version"] = "0.0.1"
    with pytest.raises(ResultsError, match="written by ipsdem 0.0.1"):
        resume(out)
    # another version's state still serves as the sample of a new run
    start = read_checkpoint(ck, resume=False).state
    follow = run_config(10).replace(
        '[sample]\nsource = "lattice"\nnx = 4\nny = 4\nnz = 6\nradius = 1.0',
        f'[sample]\nsource = "checkpoint"\npath = "{out}"')
    sim = Simulation(loads_config(follow))
    np.testing.assert_array_equal(sim.state.particles.x, start.particles.x)
    # also with a parameter record of another length (0.3.x had one slot fewer): a new
    # run sets its own parameters
    with h5py.File(ck, "a") as h5:
        par = h5["state/par"][()]
        del h5["state/par"]
        h5["state/par"] = par[:-1]
    shorter = Simulation(loads_config(follow))
    np.testing.assert_array_equal(shorter.state.particles.x, start.particles.x)
    assert len(shorter.state.par) == P.NPAR
    with h5py.File(ck, "a") as h5:
        del h5["state/par"]
        h5["state/par"] = par
    # and so does one without what a start rebuilds (the transposed index came later)
    with h5py.File(ck, "a") as h5:
        del h5["state/col_ptr"], h5["state/col_pair"]
        h5["state/retired"] = np.arange(3)  # an array that version had and this one has not
        h5.attrs["ipsdem_version"] = ipsdem.__version__
    with pytest.raises(ResultsError, match="missing \\['col_ptr', 'col_pair'\\]"):
        read_checkpoint(ck)
    again = Simulation(loads_config(follow))
    for role, name in (("particles", "x"), ("particles", "v"), ("particles", "w"),
                       ("lists", "col_ptr"), ("lists", "col_pair"), ("lists", "hs"),
                       ("lists", "hd"), ("work", "pfn")):
        np.testing.assert_array_equal(getattr(getattr(again.state, role), name),
                                      getattr(getattr(sim.state, role), name))
    ck.write_bytes(ck.read_bytes()[:2000])
    with pytest.raises(ResultsError, match="unreadable"):
        resume(out)


def test_run_does_not_overwrite_results(tmp_path):
    cfg = tmp_path / "c.toml"
    cfg.write_text(run_config(100))
    out = tmp_path / "r.h5"
    out.write_text("precious")
    result = CliRunner().invoke(main, ["run", str(cfg), "-o", str(out), "-q"])
    assert result.exit_code != 0 and "exists" in result.output
    assert out.read_text() == "precious"
    result = CliRunner().invoke(main, ["run", str(cfg), "-o", str(out), "-q", "--overwrite"])
    assert result.exit_code == 0, result.output


def test_failed_checkpoint_write_keeps_the_previous_one(tmp_path, monkeypatch):
    sim = Simulation(loads_config(run_config(100)))
    path = tmp_path / "c.checkpoint.h5"
    write_checkpoint(path, sim.state, {"n": 1}, "config", {}, {})
    before = path.read_bytes()

    class FullDisk:
        def __init__(self, *a, **k):
            raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(ckmod.h5py, "File", FullDisk)
    with pytest.raises(ResultsError, match="No space left.*previous checkpoint"):
        write_checkpoint(path, sim.state, {"n": 2}, "config", {}, {})
    assert path.read_bytes() == before
    assert not path.with_name(path.name + ".tmp").exists()


def blow_up_config() -> str:
    """A run whose top plane drives into the spheres far too fast: it blows up."""
    return run_config(10).replace(creep_phase(10), """[[phase]]
kind = "move"
velocity = -2000.0
until = { steps = 5000 }
""")


def test_blow_up_names_step_particle_and_cause_and_keeps_checkpoint(tmp_path):
    text = blow_up_config()
    out = tmp_path / "b.h5"
    with pytest.raises(BlowUpError) as info:
        Simulation(loads_config(text)).run(out, progress=False)
    msg = str(info.value)
    assert "step" in msg and "particle" in msg and "time step" in msg and "servo" in msg
    assert info.value.step > 0
    res = ipsdem.read_results(out)
    assert res.status == "failed" and len(res["time"]) > 0
    # the last good checkpoint (end of the load phase) is kept
    ck = read_checkpoint(checkpoint_path(out))
    assert ck.progress["progress"]["phase"] == 1 and not ck.progress["progress"]["started"]


def test_same_seed_same_results(tmp_path):
    for name in ("a", "b"):
        Simulation(loads_config(run_config(3000))).run(tmp_path / f"{name}.h5", progress=False)
    assert_same_results(tmp_path / "a.h5", tmp_path / "b.h5")


def test_start_from_checkpoint_of_another_run(tmp_path):
    """``source = "checkpoint"``: a new run continues from a saved sample, new phases."""
    first = tmp_path / "made.h5"
    Simulation(loads_config(run_config(100))).run(first, progress=False)
    made = read_checkpoint(checkpoint_path(first)).state
    text = checkpoint_sample(first) + "[material]\nfriction = 0.1\n" + hold_phase(500)
    sim = Simulation(loads_config(text))
    # positions, history and the boundaries (the periodic box, the planes) carry over
    assert np.array_equal(sim.state.particles.x, made.particles.x) and np.array_equal(
        sim.state.lists.hs, made.lists.hs)
    assert np.array_equal(sim.state.box[[P.LX, P.LY, P.ZTOP]], made.box[[P.LX, P.LY, P.ZTOP]])
    assert sim.state.step == 0 and sim.state.par[P.MU] == 0.1
    sim.run(progress=False)
    assert abs(sim.state.box[P.SIGMA_TOP] / 1e6 - 1) < 1e-3
    with pytest.raises(ConfigError, match="domain.lateral"):
        Simulation(loads_config(text.replace('lateral = "periodic"',
                                             'lateral = "cylinder"\nradius = 10.0')))
    os.remove(checkpoint_path(first))
    with pytest.raises(ConfigError, match="sample.path: no checkpoint"):
        Simulation(loads_config(text))


def test_a_run_from_a_creeping_state_keeps_the_top_planes_motion(tmp_path):
    """Starting from a saved state in creep, the top plane moves on with the servo's
    feed-forward, as the spheres keep their velocities: the wall stress right after the
    start stays within what the uninterrupted creep shows (stopping the plane there
    unloads the sample by some 12 %)."""
    for name, steps in (("ref", 6000), ("a", 3000)):
        Simulation(loads_config(LATTICE_LOADED + creep(steps))).run(
            tmp_path / f"{name}.h5", progress=False)
    text = checkpoint_sample(tmp_path / "a.h5") + creep(3000)
    first = {}
    for stop in (False, True):
        sim = Simulation(loads_config(text))
        assert sim.state.box[P.VTOP] < 0.0 and sim.state.box[P.VFF] < 0.0  # compacting
        if stop:  # as before: the plane stopped and its feed-forward cleared
            sim.state.box[[P.VTOP, P.VFF]] = 0.0
        sim.run(tmp_path / f"b{stop}.h5", progress=False)
        first[stop] = np.abs(ipsdem.read_results(tmp_path / f"b{stop}.h5")["wall_stress"][:30]
                             / 1e6 - 1).max()
    ref = ipsdem.read_results(tmp_path / "ref.h5")["wall_stress"]
    steady = np.abs(ref[-300:-270] / 1e6 - 1).max()  # the same 300 steps of the reference
    assert first[False] <= 1.05 * steady and steady < 0.01
    assert first[True] > 0.05


def _finished(tmp_path, name="done.h5"):
    """A finished run (snapshots at 10,000 steps and each phase's end) and a copy of its
    results file as it was written."""
    out = tmp_path / name
    Simulation(loads_config(run_config(12000))).run(out, progress=False)
    original = tmp_path / ("original-" + name)
    original.write_bytes(out.read_bytes())
    return out, ipsdem.read_results(original)


def _same_series_and_ends(res, orig):
    assert res.status == "complete" and set(res.timeseries) == set(orig.timeseries)
    for name in orig.timeseries:
        assert np.array_equal(res[name], orig[name], equal_nan=True), name
    assert res.phase_ends == orig.phase_ends and res.config == orig.config


def _same_snapshot(a, b):
    assert set(a) == set(b)
    for name, value in a.items():
        assert np.array_equal(value, b[name]), name


@pytest.mark.parametrize("damage", ["truncated", "deleted", "garbled"])
def test_a_finished_run_whose_results_file_is_damaged_is_rebuilt_from_its_checkpoint(
        tmp_path, damage):
    """The final checkpoint holds every sample, what ended each phase and the final state:
    `ipsdem resume` rebuilds the time series exactly and the last snapshot (the end of the
    last phase) from the state, and says which snapshots it could not recover."""
    out, orig = _finished(tmp_path)
    assert len(orig.snapshots) >= 3
    if damage == "truncated":
        out.write_bytes(out.read_bytes()[:3000])
    elif damage == "deleted":
        out.unlink()
    else:  # the signature kept, the superblock overwritten
        data = bytearray(out.read_bytes())
        data[8:4000] = b"\xff" * 3992
        out.write_bytes(bytes(data))
    result = CliRunner().invoke(main, ["resume", str(out), "-q"])
    assert result.exit_code == 0, result.output
    assert "complete (results rebuilt from the checkpoint)" in result.stdout
    why = {"truncated": "unreadable (truncated file)", "deleted": "is missing",
           "garbled": "unreadable"}[damage]
    assert why in result.stdout
    lost = len(orig.snapshots) - 1
    assert f"{lost} snapshot(s) could not be recovered" in result.stdout
    assert "the last snapshot (the end of the run) made again" in result.stdout
    res = ipsdem.read_results(out)
    _same_series_and_ends(res, orig)
    assert len(res.snapshots) == 1
    _same_snapshot(res.snapshots[0], orig.snapshots[-1])
    # the run's wall time, as the final checkpoint has it (written just before the file
    # was closed)
    assert 0 < res.wall_seconds <= orig.wall_seconds
    # whole again: nothing more to do
    again = CliRunner().invoke(main, ["resume", str(out), "-q"])
    assert again.exit_code == 1 and "already complete" in again.output


def test_a_finished_run_left_unclosed_or_short_is_rebuilt_whole(tmp_path):
    """A results file left 'running' (killed after the final checkpoint, before it was
    closed) or missing samples gets everything back, its snapshots copied."""
    out, orig = _finished(tmp_path)
    with h5py.File(out, "a") as h5:
        h5.attrs["status"] = "running"
    summary = resume(out, progress=False)
    assert summary.rebuilt and summary.status == "complete" and summary.steps_run == 0
    assert "was left 'running'" in summary.notes[0]
    assert f"its {len(orig.snapshots)} snapshot(s) copied" in summary.notes[0]
    res = ipsdem.read_results(out)
    _same_series_and_ends(res, orig)
    assert len(res.snapshots) == len(orig.snapshots)
    for a, b in zip(res.snapshots, orig.snapshots):
        _same_snapshot(a, b)
    with h5py.File(out, "a") as h5:
        for name in list(h5["timeseries"]):
            data = h5["timeseries"][name][()]
            del h5["timeseries"][name]
            h5["timeseries"][name] = data[:-5]
    summary = resume(out, progress=False)
    n = len(orig["time"])
    assert f"holds {n - 5} of the run's {n} samples" in summary.notes[0]
    _same_series_and_ends(ipsdem.read_results(out), orig)


def test_resume_refuses_a_file_that_is_not_a_results_file_and_leaves_it(tmp_path):
    """A text file (the configuration given by mistake, with the run's checkpoint beside
    it), another program's HDF5 file, a checkpoint: each is named for what it is, not as
    a run without a checkpoint, and none is replaced."""
    config = tmp_path / "run.toml"
    config.write_text(run_config(100))
    ran = CliRunner().invoke(main, ["run", str(config), "-q"])  # writes run.h5 beside it
    assert ran.exit_code == 0, ran.output
    assert checkpoint_path(config).exists()  # run.checkpoint.h5: what run.toml maps to
    foreign = tmp_path / "other.h5"
    with h5py.File(foreign, "w") as h5:
        h5["data"] = np.arange(3)
    cases = [(config, "is not an ipsdem results file (not an HDF5 file)"),
             (foreign, "is not an ipsdem results file (an HDF5 file without the layout"),
             (checkpoint_path(config), f"resume its run with 'ipsdem resume "
                                       f"{tmp_path / 'run.h5'}'")]
    for path, words in cases:
        before = path.read_bytes()
        result = CliRunner().invoke(main, ["resume", str(path), "-q"])
        assert result.exit_code == 1 and isinstance(result.exception, SystemExit)
        assert words in result.output and "no checkpoint" not in result.output
        assert path.read_bytes() == before
    missing = CliRunner().invoke(main, ["resume", str(tmp_path / "nosuch.h5")])
    assert missing.exit_code == 1 and "no results file" in missing.output


def test_a_blow_up_names_the_checkpoint_only_where_one_is_on_disk(tmp_path, monkeypatch):
    from ipsdem.runs.sweep import _error_message

    config = tmp_path / "b.toml"
    config.write_text(blow_up_config())
    out = tmp_path / "b.h5"
    result = CliRunner().invoke(main, ["run", str(config), "-o", str(out), "-q"])
    assert result.exit_code == 1 and "numerical blow-up" in result.output
    assert f"the last good checkpoint {checkpoint_path(out)} is kept" in result.output
    blown = BlowUpError("numerical blow-up at step 9", step=9, particle=0)
    assert "the last good checkpoint b.checkpoint.h5 is kept" in _error_message(blown, out)
    # a checkpoint that could not be written (or was removed): the message does not
    # promise one
    checkpoint_path(out).unlink()
    monkeypatch.setattr(Simulation, "checkpoint", lambda self: None)
    result = CliRunner().invoke(main, ["run", str(config), "-o", str(out), "-q",
                                       "--overwrite"])
    assert result.exit_code == 1 and "numerical blow-up" in result.output
    assert not checkpoint_path(out).exists()
    assert "last good checkpoint" not in result.output
    assert f"results so far are in {out}; there is no checkpoint" in result.output
    message = _error_message(blown, out)
    assert "last good checkpoint" not in message and "there is no checkpoint" in message
