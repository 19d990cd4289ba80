"""Parameter sweeps: expanding the variations, running them on dask, re-running."""

import os
import signal
import subprocess
import sys
import threading
import time
import tomllib

import h5py
import numpy as np
import pytest
from click.testing import CliRunner

import ipsdem
from ipsdem.io.checkpoint import checkpoint_path
from ipsdem.model.config import ConfigError, loads_config, parse_config
from ipsdem.runs import simulation
from ipsdem.runs.simulation import Simulation
from ipsdem.runs.sweep import (
    INTERRUPTED,
    NOT_RUN,
    CaseResult,
    SweepError,
    SweepInterrupted,
    dependency_order,
    expand,
    local_cluster,
    make_cases,
    outcome_table,
    parse_vary,
    plan_case,
    run_case,
    run_sweep,
    sweep_command,
)
from ipsdem.runs.sweep_stop import stop_file

from conftest import checkpoint_sample, hold_phase, lattice_config

HOLD = hold_phase(300, name="hold")
MOVE = """
[[phase]]
name = "move"
kind = "move"
velocity = -0.01
until = { steps = 200 }
"""


def tiny(extra_phases=HOLD, **kw):
    """A 3x3x3 lattice loaded to 1 MPa (a few thousand steps at most), as TOML text."""
    text = lattice_config(nx=3, ny=3, nz=3, damping=0.1, extra_phases=extra_phases, **kw)
    return text.replace("settled = 1e-7, steps = 200000", "settled = 1e-5, steps = 5000")


@pytest.fixture
def base():
    return tomllib.loads(tiny())


@pytest.fixture(scope="module")
def scheduler():
    """One local cluster (2 worker processes on 127.0.0.1) for the module's sweeps."""
    cluster = local_cluster(workers=2)
    yield cluster.scheduler_address
    cluster.close()


# --- expand ------------------------------------------------------------------------
def test_expand_is_the_cartesian_product_with_stable_names(base):
    cases = expand(base, {"material.friction": [0.1, 0.6], "run.seed": [1, 2, 3]})
    assert len(cases) == 6
    names = [n for n, _ in cases]
    assert len(set(names)) == 6
    assert names[0] == "material.friction=0.1__run.seed=1"
    assert names == [n for n, _ in expand(base, {"material.friction": [0.1, 0.6],
                                                 "run.seed": [1, 2, 3]})]
    combos = {(d["material"]["friction"], d["run"]["seed"]) for _, d in cases}
    assert combos == {(f, s) for f in (0.1, 0.6) for s in (1, 2, 3)}
    assert base["material"]["friction"] == 0.6 and "run" not in base  # base untouched
    for _, d in cases:
        parse_config(d)


def test_expand_index_paths_and_safe_names(base):
    cases = expand(base, {"phase[1].stress": [1e5, 2.5e6], "phase[0].until.steps": [100]})
    assert [d["phase"][1]["stress"] for _, d in cases] == [1e5, 2.5e6]
    assert all(d["phase"][0]["until"] == {"settled": 1e-5, "steps": 100} for _, d in cases)
    assert all(d["phase"][0]["stress"] == 1e6 for _, d in cases)
    assert cases[0][0] == "phase.1.stress=1e5__phase.0.until.steps=100"
    assert cases[1][0].startswith("phase.1.stress=2.5e6")
    cfgs = make_cases(base, {"phase[-1].stress": [3e5]})
    assert cfgs[0][1].phase[1].stress == 3e5
    for name, _ in expand(base, {"phase[0].name": ["a/b c", "x*?"]}):
        assert "/" not in name and " " not in name and "*" not in name


def test_parse_vary_reads_toml_values():
    assert parse_vary("material.friction=0.01,0.6") == ("material.friction", [0.01, 0.6])
    assert parse_vary("phase[2].stress=1e5,1e6") == ("phase[2].stress", [1e5, 1e6])
    key, values = parse_vary("run.seed=1,2,3")
    assert values == [1, 2, 3] and all(type(v) is int for v in values)
    assert parse_vary('phase[0].name="a,b",c')[1] == ["a,b", "c"]
    assert parse_vary("phase[0].approach=true,false")[1] == [True, False]
    for bad in ("material.friction", "material.friction=", "=1,2", "material..x=1",
                "phase[x].stress=1"):
        with pytest.raises(ConfigError, match="--vary"):
            parse_vary(bad)
    with pytest.raises(ConfigError, match="material.friction"):
        parse_vary("material.friction=0.1,0.2.3")


