"""Export of results: per-particle statistics, VTK files and LAMMPS data files."""

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from ipsdem.analysis.particle_stats import average_particle_stress, dissolved_volume
from ipsdem.io.lammps import export_lammps, write_lammps_data
from ipsdem.io.results import ResultsWriter, read_results
from ipsdem.io.vtk import (CONTACT_ARRAYS, PARTICLE_ARRAYS, contact_end_points, export_vtk,
                           lateral_period)
from ipsdem.model.config import loads_config
from ipsdem.runs.simulation import Simulation
from ipsdem.samples.sources import read_lammps_data

from conftest import checkpoint_sample, creep_phase, hold_phase, lattice_config


# ---------------------------------------------------------------- helpers
def read_vtu(path):
    """Arrays of a pyevtk .vtu file (raw appended data), read without a VTK library.

    Returns ``(piece attributes, {section: {name: array}})`` with sections
    ``Points``, ``Cells``, ``PointData``, ``CellData``; vectors as (n, 3).
    """
    data = Path(path).read_bytes()
    start = data.index(b"<AppendedData")
    root = ET.fromstring(data[:start].decode() + "</VTKFile>")
    assert root.get("type") == "UnstructuredGrid"
    order = "<" if root.get("byte_order") == "LittleEndian" else ">"
    raw = data[data.index(b"_", start) + 1:]
    piece = root.find("UnstructuredGrid/Piece")
    out = {}
    for section in piece:
        arrays = {}
        for da in section.iter("DataArray"):
            offset = int(da.get("offset"))
            dtype = np.dtype(da.get("type").lower()).newbyteorder(order)
            nbytes = int(np.frombuffer(raw, order + "u8", 1, offset)[0])
            a = np.frombuffer(raw, dtype, nbytes // dtype.itemsize, offset + 8)
            ncomp = int(da.get("NumberOfComponents", "1"))
            arrays[da.get("Name")] = a.reshape(-1, ncomp) if ncomp > 1 else a
        out[section.tag] = arrays
    return piece.attrib, out


def read_pvd(path):
    root = ET.parse(path).getroot()
    assert root.get("type") == "Collection"
    return [(float(d.get("timestep")), d.get("file")) for d in root.iter("DataSet")]


# ---------------------------------------------------------------- a small run
@pytest.fixture(scope="module")
def run_results(tmp_path_factory):
    """A 3 x 3 x 4 lattice loaded to 1 MPa, then creeping by pressure solution; 7 snapshots."""
    text = lattice_config(nx=3, ny=3, nz=4, extra_phases=creep_phase(
        3000, name="creep", law="diffusion", z=1e-11),
        output="[output]\nsample_every = 500\nsnapshot_every = 1000")
    path = tmp_path_factory.mktemp("run") / "r.h5"
    Simulation(loads_config(text)).run(path, progress=False)
    res = read_results(path)
    assert len(res.snapshots) >= 4
    assert res.snapshots[-1]["dissolved_overlap"].max() > 0
    return path, res


def _snapshot(x, r, contacts, time, step):
    nc = len(contacts["i"])
    full = {"tangential_force": np.zeros((nc, 3)), "dissolved_overlap": np.zeros(nc),
            "contact_area": np.ones(nc), **contacts}
    full["i"] = np.asarray(full["i"], dtype=np.int64)
    full["j"] = np.asarray(full["j"], dtype=np.int64)
    for name in ("normal_force", "tangential_force"):
        full[name] = np.asarray(full[name], dtype=np.float64).reshape(nc, 3)
    particles = {"position": np.asarray(x, float), "radius": np.asarray(r, float),
                 "velocity": np.zeros((len(r), 3))}
    return particles, full, {"time": time, "porosity": 0.5, "step": step, "phase": 0}


@pytest.fixture
def periodic_results(tmp_path):
    """Hand-made results in a 6 m x 6 m periodic box, with contacts across the x boundary.

    Contact 0 (loaded) and 1 (no normal force) join spheres whose stored
    positions lie on opposite sides of the box; snapshot 1 has no contacts.
    """
    text = lattice_config(nx=3, ny=3, nz=2)
    x = [[0.2, 3.0, 1.0], [5.0, 3.0, 1.0], [0.3, 1.0, 1.0], [5.1, 1.0, 1.2], [3.0, 3.0, 2.9]]
    r = [0.6, 0.7, 0.6, 0.7, 0.5]
    # contact 0: 0-1 separation (6 + 0.2 - 5.0) = 1.2 < 1.3: overlap 0.1, normal +x
    # contact 1: 2-3 separation (1.2, 0, -0.2), |d| < 1.3, no normal force
    d1 = np.array([1.2, 0.0, -0.2])
    contacts = {"i": [0, 2], "j": [1, 3],
                "normal_force": [[5.0, 0.0, 0.0], [0.0, 0.0, 0.0]],
                "overlap": [0.1, 1.3 - np.linalg.norm(d1)],
                "dissolved_overlap": [0.01, 0.2], "contact_area": [0.5, 0.25]}
    path = tmp_path / "p.h5"
    w = ResultsWriter(path, text, ["load"])
    w.snapshot(*_snapshot(x, r, contacts, 0.5, 10))
    empty = {k: [] for k in ("i", "j", "overlap", "dissolved_overlap", "contact_area")}
    empty["normal_force"] = np.zeros((0, 3))
    w.snapshot(*_snapshot(x, r, empty, 1.5, 20))
    w.close()
    return path


# ---------------------------------------------------------------- particle statistics
@pytest.mark.filterwarnings("error")
def test_average_particle_stress_hand_example():
    # contact 0: Fz / A = 6 / 2 = 3; contact 1: |-4| / 1 = 4; contact 2 carries no load
    i, j = [0, 1, 0], [1, 2, 2]
    fn = [[0.0, 0.0, 6.0], [3.0, 0.0, -4.0], [0.0, 0.0, 0.0]]
    area = [2.0, 1.0, 0.0]
    stress, count = average_particle_stress(4, i, j, fn, area)
    np.testing.assert_array_equal(stress, [3.0, 3.5, 4.0, 0.0])
    np.testing.assert_array_equal(count, [1, 2, 1, 0])
    assert count.dtype == np.int64 and stress.shape == (4,)
    # no contacts at all
    stress, count = average_particle_stress(2, [], [], np.zeros((0, 3)), [])
    np.testing.assert_array_equal(stress, [0.0, 0.0])
    np.testing.assert_array_equal(count, [0, 0])
    with pytest.raises(ValueError):
        average_particle_stress(2, [0], [2], [[0, 0, 1.0]], [1.0])


def test_dissolved_volume_shares_a_delta():
    i, j = [0, 1, 0], [1, 2, 2]
    delta, area = [0.1, 0.2, 0.4], [2.0, 1.0, 0.5]
    v = dissolved_volume(4, i, j, delta, area)
    # A delta = 0.2, 0.2, 0.2, halved to each end
    np.testing.assert_allclose(v, [0.2, 0.2, 0.2, 0.0], rtol=1e-15)
    assert v.sum() == pytest.approx(np.dot(delta, area), rel=1e-15)


def test_particle_stats_on_a_run(run_results):
    _, res = run_results
    snap = res.snapshots[-1]
    n, i, j = len(snap["radius"]), snap["i"], snap["j"]
    v = dissolved_volume(n, i, j, snap["dissolved_overlap"], snap["contact_area"])
    total = np.sum(snap["contact_area"] * snap["dissolved_overlap"])
    assert total > 0 and v.sum() == pytest.approx(total, rel=1e-12)
    stress, count = average_particle_stress(n, i, j, snap["normal_force"], snap["contact_area"])
    # every contact of the loaded lattice carries load; weighted by the counts, the
    # particle means add up to the sum over both ends of every contact
    fz_a = np.abs(snap["normal_force"][:, 2]) / snap["contact_area"]
    assert count.sum() == 2 * len(i)
    assert np.sum(stress * count) == pytest.approx(2 * fz_a.sum(), rel=1e-12)


# ---------------------------------------------------------------- VTK
def test_export_vtk_writes_every_snapshot(run_results, tmp_path):
    path, res = run_results
    out = tmp_path / "vtk"
    written = export_vtk(path, out)
    nsnap = len(res.snapshots)
    assert len(written) == 2 * nsnap + 2 and all(p.exists() for p in written)
    assert [p.name for p in written[-2:]] == ["particles.pvd", "contacts.pvd"]
    for name in ("particles", "contacts"):
        entries = read_pvd(out / f"{name}.pvd")
        assert [t for t, _ in entries] == [s["time"] for s in res.snapshots]
        assert [f for _, f in entries] == [f"{name}_{k:04d}.vtu" for k in range(nsnap)]
    for k, snap in enumerate(res.snapshots):
        n, nc = len(snap["radius"]), len(snap["i"])
        attrs, arrays = read_vtu(out / f"particles_{k:04d}.vtu")
        assert int(attrs["NumberOfPoints"]) == n
        np.testing.assert_array_equal(arrays["Points"]["points"], snap["position"])
        pd = arrays["PointData"]
        assert set(pd) == set(PARTICLE_ARRAYS)
        stress, count = average_particle_stress(n, snap["i"], snap["j"], snap["normal_force"],
                                                snap["contact_area"])
        np.testing.assert_array_equal(pd["average_stress"], stress)
        np.testing.assert_array_equal(pd["contact_count"], count)
        np.testing.assert_array_equal(pd["radius"], snap["radius"])
        np.testing.assert_array_equal(pd["velocity"], snap["velocity"])
        np.testing.assert_array_equal(
            pd["dissolved_volume"],
            dissolved_volume(n, snap["i"], snap["j"], snap["dissolved_overlap"],
                             snap["contact_area"]))
        assert np.all(stress > 0)  # every sphere of the loaded lattice carries load

        attrs, arrays = read_vtu(out / f"contacts_{k:04d}.vtu")
        assert int(attrs["NumberOfCells"]) == nc and int(attrs["NumberOfPoints"]) == 2 * nc
        np.testing.assert_array_equal(arrays["Cells"]["types"], np.full(nc, 3))  # VTK_LINE
        np.testing.assert_array_equal(arrays["Cells"]["offsets"], 2 * np.arange(1, nc + 1))
        cd = arrays["CellData"]
        assert set(cd) == set(CONTACT_ARRAYS)
        np.testing.assert_array_equal(cd["normal_force"], snap["normal_force"])
        np.testing.assert_array_equal(cd["normal_force_magnitude"],
                                      np.linalg.norm(snap["normal_force"], axis=1))
        np.testing.assert_array_equal(cd["contact_area"], snap["contact_area"])
        np.testing.assert_array_equal(cd["dissolved_overlap"], snap["dissolved_overlap"])
        pts = arrays["Points"]["points"]
        np.testing.assert_array_equal(pts[0::2], snap["position"][snap["i"]])
        # no contact crosses the box here: the far end is j's centre
        np.testing.assert_allclose(pts[1::2], snap["position"][snap["j"]], atol=1e-12)


def test_vtk_files_read_with_meshio(run_results, tmp_path):
    meshio = pytest.importorskip("meshio")
    path, res = run_results
    export_vtk(path, tmp_path, snapshots=[-1])
    k = len(res.snapshots) - 1
    snap = res.snapshots[-1]
    m = meshio.read(tmp_path / f"particles_{k:04d}.vtu")
    assert m.points.shape == snap["position"].shape
    assert set(m.point_data) == set(PARTICLE_ARRAYS)
    m = meshio.read(tmp_path / f"contacts_{k:04d}.vtu")
    assert m.cells[0].type == "line" and len(m.cells[0].data) == len(snap["i"])
    np.testing.assert_array_equal(np.ravel(m.cell_data["contact_area"][0]), snap["contact_area"])


def test_export_vtk_chosen_snapshots(run_results, tmp_path):
    path, res = run_results
    written = export_vtk(path, tmp_path / "some", snapshots=[-1, 0, 0])
    last = len(res.snapshots) - 1
    assert [p.name for p in written] == [
        "particles_0000.vtu", "contacts_0000.vtu", f"particles_{last:04d}.vtu",
        f"contacts_{last:04d}.vtu", "particles.pvd", "contacts.pvd"]
    entries = read_pvd(tmp_path / "some" / "particles.pvd")
    assert [t for t, _ in entries] == [res.snapshots[0]["time"], res.snapshots[-1]["time"]]
    with pytest.raises(IndexError):
        export_vtk(path, tmp_path / "none", snapshots=[len(res.snapshots)])


def test_contacts_across_the_periodic_boundary(periodic_results, tmp_path):
    res = read_results(periodic_results)
    assert lateral_period(res.config) == (6.0, 6.0)
    snap = res.snapshots[0]
    x = snap["position"]
    ends = contact_end_points(snap, (6.0, 6.0))
    # loaded contact along the normal: j's image at x_0 - (1.3 - 0.1) e_x
    np.testing.assert_allclose(ends[0], x[0] - [1.2, 0.0, 0.0], atol=1e-14)
    # unloaded contact: minimum image of j
    np.testing.assert_allclose(ends[1], x[3] - [6.0, 0.0, 0.0], atol=1e-14)
    written = export_vtk(periodic_results, tmp_path)
    _, arrays = read_vtu(written[1])
    pts = arrays["Points"]["points"]
    np.testing.assert_allclose(pts[1::2], ends, atol=0)
    length = np.linalg.norm(pts[0::2] - pts[1::2], axis=1)
    assert np.all(length < snap["radius"][snap["i"]] + snap["radius"][snap["j"]])
    _, arrays = read_vtu(written[0])
    np.testing.assert_array_equal(arrays["PointData"]["contact_count"], [1, 1, 0, 0, 0])
    np.testing.assert_array_equal(arrays["PointData"]["average_stress"], [0, 0, 0, 0, 0])
    np.testing.assert_allclose(arrays["PointData"]["dissolved_volume"],
                               [0.0025, 0.0025, 0.025, 0.025, 0.0], rtol=1e-15)
    # snapshot 1 has no contacts: an empty line file
    attrs, arrays = read_vtu(written[3])
    assert attrs["NumberOfCells"] == "0" and attrs["NumberOfPoints"] == "0"
    assert [t for t, _ in read_pvd(written[-1])] == [0.5, 1.5]


# ---------------------------------------------------------------- LAMMPS
def test_lammps_round_trip_is_exact(tmp_path, rng):
    n = 50
    x = rng.uniform(-1e3, 1e3, (n, 3)) * np.exp(rng.uniform(-20, 5, (n, 1)))
    r = rng.uniform(0.1, 2.0, n) / 3.0
    v = rng.normal(size=(n, 3))
    path = write_lammps_data(tmp_path / "s.data", x, r, 2650.0, velocity=v)
    xb, rb = read_lammps_data(path)
    assert np.array_equal(xb, x) and np.array_equal(rb, r)
    text = path.read_text()
    lines = text.splitlines()
    assert f"{n} atoms" in lines and "1 atom types" in lines and "Atoms # sphere" in lines
    vel = lines.index("Velocities")
    rows = np.array([[float(w) for w in line.split()] for line in lines[vel + 2:vel + 2 + n]])
    np.testing.assert_array_equal(rows[:, 0], np.arange(1, n + 1))
    assert np.array_equal(rows[:, 1:4], v) and np.all(rows[:, 4:] == 0)
    atoms = lines.index("Atoms # sphere")
    first = lines[atoms + 2].split()
    assert first[:2] == ["1", "1"] and float(first[3]) == 2650.0
    lo_hi = [[float(w) for w in line.split()[:2]] for line in lines if line.endswith("hi")]
    np.testing.assert_array_equal(lo_hi, np.column_stack([(x - r[:, None]).min(0),
                                                          (x + r[:, None]).max(0)]))
    # no velocities: no Velocities section; a given box
    path = write_lammps_data(tmp_path / "t.data", x, r, np.full(n, 1.5),
                             box=[[-1e4, 1e4]] * 3)
    assert "Velocities" not in path.read_text()
    assert "-10000.0 10000.0 zlo zhi" in path.read_text()
    assert np.array_equal(read_lammps_data(path)[0], x)
    with pytest.raises(ValueError):
        write_lammps_data(tmp_path / "u.data", x, -r, 1.0)


def test_export_lammps_from_results(run_results, tmp_path):
    path, res = run_results
    out = export_lammps(path, tmp_path / "last.data")
    snap = res.snapshots[-1]
    x, r = read_lammps_data(out)
    assert np.array_equal(x, snap["position"]) and np.array_equal(r, snap["radius"])
    lines = out.read_text().splitlines()
    assert "0.0 6.0 xlo xhi" in lines and "0.0 6.0 ylo yhi" in lines
    atoms = lines.index("Atoms # sphere")
    assert float(lines[atoms + 2].split()[3]) == loads_config(res.config).material.density
    out0 = export_lammps(path, tmp_path / "first.data", snapshot=0)
    assert np.array_equal(read_lammps_data(out0)[0], res.snapshots[0]["position"])
    with pytest.raises(IndexError):
        export_lammps(path, tmp_path / "x.data", snapshot=len(res.snapshots))


# ---------------------------------------------------------------- the snapshots' box
def _drop_box(src, dst):
    """A copy of results file ``src`` as a file written before snapshots held their box."""
    import shutil

    import h5py

    from ipsdem.io.results import BOX_ATTRS

    shutil.copyfile(src, dst)
    with h5py.File(dst, "a") as h5:
        for g in h5["snapshots"].values():
            for name in BOX_ATTRS:
                if name in g.attrs:
                    del g.attrs[name]
    return dst


def test_snapshot_box_is_the_state_box_and_a_run_from_a_checkpoint_exports_with_it(
        run_results, tmp_path, monkeypatch):
    """A run whose sample is another run's checkpoint has a box its config does not
    state (no ``domain.size``, no lattice): its snapshots hold the box of the state at
    their step, and the VTK, LAMMPS and slice exports take it from there."""
    from ipsdem.engine import params as P
    from ipsdem.io.lammps import snapshot_box
    from ipsdem.io.results import Box
    from ipsdem.io.vtk import snapshot_period
    from ipsdem.plotting import run_plot

    first, _ = run_results
    text = (checkpoint_sample(first) + hold_phase(400, name="hold")
            + "[output]\nsample_every = 100\nsnapshot_every = 200\n")
    seen = []
    original = Simulation.snapshot

    def spy(self, writer, phase_index):  # the state's box at each snapshot
        seen.append((self.state.step, self.state.box.copy()))
        original(self, writer, phase_index)

    monkeypatch.setattr(Simulation, "snapshot", spy)
    path = tmp_path / "follow.h5"
    Simulation(loads_config(text)).run(path, progress=False)
    res = read_results(path)
    assert len(res.snapshots) == len(seen) >= 2
    for snap, (step, box) in zip(res.snapshots, seen):
        assert snap["step"] == step
        assert snap.box is snap["box"] and isinstance(snap.box, Box)
        assert snap.box == Box.from_state(box)
        assert snap.box.lateral == "periodic" and snap.box.cylinder_radius is None
        assert (snap.box.lx, snap.box.ly, snap.box.bottom, snap.box.top) == (
            box[P.LX], box[P.LY], box[P.ZBOT], box[P.ZTOP])
        assert snap["lx"] == box[P.LX] and snap["top"] == box[P.ZTOP]  # the attributes
    box = res.snapshots[-1].box
    assert box.period == (6.0, 6.0)  # the 3 x 3 lattice of radius 1 of the first run
    # the config alone does not know the box
    assert lateral_period(res.config) is None and run_plot.periodic_size(res) is None
    snap = res.snapshots[-1]
    assert snapshot_period(snap, res.config) == (6.0, 6.0)
    assert run_plot.snapshot_period(res, snap) == (6.0, 6.0)
    # LAMMPS: the periodic box in x and y, the planes in z
    out = export_lammps(path, tmp_path / "follow.data")
    lines = out.read_text().splitlines()
    assert "0.0 6.0 xlo xhi" in lines and "0.0 6.0 ylo yhi" in lines
    assert f"{box.bottom!r} {box.top!r} zlo zhi" in lines
    np.testing.assert_array_equal(snapshot_box(snap), [[0, 6], [0, 6], [box.bottom, box.top]])
    x, r = read_lammps_data(out)
    assert np.array_equal(x, snap["position"]) and np.array_equal(r, snap["radius"])
    assert np.all((x[:, 2] > box.bottom) & (x[:, 2] < box.top))
    # VTK: every contact line ends at the image of j touching i
    written = export_vtk(path, tmp_path / "vtk")
    for k in range(len(res.snapshots)):
        _, arrays = read_vtu(written[2 * k + 1])
        s = res.snapshots[k]
        pts = arrays["Points"]["points"]
        np.testing.assert_allclose(pts[1::2], contact_end_points(s, (6.0, 6.0)), atol=0)
    paths = run_plot.plot_slice(res, -1, tmp_path / "plots")
    assert any(p.suffix == ".png" for p in paths)


def test_a_file_without_the_box_attributes_exports_from_its_config(run_results, tmp_path):
    """Files written before snapshots held their box: ``snap.box`` is None and the
    exports rebuild the box from the config as before (z from the spheres' extent)."""
    from ipsdem.io.lammps import run_box
    from ipsdem.plotting import run_plot

    path, res = run_results
    old = _drop_box(path, tmp_path / "old.h5")
    res_old = read_results(old)
    assert all(s.box is None and s["box"] is None and "lx" not in s
               for s in res_old.snapshots)
    # VTK: the same files as from the file with the box (the config's box is the same)
    new_files = export_vtk(path, tmp_path / "new")
    old_files = export_vtk(old, tmp_path / "old")
    for a, b in zip(new_files, old_files):
        if a.suffix == ".vtu":
            assert a.read_bytes() == b.read_bytes()
    # LAMMPS: the config's lateral box, z the spheres' extent
    snap = res_old.snapshots[-1]
    out = export_lammps(old, tmp_path / "old.data")
    lines = out.read_text().splitlines()
    assert "0.0 6.0 xlo xhi" in lines and "0.0 6.0 ylo yhi" in lines
    zlo, zhi = run_box(res_old.config, snap["position"], snap["radius"])[2].tolist()
    assert f"{zlo!r} {zhi!r} zlo zhi" in lines
    assert np.array_equal(read_lammps_data(out)[0], snap["position"])
    # the slice: the config's box
    assert run_plot.snapshot_period(res_old, snap) == (6.0, 6.0)
    assert run_plot.plot_slice(res_old, -1, tmp_path / "plots")
    # a file with some snapshots with and some without (an older run resumed): each its own
    import h5py

    with h5py.File(old, "a") as h5:
        src = read_results(path).snapshots[0].box.attrs()
        for name, value in src.items():
            h5["snapshots/0"].attrs[name] = value
    mixed = read_results(old)
    assert mixed.snapshots[0].box == res.snapshots[0].box
    assert mixed.snapshots[-1].box is None
    export_vtk(old, tmp_path / "mixed")
