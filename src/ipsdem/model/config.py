"""The run configuration: a TOML file validated by pydantic, in SI units.

Every value is checked here, once, before any work starts; a bad file stops
with a :class:`ConfigError` naming the key path, the value given and what is
allowed.  Unknown keys are errors.  The schema is documented in
``docs/config.md``.
"""

from __future__ import annotations

import math
import os
import tomllib
from pathlib import Path
from typing import Annotated, Any, Literal, Union

import tomli_w
from pydantic import AfterValidator, Field, StrictBool, ValidationError, model_validator

from ipsdem.model.distributions import DISTRIBUTION_NAMES, RadiusDistribution
from ipsdem.model.validation import ConfigError, Fraction, NonNegFloat, PositiveFloat, _Model

#: the range of every stiffness [N/m]: a contact's stiffness is about E r, here for Young's
#: moduli from 1 kPa (a gel) to 1 TPa (diamond) and radii from 1 um to 10 km (lengths may be
#: scaled, as the paper scales r_min to 1 m).  Beyond it the time step t_c / 10 is absurd
#: (1e300 N/m: 1e-150 s) and floating point no longer resolves the elastic overlaps.
STIFFNESS_RANGE = (1e-3, 1e16)


def _stiffness_in_range(value: float) -> float:
    lo, hi = STIFFNESS_RANGE
    if not lo <= value <= hi:
        raise ValueError(f"must lie in [{lo:g}, {hi:g}] N/m (a contact's stiffness is about "
                         "E r; beyond this range the time step and the overlaps are absurd, "
                         "docs/config.md)")
    return value


Stiffness = Annotated[float, Field(allow_inf_nan=False), AfterValidator(_stiffness_in_range)]


# --- sample -----------------------------------------------------------------
class LatticeSample(_Model):
    """Simple cubic lattice: ``nx * ny * nz`` spheres of one radius, pitch ``2 r + gap``."""

    source: Literal["lattice"]
    nx: Annotated[int, Field(ge=1)]
    ny: Annotated[int, Field(ge=1)]
    nz: Annotated[int, Field(ge=1)]
    radius: PositiveFloat
    gap: NonNegFloat = 0.0


class FileSample(_Model):
    """Spheres read from a CSV file (columns x,y,z,r) or a LAMMPS data file (atom_style sphere)."""

    source: Literal["file"]
    path: str
    format: Literal["auto", "csv", "lammps"] = "auto"


class RandomSample(_Model):
    """``count`` spheres at random, non-overlapping positions at low density.

    ``radius`` is a size distribution (see docs/config.md); the spheres fill
    the box or cylinder from ``domain.bottom`` up to the height at which their
    solid volume fraction is ``solid_fraction``.
    """

    source: Literal["random"]
    count: Annotated[int, Field(ge=1)]
    radius: RadiusDistribution
    solid_fraction: Annotated[float, Field(gt=0.0, le=0.4)] = 0.1


class CheckpointSample(_Model):
    """The state saved by an earlier run (positions, velocities, contact history).

    ``path`` is that run's results file (its checkpoint lies beside it) or a
    checkpoint file.
    """

    source: Literal["checkpoint"]
    path: str


Sample = Annotated[Union[LatticeSample, FileSample, RandomSample, CheckpointSample],
                   Field(discriminator="source")]


# --- domain -----------------------------------------------------------------
class PeriodicDomain(_Model):
    """Laterally periodic box of ``size = [Lx, Ly]`` (default: the lattice's extent)."""

    lateral: Literal["periodic"]
    size: tuple[PositiveFloat, PositiveFloat] | None = None
    bottom: float | None = None
    top: float | None = None


class CylinderDomain(_Model):
    """Rigid vertical cylinder of ``radius`` about the z axis."""

    lateral: Literal["cylinder"]
    radius: PositiveFloat
    bottom: float | None = None
    top: float | None = None


Domain = Annotated[Union[PeriodicDomain, CylinderDomain], Field(discriminator="lateral")]


