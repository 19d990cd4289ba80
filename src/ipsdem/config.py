"""The run configuration: a TOML file validated by pydantic, in SI units.

Every value is checked here, once, before any work starts; a bad file stops
with a :class:`ConfigError` naming the key path, the value given and what is
allowed.  Unknown keys are errors.  The schema is documented in
``docs/config.md``.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Annotated, Any, Literal, Union

import tomli_w
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

PositiveFloat = Annotated[float, Field(gt=0.0, allow_inf_nan=False)]
NonNegFloat = Annotated[float, Field(ge=0.0, allow_inf_nan=False)]
Fraction = Annotated[float, Field(ge=0.0, lt=1.0, allow_inf_nan=False)]


class ConfigError(ValueError):
    """A configuration that cannot be run; the message says which key and why."""


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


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


Sample = Annotated[Union[LatticeSample, FileSample], Field(discriminator="source")]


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
    normal_stiffness: PositiveFloat = 2.65e9
    shear_stiffness: PositiveFloat | None = None  # default: normal_stiffness
    friction: NonNegFloat = 0.6


class Walls(_Model):
    stiffness: PositiveFloat = 2.65e9
    shear_stiffness: PositiveFloat | None = None  # default: stiffness
    friction: NonNegFloat = 0.0


class Servo(_Model):
    """The stress-controlled top plane.

    ``gain_factor`` alpha sets the gain ``g = alpha * (2 r_mean)^2 / (k_wall dt)``:
    the wall then closes the fraction alpha of a one-contact force error per
    step.  ``max_speed`` caps the wall speed (default: the speed whose impact
    overlap equals the static overlap at the set point, see docs/config.md).
    """

    gain_factor: Annotated[float, Field(gt=0.0, le=1.0)] = 0.05
    max_speed: PositiveFloat | None = None


# --- phases -----------------------------------------------------------------
class Until(_Model):
    """When a phase ends: at the first of the conditions given."""

    time: PositiveFloat | None = None
    steps: Annotated[int, Field(ge=1)] | None = None
    strain: PositiveFloat | None = None
    porosity: Annotated[float, Field(gt=0.0, lt=1.0)] | None = None
    settled: Annotated[float, Field(gt=0.0, lt=1.0)] | None = None

    @model_validator(mode="after")
    def _one_at_least(self):
        if all(getattr(self, k) is None for k in ("time", "steps", "strain", "porosity", "settled")):
            raise ValueError("give at least one of time, steps, strain, porosity, settled")
        return self


class Phase(_Model):
    """One stage of a run.

    kinds: ``load`` and ``hold`` (servo on the axial ``stress``; ``hold`` with
    pressure solution is the creep test), ``fixed`` (walls fixed; with pressure
    solution, the stress-relaxation test), ``move`` (top plane at ``velocity``,
    negative = downwards).
    """

    kind: Literal["load", "hold", "fixed", "move"]
    name: str | None = None
    until: Until
    stress: PositiveFloat | None = None
    velocity: float | None = None
    gravity: NonNegFloat = 0.0
    damping: Fraction = 0.0
    friction: NonNegFloat | None = None
    wall_friction: NonNegFloat | None = None
    check_every: Annotated[int, Field(ge=1)] = 100

    @model_validator(mode="after")
    def _kind_needs(self):
        if self.kind in ("load", "hold") and self.stress is None:
            raise ValueError(f"a '{self.kind}' phase needs 'stress' (axial stress in Pa, > 0)")
        if self.kind == "move" and self.velocity is None:
            raise ValueError("a 'move' phase needs 'velocity' (top plane velocity in m/s)")
        if self.kind not in ("load", "hold") and self.until.settled is not None:
            raise ValueError("'until.settled' applies to servo phases ('load', 'hold') only")
        return self


class Output(_Model):
    sample_every: Annotated[int, Field(ge=1)] = 200
    snapshot_every: Annotated[int, Field(ge=0)] = 0  # steps; 0: at phase ends only


class Run(_Model):
    seed: Annotated[int, Field(ge=0)] = 0
    dt: PositiveFloat | None = None
    dt_factor: Annotated[float, Field(gt=0.0, le=0.5)] = 0.1
    skin: PositiveFloat | None = None  # default 0.2 * r_min
    threads: Annotated[int, Field(ge=0)] = 0  # 0: all cores
    max_speed: PositiveFloat | None = None  # blow-up guard; default 0.1 r_min / dt
    max_overlap: Annotated[float, Field(gt=0.0, le=1.0)] = 0.5


class Config(_Model):
    sample: Sample
    domain: Domain
    material: Material = Material()
    walls: Walls = Walls()
    servo: Servo = Servo()
    phase: Annotated[list[Phase], Field(min_length=1)]
    output: Output = Output()
    run: Run = Run()

    def to_toml(self) -> str:
        return tomli_w.dumps(_drop_none(self.model_dump(mode="json")))


def _drop_none(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _drop_none(v) for k, v in obj.items() if v is not None}
    if isinstance(obj, list):
        return [_drop_none(v) for v in obj]
    return obj


def _path(loc: tuple) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        elif part in ("lattice", "file", "periodic", "cylinder"):
            continue  # pydantic's name for the chosen variant, not a key
        else:
            out += ("." if out else "") + str(part)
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
    if isinstance(cfg.sample, FileSample) and base_dir is not None:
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
        text = path.read_text()
    except OSError as err:
        raise ConfigError(f"cannot read configuration {path}: {err.strerror}") from None
    return loads_config(text, base_dir=path.parent)


def loads_config(text: str, base_dir: Path | None = None) -> Config:
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"configuration is not valid TOML: {err}") from None
    return parse_config(data, base_dir=base_dir)


def check_geometry(cfg: Config, r_max: float, skin: float) -> None:
    """Checks that need the sample: the periodic box must hold two cut-offs."""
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
