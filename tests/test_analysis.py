"""The analysis library on synthetic inputs with known answers."""

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import linregress

from ipsdem.analysis import (
    FRICTION_POROSITIES,
    analytical_curve,
    coordination_vs_porosity,
    crossover_porosity,
    friction_effect,
    grain_size_exponent,
    interp_log_rate,
    lattice_rate_diffusion,
    lattice_strain,
    particle_stress_pdf,
    particle_stresses,
    porosity_edges,
    power_law_fit,
    rate_at_porosity,
    rate_curve,
    rate_vs_porosity,
    real_rate_from_star,
    real_units_for_halite,
    real_units_from_star,
    reference_stress,
    select_samples,
    shared_bin_pdfs,
    smooth_log,
    snapshots_at_porosities,
    strain_from_porosity,
    strain_rate_vs_porosity,
    stress_exponent,
    stress_pdfs,
    time_to_porosity,
    window_rate,
)
from ipsdem.io.results import Results
from ipsdem.model.kinetics import z_from_material

# exponential relaxation of porosity: phi(t) = phi_inf + (phi0 - phi_inf) exp(-t / tau)
PHI0, PHI_INF, TAU = 0.40, 0.25, 100.0


def relaxation(t, tau=TAU, phi0=PHI0, phi_inf=PHI_INF):
    return phi_inf + (phi0 - phi_inf) * np.exp(-t / tau)


def exact_rate(phi, tau=TAU, phi0=PHI0, phi_inf=PHI_INF):
    """de/dt = (de/dphi)(dphi/dt) = (1 - phi0)(phi - phi_inf) / (tau (1 - phi)^2)."""
    return (1 - phi0) * (phi - phi_inf) / (tau * (1 - phi) ** 2)


T = np.linspace(0.0, 300.0, 20001)


def make_results(tau=TAU, z=1e-13, sigma=1.08e6, real_radius=None, z_real=None, n_pre=200,
                 snapshots=(), coordination=None):
    """A Results object: a precompaction phase (porosity cycling, z_model = 0), then
    compaction by pressure solution with the relaxation law (phase 1)."""
    t_pre = np.linspace(-50.0, -0.01, n_pre)
    phi_pre = PHI0 + 0.01 + 0.01 * np.sin(t_pre)  # crosses the compaction's levels
    t_ps = T * tau / TAU  # to the same porosity whatever tau
    t = np.concatenate([t_pre, t_ps])
    phi = np.concatenate([phi_pre, relaxation(t_ps, tau)])
    on = np.concatenate([np.zeros(n_pre), np.ones(T.size)])
    ts = {
        "time": t,
        "porosity": phi,
        "axial_strain": strain_from_porosity(phi, PHI0 + 0.02),
        "time_star": np.clip(t, 0, None) * z * sigma,  # t* = t Z sigma / r_min^3, r_min = 1
        "z_model": on * z,
        "phase": on.astype(np.int64),
        "wall_stress": np.full(t.size, sigma),
        "coordination": (np.linspace(4, 6, t.size) if coordination is None else coordination),
    }
    if real_radius is not None:
        ts["time_real"] = np.clip(t, 0, None) * (z / 1.0) / (z_real / real_radius**3)
    return Results(path=Path("synthetic.h5"), config="", version="test", status="complete",
                   phase_names=["precompact", "creep"], timeseries=ts,
                   snapshots=list(snapshots))


# ---------------------------------------------------------------- strain and rates
def test_strain_from_porosity_conserves_solid_volume():
    phi = np.array([0.40, 0.35, 0.30])
    e = strain_from_porosity(phi, 0.40)
    h = 1.0 - e  # H / H0
    np.testing.assert_allclose(h * (1 - phi), 1 - 0.40)
    assert e[0] == 0.0


