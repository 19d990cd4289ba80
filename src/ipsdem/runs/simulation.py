"""A run: the sample and boundaries built from a config, then its phases in order.

Python orchestrates between chunks of compiled steps: each chunk runs up to
the next sample, snapshot, checkpoint or phase check (``check_every``
steps), so the per-step cost stays inside :func:`ipsdem.engine.timestep.advance`.
Chunk boundaries follow from the step count alone, so a resumed run takes
exactly the steps of an uninterrupted one.
"""

from __future__ import annotations

import math
import signal
import threading
import time as wallclock
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numba
import numpy as np
from tqdm import tqdm

from ipsdem.engine import params as P
from ipsdem.engine import stepping
from ipsdem.engine.kernel_cache import CompileClock, cached
from ipsdem.engine.neighbors import MARGIN_OF_SKIN
from ipsdem.engine.state import State, sphere_mass
from ipsdem.engine.timestep import INFO_SERVO_COUNT, INFO_SERVO_ERR, INFO_SERVO_SUM
from ipsdem.io.checkpoint import Checkpoint, checkpoint_path, results_path, write_checkpoint
from ipsdem.io.results import (
    TIMESERIES,
    ResultsError,
    ResultsWriter,
    check_writable,
    inspect_file,
    phase_warnings,
)
from ipsdem.model.config import (
    DT_RANGE,
    CheckpointSample,
    Config,
    ConfigError,
    CylinderDomain,
    FileSample,
    LatticeSample,
    Phase,
    RandomSample,
    check_geometry,
    periodic_size,
)
from ipsdem.model.parameters import (
    FEED_FORWARD_KINDS,
    Boundary,
    Model,
    Servo,
    max_stiffness,
    pack,
    pack_box,
    write_servo,
)
from ipsdem.runs import observables as obs
from ipsdem.runs import shear
from ipsdem.runs.scaling import Scaling
from ipsdem.samples.sources import make_sample

#: the kinds whose top plane the servo drives
SERVO_KINDS = ("load", "hold", "cycle", "shear")
#: what a run without the kernels in numba's cache says before it compiles them
COMPILING = ("compiling the kernels (once, about a minute; later runs load them from "
             "numba's cache)")
#: a phase without pressure solution whose porosity has not fallen by STALL_POROSITY in
#: STALL_STEPS steps has come to rest: its porosity or strain goal is out of reach
STALL_POROSITY = 1e-5
STALL_STEPS = 500_000


class Interrupted(Exception):
    """The run was stopped by the user (Ctrl-C, or its stop file) after writing a
    checkpoint."""


#: how often (wall seconds) a run looks for its stop file
STOP_FILE_POLL = 1.0
#: how often (wall seconds) a run tells its ``report`` where it stands
REPORT_EVERY = 10.0


@dataclass(frozen=True)
class Derived:
    """Numbers that follow from the config and the sample (all SI)."""

    dt: float
    t_c: float
    skin: float
    margin: float
    r_min: float
    r_mean: float
    m_mean: float
    gain: float
    k_max: float
    integral_steps: int

    @staticmethod
    def from_config(cfg: Config, r: np.ndarray, height: float) -> "Derived":
        mat, walls = cfg.material, cfg.walls
        k_max = max_stiffness(cfg)
        m_min = float(sphere_mass(np.array([r.min()]), mat.density)[0])
        t_c = math.sqrt(m_min / k_max)  # paper section 3.2: t_c = sqrt(m_min / k)
        dt = cfg.run.dt if cfg.run.dt is not None else cfg.run.dt_factor * t_c
        r_min = float(r.min())
        if not (math.isfinite(dt) and dt > 0.0 and math.isfinite(k_max * dt)
                and k_max * dt > 0.0 and r_min ** 2 > 0.0):
            raise ConfigError(
                "invalid configuration:\n  the time step is not a usable number (dt = "
                f"{dt:g} s from the smallest sphere's mass {m_min:g} kg, radius "
                f"{r_min:g} m, and the largest stiffness {k_max:g} N/m): give radii, "
                "density and stiffnesses that floating point can hold (e.g. radii near 1 m, "
                "as the paper scales them)")
        lo, hi = DT_RANGE
        if cfg.run.dt is not None and not lo * t_c <= dt <= hi * t_c:
            why = ("above it the step is unstable" if dt > hi * t_c
                   else "below it a contact takes millions of steps")
            raise ConfigError(
                f"invalid configuration:\n  run.dt: must lie in [{lo:g}, {hi:g}] t_c = "
                f"[{lo * t_c:.4g}, {hi * t_c:.4g}] s, with t_c = sqrt(m_min / k_max) = "
                f"{t_c:.4g} s from the smallest sphere's mass and the largest stiffness "
                f"(got {dt:g}): {why}")
        r_mean = float(r.mean())
        skin = cfg.run.skin if cfg.run.skin is not None else 0.2 * r_min
        margin = (cfg.run.list_margin if cfg.run.list_margin is not None
                  else MARGIN_OF_SKIN * skin)
        # servo gain (derived): the wall closes the fraction alpha of the force
        # error of one contact, (2 r_mean)^2 * d_sigma, per step against k_wall
        gain = cfg.servo.gain_factor * (2.0 * r_mean) ** 2 / (walls.stiffness * dt)
        # integral time constant (derived): the proportional loop's own time,
        # about (layers of grains) / alpha steps
        if cfg.servo.integral_steps is not None:
            integral = cfg.servo.integral_steps
        else:
            layers = max(1.0, height / (2.0 * r_mean))
            integral = int(round(layers / cfg.servo.gain_factor))
        m_mean = float(np.mean(sphere_mass(r, mat.density)))
        return Derived(dt=dt, t_c=t_c, skin=skin, margin=margin, r_min=r_min, r_mean=r_mean,
                       m_mean=m_mean, gain=gain, k_max=k_max, integral_steps=integral)