# --- materials --------------------------------------------------------------
class Material(_Model):
    density: PositiveFloat = 2100.0
    normal_stiffness: Stiffness = 2.65e9
    shear_stiffness: Stiffness | None = None  # default: normal_stiffness
    friction: NonNegFloat = 0.6
    # how the tangential spring follows the contact's rotation: "project" onto the new
    # tangent plane (LAMMPS gran/hooke/history, the paper's code) or also "rescale" it
    # to its old length
    tangential_rotation: Literal["project", "rescale"] = "project"
    # where a contact's tangential force acts: "plane", the centre of the intersection
    # circle (branch lengths; angular momentum conserved), or "radius", each sphere's own
    # radius, with the spring incremented before it is rotated (LAMMPS gran/hooke/history)
    contact_point: Literal["plane", "radius"] = "plane"


class Walls(_Model):
    stiffness: Stiffness = 2.65e9
    shear_stiffness: Stiffness | None = None  # default: stiffness
    friction: NonNegFloat = 0.0


class Servo(_Model):
    """The stress-controlled top plane.

    ``gain_factor`` alpha sets the gain ``g = alpha * (2 r_mean)^2 / (k_wall dt)``:
    the wall then closes the fraction alpha of a one-contact force error per
    step.  ``max_speed`` caps the wall speed (default: the speed whose impact
    overlap equals the static overlap at the set point, see docs/config.md).
    """

    gain_factor: Annotated[float, Field(gt=0.0, le=1.0)] = 0.2
    max_speed: PositiveFloat | None = None
    integral_steps: Annotated[int, Field(ge=0)] | None = None  # 0: proportional only


# --- pressure solution --------------------------------------------------------
class RealKinetics(_Model):
    """The real material that the model stands for, to convert results to real units.

    ``radius`` is the real grain radius that maps onto the model's r_min; the
    real ``z`` is given directly or from a preset ``material`` at ``temperature``.
    """

    radius: PositiveFloat
    z: PositiveFloat | None = None
    material: Literal["halite"] | None = None
    temperature: PositiveFloat | None = None  # K
    estimate: Literal["low", "mean", "high"] = "mean"
    dcs0: PositiveFloat | None = None
    activation_enthalpy: PositiveFloat | None = None
    molar_volume: PositiveFloat | None = None

    @model_validator(mode="after")
    def _z_or_material(self):
        if self.z is None and (self.material is None or self.temperature is None):
            raise ValueError("give either 'z' (real Z) or 'material' and 'temperature' (K)")
        if self.z is not None and self.material is not None:
            raise ValueError("give 'z' or 'material', not both")
        return self

    def real_z(self) -> float:
        from ipsdem.model.kinetics import z_from_material

        if self.z is not None:
            return self.z
        return z_from_material(self.material, self.temperature, self.estimate,
                               dcs0=self.dcs0, activation_enthalpy=self.activation_enthalpy,
                               molar_volume=self.molar_volume)


class AdaptiveScaling(_Model):
    """Quasi-static acceleration: the model's Z follows the slowest of its bounds.

    The inertial number of the contacts' approach, ``I = <V_ps> sqrt(rho / sigma)``
    over the strong contacts, is held at ``inertial_number``; with ``sample_rate``
    so is that of the whole sample, ``I = rate d sqrt(rho / sigma)`` with its
    axial strain rate (a running mean over ``rate_window`` steps); and no strong
    contact's dissolved overlap grows by more than ``max_growth`` of its elastic
    overlap in one step.  Z drops to these bounds at once and rises by at most the
    factor ``max_change`` per update.  In servo phases, a mean relative stress
    error above ``stress_tolerance`` over the last ``check_every`` steps lowers
    Z by the ratio of the two (at most fivefold) and stops its rise.
    """

    inertial_number: Annotated[float, Field(gt=0.0, lt=1.0)] = 1e-4
    max_growth: Annotated[float, Field(gt=0.0, lt=1.0)] = 0.01
    stress_tolerance: Annotated[float, Field(gt=0.0, lt=1.0)] = 1e-2
    max_change: Annotated[float, Field(gt=1.0, le=10.0)] = 1.1
    sample_rate: bool = False
    rate_window: Annotated[int, Field(ge=1)] = 2000
    z_min: PositiveFloat | None = None
    z_max: PositiveFloat | None = None