def test_bad_keys_and_values_name_the_case_and_key(base, tmp_path):
    with pytest.raises(ConfigError) as err:
        expand(base, {"material.friction": [0.3, -1.0]})
    msg = str(err.value)
    assert "material.friction=-1" in msg and "material.friction: Input should be" in msg
    with pytest.raises(ConfigError, match=r"material.frictoin: unknown key"):
        expand(base, {"material.frictoin": [0.1]})
    with pytest.raises(ConfigError, match=r"phase\[5\] is out of range"):
        expand(base, {"phase[5].stress": [1e5]})
    with pytest.raises(ConfigError, match="material.friction is not a table|not a table"):
        expand(base, {"material.friction.x": [1]})
    # the command stops before any work: nothing is written
    path = tmp_path / "base.toml"
    path.write_text(tiny())
    out = tmp_path / "out"
    result = CliRunner().invoke(sweep_command, [str(path), "--vary", "material.friction=0.3,-1",
                                                "-o", str(out), "-q"])
    assert result.exit_code == 1
    assert "material.friction" in result.output and not out.exists()


def test_plan_case_decides_from_the_files(tmp_path):
    cfg = loads_config(tiny(extra_phases=""))
    other = loads_config(tiny(extra_phases="", friction=0.3))
    path = tmp_path / "case.h5"
    assert plan_case(path, cfg) == ("run", "new")
    Simulation(cfg).run(results=path, progress=False)
    assert plan_case(path, cfg)[0] == "skip"
    threads = cfg.model_copy(update={"run": cfg.run.model_copy(update={"threads": 1})})
    assert plan_case(path, threads)[0] == "skip"  # run.threads does not change results
    assert plan_case(path, other)[0] == "run"
    with h5py.File(path, "a") as h5:
        h5.attrs["status"] = "failed"
    # the checkpoint stands at the end of the run: nothing to resume, start again
    assert plan_case(path, cfg)[0] == "run"
    checkpoint_path(path).unlink()
    assert plan_case(path, cfg) == ("run", "failed without a usable checkpoint; restarted")
    path.write_bytes(b"not hdf5")
    assert plan_case(path, cfg)[0] == "run"


# --- sweeps on a cluster ---------------------------------------------------------------
def test_sweep_runs_every_case(scheduler, tmp_path):
    base = tomllib.loads(tiny(extra_phases=""))
    cases = make_cases(base, {"phase[0].stress": [2e5, 1e6]})
    results = run_sweep(cases, tmp_path, scheduler=scheduler, progress=False)
    assert [r.name for r in results] == [n for n, _ in cases]
    assert all(r.ok and r.action == "run" for r in results), outcome_table(results)
    stresses = []
    for r, (name, cfg) in zip(results, cases):
        assert r.results == tmp_path / f"{name}.h5"
        res = ipsdem.read_results(r.results)
        assert res.status == "complete" and checkpoint_path(r.results).exists()
        stored = loads_config(res.config)
        assert stored.run.threads == 1
        assert loads_config((tmp_path / f"{name}.toml").read_text()) == stored
        stresses.append(stored.phase[0].stress)
        np.testing.assert_allclose(res["wall_stress"][-1], stored.phase[0].stress, rtol=1e-3)
    assert stresses == [2e5, 1e6]
    table = outcome_table(results)
    assert "2 of 2 cases complete" in table and results[0].name in table


def test_failed_case_is_reported_and_others_complete(scheduler, tmp_path):
    base = tomllib.loads(tiny(extra_phases=MOVE))
    cases = make_cases(base, {"phase[1].velocity": [-0.01, -2000.0]})
    ok, bad = run_sweep(cases, tmp_path, scheduler=scheduler, progress=False)
    assert ok.ok and ipsdem.read_results(ok.results).status == "complete"
    assert bad.status == "failed" and "blow-up" in bad.error
    assert ipsdem.read_results(bad.results).status == "failed"
    table = outcome_table([ok, bad])
    assert "failed" in table and "blow-up" in table and "1 failed" in table


def from_case(source: str) -> str:
    """A case that starts from the saved state of the case ``source`` and holds 100 steps."""
    return checkpoint_sample(f"{source}.h5") + hold_phase(100, name="hold")


