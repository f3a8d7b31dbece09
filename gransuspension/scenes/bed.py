r"""A fixed bed of grains flushed by fluid: the pressure drop against the drag law (Eq. 19).

One job: the permeability check of the coupling. Fluid enters a 2D box at
the bottom with the superficial velocity ``velocity`` (slip side walls, an
outlet at the top) and crosses a slab of fixed disks placed at random
(random sequential addition, no overlap) to a given solid fraction. In the
steady plug flow the momentum balance of Eq. 21 is

.. math:: \phi\,\frac{dp}{dy} = -n\,\gamma(U, \phi)\,U,\qquad U = v/\phi,

with n the grains per unit area, so the pressure gradient in the bed and the
drop across it follow from Eq. 19 at the bed's porosity. :func:`flushed_bed`
runs it and returns a :class:`BedRun` with both, measured and expected; the
gradient is measured in the bed's core (its middle half, a kernel length and
more from its ends, where the kernel smooths the porosity) and compared with
the balance at the core's own porosity (a random bed's core is not its mean).
One MPI rank (the measurements read this rank's nodes).
"""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np

__all__ = ["BedRun", "bed_pressure_gradient", "bed_positions", "flushed_bed"]


@dataclasses.dataclass(frozen=True)
class BedRun:
    """What :func:`flushed_bed` measured (SI units; 2D: per metre of depth).

    Attributes
    ----------
    n_grains, porosity, core_porosity
        the bed's grains, its porosity and that of its core (-).
    reynolds
        the grain Reynolds number rho U d / eta of the interstitial velocity U = v / phi (-).
    pressure_drop, pressure_drop_eq19
        the dynamic pressure at the inlet minus the outlet's [Pa], and Eq. 19's.
    gradient, gradient_eq19
        -dp/dy in the bed's core [Pa/m] (least squares over its nodes), and Eq. 19's at the core's porosity.
    history
        the pressure drop after each step [Pa] (steadiness).
    clamped, min_porosity, vertices
        the coupling's clamped nodes and unclamped lowest porosity of the last step; the mesh's vertices.
    """

    n_grains: int
    reynolds: float
    porosity: float
    core_porosity: float
    pressure_drop: float
    pressure_drop_eq19: float
    gradient: float
    gradient_eq19: float
    history: tuple
    clamped: int
    min_porosity: float
    vertices: int


def bed_positions(width, bottom, height, diameter, solid_fraction, seed=0) -> np.ndarray:
    """(N, 2) centres [m] of disks of ``diameter`` [m] placed at random without overlap in the slab
    [0, width] x [bottom, bottom + height] [m] to the area fraction ``solid_fraction`` (< 0.5: random
    sequential addition jams near 0.547)."""
    from gransuspension.validation import number

    number("solid_fraction", solid_fraction, 0, 0.5, lo_open=True)
    rng = np.random.default_rng(seed)
    n = int(round(solid_fraction * width * height / (np.pi * diameter**2 / 4)))
    r = diameter / 2
    x = np.empty((0, 2))
    while x.shape[0] < n:
        for p in rng.uniform([r, bottom + r], [width - r, bottom + height - r], (256, 2)):
            if x.shape[0] < n and (x.shape[0] == 0 or np.min(np.sum((x - p) ** 2, axis=1)) >= diameter**2):
                x = np.vstack([x, p])
    return x


def bed_pressure_gradient(n, size, velocity, diameter, density, viscosity, dim: int = 2) -> tuple[float, float]:
    """(porosity (-), -dp/dy [Pa/m]) of a homogeneous bed of ``n`` fixed disks (``dim`` 3:
    spheres) of ``diameter`` [m] in ``size`` [m^2] (3D: [m^3]) crossed at the superficial
    ``velocity`` [m/s] by a fluid of ``density`` [kg/m^3] and ``viscosity`` [Pa s]: Eq. 19 in
    plug flow (module docstring)."""
    from gransuspension.drag_law import drag_coefficient
    from gransuspension.grains.state import grain_volume

    phi = 1.0 - n * grain_volume(dim, 0.5 * diameter) / size
    U = velocity / phi
    gamma = drag_coefficient(np.array([diameter]), np.array([U]), np.array([phi]), density, viscosity, dim)[0]
    return float(phi), float(n / size * gamma * U / phi)


def flushed_bed(cell_size, *, width=0.02, height=0.08, bed_bottom=0.025, bed_height=0.03, diameter=1e-3,
                solid_fraction=0.42, velocity=1e-3, density=1000.0, viscosity=1e-2, steps=60, dt=0.01, seed=0,
                **coupling) -> BedRun:  # fmt: skip
    """Run the flushed bed (module docstring) on cells of ``cell_size`` [m] for ``steps`` steps of
    ``dt`` [s] (steady within round-off after a few: plug flow); ``coupling``: the
    :class:`~gransuspension.simulation.Simulation`'s coupling options (``kernel``, ``self_induced``...).
    Box ``width`` x ``height`` [m], the bed from ``bed_bottom`` over ``bed_height`` [m], disks of
    ``diameter`` [m] (2500 kg/m^3, fixed) at ``solid_fraction``, fluid entering at ``velocity`` [m/s]
    of ``density`` [kg/m^3] and ``viscosity`` [Pa s]."""
    from gransuspension import Boundaries, Grains, GrainSolver
    from gransuspension.fluid import Outlet, Slip, VelocityInlet
    from gransuspension.scenes.boxes import fluid_box
    from gransuspension.simulation import Simulation

    x = bed_positions(width, bed_bottom, bed_height, diameter, solid_fraction, seed)
    sides = {"bottom": VelocityInlet((0.0, velocity)), "top": Outlet(), "left": Slip(), "right": Slip()}
    fluid = fluid_box([width, height], cell_size, density=density, viscosity=viscosity, sides=sides)
    grains = Grains(2)
    grains.add(x, np.full(x.shape[0], diameter / 2), density=2500.0, fixed=True)
    walls = Boundaries(2)
    walls.add_box((0.0, 0.0), (width, height))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the cell kernel's warning about cells smaller than the grains
        sim = Simulation(GrainSolver(grains, walls, tolerance=1e-8), fluid, **coupling)
    y = fluid.Q.tabulate_dof_coordinates()[:, 1]
    inlet, outlet = np.isclose(y, 0.0), np.isclose(y, height)
    lo, hi = bed_bottom + bed_height / 4, bed_bottom + 3 * bed_height / 4
    core = (y > lo) & (y < hi)
    history = []
    for _ in range(steps):
        sim.step(dt)
        p = fluid.pressure_dynamic
        history.append(float(p[inlet].mean() - p[outlet].mean()))
    phi, gradient = bed_pressure_gradient(x.shape[0], width * bed_height, velocity, diameter, density, viscosity)
    n_core = int(np.count_nonzero((x[:, 1] > lo) & (x[:, 1] < hi)))
    phi_core, core_gradient = bed_pressure_gradient(n_core, width * (hi - lo), velocity, diameter, density, viscosity)
    info = sim.coupling.last_info
    return BedRun(
        n_grains=int(x.shape[0]), reynolds=float(density * velocity / phi * diameter / viscosity),
        porosity=float(phi), core_porosity=float(phi_core),
        pressure_drop=history[-1], pressure_drop_eq19=float(gradient * bed_height),
        gradient=-float(np.polyfit(y[core], p[core], 1)[0]), gradient_eq19=float(core_gradient),
        history=tuple(history), clamped=int(info.clamped), min_porosity=float(info.min_porosity),
        vertices=int(fluid.mesh.geometry.index_map().size_global),
    )  # fmt: skip
