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


#: the layers, bottom up: a module may import its own layer's and the ones below, never one above
LAYERS = [
    {"validation", "forms", "meshes", "checkpoint", "h5state"},
    {"grains", "fluid", "kernels", "selfinduced", "nodal", "drag_law"},
    {"guards", "coupling", "ownresponse", "distcoupling", "io", "preflight", "provenance", "stopsignals"},
    {"simulation", "runinfo", "analysis", "plots", "sweeps"},
    {"scenes", "cli", "__main__"},
]


#: what ``from gransuspension import X`` gives that is not a module: its layer's name
ROOT_NAMES = {
    "Grains": "grains",
    "Boundaries": "grains",
    "GrainSolver": "grains",
    "StepReport": "grains",
    "__version__": None,
}  # the package's own attribute: any layer may read it


def _imports(path: Path) -> set[str]:
    """The gransuspension submodules (first component) a file imports, lazily or not."""
    import ast

    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        names = []
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
        elif isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        for n in names:
            parts = n.split(".")
            if parts[0] == "gransuspension" and len(parts) > 1:
                name = ROOT_NAMES.get(parts[1], parts[1])
                if name is not None:
                    out.add(name)
    return out


def test_no_import_runs_back_up_the_layers():
    """grains -> coupling <- fluid: the grains and the fluid import neither each
    other nor anything above them, and no module imports a layer above its own."""
    level = {name: k for k, layer in enumerate(LAYERS) for name in layer}
    problems = []
    for path in sorted((ROOT / "gransuspension").rglob("*.py")) + sorted((ROOT / "forms").rglob("*.py")):
        rel = path.relative_to(ROOT)
        own = "forms" if rel.parts[0] == "forms" else (rel.parts[1].removesuffix(".py") if len(rel.parts) > 1 else "")
        if own not in level:
            if own != "__init__":
                problems.append(f"{rel}: module {own!r} is in no layer of LAYERS")
            continue
        for name in _imports(path) - {own}:
            if name not in level:
                problems.append(f"{rel} imports gransuspension.{name}, in no layer")
            elif level[name] > level[own] or (level[name] == level[own] == 1):
                problems.append(f"{rel} ({own}) imports gransuspension.{name}, a layer above or beside it")
    assert not problems, "\n".join(problems)


def test_native_kernels_are_keyed_by_the_host_and_can_be_turned_off():
    """The fluid kernels' flags: ``-march=native`` with a define naming the
    host CPU (it enters the JIT cache's module names, so a cache shared
    between machines keeps one module per CPU), none of it with
    ``GRANSUSPENSION_NATIVE_JIT=0``."""
    probe = "import json; from gransuspension.fluid import JIT_OPTIONS as o; print(json.dumps(o))"
    out = {}
    for value in ("1", "0"):
        env = dict(os.environ, GRANSUSPENSION_NATIVE_JIT=value)
        run = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, env=env, timeout=120)
        assert run.returncode == 0, run.stderr
        out[value] = json.loads(run.stdout.strip().splitlines()[-1])["cffi_extra_compile_args"]
    import platform

    if platform.machine().lower() in ("x86_64", "amd64", "aarch64", "arm64"):
        assert "-march=native" in out["1"]
        assert sum(f.startswith("-DGRANSUSPENSION_HOST_") for f in out["1"]) == 1
    assert not any(f.startswith(("-march", "-DGRANSUSPENSION_HOST_")) for f in out["0"])
    assert [f for f in out["1"] if not f.startswith(("-march", "-DGRANSUSPENSION_HOST_"))] == out["0"]
