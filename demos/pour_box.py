# # Pouring grains into a hopper (dry)
#
# Glass beads (radius 3 mm +- 5 %, density 2500 kg/m^3, friction 0.3) are
# poured into a small 2D hopper meshed with gmsh and settle to rest under
# gravity. The grains are solved by Nonsmooth Contact Dynamics; no fluid is
# built for a dry scene. The run writes a ParaView time series and a PNG of
# the final contact network, coloured and sized by force (the paper's Fig. 4).
#
# Run it with `make demo` or `python demos/pour_box.py`; open
# `output/pour_box/grains.pvd` and `contacts.pvd` in ParaView (Glyph filter,
# sphere source, scale by `radius`).

from pathlib import Path

import gmsh
import numpy as np

from gransuspension import Boundaries, GrainSolver, Grains
from gransuspension.meshes.hopper import hopper_2d
from gransuspension.simulation import Simulation


def main(n_grains=800, t_end=1.5, dt=1e-3, tolerance=1e-6, output="output/pour_box", seed=1, plot=True, verbose=True):
    """Run the scene; returns the solver (its grains and boundaries)."""
    out = Path(output)
    out.mkdir(parents=True, exist_ok=True)

    # ## The hopper
    # The walls come from the gmsh model's physical group "walls": segments and
    # their vertices, of infinite mass, with their own friction coefficient.
    width, height = 0.15, 0.4
    gmsh.initialize()
    gmsh.option.setNumber("General.Terminal", 0)
    hopper_2d(width=width, height=height, outlet=0.03, angle=30.0, mesh_size=0.02)
    gmsh.write(str(out / "hopper.msh"))
    walls = Boundaries(dim=2)
    walls.add_gmsh("walls", friction=0.3)  # from the live gmsh model
    gmsh.finalize()

    # ## The grains
    # A loose random lattice above the funnel; the seed fixes the packing.
    rng = np.random.default_rng(seed)
    r = 3e-3
    spacing = 2.2 * r
    per_row = int((width - 2 * spacing) / spacing)
    rows = -(-n_grains // per_row)
    i, j = np.divmod(np.arange(n_grains), per_row)
    x = np.column_stack([-0.5 * width + spacing * (1 + j), 0.06 + spacing * (0.5 + i)])
    x += rng.uniform(-0.1, 0.1, x.shape) * r
    if x[:, 1].max() + r > height:
        raise ValueError(f"n_grains={n_grains} does not fit in the hopper ({rows} rows of {per_row})")
    grains = Grains(dim=2)
    grains.add(x, rng.uniform(0.95, 1.05, n_grains) * r, density=2500.0)

    # ## The solver
    # Grain-grain friction 0.3 and the paper's geometric tolerance zeta = 1e-6 m
    # (Eq. 15). Overlapping grains are not pushed apart (the solver's default
    # overlap_recovery=0): pushing them out would leave a velocity ~ zeta/dt
    # in the grains and keep the pile jittering.
    solver = GrainSolver(grains, walls, gravity=(0.0, -9.81), friction=0.3, tolerance=tolerance)

    # ## The run
    # The driver steps the grains (a dry scene builds no fluid), writes the
    # ParaView series 40 times and prints a progress line 10 times.
    n_steps = int(round(t_end / dt))
    sim = Simulation(solver, output=out, output_every=max(1, n_steps // 40),
                     progress_every=max(1, n_steps // 10) if verbose else 0)  # fmt: skip
    energy = []

    def record(sim, info):
        energy.append((sim.time, grains.kinetic_energy()))
        if not info.grains.converged and verbose:
            print(f"warning: step {info.step} did not converge: {info.grains}")

    sim.run(t_end, dt, callback=record)
    solver.energy = np.array(energy)

    # ## Static check
    # At rest, the walls carry the whole weight of the grains.
    weight = grains.m.sum() * 9.81
    wall_force = walls.force("walls")
    if verbose:
        print(f"weight {weight:.4f} N/m, vertical force on the walls {-wall_force[1]:.4f} N/m")

    if plot:
        plot_network(solver, out / "contact_network.png")
        if verbose:
            print(f"wrote {out / 'contact_network.png'} and the ParaView series in {out}/")
    return solver


def plot_network(solver, path):
    """The grains and their contact network, line width and colour by force."""
    from matplotlib.collections import LineCollection, PatchCollection
    from matplotlib.figure import Figure
    from matplotlib.patches import Circle

    g = solver.grains
    a, b, f = solver.contact_forces()
    norm = np.linalg.norm(f, axis=1)
    fig = Figure(figsize=(5, 8))  # no pyplot: the backend is left to the user
    ax = fig.subplots()
    disks = [Circle(p, r) for p, r in zip(g.x, g.r)]
    ax.add_collection(PatchCollection(disks, facecolor="0.9", edgecolor="0.6", lw=0.3))
    if len(a):
        scale = norm / norm.max()
        segs = np.stack([g.x[a], g.x[b]], axis=1)
        lc = LineCollection(segs, linewidths=0.3 + 3 * scale, cmap="Reds", array=norm)
        ax.add_collection(lc)
        fig.colorbar(lc, ax=ax, label="contact force [N/m]", shrink=0.6)
    bd = solver.boundaries
    seg = bd.entity_nodes[bd.entity_kind == 2][:, :2]
    ax.add_collection(LineCollection(bd.points[seg], colors="k", linewidths=1.5))
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.set_title(f"contact network at t = {solver.time:.2f} s")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    fig.savefig(path, dpi=150, bbox_inches="tight")


if __name__ == "__main__":
    from gransuspension.cli import add_options, demo_parser, main_kwargs

    parser = demo_parser("Pour grains into a 2D hopper and let them settle (dry).", "output/pour_box")
    add_options(parser, main, {"n_grains": "number of grains", "t_end": "simulated time [s]",
                               "dt": "time step [s]", "tolerance": "contact tolerance zeta [m]",
                               "seed": "random seed of the packing"})  # fmt: skip
    main(**main_kwargs(parser.parse_args()))
