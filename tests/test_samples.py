"""Sample sources: lattice geometry and sphere files (CSV, LAMMPS data)."""

import re
from pathlib import Path

import numpy as np
import pytest

from ipsdem.engine import params as P
from ipsdem.model.config import ConfigError, loads_config
from ipsdem.runs.simulation import Simulation
from ipsdem.samples.sources import lattice, read_csv, read_lammps_data

from conftest import write_spheres

DOCS = Path(__file__).resolve().parents[1] / "docs" / "config.md"
PERIODIC_10 = 'lateral = "periodic"\nsize = [10.0, 10.0]'


def one_step(sample: str, domain: str) -> str:
    """A configuration of the ``[sample]`` and ``[domain]`` lines given and one ``fixed``
    step, as TOML text."""
    return (f"[sample]\n{sample}\n[domain]\n{domain}\n"
            '[[phase]]\nkind = "fixed"\nuntil = { steps = 1 }\n')


def file_sample(path) -> str:
    return f'source = "file"\npath = "{path}"'


def test_lattice_geometry():
    x, r = lattice(2, 3, 4, 0.5, gap=0.1)
    assert x.shape == (24, 3) and np.all(r == 0.5)
    assert x[:, 2].min() == pytest.approx(0.5)
    pitch = 1.1
    np.testing.assert_allclose(np.unique(np.round(x[:, 0], 12)), [0.55, 0.55 + pitch])


def test_csv_and_lammps_files_give_the_same_spheres(tmp_path, rng):
    n = 20
    x = rng.uniform(0, 10, size=(n, 3))
    r = rng.uniform(0.5, 1.0, size=n)
    csv = tmp_path / "s.csv"
    x = x.tolist()
    r = r.tolist()
    csv.write_text("id,x,y,z,r\n" + "".join(
        f"{k},{x[k][0]!r},{x[k][1]!r},{x[k][2]!r},{r[k]!r}\n" for k in range(n)))
    data = tmp_path / "s.data"
    order = rng.permutation(n)  # ids out of order in the file
    data.write_text(
        "LAMMPS data file\n\n" f"{n} atoms\n1 atom types\n\n"
        "0 10 xlo xhi\n0 10 ylo yhi\n0 10 zlo zhi\n\nAtoms # sphere\n\n" + "".join(
            f"{k + 1} 1 {2 * r[k]!r} 2100 {x[k][0]!r} {x[k][1]!r} {x[k][2]!r} 0 0 0\n"
            for k in order) + "\nVelocities\n\n" + "".join(f"{k + 1} 0 0 0 0 0 0\n" for k in range(n)))
    xc, rc = read_csv(csv)
    xl, rl = read_lammps_data(data)
    np.testing.assert_array_equal(xc, x)
    np.testing.assert_array_equal(rc, r)
    np.testing.assert_array_equal(xl, x)
    np.testing.assert_allclose(rl, r, rtol=1e-15)


def test_file_sample_runs_in_a_cylinder(tmp_path):
    x, r = lattice(3, 3, 3, 1.0)
    x[:, :2] -= 3.0
    write_spheres(tmp_path / "s.csv", x, r)
    (tmp_path / "c.toml").write_text("""
[sample]
source = "file"
path = "s.csv"
[domain]
lateral = "cylinder"
radius = 4.0
[[phase]]
kind = "load"
stress = 1e5
damping = 0.1
until = { settled = 1e-5, steps = 50000 }
""")
    from ipsdem.model.config import load_config

    sim = Simulation(load_config(tmp_path / "c.toml"))
    sim.run(progress=False)
    assert abs(sim.state.box[P.SIGMA_TOP] - 1e5) / 1e5 < 1e-5


def test_missing_columns_and_files_are_clear(tmp_path):
    bad = tmp_path / "b.csv"
    bad.write_text("x,y,z\n1,2,3\n")
    with pytest.raises(ConfigError, match="no column"):
        read_csv(bad)
    bad.write_text("x,y,z,r\n1,2,3,4\n1,2,three,4\n")
    with pytest.raises(ConfigError, match="line 3"):
        read_csv(bad)
    cfg = loads_config(one_step(file_sample("nowhere.csv"), PERIODIC_10))
    with pytest.raises(ConfigError, match="does not exist"):
        Simulation(cfg)


