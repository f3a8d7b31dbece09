"""The demos are the user's documentation: run them small, check their physics."""

import runpy
from pathlib import Path

import numpy as np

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
