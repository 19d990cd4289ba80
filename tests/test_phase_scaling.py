"""A phase's own choice of Z (``[[phase]] scaling``): fixed-Z phases around an adaptive one,
its validation, its clocks and its checkpoints."""

import math

import numpy as np
import pytest

import ipsdem
from ipsdem.io.checkpoint import checkpoint_path
from ipsdem.model.config import ConfigError, effective_phase, loads_config
from ipsdem.runs.simulation import Simulation, resume

from conftest import hold_phase, lattice_config

Z = 1e-11
STEPS = 3000


def three_holds(extra_output="") -> str:
    """The lattice loaded, then creep at a fixed Z, adaptive, and fixed again."""
    phases = "".join(
        hold_phase(STEPS, name=name, pressure_solution=True,
                   more=f'scaling = "{scaling}"' if scaling else "")
        for name, scaling in (("fixed-1", None), ("adaptive", "adaptive"),
                              ("fixed-2", "fixed")))
    return lattice_config(nx=3, ny=3, nz=4, extra_phases=phases, output=(
        f'[pressure_solution]\nz = {Z}\nscaling = "fixed"\n'
        f"[pressure_solution.adaptive]\ninertial_number = 1e-3\n"
        f"[output]\nsample_every = 100\n{extra_output}"))


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    path = tmp_path_factory.mktemp("scaling") / "r.h5"
    Simulation(loads_config(three_holds())).run(path, progress=False)
    return ipsdem.read_results(path)


def test_an_adaptive_phase_between_fixed_ones_adapts_and_the_fixed_z_comes_back(run):
    phase, z = np.asarray(run["phase"]), np.asarray(run["z_model"])
    fixed_1, adaptive, fixed_2 = (z[phase == k] for k in (1, 2, 3))
    assert np.all(fixed_1 == Z) and np.all(fixed_2 == Z)
    assert np.ptp(adaptive) > 0  # Z chosen as the run goes
    assert not np.allclose(adaptive, Z, rtol=0.01, atol=0.0)
    # from the Z in force it rises by at most max_change (1.1) per update (one as the phase
    # starts, then one every 100 steps, a sample each here), or falls at once
    rise = 1.1 * (1 + 1e-12)
    assert adaptive[0] <= Z * rise**2
    assert np.all(adaptive[1:] <= adaptive[:-1] * rise)


def test_the_clocks_run_at_the_z_in_force(run):
    """t* advances by Z sigma dt / r_min^3 a step (docs/model.md 7.1), at each phase's Z."""
    phase, ts = np.asarray(run["phase"]), np.asarray(run["time_star"])
    t, z = np.asarray(run["time"]), np.asarray(run["z_model"])
    cfg = loads_config(run.config)
    sigma, r_min = cfg.phase[1].stress, 1.0
    for k in (1, 3):  # fixed phases: t* is linear in time with slope Z sigma / r^3
        sel = phase == k
        slope = np.diff(ts[sel]) / np.diff(t[sel])
        np.testing.assert_allclose(slope, Z * sigma / r_min**3, rtol=1e-9)
    sel = phase == 2
    gained = np.diff(ts[sel])
    # each 100-step chunk at the Z the adaptive scaling held over it
    assert np.all(gained > 0)
    assert not np.allclose(gained / np.diff(t[sel]), Z * sigma, rtol=0.01, atol=0.0)


def test_a_resume_in_the_adaptive_phase_goes_on_adapting_bit_for_bit(run, tmp_path):
    """The phase's scaling is part of the checkpoint: a run stopped part way into the
    adaptive phase of a fixed-Z configuration resumes adaptive."""
    path = tmp_path / "stopped.h5"
    cfg = loads_config(three_holds("checkpoint_every = 500\n"))
    sim = Simulation(cfg)

    stop_at = None

    def stop_in_adaptive(where):
        nonlocal stop_at
        if where["phase"] == "adaptive" and stop_at is None:
            stop_at = where["step"]
            sim._stop = True

    import ipsdem.runs.simulation as simulation

    old = simulation.REPORT_EVERY
    simulation.REPORT_EVERY = 0.0
    try:
        with pytest.raises(simulation.Interrupted):
            sim.run(path, progress=False, report=stop_in_adaptive)
    finally:
        simulation.REPORT_EVERY = old
    assert checkpoint_path(path).exists() and stop_at is not None
    resume(path, progress=False)
    again = ipsdem.read_results(path)
    for name in ("z_model", "time_star", "porosity", "step"):
        assert np.array_equal(again[name], run[name]), name


def test_a_phase_scaling_where_it_does_nothing_or_cannot_hold_is_refused():
    base = lattice_config(nx=3, ny=3, nz=4, output='[pressure_solution]\nz = 1e-11\n')
    off = base.replace('until = { settled = 1e-7', 'scaling = "adaptive"\nuntil = { settled = 1e-7')
    with pytest.raises(ConfigError, match="'scaling'.*pressure solution on"):
        loads_config(off)
    no_z = lattice_config(nx=3, ny=3, nz=4, extra_phases=hold_phase(
        100, pressure_solution=True, more='scaling = "fixed"'),
        output='[pressure_solution]\nscaling = "adaptive"\n')
    with pytest.raises(ConfigError, match="fixed Z.*pressure_solution.z"):
        loads_config(no_z)
    with pytest.raises(ConfigError, match="scaling"):
        loads_config(three_holds().replace('scaling = "adaptive"', 'scaling = "quick"'))


def test_effective_phase_shows_the_scaling_in_force():
    cfg = loads_config(three_holds())
    assert [effective_phase(cfg, k).get("scaling") for k in range(4)] == \
        [None, "fixed", "adaptive", "fixed"]


def test_a_shear_hold_may_adapt_a_sliding_shear_may_not(tmp_path):
    """A hold between slides (shear_velocity 0) may adapt its Z; a shear that moves may
    not, whatever says so: its velocity would stand for another real one as Z changed."""
    from ipsdem.cli import example_text

    text = example_text("gouge")
    hold = text.replace('name = "hold-10"\nkind = "shear"',
                        'name = "hold-10"\nkind = "shear"\nscaling = "adaptive"')
    assert hold != text
    cfg = loads_config(hold)
    assert effective_phase(cfg, [p.name for p in cfg.phase].index("hold-10"))["scaling"] == \
        "adaptive"
    slide = text.replace('name = "slide-4"\nkind = "shear"',
                         'name = "slide-4"\nkind = "shear"\nscaling = "adaptive"')
    with pytest.raises(ConfigError, match="adaptive Z.*scaling = 'adaptive'.*hold"):
        loads_config(slide)
    assert math.isfinite(cfg.pressure_solution.z)
