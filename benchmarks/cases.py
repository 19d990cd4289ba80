"""The kinds of benchmark case: what ``kind = "..."`` in ``cases.toml`` runs.

Each kind is a :class:`harness.Case`; its parameters come from the case's table. They call
the benchmarks' own code: ``throughput.ipsdem_round`` (ipsdem on a packing, from a fresh
state after warm-up steps and a fresh neighbour list), ``lammps_runner`` (LAMMPS in a
fresh process), ``scaling.time_size`` and ``scaling.run_memory`` (time per particle-step;
memory per sphere in a child process), ``creep_timing`` (``ipsdem run`` in a process of
its own), ``ShearCost`` (a layer sheared between glued plates), and ``common`` for the
packings and ipsdem's config.
"""

from __future__ import annotations

import math
import shutil
import sys
import tempfile
import time
from pathlib import Path

import tomli_w

from harness import Case, Metric, Skip

HERE = Path(__file__).resolve().parent

RATE = Metric("particle_steps_per_s", "particle-steps/s", "higher")


def _threads_available(threads: int) -> None:
    import numba

    if threads > numba.config.NUMBA_NUM_THREADS:
        raise Skip(f"needs {threads} threads; numba runs at most "
                   f"{numba.config.NUMBA_NUM_THREADS} here")


class Throughput(Case):
    """ipsdem's particle-steps per second on a packing (``size``: a tiling or crop of the
    reference packing; default the packing itself), pressure solution on (``update``) or
    off (``pressure_solution = false``), on ``threads`` threads (above 1 the parallel loop
    at any size): ``steps`` timed steps after ``warmup`` untimed ones."""

    metrics = (RATE,)

    def setup(self):
        self.threads = int(self.params.get("threads", 1))
        _threads_available(self.threads)
        self.p = self.ctx.packing(self.params.get("size"))
        ps = self.params.get("pressure_solution", True)
        self.ps = "implicit" if ps and self.params.get("update") == "implicit" else bool(ps)
        self.last = {}

    def warm(self):
        from throughput import ipsdem_round

        ipsdem_round(self.p, self.threads, 1, 1, ps=self.ps)  # compiles or loads the loop

    def once(self):
        from throughput import ipsdem_round

        self.last = ipsdem_round(self.p, self.threads, int(self.params["steps"]),
                                 int(self.params.get("warmup", 50)), ps=self.ps)
        return {RATE.name: self.last["rate"]}

    def facts(self):
        out = {"n": self.p.n, "packing": self.p.name}
        if self.last:
            out |= {"contacts": round(self.last["contacts"], 3),
                    "rebuilds": self.last["rebuilds"], "loop": self.last["kernel"],
                    "kinetic_energy": self.last["kinetic_energy"]}
        return out


class Lammps(Case):
    """LAMMPS on the reference packing (``lammps_runner``): ``pair`` (``classic``:
    ``gran/hooke/history``; ``granular``), ``mode`` (``serial``, ``omp``, ``mpi``) on
    ``cores``, with the benchmark's skin or (``skin = "margin"``) ipsdem's inner-list
    margin as its skin; each repetition a fresh process, ``steps`` timed steps after a
    warm-up run of ``warmup``.  ``process_s``: that process's whole wall time (start-up,
    reading the data, the runs, exit), to set beside ``ipsdem run``'s as a user times both.
    Skipped where LAMMPS is not found."""

    metrics = (RATE, Metric("process_s", "s", "lower"))

    def setup(self):
        from lammps_runner import SMALL_SKIN, Config, find_lammps, lammps_version, write_data

        from common import SKIN_FACTOR

        if "lammps" not in self.ctx.cache:
            lmp, why = find_lammps(self.ctx.lammps_venv)
            if lmp is not None:
                lmp.version = lammps_version(lmp)
            self.ctx.cache["lammps"] = (lmp, why)
        self.lmp, why = self.ctx.cache["lammps"]
        if self.lmp is None:
            raise Skip(why)
        cores, mode = int(self.params.get("cores", 1)), self.params.get("mode", "serial")
        if mode == "mpi" and not self.lmp.mpirun:
            raise Skip(f"no mpirun beside {self.lmp.lmp}")
        skin = SMALL_SKIN if self.params.get("skin") == "margin" else SKIN_FACTOR
        self.config = Config(self.what or self.name, self.params.get("pair", "classic"), cores,
                             mode, skin)
        self.p = self.ctx.packing()
        self.work = Path(tempfile.mkdtemp(prefix=f"ipsdem-bench-{self.name}-"))
        self.data = write_data(self.p, self.work / "packing.data")
        self.last = None

    def once(self):
        from lammps_runner import run_config

        start = time.perf_counter()
        self.last = run_config(self.lmp, self.config, self.p, self.data, self.work,
                               int(self.params.get("warmup", 50)), int(self.params["steps"]))
        return {RATE.name: self.last.rate, "process_s": time.perf_counter() - start}

    def facts(self):
        out = {"n": self.p.n, "lammps": getattr(self.lmp, "version", "?")}
        if self.last is not None:
            out |= {"rebuilds": self.last.neigh_builds, "cpu": self.last.cpu_line,
                    "kinetic_energy": self.last.kinetic_energy}
        return out

    def close(self):
        if getattr(self, "work", None) is not None:
            shutil.rmtree(self.work, ignore_errors=True)