def test_porosity_edges_default_multiples_and_counts():
    phi = relaxation(T)
    edges = porosity_edges(phi)
    assert edges[0] == pytest.approx(0.399) and edges[-1] == pytest.approx(0.258)
    np.testing.assert_allclose(np.diff(edges), -1e-3, atol=1e-12)
    assert porosity_edges(phi, 10).size == 10
    assert porosity_edges(phi, 0.01)[0] == pytest.approx(0.39)
    np.testing.assert_allclose(porosity_edges(phi, [0.3, 0.5, 0.35, 0.1]), [0.35, 0.3])


@pytest.mark.parametrize("with_strain", [True, False])
def test_rate_of_exponential_relaxation(with_strain):
    phi = relaxation(T)
    strain = strain_from_porosity(phi, PHI0) if with_strain else None
    c = strain_rate_vs_porosity(phi, strain, T)
    assert np.all(np.diff(c.porosity) < 0) and np.all(np.diff(c.time) > 0)
    np.testing.assert_allclose(c.rate, exact_rate(c.porosity), rtol=6e-3)
    # crossing times follow t = -tau log((phi - phi_inf) / (phi0 - phi_inf))
    t_exact = -TAU * np.log((c.porosity - PHI_INF) / (PHI0 - PHI_INF))
    np.testing.assert_allclose(c.time, t_exact, rtol=1e-6, atol=1e-4)


def test_rate_with_noise_and_savitzky_golay_smoothing():
    rng = np.random.default_rng(7)
    phi = relaxation(T) + rng.normal(0.0, 3e-5, T.size)
    strain = strain_from_porosity(phi, PHI0)
    raw = strain_rate_vs_porosity(phi, strain, T)
    smooth = strain_rate_vs_porosity(phi, strain, T, window=11)
    err_raw = raw.rate / exact_rate(raw.porosity) - 1
    err_smooth = smooth.rate / exact_rate(smooth.porosity) - 1
    rms_raw, rms_smooth = np.sqrt(np.mean(err_raw**2)), np.sqrt(np.mean(err_smooth**2))
    assert rms_raw < 0.03
    assert rms_smooth < 0.012 and rms_smooth < 0.6 * rms_raw
    assert np.max(np.abs(err_smooth)) < 0.06
    assert np.all(smooth.rate > 0)


def test_smooth_log_keeps_power_laws_and_fills_bad_points():
    k = np.arange(30.0)
    rate = 3.0 * np.exp(-0.1 * k)  # log-linear: kept exactly by any polyorder >= 1
    bad = rate.copy()
    bad[[4, 17]] = [-1.0, np.nan]
    np.testing.assert_allclose(smooth_log(bad, 7, 2), rate, rtol=1e-10)
    with pytest.raises(ValueError, match="longer than the curve"):
        smooth_log(rate, 31)
    with pytest.raises(ValueError, match="odd"):
        smooth_log(rate, 6)


def test_rate_curve_rejects_too_few_edges():
    with pytest.raises(ValueError, match="need at least 2"):
        strain_rate_vs_porosity([0.40, 0.3995], None, [0.0, 1.0])


def test_rate_at_porosity_arrays_results_and_units():
    z, sigma, r_real = 1e-13, 1.08e6, 31.5e-6
    z_real = z_from_material("halite", 313.15)
    res = make_results(z=z, sigma=sigma, real_radius=r_real, z_real=z_real)
    targets = np.array([0.38, 0.34, 0.30, 0.28])
    model = rate_at_porosity(res, targets, "model")
    # the precompaction cycles (z_model = 0) are left out, so the rate is the relaxation's
    np.testing.assert_allclose(model, exact_rate(targets) * (1 - PHI0 - 0.02) / (1 - PHI0),
                               rtol=5e-3)
    star = rate_at_porosity(res, targets, "star")
    np.testing.assert_allclose(star, model / (z * sigma), rtol=1e-9)  # rate* = rate r^3/(Z sigma)
    real = rate_at_porosity(res, targets, "real")
    np.testing.assert_allclose(real, model * (z_real / r_real**3) / z, rtol=1e-9)
    # arrays, and NaN outside the run's porosities
    phi = relaxation(T)
    out = rate_at_porosity((phi, None, T), [0.30, 0.45, 0.2])
    assert out[0] == pytest.approx(exact_rate(0.30), rel=5e-3)
    assert np.isnan(out[1]) and np.isnan(out[2])
    assert isinstance(rate_at_porosity((phi, None, T), 0.3), float)
    # the precompaction alone, chosen by name, is a different (cycling) series
    assert select_samples(res, "precompact").sum() == 200
    assert select_samples(res, "all").all()