@pytest.mark.parametrize("lateral", ["periodic", "cylinder"])
def test_overlapping_input_spheres_are_named_before_the_first_step(tmp_path, lateral):
    """Spheres of a file that overlap beyond the blow-up guard's limit are an input error
    naming them (not 'numerical blow-up at step 1'); across the periodic boundary too;
    small overlaps pass."""
    rows = ["x,y,z,r", "2,2,1,1", "5,5,1,1", "5.5,5,1,1"]  # spheres 1 and 2: overlap 1.5
    if lateral == "periodic":  # spheres 3 and 4 overlap by 1.4 through x = 0 = 10
        rows += ["0.4,8,1,1", "9.8,8,1,1"]
    rows += ["2,5,1,1", "2,6.9,1,1"]  # overlap 0.1: within the limit
    path = tmp_path / "s.csv"
    path.write_text("\n".join(rows) + "\n")
    domain = PERIODIC_10 if lateral == "periodic" else 'lateral = "cylinder"\nradius = 20.0'
    text = one_step(file_sample(path), domain)
    with pytest.raises(ConfigError) as info:
        Simulation(loads_config(text))
    msg = str(info.value)
    assert "spheres 1 and 2 by 1.5" in msg and "max_overlap" in msg
    assert ("spheres 3 and 4 by 1.4" in msg) == (lateral == "periodic")
    assert "by 0.1" not in msg
    path.write_text("\n".join(rows[:2] + rows[-2:]) + "\n")
    Simulation(loads_config(text))  # overlaps of 0.1 radius: accepted


def test_sphere_outside_cylinder_is_rejected():
    cfg = loads_config(one_step('source = "lattice"\nnx = 4\nny = 4\nnz = 1\nradius = 1.0',
                                'lateral = "cylinder"\nradius = 4.0'))
    with pytest.raises(ConfigError, match="domain.radius"):
        Simulation(cfg)


def test_small_periodic_box_is_rejected():
    cfg = loads_config(one_step('source = "lattice"\nnx = 1\nny = 1\nnz = 2\nradius = 1.0',
                                'lateral = "periodic"\nsize = [3.0, 3.0]'))
    with pytest.raises(ConfigError, match="domain.size"):
        Simulation(cfg)


def test_docs_examples_are_valid():
    blocks = re.findall(r"```toml\n(.*?)```", DOCS.read_text(), flags=re.S)
    assert len(blocks) >= 2
    for block in blocks:
        loads_config(block)


def test_a_file_sphere_outside_the_periodic_box_is_named_before_the_first_step(tmp_path):
    """x = 50 in a box 6 wide would be wrapped to x = 2 without a word: an error naming the
    sphere and its position.  Within its radius of the box a centre is the image of a
    sphere that straddles the boundary, and is wrapped."""
    path = tmp_path / "s.csv"
    text = one_step(file_sample(path), 'lateral = "periodic"\nsize = [6.0, 6.0]')
    path.write_text("x,y,z,r\n1,1,1,1\n50,2,1,1\n3,-1.5,4,1\n3,3,7,1\n")
    with pytest.raises(ConfigError) as info:
        Simulation(loads_config(text))
    msg = str(info.value)
    assert "sample.path: 2 sphere(s) lie outside the periodic box [0, 6) x [0, 6)" in msg
    assert "sphere 1 at (50, 2, 1)" in msg and "sphere 2 at (3, -1.5, 4)" in msg
    assert "sphere 0" not in msg and "sphere 3" not in msg
    # straddling the boundary at x = 0 and at y = 6: accepted, and wrapped into the box
    path.write_text("x,y,z,r\n-0.5,1,1,1\n3,6.9,1,1\n")
    sim = Simulation(loads_config(text))
    p = sim.state.particles
    np.testing.assert_allclose(p.by_id(p.x)[:, :2], [[5.5, 1.0], [3.0, 0.9]])
