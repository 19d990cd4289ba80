"""Pressure solution against exact solutions (docs/model.md 10)."""

import math

import numpy as np
import pytest
import tomli_w
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.integrate import quad
from scipy.optimize import brentq

from ipsdem import read_results
from ipsdem.analysis import (
    lattice_porosity,
    lattice_rate_diffusion,
    lattice_rate_interface,
    lattice_strain,
)
from ipsdem.engine import params as P
from ipsdem.engine.contact import dissolution_step, dissolved_growth, pressure_solution_rate
from ipsdem.engine.contact.area import lens_radius_sq
from ipsdem.engine.state import sphere_mass
from ipsdem.model.config import ConfigError, load_config, loads_config
from ipsdem.model.kinetics import HALITE, z_from_material
from ipsdem.runs.simulation import Simulation

from conftest import creep_phase, hold_phase, lattice_config, write_spheres

K = 2.65e9
RHO = 2100.0
C_D = 2 * math.pi


def run_spheres(tmp_path, x, r, size, t_end, *, pressure_solution, output, **phase):
    """Spheres ``x``, ``r`` of a file in a periodic box ``size`` wide between planes at 0
    and 100, under one ``fixed`` phase with pressure solution on (and the ``phase`` keys)
    until the time ``t_end``: the simulation and its results."""
    write_spheres(tmp_path / "s.csv", x, r)
    (tmp_path / "c.toml").write_text(tomli_w.dumps({
        "sample": {"source": "file", "path": "s.csv"},
        "domain": {"lateral": "periodic", "size": list(size), "bottom": 0.0, "top": 100.0},
        "pressure_solution": pressure_solution,
        "phase": [{"kind": "fixed", "pressure_solution": True, "until": {"time": t_end}}
                  | phase],
        "output": output,
    }))
    sim = Simulation(load_config(tmp_path / "c.toml"))
    sim.run(tmp_path / "r.h5", progress=False)
    return sim, read_results(tmp_path / "r.h5")


# ---------------------------------------------------------------- two spheres, constant force
@pytest.mark.parametrize("update", ["explicit", "implicit"])
@pytest.mark.parametrize("r1,r2", [(1.0, 1.0), (1.0, 0.6)])
def test_two_spheres_constant_force_follow_exact_overlap(tmp_path, r1, r2, update):
    """Sphere 2 rests on sphere 1 on the bottom plane; gravity gives F = m2 g on the contact.

    The total overlap grows as ``dh/dt = C_d Z_d F / A(h)^2`` from the elastic
    ``h0 = F / k``; exact ``t(h) = (1 / (C_d Z_d F)) integral A(h)^2 dh``
    (``pi^2 (r h - h^2/4)^2`` for equal radii).  Tolerance: overlap against
    time to 1e-3 relative while the contact area grows tenfold.
    """
    m1, m2 = (float(sphere_mass(np.array(r), RHO)) for r in (r1, r2))
    h0 = 1e-3 * r2
    g = K * h0 / m2  # F = m2 g = k h0
    f = m2 * g
    z = 1e-15  # first step: the dissolved overlap grows by 0.14 % of the elastic one
    hw = (m1 + m2) * g / K  # the wall contact carries both spheres (elastic only)
    z1 = r1 - hw
    x = [[5.0, 5.0, z1], [5.0, 5.0, z1 + r1 + r2 - h0]]

    def area(h):
        return math.pi * lens_radius_sq(r1 + r2 - h, r1, r2)

    # when the area has grown tenfold
    h_end = brentq(lambda h: area(h) - 10 * area(h0), h0, 0.5 * r2)
    t_end = quad(lambda h: area(h) ** 2, h0, h_end, epsabs=0, epsrel=1e-12)[0] / (C_D * z * f)
    _, res = run_spheres(tmp_path, x, [r1, r2], (10.0, 10.0), t_end, gravity=g,
                         pressure_solution={"law": "diffusion", "z": z, "update": update},
                         output={"sample_every": 1000, "snapshot_every": 20000})
    times, overlaps = [], []
    for snap in res.snapshots:
        if len(snap["overlap"]):
            times.append(snap["time"])
            overlaps.append(snap["overlap"][0])
    assert len(times) >= 8
    for t, h in zip(times, overlaps):
        t_of_h = lambda hh: quad(lambda u: area(u) ** 2, h0, hh, epsabs=0, epsrel=1e-12)[0] / (
            C_D * z * f) - t
        exact = brentq(t_of_h, h0 * (1 - 1e-9), h_end * 1.5)
        assert h == pytest.approx(exact, rel=1e-3), (t, h, exact)
    assert overlaps[-1] == pytest.approx(h_end, rel=1e-3)
    assert area(overlaps[-1]) / area(h0) == pytest.approx(10, rel=5e-3)


