# # Grains settling to a bed in a closed box of fluid (immersed, 2D)
#
# A loose suspension of glass beads (radius 0.5 mm, density 2500 kg/m^3)
# fills the upper half of a closed 4 cm x 6 cm box of a viscous liquid
# (density 1000 kg/m^3, viscosity 0.01 Pa s). The grains settle, hindered by
# the fluid they push up (the return flow), and pile into a bed on the floor;
# the fluid comes to rest. Contacts are frictional (0.3) and solved by NSCD
# with walls of the box as boundaries; the fluid's cells (4 mm) hold several
# grains each (the coupling's smooth kernel spreads each grain over about two
# cells around it; it would take cells smaller than the grains as well).
#
# What to look at: the mean grain height against time (settling, then rest),
# the bed's porosity, and in ParaView `grains.pvd` with `fluid.bp`.
#
# Run it with `python demos/sedimentation.py`.

from pathlib import Path

import numpy as np

from gransuspension import Boundaries, Grains, GrainSolver
from gransuspension.scenes import fluid_box
from gransuspension.simulation import Simulation

GRAVITY = (0.0, -9.81)


def build(n_grains=300, radius=5e-4, width=0.04, height=0.06, cell=0.004, seed=1):
    """The fluid box, the grains on a jittered lattice in the upper half, and
    the grain solver with the box's walls."""
    fluid = fluid_box([width, height], cell, density=1000.0, viscosity=0.01, gravity=GRAVITY)
    rng = np.random.default_rng(seed)
    spacing = 3.0 * radius
    per_row = int((width - 2 * spacing) / spacing)
    i, j = np.divmod(np.arange(n_grains), per_row)
    x = np.column_stack([spacing * (1 + j), height - spacing * (1 + i)])
    if x[:, 1].min() < 0.4 * height:
        raise ValueError(f"n_grains={n_grains} does not fit in the upper part of the box")
    x += rng.uniform(-0.25, 0.25, x.shape) * radius
    grains = Grains(dim=2)
    grains.add(x, rng.uniform(0.9, 1.1, n_grains) * radius, density=2500.0)
    walls = Boundaries(dim=2)
    walls.add_box((0.0, 0.0), (width, height), friction=0.3)
    solver = GrainSolver(grains, walls, gravity=GRAVITY, friction=0.3, tolerance=1e-3 * radius)
    return fluid, solver


def main(t_end=2.0, dt=2e-3, output="output/sedimentation", plot=True, verbose=True, **scene):
    """Run the scene; returns (simulation, times [s], mean grain height [m])."""
    out = Path(output)
    fluid, solver = build(**scene)
    steps = int(round(t_end / dt))
    sim = Simulation(solver, fluid, output=out, output_every=max(1, steps // 20),
                     progress_every=max(1, steps // 10) if verbose else 0)  # fmt: skip
    history = []
    sim.run(t_end, dt, callback=lambda s, info: history.append((s.time, s.grains.grains.x[:, 1].mean())))
    sim.close()
    t, y = np.array(history).T
    g = solver.grains
    if verbose:
        speed = np.linalg.norm(g.u, axis=1).max()
        print(f"mean grain height {y[0] * 1e3:.1f} -> {y[-1] * 1e3:.1f} mm; largest grain speed at the end "
              f"{speed * 1e3:.2f} mm/s; smallest porosity {sim.coupling.last_info.min_porosity:.3f}")  # fmt: skip
    if plot:
        from matplotlib.figure import Figure

        fig = Figure(figsize=(8, 4))  # no pyplot: the backend is left to the user
        a, b = fig.subplots(1, 2)
        a.plot(t, y * 1e3)
        a.set_xlabel("t [s]")
        a.set_ylabel("mean grain height [mm]")
        b.scatter(g.x[:, 0] * 1e3, g.x[:, 1] * 1e3, s=2)
        b.set_aspect("equal")
        b.set_xlabel("x [mm]")
        b.set_ylabel("y [mm]")
        b.set_title(f"t = {sim.time:.2f} s")
        fig.tight_layout()
        fig.savefig(out / "sedimentation.png", dpi=130)
    return sim, t, y


if __name__ == "__main__":
    from gransuspension.cli import add_options, demo_parser, main_kwargs

    parser = demo_parser("Grains settling to a bed in a closed box of fluid (2D).", "output/sedimentation")
    add_options(parser, main, {"t_end": "simulated time [s]", "dt": "time step [s]",
                               "n_grains": (int, "number of grains"), "cell": (float, "fluid cell size [m]"),
                               "seed": (int, "random seed of the packing")})  # fmt: skip
    main(**main_kwargs(parser.parse_args()))
