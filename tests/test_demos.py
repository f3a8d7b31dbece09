"""The demos are the user's documentation: run them small, check their physics."""

import runpy
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

DEMOS = Path(__file__).resolve().parent.parent / "demos"


def test_pour_box_comes_to_rest_with_the_walls_carrying_the_weight(tmp_path):
    demo = runpy.run_path(str(DEMOS / "pour_box.py"))
    solver = demo["main"](n_grains=300, t_end=1.5, output=tmp_path, verbose=False)
    g = solver.grains
    weight = g.m.sum() * 9.81
    force = solver.boundaries.force("walls")
    # static equilibrium: the walls carry the weight (the residual jitter of
    # the settled pile, measured 0.01 % on 400 grains, is what remains)
    assert abs(-force[1] - weight) < 0.01 * weight
    assert abs(force[0]) < 0.03 * weight
    # at rest: mean speed below 1 mm/s
    assert np.sqrt(2 * g.kinetic_energy() / g.m.sum()) < 1e-3
    # outputs ParaView opens and the plot
    for name in ("grains.pvd", "contacts.pvd", "contact_network.png", "hopper.msh"):
        assert (tmp_path / name).stat().st_size > 0
    import re

    entries = re.findall(r'timestep="([^"]+)" part="0" file="([^"]+)"', (tmp_path / "grains.pvd").read_text())
    assert float(entries[-1][0]) == np.float64(1.5).round(9)
    assert all((tmp_path / f).stat().st_size > 0 for _, f in entries)


def test_drop_cloud_falls_faster_than_its_grains(tmp_path):
    """MigFlow's drop scene, 0.2 s: the cloud falls as a body, a heavy blob of
    fluid, thousands of times faster than one of its grains alone (Eq. 18-19:
    ~4 um/s here; the cloud: ~22 mm/s at 0.2 s), and the fluid's porosity field
    holds exactly the grains' volume."""
    demo = runpy.run_path(str(DEMOS / "drop.py"))
    sim, t, v = demo["main"](t_end=0.2, output=tmp_path, verbose=False)
    g = sim.grains.grains
    from scipy.optimize import brentq

    from gransuspension.coupling import drag_coefficient

    d, rho_f, eta = 2 * demo["RADIUS"], demo["RHO_F"], demo["ETA"]
    weight = (demo["RHO_P"] - rho_f) * np.pi * d**2 / 4 * 9.81
    single = brentq(lambda u: drag_coefficient(np.array([d]), np.array([u]), np.array([1.0]), rho_f, eta, 2)[0] * u
                    - weight, 1e-12, 1.0)  # fmt: skip
    assert -v[-1] > 1000 * single
    assert np.all(np.diff(-v) > 0)  # accelerating from rest
    assert sim.coupling.solid_volume() == pytest.approx(g.volume.sum(), rel=1e-12)
    for name in ("grains.pvd", "fluid.bp", "drop.png", "cloud_velocity.csv"):
        assert (tmp_path / name).exists()


def test_sedimentation_bed_carries_the_buoyant_weight(tmp_path):
    """Grains settled in a closed box of fluid: at rest, the walls carry their
    weight less the buoyancy, (rho_p - rho_f) V g, to 2 %."""
    demo = runpy.run_path(str(DEMOS / "sedimentation.py"))
    # the last grains reach the bed at ~2.0 s with the cell kernel, ~2.3 s with
    # the smooth one (default: porosity averaged over ~2 cells, not 1)
    sim, t, y = demo["main"](t_end=2.5, n_grains=100, output=tmp_path, verbose=False)
    g = sim.grains.grains
    assert np.linalg.norm(g.u, axis=1).max() < 1e-3  # at rest
    bd = sim.grains.boundaries
    load = -sum(bd.force(name)[1] for name in bd.names)
    buoyant = (2500.0 - 1000.0) * g.volume.sum() * 9.81
    assert load == pytest.approx(buoyant, rel=0.02)
    assert (tmp_path / "sedimentation.png").stat().st_size > 0


def test_every_demo_answers_help_without_running(tmp_path):
    """``--help`` prints the options (the run's sizes among them) and runs nothing."""
    demos = sorted(DEMOS.glob("*.py"))
    assert len(demos) == 7
    procs = {d.name: subprocess.Popen([sys.executable, str(d), "--help"], cwd=tmp_path, text=True,
                                      stdout=subprocess.PIPE, stderr=subprocess.PIPE) for d in demos}  # fmt: skip
    for name, proc in procs.items():
        out, err = proc.communicate(timeout=120)
        assert proc.returncode == 0, (name, err)
        assert out.startswith("usage:") and "--output" in out and "--no-plot" in out, (name, out)
        assert "--t-end" in out or "--t-flow" in out, (name, out)  # the run's length
    assert list(tmp_path.iterdir()) == []  # nothing written: no run


def test_pour_box_from_its_command_line(tmp_path):
    """The options reach ``main``: 40 grains for 0.05 s, no figure."""
    proc = subprocess.run([sys.executable, str(DEMOS / "pour_box.py"), "--n-grains", "40", "--t-end", "0.05",
                           "--output", str(tmp_path), "--quiet", "--no-plot"],
                          capture_output=True, text=True, timeout=300)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == ""  # --quiet
    assert b'NumberOfPoints="40"' in (tmp_path / "grains_000050.vtu").read_bytes()  # 40 grains, 50 steps of 1 ms
    assert not (tmp_path / "contact_network.png").exists()  # --no-plot