def build_box(cfg: Config, x: np.ndarray, r: np.ndarray, top: float | None = None) -> np.ndarray:
    """Boundary state for the sample: lateral boundary, bottom and top planes (the bottom at
    ``domain.bottom``, else under the lowest sphere; the top at ``domain.top``, else
    ``top``, else over the highest sphere)."""
    dom = cfg.domain
    bottom = dom.bottom if dom.bottom is not None else float(np.min(x[:, 2] - r))
    if isinstance(dom, CylinderDomain):
        boundary = Boundary.cylinder(dom.radius, bottom)
        rho = np.hypot(x[:, 0], x[:, 1]) + r
        if np.any(rho > dom.radius * (1 + 1e-12)):
            k = int(np.argmax(rho))
            raise ConfigError(
                f"invalid configuration:\n  domain.radius: sphere {k} reaches radius "
                f"{rho[k]:.6g}, outside the cylinder of radius {dom.radius}")
    else:
        boundary = Boundary.periodic(*periodic_size(cfg), bottom)
    if dom.top is not None:
        top = dom.top
    elif top is None:
        top = float(np.max(x[:, 2] + r))
    if not top > bottom:
        raise ConfigError(f"invalid configuration:\n  domain.top: must lie above domain.bottom "
                          f"(got bottom {bottom}, top {top})")
    return pack_box(boundary, top)


@dataclass
class Summary:
    steps: int
    model_time: float
    porosity: float
    wall_stress: float
    coordination: float
    wall_seconds: float
    status: str = "complete"
    cycles: list = field(default_factory=list)
    ends: list = field(default_factory=list)  # per finished phase: see Progress.ends
    steps_run: int | None = None  # the steps of this call (a resumed run's, since its resume)
    #: the time this call spent compiling the kernels or loading them from numba's cache,
    #: apart from ``wall_seconds``; whether any was compiled
    kernel_seconds: float = 0.0
    kernels_compiled: bool = False
    #: the results file was rebuilt from the final checkpoint of a finished run
    rebuilt: bool = False
    notes: list = field(default_factory=list)  # what the caller should be told besides

    @property
    def warnings(self) -> list[str]:
        """The phases that ended on a safety limit short of their goal."""
        return phase_warnings(self.ends)

    def line(self) -> str:
        done = self.steps if self.steps_run is None else self.steps_run
        rate = done / self.wall_seconds if self.wall_seconds > 0 else float("nan")
        if self.rebuilt:
            timing = f"{self.wall_seconds:.1f} s wall over the run (no steps run now)"
        else:
            timing = (f"{self.wall_seconds:.1f} s wall ({rate:.0f} steps/s"
                      + ("" if done == self.steps else
                         f" over the {done} steps since the resume") + ")")
        # below this the kernels were in memory already: nothing worth a word
        if self.kernel_seconds >= 0.05:
            how = "compiled" if self.kernels_compiled else "loaded from the cache"
            timing += (f"; kernels {how} in {self.kernel_seconds:.1f} s (apart from the wall "
                       "time)")
        status = self.status + (" (results rebuilt from the checkpoint)" if self.rebuilt else "")
        out = (f"{status}: {self.steps} steps, model time {self.model_time:.6g} s, "
               f"porosity {100 * self.porosity:.3f} %, wall stress {self.wall_stress:.6g} Pa, "
               f"coordination {self.coordination:.3f}, {timing}")
        if self.cycles:
            out += "; porosity after each cycle: " + ", ".join(
                f"{100 * p:.3f}" for p in self.cycles) + " %"
        if self.ends:
            out += "; phases ended by: " + ", ".join(f"{e['phase']}: {e['ended_by']}"
                                                     for e in self.ends)
        return out


@dataclass
class Progress:
    """Where a run stands; saved in checkpoints (JSON)."""

    phase: int = 0
    started: bool = False
    phase_steps: int = 0
    phase_t0: float = 0.0
    h_start: float = 0.0
    x_start: float = 0.0  # the top plate's x displacement at the phase's start (shear)
    last_sample: list | None = None  # [time, strain] of the last sample
    next_porosity_snapshot: float | None = None
    cycle: int = 0
    stage: str = "up"
    cycle_porosity: list = field(default_factory=list)
    done: bool = False
    # the lowest porosity of the phase so far and the phase step it was reached at
    best_porosity: float | None = None
    best_step: int = 0
    # settle: the spheres' kinetic energy has been above the rest threshold in the phase
    moved: bool = False
    # per finished phase: {"phase": name, "ended_by": condition, "warning": text or absent}
    ends: list = field(default_factory=list)
    wall_seconds: float = 0.0  # the run's wall time before the current call (its resumes)


def _starting_state(cfg: Config) -> State:
    """The state saved by an earlier run, for ``[sample] source = "checkpoint"``."""
    from ipsdem.io.checkpoint import read_checkpoint

    path = checkpoint_path(cfg.sample.path)
    try:
        st = read_checkpoint(path, resume=False).state
    except ResultsError as err:
        raise ConfigError(f"invalid configuration:\n  sample.path: {err}") from None
    lateral = P.LATERAL_CYLINDER if isinstance(cfg.domain, CylinderDomain) else P.LATERAL_PERIODIC
    if int(st.box[P.LATERAL]) != lateral:
        raise ConfigError("invalid configuration:\n  domain.lateral: differs from the lateral "
                          f"boundary of the saved state in {path}")
    return st


