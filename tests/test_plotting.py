"""Summaries, figures and the HTML report on synthetic set directories with known answers,
and the plots of one real (tiny) run."""

import json
import math

import numpy as np
import pytest
from click.testing import CliRunner

from ipsdem.analysis.rates import strain_from_porosity
from ipsdem.experiments.report import report_command, write_report
from ipsdem.experiments.summary import load_set, summarize
from ipsdem.io.results import TIMESERIES, ResultsWriter
from ipsdem.model.config import loads_config
from ipsdem.model.kinetics import z_from_material
from ipsdem.plotting import make_figures, plot_run
from ipsdem.plotting.run_plot import plot_command, slice_circles
from ipsdem.runs.simulation import Simulation

from conftest import creep_phase, lattice_config

COLUMNS = TIMESERIES + ("time_star", "axial_strain_rate_star", "z_model")
REAL_COLUMNS = COLUMNS + ("time_real", "axial_strain_rate_real")
PHI0, PHI_INF = 0.40, 0.25
Z = 1e-13


def relaxation_series(k, x_end=2.5, n=1500):
    """``phi(t*) = phi_inf + (phi0 - phi_inf) exp(-k t*)``, so rate* ~ k at every porosity."""
    tstar = np.linspace(0.0, x_end / k, n)
    return tstar, PHI_INF + (PHI0 - PHI_INF) * np.exp(-k * tstar)


def exact_rate_star(phi, k):
    """With the strain counted from PHI0 + 0.01 as write_run does."""
    return k * (1 - PHI0 - 0.01) * (phi - PHI_INF) / (1 - phi) ** 2


def snapshot_data(rng, n, radii, porosity, scale=1.0, spread=0.5, nc=None):
    """Particles at random and contacts with vertical forces: mean stress ~ scale."""
    nc = nc or 3 * n
    i = rng.integers(0, n, nc)
    j = (i + rng.integers(1, n, nc)) % n
    fz = scale * rng.lognormal(0.0, spread, nc)
    fn = np.zeros((nc, 3))
    fn[:, 2] = fz
    particles = {"position": rng.uniform(0, 10, (n, 3)), "radius": np.asarray(radii, float),
                 "velocity": np.zeros((n, 3))}
    contacts = {"i": i, "j": j, "normal_force": fn, "tangential_force": np.zeros((nc, 3)),
                "overlap": np.full(nc, 0.01), "dissolved_overlap": np.zeros(nc),
                "contact_area": np.ones(nc)}
    return particles, contacts, porosity


def write_run(path, tstar, phi, *, stress, r_min=1.0, z=Z, omega=None, snapshots=(),
              real=None, n_pre=20, config=""):
    """A results file: a dry phase (z_model = 0), then pressure solution with the given series.

    Model time ``t = t* r_min^3 / (Z sigma)`` (fixed Z); ``real`` = (z_real, r_real) adds
    the real clock.
    """
    columns = REAL_COLUMNS if real else COLUMNS
    t = tstar * r_min**3 / (z * stress)
    pre = np.linspace(0.0, 1.0, n_pre, endpoint=False)
    phi_pre = PHI0 + 0.01 - 0.01 * pre
    n_ps = t.size
    series = {name: np.zeros(n_pre + n_ps) for name in columns}
    series["time"] = np.concatenate([pre - 1.0, t])
    series["step"] = np.arange(n_pre + n_ps)
    series["porosity"] = np.concatenate([phi_pre, phi])
    series["axial_strain"] = strain_from_porosity(series["porosity"], PHI0 + 0.01)
    series["wall_stress"][:] = stress
    series["phase"] = np.concatenate([np.zeros(n_pre), np.ones(n_ps)])
    series["coordination"][:] = 5.0
    series["omega"] = np.concatenate([np.ones(n_pre), np.ones(n_ps) if omega is None else omega])
    series["time_star"] = np.concatenate([np.zeros(n_pre), tstar])
    series["axial_strain_rate_star"][:n_pre] = math.nan
    series["z_model"] = np.concatenate([np.zeros(n_pre), np.full(n_ps, z)])
    if real:
        z_real, r_real = real
        series["time_real"] = np.concatenate(
            [np.zeros(n_pre), t * (z / r_min**3) / (z_real / r_real**3)])
    with ResultsWriter(path, config, ["load", "creep"], columns) as w:
        # the whole series at once into the writer's datasets (as ResultsWriter.rebuild does)
        for name, arr in series.items():
            ds = w.h5["timeseries"][name]
            ds.resize((arr.size,))
            ds[:] = arr
        for particles, contacts, p in snapshots:
            w.snapshot(particles, contacts, {"time": 0.0, "porosity": p, "step": 0, "phase": 1})


