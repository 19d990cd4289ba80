import importlib.util
import sys
from pathlib import Path

import numba
import numpy as np
import pytest
import tomli_w

from ipsdem.model.config import loads_config


STUDIES = Path(__file__).resolve().parents[1] / "studies"


def load_study(name: str):
    """A script of ``studies/`` as a module (the folder on the path while it loads, since
    the scripts import each other)."""
    sys.path.insert(0, str(STUDIES))
    try:
        spec = importlib.util.spec_from_file_location(name, STUDIES / f"{name}.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    finally:
        sys.path.remove(str(STUDIES))
    return module


def lattice_config(nx=4, ny=4, nz=6, radius=1.0, stress=1e6, extra_phases="", damping=0.1,
                   friction=0.6, output="", lateral='lateral = "periodic"', gain=0.05):
    """A lattice loaded by the servo to ``stress`` with damping, as TOML text."""
    return f"""
[sample]
source = "lattice"
nx = {nx}
ny = {ny}
nz = {nz}
radius = {radius}

[domain]
{lateral}

[material]
friction = {friction}

[servo]
gain_factor = {gain}

[[phase]]
name = "load"
kind = "load"
stress = {stress}
damping = {damping}
until = {{ settled = 1e-7, steps = 200000 }}
{extra_phases}
{output}
"""


def hold_phase(until, *, stress=1e6, name=None, pressure_solution=False, more=""):
    """A ``hold`` phase at ``stress`` as TOML text (for ``lattice_config``'s
    ``extra_phases``): until ``until`` steps (or the ``until`` table given as text), named
    where ``name`` is given, with pressure solution on where asked and the phase's ``more``
    lines."""
    lines = ["[[phase]]"] + ([f'name = "{name}"'] if name else []) + [
        'kind = "hold"', f"stress = {stress!r}"]
    lines += ["pressure_solution = true"] if pressure_solution else []
    lines += [more] if more else []
    lines.append(f"until = {{ steps = {until} }}" if isinstance(until, int) else
                 f"until = {until}")
    return "\n".join(lines) + "\n"


def creep_phase(until, *, stress=1e6, name=None, more="", **pressure_solution):
    """A ``hold`` phase with pressure solution on (:func:`hold_phase`), then the
    ``[pressure_solution]`` table of the keywords where any are given (Python values; a
    dict is a sub-table), as TOML text."""
    text = hold_phase(until, stress=stress, name=name, pressure_solution=True, more=more)
    if pressure_solution:
        text += tomli_w.dumps({"pressure_solution": pressure_solution})
    return text


def checkpoint_sample(path) -> str:
    """The ``[sample]`` and ``[domain]`` tables, as TOML text, of a run that starts from the
    checkpoint of the run whose results are ``path``, in a periodic box (the saved one)."""
    return f'[sample]\nsource = "checkpoint"\npath = "{path}"\n[domain]\nlateral = "periodic"\n'


def write_spheres(path, x, r):
    """A CSV sample (``x,y,z,r``, full precision: it reads back bit for bit)."""
    path.write_text("x,y,z,r\n" + "".join(
        f"{a!r},{b!r},{c!r},{d!r}\n"
        for (a, b, c), d in zip(np.asarray(x, dtype=float).tolist(),
                                np.asarray(r, dtype=float).tolist())))


@pytest.fixture
def make_lattice_config():
    def make(**kw):
        return loads_config(lattice_config(**kw))

    return make


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


@pytest.fixture
def one_thread():
    """The test runs on one numba thread; the count is restored after it."""
    old = numba.get_num_threads()
    numba.set_num_threads(1)
    yield
    numba.set_num_threads(old)