class PressureSolution(_Model):
    """The pressure-solution contact law (switched on per phase)."""

    law: Literal["diffusion", "interface", "off"] = "diffusion"
    prefactor: PositiveFloat | None = None  # default 2 pi (diffusion), 1 (interface)
    z: PositiveFloat | None = None  # model Z (m^3/(Pa s) diffusion, m/(Pa s) interface)
    walls: bool = False
    # how the dissolved overlap grows over a step: "implicit" (backward Euler on the
    # elastic overlap, the default: it converges with dt, also at a forming contact) or
    # "explicit" (delta += V_ps dt, paper section 3.1 read literally: a forming contact
    # dissolves more than its overlap in its first step, whatever dt; docs/config.md)
    update: Literal["explicit", "implicit"] = "implicit"
    scaling: Literal["fixed", "adaptive"] = "fixed"
    adaptive: AdaptiveScaling = AdaptiveScaling()
    real: RealKinetics | None = None

    @model_validator(mode="after")
    def _consistent(self):
        if self.law == "off":
            return self
        if self.scaling == "fixed" and self.z is None and self.real is None:
            raise ValueError("give 'z' (model units) or a 'real' table to derive it from")
        if self.law == "interface" and self.real is not None and self.real.material is not None:
            raise ValueError("material presets are diffusion kinetics; for the interface law "
                             "give real.z")
        return self

    @property
    def c(self) -> float:
        if self.prefactor is not None:
            return self.prefactor
        return 2.0 * math.pi if self.law == "diffusion" else 1.0


# --- phases -----------------------------------------------------------------
UNTIL_KEYS = ("time", "time_star", "steps", "strain", "porosity", "settled", "displacement",
              "shear_strain")


class Until(_Model):
    """When a phase ends: at the first of the conditions given."""

    time: PositiveFloat | None = None
    time_star: PositiveFloat | None = None
    steps: Annotated[int, Field(ge=1)] | None = None
    strain: PositiveFloat | None = None
    porosity: Annotated[float, Field(gt=0.0, lt=1.0)] | None = None
    settled: Annotated[float, Field(gt=0.0, lt=1.0)] | None = None
    displacement: PositiveFloat | None = None  # shear: the top plate's x displacement [m]
    shear_strain: PositiveFloat | None = None  # shear: that displacement over the thickness

    @model_validator(mode="after")
    def _one_at_least(self):
        if all(getattr(self, k) is None for k in UNTIL_KEYS):
            raise ValueError("give at least one of " + ", ".join(UNTIL_KEYS))
        return self


#: the largest settle tolerance (kinetic energy per sphere over m g d), exclusive
SETTLE_TOLERANCE_MAX = 0.1


