"""The benchmark scripts and the harness run on the current code (a few steps each: their
figures are not checked).

A benchmark that no longer runs (a kernel's arguments changed under it) is caught
here rather than when its figure is next needed.  The harness runs its quick mode end to
end into a temporary records file, and the report is written from it; the report's
ratios and checks are tested on made-up records (no figure of a machine).
"""

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"
ROOT = BENCH.parent


@pytest.fixture
def bench_modules():
    """benchmarks/ importable (harness, report, cases, common), as its scripts see it."""
    sys.path.insert(0, str(BENCH))
    try:
        import harness
        import report

        yield harness, report
    finally:
        sys.path.remove(str(BENCH))


def _run(script: str, *args: str) -> str:
    out = subprocess.run([sys.executable, str(BENCH / script), *args], cwd=BENCH,
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    return out.stdout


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

    # the harness's creep kind, on the same sample, from a case table of its own
    table = tmp_path / "cases.toml"
    table.write_text(f"""
[case.creep_small]
kind = "creep"
set = "B"
threads = 1
sample = "{tmp_path / 'made.h5'}"
dir = "{tmp_path / 'harness'}"
repeats = 1
quick = {{ creep_steps = 1000 }}

[[case.creep_small.check]]
max = 300
""")
    records = tmp_path / "records.jsonl"
    _run("run.py", "--quick", "--cases-file", str(table), "--records", str(records))
    recs = {r["metric"]: r for r in map(json.loads, records.read_text().splitlines())}
    timed, whole = recs["timed_s"], recs["process_s"]
    assert timed["status"] == whole["status"] == "ok" and timed["case"] == "creep_small"
    assert timed["params"]["steps"] == 1000 and timed["params"]["timed_share"] == 1.0
    assert whole["value"] > timed["value"] > 0.0 and timed["unit"] == "s"
    assert timed["checks"] == [{"max": 300}] and whole["checks"] == []


# --------------------------------------------------------------------------- the harness

RECORD_FIELDS = {"case", "metric", "value", "unit", "better", "repeats", "min", "max", "values",
                 "status", "note", "kind", "group", "what", "params", "checks", "quick", "run",
                 "commit", "dirty", "host", "date", "machine", "load_start", "load_end",
                 "cores_start", "cores_end"}


def test_harness_quick_run_writes_records_and_the_report_reads_them(tmp_path):
    records = tmp_path / "records.jsonl"
    text = _run("run.py", "--quick", "--cases", "ipsdem_1t,short_run,scaling,memory,cli_help,shear_strain1_2t",
                "--records", str(records), "--lammps-venv", str(tmp_path / "no-lammps"))
    recs = [json.loads(line) for line in records.read_text().splitlines()]
    assert all(set(r) >= RECORD_FIELDS for r in recs)
    assert len({r["run"] for r in recs}) == 1 and all(r["quick"] for r in recs)
    by = {(r["case"], r["metric"]): r for r in recs}
    # ipsdem_1t brings its baselines, the LAMMPS 1-core cases: skipped, LAMMPS is absent
    for case in ("lammps_1core", "lammps_granular_1core", "lammps_small_skin_1core"):
        rec = by[(case, "particle_steps_per_s")]
        assert rec["status"] == "skipped" and "LAMMPS not found" in rec["note"]
        assert rec["value"] is None and rec["repeats"] == 0
    # a whole strain (quick: 0.001) is sheared, and the wall time taken over the strain reached
    shear = by[("shear_strain1_2t", "strain1_s")]
    if shear["status"] == "ok":  # skipped where numba has one thread
        assert shear["params"]["strain_reached"] == pytest.approx(0.001, rel=0.02)
        assert abs(shear["params"]["steps_timed"]
                   - 0.001 * shear["params"]["steps_per_strain"]) <= 1.0
    cli = by[("cli_help", "process_s")]
    assert cli["status"] == "ok" and 0.0 < cli["value"] < 30.0 and cli["unit"] == "s"
    tp = by[("ipsdem_1t", "particle_steps_per_s")]
    assert tp["status"] == "ok" and tp["unit"] == "particle-steps/s" and tp["repeats"] == 2
    assert len(tp["values"]) == 2 and tp["min"] <= tp["value"] <= tp["max"]
    assert all(math.isfinite(v) and v > 0 for v in tp["values"])
    assert tp["params"]["n"] == 4500 and tp["params"]["steps"] == 20
    assert tp["checks"][0]["min"] == 1.0 and "lammps_1core" in tp["checks"][0]["against"]
    # the short run: start-up = the whole process - the run's own wall time
    start, whole, run = (by[("short_run", m)] for m in ("startup_s", "process_s", "run_s"))
    assert start["value"] == pytest.approx(whole["value"] - run["value"])
    assert 0.0 < run["value"] < whole["value"] and start["unit"] == "s"
    assert start["checks"] == [{"what": start["checks"][0]["what"], "metric": "startup_s",
                                "max": 0.5}]
    # scaling in N: the quick sizes, with the 4,500-sphere baseline of the same threads
    sc = by[("scaling_n9000_1t", "ns_per_particle_step")]
    assert sc["params"]["n"] == 9000 and sc["value"] > 0
    assert sc["checks"][0]["against"] == ["scaling_n4500_1t"]
    assert by[("scaling_n4500_1t", "ns_per_particle_step")]["checks"] == []
    # memory per sphere, against its absolute target
    mem = by[("memory_n4500", "bytes_per_sphere")]
    assert mem["status"] == "ok" and mem["unit"] == "B" and mem["value"] > 0
    assert mem["checks"][0]["max"] == 2048 and mem["params"]["method"] in ("hwm", "maxrss")
    # the machine and the probe at the start and the end
    rec = recs[0]
    assert {"model", "llvm_cpu", "vectors", "cores", "cpus", "threading_layer"} <= set(
        rec["machine"])
    assert len(rec["load_start"]) == 3 and len(rec["load_end"]) == 3
    for probe in (rec["cores_start"], rec["cores_end"]):
        assert set(probe) in (set(), {"port_bound", "latency_bound"})
    assert len(rec["commit"]) == 40 and "skipped" in text

    out = tmp_path / "RESULTS.md"
    _run("report.py", "--records", str(records), "--out", str(out), "--include-quick")
    page = out.read_text()
    assert len(page.splitlines()) < 150
    assert "## Latest run" in page and "Quick run" in page and "archive.md" in page
    assert "`ipsdem_1t`" in page and "`scaling_n9000_1t`" in page and "startup_s" in page
    assert "no baseline: lammps_1core" in page and "- skipped: `lammps_1core`" in page
    # quick records are no figures: without --include-quick the page has none
    _run("report.py", "--records", str(records), "--out", str(out))
    assert "No records have been taken with this harness yet" in out.read_text()


def _record(case, value, values, run, date, better="higher", unit="particle-steps/s",
            checks=(), status="ok", note="", metric="particle_steps_per_s"):
    return {"case": case, "metric": metric, "value": value, "unit": unit, "better": better,
            "repeats": len(values), "min": min(values, default=None),
            "max": max(values, default=None), "values": list(values), "status": status,
            "note": note, "kind": "throughput", "group": case, "what": f"the {case} case",
            "params": {"n": 4500}, "checks": list(checks), "quick": False, "run": run,
            "commit": "0" * 40, "dirty": False, "host": "h", "date": date,
            "machine": {"model": "CPU", "llvm_cpu": "znver3", "vectors": "AVX2"},
            "load_start": [0.1, 0.1, 0.1], "load_end": [0.2, 0.2, 0.2],
            "cores_start": {"port_bound": 1.9, "latency_bound": 2.0},
            "cores_end": {"port_bound": 1.2, "latency_bound": 2.0}}


def test_report_ratios_are_taken_round_by_round_against_the_best_baseline_of_the_run(
        tmp_path, bench_modules):
    harness, report = bench_modules
    vs_lammps = {"what": "over LAMMPS", "against": ["lmp_a", "lmp_b", "lmp_c"], "min": 1.0}
    startup = {"what": "start-up", "max": 0.5}
    M = 1e6
    old = [_record("ips", 10 * M, [10 * M, 10 * M], "r1", "2026-01-01T00:00:00Z",
                   checks=[vs_lammps]),
           _record("lmp_a", 20 * M, [20 * M, 20 * M], "r1", "2026-01-01T00:00:00Z")]
    new = [_record("ips", 12 * M, [11 * M, 13 * M], "r2", "2026-01-02T00:00:00Z",
                   checks=[vs_lammps]),
           _record("lmp_a", 8 * M, [8 * M, 8 * M], "r2", "2026-01-02T00:00:00Z"),
           _record("lmp_b", 10 * M, [10 * M, 13 * M], "r2", "2026-01-02T00:00:00Z"),
           _record("lmp_c", None, [], "r2", "2026-01-02T00:00:00Z", status="skipped",
                   note="no mpirun beside lmp"),
           _record("start", 0.4, [0.3, 0.4, 0.6], "r2", "2026-01-02T00:00:00Z",
                   better="lower", unit="s", metric="startup_s", checks=[startup])]
    index = {(r["case"], r["metric"]): r for r in new}
    ev = harness.evaluate_check(new[0], vs_lammps, index)
    # the best baseline by median (lmp_b), each round against that round's best
    assert ev["against"] == "lmp_b" and ev["value"] == pytest.approx(1.2)
    assert (ev["low"], ev["high"]) == pytest.approx((1.0, 11.0 / 10.0))
    assert ev["met"] is True and ev["target"] == ">= 1"
    ev = harness.evaluate_check(new[-1], startup, index)
    assert ev["value"] == 0.4 and ev["met"] is True and ev["target"] == "<= 0.5 s"
    assert (ev["low"], ev["high"]) == (0.3, 0.6)
    ev = harness.evaluate_check(old[0], vs_lammps, {(r["case"], r["metric"]): r for r in old})
    assert ev["value"] == pytest.approx(0.5) and ev["met"] is False
    ev = harness.evaluate_check(new[0], {"against": ["lmp_c", "nothing"]}, index)
    assert ev["value"] is None and "lmp_c skipped: no mpirun" in ev["note"]
    assert "nothing not run" in ev["note"]

    path = tmp_path / "records.jsonl"
    harness.append_records(old + new, path)
    assert harness.read_records(path) == old + new
    page = report.render(harness.read_records(path), path)
    lines = page.splitlines()
    assert len(lines) < 150
    latest = page[page.index("## Latest run"):page.index("## Earlier runs")]
    assert "2026-01-02T00:00:00Z" in latest
    assert "| 1.20 | 1.00 .. 1.10 | `lmp_b` | >= 1 | **met** |" in latest
    assert "| 0.400 s | 0.300 s .. 0.600 s |  | <= 0.5 s | **met** |" in latest
    assert "- skipped: `lmp_c` (no mpirun beside lmp)" in latest
    assert "12.000 M" in latest and "1.20 (`lmp_b`)" in latest
    earlier = page[page.index("## Earlier runs"):]
    assert "2026-01-01T00:00:00Z" in earlier
    assert "| 0 of 1 | `ips` particle_steps_per_s |" in earlier


def test_report_without_records_points_to_the_archive(tmp_path, bench_modules):
    harness, report = bench_modules
    page = report.render([], tmp_path / "records.jsonl")
    assert "No records have been taken with this harness yet" in page
    assert "[archive.md](archive.md)" in page
    assert "<= 0.5 s" in page and ">= 1.5" in page  # the targets, from cases.toml
    assert "M particle-steps" not in page and " ns" not in page


def test_results_page_is_the_report_of_the_records(bench_modules):
    """RESULTS.md is written by report.py from records.jsonl, never by hand."""
    harness, report = bench_modules
    expected = report.render(harness.read_records(harness.RECORDS), harness.RECORDS)
    assert (BENCH / "RESULTS.md").read_text() == expected, \
        "benchmarks/RESULTS.md is stale: run python benchmarks/report.py"
    assert (BENCH / "archive.md").is_file()


def test_the_case_table_builds_and_selects_baselines(bench_modules):
    harness, _ = bench_modules
    from cases import KINDS, build

    table = harness.read_table()
    for quick in (False, True):
        specs = harness.expand_cases(table, quick=quick)
        ctx = harness.Context(quick=quick)
        for name, spec in specs.items():
            case = build(name, spec, ctx)
            assert case.metrics and case.repeats >= 1 and spec["kind"] in KINDS
            for check in case.checks:
                assert set(check.get("against", [])) <= set(specs), (name, check)
                assert check.get("metric", case.metrics[0].name) in {
                    m.name for m in case.metrics}
    specs = harness.expand_cases(table)
    assert {"scaling_n4500_1t", "scaling_n200000_2t", "memory_n200000"} <= set(specs)
    assert specs["scaling_n18000_2t"]["check"][0]["against"] == ["scaling_n4500_2t"]
    default = harness.select(specs, None)
    assert "creep_B" not in default and "ipsdem_1t" in default and "short_run" in default
    assert harness.select(specs, ["ipsdem_2t"]) == [
        "ipsdem_1t", "ipsdem_2t", "lammps_omp_2", "lammps_mpi_2", "lammps_small_skin_mpi_2"]
    assert harness.select(specs, ["ipsdem_2t"], baselines=False) == ["ipsdem_2t"]
    assert set(harness.select(specs, ["memory"])) == {"memory_n4500", "memory_n72000",
                                                      "memory_n200000"}
    assert set(harness.select(specs, ["lammps"])) == {n for n, spec in specs.items()
                                                      if spec["kind"] == "lammps"}
    assert "whole_lammps_mpi_2" in harness.select(specs, ["lammps"])
    # the whole-process comparison brings its LAMMPS baseline along
    assert harness.select(specs, ["whole_ipsdem_2t"]) == ["whole_ipsdem_2t",
                                                         "whole_lammps_mpi_2"]
    with pytest.raises(KeyError):
        harness.select(specs, ["no_such_case"])


def test_benchmark_state_is_built_by_the_config_code(bench_modules):
    """common.make_state: ipsdem's config and simulation code, with the benchmark's material
    (the packed parameters the archive's figures ran with)."""
    import numpy as np
    from common import PS_C, PS_Z, STIFFNESS, lattice_packing, make_state, time_step

    from ipsdem.engine import params as P
    from ipsdem.engine.neighbors import MARGIN_OF_SKIN

    p = lattice_packing(4, 4, 4)
    st = make_state(p)
    par, box = st.par, st.box
    assert par[P.KN] == par[P.KS] == par[P.KWN] == par[P.KWS] == STIFFNESS
    assert par[P.MU] == 0.6 and par[P.MUW] == 0.0 and par[P.GRAVITY] == par[P.DAMPING] == 0.0
    assert par[P.DT] == pytest.approx(time_step(p.r), rel=1e-14)
    assert par[P.SKIN] == pytest.approx(0.2 * p.r.min()) and par[P.MAX_SPEED] == 1e6
    assert par[P.MARGIN] == pytest.approx(MARGIN_OF_SKIN * par[P.SKIN])
    assert par[P.PS_LAW] == P.PS_DIFFUSION and par[P.PS_C] == PS_C and par[P.PS_Z] == PS_Z
    assert par[P.PS_UPDATE] == P.PS_UPDATE_EXPLICIT
    assert box[P.TOP_MODE] == P.TOP_FIXED and box[P.LATERAL] == P.LATERAL_PERIODIC
    assert (box[P.LX], box[P.ZBOT], box[P.ZTOP]) == (p.lx, p.zbot, p.ztop)
    np.testing.assert_array_equal(st.particles.by_id(st.particles.x), p.x)
    one = make_state(p, pressure_solution=False, inner_list=False, update="implicit")
    assert one.par[P.MARGIN] == 0.0 and one.par[P.PS_LAW] == P.PS_OFF
    assert np.count_nonzero(one.work.pfn > 0) == np.count_nonzero(st.work.pfn > 0) > 0