def write_manifest(set_dir, key, runs, real=None, quick=True):
    manifest = {"set": key, "quick": quick, "title": f"Set {key}: synthetic test", "runs": [
        {"name": name, "results": f"{name}.h5", "params": params, "status": "complete",
         "wall_seconds": 10.0, "steps": 1000} for name, params in runs]}
    if real:
        manifest["real"] = real
    (set_dir / "manifest.json").write_text(json.dumps(manifest))
    return set_dir


# ------------------------------------------------------------------ synthetic sets
def make_set_b(root, n=1.0, x_end=2.5, friction_factor=3.0, config=""):
    """rate/Z ~ stress^n at both frictions, mu = 0.6 slower by ``friction_factor``."""
    d = root / "B"
    d.mkdir(parents=True)
    runs = []
    for mu in (0.01, 0.6):
        for s in (1e5, 3.2e5, 1e6):
            k = (s / 1e6) ** (n - 1) / (friction_factor if mu == 0.6 else 1.0)
            name = f"B_stress={s:g}_friction={mu}"
            tstar, phi = relaxation_series(k, x_end, n=1200 + int(s / 1e4))
            write_run(d / f"{name}.h5", tstar, phi, stress=s, r_min=0.5, config=config)
            runs.append((name, {"stress": s, "friction": mu, "radius": 0.5, "count": 400}))
    return write_manifest(d, "B", runs)


def make_set_c(root, m=-3.0):
    d = root / "C"
    d.mkdir()
    runs = []
    for mu in (0.01, 0.6):
        for r in (0.1, 0.32, 1.0):
            k = r ** (m + 3) / (3.0 if mu == 0.6 else 1.0)
            name = f"C_radius={r:g}_friction={mu}"
            tstar, phi = relaxation_series(k)
            write_run(d / f"{name}.h5", tstar, phi, stress=1e6, r_min=r, z=1e-14)
            runs.append((name, {"radius": r, "friction": mu, "stress": 1e6}))
    return write_manifest(d, "C", runs)


def make_set_d(root, drop=0.5, drops=None):
    """log10 rate(0.01) - log10 rate(1.0) = drop at every porosity; with ``drops``, one
    sample (seed) a drop, named as the quick preset names them."""
    d = root / "D"
    d.mkdir()
    runs = []
    for seed, dr in enumerate(drops or [drop], start=1):
        tag = f"_seed={seed}" if drops else ""
        seeded = {"seed": seed} if drops else {}
        runs.append((f"D_sample{tag}", {"friction": 0.01, "role": "sample", "count": 400,
                                         **seeded}))
        with ResultsWriter(d / f"D_sample{tag}.h5", "", ["settle"], COLUMNS) as w:  # dry
            for k in range(5):
                w.append({name: 0.0 for name in COLUMNS} | {"time": k, "step": 10 * k,
                                                            "porosity": 0.42 - k * 1e-3})
        for mu in (0.01, 0.1, 1.0):
            k = 10 ** (-dr * math.log10(mu / 0.01) / 2)
            tstar, phi = relaxation_series(k)
            write_run(d / f"D_friction={mu}{tag}.h5", tstar, phi, stress=1e6)
            runs.append((f"D_friction={mu}{tag}", {"friction": mu, "stress": 1e6, **seeded}))
    return write_manifest(d, "D", runs)


def e_rate(phi, cv, cross=0.32):
    """Mean-radius rate* of size distribution cv: all cross at ``cross`` (32 %)."""
    return 0.5 * (phi - 0.2) ** 2 * np.exp(20.0 * cv * (phi - cross))


