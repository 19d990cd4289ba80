"""A run: the sample and boundaries built from a config, then its phases in order.

Python orchestrates between chunks of compiled steps: each chunk runs up to
the next sample, snapshot or phase check (``check_every`` steps), so the
per-step cost stays inside :func:`ipsdem.engine.advance`.
"""

from __future__ import annotations

import math
import time as wallclock
from dataclasses import dataclass
from pathlib import Path

import numba
import numpy as np
from tqdm import tqdm

from ipsdem import observables as obs
from ipsdem import params as P
from ipsdem.config import Config, ConfigError, CylinderDomain, LatticeSample, Phase, check_geometry
from ipsdem.engine import INFO_SERVO_ERR
from ipsdem.io.results import TIMESERIES, ResultsWriter
from ipsdem.scaling import Scaling
from ipsdem.sample import make_sample
from ipsdem.space import top_area
from ipsdem.state import State, sphere_mass


@dataclass(frozen=True)
class Derived:
    """Numbers that follow from the config and the sample (all SI)."""

    dt: float
    t_c: float
    skin: float
    r_min: float
    r_mean: float
    gain: float
    k_max: float
    integral_steps: int

    @staticmethod
    def from_config(cfg: Config, r: np.ndarray, height: float) -> "Derived":
        mat, walls = cfg.material, cfg.walls
        ks = mat.shear_stiffness or mat.normal_stiffness
        kws = walls.shear_stiffness or walls.stiffness
        k_max = max(mat.normal_stiffness, ks, walls.stiffness, kws)
        m_min = float(sphere_mass(np.array([r.min()]), mat.density)[0])
        t_c = math.sqrt(m_min / k_max)  # paper section 3.2: t_c = sqrt(m_min / k)
        dt = cfg.run.dt if cfg.run.dt is not None else cfg.run.dt_factor * t_c
        r_min = float(r.min())
        r_mean = float(r.mean())
        skin = cfg.run.skin if cfg.run.skin is not None else 0.2 * r_min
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
        return Derived(dt=dt, t_c=t_c, skin=skin, r_min=r_min, r_mean=r_mean, gain=gain,
                       k_max=k_max, integral_steps=integral)


