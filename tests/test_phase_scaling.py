"""A phase's own choice of Z (``[[phase]] scaling``): fixed-Z phases around an adaptive one,
its validation, its clocks and its checkpoints."""

import json
import re

import h5py
import numpy as np
import pytest

import ipsdem
from ipsdem.io.checkpoint import checkpoint_path
from ipsdem.model.config import ConfigError, effective_phase, loads_config
from ipsdem.runs import simulation
from ipsdem.runs.simulation import Simulation, resume

from conftest import hold_phase, lattice_config

Z = 1e-11
STEPS = 3000


def three_holds(extra_output="") -> str:
    """The lattice loaded, then creep at a fixed Z, adaptive, and fixed again."""
    phases = "".join(
        hold_phase(STEPS, name=name, pressure_solution=True,
                   more=f'scaling = "{scaling}"' if scaling else "")
        for name, scaling in (("fixed-1", "fixed"), ("adaptive", "adaptive"),
                              ("fixed-2", None)))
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
    # each 100-step chunk of the adaptive phase at the Z the scaling held over it: the one
    # recorded at the sample before (one sample a chunk here)
    sel = np.flatnonzero(phase == 2)[1:]
    np.testing.assert_allclose(ts[sel] - ts[sel - 1],
                               z[sel - 1] * sigma * (t[sel] - t[sel - 1]) / r_min**3,
                               rtol=1e-9)
    assert not np.allclose(z[sel], Z, rtol=0.01, atol=0.0)


def test_a_resume_in_the_adaptive_phase_goes_on_adapting_bit_for_bit(run, tmp_path,
                                                                      monkeypatch):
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

    monkeypatch.setattr(simulation, "REPORT_EVERY", 0.0)
    with pytest.raises(simulation.Interrupted):
        sim.run(path, progress=False, report=stop_in_adaptive)
    assert checkpoint_path(path).exists() and stop_at is not None
    resume(path, progress=False)
    again = ipsdem.read_results(path)
    for name in ("z_model", "time_star", "porosity", "step"):
        assert np.array_equal(again[name], run[name]), name


def test_a_resume_at_the_end_of_the_adaptive_phase_takes_the_fixed_z_back(
        run, tmp_path, monkeypatch):
    """The checkpoint at a phase's end: the next phase chooses its Z afresh."""
    path = tmp_path / "crashed.h5"
    real = Simulation.run_phase

    def crash_in_fixed_2(self, k, progress):
        if k == 3:
            raise RuntimeError("the machine went down")
        return real(self, k, progress)

    with monkeypatch.context() as m:
        m.setattr(Simulation, "run_phase", crash_in_fixed_2)
        with pytest.raises(RuntimeError):
            Simulation(loads_config(three_holds())).run(path, progress=False)
    resume(path, progress=False)
    again = ipsdem.read_results(path)
    for name in ("z_model", "time_star", "porosity", "step"):
        assert np.array_equal(again[name], run[name]), name


def test_a_checkpoint_of_before_the_phases_own_scaling_resumes_as_it_did(tmp_path,
                                                                          monkeypatch):
    """Its scaling has no ``adaptive`` entry: the configuration's scaling, the only one
    there was, is taken; an adaptive run stopped mid-creep resumes bit for bit."""
    text = lattice_config(nx=3, ny=3, nz=4, extra_phases=hold_phase(
        4000, name="creep", pressure_solution=True),
        output='[pressure_solution]\nscaling = "adaptive"\n'
               "[output]\nsample_every = 100\ncheckpoint_every = 500\n")
    whole, part = tmp_path / "whole.h5", tmp_path / "part.h5"
    Simulation(loads_config(text)).run(whole, progress=False)
    sim = Simulation(loads_config(text))

    def stop_part_way(where):
        if where["phase"] == "creep" and sim.progress.phase_steps >= 1000:
            sim._stop = True

    monkeypatch.setattr(simulation, "REPORT_EVERY", 0.0)
    with pytest.raises(simulation.Interrupted):
        sim.run(part, progress=False, report=stop_part_way)
    with h5py.File(checkpoint_path(part), "r+") as h5:
        progress = json.loads(h5.attrs["progress"])
        assert progress["scaling"].pop("adaptive") is True
        h5.attrs["progress"] = json.dumps(progress)
    resume(part, progress=False)
    a, b = ipsdem.read_results(whole), ipsdem.read_results(part)
    for name in ("z_model", "time_star", "porosity", "step"):
        assert np.array_equal(a[name], b[name]), name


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
    with pytest.raises(ConfigError, match=r"phase\[\d+\].*\(scaling = 'adaptive'\).*hold"):
        loads_config(slide)
    # adaptive for the whole run: its sliding shears are refused, naming that key ...
    whole = text.replace('scaling = "fixed"', 'scaling = "adaptive"')
    assert whole != text
    with pytest.raises(ConfigError, match=r"\(pressure_solution.scaling = 'adaptive'\)"):
        loads_config(whole)
    # ... and where every sliding shear keeps a fixed Z of its own, only the holds adapt
    fixed_slides = loads_config(re.sub(r"(shear_velocity = 0\.[1-9])",
                                       'scaling = "fixed"\n\\1', whole))
    scalings = {p.name: effective_phase(fixed_slides, k).get("scaling")
                for k, p in enumerate(fixed_slides.phase)}
    assert scalings["hold-10"] == "adaptive" and scalings["slide-4"] == "fixed"