# ---------------------------------------------------------------- fixed overlap: relaxation
@pytest.mark.parametrize("update", ["explicit", "implicit"])
def test_fixed_overlap_force_relaxes_exponentially(tmp_path, update):
    """A periodic chain of three spheres at fixed total overlap (no sphere can move).

    ``A`` is constant, so ``F(t) = F0 exp(-C_d Z_d k t / A^2)``; tolerance 1e-3.
    """
    h = 0.01
    pitch = 2.0 - h
    x = [[(k + 0.5) * pitch, 3.0, 50.0] for k in range(3)]
    area = math.pi * (h - h * h / 4)
    z = 4.9e-14
    lam = C_D * z * K / area**2
    t_end = 3.0 / lam
    sim, res = run_spheres(tmp_path, x, [1.0, 1.0, 1.0], (3 * pitch, 6.0), t_end,
                           pressure_solution={"z": z, "update": update},
                           output={"sample_every": 500, "snapshot_every": 2000})
    f0 = K * h
    n = 0
    for snap in res.snapshots:
        fn = np.linalg.norm(snap["normal_force"], axis=1)
        assert len(fn) == 3
        np.testing.assert_allclose(snap["overlap"], h, rtol=1e-9)
        np.testing.assert_allclose(snap["contact_area"], area, rtol=1e-9)
        np.testing.assert_allclose(fn, f0 * math.exp(-lam * snap["time"]), rtol=1e-3)
        n += 1
    assert n >= 10
    assert np.linalg.norm(sim.state.particles.x - np.array(x)) < 1e-9


# ---------------------------------------------------------------- the growth in one division
_positive = st.floats(min_value=-12.0, max_value=12.0).map(lambda e: 10.0 ** e)


@settings(max_examples=300, deadline=None)
@given(elastic=_positive, area=_positive, c=_positive, z=_positive, kn=_positive,
       dt=_positive, law=st.sampled_from([P.PS_DIFFUSION, P.PS_INTERFACE]),
       implicit=st.booleans())
def test_growth_in_one_division_equals_rate_then_step(elastic, area, c, z, kn, dt, law,
                                                      implicit):
    """The loops' growth of the dissolved overlap (``e K / (A^p + K)`` implicit, ``e K / A^p``
    explicit, ``K = C Z kn dt``) equals the rate law's ``V_ps`` (``Fn = kn e``) put through
    the step's update, to rounding; the implicit growth never exceeds the elastic overlap."""
    fn = kn * elastic
    ref = dissolution_step(pressure_solution_rate(law, c, z, fn, area), dt, fn, kn, implicit)
    got = dissolved_growth(elastic, area, law, c * z * kn * dt, implicit)
    assume(math.isfinite(ref) and ref > 1e-290 and fn < 1e290)
    assert got == pytest.approx(ref, rel=1e-13)
    if implicit:
        assert got <= elastic


@pytest.mark.parametrize("law", [P.PS_DIFFUSION, P.PS_INTERFACE])
@pytest.mark.parametrize("implicit", [False, True])
def test_growth_is_zero_without_load_or_area(law, implicit):
    for elastic, area in ((0.0, 1.0), (-1e-6, 1.0), (1e-6, 0.0), (1e-6, -1.0)):
        assert dissolved_growth(elastic, area, law, 1e-3, implicit) == 0.0
        fn = max(elastic, 0.0) * 1e9
        assert dissolution_step(pressure_solution_rate(law, 1.0, 1e-12, fn, area), 1.0, fn,
                                1e9, implicit) == 0.0


