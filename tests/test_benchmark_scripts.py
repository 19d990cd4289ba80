"""The benchmark scripts run on the current code (a few steps each: their figures are not checked).

A benchmark that no longer runs (a kernel's arguments changed under it) is caught
here rather than when its figure is next needed.
"""

import json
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
         "--json", str(out))
    rows = json.loads(out.read_text())
    text = json.dumps(rows)
    assert "1 thread" in text and "2 threads" in text


@pytest.mark.slow
def test_scaling_on_two_small_sizes(tmp_path):
    out = tmp_path / "sc.json"
    _run("scaling.py", "--sizes", "1000,4500", "--steps", "5", "--repeat", "1", "--warmup", "2",
         "--threads", "1", "--no-memory", "--no-compile-check", "--json", str(out))
    assert out.stat().st_size > 0
