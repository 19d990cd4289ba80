"""The friction measures of a sheared layer on synthetic series with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.signal import lfilter

from ipsdem.analysis.friction import (
    a_minus_b,
    batch_mean,
    healing_rate,
    holds,
    segments,
    steady_friction,
)
from ipsdem.analysis.friction import follows_slide
from ipsdem.analysis.friction import velocity_steps as step_states


def velocity_steps(velocities, a_b, *, mu0=0.6, v0=1e-6, n=2000, dt=1.0, transient=0.003,
                   tau=60.0, noise=0.0, seed=0):
    """Friction of a layer stepped through ``velocities``: each step jumps by ``transient``
    (the direct effect) and relaxes over ``tau`` to ``mu0 + a_b ln(v / v0)``, plus
    AR(1) noise of standard deviation ``noise`` (correlation time 10 samples)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n * len(velocities)) * dt
    v = np.repeat(np.asarray(velocities, float), n)
    mu = np.empty_like(t)
    for k, vel in enumerate(velocities):
        local = np.arange(n) * dt
        mu[k * n:(k + 1) * n] = (mu0 + a_b * math.log(vel / v0)
                                 + transient * np.exp(-local / tau))
    if noise:
        mu = mu + noise * ar1(rng, t.size, 10.0)
    return t, mu, v


def ar1(rng, n, correlation_time):
    """Stationary AR(1) noise of unit variance, ``e_i = phi e_(i-1) + kick``."""
    phi = math.exp(-1.0 / correlation_time)
    kicks = rng.normal(0.0, math.sqrt(1.0 - phi**2), n)
    kicks[0] = rng.normal()
    return lfilter([1.0], [1.0, -phi], kicks)


def test_segments_split_at_each_change_of_velocity():
    v = [1.0, 1.0, 0.0, 0.0, 0.0, 2.0, 2.0 * (1 + 1e-12), 1.0]
    segs = segments(v)
    assert [(s.start, s.stop, s.velocity) for s in segs] == [
        (0, 2, 1.0), (2, 5, 0.0), (5, 7, 2.0), (7, 8, 1.0)]
    assert segments([]) == []
    with pytest.raises(ValueError, match="finite"):
        segments([1.0, float("nan")])


@settings(max_examples=100, deadline=None)
@given(st.lists(st.tuples(st.sampled_from([0.0, 1e-6, 3e-6, 1e-5, 1e-4]),
                          st.integers(1, 20)), min_size=1, max_size=12))
def test_segments_cover_every_sample_once_with_one_velocity(runs):
    v = np.concatenate([np.full(n, vel) for vel, n in runs])
    segs = segments(v)
    assert segs[0].start == 0 and segs[-1].stop == v.size
    for a, b in zip(segs[:-1], segs[1:]):
        assert a.stop == b.start and a.velocity != b.velocity
    for s in segs:
        assert np.all(v[s.start:s.stop] == s.velocity)


def test_steady_friction_and_a_minus_b_without_noise_are_exact():
    """The transient has died out (e^-1000/60) in the last half: exact to rounding."""
    vel = [1e-6, 1e-5, 1e-4, 1e-3]
    t, mu, v = velocity_steps(vel, a_b=0.004)
    steady = steady_friction(mu, v)
    assert [s.velocity for s in steady] == vel
    for s in steady:
        assert s.friction == pytest.approx(0.6 + 0.004 * math.log(s.velocity / 1e-6), abs=1e-9)
    fit = a_minus_b(steady)
    assert fit.value == pytest.approx(0.004, abs=1e-9) and fit.points == 4


@pytest.mark.parametrize("a_b", [0.005, -0.003])
def test_a_minus_b_recovers_its_value_within_its_error_from_noisy_steps(a_b):
    """Correlated noise of 0.002 (half the friction change of a decade): over 40 series
    the true a - b lies within two standard errors in at least 80 % of them (95 % for an
    exact error), and the errors are of the size the scatter of the estimates shows."""
    vel = [1e-6, 1e-5, 1e-4]
    fits = [a_minus_b(steady_friction(*velocity_steps(vel, a_b, noise=0.002, seed=s)[1:]))
            for s in range(40)]
    values = np.array([f.value for f in fits])
    errors = np.array([f.stderr for f in fits])
    assert np.mean(np.abs(values - a_b) <= 2 * errors) >= 0.8
    assert 0.5 < np.median(errors) / np.std(values) < 2.0
    assert abs(values.mean() - a_b) < 3 * values.std() / math.sqrt(len(values))