# ---------------------------------------------------------------- a contact as it forms
def _forming_contact(dt: float, update: int, z: float, speed: float, h_end: float):
    """Two unit spheres pressed together at ``speed`` from first touch to the overlap
    ``h_end``, through the scalar kernel: the final normal force and the largest
    ``delta - dx`` seen (a gap opened in the contact where it is positive)."""
    from ipsdem.engine.forces import pair_force

    delta, gap, fn = 0.0, -math.inf, 0.0
    for n in range(1, int(round(h_end / (speed * dt))) + 1):
        h = speed * dt * n
        out = pair_force(0.0, 0.0, 2.0 - h, 1.0, 1.0, 0.0, 0.0, -speed, 0.0, 0.0, 0.0,
                         0.0, 0.0, 0.0, 0.0, 0.0, 0.0, delta, K, K, 0.0, P.PS_DIFFUSION, C_D,
                         z, dt, False, update == P.PS_UPDATE_IMPLICIT, False)
        fn, delta = out[1], out[14]
        gap = max(gap, delta - h)
    return fn, gap


def test_forming_contact_implicit_update_converges_where_explicit_opens_a_gap():
    """A contact closing at a constant speed ``v``: ``d e / dt = v - C_d Z k e / A(h)^2``
    for its elastic overlap ``e`` at total overlap ``h = v t`` (derived).  Near first touch
    ``A`` is tiny and the relaxation stiff.  The explicit update (paper section 3.1)
    dissolves ``C_d Z k / (4 pi^2 r*^2 v)`` in the first step whatever ``dt``: here 0.995
    of a radius, a gap through which the spheres pass without force.  The implicit one
    never passes the total overlap and converges at first order to the exact force."""
    from scipy.integrate import solve_ivp

    speed, h_end = 1e-3, 1e-3
    z = 5.9e-13  # C_d Z k dt / A^2 = 1 at h = 1e-4 for dt = 1e-4: a stiff start

    def area(h):
        return math.pi * lens_radius_sq(2.0 - h, 1.0, 1.0)

    t0 = 1e-5 * h_end / speed  # from the quasi-steady elastic overlap e = v A^2 / (C_d Z k)
    sol = solve_ivp(lambda t, e: [speed - C_D * z * K * e[0] / area(speed * t) ** 2],
                    (t0, h_end / speed), [speed * area(speed * t0) ** 2 / (C_D * z * K)],
                    method="Radau", rtol=1e-11, atol=1e-20)
    exact = K * sol.y[0, -1]
    steps = (1e-4, 5e-5, 2.5e-5)
    errors = []
    for dt in steps:
        fn, gap = _forming_contact(dt, P.PS_UPDATE_IMPLICIT, z, speed, h_end)
        assert gap <= 0.0
        errors.append(fn / exact - 1.0)
    assert abs(errors[-1]) < 0.03
    for coarse, fine in zip(errors, errors[1:]):
        assert fine / coarse == pytest.approx(0.5, abs=0.05)
    gaps = [_forming_contact(dt, P.PS_UPDATE_EXPLICIT, z, speed, h_end)[1] for dt in steps]
    first = C_D * z * K / (4 * math.pi**2 * 0.5**2 * speed)
    for gap in gaps:
        assert gap == pytest.approx(first, rel=0.01)


# ---------------------------------------------------------------- simple cubic lattice
def lattice_creep(tmp_path, *, radius=1.0, stress=1e6, nz=5, strain=0.21, law="diffusion",
                  z=1e-11, scaling="fixed", target=5e-4, prefactor=None):
    """Creep of a 3 x 3 x nz lattice; returns lattice strain e, rate de/dt, rate*, stress."""
    pre = {"prefactor": prefactor} if prefactor else {}
    creep = creep_phase(f"{{ strain = {strain}, steps = 3000000 }}", stress=stress,
                        name="creep", law=law, z=z, scaling=scaling,
                        adaptive={"inertial_number": target}, **pre)
    text = lattice_config(nx=3, ny=3, nz=nz, radius=radius, stress=stress, extra_phases=creep,
                          output="[output]\nsample_every = 100")
    sim = Simulation(loads_config(text))
    sim.run(tmp_path / f"creep-{radius}-{stress}-{law}-{scaling}.h5", progress=False)
    res = read_results(tmp_path / f"creep-{radius}-{stress}-{law}-{scaling}.h5")
    creep = res["phase"] == 1
    force = 4 * stress * radius**2
    height = sim.h0 * (1 - res["axial_strain"][creep])
    # height = nz 2r - (nz - 1) h - 2 h_wall: solve for the contacts' overlap h = 2 r e
    h = (nz * 2 * radius - 2 * force / K - height) / (nz - 1)
    e = h / (2 * radius)
    t = res["time"][creep]
    rate = np.gradient(e, t)
    rate_star = np.gradient(e, res["time_star"][creep])
    return e[1:-1], rate[1:-1], rate_star[1:-1], res["wall_stress"][creep][1:-1], res, sim


