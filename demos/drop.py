# # A cloud of grains falling in a viscous fluid (immersed, 2D)
#
# MigFlow's drop scene (`examples/drop.py`, testcase `2d_drop_mono.py`) with
# its parameters: 3485 glass beads of radius 25 um (density 2450 kg/m^3) in a
# disk of radius 3.3 mm at solid fraction 0.2, released near the top of a
# closed 0.1 m x 2 m box of a viscous fluid (density 1030 kg/m^3, viscosity
# 0.585 Pa s); time step 0.01 s. The grains are much smaller than the cells
# (1.5 mm near the cloud): the fluid sees them through the porosity and the
# drag of Eq. 18-19. The cloud falls as one body, much faster than a single
# grain would (its settling velocity by Eq. 19 is about 4 um/s), because it
# drags its fluid along: the grains move with the fluid, a heavy blob of it.
#
# The box's walls are free slip (`Slip()`: no flow through them, no shear
# stress on them), as MigFlow's `set_wall_boundary` without a velocity: with
# no-slip walls the cloud falls 10 % slower at t = 1 s (measured), the walls'
# friction reaching it through the 2D fluid.
#
# One difference with MigFlow: the mesh here is fixed, refined along the
# cloud's path, where MigFlow re-meshes around the grains every 10 steps.
#
# Run it with `python demos/drop.py`; open `output/drop/grains.pvd` and
# `output/drop/fluid.bp` in ParaView.

import time
from pathlib import Path

import gmsh
import numpy as np

from gransuspension import Grains, GrainSolver
from gransuspension.fluid import FluidSolver, Slip, read_mesh
from gransuspension.meshes import drop_box
from gransuspension.simulation import Simulation

# MigFlow's parameters
RADIUS, RHO_P = 25e-6, 2450.0  # grain radius [m], density [kg/m^3]
RHO_F, ETA = 1030.0, 1.17 / 2  # fluid density [kg/m^3], viscosity [Pa s]
CLOUD_RADIUS, SOLID_FRACTION = 3.3e-3, 0.2
CENTRE = (0.0, 0.95)  # the cloud's centre [m] in the box [-0.05, 0.05] x [-1, 1]
GRAVITY = (0.0, -9.81)
# The smooth kernel's support radius [m]. The grains are 60 times smaller than
# the cells, so the default support (2.5 cells in 2D) would follow the mesh, not
# the cloud: the cloud's edge smoothed over more the coarser the cells. A
# length of the cloud's own scale makes the result converge under refinement
# (benchmarks/coupling_mesh.py --drop: 26.64 and 26.58 mm/s at t = 1 s on
# cells of 1.5 and 0.75 mm); on cells coarser than 1.5 mm it is raised to 2
# cells.
KERNEL_LENGTH = 3e-3


def cloud(radius=RADIUS, cloud_radius=CLOUD_RADIUS, fraction=SOLID_FRACTION, centre=CENTRE, seed=0):
    """Random positions in a disk at the given solid fraction, no two grains
    closer than 2.1 radii (MigFlow's rule); the seed fixes them. (N, 2) [m]."""
    rng = np.random.default_rng(seed)
    n = int(fraction * (cloud_radius / radius) ** 2)
    cell = 2.1 * radius
    grid: dict = {}
    out = []
    while len(out) < n:
        for p in rng.uniform(-cloud_radius, cloud_radius, (4 * n, 2)):
            if p @ p >= cloud_radius**2:
                continue
            key = (int(np.floor(p[0] / cell)), int(np.floor(p[1] / cell)))
            near = [q for i in (-1, 0, 1) for j in (-1, 0, 1) for q in grid.get((key[0] + i, key[1] + j), ())]
            if any((p - q) @ (p - q) <= cell**2 for q in near):
                continue
            grid.setdefault(key, []).append(p)
            out.append(p)
            if len(out) == n:
                break
    return np.asarray(out) + np.asarray(centre)


