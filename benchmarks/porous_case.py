"""The porous benchmarks of benchmarks/accuracy.py: definitions and the
quantities measured from a run, shared by both codes' runners (numpy only: it
runs in .venv and in .venv-migflow).

"Porous block" (2D, both codes): Darcy-Brinkman flow through a fixed bed of
grains. A channel [0, L] x [0, H], free-slip walls (no flow through them, no
shear), a uniform inflow U on the left, p = 0 on the right; in x in [x0, x1] a
square lattice of fixed disks of radius r and spacing s spanning the height,
its rows at y = s/2 + j s so that the walls are lines of symmetry of the
lattice: the bed is homogeneous up to the walls, of porosity
phi = 1 - pi r^2 / s^2 and n = 1 / s^2 grains per m^2. Far from the bed's ends
the flow is uniform (superficial velocity U, interstitial U / phi) and the
model (the paper's Eq. 18-21, both codes) fixes the rest:

- each grain's drag gamma(phi, U / phi) U / phi (Eq. 19, gamma per metre of
  depth), so the fluid's momentum balance phi dp/dx = -n gamma U / phi gives
  ``dp/dx = -n gamma U / phi^2`` [Pa/m];
- the force on the whole bed, drag plus -V grad p on each grain, is
  ``F_bed = N gamma U / phi^2 = -dp/dx (x1 - x0) H`` [N/m].

Measured: dp/dx as the slope of the least-squares line through the nodal
pressures in the middle half of the bed, and F_bed as the sum of the fluid
forces on the grains. Both codes start from rest and step with dt until the
largest nodal velocity change of a step is below 1e-10 of the largest velocity.
The error as the mesh is refined measures how the coupling turns grains into
porosity and drag: with cells wider than the grains both codes see a nearly
uniform bed; with cells about the grain size, a porosity from the exact overlap
of each disk with each cell (MigFlow's) turns lumpy; a smooth kernel spread
over several cells (ours, :mod:`gransuspension.kernels`) does not.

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

CASES = {
    "Porous block": dict(dim=2, steady=True, reference_of=("dp/dx", "F_bed")),
    "MMS porous 2D": dict(dim=2, steady=False),
    "MMS porous 3D": dict(dim=3, steady=False),
}


def lattice() -> np.ndarray:
    """The bed's grain centres (N, 2) [m]."""
    nx, ny = int(round((X1 - X0) / SPACING)), int(round(H / SPACING))
    i, j = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    return np.column_stack([X0 + (i.ravel() + 0.5) * SPACING, (j.ravel() + 0.5) * SPACING])


def porosity() -> float:
    """The bed's porosity phi = 1 - pi r^2 / s^2 (-)."""
    return 1.0 - np.pi * RADIUS**2 / SPACING**2


def reference(gamma) -> dict:
    """The model's values for the homogeneous bed, from ``gamma(d, slip, phi)``,
    the drag law's coefficient [kg/(s m)] (gransuspension.drag_law in .venv):
    ``{"dp/dx": [Pa/m], "F_bed": [N/m]}``."""
    phi = porosity()
    g = float(np.asarray(gamma(2 * RADIUS, U / phi, phi)).reshape(-1)[0])
    dpdx = -g * U / (phi**2 * SPACING**2)
    return {"dp/dx": dpdx, "F_bed": -dpdx * (X1 - X0) * H}


def measure(x: np.ndarray, p: np.ndarray, grain_forces: np.ndarray) -> dict:
    """The block's quantities from the nodal coordinates x (N, >=2) [m], the
    nodal pressure p (N,) [Pa] and the fluid forces on the grains (M, 2) [N/m]:
    dp/dx [Pa/m], F_bed [N/m] and the pressure drop Delta p [Pa] from the inlet's
    mean to the outlet's (momentum: F_bed = H Delta p, the walls free of shear)."""
    a, b = X0 + 0.25 * (X1 - X0), X1 - 0.25 * (X1 - X0)
    mid = (x[:, 0] >= a) & (x[:, 0] <= b)
    inlet, outlet = x[:, 0] <= 1e-9 * L, x[:, 0] >= (1 - 1e-9) * L
    return {"dp/dx": float(np.polyfit(x[mid, 0], p[mid], 1)[0]), "F_bed": float(np.sum(grain_forces[:, 0])),
            "Delta p": float(p[inlet].mean() - p[outlet].mean())}


def mesh(h: float, path) -> None:
    """The channel's gmsh mesh of size ``h`` [m] written to ``path`` (physical
    groups left, right, bottom, top: gransuspension.meshes.box; .venv only)."""
    from gransuspension import meshes

    meshes.box(h, 2, (L, H), path=path)