def test_a_case_runs_after_the_case_it_starts_from_and_not_after_a_failed_one(scheduler,
                                                                               tmp_path):
    """``depends_on``: "b" starts from "a"'s saved state once "a" is done (one sweep, so
    without waiting for the unrelated cases); "c" depends on a case that blows up and is
    not run, with the reason."""
    cases = [("a", parse_config(tomllib.loads(tiny()), base_dir=tmp_path)),
             ("b", parse_config(tomllib.loads(from_case("a")), base_dir=tmp_path)),
             ("bad", parse_config(tomllib.loads(tiny(extra_phases=MOVE.replace(
                 "-0.01", "-2000.0"))), base_dir=tmp_path)),
             ("c", parse_config(tomllib.loads(from_case("bad")),
                                base_dir=tmp_path))]
    a, b, bad, c = run_sweep(cases, tmp_path, scheduler=scheduler, progress=False,
                             depends_on={"b": "a", "c": "bad"})
    assert a.ok and b.ok and bad.status == "failed"
    first = ipsdem.read_results(a.results)
    then = ipsdem.read_results(b.results)
    # b begins where a ended: its first sample is a's last state
    np.testing.assert_allclose(then["porosity"][0], first["porosity"][-1], rtol=1e-9)
    assert c.status == NOT_RUN and "its dependency bad did not complete" in c.error
    assert not c.results.exists()
    assert "1 failed, 1 not run" in outcome_table([a, b, bad, c])


def test_dependency_order_puts_each_case_after_its_dependency():
    assert dependency_order(["x", "y", "z"], {"x": "z"}) == ["y", "z", "x"]
    with pytest.raises(SweepError, match="'w', which is not a case"):
        dependency_order(["x"], {"x": "w"})
    with pytest.raises(SweepError, match="form a cycle"):
        dependency_order(["x", "y"], {"x": "y", "y": "x"})
    # several dependencies: after all of them
    assert dependency_order(["x", "y", "z"], {"x": ["y", "z"], "y": "z"}) == ["z", "y", "x"]


@pytest.mark.parametrize("name", ["a/../b", "../a", "a//b", "/a", "a b"])
def test_a_case_name_is_safe_file_names_under_the_output_folder(name, tmp_path):
    cfg = parse_config(tomllib.loads(tiny()), base_dir=tmp_path)
    with pytest.raises(SweepError, match="not a safe file name"):
        run_sweep([(name, cfg)], tmp_path, progress=False)


def test_rerun_skips_complete_resumes_checkpoint_restarts_stale(base, scheduler, tmp_path):
    cases = make_cases(base, {"phase[1].stress": [2e5, 5e5, 1e6]})
    first = run_sweep(cases, tmp_path, scheduler=scheduler, progress=False)
    assert all(r.ok for r in first)
    done, part, stale = (r.results for r in first)
    mtime = os.stat(done).st_mtime_ns
    # 'part' stopped after its first phase: results and checkpoint of phase 0 only
    name = cases[1][0]
    full = (tmp_path / f"{name}.toml").read_text()
    prefix = loads_config(full)
    prefix = prefix.model_copy(update={"phase": prefix.phase[:1]})
    Simulation(prefix).run(results=part, progress=False)
    with h5py.File(checkpoint_path(part), "a") as h5:
        h5.attrs["config"] = full
    with h5py.File(part, "a") as h5:
        h5.attrs["config"] = full
        h5.attrs["status"] = "interrupted"
    # 'stale': a file from a killed run without a checkpoint
    checkpoint_path(stale).unlink()
    with h5py.File(stale, "a") as h5:
        h5.attrs["status"] = "running"

    again = run_sweep(cases, tmp_path, scheduler=scheduler, progress=False)
    assert [r.action for r in again] == ["skip", "resume", "run"], outcome_table(again)
    assert all(r.ok for r in again)
    assert os.stat(done).st_mtime_ns == mtime
    res = ipsdem.read_results(part)
    assert res.status == "complete" and set(np.unique(res["phase"])) == {0, 1}
    assert loads_config(res.config).phase[1].stress == 5e5
    assert ipsdem.read_results(stale).status == "complete"
    assert "skipped" in outcome_table(again) and "resumed" in outcome_table(again)


# --- stopping a sweep ----------------------------------------------------------------
def _write_when(path, then, timeout=120.0):
    """A thread that writes ``then`` once ``path`` exists (the run has begun)."""
    def wait():
        t0 = time.monotonic()
        while not path.exists() and time.monotonic() - t0 < timeout:
            time.sleep(0.01)
        then.write_text("")

    thread = threading.Thread(target=wait, daemon=True)
    thread.start()
    return thread


