"""Sample making: random insertion, settling under gravity, load cycling, per-phase changes."""

import numpy as np
import pytest

from ipsdem import read_results
from ipsdem.engine import params as P
from ipsdem.engine import stepping
from ipsdem.model.config import ConfigError, loads_config
from ipsdem.runs import observables as obs
from ipsdem.runs.simulation import Simulation

MAKE = """
[sample]
source = "random"
count = {count}
radius = {radius}
solid_fraction = 0.3
[domain]
{domain}
bottom = 0.0
[material]
friction = 0.5
[walls]
friction = {wall_friction}
[run]
seed = {seed}
[[phase]]
name = "settle"
kind = "settle"
until = {{ steps = 200000 }}
{more}
[output]
sample_every = 500
"""

CYCLE = """
[[phase]]
name = "cycle"
kind = "cycle"
stress = 1e5
damping = 0.1
low = 1.0
high = 10.0
tolerance = {tolerance}
max_cycles = {max_cycles}
until = {{ steps = 300000 }}
"""

PERIODIC = 'lateral = "periodic"\nsize = [5.0, 5.0]'


def make(count=150, radius='{ distribution = "uniform", min = 0.5, max = 0.6 }',
         domain=PERIODIC, more="", seed=3, wall_friction=0.0):
    return loads_config(MAKE.format(count=count, radius=radius, domain=domain, more=more,
                                    seed=seed, wall_friction=wall_friction))


def test_random_sample_settles_under_gravity(tmp_path):
    sim = Simulation(make())
    st = sim.state
    p = st.particles
    x0 = p.x.copy()
    assert obs.porosity(st) == pytest.approx(0.7, rel=1e-9)  # the insertion region
    sim.run(tmp_path / "s.h5", progress=False)
    res = read_results(tmp_path / "s.h5")
    assert res["step"][-1] < 200000  # ended by the kinetic-energy criterion
    m = sim.derived.m_mean
    ke = obs.kinetic_energy(st) / p.n
    assert ke < 1e-5 * m * 9.81 * 2 * sim.derived.r_mean
    # the spheres fell and now rest on the bottom plane in a dense pile
    assert np.mean(p.x[:, 2]) < 0.6 * np.mean(x0[:, 2])  # solid fraction 0.3 -> about 0.55
    assert np.any(p.wfn[:, P.WALL_BOTTOM] > 0)
    assert obs.coordination(st) > 3.0
    phi_pile = 1 - np.sum(4 / 3 * np.pi * p.r**3) / (25.0 * np.max(p.x[:, 2] + p.r))
    assert 0.3 < phi_pile < 0.5


def test_spheres_let_go_in_mid_air_are_not_at_rest_before_they_fall(tmp_path):
    """They start with no kinetic energy: below the rest threshold before gravity has sped
    them up. With a coarse threshold and an early first look, the phase must still wait
    for them to fall and come to rest on the bottom plane."""
    text = MAKE.format(count=60, radius='{ distribution = "uniform", min = 0.5, max = 0.6 }',
                       domain=PERIODIC, more="", seed=3, wall_friction=0.0)
    text = text.replace('kind = "settle"', 'kind = "settle"\ntolerance = 0.05')
    text = text.replace("sample_every = 500", "sample_every = 20")
    sim = Simulation(loads_config(text))
    z0 = sim.state.particles.x[:, 2].copy()
    sim.run(tmp_path / "s.h5", progress=False)
    res = read_results(tmp_path / "s.h5")
    assert res.phase_ends[0]["ended_by"] == "at rest"
    p = sim.state.particles
    assert np.mean(p.x[:, 2]) < 0.7 * np.mean(z0)  # they fell
    assert np.any(p.wfn[:, P.WALL_BOTTOM] > 0)


def test_a_sample_that_never_moves_is_at_rest_after_a_free_fall_time(tmp_path):
    """A lattice standing on the bottom plane hardly moves under gravity: at rest once a
    free fall over one diameter would have taken, sqrt(2 d / g), not at the step limit."""
    text = """
[sample]
source = "lattice"
nx = 3
ny = 3
nz = 3
radius = 0.5
[domain]
lateral = "periodic"
size = [3.0, 3.0]
[[phase]]
name = "settle"
kind = "settle"
until = { steps = 200000 }
[output]
sample_every = 100
"""
    sim = Simulation(loads_config(text))
    sim.run(tmp_path / "l.h5", progress=False)
    res = read_results(tmp_path / "l.h5")
    assert res.phase_ends[0]["ended_by"] == "at rest"
    t_fall = np.sqrt(2 * 1.0 / 9.81)
    assert t_fall <= res["time"][-1] < t_fall + 200 * sim.state.par[P.DT]