def test_time_to_porosity_is_the_first_passage_from_the_start_of_pressure_solution():
    """On the relaxation law, t(phi) = -tau ln((phi - phi_inf) / (phi0 - phi_inf)) from the
    first sample with pressure solution on (the precompaction before it, which crosses the
    same levels, is left out); NaN above the start and below the lowest porosity."""
    res = make_results(z=1e-13, sigma=1e6, real_radius=2.0, z_real=1e-20)
    targets = np.array([0.38, 0.30, 0.26])
    exact = -TAU * np.log((targets - PHI_INF) / (PHI0 - PHI_INF))
    np.testing.assert_allclose(time_to_porosity(res, targets, "model"), exact, rtol=1e-6)
    np.testing.assert_allclose(time_to_porosity(res, targets, "star"), exact * 1e-13 * 1e6,
                               rtol=1e-6)
    real = time_to_porosity(res, targets, "real")
    np.testing.assert_allclose(real, exact * 1e-13 / (1e-20 / 8.0), rtol=1e-6)
    out = time_to_porosity(res, [0.45, 0.2, 0.30], "model")
    assert math.isnan(out[0]) and math.isnan(out[1]) and out[2] == pytest.approx(exact[1])
    assert isinstance(time_to_porosity(res, 0.3, "model"), float)
    # noise: the first passage of the running minimum comes early, never late
    rng = np.random.default_rng(3)
    noisy = dict(res.timeseries, porosity=res.timeseries["porosity"]
                 + np.where(res.timeseries["z_model"] > 0, rng.normal(0, 2e-5, T.size + 200), 0))
    early = time_to_porosity(noisy, targets, "model")
    assert np.all(early <= exact + 1e-9) and np.all(early > exact - 1.0)


def test_rate_at_porosity_real_needs_time_real():
    with pytest.raises(ValueError, match="time_real"):
        rate_at_porosity(make_results(), 0.3, "real")
    with pytest.raises(ValueError, match="units"):
        rate_at_porosity(make_results(), 0.3, "hours")


def test_interp_log_rate_is_exact_for_exponentials_in_porosity():
    p = np.linspace(0.40, 0.30, 11)
    r = 1e-5 * np.exp(40 * p)
    assert interp_log_rate(p, r, 0.333) == pytest.approx(1e-5 * math.exp(40 * 0.333), rel=1e-12)


# ---------------------------------------------------------------- fits
def test_power_law_fit_matches_linregress():
    rng = np.random.default_rng(3)
    x = np.geomspace(0.1, 1.0, 9)
    y = 2.5 * x**1.3 * np.exp(rng.normal(0, 0.05, x.size))
    fit = power_law_fit(x, y)
    ref = linregress(np.log10(x), np.log10(y))
    assert fit.exponent == pytest.approx(ref.slope, rel=1e-12)
    assert fit.stderr == pytest.approx(ref.stderr, rel=1e-10)
    assert fit.prefactor == pytest.approx(10**ref.intercept, rel=1e-10)
    assert abs(fit.exponent - 1.3) < 4 * fit.stderr
    b, se, a = power_law_fit([1.0, 2.0], [3.0, 12.0])  # two points: exact, no error estimate
    assert b == pytest.approx(2.0) and a == pytest.approx(3.0) and math.isnan(se)
    assert power_law_fit([1, 2, 4, np.nan], [1, 2, 4, 5]).exponent == pytest.approx(1.0)
    with pytest.raises(ValueError):
        power_law_fit([1, 2], [1, -2])
    with pytest.raises(ValueError):
        power_law_fit([2, 2, 2], [1, 2, 3])