class Phase(_Model):
    """One stage of a run.

    kinds: ``load`` and ``hold`` (servo on the axial ``stress``; ``hold`` with
    pressure solution is the creep test), ``fixed`` (walls fixed; with pressure
    solution, the stress-relaxation test), ``move`` (top plane at ``velocity``,
    negative = downwards), ``settle`` (gravity and damping on, walls fixed,
    until the spheres are at rest), ``cycle`` (the axial load cycled between
    ``low`` and ``high`` times ``stress`` until the porosity stops changing),
    ``shear`` (a periodic layer between two rough plates: the servo holds the normal
    ``stress`` on the top plate, which moves along x at ``shear_velocity``, or is pulled
    at that velocity through a spring of ``load_stiffness``; 0 is a hold).

    ``scaling`` sets how Z is chosen in this phase, where it has pressure solution on:
    ``"fixed"`` (the configured ``pressure_solution.z``, or the real material's) or
    ``"adaptive"`` (``[pressure_solution.adaptive]``); by default
    ``pressure_solution.scaling``.  An adaptive hold of a gouge between fixed-Z slides
    compacts it quasi-statically over hold times that a fixed Z would take millions of
    steps for.
    """

    kind: Literal["load", "hold", "fixed", "move", "settle", "cycle", "shear"]
    name: str | None = None
    until: Until | None = None
    stress: PositiveFloat | None = None
    velocity: float | None = None
    gravity: NonNegFloat | None = None  # default 9.81 for settle, else 0
    damping: Fraction | None = None  # default 0.1 for settle, else 0
    friction: NonNegFloat | None = None
    wall_friction: NonNegFloat | None = None
    normal_stiffness: Stiffness | None = None
    shear_stiffness: Stiffness | None = None
    check_every: Annotated[int, Field(ge=1)] = 100
    pressure_solution: bool = False
    approach: bool = True
    tolerance: PositiveFloat | None = None
    low: PositiveFloat = 1.0
    high: PositiveFloat = 10.0
    max_cycles: Annotated[int, Field(ge=1)] = 20
    settle_tolerance: Annotated[float, Field(gt=0.0, lt=1.0)] = 1e-4
    shear_velocity: NonNegFloat | None = None  # shear: plate or load point velocity [m/s]
    load_stiffness: PositiveFloat | None = None  # shear: spring to the load point [N/m]
    plate_depth: PositiveFloat | None = None  # shear: glue spheres this near a plane [m]
    scaling: Literal["fixed", "adaptive"] | None = None  # default pressure_solution.scaling

    @model_validator(mode="after")
    def _kind_needs(self):
        k = self.kind
        if k in ("load", "hold", "cycle", "shear") and self.stress is None:
            raise ValueError(f"a '{k}' phase needs 'stress' (axial stress in Pa, > 0)")
        if k == "shear":
            if self.shear_velocity is None:
                raise ValueError("a 'shear' phase needs 'shear_velocity' (the top plate's, or "
                                 "with 'load_stiffness' the load point's, velocity along x "
                                 "in m/s, >= 0; 0 is a hold)")
            if self.until is None:
                raise ValueError("a 'shear' phase needs 'until' (when it ends)")
            u = self.until
            if self.shear_velocity == 0.0 and all(
                    getattr(u, g) is None for g in ("time", "time_star", "steps")):
                raise ValueError("a hold ('shear' phase with shear_velocity = 0) needs "
                                 "'until.time', 'until.time_star' or 'until.steps': its "
                                 "plate does not move, so a displacement goal never ends it")
        else:
            for key in ("shear_velocity", "load_stiffness", "plate_depth"):
                if getattr(self, key) is not None:
                    raise ValueError(f"'{key}' applies to 'shear' phases only (this phase is "
                                     f"'{k}')")
            if self.until is not None and (self.until.displacement is not None or
                                           self.until.shear_strain is not None):
                raise ValueError("'until.displacement' and 'until.shear_strain' apply to "
                                 f"'shear' phases only (this phase is '{k}')")
        if k == "move" and self.velocity is None:
            raise ValueError("a 'move' phase needs 'velocity' (top plane velocity in m/s)")
        if k in ("load", "hold", "fixed", "move") and self.until is None:
            raise ValueError(f"a '{k}' phase needs 'until' (when it ends)")
        if k not in ("load", "hold") and self.until is not None and self.until.settled is not None:
            raise ValueError("'until.settled' applies to servo phases ('load', 'hold') only")
        if k == "cycle" and not self.high > self.low:
            raise ValueError(f"'high' ({self.high}) must exceed 'low' ({self.low})")
        if k == "settle" and (self.gravity_value <= 0.0):
            raise ValueError("a 'settle' phase needs gravity > 0")
        too_coarse = self.tolerance is not None and self.tolerance >= SETTLE_TOLERANCE_MAX
        if k == "settle" and too_coarse:
            # a sphere falling freely for sqrt(2 d / g) has about m g d of kinetic energy:
            # a threshold near it would take a sample still in the air for one at rest
            raise ValueError(f"tolerance = {self.tolerance:g}: a settle phase's kinetic "
                             f"energy threshold, as a fraction of m g d, must be below "
                             f"{SETTLE_TOLERANCE_MAX:g}")
        if self.scaling is not None and not self.pressure_solution:
            raise ValueError(f"'scaling' ('{self.scaling}') chooses Z in a phase with pressure "
                             "solution on, and this phase has it off (pressure_solution = "
                             "false): leave it out, or turn pressure solution on")
        if self.until is not None and self.until.time_star is not None and \
                not self.pressure_solution:
            raise ValueError("'until.time_star' counts the dimensionless time of pressure "
                             "solution, which this phase has off (pressure_solution = false): "
                             "it would never end; give 'steps' or 'time', or turn pressure "
                             "solution on")
        return self

    @property
    def gravity_value(self) -> float:
        if self.gravity is not None:
            return self.gravity
        return 9.81 if self.kind == "settle" else 0.0

    @property
    def damping_value(self) -> float:
        if self.damping is not None:
            return self.damping
        return 0.1 if self.kind == "settle" else 0.0

    @property
    def tolerance_value(self) -> float:
        """settle: kinetic energy per sphere over m g d; cycle: porosity change per cycle."""
        if self.tolerance is not None:
            return self.tolerance
        return 1e-5 if self.kind == "settle" else 1e-3


