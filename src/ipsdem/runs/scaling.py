"""The model's pressure-solution constant Z, its dimensionless and real clocks,
and the adaptive choice of Z (quasi-static acceleration).

Results are compared in dimensionless units (docs/model.md 7.1)::

    t* = integral of Z sigma / r_min^n dt,     rate* = rate r_min^n / (Z sigma)

with ``n = 3`` for the diffusion law and ``n = 1`` for the interface law,
``sigma`` the applied axial stress (the servo's set point, or the stress when
the walls were fixed) and ``Z`` the model's constant, which may change during
a run.  The clocks only run while pressure solution is on.  A run stands for
real time through ``dt_real = dt * (Z / r_min^n) / (Z_real / r_real^n)``.

Adaptive scaling (beyond the paper) sets, every ``check_every`` steps::

    Z = min(Z_I, Z_growth, Z_rate, z_max)

over the *strong* contacts (normal force at least the mean, the network that
carries the load); Z falls to the bound at once but rises by at most the
factor ``max_change`` per update:

* ``Z_I = I_target sqrt(sigma / rho) / <q>`` holds the inertial number of the
  contacts' approach, ``I = <V_ps> sqrt(rho / sigma)``, at its target; since
  ``V_ps = Z q`` with ``q = C Fn / A^2`` (diffusion) or ``C Fn / A``
  (interface), this is exact for the current state (derived);
* ``Z_growth = f min(A^2) / (C k dt)`` (diffusion) or ``f min(A) / (C k dt)``
  (interface) keeps the growth of the dissolved overlap per step,
  ``V_ps dt``, below the fraction ``f`` of the elastic overlap ``Fn / k``
  (derived);
* with ``sample_rate``, ``Z_rate = I_target sqrt(sigma / rho) / (d <rate / Z>)`` holds the
  inertial number of the whole sample, ``I = rate d sqrt(rho / sigma)`` (the
  axial strain rate ``rate``, the mean grain diameter ``d``), at the same
  target.  This sees what the contacts' approach misses: grains that
  rearrange, slide and collapse into pores.  ``<rate / Z>`` is an
  exponential mean over ``rate_window`` steps of the strain rate per unit Z
  (in quasi-static compaction the rate is proportional to Z, so the mean
  stays right when Z changes; derived);
* in servo phases, a mean relative stress error above ``stress_tolerance``
  over the last chunk cuts Z by the ratio of tolerance to error (at most
  fivefold, never below 1 % of the other bounds) and stops its rise: the
  sample is then running away from the wall, not following quasi-statically.
  (The mean, not the largest error: a grain-scale collapse briefly unloads
  the wall whatever Z is; and no cut while the plane runs at its speed
  limit, catching up.)
"""

from __future__ import annotations

import math

import numpy as np

from ipsdem.engine import params as P
from ipsdem.model.config import Config, Phase, phase_scaling
from ipsdem.model.kinetics import length_exponent, rate_star, time_star
from ipsdem.model.parameters import Law, Model
from ipsdem.runs.observables import height as sample_height


