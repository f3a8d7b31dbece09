"""The porous benchmarks of benchmarks/accuracy.py: definitions and the
quantities measured from a run, shared by both codes' runners (numpy only: it
runs in .venv and in .venv-migflow).

"Porous block" (2D and 3D, both codes): Darcy-Brinkman flow through a fixed
bed of grains. A channel [0, L] x [0, H] (3D: x [0, H]), free-slip walls (no flow through them, no
shear), a uniform inflow U on the left, p = 0 on the right; in x in [x0, x1] a
bed of fixed disks of radius r across the height:

- "Porous block": a square lattice of spacing s, its rows at y = s/2 + j s so
  that the walls are lines of symmetry of the lattice: the bed is homogeneous
  up to the walls, of porosity phi = 1 - pi r^2 / s^2 (3D, "Porous block 3D":
  a cubic lattice of spheres, 1 - 4 pi r^3 / (3 s^3));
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
    "Porous block": dict(dim=2, steady=True, packing="lattice", spacing=SPACING, radius=RADIUS),
    "Porous block (random)": dict(dim=2, steady=True, packing="random", spacing=SPACING, radius=RADIUS),
    # 3D: a cubic lattice, spheres of d = 6 mm 10 mm apart (solid fraction 0.11, 1000 grains)
    "Porous block 3D": dict(dim=3, steady=True, packing="lattice", spacing=0.01, radius=0.003),
    "MMS porous 2D": dict(dim=2, steady=False),
    "MMS porous 3D": dict(dim=3, steady=False),
}


def walls(case: str) -> tuple[str, ...]:
    """The channel's free-slip sides (gransuspension.meshes.box's names)."""
    return ("bottom", "top") if CASES[case]["dim"] == 2 else ("bottom", "top", "front", "back")


def grain_volume(case: str) -> float:
    """One grain's volume [m^3] (2D: a disk's area [m^2], per metre of depth)."""
    c = CASES[case]
    return np.pi * c["radius"] ** 2 if c["dim"] == 2 else 4.0 / 3.0 * np.pi * c["radius"] ** 3


def positions(case: str, path, seed: int = 0):
    """Write the bed's grain centres (N, dim) [m] of ``case`` to ``path`` (.npy) and
    return them (.venv only: the random packing is gransuspension's)."""
    c = CASES[case]
    s, dim = c["spacing"], c["dim"]
    counts = [int(round((X1 - X0) / s))] + [int(round(H / s))] * (dim - 1)
    if c["packing"] == "lattice":
        idx = np.stack(np.meshgrid(*[np.arange(k) for k in counts], indexing="ij"), axis=-1).reshape(-1, dim)
        x = (idx + 0.5) * s
        x[:, 0] += X0
    else:
        from gransuspension.scenes.bed import bed_positions

        fraction = np.prod(counts) * grain_volume(case) / ((X1 - X0) * H ** (dim - 1))  # the lattice's
        y = bed_positions(H, X0, X1 - X0, 2 * c["radius"], fraction, seed)  # a vertical slab: swap the axes
        x = np.ascontiguousarray(y[:, ::-1])
    np.save(path, x)
    return x


def reference(case: str, x: np.ndarray) -> dict:
    """The model's values for the bed of centres ``x`` (N, dim) [m] (.venv only):
    ``{"dp/dx": [Pa/m] at the core's grain count, "F_bed": [N] (2D: N/m) at the bed's}``."""
    from gransuspension.scenes.bed import bed_pressure_gradient

    c = CASES[case]
    d, dim, section = 2 * c["radius"], c["dim"], H ** (c["dim"] - 1)
    in_core = (x[:, 0] > CORE[0]) & (x[:, 0] < CORE[1])
    _, core = bed_pressure_gradient(int(in_core.sum()), (CORE[1] - CORE[0]) * section, U, d, RHO, ETA, dim)
    _, bed = bed_pressure_gradient(len(x), (X1 - X0) * section, U, d, RHO, ETA, dim)
    return {"dp/dx": -core, "F_bed": bed * (X1 - X0) * section}


def measure(x: np.ndarray, p: np.ndarray, grain_forces: np.ndarray) -> dict:
    """The block's quantities from the nodal coordinates x (N, >=dim) [m], the
    nodal pressure p (N,) [Pa] and the fluid forces on the grains (M, dim) [N]
    (2D: N/m): dp/dx [Pa/m] in the core, F_bed and the pressure drop Delta p
    [Pa] from the inlet's mean to the outlet's (momentum: F_bed = Delta p times
    the channel's section, the walls free of shear)."""
    core = (x[:, 0] >= CORE[0]) & (x[:, 0] <= CORE[1])
    inlet, outlet = x[:, 0] <= 1e-9 * L, x[:, 0] >= (1 - 1e-9) * L
    return {
        "dp/dx": float(np.polyfit(x[core, 0], p[core], 1)[0]),
        "F_bed": float(np.sum(grain_forces[:, 0])),
        "Delta p": float(p[inlet].mean() - p[outlet].mean()),
    }


def mesh(h: float, path, dim: int = 2) -> None:
    """The channel's gmsh mesh of size ``h`` [m] written to ``path`` (physical
    groups left, right, bottom, top (3D: front, back; the section H x H):
    gransuspension.meshes.box; .venv only)."""
    from gransuspension import meshes

    meshes.box(h, dim, (L, H, H), path=path)