#: the keys of a phase that apply to it whatever its kind (``stress``, where a phase other
#: than a servo one gives it, is the stress of its dimensionless units: scaling.Scaling)
PHASE_COMMON = ("kind", "name", "until", "stress", "gravity", "damping", "friction",
                "wall_friction", "normal_stiffness", "shear_stiffness", "pressure_solution",
                "scaling", "check_every")
#: and those that apply to its kind only (the others are ignored by that kind)
PHASE_KEYS = {
    "load": ("approach",),
    "hold": ("approach",),
    "cycle": ("approach", "tolerance", "low", "high", "max_cycles", "settle_tolerance"),
    "move": ("velocity",),
    "settle": ("tolerance",),
    "fixed": (),
    "shear": ("approach", "shear_velocity", "load_stiffness", "plate_depth"),
}


def phase_scaling(phase: Phase, pressure_solution: "PressureSolution") -> str:
    """How Z is chosen in ``phase``: its own ``scaling``, else the configuration's
    (``pressure_solution``, its ``[pressure_solution]`` table)."""
    return phase.scaling or pressure_solution.scaling


def effective_phase(cfg: "Config", index: int) -> dict:
    """Phase ``index`` as the run applies it: the keys of its kind (:data:`PHASE_KEYS`),
    each at the value in force, its default where not given (``gravity`` 9.81 for a
    settle phase, ``friction`` the material's, ...), as a TOML-ready dict."""
    from ipsdem.model.parameters import contact_law, wall_law

    p = cfg.phase[index]
    # the phase's laws as the run resolves them (ipsdem.model.parameters: one place for the
    # defaults)
    contact, walls = contact_law(cfg.material, p), wall_law(cfg.walls, p)
    value = {
        "name": p.name or f"{index}:{p.kind}",
        "gravity": p.gravity_value,
        "damping": p.damping_value,
        "friction": contact.friction,
        "wall_friction": walls.friction,
        "normal_stiffness": contact.kn,
        "shear_stiffness": contact.ks,
        "tolerance": p.tolerance_value,
        "scaling": phase_scaling(p, cfg.pressure_solution) if p.pressure_solution else None,
    }
    dumped = p.model_dump(mode="json")
    out = {}
    for key in PHASE_COMMON + PHASE_KEYS[p.kind]:
        v = value[key] if key in value else dumped[key]
        if v is not None:
            out[key] = v
    return drop_none(out)


class Output(_Model):
    sample_every: Annotated[int, Field(ge=1)] = 200
    snapshot_every: Annotated[int, Field(ge=0)] = 0  # steps; 0: none by the step count
    snapshot_porosity: Annotated[float, Field(gt=0.0, lt=1.0)] | None = None
    phase_end_snapshots: StrictBool = True  # a snapshot at the end of every phase
    checkpoint_every: Annotated[int, Field(ge=0)] = 0  # steps; 0: phase ends only
    checkpoint_minutes: Annotated[float, Field(ge=0.0)] = 10.0  # 0: never by the clock


#: the paper's time step, t_c / 10 (section 3.2)
DT_FACTOR = 0.1
#: the time step's range as a fraction of t_c, for dt_factor and an explicit dt alike: above
#: it the step is unstable, below it a contact takes millions of steps
DT_RANGE = (1e-6, 0.5)


class Run(_Model):
    seed: Annotated[int, Field(ge=0)] = 0
    dt: PositiveFloat | None = None
    dt_factor: Annotated[float, Field(ge=DT_RANGE[0], le=DT_RANGE[1])] = DT_FACTOR
    skin: PositiveFloat | None = None  # default 0.2 * r_min
    list_margin: PositiveFloat | None = None  # default neighbors.MARGIN_OF_SKIN * skin
    threads: Annotated[int, Field(ge=0)] = 0  # 0: all cores
    max_speed: PositiveFloat | None = None  # blow-up guard; default 0.1 r_min / dt
    max_overlap: Annotated[float, Field(gt=0.0, le=1.0)] = 0.5

    @model_validator(mode="after")
    def _one_time_step(self):
        # (a saved config holds dt_factor's default beside dt: that one is no conflict)
        if self.dt is not None and self.dt_factor != DT_FACTOR:
            raise ValueError(f"give dt ({self.dt:g} s, the step itself) or dt_factor "
                             f"({self.dt_factor:g}, the step as a fraction of t_c), not both")
        return self