def make_set_e(root, rng, reach=0.22, crosses=None):
    """With ``crosses``, one sample (seed) a rate crossover, named as the quick preset
    names them."""
    d = root / "E"
    d.mkdir()
    runs = []
    for (seed, cross), cv in ((sc, cv) for sc in enumerate(crosses or [0.32], start=1)
                              for cv in (0.0, 0.2, 0.4)):
        n = 300
        radii = np.clip(rng.normal(1.0, cv, n), 1 - 2 * cv, 1 + 2 * cv) if cv else np.ones(n)
        r_min, r_mean = radii.min(), radii.mean()
        # integrate dt*_mean = de / rate over a fine porosity grid (e = strain at phi0)
        fine = np.linspace(PHI0, reach, 20001)
        e = strain_from_porosity(fine, PHI0)
        dt = np.diff(e) / (0.5 * (e_rate(fine[1:], cv, cross) + e_rate(fine[:-1], cv, cross)))
        t_mean = np.concatenate([[0.0], np.cumsum(dt)])
        # written rate* uses r_min: rate* = rate*_mean (r_min / r_mean)^3
        tstar = t_mean * (r_mean / r_min) ** 3
        pick = np.linspace(0, fine.size - 1, 2500).astype(int)
        omega = 1e6 * (fine[pick] - 0.15) * np.exp(15.0 * cv * (fine[pick] - 0.27))
        snaps = [snapshot_data(rng, n, radii, p, scale=s, spread=w)
                 for p, s, w in ((0.35, 1.0, 0.8), (0.30, 0.7, 0.5), (0.25, 0.5, 0.3))]
        name = f"E_cv={cv:g}" + (f"_seed={seed}" if crosses else "")
        write_run(d / f"{name}.h5", tstar[pick], fine[pick], stress=5e6, r_min=r_min,
                  omega=omega, snapshots=snaps)
        runs.append((name, {"cv": cv, "stress": 5e6, "friction": 0.6,
                            **({"seed": seed} if crosses else {})}))
    return write_manifest(d, "E", runs)


REAL = {"radius": 31.5e-6, "temperature": 313.15, "material": "halite"}
A_K = 2.0


def make_set_a(root, x_end=2.5):
    d = root / "A"
    d.mkdir()
    tstar, phi = relaxation_series(A_K, x_end)
    write_run(d / "A.h5", tstar, phi, stress=1.08e6,
              real=(z_from_material("halite", 313.15), 31.5e-6))
    return write_manifest(d, "A", [("A", {"stress": 1.08e6, "friction": 0.6, "count": 2000})],
                          real=REAL)


@pytest.fixture(scope="module")
def sets(tmp_path_factory):
    root = tmp_path_factory.mktemp("sets")
    rng = np.random.default_rng(7)
    return {"A": make_set_a(root), "B": make_set_b(root), "C": make_set_c(root),
            "D": make_set_d(root), "E": make_set_e(root, rng)}


def numbers(summary):
    return {n["key"]: n for n in summary["numbers"]}


# ------------------------------------------------------------------ summaries
def test_set_b_recovers_the_stress_exponent_and_friction_ratio(sets):
    s = summarize(sets["B"])
    got = numbers(s)
    for mu in ("0.01", "0.6"):
        n = got[f"stress_exponent_mu={mu}"]
        assert n["value"] == pytest.approx(1.0, abs=2e-3)
        assert n["porosity"] == pytest.approx(0.305) and n["paper"] == 1.004
        assert n["abs_diff"] == pytest.approx(n["value"] - 1.004)
        assert n["rel_diff"] == pytest.approx((n["value"] - 1.004) / 1.004)
    assert got["friction_ratio"]["value"] == pytest.approx(3.0, rel=2e-3)
    assert s["settings"]["runs"] == 6 and s["settings"]["total_steps"] == 6000
    assert s["settings"]["wall_seconds"] == pytest.approx(60.0)
    on_disk = json.loads((sets["B"] / "summary.json").read_text())
    assert on_disk["numbers"][0]["key"] == s["numbers"][0]["key"]


def test_set_b_with_another_exponent(tmp_path):
    d = make_set_b(tmp_path, n=1.3, friction_factor=2.0)
    got = numbers(summarize(d, write=False))
    assert got["stress_exponent_mu=0.01"]["value"] == pytest.approx(1.3, abs=3e-3)
    assert got["stress_exponent_mu=0.6"]["stderr"] < 1e-2
    assert got["friction_ratio"]["value"] == pytest.approx(2.0, rel=3e-3)