def test_stress_and_grain_size_exponents_of_the_lattice():
    e = lattice_strain(0.305)
    stresses = np.array([0.10, 0.18, 0.32, 0.56, 1.0]) * 1e6
    n = stress_exponent(stresses, lattice_rate_diffusion(e, 1e-13, stresses, 0.5))
    assert n.exponent == pytest.approx(1.0, abs=1e-12) and n.stderr < 1e-12
    radii = np.array([0.10, 0.18, 0.32, 0.56, 1.0])
    m = grain_size_exponent(radii, lattice_rate_diffusion(e, 1e-14, 1e6, radii))
    assert m.exponent == pytest.approx(-3.0, abs=1e-12)


def test_friction_effect_from_arrays_and_mapping():
    mu = np.array([0.5, 0.01, 1.0, 0.1])
    phi = np.array([0.28, 0.31, 0.34])
    drop = np.array([0.472, 0.49, 0.510])  # log10 drop from mu = 0.01 to 1.0
    base = 1e-3 * np.exp(30 * (phi - 0.3))
    frac = (mu - mu.min()) / (mu.max() - mu.min())
    rates = base[None, :] * 10 ** (-drop[None, :] * frac[:, None])  # (F, P)
    out = friction_effect(mu, rates, phi)
    np.testing.assert_allclose(out.friction, np.sort(mu))
    np.testing.assert_allclose(out.porosity, phi[::-1])
    np.testing.assert_allclose(out.log10_drop, drop[::-1], rtol=1e-12)
    assert out.rate.shape == (4, 3)
    mapping = {p: rates[:, k] for k, p in enumerate(phi)}
    np.testing.assert_allclose(friction_effect(mu, mapping).log10_drop, drop[::-1], rtol=1e-12)
    with pytest.raises(ValueError, match="shape"):
        friction_effect(mu[:3], rates, phi)


def test_friction_effect_from_runs():
    # at a given porosity the relaxation's rate is proportional to 1 / tau
    taus = {0.01: 100.0, 0.3: 180.0, 1.0: 100.0 * 10**0.5}
    runs = [make_results(tau=tau) for tau in taus.values()]
    out = friction_effect(list(taus), runs, units="model")
    np.testing.assert_allclose(out.porosity, FRICTION_POROSITIES)
    np.testing.assert_allclose(out.log10_drop, 0.5, atol=2e-3)


def test_crossover_porosity():
    phi = np.linspace(0.40, 0.20, 41)
    b = 1e-4 * np.exp(25 * phi)
    a = b * 10 ** (8 * (phi - 0.3217))  # log ratio linear in phi: interpolation is exact
    assert crossover_porosity(phi, a, b) == pytest.approx(0.3217, abs=1e-12)
    assert crossover_porosity(phi[::-1], a[::-1], b[::-1]) == pytest.approx(0.3217, abs=1e-12)
    assert math.isnan(crossover_porosity(phi, 2 * b, b))
    assert crossover_porosity(phi, 2 * b, b, which="all").size == 0
    wave = b * np.exp(0.1 * np.sin(2 * np.pi * (phi - 0.2) / 0.1 + 0.3))
    found = crossover_porosity(phi, wave, b, which="all")
    expect = [0.2 + 0.05 * k - 0.3 * 0.1 / (2 * np.pi) for k in (4, 3, 2, 1)]
    np.testing.assert_allclose(found, expect, atol=1e-3)
    assert crossover_porosity(phi, wave, b, which="last") == found[-1]
    # an exact zero between opposite signs is one crossing; a touch is none
    p = np.array([0.4, 0.3, 0.2])
    assert crossover_porosity(p, [2.0, 1.0, 0.5], [1.0, 1.0, 1.0], which="all").tolist() == [0.3]
    assert crossover_porosity(p, [2.0, 1.0, 2.0], [1.0, 1.0, 1.0], which="all").size == 0