def check_overlaps(x: np.ndarray, r: np.ndarray, box: np.ndarray, max_overlap: float) -> None:
    """Spheres that overlap by more than ``max_overlap`` of the smaller radius (the blow-up
    guard's limit, which would stop the run at its first step) are an input error that
    names them.  The intersecting pairs come from the run's own cell list
    (:func:`ipsdem.engine.neighbors.build_pairs` with no skin), whose kernel the run loads
    anyway.  The search is its own, beside the run's first neighbour build, so that
    ``ipsdem check``, which builds no state, makes the same check; it costs about as much
    as ten time steps (5 ms for the dense 4,500-sphere packing, 50 ms for 40,500 spheres,
    at one thread; 2026-12-21)."""
    from ipsdem.engine.neighbors import build_pairs

    pts = np.array(x, dtype=float)
    r = np.asarray(r, dtype=float)
    size = None
    if int(box[P.LATERAL]) == P.LATERAL_PERIODIC:
        size = (float(box[P.LX]), float(box[P.LY]))
        pts[:, 0] %= size[0]
        pts[:, 1] %= size[1]
    i, j = build_pairs(pts, r, np.asarray(box, dtype=float), 0.0)[:2]
    if not len(i):
        return
    d = pts[i] - pts[j]
    if size is not None:
        for axis in (0, 1):
            d[:, axis] -= size[axis] * np.round(d[:, axis] / size[axis])
    overlap = r[i] + r[j] - np.linalg.norm(d, axis=1)
    rel = overlap / np.minimum(r[i], r[j])
    bad = np.flatnonzero(rel > max_overlap)
    if bad.size:
        worst = bad[np.argsort(-rel[bad])][:5]
        raise ConfigError(
            f"invalid configuration:\n  sample.path: {bad.size} pair(s) of spheres overlap by "
            f"more than run.max_overlap = {max_overlap:g} of the smaller radius (the run would "
            "stop at its first step): " + "; ".join(
                f"spheres {i[k]} and {j[k]} by {overlap[k]:.4g} ({rel[k]:.3g} of the radius)"
                for k in worst) + " (rows of the file from 0)")


def check_inside_box(x: np.ndarray, r: np.ndarray, box: np.ndarray) -> None:
    """Spheres of a file whose centres lie more than their radius outside the periodic box
    ``[0, Lx) x [0, Ly)`` are an input error that names them: the run would wrap them into
    the box without a word, where a box that does not match the file (``domain.size``) is
    the likelier cause.  Within a radius a centre is the image of a sphere that straddles
    the boundary, and is wrapped."""
    if int(box[P.LATERAL]) != P.LATERAL_PERIODIC:
        return  # a cylinder's spheres are checked by build_box
    lengths = np.array([box[P.LX], box[P.LY]])
    beyond = np.maximum(-x[:, :2], x[:, :2] - lengths)  # > 0 outside, per axis
    bad = np.flatnonzero(np.any(beyond > r[:, None], axis=1))
    if bad.size:
        shown = "; ".join(f"sphere {k} at ({', '.join(f'{c:.6g}' for c in x[k])})"
                          for k in bad[:5])
        raise ConfigError(
            f"invalid configuration:\n  sample.path: {bad.size} sphere(s) lie outside the "
            f"periodic box [0, {lengths[0]:g}) x [0, {lengths[1]:g}) of domain.size by more "
            "than their radius (the run would wrap them into it): " + shown
            + (f"; and {bad.size - 5} more" if bad.size > 5 else "")
            + " (rows of the file from 0)")


def prepare(cfg: Config, rng: np.random.Generator | None = None):
    """Everything a run reads and checks before its state is built: the sample (from its
    file, an earlier run or the random insertion), the boundaries and the derived numbers.
    ``ipsdem check`` calls it, so that a config it passes is one ``ipsdem run`` starts.

    Returns ``(start, x, r, box, derived)``; ``start`` is the earlier run's state for a
    ``checkpoint`` sample, else None.  Raises :class:`ConfigError`.
    """
    rng = np.random.default_rng(cfg.run.seed) if rng is None else rng
    start = None
    if isinstance(cfg.sample, CheckpointSample):
        start = _starting_state(cfg)
        x, r, box = start.particles.x, start.particles.r, start.box.copy()
    else:
        x, r, top = make_sample(cfg, rng)
        box = build_box(cfg, x, r, top)
        if isinstance(cfg.sample, FileSample):
            check_inside_box(x, r, box)
            check_overlaps(x, r, box, cfg.run.max_overlap)
    derived = Derived.from_config(cfg, r, float(box[P.ZTOP] - box[P.ZBOT]))
    check_geometry(cfg, float(r.max()), derived.skin, derived.margin)
    return start, x, r, box, derived


def describe_derived(cfg: Config, r: np.ndarray, box: np.ndarray, d: Derived) -> str:
    """What the run sets from the sample, as TOML comments for ``ipsdem check`` (comments,
    so that the printed configuration still reads back as one that runs the same)."""
    lateral = (f"periodic box {box[P.LX]:g} x {box[P.LY]:g} m"
               if int(box[P.LATERAL]) == P.LATERAL_PERIODIC
               else f"cylinder of radius {box[P.RCYL]:g} m")
    max_speed = Model.from_config(cfg, d).guards.max_speed  # the run's own default
    lines = [
        f"{len(r)} spheres, radius {float(r.min()):.6g} to {float(r.max()):.6g} m "
        f"(mean {d.r_mean:.6g} m)",
        f"domain: {lateral}, bottom plane at {box[P.ZBOT]:.6g} m, top plane at "
        f"{box[P.ZTOP]:.6g} m",
        f"run.dt = {d.dt:.6g} s (t_c = sqrt(m_min / k_max) = {d.t_c:.6g} s)",
        f"run.skin = {d.skin:.6g} m, run.list_margin = {d.margin:.6g} m, "
        f"run.max_speed = {max_speed:.6g} m/s",
        f"servo: gain {d.gain:.6g} m/(Pa s), servo.integral_steps = {d.integral_steps}",
    ]
    return "\n# set from the sample when the run starts:\n" + "".join(
        f"#   {line}\n" for line in lines)