class ShortRun(Case):
    """``ipsdem run`` of ``steps`` steps on the reference packing (a ``fixed`` phase,
    pressure solution on), in a process of its own as a user runs it, on ``threads``
    threads (0: the config's default, every core), after one untimed run that fills
    numba's cache if it is empty (``warm = false``: none).  ``process_s``: the whole
    process's wall time; ``run_s``: the run's own (the results file's ``wall_seconds``,
    from the start of ``Simulation.run``: the first checkpoint, the steps, the samples,
    the last snapshot); ``startup_s``: the difference, the time spent outside the run's
    own clock (the interpreter, the imports, the config, the sample, the state; and the
    exit)."""

    metrics = (Metric("startup_s", "s", "lower"), Metric("process_s", "s", "lower"),
               Metric("run_s", "s", "lower"))

    def setup(self):
        from common import ipsdem_config, write_packing

        self.threads = int(self.params.get("threads", 0))
        if self.threads:
            _threads_available(self.threads)
        self.p = self.ctx.packing()
        self.work = Path(tempfile.mkdtemp(prefix="ipsdem-bench-short-run-"))
        write_packing(self.p, self.work / "packing.csv")
        cfg = ipsdem_config(self.p, "packing.csv", steps=int(self.params["steps"]),
                            update=self.params.get("update", "explicit"),
                            threads=self.threads)
        self.config = self.work / "short_run.toml"
        self.config.write_text(tomli_w.dumps(cfg))
        self.last = {}

    def _run(self):
        from creep_timing import run_ipsdem

        return run_ipsdem(self.config, self.work / "short_run.h5", None)

    def warm(self):
        if self.params.get("warm", True):
            self._run()

    def once(self):
        self.last = out = self._run()
        return {"startup_s": out["whole_seconds"] - out["run_seconds"],
                "process_s": out["whole_seconds"], "run_s": out["run_seconds"]}

    def facts(self):
        return {"n": self.p.n, "steps_run": self.last.get("steps")}

    def close(self):
        if getattr(self, "work", None) is not None:
            shutil.rmtree(self.work, ignore_errors=True)


class Command(Case):
    """An ``ipsdem`` command line (``args``, split as a shell splits words) in a process of
    its own, timed whole from its start to its exit as a user times it (``process_s``); its
    exit status must be ``exit`` (default 0; an argument error exits 2)."""

    metrics = (Metric("process_s", "s", "lower"),)

    def setup(self):
        import shlex

        exe = Path(sys.executable).with_name("ipsdem")
        self.argv = [str(exe) if exe.exists() else "ipsdem",
                     *shlex.split(self.params.get("args", "--help"))]
        self.exit = int(self.params.get("exit", 0))

    def once(self):
        import subprocess

        start = time.perf_counter()
        done = subprocess.run(self.argv, capture_output=True)
        seconds = time.perf_counter() - start
        if done.returncode != self.exit:
            raise RuntimeError(f"{' '.join(self.argv)} exited {done.returncode}, not "
                               f"{self.exit}: {done.stderr.decode(errors='replace')[-300:]}")
        return {"process_s": seconds}