class Scaling:
    """Owns ``par[PS_Z]`` of a state (Z changes as the run goes; the other slots are the
    phase's model, :func:`ipsdem.model.parameters.pack`) and the clocks of pressure solution."""

    _SAVED = ("z", "active", "sigma_ref", "time_star", "time_real", "phase_time_star",
              "rate_per_z", "last_height", "adaptive")

    def __init__(self, cfg: Config, derived, state, model: Model, restore: dict | None = None):
        ps = cfg.pressure_solution
        self.cfg = ps
        self.state = state
        #: the model in force (the phase's once one has started): its pressure-solution law,
        #: prefactor and time step, and the stiffness of the phase (which may set its own)
        #: for the growth bound
        self.phase_model = model
        self.exponent = length_exponent(model.pressure_solution.law.value)
        self.r_min = derived.r_min
        self.d_mean = 2.0 * derived.r_mean
        self.density = cfg.material.density
        self.real = ps.real
        self.z_real = ps.real.real_z() if ps.real is not None else None
        # the configured Z or the real material's (ipsdem.model.parameters.Model.from_config);
        # None: adaptive, chosen when pressure solution starts
        self.z = model.pressure_solution.z
        #: the Z of a phase with a fixed Z (None: none configured; every such phase adapts)
        self.z_fixed = model.pressure_solution.z
        #: whether Z adapts in the phase in force (Phase.scaling, else the configuration's;
        #: kept in checkpoints, and a checkpoint of before the phases' own scaling has the
        #: configuration's, the only one there was)
        self.adaptive = ps.scaling == "adaptive"
        self.active = False
        self.sigma_ref = float("nan")
        self.time_star = 0.0
        self.time_real = 0.0
        self.phase_time_star = 0.0
        self.rate_per_z = float("nan")  # running mean of (axial strain rate) / Z
        self.last_height = float("nan")
        if restore is not None:  # from a checkpoint; state.par already holds PS_*
            for name in self._SAVED:
                setattr(self, name, restore.get(name, getattr(self, name)))

    def to_dict(self) -> dict:
        return {name: getattr(self, name) for name in self._SAVED}

    @property
    def law(self) -> Law:
        return self.phase_model.pressure_solution.law

    @property
    def c(self) -> float:
        """The prefactor ``C`` of the law (docs/model.md 3.2)."""
        return self.phase_model.pressure_solution.c

    @property
    def dt(self) -> float:
        return self.phase_model.integration.dt

    @property
    def names(self) -> tuple[str, ...]:
        base = ("time_star", "axial_strain_rate_star", "z_model")
        return base + (("time_real", "axial_strain_rate_real") if self.real else ())

    def start_phase(self, phase: Phase, wall_stress: float, model: Model) -> None:
        """Start the clocks of ``phase`` (whose model ``model`` is packed in ``state.par``
        already) and, where it has pressure solution on, give the kernels its Z."""
        self.phase_model = model
        self.active = phase.pressure_solution
        self.phase_time_star = 0.0
        self.rate_per_z = float("nan")
        self.last_height = sample_height(self.state)
        self.sigma_ref = phase.stress if phase.stress is not None else wall_stress
        st = self.state
        if not self.active:
            return
        self.adaptive = phase_scaling(phase, self.cfg) == "adaptive"
        if not self.adaptive:
            self.z = self.z_fixed  # also after an adaptive phase
        elif self.z is None:
            self.z = self.adaptive_target()
        else:  # from the Z in force: down to the bound at once, up by max_change at most
            self.z = self.adaptive_update(self.z)
        st.par[P.PS_Z] = self.z

    # -- clocks --------------------------------------------------------------
    def after_chunk(self, nsteps: int) -> None:
        if not self.active:
            return
        step_time = nsteps * self.dt
        dts = time_star(step_time, self.z, self.sigma_ref, self.r_min, self.exponent)
        self.time_star += dts
        self.phase_time_star += dts
        if self.real is not None:
            self.time_real += step_time * self.model_to_real_time()
        if self.adaptive and self.cfg.adaptive.sample_rate:
            self._measure_rate(nsteps, step_time)
        if self.adaptive:
            self.z = self.adaptive_update(self.z, self._servo_error())
            self.state.par[P.PS_Z] = self.z

    def _measure_rate(self, nsteps: int, step_time: float) -> None:
        """Update the running mean of the axial strain rate per unit Z over the chunk."""
        h = sample_height(self.state)
        # Z is 0 while no contact carries load (adaptive_target): no rate per unit Z then
        if step_time > 0.0 and math.isfinite(self.last_height) and h > 0.0 and self.z > 0.0:
            sample = (self.last_height - h) / (h * step_time) / self.z
            if not math.isfinite(self.rate_per_z):
                self.rate_per_z = sample
            else:
                weight = min(1.0, nsteps / self.cfg.adaptive.rate_window)
                self.rate_per_z += weight * (sample - self.rate_per_z)
        self.last_height = h

    def _servo_error(self) -> float:
        """Mean relative stress error of the servo over the last chunk.

        0 without a servo, and 0 while the plane runs at its speed limit: it is
        then catching up with the sample, and no value of Z would help.
        """
        from ipsdem.engine.timestep import INFO_SERVO_COUNT, INFO_SERVO_SUM

        info, box = self.state.work.info, self.state.box
        if int(box[P.TOP_MODE]) != P.TOP_SERVO or info[INFO_SERVO_COUNT] == 0:
            return 0.0
        if abs(box[P.VTOP]) >= box[P.VMAX]:
            return 0.0
        return float(info[INFO_SERVO_SUM] / info[INFO_SERVO_COUNT])

    def model_to_real_time(self) -> float:
        """Real seconds per model second: ``(Z / r_min^n) / (Z_real / r_real^n)``."""
        n = self.exponent
        return (self.z / self.r_min**n) / (self.z_real / self.real.radius**n)

    def columns(self, rate: float) -> dict:
        on = self.active and self.z is not None and self.z > 0.0 and self.sigma_ref > 0
        out = {
            "time_star": self.time_star,
            "axial_strain_rate_star": (rate_star(rate, self.z, self.sigma_ref, self.r_min,
                                                 self.exponent) if on else float("nan")),
            "z_model": self.z if on else 0.0,
        }
        if self.real is not None:
            out["time_real"] = self.time_real
            out["axial_strain_rate_real"] = (rate / self.model_to_real_time() if on
                                             else float("nan"))
        return out

    # -- adaptive Z ------------------------------------------------------------
    def adaptive_target(self) -> float:
        """The bound ``min(Z_I, Z_growth, z_max)`` for the current state."""
        a = self.cfg.adaptive
        work = self.state.work
        loaded = work.pfn > 0.0
        fn = work.pfn[loaded]
        if fn.size == 0:
            return self.z if self.z is not None else (a.z_min or 0.0)
        area = work.parea[loaded]
        strong = fn >= fn.mean()
        fn, area = fn[strong], area[strong]
        kn = self.phase_model.contact.kn  # the stiffness in force: a phase may set its own
        if self.law is Law.DIFFUSION:
            a2 = area * area  # (called every chunk: each pass over the contacts counts)
            q = self.c * fn / a2
            z_growth = a.max_growth * float(np.min(a2)) / (self.c * kn * self.dt)
        else:
            q = self.c * fn / area
            z_growth = a.max_growth * float(np.min(area)) / (self.c * kn * self.dt)
        speed = a.inertial_number * math.sqrt(self.sigma_ref / self.density)
        z_inertial = speed / float(q.mean())
        target = min(z_inertial, z_growth)
        if a.sample_rate and math.isfinite(self.rate_per_z) and self.rate_per_z > 0.0:
            target = min(target, speed / (self.d_mean * self.rate_per_z))
        if a.z_max is not None:
            target = min(target, a.z_max)
        if a.z_min is not None:
            target = max(target, a.z_min)
        return target

    def adaptive_update(self, z: float, servo_error: float = 0.0) -> float:
        """Down to the bound at once (always safe); up by at most ``max_change``.

        A servo that lags (stress error above ``stress_tolerance``) means the
        sample is not following quasi-statically: Z then falls by the ratio of
        tolerance to error, at most fivefold, and does not rise (derived).
        """
        a = self.cfg.adaptive
        target = self.adaptive_target()
        if servo_error > a.stress_tolerance:
            cut = z * max(0.2, a.stress_tolerance / servo_error)
            # never below 1 % of the other bounds: the stress bound only slows the run
            return float(max(min(target, cut), 1e-2 * target))
        return float(min(target, z * a.max_change))