@pytest.mark.slow
def test_lattice_creep_rate_matches_exact_from_2_to_20_percent(tmp_path):
    """Adaptive Z: rate* against strain matches ``2 C_d / (pi^2 e^2 (2 - e)^2)`` to 1 %.

    In dimensionless form, ``rate* = rate r^3 / (Z sigma)``, the exact lattice
    rate holds whatever Z the run uses at each moment.
    """
    e, _, rate_star, stress, res, _ = lattice_creep(tmp_path, scaling="adaptive")
    window = (e >= 0.02) & (e <= 0.20)
    assert window.sum() > 100
    exact = 2 * C_D / (math.pi**2 * e**2 * (2 - e) ** 2)
    np.testing.assert_allclose(rate_star[window], exact[window], rtol=0.01)
    # the servo held the stress throughout (0.1 %) and Z rose as the contacts grew
    assert np.max(np.abs(stress[window] / 1e6 - 1)) < 1e-3
    z = res["z_model"][res["phase"] == 1]
    assert z[-1] > 20 * z[1]


@pytest.mark.slow
def test_lattice_creep_fixed_z_matches_exact_rate(tmp_path):
    """Fixed Z, real time: ``de/dt = 2 C_d Z sigma / (pi^2 r^3 e^2 (2 - e)^2)`` to 1 % (2 to 6 %)."""
    z = 1e-11
    e, rate, _, _, _, _ = lattice_creep(tmp_path, z=z, strain=0.062)
    window = (e >= 0.02) & (e <= 0.06)
    assert window.sum() > 100
    np.testing.assert_allclose(rate[window], lattice_rate_diffusion(e[window], z, 1e6, 1.0),
                               rtol=0.01)


def _rate_at(e, rate, e0):
    return float(np.interp(e0, e, rate))


@pytest.mark.slow
def test_lattice_stress_exponent_is_one(tmp_path):
    """Same Z, stresses 0.5 and 2 MPa: log-log slope of rate against stress 1 to 1e-3."""
    runs = {s: lattice_creep(tmp_path, stress=s, strain=0.05)[:2] for s in (0.5e6, 2e6)}
    for e0 in (0.03, 0.04):
        r_lo = _rate_at(*runs[0.5e6], e0)
        r_hi = _rate_at(*runs[2e6], e0)
        assert math.log(r_hi / r_lo) / math.log(4.0) == pytest.approx(1.0, abs=1e-3)


@pytest.mark.slow
def test_lattice_radius_exponent_is_minus_three(tmp_path):
    """Radii 0.5 and 1 at one stress: rate* is the same, i.e. rate ~ Z sigma r^-3, to 1e-3.

    The exponent is ``-3 + d ln(rate*) / d ln(r)`` at a fixed strain; adaptive
    runs at the same inertial number keep both runs equally quasi-static.
    """
    runs = {}
    for radius in (0.5, 1.0):
        e, _, rate_star, *_ = lattice_creep(tmp_path, radius=radius, strain=0.05,
                                            scaling="adaptive", target=1e-4)
        runs[radius] = (e, rate_star)
    for e0 in (0.03, 0.04):
        ratio = _rate_at(*runs[0.5], e0) / _rate_at(*runs[1.0], e0)
        exponent = -3 + math.log(ratio) / math.log(0.5)
        assert exponent == pytest.approx(-3.0, abs=1e-3)


@pytest.mark.slow
def test_lattice_interface_law_matches_its_exact_rate(tmp_path):
    """Interface law on the lattice: ``de/dt = 2 C_i Z_i sigma / (pi r e (2 - e))`` to 1 %.

    Derived like the diffusion form, with ``dh/dt = C_i Z_i F / A``; checked in
    real time at fixed Z between 2 and 10 % strain.
    """
    z = 5e-10
    e, rate, *_ = lattice_creep(tmp_path, law="interface", z=z, strain=0.11)
    window = (e >= 0.02) & (e <= 0.10)
    assert window.sum() > 50
    np.testing.assert_allclose(rate[window], lattice_rate_interface(e[window], z, 1e6, 1.0),
                               rtol=0.01)


