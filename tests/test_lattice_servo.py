"""The servo-controlled top plane on a simple cubic lattice (exact statics)."""

import numpy as np
import pytest

from ipsdem import read_results
from ipsdem.engine import params as P
from ipsdem.model.config import loads_config
from ipsdem.runs import observables as obs
from ipsdem.runs.simulation import Simulation

from conftest import hold_phase, lattice_config


@pytest.mark.parametrize("radius,stress", [(1.0, 1e6), (0.5, 1e5)])
def test_servo_holds_stress_and_lattice_carries_4_sigma_r2(tmp_path, radius, stress):
    text = lattice_config(nx=4, ny=4, nz=6, radius=radius, stress=stress,
                          extra_phases=hold_phase(4000, stress=stress, name="hold"),
                          output="[output]\nsample_every = 50")
    sim = Simulation(loads_config(text))
    sim.run(tmp_path / "r.h5", progress=False)
    res = read_results(tmp_path / "r.h5")
    hold = res["phase"] == 1
    # within 0.01 % of the target at every sample of the undamped hold
    err = np.abs(res["wall_stress"][hold] - stress) / stress
    assert hold.sum() >= 80 and err.max() < 1e-4, err.max()
    st = sim.state
    # vertical contacts: Fn = 4 sigma r^2 (to 1e-5 relative); lateral ones touch with no force
    c = obs.contacts(st)
    vertical = np.abs(c["normal"][:, 2]) > 0.99
    fn = np.linalg.norm(c["normal_force"], axis=1)
    assert vertical.sum() == 4 * 4 * 5
    np.testing.assert_allclose(fn[vertical], 4 * stress * radius**2, rtol=1e-5)
    assert np.all(fn[~vertical] == 0.0)
    # both planes carry the same stress; the bottom row's wall forces are the same 4 sigma r^2
    assert abs(st.box[P.SIGMA_BOT] - stress) / stress < 1e-4
    # the height follows from the springs in series: nz-1 contacts and two wall contacts
    f = 4 * stress * radius**2
    k = sim.cfg.material.normal_stiffness
    kw = sim.cfg.walls.stiffness
    h_exact = 6 * 2 * radius - 5 * f / k - 2 * f / kw
    assert obs.height(st) == pytest.approx(h_exact, rel=1e-9)
    # porosity counts full sphere volumes
    phi = 1 - 96 * 4 / 3 * np.pi * radius**3 / (st.box[P.AREA] * obs.height(st))
    assert obs.porosity(st) == pytest.approx(phi, rel=1e-12)


def test_unloaded_lattice_porosity_is_simple_cubic():
    sim = Simulation(loads_config(lattice_config(nx=3, ny=3, nz=3)))
    assert obs.porosity(sim.state) == pytest.approx(1 - np.pi / 6, rel=1e-12)


def test_move_phase_moves_top_plane_at_its_velocity():
    text = lattice_config(nx=3, ny=3, nz=3).replace(
        'kind = "load"\nstress = 1000000.0', 'kind = "move"\nvelocity = 0.25'
    ).replace("damping = 0.1\nuntil = { settled = 1e-7, steps = 200000 }",
              "until = { steps = 1000 }")
    cfg = loads_config(text)
    sim = Simulation(cfg)
    z0 = sim.state.box[P.ZTOP]
    sim.run(progress=False)
    dt = sim.state.par[P.DT]
    assert sim.state.box[P.ZTOP] == pytest.approx(z0 + 0.25 * 1000 * dt, rel=1e-12)
    assert sim.state.time == pytest.approx(1000 * dt, rel=1e-12)


def test_fixed_phase_keeps_settled_stress():
    text = lattice_config(nx=3, ny=3, nz=4, extra_phases="""
[[phase]]
kind = "fixed"
until = { time = 0.5 }
""")
    sim = Simulation(loads_config(text))
    sim.run(progress=False)
    st = sim.state
    assert abs(st.box[P.SIGMA_TOP] - 1e6) / 1e6 < 1e-5
    assert st.box[P.VTOP] == 0.0


def test_cylinder_lattice_is_loaded_to_target():
    text = lattice_config(nx=3, ny=3, nz=5, stress=1.08e6,
                          lateral='lateral = "cylinder"\nradius = 4.0',
                          extra_phases=hold_phase(4000, stress=1.08e6, name="hold"))
    sim = Simulation(loads_config(text))
    sim.run(progress=False)
    st = sim.state
    assert st.box[P.AREA] == pytest.approx(np.pi * 16.0)
    assert abs(st.box[P.SIGMA_TOP] - 1.08e6) / 1.08e6 < 1e-4
    # nine columns share the load on the cylinder's area
    c = obs.contacts(st)
    fn = np.linalg.norm(c["normal_force"], axis=1)
    np.testing.assert_allclose(fn[fn > 0], 1.08e6 * np.pi * 16.0 / 9, rtol=1e-4)