def test_the_friction_ratio_and_its_standard_error_over_the_stresses():
    """Per stress the mean log rate of each friction's samples; the ratio is the geometric
    mean over the stresses, its error from their scatter."""
    from types import SimpleNamespace

    from ipsdem.experiments.set_b import _friction_ratio

    def run(stress, rate):
        return SimpleNamespace(param=lambda key: {"stress": stress}[key],
                               rate_per_z=lambda p: rate)

    # two samples at each stress of friction 0.01 (geometric mean 6, 9, 13.5), one of 0.6
    lo = [run(s, r) for s, pair in ((1e5, (4.0, 9.0)), (1e6, (9.0, 9.0)), (3e5, (9.0, 20.25)))
          for r in pair]
    hi = [run(1e5, 3.0), run(1e6, 3.0), run(3e5, 3.0), run(2e5, 1.0)]  # 2e5: no partner
    n, details = _friction_ratio(SimpleNamespace(set="B"), {0.01: lo, 0.6: hi}, "stress",
                                 0.305, "", 0.305)
    d = np.log([2.0, 3.0, 4.5])
    assert details["ratios"] == pytest.approx([2.0, 4.5, 3.0])  # by stress, ascending
    assert n["value"] == pytest.approx(3.0)
    assert n["stderr"] == pytest.approx(3.0 * d.std(ddof=1) / math.sqrt(3))
    assert "over 3 stress values" in n["label"]


def test_each_samples_own_exponent_beside_the_fit_through_all():
    from types import SimpleNamespace

    from ipsdem.experiments.set_b import _by_sample

    def run(stress, seed, n):
        params = {"stress": stress, "seed": seed}
        return SimpleNamespace(param=lambda key, default=None: params.get(key, default),
                               rate_per_z=lambda p: stress ** n)

    group = [run(s, seed, n) for seed, n in ((1, 1.0), (2, 1.1)) for s in (1e5, 3e5, 1e6)]
    got = _by_sample(group, "stress", 0.305)
    assert got["1"]["exponent"] == pytest.approx(1.0) and got["2"]["exponent"] == \
        pytest.approx(1.1)
    assert _by_sample(group[:3], "stress", 0.305) == {}  # one sample: nothing to add


def test_a_runs_median_near_a_porosity_reads_the_creep_samples_only():
    from ipsdem.experiments.common import RunData

    class Series(dict):
        timeseries = property(lambda self: self)

    phi = np.array([0.40, 0.3052, 0.3049, 0.3051, 0.3038, 0.3009, 0.30])
    z = np.array([0.0, 0.0, 1.0, 1.0, 1.0, 1.0, 1.0])  # the second sample: before creep
    run = RunData(name="r", params={}, status="complete", wall_seconds=None, steps=None,
                  path=None, results=Series(porosity=phi, z_model=z,
                                            coordination=np.arange(7.0)))
    assert run.median_near("coordination", 0.305) == 2.5  # samples 2 and 3, not 1 or 4
    assert math.isnan(run.median_near("coordination", 0.35))
    assert math.isnan(run.median_near("omega", 0.305))


def test_set_c_recovers_the_grain_size_exponent(sets):
    got = numbers(summarize(sets["C"]))
    for mu in ("0.01", "0.6"):
        assert got[f"grain_size_exponent_mu={mu}"]["value"] == pytest.approx(-3.0, abs=3e-3)
        assert got[f"grain_size_exponent_mu={mu}"]["paper"] == -3.0


def test_set_d_log10_drop_and_the_sample_run_is_skipped(sets):
    s = summarize(sets["D"])
    got = numbers(s)
    for p, paper in ((0.34, 0.510), (0.28, 0.472)):
        n = got[f"log10_drop_{p:.2f}"]
        assert n["value"] == pytest.approx(0.5, abs=3e-3)
        assert n["paper"] == paper and n["porosity"] == pytest.approx(p)
    assert not any("D_sample" in note for note in s["notes"])
    rates = s["details"]["rate_star_vs_friction"]["rate_star"]
    assert set(rates) == {"0.01", "0.1", "1"}