# ---------------------------------------------------------------- particle stresses
def random_snapshot(rng, n=400, nc=1200, porosity=0.35, scale=1.0, phase=1):
    i = rng.integers(0, n, nc)
    j = (i + rng.integers(1, n, nc)) % n
    fn = rng.normal(0, 1, (nc, 3)) * rng.lognormal(0, 0.5, nc)[:, None] * scale
    fn[rng.random(nc) < 0.1] = 0.0  # contacts that carry no load
    area = rng.uniform(0.01, 0.1, nc)
    return {"position": rng.random((n, 3)), "radius": np.ones(n), "i": i, "j": j,
            "normal_force": fn, "contact_area": area, "porosity": porosity, "time": 0.0,
            "phase": phase}


def test_particle_stresses_by_hand(rng):
    snap = random_snapshot(rng, n=50, nc=60)
    s = particle_stresses(snap)
    expect = []
    for p in range(50):
        vals = [abs(f[2]) / a for f, a, ii, jj in zip(snap["normal_force"], snap["contact_area"],
                                                      snap["i"], snap["j"])
                if (ii == p or jj == p) and np.any(f != 0)]
        if vals:
            expect.append(np.mean(vals))
    np.testing.assert_allclose(s, expect, rtol=1e-12)


def test_omega_terms_by_hand_and_the_share_of_the_largest(rng):
    """omega's terms are Fn,z / A^2 of the loaded contacts; the share of the largest is
    near 1 for one term far above the rest and k/n for n equal ones."""
    from ipsdem.analysis.statistics import largest_share, omega_terms

    snap = random_snapshot(rng, n=50, nc=60)
    w = omega_terms(snap)
    expect = [abs(f[2]) / a ** 2 for f, a in zip(snap["normal_force"], snap["contact_area"])
              if np.any(f != 0)]
    np.testing.assert_allclose(w, expect, rtol=1e-12)
    assert largest_share(np.ones(40), 10) == pytest.approx(0.25)
    assert largest_share(np.append(np.ones(999), 1e6), 1) == pytest.approx(1e6 / (1e6 + 999))
    assert largest_share([3.0, 1.0], 10) == 1.0
    assert math.isnan(largest_share([], 10))
    with pytest.raises(ValueError, match="count"):
        largest_share([1.0, 2.0], 0)


def test_particle_stress_pdf_normalised_with_mean_one(rng):
    snap = random_snapshot(rng)
    pdf = particle_stress_pdf(snap, bins=40)
    assert np.sum(pdf.density * np.diff(pdf.edges)) == pytest.approx(1.0, abs=1e-12)
    assert pdf.values.mean() == pytest.approx(1.0, rel=1e-12)
    assert pdf.s_ref == pytest.approx(reference_stress(snap))
    assert np.sum(pdf.x * pdf.density * np.diff(pdf.edges)) == pytest.approx(1.0, rel=0.03)
    # a reference from elsewhere: the mean is the ratio of the stresses
    pdf2 = particle_stress_pdf(snap, s_ref=2 * pdf.s_ref, bins=np.linspace(0, 1, 11))
    assert pdf2.values.mean() == pytest.approx(0.5, rel=1e-12)
    inside = np.mean(pdf2.values <= 1.0)
    assert np.sum(pdf2.density * 0.1) == pytest.approx(inside, abs=1e-12)
    # the tuple form gives the same
    tup = (400, snap["i"], snap["j"], snap["normal_force"], snap["contact_area"])
    np.testing.assert_allclose(particle_stress_pdf(tup, bins=40).density, pdf.density)