def test_a_case_stops_at_the_stop_file_after_a_checkpoint_and_resumes(tmp_path, monkeypatch):
    """run_case as a worker runs it: the sweep's stop file stops it after a checkpoint
    (status interrupted, not failed); run again, it resumes and completes; a case asked to
    stop before it starts does not start."""
    monkeypatch.setattr(simulation, "STOP_FILE_POLL", 0.0)  # this run lasts a second
    text = tiny(extra_phases=hold_phase(200_000, name="hold"))
    results, stop = tmp_path / "case.h5", stop_file(tmp_path)
    thread = _write_when(checkpoint_path(results), stop)
    stopped = run_case("case", text, str(results), stop=str(stop))
    thread.join()
    assert stopped["status"] == INTERRUPTED and stopped["error"] is None, stopped
    assert ipsdem.read_results(results).status == "interrupted"
    with h5py.File(checkpoint_path(results), "r") as h5:
        step = int(h5.attrs["step"])
    assert 0 < step and f"checkpointed at step {step:,}" == stopped["detail"]
    other = tmp_path / "other.h5"
    idle = run_case("other", text, str(other), stop=str(stop))
    assert (idle["status"], idle["action"]) == (INTERRUPTED, "none") and not other.exists()
    stop.unlink()
    done = run_case("case", text, str(results), stop=str(stop))
    assert (done["status"], done["action"]) == ("complete", "resume"), done
    res = ipsdem.read_results(results)
    assert res.phase_ends[1]["ended_by"] == "steps"
    load_end = res["step"][res["phase"] == 0][-1]
    assert res["step"][-1] - load_end == 200_000  # the hold ran in full across the stop
    table = outcome_table([CaseResult(name="a", action="run", status=INTERRUPTED,
                                      results=results)])
    assert "0 of 1 cases complete, 1 stopped" in table and "failed" not in table


def test_a_stop_file_made_by_hand_stops_the_sweep_and_its_dependents(scheduler, tmp_path):
    """``touch OUT/STOP`` on a cluster of one's own: the running case checkpoints and stops,
    the case that starts from it does not start, and the sweep says it was stopped (not
    failed) and removes the file."""
    text = tiny(extra_phases=hold_phase(3_000_000, name="hold"))
    cases = [("first", loads_config(text)),
             ("second", loads_config(checkpoint_sample(tmp_path / "first.h5")
                                     + hold_phase(100, name="more")))]
    thread = _write_when(checkpoint_path(tmp_path / "first.h5"), stop_file(tmp_path))
    with pytest.raises(SweepInterrupted) as stopped:
        run_sweep(cases, tmp_path, scheduler=scheduler, progress=False,
                  depends_on={"second": "first"})
    thread.join()
    got = {r.name: r for r in stopped.value.outcomes}
    assert got["first"].status == got["second"].status == INTERRUPTED, got
    assert got["second"].detail == "not started: the sweep was asked to stop"
    assert ipsdem.read_results(tmp_path / "first.h5").status == "interrupted"
    assert not (tmp_path / "second.h5").exists() and not stop_file(tmp_path).exists()
    assert "2 stopped" in outcome_table(stopped.value.outcomes)


