"""Every command of docs/tutorial.md, run in order in a fresh folder."""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

TUTORIAL = Path(__file__).resolve().parents[1] / "docs" / "tutorial.md"
BLOCK = re.compile(r"```(\w+)([^\n]*)\n(.*?)```", re.S)


def blocks():
    for lang, info, body in BLOCK.findall(TUTORIAL.read_text()):
        yield lang, dict(w.split("=", 1) for w in info.split() if "=" in w), body


@pytest.mark.slow
def test_every_tutorial_command_runs(tmp_path):
    env = dict(os.environ)
    env["PATH"] = str(Path(sys.executable).parent) + os.pathsep + env["PATH"]
    ran = {"sh": 0, "python": 0, "toml": 0}
    for lang, info, body in blocks():
        if info.get("test") == "skip":
            continue
        if lang == "toml" and "file" in info:
            (tmp_path / info["file"]).write_text(body)
        elif lang == "sh":
            proc = subprocess.run(["bash", "-euo", "pipefail", "-c", body], cwd=tmp_path, env=env,
                                  capture_output=True, text=True, timeout=900)
            assert proc.returncode == 0, f"{body}\n{proc.stdout}\n{proc.stderr}"
        elif lang == "python":
            proc = subprocess.run([sys.executable, "-c", body], cwd=tmp_path, env=env,
                                  capture_output=True, text=True, timeout=300)
            assert proc.returncode == 0, f"{body}\n{proc.stdout}\n{proc.stderr}"
        else:
            continue
        ran[lang] += 1
    assert ran["sh"] >= 5 and ran["python"] >= 2 and ran["toml"] == 1
    assert (tmp_path / "study.h5").exists() and (tmp_path / "vtk" / "particles.pvd").exists()
    assert len(list((tmp_path / "friction").glob("*.h5"))) >= 2