@pytest.mark.slow
def test_prefactor_scales_the_rate(tmp_path):
    """Doubling C_d doubles the rate at a given strain (fixed Z), to 1e-3."""
    base = lattice_creep(tmp_path, z=5e-12, strain=0.04)[:2]
    double = lattice_creep(tmp_path, z=5e-12, strain=0.04, prefactor=4 * math.pi)[:2]
    assert _rate_at(*double, 0.03) / _rate_at(*base, 0.03) == pytest.approx(2.0, rel=1e-3)


# ---------------------------------------------------------------- kinetics and units
def test_halite_z_at_40_celsius():
    """Z_d = 4 Omega DCS0 exp(-dH/RT) / (RT) = 9.45e-27 m^3/(Pa s) at 40 C, to 1e-3."""
    assert z_from_material("halite", 313.15) == pytest.approx(9.45e-27, rel=1e-3)
    lo, hi = (z_from_material("halite", 313.15, e) for e in ("low", "high"))
    assert lo / z_from_material("halite", 313.15) == pytest.approx(1.39 / 2.79)
    assert hi / z_from_material("halite", 313.15) == pytest.approx(4.19 / 2.79)
    assert HALITE["mean"].activation_enthalpy == 24.5e3


def test_real_units_follow_from_the_scaling(tmp_path):
    """Results carry t*, rate* and real time and rate; their ratios are the scaling rules."""
    text = lattice_config(nx=3, ny=3, nz=3, extra_phases=creep_phase(
        3000, stress=1.08e6, z=1e-13,
        real={"radius": 31.5e-6, "material": "halite", "temperature": 313.15}),
        stress=1.08e6, output="[output]\nsample_every = 100")
    sim = Simulation(loads_config(text))
    sim.run(tmp_path / "r.h5", progress=False)
    res = read_results(tmp_path / "r.h5")
    on = res["phase"] == 1
    t_ps = res["time"][on] - res["time"][on][0]
    z_real = z_from_material("halite", 313.15)
    factor = (1e-13 / 1.0**3) / (z_real / 31.5e-6**3)  # real seconds per model second
    # docs/model.md 7.1: real rates are model rates x 3.07 for the paper's Z_d = 9.58e-27
    assert 1 / factor == pytest.approx(3.07 * z_real / 9.58e-27, rel=2e-3)
    np.testing.assert_allclose(res["time_star"][on] - res["time_star"][on][0],
                               t_ps * 1e-13 * 1.08e6, rtol=1e-9)
    np.testing.assert_allclose(res["time_real"][on] - res["time_real"][on][0], t_ps * factor,
                               rtol=1e-9)
    rate = res["axial_strain_rate"][on][1:]
    np.testing.assert_allclose(res["axial_strain_rate_star"][on][1:], rate / (1e-13 * 1.08e6),
                               rtol=1e-9)
    np.testing.assert_allclose(res["axial_strain_rate_real"][on][1:], rate / factor, rtol=1e-9)
    # the dry loading phase has no dimensionless clock
    assert np.all(res["time_star"][res["phase"] == 0] == 0)
    assert np.all(np.isnan(res["axial_strain_rate_star"][res["phase"] == 0]))


def test_z_from_real_material_when_model_z_is_absent():
    text = lattice_config(nx=3, ny=3, nz=3, extra_phases=creep_phase(
        10, real={"radius": 1e-4, "material": "halite", "temperature": 313.15}))
    sim = Simulation(loads_config(text))
    sim.run(progress=False)
    assert sim.state.par[P.PS_Z] == pytest.approx(z_from_material("halite", 313.15) / 1e-12)


def test_update_is_implicit_unless_given():
    """Unset, the update is the convergent (implicit) one with either scaling; the literal
    explicit update of the paper's text only when asked for (docs/config.md); the kernels
    get it, and a configuration read back from results runs the same update."""
    def sim(extra):
        return Simulation(loads_config(lattice_config(
            extra_phases="[pressure_solution]\nz = 1e-13\n" + extra)))

    for extra, want in (("", P.PS_UPDATE_IMPLICIT),
                        ('scaling = "adaptive"', P.PS_UPDATE_IMPLICIT),
                        ('scaling = "adaptive"\nupdate = "explicit"', P.PS_UPDATE_EXPLICIT),
                        ('update = "explicit"', P.PS_UPDATE_EXPLICIT)):
        s = sim(extra)
        assert s.state.par[P.PS_UPDATE] == want, extra
        name = "implicit" if want == P.PS_UPDATE_IMPLICIT else "explicit"
        assert s.cfg.pressure_solution.update == name
        assert loads_config(s.cfg.to_toml()).pressure_solution.update == name