class Scaling(Case):
    """Time per particle-step (``scaling.time_size``) of a system of about ``size`` spheres
    (a periodic tiling of the reference packing, or below it a periodic crop loaded
    again), on ``threads`` threads, pressure solution on: ``steps`` timed steps, or
    ``max(20, particle_steps / N)``, after ``warmup`` untimed ones."""

    metrics = (Metric("ns_per_particle_step", "ns", "lower"),)

    def setup(self):
        self.threads = int(self.params.get("threads", 1))
        _threads_available(self.threads)
        self.p = self.ctx.packing(int(self.params["size"]))
        ps = self.params.get("particle_steps")
        self.steps = (max(20, int(float(ps) // self.p.n)) if ps else int(self.params["steps"]))
        self.last = {}

    def warm(self):
        from scaling import time_size

        time_size(self.p, self.threads, 1, 1)

    def once(self):
        from scaling import time_size

        self.last = time_size(self.p, self.threads, self.steps,
                              int(self.params.get("warmup", 20)))
        return {"ns_per_particle_step": self.last["per_ps"] * 1e9}

    def facts(self):
        out = {"n": self.p.n, "packing": self.p.name, "steps": self.steps}
        if self.last:
            out |= {"contacts": round(self.last["contacts"], 3),
                    "rebuilds": self.last["rebuilds"]}
        return out


class Memory(Case):
    """Bytes per sphere of a run of about ``size`` spheres (``scaling.run_memory``: a child
    process's peak resident set above its baseline, over N, while it builds the state,
    advances ``steps`` steps and builds its lists again), on ``threads`` threads."""

    metrics = (Metric("bytes_per_sphere", "B", "lower"),)

    def setup(self):
        self.p = self.ctx.packing(int(self.params["size"]))
        self.threads = int(self.params.get("threads", 1))
        _threads_available(self.threads)
        self.work = Path(tempfile.mkdtemp(prefix="ipsdem-bench-memory-"))
        self.last = {}

    def once(self):
        from scaling import run_memory

        self.last = run_memory(self.p, self.threads, int(self.params.get("steps", 50)),
                               self.work)
        return {"bytes_per_sphere": self.last["bytes_per_sphere"]}

    def facts(self):
        out = {"n": self.p.n, "packing": self.p.name}
        if self.last:
            out |= {"method": self.last["method"],
                    "state_arrays_per_sphere": round(self.last["state_arrays_per_sphere"])}
        return out

    def close(self):
        if getattr(self, "work", None) is not None:
            shutil.rmtree(self.work, ignore_errors=True)


class Creep(Case):
    """Time to solution (``creep_timing``): set ``set``'s creep run
    (``time_to_solution/creep_X.toml``) as a user runs it, on ``threads`` threads, from
    the sample in ``dir`` (made there first, untimed, if absent; ``sample``: a given
    one); ``creep_steps`` stops it early (no target applies then).  ``timed_s``: the
    run's wall time (set A: its share of the steps from the first sample at or below
    40 %), ``process_s`` the whole process's."""

    metrics = (Metric("timed_s", "s", "lower"), Metric("process_s", "s", "lower"))

    def setup(self):
        from creep_timing import CONFIGS, run_ipsdem

        from ipsdem.io.checkpoint import checkpoint_path

        self.key = self.params.get("set", "B")
        self.threads = int(self.params.get("threads", 2))
        _threads_available(self.threads)
        self.dir = Path(self.params.get("dir", CONFIGS / "runs")).resolve()
        self.dir.mkdir(parents=True, exist_ok=True)
        self.sample = self.dir / f"made_{self.key}.h5"
        given = self.params.get("sample")
        if given:
            for src, dst in ((Path(given), self.sample),
                             (checkpoint_path(Path(given)), checkpoint_path(self.sample))):
                if not src.is_file():
                    raise Skip(f"sample {src} does not exist")
                if src.resolve() != dst.resolve():
                    shutil.copyfile(src, dst)
        elif not (self.sample.is_file() and checkpoint_path(self.sample).is_file()):
            make = self.dir / f"make_{self.key}.toml"
            shutil.copyfile(CONFIGS / make.name, make)
            print(f"{self.name}: making set {self.key}'s sample in {self.dir} (untimed)",
                  file=sys.stderr)
            run_ipsdem(make, self.sample, self.threads)
        self.last = {}

    def once(self):
        from creep_timing import TARGETS, creep_config, run_ipsdem, timed_share

        steps = self.params.get("creep_steps")
        config = creep_config(self.key, self.dir, int(steps) if steps else None)
        out = self.dir / f"creep_{self.key}.h5"
        self.last = run = run_ipsdem(config, out, self.threads)
        start = TARGETS[self.key][1] if not steps else None
        share, first = timed_share(out, start)
        run.update(timed_share=share, timed_from_step=first)
        return {"timed_s": share * run["run_seconds"], "process_s": run["whole_seconds"]}

    def facts(self):
        return {k: self.last[k] for k in ("steps", "timed_share", "timed_from_step")
                if k in self.last}


class ShearCost(Case):
    """The cost of shearing a layer (docs/gouge.md): the reference packing (or ``size``),
    loaded dry to ``stress`` between its planes, the spheres within one diameter of each
    plane glued to its plate, sheared at the velocity of inertial number ``inertial``
    (``I = gamma_dot d sqrt(rho / P)``, ``gamma_dot = V / H``) on ``threads`` threads:
    ``steps`` timed steps from the sheared state after ``warmup`` untimed ones.
    ``strain1_s`` projects the wall time to a shear strain of 1: ``H / (V dt)`` steps at
    the measured rate; the steps do not depend on the layer's size (``d sqrt(rho / P) /
    (I dt)``), so the cost goes as ``N / I``.  With ``strain`` the round shears the layer
    that far instead, all its steps timed, and ``strain1_s`` is the measured wall time over
    the strain the plate reached."""

    metrics = (Metric("strain1_s", "s", "lower"), RATE)

    def setup(self):
        import numba

        from common import ipsdem_config, write_packing
        from ipsdem.engine import params as P
        from ipsdem.model.config import parse_config
        from ipsdem.runs.simulation import Simulation

        self.threads = int(self.params.get("threads", 1))
        _threads_available(self.threads)
        self.p = self.ctx.packing(self.params.get("size"))
        stress = float(self.params.get("stress", 1e6))
        self.work = Path(tempfile.mkdtemp(prefix="ipsdem-bench-shear-"))
        write_packing(self.p, self.work / "packing.csv")
        d = 2.0 * float(self.p.r.mean())
        cfg = ipsdem_config(self.p, self.work / "packing.csv", pressure_solution=False,
                            threads=self.threads)
        cfg["phase"] = [
            {"kind": "load", "stress": stress, "damping": 0.1,
             "until": {"settled": 1e-4, "steps": 100000}},
            {"kind": "shear", "stress": stress, "shear_velocity": 1.0, "plate_depth": d,
             "until": {"steps": 1}},
        ]
        old = numba.get_num_threads()
        try:
            sim = Simulation(parse_config(cfg))
            sim.run(None, progress=False)
        finally:
            numba.set_num_threads(old)
        st = sim.state
        self.height = float(st.box[P.ZTOP] - st.box[P.ZBOT])
        from common import DENSITY

        rate = float(self.params.get("inertial", 1e-3)) / (d * math.sqrt(DENSITY / stress))
        self.velocity = rate * self.height
        st.box[P.VLOAD] = self.velocity
        self.state, self.dt = st, float(st.par[P.DT])
        self.glued = int((st.particles.plate != P.FREE).sum())
        self.last = {}

    def _round(self, steps: int) -> float:
        import numba

        from ipsdem.engine import params as P
        from ipsdem.engine import stepping

        st = self.state.copy()
        old = numba.get_num_threads()
        numba.set_num_threads(self.threads)
        try:
            stepping.advance(st, int(self.params.get("warmup", 50)))
            x0 = float(st.box[P.XTOP])
            t0 = time.perf_counter()
            stepping.advance(st, steps)
            seconds = time.perf_counter() - t0
            self.strain = (float(st.box[P.XTOP]) - x0) / self.height
            return seconds
        finally:
            numba.set_num_threads(old)

    def warm(self):
        self._round(1)

    def once(self):
        per_strain = self.height / (self.velocity * self.dt)
        whole = "strain" in self.params
        steps = (math.ceil(float(self.params["strain"]) * per_strain) if whole
                 else int(self.params["steps"]))
        seconds = self._round(steps)
        self.last = {"steps_per_strain": per_strain, "steps": steps, "strain": self.strain}
        return {"strain1_s": seconds / self.strain if whole else per_strain * seconds / steps,
                RATE.name: self.p.n * steps / seconds}

    def facts(self):
        return {"n": self.p.n, "glued": self.glued, "thickness_m": round(self.height, 4),
                "velocity_m_s": self.velocity,
                "steps_per_strain": round(self.last.get("steps_per_strain", 0.0)),
                "steps_timed": self.last.get("steps"),
                "strain_reached": round(self.last.get("strain", 0.0), 4)}

    def close(self):
        if getattr(self, "work", None) is not None:
            shutil.rmtree(self.work, ignore_errors=True)


KINDS = {"throughput": Throughput, "lammps": Lammps, "short_run": ShortRun, "command": Command,
         "scaling": Scaling, "memory": Memory, "creep": Creep, "shear_cost": ShearCost}


def build(name: str, spec: dict, ctx) -> Case:
    kind = spec.get("kind")
    if kind not in KINDS:
        raise KeyError(f"case {name}: unknown kind {kind!r} (one of {', '.join(KINDS)})")
    return KINDS[kind](name, spec, ctx)