def run_kernels(n: int, random: bool = False) -> list:
    """The compiled kernels that every run of ``n`` spheres calls from Python as it starts:
    the time-step loop for its size (:func:`ipsdem.engine.timestep.kernel`), the neighbour lists
    (and the re-sorting of a large system) and, for a random sample, the insertion.  A
    first run compiles them (about a minute, most of it the loop), later runs load them
    from numba's cache.  (The carrying of contact history over a rebuild compiles at the
    first one, in seconds; a short run may never call it, so it is not counted here.)"""
    from ipsdem.engine import neighbors, timestep
    from ipsdem.engine.stepping import SORT_MIN_PARTICLES
    from ipsdem.samples import packing

    out = [timestep.kernel(n), neighbors.build_pairs, neighbors.inner_pairs]
    if n >= SORT_MIN_PARTICLES:
        out.append(neighbors.spatial_order)
    return out + [packing._place] if random else out


def _sphere_count(cfg: Config) -> int | None:
    """The number of spheres, where the configuration says it (lattice, random)."""
    sample = cfg.sample
    if isinstance(sample, LatticeSample):
        return sample.nx * sample.ny * sample.nz
    if isinstance(sample, RandomSample):
        return sample.count
    return None


class Simulation:
    """Builds the state from a :class:`~ipsdem.model.config.Config` and runs its phases.

    ``announce``, where given, is told (once, a line of text) when the kernels this run
    needs are not in numba's cache and are compiled first, which takes about a minute.
    """

    def __init__(self, cfg: Config, checkpoint: Checkpoint | None = None, announce=None):
        self.cfg = cfg
        if cfg.run.threads:
            numba.set_num_threads(min(cfg.run.threads, numba.config.NUMBA_NUM_THREADS))
        self.rng = np.random.default_rng(cfg.run.seed)
        self.phase_names = [p.name or f"{k}:{p.kind}" for k, p in enumerate(cfg.phase)]
        # a run with a shear phase records the shear cell's columns from its first sample
        self.shears = any(p.kind == "shear" for p in cfg.phase)
        self.compile_clock = CompileClock()
        self._announce = announce
        if checkpoint is not None:
            self._restore(checkpoint)  # compiles nothing: run() says so, where it will
            return
        count = _sphere_count(cfg)
        with self.compile_clock:
            if count is not None:  # before the random insertion, which compiles a kernel
                self._announce_compiling(count, isinstance(cfg.sample, RandomSample))
            start, x, r, box, d = prepare(cfg, self.rng)
            if count is None:
                self._announce_compiling(len(r))
            self._build(start, x, r, box, d)

    def _announce_compiling(self, n: int, random: bool = False) -> None:
        """Say once that the kernels are compiled first, where numba's cache lacks one."""
        if self._announce is not None and any(cached(k) is False
                                              for k in run_kernels(n, random)):
            self._announce(COMPILING)
            self._announce = None

    def _build(self, start, x, r, box, d) -> None:
        cfg = self.cfg
        self.derived = d
        self.model = Model.from_config(cfg, d)
        par = pack(self.model)
        density = cfg.material.density
        if start is None:
            self.state = stepping.create(x, r, density, par, box)
        else:
            self.state = stepping.continued(start, par, density)
        self.h0 = obs.height(self.state)
        self.progress = Progress()
        self.scaling = Scaling(cfg, d, self.state, self.model)

    def _restore(self, ck: Checkpoint) -> None:
        st = ck.state
        st.particles.update_masses()
        self.state = st
        pr = ck.progress
        self.derived = Derived(**pr["derived"])
        self.model = Model.from_config(self.cfg, self.derived)
        self.h0 = pr["h0"]
        self.progress = Progress(**pr["progress"])
        # state.par stays the checkpoint's, so that a run resumed mid-phase goes on bit for
        # bit; the scaling reads the phase's stiffness from its model, as it did before
        pg, phases = self.progress, self.cfg.phase
        current = (self.model.for_phase(phases[pg.phase])
                   if pg.started and pg.phase < len(phases) else self.model)
        self.scaling = Scaling(self.cfg, self.derived, st, current, restore=pr["scaling"])
        self.rng.bit_generator.state = pr["rng"]

    def wall_seconds(self) -> float:
        """The run's wall time so far, over all its calls, without the time spent compiling
        the kernels or loading them (a resumed run does so in its first step)."""
        return self.progress.wall_seconds + self._call_seconds()

    def _call_seconds(self) -> float:
        """The wall time of the current :meth:`run` call so far (0 before one), without the
        kernels' compile or cache-load time in it."""
        since = getattr(self, "_wall_start", None)
        if since is None:
            return 0.0
        kernels = self.compile_clock.seconds - self._kernel_seconds_at_start
        return wallclock.perf_counter() - since - kernels

    def _summary(self, **fields) -> Summary:
        """The summary of the state as it stands; ``fields`` as :class:`Summary`'s."""
        st = self.state
        return Summary(steps=st.step, model_time=st.time, porosity=obs.porosity(st),
                       wall_stress=obs.wall_stress(st), coordination=obs.coordination(st),
                       cycles=list(self.progress.cycle_porosity),
                       ends=list(self.progress.ends), **fields)

    def progress_dict(self) -> dict:
        progress = asdict(self.progress)
        progress["wall_seconds"] = self.wall_seconds()
        return {
            "derived": asdict(self.derived),
            "h0": self.h0,
            "progress": progress,
            "scaling": self.scaling.to_dict(),
            "rng": self.rng.bit_generator.state,
            "nsnap": self.writer.nsnap if getattr(self, "writer", None) is not None else 0,
        }

    # -- phases --------------------------------------------------------------
    def apply_phase(self, phase: Phase) -> None:
        """Set the parameters (the phase's model, at the Z in force) and the top plane's
        mode for ``phase``."""
        st, cfg, d = self.state, self.cfg, self.derived
        model = self.model.for_phase(phase)
        # packed once, at the Z in force; the scaling gives the kernels the phase's own Z
        # (start_phase, below) from the forces under this phase's stiffness.  An adaptive Z
        # not chosen yet is chosen there, so until then its slot holds 0: the evaluation of
        # the forces does not read it (it advances no history, and Z acts only on that)
        z = self.scaling.z
        st.par[:] = pack(model.with_z(0.0 if z is None else z))
        box = st.box
        if phase.kind in SERVO_KINDS:
            # the feed-forward carries on only from servo control into a phase that keeps
            # one (a hold, a shear): the other servo phases are purely proportional and
            # would keep it frozen
            if int(box[P.TOP_MODE]) != P.TOP_SERVO or phase.kind not in FEED_FORWARD_KINDS:
                box[P.VFF] = 0.0
            box[P.TOP_MODE] = P.TOP_SERVO
            write_servo(box, Servo.for_phase(cfg, d, phase))
            if phase.kind != "shear":
                if phase.approach:
                    self.approach()
            elif not box[P.PLATES]:
                if phase.approach:
                    self.approach()
                self._glue(phase)
        elif phase.kind == "move":
            box[P.TOP_MODE] = P.TOP_VELOCITY
            box[P.VTOP] = phase.velocity
        else:
            box[P.TOP_MODE] = P.TOP_FIXED
            box[P.VTOP] = 0.0
        if phase.kind != "shear" and box[P.PLATES]:
            shear.stop(box)
        stepping.evaluate(st)
        if phase.kind == "shear":
            shear.drive(box, phase.shear_velocity, phase.load_stiffness)
        self.scaling.start_phase(phase, obs.wall_stress(st), model)

    def _glue(self, phase: Phase) -> None:
        """Glue the spheres near the planes to the plates, for the run's first shear phase."""
        st = self.state
        depth = phase.plate_depth or shear.default_depth(st.particles.r)
        try:
            shear.glue(st, depth)
        except ValueError as err:
            k = next(i for i, p in enumerate(self.cfg.phase) if p is phase)
            raise ConfigError(f"invalid configuration:\n  phase[{k}].plate_depth: "
                              f"{err}") from None

    def approach(self) -> None:
        """Lower a top plane that touches no sphere onto the highest sphere's top."""
        st = self.state
        p = st.particles
        top = float(np.max(p.x[:, 2] + p.r))
        if not np.any(p.wfn[:, P.WALL_TOP] > 0) and st.box[P.ZTOP] > top:
            st.box[P.ZTOP] = top

    # -- sampling ------------------------------------------------------------
    def record(self, phase_index: int) -> dict:
        st = self.state
        strain = (self.h0 - obs.height(st)) / self.h0
        last = self.progress.last_sample
        if last is None or st.time <= last[0]:
            rate = -st.box[P.VTOP] / self.h0
        else:
            rate = (strain - last[1]) / (st.time - last[0])
        self.progress.last_sample = [st.time, strain]
        omega, mean_stress = obs.contact_stress_measures(st)
        return self.scaling.columns(rate) | {
            "omega": omega,
            "mean_contact_stress": mean_stress,
            "time": st.time,
            "step": st.step,
            "porosity": obs.porosity(st),
            "axial_strain": strain,
            "axial_strain_rate": rate,
            "wall_stress": obs.wall_stress(st),
            "coordination": obs.coordination(st),
            "kinetic_energy": obs.kinetic_energy(st),
            "phase": phase_index,
        } | (shear.columns(st.box) if self.shears else {})

    def snapshot(self, writer: ResultsWriter, phase_index: int) -> None:
        st = self.state
        p = st.particles
        particles = {"position": p.by_id(p.x), "radius": p.by_id(p.r),
                     "velocity": p.by_id(p.v)}
        if st.box[P.PLATES]:  # which spheres are glued to a plate
            particles["plate"] = p.by_id(p.plate)
        attrs = {"time": st.time, "porosity": obs.porosity(st), "step": st.step,
                 "phase": phase_index}
        # the box at this step (a run from another's checkpoint has a box its config does
        # not state): readers take it from the snapshot, not from the config
        writer.snapshot(particles, obs.contacts(st), attrs, box=st.box)

    @property
    def columns(self) -> tuple[str, ...]:
        return TIMESERIES + self.scaling.names + (shear.SHEAR_COLUMNS if self.shears else ())

    # -- the run -------------------------------------------------------------
    def run(self, results: str | Path | None = None, progress: bool = True,
            writer: ResultsWriter | None = None,
            stop_file: str | Path | None = None, report=None) -> Summary:
        """Run the phases (from where the run stands); write results to ``results``.

        The run stops after writing a checkpoint (raising :class:`Interrupted`) on Ctrl-C
        where it runs in the main thread, or, anywhere, once ``stop_file`` exists: a sweep's
        way to stop runs on workers that no signal reaches.  ``report``, if given, is
        called every :data:`REPORT_EVERY` seconds with where the run stands (a dict: phase,
        step, porosity): a sweep's progress, where no bar can be drawn."""
        if writer is None and results is not None:
            writer = ResultsWriter(results, self.cfg.to_toml(), self.phase_names, self.columns)
        self.writer = writer
        self.ckpt = checkpoint_path(writer.path) if writer is not None else None
        self._last_ckpt_wall = wallclock.monotonic()
        self._stop = False
        self._stop_file = Path(stop_file) if stop_file is not None else None
        self._last_stop_poll = -math.inf
        self._report, self._last_report = report, wallclock.monotonic()
        self._wall_start = wallclock.perf_counter()
        self._kernel_seconds_at_start = self.compile_clock.seconds
        first_step = self.state.step
        status = "complete"
        previous = self._catch_interrupt()
        try:
            with self.compile_clock:
                # a restored run compiles its kernels in its first step (a new one has
                # done so as its state was built)
                self._announce_compiling(self.state.particles.n)
                if self.state.step == 0 and self.progress.phase == 0 and \
                        not self.progress.started:
                    # the sample as built: a crash before the first timed checkpoint can
                    # resume
                    self.checkpoint()
                while self.progress.phase < len(self.cfg.phase):
                    self.run_phase(self.progress.phase, progress)
        except Interrupted:
            status = "interrupted"
            raise
        except BaseException:
            status = "failed"
            raise
        finally:
            if previous is not None:
                signal.signal(signal.SIGINT, previous)
            if writer is not None:
                writer.close(status, wall_seconds=self.wall_seconds())
        clock = self.compile_clock
        return self._summary(steps_run=self.state.step - first_step,
                             wall_seconds=self._call_seconds(), status=status,
                             kernel_seconds=clock.seconds, kernels_compiled=clock.compiled)

    def rebuild_results(self, results: str | Path, ck: Checkpoint, damage: str) -> Summary:
        """The results file of a finished run, rebuilt from its final checkpoint ``ck``
        (this simulation, restored from it): every sample of the time series, the load
        cycles, what ended each phase and the run's wall time come from the checkpoint, the
        snapshots from the old file as far as it can be read.  Where it cannot, the last
        snapshot is made again from the final state when it was the end of the last phase
        (``output.phase_end_snapshots``: taken just before that checkpoint, of the same
        state); earlier ones are lost, which the summary's note says.  ``damage`` says
        what was wrong with the old file."""
        results = Path(results)
        nsnap = int(ck.progress["nsnap"])
        writer = ResultsWriter.rebuild(results, ck.config, self.phase_names, self.columns,
                                       ck.timeseries, ck.cycles, nsnap)
        self.writer = writer
        copied = writer.nsnap
        remade = copied < nsnap and self.cfg.output.phase_end_snapshots
        lost = nsnap - copied - int(remade)
        try:
            writer.phase_ends(self.progress.ends)
            if remade:
                self.snapshot(writer, len(self.cfg.phase) - 1)
            if lost:
                writer.h5.attrs["lost_snapshots"] = lost
        finally:
            writer.close("complete", wall_seconds=self.progress.wall_seconds)
        samples = len(next(iter(ck.timeseries.values()), ()))
        cycles = len(next(iter(ck.cycles.values()), ()))
        told = (f"the run of {results} was complete, but its results file {damage}; rebuilt "
                f"it from the checkpoint {checkpoint_path(results).name}: the {samples} "
                "samples of the time series" + (f", {cycles} load cycle(s)" if cycles else "")
                + " and what ended each phase")
        if copied == nsnap:
            told += f"; its {nsnap} snapshot(s) copied from the old file"
        else:
            if copied:
                told += f"; {copied} snapshot(s) copied from the old file"
            if remade:
                told += ("; the last snapshot (the end of the run) made again from the final "
                         "state")
            if lost:
                told += (f"; {lost} snapshot(s) could not be recovered (the checkpoint holds "
                         "the final state only): run the configuration again to have them")
        return self._summary(steps_run=0, wall_seconds=self.progress.wall_seconds,
                             status="complete", rebuilt=True, notes=[told])

    def _catch_interrupt(self):
        """Ctrl-C sets a flag; the loop then checkpoints and stops between chunks."""
        if threading.current_thread() is not threading.main_thread():
            return None

        def handler(signum, frame):
            if self._stop:  # a second Ctrl-C: stop at once
                raise KeyboardInterrupt
            self._stop = True

        return signal.signal(signal.SIGINT, handler)

    def _maybe_report(self, k: int) -> None:
        now = wallclock.monotonic()
        if now - self._last_report < REPORT_EVERY:
            return
        self._last_report = now
        try:
            self._report({"phase": self.phase_names[k], "step": int(self.state.step),
                          "porosity": float(obs.porosity(self.state))})
        except Exception:  # noqa: BLE001 - progress must never stop a run
            self._report = None

    def _stop_requested(self) -> bool:
        """Whether the stop file exists (looked for once a STOP_FILE_POLL at most: a chunk
        can be a millisecond)."""
        if self._stop_file is None:
            return False
        now = wallclock.monotonic()
        if now - self._last_stop_poll < STOP_FILE_POLL:
            return False
        self._last_stop_poll = now
        return self._stop_file.exists()

    def checkpoint(self) -> None:
        if self.writer is None:
            return
        write_checkpoint(self.ckpt, self.state, self.progress_dict(), self.cfg.to_toml(),
                         self.writer.arrays("timeseries"), self.writer.arrays("cycles"))
        self._last_ckpt_wall = wallclock.monotonic()

    def phase_done(self, phase: Phase) -> str:
        """The condition that ends the phase now ('' while it goes on)."""
        st, u, pr = self.state, phase.until, self.progress
        if pr.done:
            return "cycles"
        if phase.kind == "settle":
            ke = obs.kinetic_energy(st) / st.particles.n
            g, r = phase.gravity_value, self.derived.r_mean
            if ke >= phase.tolerance_value * self.derived.m_mean * g * 2 * r:
                pr.moved = True
            elif pr.moved or st.time - pr.phase_t0 >= math.sqrt(4 * r / g):
                # at rest once the spheres have moved, or when they have not in the time a
                # free fall from rest takes over one diameter, sqrt(2 d / g) (derived): a
                # sample let go in mid-air starts below the threshold too
                return "at rest"
        if u is None:
            return ""
        steps = pr.phase_steps
        if u.steps is not None and steps >= u.steps:
            return "steps"
        if u.time is not None and steps * st.par[P.DT] >= u.time * (1 - 1e-12):
            return "time"
        if u.time_star is not None and self.scaling.phase_time_star >= u.time_star:
            return "time_star"
        if u.strain is not None and abs(pr.h_start - obs.height(st)) / pr.h_start >= u.strain:
            return "strain"
        if u.porosity is not None and obs.porosity(st) <= u.porosity:
            return "porosity"
        if u.settled is not None and st.work.info[INFO_SERVO_ERR] < u.settled:
            return "settled"
        moved = abs(float(st.box[P.XTOP]) - pr.x_start)
        if u.displacement is not None and moved >= u.displacement:
            return "displacement"
        if u.shear_strain is not None and moved / obs.height(st) >= u.shear_strain:
            return "shear_strain"
        if (u.porosity is not None or u.strain is not None) and not phase.pressure_solution \
                and phase.kind in ("load", "hold", "fixed"):
            # without pressure solution a sample under a constant load comes to rest: a
            # porosity or strain goal it has not reached by then it never reaches (derived)
            phi = obs.porosity(st)
            if pr.best_porosity is None or phi < pr.best_porosity - STALL_POROSITY:
                pr.best_porosity, pr.best_step = phi, steps
            elif steps - pr.best_step >= STALL_STEPS:
                return "stalled"
        return ""

    def _phase_end(self, k: int, phase: Phase, reason: str) -> dict:
        """What ended phase ``k``, and a warning where a safety limit ended it short of
        its goal."""
        st, u = self.state, phase.until
        end = {"phase": self.phase_names[k], "ended_by": reason}
        goals = "" if u is None else ", ".join(
            f"{g} {getattr(u, g):g}" for g in ("time_star", "strain", "porosity", "settled")
            if getattr(u, g) is not None)
        if reason == "stalled":
            end["warning"] = (
                f"phase '{self.phase_names[k]}' stopped: the porosity stayed at "
                f"{100 * obs.porosity(st):.3f} % for {STALL_STEPS} steps without pressure "
                f"solution, short of its goal ({goals})")
        elif reason == "steps" and goals:
            end["warning"] = (
                f"phase '{self.phase_names[k]}' ended on its step limit ({u.steps}) before its "
                f"goal ({goals}); porosity {100 * obs.porosity(st):.3f} %")
        return end

    def _cycle_step(self, k: int, phase: Phase) -> None:
        """Load cycling: high, then low, then record the porosity (paper section 3.3)."""
        st, pr = self.state, self.progress
        if st.work.info[INFO_SERVO_ERR] >= phase.settle_tolerance:
            return
        if pr.stage == "up":
            pr.stage = "down"
            st.box[P.SIGMA_TARGET] = phase.low * phase.stress
            return
        phi = obs.porosity(st)
        pr.cycle_porosity.append(phi)
        pr.cycle += 1
        if self.writer is not None:
            self.writer.cycle({"phase": k, "cycle": pr.cycle, "porosity": phi, "time": st.time})
        changed = (abs(pr.cycle_porosity[-1] - pr.cycle_porosity[-2])
                   if len(pr.cycle_porosity) >= 2 else float("inf"))
        if changed < phase.tolerance_value or pr.cycle >= phase.max_cycles:
            pr.done = True
        else:
            pr.stage = "up"
            st.box[P.SIGMA_TARGET] = phase.high * phase.stress

    def _chunk(self, phase: Phase, total: int | None) -> int:
        st, out = self.state, self.cfg.output
        n = min(phase.check_every, out.sample_every - st.step % out.sample_every)
        if out.snapshot_every:
            n = min(n, out.snapshot_every - st.step % out.snapshot_every)
        if out.checkpoint_every:
            n = min(n, out.checkpoint_every - st.step % out.checkpoint_every)
        if total is not None:
            n = min(n, total - self.progress.phase_steps)
        return n

    def run_phase(self, k: int, progress: bool) -> None:
        st, out, pr, writer = self.state, self.cfg.output, self.progress, self.writer
        phase = self.cfg.phase[k]
        if not pr.started:
            self.apply_phase(phase)
            pr.started, pr.phase_steps, pr.phase_t0 = True, 0, st.time
            pr.h_start = obs.height(st)
            pr.x_start = float(st.box[P.XTOP])
            pr.cycle, pr.stage, pr.cycle_porosity, pr.done = 0, "up", [], False
            pr.best_porosity, pr.best_step, pr.moved = None, 0, False
            if out.snapshot_porosity is not None and pr.next_porosity_snapshot is None:
                step = out.snapshot_porosity
                pr.next_porosity_snapshot = math.floor(obs.porosity(st) / step) * step
            if writer is not None and st.step == 0:
                writer.append(self.record(k))
        dt = st.par[P.DT]
        total = phase.until.steps if phase.until is not None else None
        if phase.until is not None and phase.until.time is not None:
            n_time = math.ceil(phase.until.time / dt - 1e-9)
            total = n_time if total is None else min(total, n_time)
        bar = tqdm(total=total, initial=pr.phase_steps, desc=self.phase_names[k], unit="step",
                   disable=not progress, dynamic_ncols=True, leave=True, mininterval=1.0)
        try:
            while True:
                n = self._chunk(phase, total)
                st.work.info[INFO_SERVO_ERR] = 0.0
                st.work.info[INFO_SERVO_SUM] = 0.0
                st.work.info[INFO_SERVO_COUNT] = 0.0
                stepping.advance(st, n)
                pr.phase_steps += n
                st.time = pr.phase_t0 + pr.phase_steps * dt
                self.scaling.after_chunk(n)
                if phase.kind == "cycle":
                    self._cycle_step(k, phase)
                self._outputs(k)
                bar.update(n)
                if progress and pr.phase_steps % (10 * phase.check_every) < n:
                    bar.set_postfix_str(
                        f"t={st.time:.4g}s phi={100 * obs.porosity(st):.3f}% "
                        f"sigma={obs.wall_stress(st):.4g}Pa", refresh=False)
                reason = self.phase_done(phase)
                if reason:
                    break
                if self._report is not None:
                    self._maybe_report(k)
                if self._stop or self._stop_requested():
                    self.checkpoint()
                    raise Interrupted(f"interrupted in phase '{self.phase_names[k]}' at step "
                                      f"{st.step}; resume with: ipsdem resume RESULTS.h5")
                self._maybe_checkpoint()
        finally:
            bar.close()
        pr.ends.append(self._phase_end(k, phase, reason))
        if writer is not None:
            if st.step % out.sample_every != 0:
                writer.append(self.record(k))
            if out.phase_end_snapshots:
                self.snapshot(writer, k)
            writer.phase_ends(pr.ends)
        pr.phase += 1
        pr.started = False
        self.checkpoint()

    def _outputs(self, k: int) -> None:
        st, out, pr, writer = self.state, self.cfg.output, self.progress, self.writer
        if writer is None:
            return
        if st.step % out.sample_every == 0:
            writer.append(self.record(k))
        snap = bool(out.snapshot_every) and st.step % out.snapshot_every == 0
        if pr.next_porosity_snapshot is not None and obs.porosity(st) <= pr.next_porosity_snapshot:
            snap = True
            while obs.porosity(st) <= pr.next_porosity_snapshot:
                pr.next_porosity_snapshot -= out.snapshot_porosity
        if snap:
            self.snapshot(writer, k)

    def _maybe_checkpoint(self) -> None:
        out, st = self.cfg.output, self.state
        if out.checkpoint_every and st.step % out.checkpoint_every == 0:
            self.checkpoint()
        elif out.checkpoint_minutes and (wallclock.monotonic() - self._last_ckpt_wall
                                         >= 60.0 * out.checkpoint_minutes):
            self.checkpoint()