def test_pressure_solution_config_errors():
    with pytest.raises(ConfigError, match="pressure solution on"):
        loads_config(lattice_config(extra_phases=creep_phase(10)))
    with pytest.raises(ConfigError, match="update"):
        loads_config(lattice_config(extra_phases='[pressure_solution]\nz = 1e-13\n'
                                                 'update = "euler"'))
    with pytest.raises(ConfigError, match="give 'z'"):
        loads_config(lattice_config(extra_phases='[pressure_solution]\nlaw = "diffusion"'))
    with pytest.raises(ConfigError, match="'material' and 'temperature'"):
        loads_config(lattice_config(extra_phases="[pressure_solution]\nz = 1e-13\n"
                                                 "[pressure_solution.real]\nradius = 1e-5"))


def test_pressure_solution_is_off_in_dry_phases():
    """A dry phase leaves every dissolved overlap at zero."""
    sim = Simulation(loads_config(lattice_config(
        nx=3, ny=3, nz=3, extra_phases=hold_phase(2000) + "[pressure_solution]\nz = 1e-10\n")))
    sim.run(progress=False)
    assert np.all(sim.state.lists.hd == 0.0) and sim.state.par[P.PS_LAW] == P.PS_OFF


def test_wall_pressure_solution_switch(tmp_path):
    """With walls = true the sphere-wall contacts dissolve too; by default they do not."""
    for walls in (False, True):
        sim = Simulation(loads_config(lattice_config(
            nx=3, ny=3, nz=3, extra_phases=creep_phase(2000, z=1e-11, walls=walls))))
        sim.run(progress=False)
        assert np.any(sim.state.lists.hd > 0)
        assert np.any(sim.state.particles.wd > 0) == walls


def test_analytical_model_inverts_and_scales():
    """The simple cubic model: porosity and strain are inverse maps; rate ~ sigma / r^3."""
    e = np.linspace(0.01, 0.3, 30)
    np.testing.assert_allclose(lattice_strain(lattice_porosity(e)), e, rtol=1e-12)
    assert lattice_porosity(0.0) == pytest.approx(1 - math.pi / 6)
    from ipsdem.analysis import rate_vs_porosity

    phi = np.array([0.35, 0.30])
    base = rate_vs_porosity(phi, 1.08e6, 33.5e-6, 313.15)
    np.testing.assert_allclose(rate_vs_porosity(phi, 2.16e6, 33.5e-6, 313.15), 2 * base)
    np.testing.assert_allclose(rate_vs_porosity(phi, 1.08e6, 67e-6, 313.15), base / 8)
    assert np.all(np.diff(base) < 0)  # slower as porosity falls


# ---------------------------------------------------------------- adaptive Z: the sample's rate
def _adaptive_lattice(sample_rate: bool):
    sim = Simulation(loads_config(lattice_config(nx=3, ny=3, nz=3, extra_phases=creep_phase(
        3000, z=1e-12, scaling="adaptive",
        adaptive={"inertial_number": 1e-4, "sample_rate": sample_rate, "rate_window": 500}))))
    sim.run(progress=False)
    return sim


