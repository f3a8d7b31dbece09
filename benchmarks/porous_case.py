"""The porous benchmarks of benchmarks/accuracy.py: definitions and the
quantities measured from a run, shared by both codes' runners (numpy only: it
runs in .venv and in .venv-migflow).

"Porous block" (2D, both codes): Darcy-Brinkman flow through a fixed bed of
grains. A channel [0, L] x [0, H], free-slip walls (no flow through them, no
shear), a uniform inflow U on the left, p = 0 on the right; in x in [x0, x1] a
bed of fixed disks of radius r across the height:

- "Porous block": a square lattice of spacing s, its rows at y = s/2 + j s so
  that the walls are lines of symmetry of the lattice: the bed is homogeneous
  up to the walls, of porosity phi = 1 - pi r^2 / s^2;
- "Porous block (random)": the same number of disks placed at random without
  overlap (random sequential addition, seeded:
  :func:`gransuspension.scenes.bed.bed_positions`), the walls and the bed's
  ends excluding their centres within r.

Far from the bed's ends the flow is uniform (superficial velocity U,
interstitial U / phi) and the model (the paper's Eq. 18-21, both codes) fixes
the rest (:func:`gransuspension.scenes.bed.bed_pressure_gradient`):

- each grain's drag gamma(phi, U / phi) U / phi (Eq. 19, gamma per metre of
  depth), so the fluid's momentum balance phi dp/dx = -n gamma U / phi gives
  ``dp/dx = -n gamma U / phi^2`` [Pa/m], n the grains per m^2; measured as the
  slope of the least-squares line through the nodal pressures in the middle
  half of the bed, against the balance at that core's own grain count (a
  random bed's core is not its mean);
- the force on the whole bed, drag plus -V grad p on each grain, is
  ``F_bed = N gamma U / phi^2`` [N/m] at the bed's porosity; measured as the
  sum of the fluid forces on the grains. The bed's ends, smoothed over a
  kernel length or a cell, move it (first order in that length).

Both codes read the same grain centres (a .npy file :func:`positions` writes)
and the same .msh, start from rest and step with dt until the largest nodal
velocity change of a step is below 1e-10 of the largest velocity. The error
as the mesh is refined measures how the coupling turns grains into porosity
and drag: with cells wider than the grains both codes see a nearly uniform
bed; with cells about the grain size, a porosity from the exact overlap of
each disk with each cell (MigFlow's) turns lumpy; a smooth kernel spread over
several cells (ours, :mod:`gransuspension.kernels`) does not.

"MMS porous" (2D and 3D, ours only): the manufactured solution of
tests/fluid_mms.py, porosity phi(x, t) varying in space and time; L2 errors of
the velocity and the pressure relative to the exact fields' L2 norms.
MigFlow has no body-force hook for the manufactured source, and a porosity
written into its nodal field without grains does not enter as the model's:
measured on the Brinkman channel of tests/test_fluid.py (phi = 0.6, its
``volume_drag`` set to the drag coefficient), its interior flow rate came out
0.60 of the inflow's and dp/dx -0.36 G v_c against the model's -G v_c / phi;
at phi = 1 it matched the analytic profile (0.6 %).
"""

from __future__ import annotations

import numpy as np

#: the bed's fluid [kg/m^3], [Pa s], inflow [m/s]: grain Reynolds number
#: rho U d / (phi eta) = 0.42, so the drag is mostly viscous and the flow steady
RHO, ETA, U = 1000.0, 0.01, 1e-3
#: the channel [m], the bed's ends [m], the lattice's spacing and the grains' radius [m]
L, H, X0, X1, SPACING, RADIUS = 0.3, 0.1, 0.1, 0.2, 0.005, 0.0015
GRAIN_DENSITY = 2500.0  # [kg/m^3]; the grains are fixed (infinite mass for the fluid's Patankar step)
#: the bed's core, where dp/dx is measured: its middle half [m]
CORE = (X0 + 0.25 * (X1 - X0), X1 - 0.25 * (X1 - X0))

CASES = {
    "Porous block": dict(dim=2, steady=True, packing="lattice"),
    "Porous block (random)": dict(dim=2, steady=True, packing="random"),
    "MMS porous 2D": dict(dim=2, steady=False),
    "MMS porous 3D": dict(dim=3, steady=False),
}


def positions(case: str, path, seed: int = 0):
    """Write the bed's grain centres (N, 2) [m] of ``case`` to ``path`` (.npy) and
    return them (.venv only: the random packing is gransuspension's)."""
    nx, ny = int(round((X1 - X0) / SPACING)), int(round(H / SPACING))
    if CASES[case]["packing"] == "lattice":
        i, j = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
        x = np.column_stack([X0 + (i.ravel() + 0.5) * SPACING, (j.ravel() + 0.5) * SPACING])
    else:
        from gransuspension.scenes.bed import bed_positions

        fraction = nx * ny * np.pi * RADIUS**2 / ((X1 - X0) * H)  # the lattice's
        y = bed_positions(H, X0, X1 - X0, 2 * RADIUS, fraction, seed)  # a vertical slab: swap the axes
        x = np.ascontiguousarray(y[:, ::-1])
    np.save(path, x)
    return x


def reference(x: np.ndarray) -> dict:
    """The model's values for the bed of centres ``x`` (N, 2) [m] (.venv only):
    ``{"dp/dx": [Pa/m] at the core's grain count, "F_bed": [N/m] at the bed's}``."""
    from gransuspension.scenes.bed import bed_pressure_gradient

    d = 2 * RADIUS
    in_core = (x[:, 0] > CORE[0]) & (x[:, 0] < CORE[1])
    _, core = bed_pressure_gradient(int(in_core.sum()), (CORE[1] - CORE[0]) * H, U, d, RHO, ETA)
    _, bed = bed_pressure_gradient(len(x), (X1 - X0) * H, U, d, RHO, ETA)
    return {"dp/dx": -core, "F_bed": bed * (X1 - X0) * H}


def measure(x: np.ndarray, p: np.ndarray, grain_forces: np.ndarray) -> dict:
    """The block's quantities from the nodal coordinates x (N, >=2) [m], the
    nodal pressure p (N,) [Pa] and the fluid forces on the grains (M, 2) [N/m]:
    dp/dx [Pa/m] in the core, F_bed [N/m] and the pressure drop Delta p [Pa]
    from the inlet's mean to the outlet's (momentum: F_bed = H Delta p, the
    walls free of shear)."""
    core = (x[:, 0] >= CORE[0]) & (x[:, 0] <= CORE[1])
    inlet, outlet = x[:, 0] <= 1e-9 * L, x[:, 0] >= (1 - 1e-9) * L
    return {"dp/dx": float(np.polyfit(x[core, 0], p[core], 1)[0]), "F_bed": float(np.sum(grain_forces[:, 0])),
            "Delta p": float(p[inlet].mean() - p[outlet].mean())}


def mesh(h: float, path) -> None:
    """The channel's gmsh mesh of size ``h`` [m] written to ``path`` (physical
    groups left, right, bottom, top: gransuspension.meshes.box; .venv only)."""
    from gransuspension import meshes

    meshes.box(h, 2, (L, H), path=path)