def _damage(results: Path, kind: str, detail: str, ck: Checkpoint) -> str | None:
    """What is wrong with the results file of a finished run against its final checkpoint
    (None where it holds all of it), in words that follow "its results file"."""
    if kind == "missing":
        return "is missing"
    if kind == "damaged":
        return f"is {detail}"
    from ipsdem.io.results import read_info

    want = len(next(iter(ck.timeseries.values()), ()))
    try:  # the file's counts and attributes only, through io (not its time series)
        info = read_info(results)
    except ResultsError as err:
        return f"is damaged ({err.reason or err})"
    if info.status != "complete":
        return f"was left '{info.status}' (the run stopped before it closed it)"
    if info.samples is None:
        return "is damaged (it has no time series)"
    if info.samples < want:
        return f"holds {info.samples} of the run's {want} samples"
    try:
        nsnap = int(ck.progress["nsnap"])
    except (KeyError, ValueError, TypeError) as err:
        return f"is damaged ({err})"
    if info.snapshots is None:
        return "is damaged (it has no snapshots group)"
    # a file rebuilt before says how many it could not recover
    if info.snapshots + info.lost_snapshots < nsnap:
        return f"holds {info.snapshots} of the run's {nsnap} snapshots"
    if info.phase_ends is None:
        return "lacks what ended each phase"
    return None