def test_sample_rate_bound_follows_the_strain_rate_per_z():
    """The running mean of rate / Z, and the bound ``I sqrt(sigma / rho) / (d <rate / Z>)``.

    A chunk whose plane moved by ``dh`` adds ``(dh / (h dt)) / Z`` with weight
    ``n / rate_window``; a sample compacting faster than the contacts' approach
    (grains collapsing into pores) then lowers Z below the contact bound, in
    proportion to the rate.
    """
    sim = _adaptive_lattice(True)
    sc, st = sim.scaling, sim.state
    sc.rate_per_z = float("nan")
    z_contacts = sc.adaptive_target()
    # a sample rate 10x what the contact bound allows: Z falls tenfold below it
    speed = 1e-4 * math.sqrt(1e6 / RHO)
    d = 2.0 * sim.derived.r_mean
    sc.rate_per_z = 10 * speed / (d * z_contacts)
    np.testing.assert_allclose(sc.adaptive_target(), z_contacts / 10, rtol=1e-12)
    # a slow sample leaves the contact bound in charge
    sc.rate_per_z = 0.1 * speed / (d * z_contacts)
    assert sc.adaptive_target() == z_contacts
    # the running mean: one chunk of n steps in which the plane came down by dh
    sc.rate_per_z, sc.last_height = 2.0, float(st.box[P.ZTOP] - st.box[P.ZBOT])
    dh, n, dt = 1e-6, 100, sim.derived.dt
    st.box[P.ZTOP] -= dh
    sc._measure_rate(n, n * dt)
    h = float(st.box[P.ZTOP] - st.box[P.ZBOT])
    sample = dh / (h * n * dt) / sc.z
    np.testing.assert_allclose(sc.rate_per_z, 2.0 + n / 500 * (sample - 2.0), rtol=1e-9)


def test_adaptive_z_with_no_loaded_contact_runs_at_z_zero_without_an_error(tmp_path):
    """Pressure solution on in a lattice whose spheres do not touch: no contact carries
    load, so adaptive Z is 0 (nothing to bound it by); the run goes on, t* stands still
    and the rate* column is NaN rather than a division by zero."""
    sim = Simulation(loads_config("""
[sample]
source = "lattice"
nx = 2
ny = 2
nz = 2
radius = 1.0
gap = 0.5
[domain]
lateral = "periodic"
[[phase]]
kind = "fixed"
stress = 1e6
pressure_solution = true
until = { steps = 300 }
[pressure_solution]
scaling = "adaptive"
adaptive = { sample_rate = true }
"""))
    sim.run(tmp_path / "apart.h5", progress=False)
    assert sim.scaling.z == 0.0 and sim.scaling.time_star == 0.0
    res = read_results(tmp_path / "apart.h5")
    assert np.all(np.isnan(res["axial_strain_rate_star"][1:]))


def test_adaptive_z_without_a_start_value_is_chosen_from_the_loaded_state():
    """``scaling = "adaptive"`` with no ``z``: the first pressure-solution phase takes the
    bound of its loaded state (``adaptive_target``) and the kernels run at it."""
    sim = Simulation(loads_config(lattice_config(
        nx=2, ny=2, nz=2, extra_phases=creep_phase(200, scaling="adaptive"))))
    sim.run(progress=False)
    assert sim.scaling.z > 0.0 and sim.scaling.time_star > 0.0
    assert sim.state.par[P.PS_Z] == sim.scaling.z and sim.state.par[P.PS_LAW] == P.PS_DIFFUSION


def test_sample_rate_bound_on_a_lattice_changes_little():
    """On the simple cubic lattice compaction is affine: the sample's inertial number
    ``rate d sqrt(rho/sigma)`` equals the contacts' ``V_ps sqrt(rho/sigma)``, so the
    two bounds agree and Z is nearly the same with or without the sample's."""
    z = {flag: _adaptive_lattice(flag).scaling.z for flag in (False, True)}
    assert z[True] <= z[False]
    assert z[True] > 0.8 * z[False]


def test_growth_bound_reads_the_stiffness_of_the_phase():
    """``Z_growth = f min(A^2) / (C k dt)`` with the ``k`` the kernel uses: a creep phase
    that sets its own ``normal_stiffness`` (here 4x the material's) gets a bound 4x lower
    than the material's stiffness would give (derived from the bound in scaling.py)."""
    sim = Simulation(loads_config(lattice_config(nx=3, ny=3, nz=3, extra_phases=creep_phase(
        200, more="normal_stiffness = 1.06e10", z=1e-12, scaling="adaptive",
        adaptive={"inertial_number": 0.5, "max_growth": 1e-3}))))
    sim.run(progress=False)
    sc, st = sim.scaling, sim.state
    assert st.par[P.KN] == 1.06e10
    work = st.work
    loaded = work.pfn > 0
    area = work.parea[loaded][work.pfn[loaded] >= work.pfn[loaded].mean()]
    want = 1e-3 * float(np.min(area * area)) / (sc.c * 1.06e10 * sim.derived.dt)
    # the inertial bound is far above it at this target: the growth bound sets Z
    np.testing.assert_allclose(sc.adaptive_target(), want, rtol=1e-12)