def test_set_e_crossovers_and_stress_distributions(sets):
    s = summarize(sets["E"])
    got = numbers(s)
    assert got["rate_crossover"]["value"] == pytest.approx(0.32, abs=2e-3)
    assert got["rate_crossover_cv=0.2"]["value"] == pytest.approx(0.32, abs=2e-3)
    assert got["omega_crossover"]["value"] == pytest.approx(0.27, abs=3e-3)
    assert got["crossover_shift"]["value"] == pytest.approx(0.05, abs=4e-3)
    # the synthetic particle stresses fall and narrow with porosity
    for cv in ("0", "0.2", "0.4"):
        assert got[f"pdf_mean_ratio_cv={cv}"]["value"] < 1
        assert got[f"pdf_width_ratio_cv={cv}"]["value"] < 1
        assert got[f"pdf_spread_ratio_cv={cv}"]["value"] < 1
        assert "20 %" in s["details"]["stress_pdf"][cv]["note"]  # no snapshot at 20 %


def test_the_robust_width_of_the_stress_distribution_ignores_one_outlier():
    """Interquartile range over median: 2 * 0.6745 sigma for a normal distribution of
    mean 1; one particle at 22 times the mean moves the std, hardly the quartiles."""
    from ipsdem.experiments.set_e import _spread

    rng = np.random.default_rng(3)
    s = rng.normal(1.0, 0.2, 200_000)
    assert _spread(s) == pytest.approx(2 * 0.67449 * 0.2, rel=1e-2)
    narrower = rng.normal(1.0, 0.17, 10_000)
    wide = rng.normal(1.0, 0.2, 10_000)
    spiked = np.append(narrower, 22.0)
    assert spiked.std() / spiked.mean() > wide.std() / wide.mean()  # std/mean: wider
    assert _spread(spiked) / _spread(wide) == pytest.approx(0.85, abs=0.03)


def test_set_d_with_several_samples_gives_their_mean_and_standard_error(tmp_path):
    """Three samples with drops 0.4, 0.5, 0.6: mean 0.5, standard error 0.1 / sqrt(3)."""
    got = numbers(summarize(make_set_d(tmp_path, drops=[0.4, 0.5, 0.6]), write=False))
    for p in (0.34, 0.28):
        n = got[f"log10_drop_{p:.2f}"]
        assert n["value"] == pytest.approx(0.5, abs=3e-3)
        assert n["stderr"] == pytest.approx(0.1 / math.sqrt(3), rel=2e-2)
        assert "mean of 3 of 3 samples" in n["note"]


def test_set_e_with_several_samples_pairs_each_with_its_own_narrow_run(tmp_path):
    """Two samples crossing at 31 and 33 %: each wide run is compared with the narrow run
    of its own sample (mean 32 %, standard error 1 %)."""
    s = summarize(make_set_e(tmp_path, np.random.default_rng(3), crosses=[0.31, 0.33]),
                  write=False)
    got = numbers(s)
    n = got["rate_crossover"]
    assert n["value"] == pytest.approx(0.32, abs=2e-3)
    assert n["stderr"] == pytest.approx(0.01, rel=0.15)
    assert got["omega_crossover"]["value"] == pytest.approx(0.27, abs=3e-3)
    assert got["crossover_shift"]["value"] == pytest.approx(0.05, abs=4e-3)
    assert got["crossover_shift"]["stderr"] == pytest.approx(0.01, rel=0.2)


def test_a_quick_run_at_its_own_end_porosity_is_not_reported_as_stopped_early(tmp_path):
    """A run that reached the porosity its config asked for is not 'stopped early'."""
    short = make_set_b(tmp_path / "short", x_end=0.9)  # down to ~33 %: above the paper's 30 %
    assert any(": B_stress" in x for x in summarize(short, write=False)["notes"])
    asked = '[[phase]]\nname = "creep"\n[phase.until]\nporosity = 0.34\n'
    quick = make_set_b(tmp_path / "quick", x_end=0.9, config=asked)
    notes = summarize(quick, write=False)["notes"]
    assert any("all at their own end porosity" in x for x in notes)