def resume(results: str | Path, progress: bool = True, threads: int | None = None,
           announce=None, stop_file: str | Path | None = None, report=None) -> Summary:
    """Continue the run whose results file is ``results`` from its checkpoint.

    The results file is rebuilt from the checkpoint (time series, cycles and
    the snapshots taken up to it), then the run goes on exactly as if it had
    never stopped (on any number of ``threads``: the results are the same).
    A finished run whose results file is missing, cut short or unreadable has it
    rebuilt from its final checkpoint, which holds every sample and the final state;
    the summary's notes say which snapshots could not be recovered.  ``announce`` as
    for :class:`Simulation`, ``stop_file`` and ``report`` as for :meth:`Simulation.run`.
    """
    from ipsdem.io.checkpoint import read_checkpoint
    from ipsdem.model.config import loads_config

    results = Path(results)
    kind, detail = inspect_file(results)
    if kind == "checkpoint":
        raise ResultsError(f"{results} is a checkpoint, not a results file: resume its run "
                           f"with 'ipsdem resume {results_path(results)}'")
    if kind == "foreign":
        raise ResultsError(f"{results} is not an ipsdem results file ({detail}): nothing to "
                           "resume; give the results file of a run (RUN.h5, with "
                           "RUN.checkpoint.h5 beside it)")
    ck_path = checkpoint_path(results)
    if not ck_path.exists():
        if kind == "missing":
            raise ResultsError(f"no results file {results} and no checkpoint {ck_path}: "
                               "nothing to resume")
        raise ResultsError(f"no checkpoint {ck_path}: the run cannot be resumed"
                           + (f" (and {results} is {detail})" if kind == "damaged" else ""))
    ck = read_checkpoint(ck_path)
    cfg = loads_config(ck.config)
    if threads is not None:
        cfg = cfg.with_threads(threads)
    check_writable(results)
    sim = Simulation(cfg, checkpoint=ck, announce=announce)
    if sim.progress.phase >= len(cfg.phase):
        damage = _damage(results, kind, detail, ck)
        if damage is None:
            raise ConfigError(f"the run of {results} is already complete; nothing to resume")
        return sim.rebuild_results(results, ck, damage)
    writer = ResultsWriter.rebuild(results, ck.config, sim.phase_names, sim.columns,
                                   ck.timeseries, ck.cycles, ck.progress["nsnap"])
    writer.phase_ends(sim.progress.ends)
    lost = writer.lost_snapshots
    summary = sim.run(writer=writer, progress=progress, stop_file=stop_file, report=report)
    if lost:
        summary.notes.append(
            f"{lost} snapshot(s) taken before the checkpoint could not be read from the old "
            f"results file and are missing from {results} (the checkpoint holds one state "
            "only); run the configuration again to have them")
    return summary
