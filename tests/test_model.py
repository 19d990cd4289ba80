"""The typed model over the packed arrays (``ipsdem.model.parameters``): every slot packed
from a named field, the defaults resolved once, and a model that lacks a value stopped before
a kernel reads it."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from ipsdem.engine import params as P
from ipsdem.model.config import effective_phase, loads_config
from ipsdem.model.parameters import (
    Boundary,
    ContactLaw,
    ContactPoint,
    Guards,
    Integration,
    Lateral,
    Law,
    Model,
    PressureSolution,
    Servo,
    TangentialRotation,
    Update,
    WallLaw,
    contact_law,
    pack,
    pack_box,
    wall_law,
)
from ipsdem.runs.simulation import Simulation, prepare

from conftest import creep_phase, lattice_config


def full_model(**ps) -> Model:
    """A model with a distinct value in every field, pressure solution acting."""
    return Model(
        contact=ContactLaw(kn=1.1e9, ks=1.2e9, friction=0.3,
                           rotation=TangentialRotation.RESCALE,
                           contact_point=ContactPoint.RADIUS),
        walls=WallLaw(stiffness=1.3e9, shear_stiffness=1.4e9, friction=0.2),
        integration=Integration(dt=1e-4, skin=0.2, margin=0.02, gravity=9.81, damping=0.1),
        guards=Guards(max_speed=50.0, max_overlap=0.4),
        pressure_solution=PressureSolution(**({"law": Law.INTERFACE, "z": 1e-12, "c": 1.5,
                                               "walls": True, "update": Update.IMPLICIT,
                                               "active": True} | ps)),
    )


def test_pack_sets_every_slot_from_its_field():
    par = pack(full_model())
    assert par.shape == (P.NPAR,) and np.all(np.isfinite(par))
    want = {P.KN: 1.1e9, P.KS: 1.2e9, P.MU: 0.3, P.ROTATION: P.ROTATE_RESCALE,
            P.CONTACT_POINT: P.CONTACT_RADIUS, P.KWN: 1.3e9, P.KWS: 1.4e9, P.MUW: 0.2,
            P.DT: 1e-4, P.SKIN: 0.2, P.MARGIN: 0.02, P.GRAVITY: 9.81, P.DAMPING: 0.1,
            P.MAX_SPEED: 50.0, P.MAX_OVERLAP: 0.4, P.PS_LAW: P.PS_INTERFACE, P.PS_Z: 1e-12,
            P.PS_C: 1.5, P.PS_WALLS: 1.0, P.PS_UPDATE: P.PS_UPDATE_IMPLICIT}
    assert sorted(want) == list(range(P.NPAR))  # the table above names every slot
    for slot, value in want.items():
        assert par[slot] == value, slot
    # inactive, the kernels get the law off; no Z chosen yet packs as 0
    off = pack(full_model(active=False, z=None))
    assert off[P.PS_LAW] == P.PS_OFF and off[P.PS_Z] == 0.0 and off[P.PS_C] == 1.5


def test_pack_stops_on_a_slot_or_a_value_left_out(monkeypatch):
    # a field left out of the model cannot be built at all
    with pytest.raises(TypeError, match="friction"):
        WallLaw(stiffness=1.0, shear_stiffness=1.0)
    # a field without a value, or with one the kernels cannot take, is named
    bad = full_model()
    cases = [
        (dataclasses.replace(bad, contact=dataclasses.replace(bad.contact, ks=None)),
         TypeError, "contact.ks"),
        (dataclasses.replace(bad, guards=Guards(max_speed=float("nan"), max_overlap=0.5)),
         ValueError, "guards.max_speed"),
        (dataclasses.replace(bad, contact=dataclasses.replace(bad.contact,
                                                              contact_point="radius")),
         TypeError, "contact.contact_point"),
        (full_model(z=None), ValueError, "pressure_solution.z"),
        (full_model(walls=1), TypeError, "pressure_solution.walls"),
    ]
    for model, error, field in cases:
        with pytest.raises(error, match=field):
            pack(model)
    # a slot that pack does not fill (as one added to params but not to pack would be)
    monkeypatch.setattr(P, "NPAR", P.NPAR + 1)
    with pytest.raises(ValueError, match="not set"):
        pack(full_model())


def test_pack_box_sets_every_slot():
    box = pack_box(Boundary.periodic(12.0, 10.0, -1.0), 30.0)
    assert box.shape == (P.NBOX,) and np.all(np.isfinite(box))
    assert box[P.LATERAL] == P.LATERAL_PERIODIC and (box[P.LX], box[P.LY]) == (12.0, 10.0)
    assert (box[P.ZBOT], box[P.ZTOP], box[P.AREA]) == (-1.0, 30.0, 120.0)
    assert box[P.TOP_MODE] == P.TOP_FIXED and box[P.VTOP] == 0.0
    cyl = pack_box(Boundary.cylinder(4.0, 0.0), 20.0)
    assert cyl[P.LATERAL] == P.LATERAL_CYLINDER and cyl[P.RCYL] == 4.0
    assert cyl[P.AREA] == math.pi * 16.0 and np.all(np.isfinite(cyl))
    with pytest.raises(TypeError, match="boundary.radius"):
        pack_box(Boundary(lateral=Lateral.CYLINDER, bottom=0.0), 1.0)


PHASES = """
[walls]
friction = 0.1
[[phase]]
kind = "settle"
until = { steps = 10 }
[[phase]]
kind = "fixed"
friction = 0.05
wall_friction = 0.3
normal_stiffness = 1e9
until = { steps = 10 }
[[phase]]
kind = "cycle"
stress = 1e5
shear_stiffness = 4e9
until = { steps = 10 }
""" + creep_phase(10, law="diffusion",
                  real={"radius": 1e-4, "material": "halite", "temperature": 313.15})


def _model(text: str):
    cfg = loads_config(text)
    _, _, _, _, derived = prepare(cfg)
    return cfg, derived, Model.from_config(cfg, derived)


def test_from_config_and_for_phase_resolve_the_defaults():
    """docs/model.md 2.3 (ks = kn unless given; a phase's friction replaces the material's),
    5.2 (gravity and damping per phase), 5.3 (the speed guard), 3.2 and 7.1 (prefactor and
    the model Z from the real material)."""
    from ipsdem.model.kinetics import z_from_material

    cfg, d, model = _model(lattice_config(nx=2, ny=2, nz=2, extra_phases=PHASES))
    base = model
    assert base.contact.kn == base.contact.ks == 2.65e9  # shear stiffness = normal stiffness
    assert base.contact.friction == 0.6 and base.walls.friction == 0.1
    assert base.walls.shear_stiffness == base.walls.stiffness == 2.65e9
    assert base.contact.rotation is TangentialRotation.PROJECT
    assert base.contact.contact_point is ContactPoint.PLANE
    assert (base.integration.gravity, base.integration.damping) == (0.0, 0.0)
    assert base.integration.dt == d.dt and base.integration.skin == d.skin
    assert base.guards.max_speed == 0.1 * d.r_min / d.dt and base.guards.max_overlap == 0.5
    ps = base.pressure_solution
    assert ps.law is Law.DIFFUSION and ps.c == 2 * math.pi and not ps.active
    assert ps.update is Update.IMPLICIT and ps.walls is False
    assert ps.z == pytest.approx(z_from_material("halite", 313.15) * (d.r_min / 1e-4) ** 3)

    load, settle, fixed, cycle, hold = (model.for_phase(p) for p in cfg.phase)
    assert (settle.integration.gravity, settle.integration.damping) == (9.81, 0.1)
    assert (fixed.integration.gravity, fixed.integration.damping) == (0.0, 0.0)
    assert load.integration.damping == 0.1  # its own damping (lattice_config)
    # the phase's friction overrides the material's, its wall friction the walls'
    assert fixed.contact.friction == 0.05 and fixed.walls.friction == 0.3
    assert settle.contact.friction == 0.6 and settle.walls.friction == 0.1
    # a phase's normal stiffness is its shear stiffness too, unless one is given
    assert fixed.contact.kn == fixed.contact.ks == 1e9
    assert (cycle.contact.kn, cycle.contact.ks) == (2.65e9, 4e9)
    assert [m.pressure_solution.active for m in (load, settle, fixed, cycle, hold)] == \
        [False, False, False, False, True]
    assert hold.pressure_solution.acting is Law.DIFFUSION
    assert fixed.pressure_solution.acting is Law.OFF
    # the phase changes only what it sets
    assert fixed.integration.dt == base.integration.dt and fixed.guards == base.guards
    # what `ipsdem check` shows is what the run resolves
    shown = effective_phase(cfg, 2)
    assert (shown["friction"], shown["wall_friction"]) == (0.05, 0.3)
    assert shown["normal_stiffness"] == shown["shear_stiffness"] == 1e9
    # and the time step is set for the stiffest of all phases
    assert d.k_max == 4e9


def test_material_shear_stiffness_outranks_a_phase_normal_stiffness():
    text = lattice_config(nx=2, ny=2, nz=2, extra_phases=PHASES).replace(
        "[material]", "[material]\nshear_stiffness = 2e9")
    cfg, _, model = _model(text)
    assert model.contact.ks == 2e9 and model.contact.kn == 2.65e9
    fixed = model.for_phase(cfg.phase[2])
    assert (fixed.contact.kn, fixed.contact.ks) == (1e9, 2e9)
    assert contact_law(cfg.material, cfg.phase[2]) == fixed.contact
    assert wall_law(cfg.walls, cfg.phase[2]) == fixed.walls


def test_without_a_law_there_is_no_prefactor():
    _, _, model = _model(lattice_config(nx=2, ny=2, nz=2))
    ps = model.pressure_solution
    assert ps.law is Law.OFF and ps.c == 0.0 and ps.z is None
    with pytest.raises(ValueError, match="by hand"):
        dataclasses.replace(model, config=None).for_phase(None)


def test_the_run_packs_its_model():
    """The state's parameters are the packed model: as built, and in each phase."""
    text = lattice_config(nx=2, ny=2, nz=2, extra_phases=PHASES.replace(
        "steps = 10", "steps = 1"))
    sim = Simulation(loads_config(text))
    assert np.array_equal(sim.state.par, pack(sim.model))
    seen = []
    apply = sim.apply_phase

    def record(phase):
        apply(phase)
        seen.append((phase, sim.state.par.copy(), sim.state.box.copy(), sim.scaling.z))

    sim.apply_phase = record
    sim.run(progress=False)
    assert len(seen) == len(sim.cfg.phase)
    for phase, par, box, z in seen:
        assert np.array_equal(par, pack(sim.model.for_phase(phase).with_z(z)))
        if phase.kind in ("load", "hold", "cycle"):
            servo = Servo.for_phase(sim.cfg, sim.derived, phase)
            assert (box[P.SIGMA_TARGET], box[P.GAIN], box[P.VMAX], box[P.INTEGRAL_STEPS]) == \
                (servo.target, servo.gain, servo.max_speed, servo.integral_steps)
    hold = seen[-1]
    assert hold[1][P.PS_LAW] == P.PS_DIFFUSION and hold[1][P.PS_Z] == hold[3]


def test_servo_defaults():
    """docs/model.md 6.2: a cycle starts at its high load; the speed limit defaults to the
    speed whose impact overlap equals the static overlap at the set point; the feed-forward
    in hold phases only."""
    cfg, d, _ = _model(lattice_config(nx=2, ny=2, nz=2, extra_phases=PHASES))
    cycle, hold = cfg.phase[3], cfg.phase[4]
    sc = Servo.for_phase(cfg, d, cycle)
    assert sc.target == 1e6 and sc.integral_steps == 0 and sc.gain == d.gain
    assert sc.max_speed == 1e5 * (2 * d.r_mean) ** 2 / (2.65e9 * d.t_c)
    sh = Servo.for_phase(cfg, d, hold)
    assert sh.target == 1e6 and sh.integral_steps == d.integral_steps > 0
    fast = cfg.model_copy(update={"servo": cfg.servo.model_copy(update={"max_speed": 3.0})})
    assert Servo.for_phase(fast, d, hold).max_speed == 3.0

