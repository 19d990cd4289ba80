"""The velocity profile across a sheared layer and its shear-band width, on particle sets
whose profiles are known exactly."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.special import erf

from ipsdem.analysis.shear_profile import (
    QUASI_STATIC_INERTIAL_NUMBER,
    inertial_number,
    nominal_shear_rate,
    plate_velocity,
    shear_band,
    snapshot_profile,
    velocity_profile,
)
from ipsdem.io.results import Box, Snapshot

H = 12.0  # layer thickness [m]
NBINS = 24  # bins of 0.5 m: about one diameter of the 0.25 m spheres
V_PLATE = 2e-3  # top plate velocity [m/s]


def layer(u_of_z, *, per_bin=8, nbins=NBINS, height=H, v_plate=V_PLATE, seed=0,
          spread=0.5):
    """Spheres whose heights are placed symmetrically about every bin centre (so the bin
    mean of a profile linear inside the bin is its value at the centre), at random x, y,
    with x-velocity ``v_plate * u(z)``, random y and z velocities, and random radii."""
    rng = np.random.default_rng(seed)
    h = height / nbins
    centres = (np.arange(nbins) + 0.5) * h
    offsets = np.linspace(-0.45, 0.45, per_bin) * h  # symmetric about 0
    z = (centres[:, None] + offsets[None, :]).ravel()
    n = z.size
    x = np.column_stack([rng.uniform(0, 10, n), rng.uniform(0, 10, n), z])
    v = np.column_stack([v_plate * u_of_z(z), rng.normal(0, 1e-3, n), rng.normal(0, 1e-3, n)])
    # equal radii within a pair of mirrored heights keep the weighted mean symmetric
    r_half = rng.uniform(1 - spread / 2, 1 + spread / 2, (nbins, per_bin // 2)) * 0.25
    r = np.concatenate([r_half, r_half[:, ::-1]], axis=1).ravel()
    return x, v, r


def band_profile(z0, w):
    """0 below z0, rising linearly to 1 over the band [z0, z0 + w], 1 above."""
    return lambda z: np.clip((z - z0) / w, 0.0, 1.0)


def profile_of(u, **kw):
    x, v, r = layer(u, **kw)
    return velocity_profile(x, v, r, bins=kw.get("nbins", NBINS),
                            z_range=(0.0, kw.get("height", H)), plate_velocity=V_PLATE)


def test_linear_profile_is_exact_and_its_band_is_the_whole_layer():
    p = profile_of(lambda z: z / H)
    np.testing.assert_allclose(p.normalised, p.z / H, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(p.velocity, V_PLATE * p.z / H, rtol=1e-12, atol=1e-18)
    band = shear_band(p.edges, p.normalised)
    assert band.width == pytest.approx(H, rel=1e-12)
    assert band.extent == pytest.approx(0.8 * H, rel=1e-12)
    assert (band.lower, band.upper, band.centre) == pytest.approx((0.1 * H, 0.9 * H, 0.5 * H),
                                                                  rel=1e-12)


@pytest.mark.parametrize("z0, w", [(3.0, 4.0), (5.0, 3.0), (0.0, 6.0), (6.0, 6.0)])
def test_band_of_known_width_gives_that_width(z0, w):
    """Band edges on bin edges and a band of at least 5 bins (so the 0.1 level falls
    inside it): the width is exact."""
    p = profile_of(band_profile(z0, w))
    band = shear_band(p.edges, p.normalised)
    assert band.width == pytest.approx(w, rel=1e-12)
    assert band.centre == pytest.approx(z0 + w / 2, rel=1e-12)
    assert band.lower == pytest.approx(z0 + 0.1 * w, rel=1e-12)


def test_gaussian_band_has_the_normal_distribution_extent():
    """u = (1 + erf((z - z0) / (sqrt(2) s))) / 2: extent 2 * 1.28155 s (the 10 and 90 %
    points of the normal distribution), within the error of linear interpolation between
    bins of s / 8."""
    s, z0 = 0.75, 6.0
    p = profile_of(lambda z: 0.5 * (1 + erf((z - z0) / (math.sqrt(2) * s))), nbins=96,
                   per_bin=4, spread=0.0)  # equal radii: the bin means are symmetric about z0
    band = shear_band(p.edges, p.normalised)
    assert band.extent == pytest.approx(2 * 1.2815516 * s, rel=5e-3)
    assert band.centre == pytest.approx(z0, abs=1e-9)


def test_a_step_gives_one_bin_and_plug_flow_gives_no_band():
    h = H / NBINS
    step = profile_of(lambda z: (z > 6.0).astype(float))
    band = shear_band(step.edges, step.normalised)
    assert band.width == pytest.approx(h, rel=1e-12)  # the profile's resolution
    assert band.centre == pytest.approx(6.0, rel=1e-12)
    plug = profile_of(lambda z: np.ones_like(z))  # the layer moves with the top plate
    np.testing.assert_allclose(plug.normalised, 1.0)
    assert all(math.isnan(f) for f in shear_band(plug.edges, plug.normalised))
    assert all(math.isnan(f) for f in shear_band(plug.edges, plug.normalised, rescale=True))


def test_slip_at_the_plates_is_measured_after_rescaling():
    """A linear profile from 0.2 to 0.6 of the plate velocity never reaches 0.9; rescaled
    to its own range it is the linear profile again."""
    p = profile_of(lambda z: 0.2 + 0.4 * z / H)
    assert math.isnan(shear_band(p.edges, p.normalised).width)
    band = shear_band(p.edges, p.normalised, rescale=True)
    # its own range runs between the outer bin centres, H (1 - 1 / NBINS) apart
    assert band.width == pytest.approx(H * (1 - 1 / NBINS), rel=1e-12)


def test_noisy_band_is_measured_on_the_rearranged_profile():
    """Noise that makes the profile fall back in places: the rearranged profile still
    finds the band, within the noise."""
    rng = np.random.default_rng(3)
    p = profile_of(band_profile(3.0, 6.0), nbins=48, per_bin=6)
    u = p.normalised + rng.normal(0, 0.02, p.normalised.size)
    assert np.any(np.diff(u) < 0)
    band = shear_band(p.edges, u)
    assert band.width == pytest.approx(6.0, rel=0.05)
    assert band.centre == pytest.approx(6.0, abs=0.15)


def test_empty_bins_inside_are_filled_and_outside_are_left_out():
    x, v, r = layer(lambda z: z / H)
    keep = ~((x[:, 2] > 5.0) & (x[:, 2] < 5.5))  # empty the bin [5, 5.5)
    p = velocity_profile(x[keep], v[keep], r[keep], bins=NBINS, z_range=(0.0, H),
                         plate_velocity=V_PLATE)
    assert np.isnan(p.velocity[10]) and p.count[10] == 0 and p.weight[10] == 0
    assert shear_band(p.edges, p.normalised).width == pytest.approx(H, rel=1e-12)
    # two empty bins above the layer: left out, the band is the layer's
    edges = np.linspace(0.0, H + 1.0, NBINS + 3)
    q = velocity_profile(x, v, r, bins=edges, plate_velocity=V_PLATE)
    assert np.all(np.isnan(q.velocity[-2:]))
    assert np.isfinite(shear_band(q.edges, q.normalised).width)


def test_volume_weighting_weighs_large_spheres_more():
    x = np.zeros((2, 3))
    v = np.array([[1.0, 0, 0], [4.0, 0, 0]])
    r = np.array([1.0, 2.0])
    p = velocity_profile(x + [0, 0, 0.5], v, r, bins=1, z_range=(0, 1))
    assert p.velocity[0] == pytest.approx((1 * 1 + 8 * 4) / 9)
    assert p.weight[0] == pytest.approx(4 / 3 * math.pi * 9)
    q = velocity_profile(x + [0, 0, 0.5], v, r, bins=1, z_range=(0, 1), weighting="number")
    assert q.velocity[0] == pytest.approx(2.5)
    assert np.all(np.isnan(p.normalised))  # no plate velocity given


def test_default_bins_are_one_mean_diameter_and_snapshot_uses_the_box():
    x, v, r = layer(lambda z: z / H, spread=0.0)  # every radius 0.25: diameter 0.5
    snap = Snapshot(position=x, velocity=v, radius=r,
                    box=Box("periodic", bottom=0.0, top=H, lx=10.0, ly=10.0))
    p = snapshot_profile(snap, plate_velocity=V_PLATE)
    assert p.edges[0] == 0.0 and p.edges[-1] == H and p.z.size == NBINS
    assert shear_band(p.edges, p.normalised).width == pytest.approx(H, rel=1e-12)
    # without a box, over the centres
    q = snapshot_profile({"position": x, "velocity": v, "radius": r})
    assert q.edges[0] == x[:, 2].min() and q.edges[-1] == x[:, 2].max()


def test_base_velocity_shifts_the_reference():
    """Bottom plate at -V, top at +V (a layer sheared symmetrically): normalised 0 to 1."""
    x, v, r = layer(lambda z: 2 * z / H - 1)  # v_x from -V to +V
    p = velocity_profile(x, v, r, bins=NBINS, z_range=(0, H), plate_velocity=V_PLATE,
                         base_velocity=-V_PLATE)
    np.testing.assert_allclose(p.normalised, p.z / H, rtol=1e-12, atol=1e-14)


# ------------------------------------------------------------------ properties
def grid_layer(data, n):
    """Heights on a dyadic grid (k / 16 + 1/32, exact in binary and never on a bin edge of
    bins of 1/8 or coarser), random velocities and radii."""
    k = np.array(data.draw(st.lists(st.integers(0, 16 * 8 - 1), min_size=n, max_size=n)))
    z = k / 16.0 + 1 / 32.0
    vx = np.array(data.draw(st.lists(st.floats(-1, 1), min_size=n, max_size=n)))
    r = np.array(data.draw(st.lists(st.floats(0.05, 0.3), min_size=n, max_size=n)))
    x = np.column_stack([np.zeros(n), np.zeros(n), z])
    v = np.column_stack([vx, np.zeros(n), np.zeros(n)])
    return x, v, r


@settings(max_examples=60, deadline=None)
@given(st.data(), st.integers(1, 60))
def test_profile_does_not_depend_on_particle_order(data, n):
    x, v, r = grid_layer(data, n)
    perm = np.array(data.draw(st.permutations(range(n))))
    a = velocity_profile(x, v, r, bins=16, z_range=(0, 8))
    b = velocity_profile(x[perm], v[perm], r[perm], bins=16, z_range=(0, 8))
    np.testing.assert_allclose(a.velocity, b.velocity, rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(a.count, b.count)
    assert a.count.sum() == n


@settings(max_examples=60, deadline=None)
@given(st.data(), st.integers(1, 60), st.integers(-20, 20), st.floats(-5, 5),
       st.floats(-100, 100), st.floats(-100, 100))
def test_profile_is_shift_invariant(data, n, dz, dv, dx, dy):
    """Shifting every height and the range together changes nothing; adding a uniform
    x-velocity adds it to every bin; lateral positions do not matter."""
    x, v, r = grid_layer(data, n)
    a = velocity_profile(x, v, r, bins=16, z_range=(0, 8))
    b = velocity_profile(x + [dx, dy, dz], v + [dv, 0, 0], r, bins=16, z_range=(dz, dz + 8))
    np.testing.assert_array_equal(a.count, b.count)
    np.testing.assert_allclose(b.velocity, a.velocity + dv, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(b.z, a.z + dz, rtol=1e-15, atol=1e-15)


@settings(max_examples=60, deadline=None)
@given(st.data(), st.integers(1, 60))
def test_bin_means_lie_within_their_bins_velocities(data, n):
    x, v, r = grid_layer(data, n)
    p = velocity_profile(x, v, r, bins=8, z_range=(0, 8))
    k = np.minimum((x[:, 2] // 1.0).astype(int), 7)
    for b in np.flatnonzero(p.count):
        vb = v[k == b, 0]
        assert vb.min() - 1e-12 <= p.velocity[b] <= vb.max() + 1e-12
    assert np.all(np.isnan(p.velocity[p.count == 0]))


@settings(max_examples=60, deadline=None)
@given(st.floats(0.5, 5.0), st.floats(2.0, 8.0), st.floats(-50, 50), st.floats(0.1, 10))
def test_band_width_moves_and_scales_with_the_layer(z0, w, shift, scale):
    """A linear band of width w in bins of w / 10 on a grid that holds its edges: the
    width is w for every position, and a shifted and stretched layer gives the
    stretched width."""
    h = w / 10
    edges = z0 - 10 * h + h * np.arange(41)
    u = np.clip((0.5 * (edges[:-1] + edges[1:]) - z0) / w, 0, 1)
    band = shear_band(edges, u)
    assert band.width == pytest.approx(w, rel=1e-9)
    moved = shear_band(shift + scale * edges, u)
    assert moved.width == pytest.approx(scale * w, rel=1e-9)
    assert moved.centre == pytest.approx(shift + scale * band.centre, rel=1e-9, abs=1e-9)


def test_inertial_number_and_nominal_rate():
    """I = gamma_dot d sqrt(rho / P): 1e-3 at gamma_dot = 1e-3 / (d sqrt(rho / P))."""
    d, rho, p = 1.0, 2100.0, 1e6
    rate = nominal_shear_rate(V_PLATE, H)
    assert rate == pytest.approx(V_PLATE / H)
    assert nominal_shear_rate(1.0, 2.0, base_velocity=-1.0) == pytest.approx(1.0)
    assert inertial_number(rate, d, rho, p) == pytest.approx(rate * math.sqrt(rho / p))
    quasi = 1e-3 / (d * math.sqrt(rho / p))
    assert inertial_number(quasi, d, rho, p) == pytest.approx(QUASI_STATIC_INERTIAL_NUMBER)
    np.testing.assert_allclose(inertial_number([-1.0, 2.0], d, rho, p),
                               np.array([1.0, 2.0]) * math.sqrt(rho / p))


def test_errors_name_the_parameter():
    x, v, r = layer(lambda z: z / H)
    with pytest.raises(ValueError, match="positions must have shape"):
        velocity_profile(x[:, :2], v, r)
    with pytest.raises(ValueError, match="velocities"):
        velocity_profile(x, v[:-1], r)
    with pytest.raises(ValueError, match="radii"):
        velocity_profile(x, v, -r)
    with pytest.raises(ValueError, match="at least one particle"):
        velocity_profile(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0))
    with pytest.raises(ValueError, match="bins"):
        velocity_profile(x, v, r, bins=0)
    with pytest.raises(ValueError, match="bins: edges"):
        velocity_profile(x, v, r, bins=[0.0, 1.0, 0.5])
    with pytest.raises(ValueError, match="not both"):
        velocity_profile(x, v, r, bins=[0.0, 1.0], z_range=(0, 1))
    with pytest.raises(ValueError, match="z_range"):
        velocity_profile(x, v, r, z_range=(1.0, 1.0))
    with pytest.raises(ValueError, match="plate_velocity"):
        velocity_profile(x, v, r, plate_velocity=0.0)
    with pytest.raises(ValueError, match="weighting"):
        velocity_profile(x, v, r, weighting="mass")
    with pytest.raises(ValueError, match="levels"):
        shear_band([0, 1, 2], [0, 1], levels=(0.9, 0.1))
    with pytest.raises(ValueError, match="one more value"):
        shear_band([0, 1], [0, 1])
    with pytest.raises(ValueError, match="thickness"):
        nominal_shear_rate(1.0, 0.0)
    with pytest.raises(ValueError, match="pressure"):
        inertial_number(1.0, 1.0, 1.0, 0.0)


def test_plate_velocity_is_the_mean_of_the_spheres_glued_to_the_top_plate():
    x, v, r = layer(lambda z: z / H)
    plate = np.where(x[:, 2] > H - 0.5, 2, np.where(x[:, 2] < 0.5, 1, 0)).astype(np.int8)
    v[plate == 2, 0] = V_PLATE
    snap = Snapshot(position=x, velocity=v, radius=r, plate=plate)
    assert plate_velocity(snap) == pytest.approx(V_PLATE, rel=1e-12)
    # nothing glued to the top plate, or no plate array (before any shear phase): None
    assert plate_velocity(Snapshot(position=x, velocity=v, radius=r,
                                   plate=np.minimum(plate, 1))) is None
    assert plate_velocity(Snapshot(position=x, velocity=v, radius=r)) is None
