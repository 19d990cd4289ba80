"""Results of a run in one HDF5 file, and a reader for them.

Layout::

    /                       attrs: config (validated config, TOML), ipsdem_version,
                                   phase_names (one per [[phase]]), status,
                                   phase_ends (JSON: what ended each finished phase),
                                   wall_seconds (the run's, over all its calls),
                                   lost_snapshots (only in a file rebuilt from a finished
                                   run's checkpoint: the snapshots it could not recover)
    /timeseries/<name>      1-D datasets, one value per sample (see TIMESERIES)
    /snapshots/<n>          attrs: time, porosity, step, phase
        position, radius, velocity             (particles)
        i, j, normal_force, tangential_force,  (sphere-sphere contacts)
        overlap, dissolved_overlap, contact_area
    /cycles/<name>          one row per load cycle: phase, cycle, porosity, time

Samples are written in batches, at least every ``WRITE_SECONDS`` of wall
time, and the file is flushed after each batch and each snapshot, so the
file on disk is always whole and a crash loses at most the last few seconds'
samples; a resumed run rebuilds it from its checkpoint anyway.  (A write of
one sample costs some 0.35 ms a column in h5py's calls, about 1 % of a set-B
run when every sample was written at once.)  Files are opened without HDF5's
file lock, so that a running run's results can be read (as of its last
flush) while it writes them.
"""

from __future__ import annotations

import difflib
import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from ipsdem import __version__

TIMESERIES = (
    "time",  # model time [s]
    "step",  # time step count
    "porosity",  # [-]
    "axial_strain",  # (H0 - H) / H0 [-]
    "axial_strain_rate",  # d(axial_strain)/dt over the last sample interval [1/s]
    "wall_stress",  # axial stress on the top plane [Pa]
    "coordination",  # 2 Nc / N [-]
    "kinetic_energy",  # [J]
    "omega",  # mean Fn,z / A^2 over load-bearing contacts [Pa/m^2]
    "mean_contact_stress",  # mean Fn,z / A over load-bearing contacts [Pa]
    "phase",  # index into the phase_names attribute
)
# added by ipsdem.scaling: time_star, axial_strain_rate_star, z_model
# (and time_real, axial_strain_rate_real when [pressure_solution.real] is given)

CYCLES = ("phase", "cycle", "porosity", "time")
#: longest wall time a sample waits in memory before it is written (seconds)
WRITE_SECONDS = 5.0
SNAPSHOT_PARTICLES = ("position", "radius", "velocity")
SNAPSHOT_CONTACTS = ("i", "j", "normal_force", "tangential_force", "overlap",
                     "dissolved_overlap", "contact_area")


class ResultsError(RuntimeError):
    """A results file that cannot be written or read."""


#: the first bytes of every HDF5 file this package writes (no user block)
HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"


def _nearest_existing(path: Path) -> Path:
    folder = path.parent
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    return folder


def unwritable(path: str | Path) -> str | None:
    """Why a file cannot be written at ``path`` (None where nothing stands in the way):
    checked before a run's work, so that a path under a file or in a folder without
    permission stops it at once instead of after the kernels are compiled."""
    path = Path(path)
    if path.is_dir():
        return f"{path} is a folder"
    folder = _nearest_existing(path)
    if not folder.is_dir():
        return f"{folder} is a file, not a folder"
    if not os.access(folder, os.W_OK | os.X_OK):
        return f"no permission to write in {folder}"
    if path.exists() and not os.access(path, os.W_OK):
        return f"no permission to write {path}"
    return None


def why_not_written(path: str | Path, err: OSError) -> str:
    """The reason of a failed write in words, without h5py's internals (``flags = 13,
    o_flags = 242``)."""
    reason = unwritable(path)
    if reason is not None:
        return reason
    if err.errno:
        return os.strerror(err.errno)
    return str(err).split("(", 1)[0].strip() or type(err).__name__