def build_box(cfg: Config, x: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Boundary state for the sample: lateral boundary, bottom and top planes."""
    box = P.empty_box()
    dom = cfg.domain
    if isinstance(dom, CylinderDomain):
        box[P.LATERAL] = P.LATERAL_CYLINDER
        box[P.RCYL] = dom.radius
        rho = np.hypot(x[:, 0], x[:, 1]) + r
        if np.any(rho > dom.radius * (1 + 1e-12)):
            k = int(np.argmax(rho))
            raise ConfigError(
                f"invalid configuration:\n  domain.radius: sphere {k} reaches radius "
                f"{rho[k]:.6g}, outside the cylinder of radius {dom.radius}")
    else:
        box[P.LATERAL] = P.LATERAL_PERIODIC
        if dom.size is not None:
            lx, ly = dom.size
        elif isinstance(cfg.sample, LatticeSample):
            pitch = 2 * cfg.sample.radius + cfg.sample.gap
            lx, ly = cfg.sample.nx * pitch, cfg.sample.ny * pitch
        else:
            raise ConfigError("invalid configuration:\n  domain.size: required for a periodic "
                              "domain unless the sample is a lattice")
        box[P.LX], box[P.LY] = lx, ly
    bottom = dom.bottom if dom.bottom is not None else float(np.min(x[:, 2] - r))
    top = dom.top if dom.top is not None else float(np.max(x[:, 2] + r))
    if not top > bottom:
        raise ConfigError(f"invalid configuration:\n  domain.top: must lie above domain.bottom "
                          f"(got bottom {bottom}, top {top})")
    box[P.ZBOT], box[P.ZTOP] = bottom, top
    box[P.AREA] = top_area(box)
    return box


@dataclass
class Summary:
    steps: int
    model_time: float
    porosity: float
    wall_stress: float
    coordination: float
    wall_seconds: float
    status: str = "complete"

    def line(self) -> str:
        rate = self.steps / self.wall_seconds if self.wall_seconds > 0 else float("nan")
        return (f"{self.status}: {self.steps} steps, model time {self.model_time:.6g} s, "
                f"porosity {100 * self.porosity:.3f} %, wall stress {self.wall_stress:.6g} Pa, "
                f"coordination {self.coordination:.3f}, {self.wall_seconds:.1f} s wall "
                f"({rate:.0f} steps/s)")


class Simulation:
    """Builds the state from a :class:`~ipsdem.config.Config` and runs its phases."""

    def __init__(self, cfg: Config):
        self.cfg = cfg
        if cfg.run.threads:
            numba.set_num_threads(min(cfg.run.threads, numba.config.NUMBA_NUM_THREADS))
        x, r = make_sample(cfg.sample, centred=isinstance(cfg.domain, CylinderDomain))
        box = build_box(cfg, x, r)
        self.derived = d = Derived.from_config(cfg, r, float(box[P.ZTOP] - box[P.ZBOT]))
        check_geometry(cfg, float(r.max()), d.skin)
        par = P.empty_par()
        mat, walls = cfg.material, cfg.walls
        par[P.KN] = mat.normal_stiffness
        par[P.KS] = mat.shear_stiffness or mat.normal_stiffness
        par[P.MU] = mat.friction
        par[P.KWN] = walls.stiffness
        par[P.KWS] = walls.shear_stiffness or walls.stiffness
        par[P.MUW] = walls.friction
        par[P.DT] = d.dt
        par[P.SKIN] = d.skin
        par[P.MAX_SPEED] = cfg.run.max_speed or 0.1 * d.r_min / d.dt
        par[P.MAX_OVERLAP] = cfg.run.max_overlap
        self.state = State.create(x, r, mat.density, par, box)
        self.h0 = obs.height(self.state)
        self.phase_names = [p.name or f"{k}:{p.kind}" for k, p in enumerate(cfg.phase)]
        self._last = None  # (time, strain) of the last sample
        self.scaling = Scaling(cfg, d, self.state)

    # -- phases --------------------------------------------------------------
    def apply_phase(self, phase: Phase) -> None:
        """Set the parameters and the top plane's mode for ``phase``."""
        st, cfg, d = self.state, self.cfg, self.derived
        st.par[P.MU] = cfg.material.friction if phase.friction is None else phase.friction
        st.par[P.MUW] = cfg.walls.friction if phase.wall_friction is None else phase.wall_friction
        st.par[P.GRAVITY] = phase.gravity
        st.par[P.DAMPING] = phase.damping
        box = st.box
        if phase.kind in ("load", "hold"):
            if int(box[P.TOP_MODE]) != P.TOP_SERVO:
                box[P.VFF] = 0.0
            box[P.TOP_MODE] = P.TOP_SERVO
            box[P.SIGMA_TARGET] = phase.stress
            box[P.GAIN] = d.gain
            box[P.VMAX] = cfg.servo.max_speed or self.default_max_speed(phase.stress)
            # the integral part tracks creep; loading stays purely proportional
            box[P.INTEGRAL_STEPS] = d.integral_steps if phase.kind == "hold" else 0.0
        elif phase.kind == "move":
            box[P.TOP_MODE] = P.TOP_VELOCITY
            box[P.VTOP] = phase.velocity
        else:
            box[P.TOP_MODE] = P.TOP_FIXED
            box[P.VTOP] = 0.0
        st.evaluate()
        self.scaling.start_phase(phase, obs.wall_stress(st))

    def default_max_speed(self, stress: float) -> float:
        """Servo speed limit (derived): the wall speed ``v`` whose impact overlap
        ``v t_c`` equals the static overlap ``sigma (2 r_mean)^2 / k_wall`` at the set point."""
        d = self.derived
        return stress * (2.0 * d.r_mean) ** 2 / (self.cfg.walls.stiffness * d.t_c)

    # -- sampling ------------------------------------------------------------
    def record(self, phase_index: int) -> dict:
        st = self.state
        strain = (self.h0 - obs.height(st)) / self.h0
        if self._last is None or st.time <= self._last[0]:
            rate = -st.box[P.VTOP] / self.h0
        else:
            rate = (strain - self._last[1]) / (st.time - self._last[0])
        self._last = (st.time, strain)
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
        }

    def snapshot(self, writer: ResultsWriter, phase_index: int) -> None:
        st = self.state
        particles = {"position": st.x, "radius": st.r, "velocity": st.v}
        attrs = {"time": st.time, "porosity": obs.porosity(st), "step": st.step,
                 "phase": phase_index}
        writer.snapshot(particles, obs.contacts(st), attrs)

    # -- the run -------------------------------------------------------------
    def run(self, results: str | Path | None = None, progress: bool = True) -> Summary:
        """Run every phase in order; write results to ``results`` if given."""
        writer = (ResultsWriter(results, self.cfg.to_toml(), self.phase_names,
                                TIMESERIES + self.scaling.names)
                  if results is not None else None)
        start = wallclock.perf_counter()
        status = "complete"
        try:
            for k, phase in enumerate(self.cfg.phase):
                self.run_phase(k, phase, writer, progress)
        except KeyboardInterrupt:
            status = "interrupted"
            raise
        except Exception:
            status = "failed"
            raise
        finally:
            if writer is not None:
                writer.close(status)
        st = self.state
        return Summary(steps=st.step, model_time=st.time, porosity=obs.porosity(st),
                       wall_stress=obs.wall_stress(st), coordination=obs.coordination(st),
                       wall_seconds=wallclock.perf_counter() - start, status=status)

    def phase_done(self, phase: Phase, steps: int, h_start: float) -> bool:
        st, u = self.state, phase.until
        if u.steps is not None and steps >= u.steps:
            return True
        if u.time is not None and steps * st.par[P.DT] >= u.time * (1 - 1e-12):
            return True
        if u.time_star is not None and self.scaling.phase_time_star >= u.time_star:
            return True
        if u.strain is not None and abs(h_start - obs.height(st)) / h_start >= u.strain:
            return True
        if u.porosity is not None and obs.porosity(st) <= u.porosity:
            return True
        if u.settled is not None and st.info[INFO_SERVO_ERR] < u.settled:
            return True
        return False

    def run_phase(self, k: int, phase: Phase, writer: ResultsWriter | None, progress: bool):
        st, out = self.state, self.cfg.output
        self.apply_phase(phase)
        dt = st.par[P.DT]
        t0 = st.time
        h_start = obs.height(st)
        if writer is not None and st.step == 0:
            writer.append(self.record(k))
        total = phase.until.steps
        if phase.until.time is not None:
            n_time = math.ceil(phase.until.time / dt - 1e-9)
            total = n_time if total is None else min(total, n_time)
        bar = tqdm(total=total, desc=self.phase_names[k], unit="step", disable=not progress,
                   dynamic_ncols=True, leave=True)
        steps = 0
        try:
            while True:
                n = phase.check_every
                n = min(n, out.sample_every - st.step % out.sample_every)
                if out.snapshot_every:
                    n = min(n, out.snapshot_every - st.step % out.snapshot_every)
                if total is not None:
                    n = min(n, total - steps)
                st.info[INFO_SERVO_ERR] = 0.0
                st.advance(n)
                steps += n
                st.time = t0 + steps * dt
                self.scaling.after_chunk(n)
                if writer is not None:
                    if st.step % out.sample_every == 0:
                        writer.append(self.record(k))
                    if out.snapshot_every and st.step % out.snapshot_every == 0:
                        self.snapshot(writer, k)
                bar.update(n)
                if progress and steps % (10 * phase.check_every) < n:
                    bar.set_postfix_str(
                        f"t={st.time:.4g}s phi={100 * obs.porosity(st):.3f}% "
                        f"sigma={obs.wall_stress(st):.4g}Pa", refresh=False)
                if self.phase_done(phase, steps, h_start):
                    break
        finally:
            bar.close()
        if writer is not None:
            if st.step % out.sample_every != 0:
                writer.append(self.record(k))
            self.snapshot(writer, k)