class Config(_Model):
    sample: Sample
    domain: Domain
    material: Material = Material()
    walls: Walls = Walls()
    servo: Servo = Servo()
    pressure_solution: PressureSolution = PressureSolution(law="off")
    phase: Annotated[list[Phase], Field(min_length=1)]
    output: Output = Output()
    run: Run = Run()

    @model_validator(mode="after")
    def _fits_in_memory(self):
        n = (self.sample.nx * self.sample.ny * self.sample.nz
             if isinstance(self.sample, LatticeSample) else
             self.sample.count if isinstance(self.sample, RandomSample) else None)
        if n is not None:
            need, have = n * BYTES_PER_SPHERE, machine_memory()
            if have is not None and need > have:
                raise ValueError(
                    f"{n:,} spheres need about {need / 2**30:.3g} GiB (about "
                    f"{BYTES_PER_SPHERE} bytes a sphere), more than this machine's "
                    f"{have / 2**30:.3g} GiB of memory")
        return self

    @model_validator(mode="after")
    def _ps_defined(self):
        for k, p in enumerate(self.phase):
            if p.pressure_solution and self.pressure_solution.law == "off":
                raise ValueError(f"phase[{k}] turns pressure solution on, but "
                                 "[pressure_solution] is missing or its law is 'off'")
        return self

    @model_validator(mode="after")
    def _shear_cell(self):
        for k, p in enumerate(self.phase):
            if p.kind == "shear" and self.domain.lateral != "periodic":
                raise ValueError(f"phase[{k}] is a 'shear' phase, which needs a laterally "
                                 "periodic domain (domain.lateral = 'periodic'), not a "
                                 f"'{self.domain.lateral}'")
            if p.kind == "shear" and p.pressure_solution and p.shear_velocity and \
                    phase_scaling(p, self.pressure_solution) == "adaptive":
                where = ("scaling = 'adaptive'" if p.scaling else
                         "pressure_solution.scaling = 'adaptive'")
                raise ValueError(
                    f"phase[{k}] shears with pressure solution under adaptive Z ({where}): Z "
                    "would change as the layer shears, and with it the velocity the shear "
                    "stands for in real time; give it a fixed Z (scaling = 'fixed', with "
                    "pressure_solution.z); a hold (shear_velocity = 0) may be adaptive")
        return self

    @model_validator(mode="after")
    def _phase_scaling(self):
        ps = self.pressure_solution
        for k, p in enumerate(self.phase):
            if p.scaling == "fixed" and ps.z is None and ps.real is None:
                raise ValueError(f"phase[{k}] has a fixed Z (scaling = 'fixed'), but none is "
                                 "configured: give pressure_solution.z (model units) or a "
                                 "[pressure_solution.real] table to derive it from")
        return self

    def to_toml(self) -> str:
        return tomli_w.dumps(drop_none(self.model_dump(mode="json")))

    def to_effective_toml(self) -> str:
        """The configuration as ``ipsdem check`` shows it: :meth:`to_toml`, with each phase
        given by the keys of its kind at their effective values (:func:`effective_phase`).
        It reads back as a configuration that runs the same."""
        data = drop_none(self.model_dump(mode="json"))
        data["phase"] = [effective_phase(self, k) for k in range(len(self.phase))]
        return tomli_w.dumps(data)

    def with_threads(self, threads: int) -> "Config":
        """A copy that runs the compiled kernels on ``threads`` threads (``run.threads``)."""
        return self.model_copy(update={"run": self.run.model_copy(update={"threads": threads})})


#: memory of a run a sphere, neighbour lists and contact history included (measured up to
#: 189,000 spheres: under 2 KB, benchmarks/archive.md), with room for the samples in memory
BYTES_PER_SPHERE = 4096