def check_writable(path: str | Path) -> None:
    """A :class:`ResultsError` naming ``path`` where a results file cannot be written."""
    reason = unwritable(path)
    if reason is not None:
        raise ResultsError(f"cannot write results to {path}: {reason}")


def inspect_file(path: str | Path) -> tuple[str, str]:
    """What ``path`` holds, for ``ipsdem resume``: ``("missing", "")``; ``("foreign",
    why)``, a file that is not this package's (another program's, a text file), which a
    resume must not replace; ``("checkpoint", "")``; ``("damaged", why)``, an HDF5 file that
    cannot be read or is empty (a results file cut short); or ``("results", status)``."""
    path = Path(path)
    if not path.exists():
        return "missing", ""
    if path.is_dir():
        return "foreign", "a folder"
    try:
        with open(path, "rb") as fh:
            head = fh.read(len(HDF5_SIGNATURE))
    except OSError as err:
        return "damaged", os.strerror(err.errno) if err.errno else str(err)
    if not head:
        return "damaged", "an empty file"
    if head != HDF5_SIGNATURE:
        return "foreign", "not an HDF5 file"
    try:
        with h5py.File(path, "r", locking=False) as h5:
            if "state" in h5 and "progress" in h5.attrs:
                return "checkpoint", ""
            if "timeseries" not in h5 and "config" not in h5.attrs and \
                    "ipsdem_version" not in h5.attrs:
                return "foreign", "an HDF5 file without the layout of ipsdem's results"
            return "results", str(h5.attrs.get("status", "unknown"))
    except (OSError, KeyError, ValueError, RuntimeError) as err:
        # h5py's text is "Unable to open file (truncated file: eof = ..., ...)": the words
        # in the parenthesis, up to their details, say what is wrong
        inner = str(err).split("(", 1)[-1].split(":", 1)[0].rstrip(")").strip()
        return "damaged", f"unreadable ({inner or type(err).__name__})"