def build(mesh_path=None, seed=0, fine=0.0015, coarse=0.015, path_box=(-0.012, 0.012, 0.7, 1.0), solver="auto"):
    """The fluid (mesh from meshes/drop_box.py) and the grain solver."""
    gmsh.initialize()
    gmsh.option.setNumber("General.Terminal", 0)
    drop_box(fine=fine, coarse=coarse, path_box=path_box, path=mesh_path)
    mesh_data = read_mesh(gmsh)
    gmsh.finalize()
    fluid = FluidSolver(
        mesh_data, density=RHO_F, viscosity=ETA, gravity=GRAVITY,
        boundaries={"Bottom": Slip(), "Top": Slip(), "Lateral": Slip()},
        varying_porosity=True, interaction=True, solver=solver,
    )  # fmt: skip
    x = cloud(seed=seed)
    grains = Grains(dim=2)
    grains.add(x, np.full(len(x), RADIUS), density=RHO_P)
    # MigFlow's testcase resolves contacts to 0.1 r; frictionless grains. The
    # cloud's grains move with the fluid and rarely touch: sub-steps of a whole
    # radius of relative motion (the default is a quarter) cut the grain
    # solver's work by 3; the cloud's velocity is the same to 0.01 mm/s
    # (measured with a quarter, a half and a whole radius)
    solver = GrainSolver(grains, gravity=GRAVITY, tolerance=0.1 * RADIUS, max_displacement=1.0)
    return fluid, solver


def main(t_end=1.0, dt=1e-2, output="output/drop", seed=0, plot=True, verbose=True, **mesh):
    """Run the drop; returns (simulation, times [s], mean cloud velocity [m/s])."""
    out = Path(output)
    out.mkdir(parents=True, exist_ok=True)
    fluid, solver = build(out / "drop.msh", seed=seed, **mesh)
    steps = int(round(t_end / dt))
    sim = Simulation(solver, fluid, kernel_length=KERNEL_LENGTH, output=out, output_every=max(1, steps // 20),
                     progress_every=max(1, steps // 10) if verbose else 0)  # fmt: skip
    history = []
    start = time.perf_counter()
    sim.run(t_end, dt, callback=lambda s, info: history.append((s.time, s.grains.grains.u[:, 1].mean())))
    sim.close()
    t, v = np.array(history).T
    if verbose:
        print(f"{len(solver.grains.x)} grains, {steps} steps in {time.perf_counter() - start:.1f} s; "
              f"cloud velocity at t = {t[-1]:.2f} s: {v[-1] * 1e3:.2f} mm/s")  # fmt: skip
    np.savetxt(out / "cloud_velocity.csv", np.column_stack([t, v]), delimiter=",", header="t [s],mean v_y [m/s]")
    if plot:
        plot_cloud(sim, t, v, out / "drop.png")
    return sim, t, v


def plot_cloud(sim, t, v, path):
    """The cloud's mean velocity against time, and the grains at the end."""
    from matplotlib.figure import Figure

    x = sim.grains.grains.x
    fig = Figure(figsize=(9, 4))  # no pyplot: the backend is left to the user
    a, b = fig.subplots(1, 2)
    a.plot(t, -v * 1e3)
    a.set_xlabel("t [s]")
    a.set_ylabel("mean fall velocity [mm/s]")
    b.scatter(x[:, 0] * 1e3, x[:, 1] * 1e3, s=0.2)
    b.set_aspect("equal")
    b.set_xlabel("x [mm]")
    b.set_ylabel("y [mm]")
    b.set_title(f"t = {sim.time:.2f} s")
    fig.tight_layout()
    fig.savefig(path, dpi=130)


if __name__ == "__main__":
    from gransuspension.cli import add_options, demo_parser, main_kwargs

    parser = demo_parser("MigFlow's drop: a cloud of grains falling in a viscous fluid (2D).", "output/drop")
    add_options(parser, main, {"t_end": "simulated time [s]", "dt": "time step [s]",
                               "seed": "random seed of the cloud",
                               "fine": (float, "cell size along the cloud's path [m]"),
                               "coarse": (float, "cell size far from the path [m]")})  # fmt: skip
    main(**main_kwargs(parser.parse_args()))
