"""A non-editable install holds the whole package: ``forms/`` and ``meshes/``
(top-level folders of the repository) are installed as ``gransuspension.forms``
and ``gransuspension.meshes``, and nothing needs the repository on the path."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: what a source distribution holds: the build reads nothing else
SOURCES = ["pyproject.toml", "README.md", "gransuspension", "forms", "meshes"]

PROBE = """
import json
import gransuspension, gransuspension.forms, gransuspension.meshes.channel_cylinder as cc
from gransuspension.scenes import fluid_box
print(json.dumps({"package": gransuspension.__file__, "forms": gransuspension.forms.__file__,
                  "meshes": cc.__file__, "channel": callable(cc.channel_cylinder_2d)}))
"""


def test_non_editable_install_imports_forms_and_meshes_from_the_install(tmp_path):
    src, target, elsewhere = tmp_path / "src", tmp_path / "site", tmp_path / "cwd"
    src.mkdir()
    elsewhere.mkdir()
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc")
    for name in SOURCES:  # a copy: the build leaves build/ and *.egg-info in the repository otherwise
        if (ROOT / name).is_dir():
            shutil.copytree(ROOT / name, src / name, ignore=ignore)
        else:
            shutil.copy(ROOT / name, src / name)
    pip = subprocess.run(
        [sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--no-build-isolation", "--no-compile",
         "--target", str(target), str(src)],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert pip.returncode == 0, pip.stdout + pip.stderr
    # the install first on the path, run away from the repository (no '' or tests/ on it)
    env = {**os.environ, "PYTHONPATH": str(target)}
    probe = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True, timeout=120,
                           cwd=elsewhere, env=env)  # fmt: skip
    assert probe.returncode == 0, probe.stdout + probe.stderr
    files = json.loads(probe.stdout.strip().splitlines()[-1])
    assert files.pop("channel")
    for key, path in files.items():
        path = Path(path).resolve()
        assert path.is_relative_to(target.resolve()), (key, path)
        assert not path.is_relative_to(ROOT), (key, path)
    assert Path(files["meshes"]).name == "channel_cylinder.py"
    assert Path(files["forms"]).parent.name == "forms"


WITHOUT_SOLVER_WHEEL = """
import sys
sys.modules["dolfinx_solver"] = None  # as if dolfinx came from conda or spack: no dolfinx_solver
import gransuspension, gransuspension.simulation
dry = "dolfinx" in sys.modules
import gransuspension.fluid
print(dry, gransuspension.fluid.FluidSolver.__name__)
"""


def test_imports_without_the_solver_extra():
    """dolfinx-solver-real is an extra: without its dolfinx_solver the package
    imports, a dry scene without dolfinx at all, the fluid with the dolfinx found."""
    proc = subprocess.run([sys.executable, "-c", WITHOUT_SOLVER_WHEEL], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["False", "FluidSolver"]