class ResultsWriter:
    """Appends samples and snapshots to a results file as a run goes."""

    def __init__(self, path: str | Path, config_toml: str, phase_names: list[str],
                 columns: tuple[str, ...] = TIMESERIES):
        self.path = Path(path)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.h5 = h5py.File(self.path, "w", locking=False)
        except OSError as err:
            raise ResultsError(f"cannot write results to {self.path}: "
                               f"{why_not_written(self.path, err)}") from None
        self.h5.attrs["config"] = config_toml
        self.h5.attrs["ipsdem_version"] = __version__
        self.h5.attrs["phase_names"] = np.array(phase_names, dtype=h5py.string_dtype())
        self.h5.attrs["status"] = "running"
        self.columns = columns
        for group, names in (("timeseries", columns), ("cycles", CYCLES)):
            g = self.h5.create_group(group)
            for name in names:
                dtype = np.int64 if name in ("step", "phase", "cycle") else np.float64
                g.create_dataset(name, shape=(0,), maxshape=(None,), dtype=dtype, chunks=(1024,))
        self.h5.create_group("snapshots")
        self.nsnap = 0
        self.pending: list[list] = []  # samples not yet written, one list of columns each
        self.written_at = time.monotonic()

    @classmethod
    def rebuild(cls, path: str | Path, config_toml: str, phase_names: list[str],
                columns: tuple[str, ...], timeseries: dict, cycles: dict,
                nsnap: int) -> "ResultsWriter":
        """A results file holding exactly what a checkpoint knows, to continue writing.

        Time series and cycles come from the checkpoint; the first ``nsnap``
        snapshots are copied from the existing file when it is readable.  The
        new file replaces the old one only once it is complete.
        """
        path = Path(path)
        tmp = path.with_name(path.name + ".resume.tmp")
        writer = cls(tmp, config_toml, phase_names, columns)
        for group, data in (("timeseries", timeseries), ("cycles", cycles)):
            for name, arr in data.items():
                _extend(writer.h5[group][name], arr)
        copied = 0
        try:
            with h5py.File(path, "r", locking=False) as old:
                for k in range(nsnap):
                    old.copy(old["snapshots"][str(k)], writer.h5["snapshots"], name=str(k))
                    copied += 1
        except (OSError, KeyError):
            pass  # an unreadable old file: its snapshots are lost, the rest is rebuilt
        writer.nsnap = copied
        writer.lost_snapshots = nsnap - copied
        writer.h5.close()
        os.replace(tmp, path)
        writer.path = path
        writer.h5 = h5py.File(path, "a", locking=False)
        writer.h5.attrs["status"] = "running"
        return writer

    def arrays(self, group: str) -> dict[str, np.ndarray]:
        """Every value of ``group`` so far, the samples still in memory included."""
        self.write_pending()
        return {name: ds[()] for name, ds in self.h5[group].items()}

    def cycle(self, record: dict) -> None:
        self.write_pending(flush=False)
        g = self.h5["cycles"]
        for name in CYCLES:
            _extend(g[name], [record[name]])
        self.h5.flush()

    def append(self, record: dict) -> None:
        """One sample (a value for each column); written with the others waiting once
        ``WRITE_SECONDS`` have passed since the last write."""
        self.pending.append([record[name] for name in self.columns])
        if time.monotonic() - self.written_at >= WRITE_SECONDS:
            self.write_pending()

    def write_pending(self, flush: bool = True) -> None:
        """Write the samples waiting in memory, each column in one call, and flush (unless
        ``flush`` is false: for the callers that write more and then flush once)."""
        self.written_at = time.monotonic()
        if not self.pending:
            return
        ts = self.h5["timeseries"]
        try:
            for c, name in enumerate(self.columns):
                ds = ts[name]
                _extend(ds, np.array([row[c] for row in self.pending], dtype=ds.dtype))
            if flush:
                self.h5.flush()
        except OSError as err:
            raise ResultsError(f"cannot write results to {self.path}: "
                               f"{why_not_written(self.path, err)}") from None
        self.pending = []

    def snapshot(self, particles: dict, contacts: dict, attrs: dict) -> None:
        self.write_pending(flush=False)
        g = self.h5["snapshots"].create_group(str(self.nsnap))
        for name in SNAPSHOT_PARTICLES:
            g.create_dataset(name, data=particles[name], compression="gzip", compression_opts=4)
        for name in SNAPSHOT_CONTACTS:
            g.create_dataset(name, data=contacts[name], compression="gzip", compression_opts=4)
        for key, value in attrs.items():
            g.attrs[key] = value
        self.nsnap += 1
        self.h5.flush()

    def phase_ends(self, ends: list) -> None:
        """What ended each finished phase (attribute ``phase_ends``, JSON)."""
        self.h5.attrs["phase_ends"] = json.dumps(ends)
        self.h5.flush()

    def close(self, status: str = "complete", wall_seconds: float | None = None) -> None:
        """Write what waits, mark the file with ``status`` and, where given, the run's
        wall time over all its calls (attribute ``wall_seconds``), and close it."""
        if self.h5.id.valid:
            try:
                self.write_pending()
            finally:  # a file that cannot take the last samples is still closed, marked
                self.h5.attrs["status"] = status
                if wall_seconds is not None:
                    self.h5.attrs["wall_seconds"] = float(wall_seconds)
                self.h5.close()

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        self.close("complete" if exc_type is None else "failed")


def phase_warnings(ends: list[dict]) -> list[str]:
    """The warnings of the phases that ended on a safety limit short of their goal."""
    return [e["warning"] for e in ends if e.get("warning")]