def test_batch_mean_error_covers_a_correlated_series():
    """AR(1) samples with correlation time 10: the batch-means error is close to the true
    standard error of the mean, where the naive std/sqrt(n) is about 4.4x too small."""
    rng = np.random.default_rng(1)
    means, errs = [], []
    for _ in range(200):
        m, e = batch_mean(ar1(rng, 5000, 10.0), 10)
        means.append(m)
        errs.append(e)
    true_error = np.std(means)
    assert 0.7 < np.median(errs) / true_error < 1.3
    assert math.isnan(batch_mean([1.0, 2.0, 3.0], 5)[1])
    with pytest.raises(ValueError, match="batches"):
        batch_mean([1.0], 1)


def slide_hold_slide(hold_times, beta, *, mu_ss=0.6, c=0.002, n_slide=500, dt=1.0,
                     relax=0.01):
    """Slides at 1e-5 m/s with holds of ``hold_times``: in a hold the friction relaxes
    by ``relax``; on reloading it peaks at ``mu_ss + c + beta log10 t_h`` and decays back."""
    parts_t, parts_mu, parts_v = [], [], []
    t0 = 0.0

    def add(n, step, mu, vel):
        nonlocal t0
        parts_t.append(t0 + np.arange(n) * step)
        parts_mu.append(mu)
        parts_v.append(np.full(n, vel))
        t0 += n * step

    add(n_slide, dt, np.full(n_slide, mu_ss), 1e-5)
    for th in hold_times:
        nh = 50
        add(nh, th / nh, mu_ss - relax * np.linspace(0, 1, nh), 0.0)
        peak = mu_ss + c + beta * math.log10(th)
        k = np.arange(n_slide)
        reload = np.minimum(mu_ss - relax + (peak - mu_ss + relax) * k / 20.0,
                            mu_ss + (peak - mu_ss) * np.exp(-np.maximum(k - 20, 0) / 20.0))
        add(n_slide, dt, reload, 1e-5)
    return np.concatenate(parts_t), np.concatenate(parts_mu), np.concatenate(parts_v)


def test_holds_and_healing_rate_recover_the_log_hold_time_law():
    hold_times = [10.0, 100.0, 1000.0, 10000.0]
    t, mu, v = slide_hold_slide(hold_times, beta=0.008)
    heals = holds(t, mu, v)
    assert [h.hold_time for h in heals] == pytest.approx(hold_times)
    for h, th in zip(heals, hold_times):
        assert h.before == pytest.approx(0.6, abs=1e-6)
        assert h.gain == pytest.approx(0.002 + 0.008 * math.log10(th), abs=1e-6)
    fit = healing_rate(heals)
    assert fit.value == pytest.approx(0.008, abs=1e-6) and fit.stderr < 1e-6


def test_friction_analysis_errors_name_what_is_wrong():
    with pytest.raises(ValueError, match="two velocities"):
        a_minus_b(steady_friction(np.ones(10), np.full(10, 1e-6)))
    with pytest.raises(ValueError, match="differ in length"):
        steady_friction(np.ones(3), np.ones(4))
    with pytest.raises(ValueError, match="fraction"):
        steady_friction(np.ones(3), np.ones(3), fraction=0.0)
    with pytest.raises(ValueError, match="two holds"):
        healing_rate([])
    with pytest.raises(ValueError, match="one length"):
        holds(np.ones(3), np.ones(3), np.ones(2))


def run_in_steps_hold_slide(a_b=0.004, mu0=0.6, n=100):
    """Constant friction per segment: a run-in far above the steady law, steps to 1e-4 and
    1e-6 on ``mu0 + a_b ln(v / 1e-5)``, a hold, and a healed slide at 1e-6."""
    law = lambda vel: mu0 + a_b * math.log(vel / 1e-5)  # noqa: E731
    parts = [(1e-5, law(1e-5) + 0.05), (1e-4, law(1e-4)), (1e-6, law(1e-6)), (0.0, 0.4),
             (1e-6, law(1e-6) + 0.03)]
    v = np.repeat([p[0] for p in parts], n)
    mu = np.repeat([p[1] for p in parts], n)
    return mu, v, law


def test_velocity_steps_leave_out_the_run_in_and_the_slides_after_holds():
    mu, v, law = run_in_steps_hold_slide()
    assert len(steady_friction(mu, v)) == 4
    steps = step_states(mu, v)
    assert [s.velocity for s in steps] == [1e-4, 1e-6]
    assert [s.friction for s in steps] == pytest.approx([law(1e-4), law(1e-6)], abs=1e-12)
    assert a_minus_b(steps).value == pytest.approx(0.004, rel=1e-9)
    # through every slide the run-in and the healed slide bias the fit
    assert abs(a_minus_b(steady_friction(mu, v)).value - 0.004) > 1e-3
    assert follows_slide(v) == [False, True, True, False]
    # a single slide, or slides separated by holds only, hold no step
    assert step_states(mu[:100], v[:100]) == []
    assert step_states(mu[200:], v[200:]) == []
