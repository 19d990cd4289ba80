"""The complete simulation state as plain arrays, and the driver that advances it.

:class:`State` holds everything needed to continue a run bit for bit:
particle arrays, the neighbour list with its contact history, the wall-contact
history, the packed parameters and boundary state, and the clock.
:meth:`State.advance` runs the compiled loop of :mod:`ipsdem.engine`,
rebuilding the neighbour list whenever the loop asks for it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba
import numpy as np

from ipsdem import engine
from ipsdem.neighbors import (
    build_pairs,
    canonical_keys,
    carry_history,
    inner_pairs,
    outer_list_holds,
    spatial_order,
    trigger_distance,
)
from ipsdem.params import (
    LATERAL,
    LATERAL_PERIODIC,
    LX,
    LY,
    MARGIN,
    MAX_OVERLAP,
    MAX_SPEED,
    NWALL,
    SKIN,
)


#: particles from which the arrays are re-sorted in cell order at every rebuild
SORT_MIN_PARTICLES = 1000

#: the per-particle arrays, permuted together when the particles are re-sorted
PER_PARTICLE = ("x", "v", "w", "f", "t", "r", "m", "inv_m", "inv_i", "ws", "wd", "wfn",
                "guard", "ids")


class BlowUpError(RuntimeError):
    """The state became non-physical (non-finite, or a particle far too fast)."""

    def __init__(self, message: str, step: int, particle: int):
        super().__init__(message)
        self.step = step
        self.particle = particle


def sphere_mass(radius: np.ndarray, density: float) -> np.ndarray:
    """Mass of a sphere ``m = 4/3 pi r^3 rho`` (derived)."""
    return 4.0 / 3.0 * math.pi * radius**3 * density


def sphere_inertia(radius: np.ndarray, mass: np.ndarray) -> np.ndarray:
    """Moment of inertia of a solid sphere ``I = 2/5 m r^2`` (derived)."""
    return 0.4 * mass * radius**2


@dataclass
class State:
    x: np.ndarray
    v: np.ndarray
    w: np.ndarray
    r: np.ndarray
    m: np.ndarray
    par: np.ndarray
    box: np.ndarray
    f: np.ndarray = None
    t: np.ndarray = None
    disp: np.ndarray = None
    inv_m: np.ndarray = None
    inv_i: np.ndarray = None
    # the outer list (pairs within the skin), each listed pair's index in it, and each
    # particle's displacement since it was built (see ipsdem.neighbors)
    opi: np.ndarray = None
    opj: np.ndarray = None
    osel: np.ndarray = None
    odisp: np.ndarray = None
    # the neighbour list the step is given (the inner list) and its pairs' history
    pi: np.ndarray = None
    pj: np.ndarray = None
    row_ptr: np.ndarray = None
    col_ptr: np.ndarray = None
    col_pair: np.ndarray = None
    hs: np.ndarray = None
    hd: np.ndarray = None
    pF: np.ndarray = None
    pfn: np.ndarray = None
    parea: np.ndarray = None
    # scratch of the pair pass, not saved: the torque parts l_i n x Ft and l_j n x Ft (P, 3)
    pti: np.ndarray = field(default=None, metadata={"scratch": True})
    ptj: np.ndarray = field(default=None, metadata={"scratch": True})
    # and each thread's gathered inputs of one piece of the list (T, NGATHER * GROW)
    gather: np.ndarray = field(default=None, metadata={"scratch": True})
    # the loop's working copy of each sphere during a call (N, engine.PACKED)
    packed: np.ndarray = field(default=None, metadata={"scratch": True})
    # wall-contact history, one slot per wall
    ws: np.ndarray = None
    wd: np.ndarray = None
    wfn: np.ndarray = None
    guard: np.ndarray = None
    ids: np.ndarray = None  # identity of the particle stored at each position
    time: float = 0.0
    step: int = 0
    rebuilds: int = 0  # builds of the outer list
    picks: int = 0  # inner lists picked from an outer one that still holds
    info: np.ndarray = field(default_factory=engine.new_info)

    @classmethod
    def create(cls, x, r, density, par, box, v=None, w=None) -> "State":
        """A state at rest (unless ``v``, ``w`` given) with no contact history."""
        x = np.array(x, dtype=np.float64)
        box = np.array(box, dtype=np.float64)
        if int(box[LATERAL]) == LATERAL_PERIODIC:  # every periodic image is the same sphere
            x[:, 0] %= box[LX]
            x[:, 1] %= box[LY]
        r = np.ascontiguousarray(r, dtype=np.float64)
        n = len(r)
        m = sphere_mass(r, density)
        st = cls(
            x=x.copy(),
            v=np.zeros((n, 3)) if v is None else np.array(v, dtype=np.float64),
            w=np.zeros((n, 3)) if w is None else np.array(w, dtype=np.float64),
            r=r.copy(),
            m=m,
            par=np.array(par, dtype=np.float64),
            box=np.array(box, dtype=np.float64),
        )
        st.f = np.zeros((n, 3))
        st.t = np.zeros((n, 3))
        st.ws = np.zeros((n, NWALL, 3))
        st.wd = np.zeros((n, NWALL))
        st.wfn = np.zeros((n, NWALL))
        st.guard = np.zeros(n)
        st.ids = np.arange(n, dtype=np.int64)
        st.update_masses()
        st.rebuild(carry=False)
        st.evaluate()
        return st

    def continued(self, par, density) -> "State":
        """This state (positions, velocities, contact history, the top plane's motion and
        its servo's feed-forward) under new parameters.

        The clock restarts at zero; masses follow the new density.  The top plane keeps
        its velocity as the spheres keep theirs: stopping it where a run was saved would
        unload a sample that is still compacting (at 38 % porosity in creep, the wall
        stress fell by 15 % within ten steps; ``benchmarks/archive.md``).
        """
        st = State(**{f: (v.copy() if isinstance(v, np.ndarray) else v)
                      for f, v in self.__dict__.items()})
        st.par = np.array(par, dtype=np.float64)
        st.m = sphere_mass(st.r, density)
        st.update_masses()
        st.time, st.step = 0.0, 0
        st.info = engine.new_info()
        st.rebuild()
        st.evaluate()
        return st

    @property
    def n(self) -> int:
        return len(self.r)

    def update_masses(self) -> None:
        self.inv_m = 1.0 / self.m
        self.inv_i = 1.0 / sphere_inertia(self.r, self.m)

    def pair_keys(self) -> np.ndarray:
        """Key ``min(id) * N + max(id)`` of every listed pair, by particle identity."""
        return canonical_keys(self.pi, self.pj, self.ids, self.n)[0]

    def by_id(self, arr: np.ndarray) -> np.ndarray:
        """A per-particle array in the order of particle identity (as created)."""
        out = np.empty_like(arr)
        out[self.ids] = arr
        return out

    def _reorder(self) -> None:
        """Store the particles in cell order, for locality (large systems only)."""
        order = spatial_order(self.x, self.r, self.box, self.par[SKIN])
        for name in PER_PARTICLE:
            setattr(self, name, np.ascontiguousarray(getattr(self, name)[order]))

    def margin(self) -> float:
        """The inner list's margin, or the skin where there is no inner list."""
        return float(trigger_distance(self.par[SKIN], self.par[MARGIN]))

    def rebuild(self, carry: bool = True) -> None:
        """New outer list and the inner list picked from it; contact history carried over
        by pair key.

        Systems of at least ``SORT_MIN_PARTICLES`` are first re-sorted in cell
        order (the history follows the particles' identities).
        """
        if carry and self.pi is not None:
            keys, sign = canonical_keys(self.pi, self.pj, self.ids, self.n)
            order = np.argsort(keys, kind="mergesort")
            old = (keys[order], self.hs[order] * sign[order, None], self.hd[order])
        if self.n >= SORT_MIN_PARTICLES:
            self._reorder()
        built = build_pairs(self.x, self.r, self.box, self.par[SKIN])
        opi, opj = built[:2]
        if self.margin() < self.par[SKIN]:
            built = None  # the outer list's index is not needed: freed before the peak
        if carry and self.pi is not None:
            hs, hd = carry_history(*old, opi, opj, self.ids, self.n)
        else:
            hs = np.zeros((len(opi), 3), order="F")
            hd = np.zeros(len(opi))
        self.opi, self.opj = opi, opj
        self.odisp = np.zeros((self.n, 3))
        self.osel = np.arange(len(opi), dtype=np.int64)
        self.pi, self.pj, self.hs, self.hd = opi, opj, hs, hd
        self.rebuilds += 1
        self._pick(built)

    def _pick(self, built=None) -> None:
        """The inner list from the outer one at the current positions, its history carried
        over from the last inner list by the pairs' place in the outer one (with no inner
        list, the outer one as ``built`` by :func:`ipsdem.neighbors.build_pairs`)."""
        margin = self.margin()
        if margin < self.par[SKIN]:
            keep = np.zeros(len(self.opi), dtype=np.bool_)
            keep[self.osel] = (self.hd != 0.0) | np.any(self.hs != 0.0, axis=1)
            sel, pi, pj, row_ptr, col_ptr, col_pair = inner_pairs(
                self.x, self.r, self.box, self.opi, self.opj, margin, keep)
            # every pair with history is picked again; a pair new to the list has none
            at = np.minimum(np.searchsorted(self.osel, sel), max(len(self.osel) - 1, 0))
            had = (self.osel[at] == sel if len(self.osel)
                   else np.zeros(len(sel), dtype=np.bool_))
            hs = np.zeros((len(sel), 3), order="F")
            hd = np.zeros(len(sel))
            hs[had] = self.hs[at[had]]
            hd[had] = self.hd[at[had]]
        else:  # one list: the step is given the outer one
            sel = np.arange(len(self.opi), dtype=np.int64)
            pi, pj, row_ptr, col_ptr, col_pair = built
            hs, hd = self.hs, self.hd
        self.osel, self.pi, self.pj = sel, pi, pj
        self.row_ptr, self.col_ptr, self.col_pair = row_ptr, col_ptr, col_pair
        self.hs, self.hd = hs, hd
        npair = len(pi)
        self.pF = np.zeros((npair, 3), order="F")
        self.pfn = np.zeros(npair)
        self.parea = np.zeros(npair)
        self.pti = self.ptj = None  # scratch: sized by _pair_components
        self.disp = np.zeros((self.n, 3))
        self.info[engine.INFO_REBUILD] = 0.0

    def refresh(self) -> None:
        """What the step asks for when a particle has moved more than half the margin since
        the inner list was picked: a new inner list from the outer one while that holds
        (:func:`ipsdem.neighbors.outer_list_holds`), else a new outer list."""
        margin = self.margin()
        if margin < self.par[SKIN] and self.opi is not None:
            odisp = self.odisp + self.disp
            if outer_list_holds(odisp, self.par[SKIN], margin):
                self.odisp = odisp
                self.picks += 1
                self._pick()
                return
        self.rebuild()

    def evaluate(self) -> None:
        """Forces, torques and wall stresses of the current state.

        Nothing advances and no history is written: the forces use the
        tangential springs rotated into the current tangent plane and capped
        by the slider, as the next step would.
        """
        self.rebuild_if_due()
        self._kernel(0, True)

    def rebuild_if_due(self) -> None:
        """New lists (:meth:`refresh`) if the last step moved a particle more than half the
        margin since the inner list was picked."""
        if self.info[engine.INFO_REBUILD]:
            self.refresh()

    def _pair_components(self) -> tuple[np.ndarray, ...]:
        """The (P, k) pair arrays as (k, P) views, each component contiguous.

        The pair pass reads and writes one component of many pairs at a time
        (several pairs per vector register), so the arrays are stored column by
        column; a copy (a restart, :meth:`continued`) is put back in that order.
        """
        npair = self.pj.shape[0]
        for name, k in (("hs", 3), ("pF", 3), ("pti", 3), ("ptj", 3)):
            arr = getattr(self, name)
            if arr is None or arr.shape != (npair, k):
                setattr(self, name, np.zeros((npair, k), order="F"))
            elif not arr.flags.f_contiguous:
                setattr(self, name, np.asfortranarray(arr))
        return self.hs.T, self.pF.T, self.pti.T, self.ptj.T

    def _gather_buffer(self, loop) -> np.ndarray:
        """The pair pass's scratch for the gathered inputs: one piece for each thread."""
        nt = numba.get_num_threads() if loop is engine.advance_parallel else 1
        shape = (nt, engine.NGATHER * engine.GROW)
        if self.gather is None or self.gather.shape != shape:
            self.gather = np.zeros(shape)
        return self.gather

    def _kernel(self, nsteps: int, evaluate: bool = False) -> int:
        hs, pF, pti, ptj = self._pair_components()
        loop = engine.kernel(self.n)
        if self.packed is None or self.packed.shape != (self.n, engine.PACKED):
            self.packed = np.zeros((self.n, engine.PACKED))
        return loop(
            nsteps, self.x, self.v, self.w, self.f, self.t, self.disp,
            self.r, self.m, self.inv_m, self.inv_i, self.packed,
            self.pi, self.pj, self.row_ptr, self.col_ptr, self.col_pair,
            self._gather_buffer(loop), hs, self.hd, pF, pti, ptj, self.pfn, self.parea,
            self.ws, self.wd, self.wfn, self.par, self.box, self.guard, self.info, evaluate,
        )

    def advance(self, nsteps: int) -> None:
        """Run ``nsteps`` time steps, rebuilding the neighbour list when needed.

        ``self.info[INFO_SERVO_ERR]`` keeps the largest relative servo error
        seen since it was last reset.
        """
        done = 0
        info = self.info
        while done < nsteps:
            self.rebuild_if_due()
            k = self._kernel(nsteps - done)
            done += k
            self.step += k
            if info[engine.INFO_BLOWUP]:
                p = int(info[engine.INFO_PARTICLE])
                if info[engine.INFO_BLOWUP] == 2.0:
                    what = (f"an elastic overlap of {self.guard[p]:.3g} of its radius (limit "
                            f"run.max_overlap = {self.par[MAX_OVERLAP]:.3g})")
                else:
                    what = (f"speed {np.linalg.norm(self.v[p]):.3g} m/s (limit run.max_speed = "
                            f"{self.par[MAX_SPEED]:.3g})")
                raise BlowUpError(
                    f"numerical blow-up at step {self.step}: particle {self.ids[p]} at "
                    f"{np.round(self.x[p], 6).tolist()} has {what}; likely causes: a time step "
                    "too large for the stiffness (lower run.dt_factor), a stiffness too high, "
                    "or a servo gain or speed too high (servo.gain_factor, servo.max_speed)",
                    step=self.step,
                    particle=int(self.ids[p]),
                )
            # a due rebuild waits for the next call, so that the pair outputs of the
            # last step stay readable until then