@dataclass(repr=False)
class Results:
    """A results file read into memory: ``res["porosity"]`` is a time series,
    ``res.keys()`` their names, ``res.snapshots`` the snapshots."""

    path: Path
    config: str
    version: str
    status: str
    phase_names: list[str]
    timeseries: dict[str, np.ndarray]
    snapshots: list[dict] = field(default_factory=list)
    cycles: dict[str, np.ndarray] = field(default_factory=dict)
    #: per finished phase: {"phase", "ended_by", and "warning" where a safety limit ended it
    #: short of its goal}
    phase_ends: list[dict] = field(default_factory=list)
    #: the run's wall time over all its calls (resumes included) [s]; None if not recorded
    wall_seconds: float | None = None

    @property
    def warnings(self) -> list[str]:
        return phase_warnings(self.phase_ends)

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.timeseries[name]
        except KeyError:
            near = difflib.get_close_matches(str(name), self.timeseries, n=3)
            hint = f"; did you mean {', '.join(map(repr, near))}?" if near else ""
            raise KeyError(f"{self.path.name} has no time series {name!r}{hint} (its time "
                           f"series: {', '.join(self.timeseries)})") from None

    def __contains__(self, name: str) -> bool:
        return name in self.timeseries

    def keys(self):
        """The names of the time series."""
        return self.timeseries.keys()

    def __repr__(self) -> str:
        n = len(next(iter(self.timeseries.values()), ()))
        return (f"<Results {self.path.name}: {self.status}, ipsdem {self.version}, phases "
                f"{self.phase_names}, {n} samples of {len(self.timeseries)} time series, "
                f"{len(self.snapshots)} snapshots, {len(next(iter(self.cycles.values()), ()))}"
                f" load cycles>")


def read_results(path: str | Path) -> Results:
    """Read a results file: its config, time series and snapshots as NumPy arrays.

    Each snapshot is a dict of its datasets plus its attributes (``time``,
    ``porosity``, ``step``, ``phase``).
    """
    path = Path(path)
    try:
        h5 = h5py.File(path, "r", locking=False)
    except OSError as err:
        kind, detail = inspect_file(path)  # in words, without h5py's internals
        why = detail or (os.strerror(err.errno) if err.errno else type(err).__name__)
        raise ResultsError(f"cannot read results file {path}: "
                           f"{'it does not exist' if kind == 'missing' else why}") from None
    try:
        with h5:
            if "timeseries" not in h5 or "config" not in h5.attrs:
                raise ResultsError(f"{path} is not an ipsdem results file (no timeseries or "
                                   "config)")
            ts = {name: h5["timeseries"][name][()] for name in h5["timeseries"]}
            snaps = []
            for key in sorted(h5["snapshots"], key=int):
                g = h5["snapshots"][key]
                snap = {name: g[name][()] for name in g}
                snap.update({k: v.item() if hasattr(v, "item") else v
                             for k, v in g.attrs.items()})
                snaps.append(snap)
            names = [n.decode() if isinstance(n, bytes) else str(n)
                     for n in h5.attrs["phase_names"]]
            cycles = {n: ds[()] for n, ds in h5["cycles"].items()} if "cycles" in h5 else {}
            return Results(
                path=path,
                config=str(h5.attrs["config"]),
                version=str(h5.attrs["ipsdem_version"]),
                status=str(h5.attrs.get("status", "unknown")),
                phase_names=names,
                timeseries=ts,
                snapshots=snaps,
                cycles=cycles,
                phase_ends=json.loads(h5.attrs.get("phase_ends", "[]")),
                wall_seconds=(float(h5.attrs["wall_seconds"]) if "wall_seconds" in h5.attrs
                              else None),
            )
    except ResultsError:
        raise
    except (KeyError, ValueError, RuntimeError, OSError) as err:  # a file damaged inside
        raise ResultsError(f"results file {path} is damaged: {err}") from None


def _extend(ds, values) -> None:
    """Append ``values`` to the 1-D resizable dataset ``ds``."""
    n = ds.shape[0]
    ds.resize((n + len(values),))
    ds[n:] = values