def test_set_a_real_rates_and_the_simple_cubic_reference(sets):
    got = numbers(summarize(sets["A"]))
    for est in ("low", "mean", "high"):
        z = z_from_material("halite", 313.15, est)
        for p in (0.37, 0.35, 0.32, 0.30):
            n = got[f"real_rate_{est}_{p:.2f}"]
            expect = exact_rate_star(p, A_K) * z * 1.08e6 / 31.5e-6**3
            assert n["value"] == pytest.approx(expect, rel=5e-3)
            assert n["reference"] > 0 and n["paper"] is None
    assert got["start_porosity"]["value"] == pytest.approx(PHI0, abs=1e-6)
    assert got["final_porosity"]["value"] < 0.30


def test_runs_short_of_the_target_porosity_give_nan_and_notes(tmp_path):
    # set B only down to ~33 %: exponents at the lowest common porosity, said so
    b = make_set_b(tmp_path, x_end=0.9)
    manifest = json.loads((b / "manifest.json").read_text())
    manifest["runs"][0]["status"] = "interrupted"
    (b / "manifest.json").write_text(json.dumps(manifest))
    s = summarize(b)
    assert any("status interrupted: its results so far are used" in x for x in s["notes"])
    got = numbers(s)
    n = got["stress_exponent_mu=0.01"]
    assert n["value"] == pytest.approx(1.0, abs=3e-3)
    assert n["porosity"] > 0.305 and "not reached" in n["note"]
    on_disk = json.loads((b / "summary.json").read_text())  # strict JSON
    assert on_disk["set"] == "B"
    # set A only down to ~35 %: NaN rates at 32 and 30 %, null in summary.json
    a_root = tmp_path / "a"
    a_root.mkdir()
    a = make_set_a(a_root, x_end=0.8)
    s = summarize(a)
    got = numbers(s)
    assert math.isnan(got["real_rate_mean_0.30"]["value"])
    assert "not reached" in got["real_rate_mean_0.30"]["note"]
    assert math.isfinite(got["real_rate_mean_0.37"]["value"])
    assert "final porosity" in " ".join(s["notes"])
    text = (a / "summary.json").read_text()
    assert "NaN" not in text
    assert json.loads(text)["numbers"] and any(
        x["value"] is None for x in json.loads(text)["numbers"])
    # a missing results file and a set of one friction
    d_root = tmp_path / "d"
    d_root.mkdir()
    d = make_set_d(d_root)
    (d / "D_friction=0.1.h5").unlink()
    (d / "D_friction=1.0.h5").unlink()
    s = summarize(d)
    assert any("missing" in note for note in s["notes"])
    assert all(math.isnan(x["value"]) for x in s["numbers"])
    assert all("fewer than two frictions" in x["note"] for x in s["numbers"])
    assert make_figures(d)  # the figure still comes, with a message


def test_disjoint_porosity_ranges_are_not_computed(tmp_path):
    d = tmp_path / "B"
    d.mkdir()
    runs = []
    for k, (hi, lo) in enumerate(((0.40, 0.36), (0.34, 0.30))):
        tstar = np.linspace(0, 1, 400)
        phi = hi + (lo - hi) * tstar
        write_run(d / f"r{k}.h5", tstar, phi, stress=1e5 * (k + 1), r_min=0.5)
        runs.append((f"r{k}", {"stress": 1e5 * (k + 1), "friction": 0.01}))
    write_manifest(d, "B", runs)
    got = numbers(summarize(d))
    n = got["stress_exponent_mu=0.01"]
    assert math.isnan(n["value"]) and "share no porosity range" in n["note"]


# ------------------------------------------------------------------ figures and report
def test_figures_are_written_for_every_set(sets):
    expected = {"A": ["fig2"], "B": ["fig3", "rates"], "C": ["fig4", "rates"],
                "D": ["fig5", "rates"], "E": ["fig6", "fig7"]}
    for key, d in sets.items():
        paths = make_figures(d)
        assert sorted(p.name for p in paths) == sorted(
            f"{f}.{ext}" for f in expected[key] for ext in ("png", "pdf"))
        for p in paths:
            assert p.parent == d / "figures" and p.stat().st_size > 1000
        png = [p for p in paths if p.suffix == ".png"][0]
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        pdf = [p for p in paths if p.suffix == ".pdf"][0]
        assert pdf.read_bytes()[:5] == b"%PDF-"


