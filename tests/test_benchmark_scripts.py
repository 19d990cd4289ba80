"""The benchmark scripts run on the current code (a few steps each: their figures are not checked).

A benchmark that no longer runs (a kernel's arguments changed under it) is caught
here rather than when its figure is next needed.
"""

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"


def _run(script: str, *args: str) -> str:
    out = subprocess.run([sys.executable, str(BENCH / script), *args], cwd=BENCH,
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    return out.stdout


def test_step_split_times_the_pair_pass_and_the_rest():
    text = _run("step_split.py", "--steps", "3", "--repeat", "1")
    assert "4500 spheres" in text
    assert "ns per pair" in text and "ns per sphere" in text


def test_throughput_without_lammps_reports_both_thread_counts(tmp_path):
    out = tmp_path / "tp.json"
    _run("throughput.py", "--no-lammps", "--steps", "20", "--repeat", "1", "--warmup", "2",
         "--one-list", "--json", str(out))
    result = json.loads(out.read_text())
    rates = result["rates"]
    for threads in ("1 thread", "2 threads"):
        for rows in ("", "one list, "):
            timed = rates[f"pressure solution on, {rows}{threads}"]
            assert len(timed) == 1 and all(math.isfinite(v) and v > 0 for v in timed)
    # the probe of whether the 2 threads had a core each: both loops timed, or none where
    # 2 threads cannot run
    for probe in (result["cores_start"], result["cores_end"]):
        assert set(probe) in (set(), {"port_bound", "latency_bound"})
        assert all(math.isfinite(v) and 0.0 < v < 4.0 for v in probe.values())


@pytest.mark.slow
def test_scaling_on_two_small_sizes(tmp_path):
    out = tmp_path / "sc.json"
    _run("scaling.py", "--sizes", "1000,4500", "--steps", "5", "--repeat", "1", "--warmup", "2",
         "--threads", "1", "--no-memory", "--no-compile-check", "--json", str(out))
    result = json.loads(out.read_text())
    assert result["sizes"]["1000"]["n"] == 998  # the periodic crop, reloaded
    assert result["sizes"]["4500"]["n"] == 4500
    for size in ("1000", "4500"):
        per_ps = result["timing"][size]["1"]["per_ps"]
        assert math.isfinite(per_ps) and per_ps > 0


def test_creep_timing_runs_a_short_creep_and_times_from_a_porosity(tmp_path):
    from click.testing import CliRunner
    from conftest import lattice_config

    import ipsdem
    from ipsdem.cli import main

    # a small periodic lattice as the sample, then set B's creep from it, stopped early
    cfg = tmp_path / "lattice.toml"
    cfg.write_text(lattice_config(nx=3, ny=3, nz=4, output="[output]\nsample_every = 100"))
    made = CliRunner().invoke(main, ["run", str(cfg), "-o", str(tmp_path / "made.h5"), "-q"])
    assert made.exit_code == 0, made.output
    out = tmp_path / "t.json"
    text = _run("creep_timing.py", "--sample", str(tmp_path / "made.h5"), "--creep-steps", "3000",
                "--threads", "1", "--dir", str(tmp_path / "runs"), "--json", str(out))
    result = json.loads(out.read_text())
    creep = result["creep"]
    assert result["set"] == "B" and creep["steps"] == 3000
    assert creep["whole_seconds"] >= creep["run_seconds"] >= 0.0
    assert creep["timed_share"] == 1.0 and "target_seconds" not in result
    assert "no target applies" in text and "cores at start:" in text

    # set A's part from 40 %: the share of the steps from the first sample at or below a level
    sys.path.insert(0, str(BENCH))
    try:
        from creep_timing import timed_share
    finally:
        sys.path.remove(str(BENCH))
    path = tmp_path / "runs" / "creep_B.h5"
    res = ipsdem.read_results(path)
    step, phi = res["step"], res["porosity"]
    assert len(step) == 4 and step[-1] - step[0] == 3000  # creep_B samples every 1,000 steps
    k = 2
    share, first = timed_share(path, float(phi[:k + 1].min()))
    assert first <= step[k] and share == (step[-1] - first) / 3000 and 0.0 < share < 1.0
    assert timed_share(path, float(phi.min()) - 1e-6) == (0.0, None)
    assert timed_share(path, None) == (1.0, None)