def test_snapshots_at_porosities_and_stress_pdfs(rng):
    snaps = [random_snapshot(rng, porosity=p, scale=s, phase=ph)
             for p, s, ph in [(0.351, 1.0, 0), (0.349, 1.0, 1), (0.302, 2.0, 1),
                              (0.251, 3.0, 1), (0.20, 4.0, 1)]]
    res = make_results(snapshots=snaps)
    picked = snapshots_at_porosities(res, (0.35, 0.30, 0.25, 0.20, 0.15))
    assert picked[0.35] is snaps[1]  # phase 0 has no pressure solution: left out
    assert picked[0.30] is snaps[2] and picked[0.20] is snaps[4] and picked[0.15] is None
    assert snapshots_at_porosities(res, (0.35,), phase="all")[0.35] in (snaps[0], snaps[1])
    assert snapshots_at_porosities(res, (0.35,), phase="precompact")[0.35] is snaps[0]
    assert snapshots_at_porosities(snaps, (0.30,), tol=0.001)[0.30] is None
    pdfs = stress_pdfs(res, bins=30)
    assert pdfs[0.35].values.mean() == pytest.approx(1.0, rel=1e-12)
    assert pdfs[0.20].values.mean() == pytest.approx(
        reference_stress(snaps[4]) / reference_stress(snaps[1]), rel=1e-12)
    for pdf in pdfs.values():
        np.testing.assert_array_equal(pdf.edges, pdfs[0.35].edges)
        assert np.sum(pdf.density * np.diff(pdf.edges)) == pytest.approx(1.0, abs=1e-12)


def test_shared_bin_pdfs_percentile_and_errors(rng):
    """The set summaries' binning: up to a percentile, and None for an unloaded snapshot."""
    snaps = {0.35: random_snapshot(rng, scale=1.0), 0.30: random_snapshot(rng, scale=2.0),
             0.25: None}
    s_ref = reference_stress(snaps[0.35])
    full = shared_bin_pdfs(snaps, s_ref, 30)
    top = max(particle_stresses(s).max() for s in snaps.values() if s is not None) / s_ref
    assert full[0.25] is None and full[0.30].edges[-1] == pytest.approx(top, rel=1e-12)
    for key in (0.35, 0.30):  # as particle_stress_pdf on the same edges
        np.testing.assert_array_equal(
            full[key].density, particle_stress_pdf(snaps[key], s_ref, full[key].edges).density)
    clipped = shared_bin_pdfs(snaps, s_ref, 30, percentile=99.5)
    top = max(np.percentile(particle_stresses(s), 99.5) for s in snaps.values()
              if s is not None) / s_ref
    assert clipped[0.30].edges[-1] == pytest.approx(top, rel=1e-12)
    assert 0.9 < np.sum(clipped[0.30].density * np.diff(clipped[0.30].edges)) < 1.0
    unloaded = dict(random_snapshot(rng), normal_force=np.zeros((1200, 3)))
    with pytest.raises(ValueError, match="load-bearing"):
        shared_bin_pdfs({0.2: unloaded}, s_ref, 10)
    assert shared_bin_pdfs({0.2: unloaded, **snaps}, s_ref, 10, errors="none")[0.2] is None


def test_coordination_vs_porosity():
    res = make_results()
    phi, z = coordination_vs_porosity(res)
    assert phi.size == T.size
    np.testing.assert_allclose(phi, relaxation(T))
    np.testing.assert_allclose(z, res["coordination"][200:])
    assert coordination_vs_porosity(res, phase="all")[0].size == T.size + 200