def test_report_holds_tables_and_embedded_figures(sets, tmp_path):
    out = write_report([sets[k] for k in "ABCDE"], tmp_path / "report.html")
    text = out.read_text()
    assert text.startswith("<!DOCTYPE html>")
    for key in "ABCDE":
        assert f"Set {key}: synthetic test" in text
    assert text.count("data:image/png;base64,") == 9  # figures 2-7, and B-D's rate curves
    assert "stress exponent n of rate ~ stress^n" in text and "1.004" in text
    assert "<th>paper</th>" in text and "difference (this &minus; paper)" in text
    assert "quick: smaller and shorter" in text and "wall time" in text
    assert "<img" in text and 'src="http' not in text  # self-contained
    for word in ("tuned", "calibrated to", "fitted to the paper"):
        assert word not in text
    # the command line
    result = CliRunner().invoke(report_command, [str(sets["B"]), "-o", str(tmp_path / "r2.html")])
    assert result.exit_code == 0, result.output
    assert (tmp_path / "r2.html").exists()


def test_report_notes_a_directory_without_manifest(tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    text = write_report([empty], tmp_path / "r.html").read_text()
    assert "not included" in text and "manifest.json" in text


def test_load_set_reads_geometry_from_snapshots(sets):
    data = load_set(sets["E"])
    run = [r for r in data.runs if r.params["cv"] == 0.4][0]
    assert 0.2 - 1e-12 <= run.r_min < 0.9 and run.r_mean == pytest.approx(1.0, abs=0.1)
    assert run.spheres == 300


# ------------------------------------------------------------------ one real run
def test_slice_circles_cut_radius_and_periodic_image():
    idx, x, z, rc = slice_circles([[1, 0.2, 3], [2, 5, 3], [4, 9.9, 1]], [1.0, 1.0, 0.5],
                                  y_mid=0.0, ly=10.0)
    assert idx.tolist() == [0, 2]
    np.testing.assert_allclose(rc, [math.sqrt(1 - 0.04), math.sqrt(0.25 - 0.01)])


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    text = lattice_config(nx=3, ny=3, nz=3, extra_phases=creep_phase(400, name="creep", z=1e-11),
                          output="[output]\nsample_every = 20\nsnapshot_every = 200")
    path = tmp_path_factory.mktemp("tiny") / "tiny.h5"
    Simulation(loads_config(text)).run(path, progress=False)
    return path


def test_plot_run_on_a_real_tiny_simulation(tiny_run, tmp_path):
    paths = plot_run(tiny_run, tmp_path / "plots")
    names = sorted(p.name for p in paths)
    assert "porosity.png" in names and "rate.pdf" in names
    assert any(n.startswith("slice_") and n.endswith(".png") for n in names)
    assert all(p.stat().st_size > 1000 for p in paths)
    paths = plot_run(tiny_run, tmp_path / "plots2", snapshots=[0, -1])
    assert sum(p.name.startswith("slice_") for p in paths) == 4
    with pytest.raises(ValueError, match="does not exist"):
        plot_run(tiny_run, tmp_path / "plots3", snapshots=[999])


def test_plot_command(tiny_run, tmp_path):
    runner = CliRunner()
    result = runner.invoke(plot_command, [str(tiny_run), "-o", str(tmp_path / "p"),
                                          "--snapshot", "1", "--snapshot", "-1"])
    assert result.exit_code == 0, result.output
    assert "slice_1.png" in result.output and (tmp_path / "p" / "porosity.pdf").exists()
    result = runner.invoke(plot_command, [str(tiny_run), "-o", str(tmp_path / "q"),
                                          "--snapshot", "500"])
    assert result.exit_code != 0 and "does not exist" in result.output


def test_a_figure_drawn_again_is_the_same_file(tmp_path):
    """No creation date in the PDF: a record's figures do not change when drawn again."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ipsdem.plotting.figures import save_figure

    files = []
    for k in range(2):
        fig, ax = plt.subplots()
        ax.plot([0, 1], [1, 0])
        files.append([p.read_bytes() for p in save_figure(fig, tmp_path / str(k), "f")])
        plt.close(fig)
    assert files[0] == files[1]
