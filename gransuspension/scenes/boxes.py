"""A closed box of fluid: the simplest scene a coupled run starts from."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from mpi4py import MPI

from gransuspension import meshes as _meshes

__all__ = ["box_walls", "fluid_box"]


def box_walls(dim: int) -> list[str]:
    """Physical names of the sides of :func:`gransuspension.meshes.box`."""
    return ["left", "right", "bottom", "top"] + (["front", "back"] if dim == 3 else [])


def fluid_box(
    lengths: Sequence[float],
    cell_size: float,
    *,
    density: float,
    viscosity: float,
    gravity: Sequence[float] | None = None,
    comm: MPI.Comm = MPI.COMM_WORLD,
    structured: bool = False,
    size=None,
    sides: dict | None = None,
    **fluid_options,
):
    """A closed box [0, Lx] x [0, Ly] (x [0, Lz]) of fluid with no-slip walls,
    ready for coupling (varying porosity, interaction terms, DG1 fields).

    Parameters
    ----------
    lengths
        box sides [m], 2 (2D) or 3 (3D) values.
    cell_size
        mesh size [m] (the smooth kernel, the coupling's default,
        takes any; the cell kernel needs cells several grain diameters wide).
    density
        fluid density [kg/m^3]; viscosity: dynamic viscosity [Pa s].
    gravity
        g [m/s^2] or None.
    comm
        MPI communicator of the fluid.
    structured
        a transfinite (structured simplex) mesh.
    size
        optional ``f(x, y, z)`` [m], the local size of a graded mesh (at most ``cell_size``).
    sides
        the condition of each side by name (:func:`box_walls`: ``"left"``,
        ``"bottom"``...; e.g. ``{"bottom": VelocityInlet((0, 0.01)), "top":
        Outlet()}``); the sides not named are :class:`~gransuspension.fluid.Wall`.
    fluid_options
        other :class:`~gransuspension.fluid.FluidSolver` arguments.

    Returns
    -------
        the :class:`~gransuspension.fluid.FluidSolver`.
    """
    import gmsh

    from gransuspension.fluid import FluidSolver, Wall, read_mesh

    from gransuspension.validation import invalid, number, real_array

    lengths = [float(v) for v in real_array("lengths", lengths, shape=(-1,), unit="m", finite=False)]
    dim = len(lengths)
    if dim not in (2, 3):
        raise invalid("lengths", lengths, "2 (2D) or 3 (3D) side lengths [m]", f"got {dim}")
    if not all(np.isfinite(lengths)) or min(lengths) <= 0:
        raise invalid("lengths", lengths, "finite side lengths > 0 [m]")
    cell_size = number("cell_size", cell_size, 0, max(lengths), lo_open=True, unit="m")
    names = box_walls(dim)
    if sides is not None and (not isinstance(sides, dict) or not set(sides) <= set(names)):
        raise invalid("sides", sides, f"a dict of conditions by side name, from {names}")
    if comm.rank == 0:
        _meshes.box(cell_size, dim, tuple(lengths) + (1.0,) * (3 - dim), structured=structured, size=size)
    md = read_mesh(gmsh, comm, gdim=dim)
    if comm.rank == 0:
        gmsh.finalize()
    opts = {"varying_porosity": True, "interaction": True, "field_degree": 1, **fluid_options}
    return FluidSolver(
        md,
        density=density,
        viscosity=viscosity,
        boundaries={name: (sides or {}).get(name, Wall()) for name in names},
        gravity=gravity,
        **opts,
    )