# ---------------------------------------------------------------- real units (set A)
def test_real_units_for_halite_ratios_are_the_z_ratios():
    temperature, r_real, sigma, z = 313.15, 31.5e-6, 1.08e6, 1e-13
    res = make_results(z=z, sigma=sigma)
    out = real_units_for_halite(res, temperature, r_real)
    phi, mean = out["mean"]
    np.testing.assert_allclose(out["low"][1] / mean, 1.39 / 2.79, rtol=1e-12)
    np.testing.assert_allclose(out["high"][1] / mean, 4.19 / 2.79, rtol=1e-12)
    # real rate = model rate (Z_real / r_real^3) / (Z_model / r_min^3), r_min = 1
    model = rate_curve(res, "model")
    np.testing.assert_allclose(phi, model.porosity)
    z_real = z_from_material("halite", temperature)
    np.testing.assert_allclose(mean, model.rate * (z_real / r_real**3) / z, rtol=1e-9)
    # arrays of rate*, and the paper's factor 3.07 with its Z_d = 9.58e-27
    arr = real_units_for_halite((phi, model.rate / (z * sigma)), temperature, r_real,
                                stress=sigma)
    np.testing.assert_allclose(arr["mean"][1], mean, rtol=1e-9)
    assert real_rate_from_star(1.0 / (z * sigma), 9.58e-27, sigma, r_real) == pytest.approx(
        3.07, abs=0.01)
    with pytest.raises(ValueError, match="stress"):
        real_units_for_halite((phi, mean), temperature, r_real)


def test_real_units_from_star_is_real_units_for_halite_without_its_checks():
    phi, star = np.linspace(0.37, 0.30, 8), np.geomspace(1e-3, 1e-4, 8)
    checked = real_units_for_halite((phi, star), 313.15, 31.5e-6, stress=1.08e6)
    plain = real_units_from_star(phi, star, 1.08e6, 31.5e-6, 313.15)
    assert list(plain) == list(checked) == ["low", "mean", "high"]
    for est in plain:
        np.testing.assert_array_equal(plain[est][1], checked[est][1])
    # an unknown stress: NaN rates where real_units_for_halite raises
    assert np.all(np.isnan(real_units_from_star(phi, star, math.nan, 31.5e-6, 313.15)["mean"][1]))
    with pytest.raises(ValueError, match="stress"):
        real_units_for_halite((phi, star), 313.15, 31.5e-6, stress=math.nan)


def test_analytical_curve_low_mean_high():
    phi = np.linspace(0.37, 0.30, 8)
    curves = analytical_curve(phi, 1.08e6, 31.5e-6, 313.15)
    np.testing.assert_allclose(curves["mean"], rate_vs_porosity(phi, 1.08e6, 31.5e-6, 313.15))
    np.testing.assert_allclose(curves["low"] / curves["mean"], 1.39 / 2.79, rtol=1e-12)
    np.testing.assert_allclose(curves["high"] / curves["mean"], 4.19 / 2.79, rtol=1e-12)
    assert np.all(np.diff(curves["mean"]) < 0)  # slower as porosity falls


def test_through_a_results_file(tmp_path, rng):
    """Written by ResultsWriter and read back by read_results, the same analysis holds."""
    from ipsdem.io.results import TIMESERIES, ResultsWriter, read_results

    t = np.linspace(0.0, 300.0, 301)
    phi = relaxation(t)
    columns = TIMESERIES + ("time_star", "axial_strain_rate_star", "z_model")
    with ResultsWriter(tmp_path / "r.h5", "", ["load", "creep"], columns) as w:
        for k in range(t.size):
            w.append({name: 0.0 for name in columns} | {
                "time": t[k], "porosity": phi[k],
                "axial_strain": strain_from_porosity(phi[k], PHI0),
                "time_star": 2.0 * t[k], "z_model": 1e-13, "phase": 1, "coordination": 5.0})
        for p in (0.35, 0.30):
            snap = random_snapshot(rng, n=100, nc=300, porosity=p)
            w.snapshot({name: snap.get(name, np.zeros((100, 3))) for name in
                        ("position", "radius", "velocity")},
                       {name: snap.get(name, np.zeros(300)) for name in
                        ("i", "j", "normal_force", "tangential_force", "overlap",
                         "dissolved_overlap", "contact_area")},
                       {"time": 0.0, "porosity": p, "step": 0, "phase": 1})
    res = read_results(tmp_path / "r.h5")
    assert rate_at_porosity(res, 0.30, "star") == pytest.approx(exact_rate(0.30) / 2, rel=5e-3)
    pdfs = stress_pdfs(res, targets=(0.35, 0.30))
    assert pdfs[0.35].values.mean() == pytest.approx(1.0)