@pytest.mark.slow
def test_ctrl_c_stops_a_sweep_with_every_running_case_checkpointed(tmp_path):
    """Ctrl-C in a terminal reaches every process of the foreground group, the local
    cluster's workers too: they ignore it, the client asks the runs to stop through the
    stop file, and each writes its checkpoint; the command exits 130 with the table."""
    path, out = tmp_path / "base.toml", tmp_path / "out"
    path.write_text(tiny(extra_phases=hold_phase(5_000_000, name="hold")))
    proc = subprocess.Popen(
        [sys.executable, "-m", "ipsdem.cli", "sweep", str(path), "--vary", "run.seed=1,2,3",
         "-o", str(out), "--workers", "2", "-q"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
        # a shell's background job ignores SIGINT, and so would the run it starts
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        ckpts = [checkpoint_path(out / f"run.seed={k}.h5") for k in (1, 2)]
        t0 = time.monotonic()
        while not all(c.exists() for c in ckpts):
            assert proc.poll() is None and time.monotonic() - t0 < 240, proc.stderr.read()
            time.sleep(0.1)
        time.sleep(2.0)  # part way into the runs
        os.killpg(proc.pid, signal.SIGINT)
        output, err = proc.communicate(timeout=180)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "stopped; run the same command again" in err
    assert "3 stopped" in output and "not started" in output, output
    for k in (1, 2):
        results = out / f"run.seed={k}.h5"
        assert ipsdem.read_results(results).status == "interrupted"
        with h5py.File(checkpoint_path(results), "r") as h5:
            step = int(h5.attrs["step"])
        assert f"checkpointed at step {step:,}" in output
        assert plan_case(results, loads_config((out / f"run.seed={k}.toml").read_text()))[0] \
            == "resume"
    assert not stop_file(out).exists()  # removed once every case had stopped


def test_a_run_reports_where_it_stands_without_changing_its_results(tmp_path, monkeypatch):
    """A sweep's progress: the run tells its report its phase, step and porosity every so
    often; the results are those of a run without one, bit for bit."""
    monkeypatch.setattr(simulation, "REPORT_EVERY", 0.0)
    cfg = loads_config(tiny())
    heard = []
    Simulation(cfg).run(tmp_path / "a.h5", progress=False, report=heard.append)
    Simulation(cfg).run(tmp_path / "b.h5", progress=False)
    a, b = ipsdem.read_results(tmp_path / "a.h5"), ipsdem.read_results(tmp_path / "b.h5")
    for name in a.timeseries:
        assert np.array_equal(a[name], b[name], equal_nan=True), name
    assert [w["phase"] for w in heard[:1]] == ["load"] and heard[-1]["phase"] == "hold"
    steps = [w["step"] for w in heard]
    assert steps == sorted(steps) and steps[-1] <= a["step"][-1]
    assert all(0.0 < w["porosity"] < 1.0 for w in heard)

    def broken(where):
        raise RuntimeError("the client went away")

    Simulation(cfg).run(tmp_path / "c.h5", progress=False, report=broken)  # runs on
    assert np.array_equal(ipsdem.read_results(tmp_path / "c.h5")["porosity"], a["porosity"])


# --- the command -------------------------------------------------------------------
def test_command_runs_sweep_and_exits_nonzero_on_failure(scheduler, tmp_path):
    path = tmp_path / "base.toml"
    path.write_text(tiny(extra_phases=MOVE))
    out = tmp_path / "out"
    runner = CliRunner()
    args = [str(path), "-o", str(out), "--scheduler", scheduler, "-q"]
    good = runner.invoke(sweep_command, args + ["--vary", "material.friction=0.3,0.6"])
    assert good.exit_code == 0, good.output
    assert "2 of 2 cases complete" in good.output
    assert (out / "material.friction=0.3.h5").exists()
    again = runner.invoke(sweep_command, args + ["--vary", "material.friction=0.3,0.6"])
    assert again.exit_code == 0 and again.output.count("skipped") == 2, again.output
    bad = runner.invoke(sweep_command, args + ["--vary", "phase[1].velocity=-0.01,-2000"])
    assert bad.exit_code == 1
    assert "blow-up" in bad.output and "1 of 2 cases failed" in bad.output


def test_command_local_cluster(tmp_path):
    path = tmp_path / "base.toml"
    path.write_text(tiny(extra_phases=""))
    out = tmp_path / "out"
    result = CliRunner().invoke(sweep_command, [str(path), "--vary", "run.seed=1", "-o", str(out),
                                                "--workers", "1"])
    assert result.exit_code == 0, result.output
    assert "1 of 1 cases complete" in result.output
    assert ipsdem.read_results(out / "run.seed=1.h5").status == "complete"


def test_command_help_and_usage(tmp_path):
    result = CliRunner().invoke(sweep_command, ["--help"])
    assert result.exit_code == 0
    for option in ("--vary", "--output", "--scheduler", "--workers", "--quiet"):
        assert option in result.output
    path = tmp_path / "base.toml"
    path.write_text(tiny())
    both = CliRunner().invoke(sweep_command, [str(path), "--vary", "run.seed=1", "-o",
                                              str(tmp_path / "o"), "--scheduler",
                                              "tcp://127.0.0.1:1", "--workers", "2"])
    assert both.exit_code == 2 and "--workers" in both.output
    twice = CliRunner().invoke(sweep_command, [str(path), "--vary", "run.seed=1", "--vary",
                                               "run.seed=2", "-o", str(tmp_path / "o")])
    assert twice.exit_code == 1 and "given twice" in twice.output