def machine_memory() -> int | None:
    """This machine's physical memory [bytes], or None where it cannot be read."""
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return None


def drop_none(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: drop_none(v) for k, v in obj.items() if v is not None}
    if isinstance(obj, list):
        return [drop_none(v) for v in obj]
    return obj


VARIANTS = {"lattice", "file", "random", "checkpoint", "periodic", "cylinder",
            *DISTRIBUTION_NAMES}


#: tables chosen by a discriminator; pydantic puts the chosen variant's tag in the path
DISCRIMINATED = {"sample", "domain", "radius"}


def _path(loc: tuple) -> str:
    out = ""
    prev = None
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        elif prev in DISCRIMINATED and part in VARIANTS:
            pass  # the variant's tag, not a key
        else:
            out += ("." if out else "") + str(part)
        prev = part
    return out or "(top level)"


def _format(err: ValidationError) -> str:
    lines = []
    for e in err.errors():
        where = _path(e["loc"])
        msg = e["msg"]
        if e["type"] == "extra_forbidden":
            msg = "unknown key"
        value = e.get("input")
        shown = "" if isinstance(value, dict) else f" (got {value!r})"
        lines.append(f"  {where}: {msg}{shown}")
    return "invalid configuration:\n" + "\n".join(lines)


def parse_config(data: dict, base_dir: Path | None = None) -> Config:
    """Validate a configuration dictionary; raise :class:`ConfigError` if it is bad."""
    try:
        cfg = Config.model_validate(data)
    except ValidationError as err:
        raise ConfigError(_format(err)) from None
    if isinstance(cfg.sample, (FileSample, CheckpointSample)) and base_dir is not None:
        p = Path(cfg.sample.path)
        if not p.is_absolute():
            cfg = cfg.model_copy(
                update={"sample": cfg.sample.model_copy(update={"path": str(base_dir / p)})}
            )
    return cfg


def load_config(path: str | Path) -> Config:
    """Read and validate a TOML configuration file."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as err:
        raise ConfigError(f"cannot read configuration {path}: {err.strerror}") from None
    except UnicodeDecodeError as err:
        raise ConfigError(f"configuration {path} is not a TOML text file (UTF-8): byte "
                          f"0x{err.object[err.start]:02x} at position {err.start}") from None
    return loads_config(text, base_dir=path.parent)


def loads_config(text: str, base_dir: Path | None = None) -> Config:
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"configuration is not valid TOML: {err}") from None
    return parse_config(data, base_dir=base_dir)


def periodic_size(cfg: Config) -> tuple[float, float]:
    """The periodic box lengths ``(Lx, Ly)``: ``domain.size``, or a lattice's extent
    ``(nx p, ny p)`` with pitch ``p = 2 r + gap``."""
    dom = cfg.domain
    if dom.size is not None:
        return float(dom.size[0]), float(dom.size[1])
    if isinstance(cfg.sample, LatticeSample):
        pitch = 2 * cfg.sample.radius + cfg.sample.gap
        return cfg.sample.nx * pitch, cfg.sample.ny * pitch
    raise ConfigError("invalid configuration:\n  domain.size: required for a periodic "
                      "domain unless the sample is a lattice")


def check_geometry(cfg: Config, r_max: float, skin: float, margin: float | None = None) -> None:
    """Checks that need the sample: the periodic box must hold two cut-offs; the inner
    list's margin lies below the skin."""
    if isinstance(cfg.domain, PeriodicDomain) and cfg.domain.size is not None:
        need = 2.0 * (2.0 * r_max + skin)
        for axis, length in zip("xy", cfg.domain.size):
            if length < need:
                raise ConfigError(
                    f"invalid configuration:\n  domain.size: the {axis} length {length} is below "
                    f"2 * (2 r_max + skin) = {need:.6g}; a periodic box must hold two "
                    "interaction ranges"
                )
    if not math.isfinite(skin) or skin <= 0:
        raise ConfigError(f"invalid configuration:\n  run.skin: must be > 0 (got {skin})")
    if margin is not None and not 0.0 < margin < skin:
        raise ConfigError(f"invalid configuration:\n  run.list_margin: must lie in (0, run.skin = "
                          f"{skin:.6g}) (got {margin:.6g})")