def test_window_rate_on_a_reference_height_agrees_between_a_run_and_its_continuation():
    """A run continued from a saved state measures strain from its own, lower start: the
    same compaction gives a rate larger by the ratio of the heights, unless both take the
    strain relative to one reference porosity."""
    h = lambda t: 1.0 / (1.0 + 0.02 * t)  # the height of one compaction (constant solid)
    phi_of = lambda hh: 1.0 - 0.62 / hh  # porosity 38 % at height 1
    t = np.linspace(0.0, 10.0, 4001)
    first = {"porosity": phi_of(h(t)), "axial_strain": 1.0 - h(t), "time_star": t}
    tc = t + 4.0  # the continuation from the state at t = 4
    cont = {"porosity": phi_of(h(tc)), "axial_strain": 1.0 - h(tc) / h(4.0),
            "time_star": t}
    lo, hi = float(phi_of(h(9.0))), float(phi_of(h(6.0)))
    own = window_rate(first, lo, start=hi), window_rate(cont, lo, start=hi)
    assert own[1] / own[0] == pytest.approx(1.0 / h(4.0), rel=1e-6)  # 8 % larger
    ref = [window_rate(ts, lo, start=hi, reference=0.38) for ts in (first, cont)]
    assert ref[0] == pytest.approx(own[0], rel=1e-9)  # the first run's own reference
    assert ref[1] == pytest.approx(ref[0], rel=1e-6)
    # the reference may be any porosity; the rates scale with its height
    at = window_rate(cont, lo, start=hi, reference=float(phi_of(h(4.0))))
    assert at == pytest.approx(own[1], rel=1e-9)
    with pytest.raises(ValueError, match="reference = 1.2"):
        window_rate(cont, lo, start=hi, reference=1.2)


def test_window_rate_is_the_secant_and_counts_a_collapse_by_its_strain():
    phi0 = 0.38
    t = np.linspace(0.0, 10.0, 2001)
    # steady creep at 1e-3 per unit time, plus a collapse of 4e-3 strain at t = 3 (in one sample)
    e = 1e-3 * t + 4e-3 * (t >= 3.0)
    phi = 1.0 - (1.0 - phi0) / (1.0 - e)
    ts = {"porosity": phi, "axial_strain": e, "time_star": t}
    end = float(phi[-1]) + 1e-9
    # from the first sample: all the strain over all the time (the last sample is just past end)
    assert window_rate(ts, end) == pytest.approx(e[-1] / t[-1], rel=1e-6)
    # between two levels crossed in steady creep on either side of the collapse
    e_a, e_b = 1e-3 * 2.0, 1e-3 * 8.0 + 4e-3
    lv = [1.0 - (1.0 - phi0) / (1.0 - x) for x in (e_a, e_b)]
    assert window_rate(ts, lv[1], start=lv[0]) == pytest.approx((e_b - e_a) / 6.0, rel=1e-6)
    # the slope of a straight-line fit over the same window is not that mean
    sel = (t >= 2.0) & (t <= 8.0)
    slope = np.polyfit(t[sel], e[sel], 1)[0]
    assert abs(slope / ((e_b - e_a) / 6.0) - 1.0) > 0.05
    with pytest.raises(ValueError, match="end porosity"):
        window_rate(ts, 0.1)
    with pytest.raises(ValueError, match="start porosity"):
        window_rate(ts, lv[1], start=0.5)
    with pytest.raises(ValueError, match="must be below"):
        window_rate(ts, lv[0], start=lv[1])