@pytest.mark.slow
def test_cycling_records_porosity_and_stops_when_it_settles(tmp_path):
    sim = Simulation(make(more=CYCLE.format(tolerance=0.001, max_cycles=6)))
    summary = sim.run(tmp_path / "c.h5", progress=False)
    res = read_results(tmp_path / "c.h5")
    phi = res.cycles["porosity"]
    assert len(phi) >= 2 and list(res.cycles["cycle"]) == list(range(1, len(phi) + 1))
    assert summary.cycles == pytest.approx(list(phi))
    # stopped because the change fell below the tolerance, or at max_cycles
    assert abs(phi[-1] - phi[-2]) < 0.001 or len(phi) == 6
    # loading compacts: porosity after cycling is below that of the settled pile
    cyc = res["phase"] == 1
    assert phi[-1] < res["porosity"][cyc][0]
    # the servo visited both the high and the low stress
    stress = res["wall_stress"][cyc]
    assert stress.max() > 0.9e6 and np.any(np.abs(stress - 1e5) < 1e3)
    # it ends at the low stress (1x), settled
    assert sim.state.box[P.SIGMA_TARGET] == pytest.approx(1e5)


@pytest.mark.slow
def test_cycle_stops_at_max_cycles():
    sim = Simulation(make(more=CYCLE.format(tolerance=1e-12, max_cycles=2)))
    summary = sim.run(progress=False)
    assert len(summary.cycles) == 2


def test_phases_change_friction_stiffness_and_gravity():
    more = """
[[phase]]
name = "dry"
kind = "fixed"
friction = 0.05
wall_friction = 0.2
normal_stiffness = 1e9
until = { steps = 10 }
"""
    sim = Simulation(make(more=more))
    sim.run(progress=False)
    par = sim.state.par
    assert par[P.MU] == 0.05 and par[P.MUW] == 0.2 and par[P.KN] == 1e9
    assert par[P.GRAVITY] == 0.0 and par[P.DAMPING] == 0.0  # off after settling


def test_cylinder_random_sample_with_wall_friction(tmp_path):
    sim = Simulation(make(count=120, domain='lateral = "cylinder"\nradius = 3.0',
                          wall_friction=0.1))
    st = sim.state
    p = st.particles
    assert np.all(np.hypot(p.x[:, 0], p.x[:, 1]) + p.r <= 3.0)
    sim.run(progress=False)
    assert np.any(p.wfn[:, P.WALL_CYLINDER] > 0)
    assert np.all(np.hypot(p.x[:, 0], p.x[:, 1]) + p.r <= 3.0 + 0.01)


@pytest.mark.parametrize("radius", [
    '{ distribution = "gaussian", mean = 0.5, cv = 0.2 }',
    '{ distribution = "powerlaw", dimension = 2.5, min = 0.4, max = 1.0 }',
    '{ distribution = "bimodal", small = 0.4, large = 0.8, fraction = 0.3 }',
])
def test_polydisperse_samples_are_made(radius):
    sim = Simulation(make(radius=radius, more=""))
    r = sim.state.particles.r
    assert r.min() > 0 and len(np.unique(r)) > 1
    stepping.advance(sim.state, 200)  # contacts between unequal spheres work


def test_same_seed_same_sample_other_seed_other_sample():
    a, b, c = (Simulation(make(seed=s)).state.particles for s in (7, 7, 8))
    assert np.array_equal(a.x, b.x) and np.array_equal(a.r, b.r)
    assert not np.array_equal(a.x, c.x)


def test_settle_needs_gravity_and_random_needs_box():
    text = MAKE.format(count=10, radius='{ distribution = "constant", value = 0.5 }',
                       domain=PERIODIC, more="", seed=1, wall_friction=0.0)
    with pytest.raises(ConfigError, match="gravity"):
        loads_config(text.replace('kind = "settle"', 'kind = "settle"\ngravity = 0.0'))
    with pytest.raises(ConfigError, match="tolerance = 0.5: a settle phase"):
        loads_config(text.replace('kind = "settle"', 'kind = "settle"\ntolerance = 0.5'))
    with pytest.raises(ConfigError, match="domain.size"):
        Simulation(loads_config(MAKE.format(
            count=10, radius='{ distribution = "constant", value = 0.5 }',
            domain='lateral = "periodic"', more="", seed=1, wall_friction=0.0)))
    with pytest.raises(ConfigError, match="sample.radius.max"):
        make(radius='{ distribution = "uniform", min = 0.5, max = 0.4 }')
