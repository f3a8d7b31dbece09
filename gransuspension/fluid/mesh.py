"""Mesh input: a gmsh mesh (file or live model) distributed over MPI."""

from __future__ import annotations

from pathlib import Path

from mpi4py import MPI

import dolfinx.io.gmsh

__all__ = ["read_mesh"]


def read_mesh(source, comm: MPI.Comm = MPI.COMM_WORLD, gdim: int | None = None, rank: int = 0):
    """Mesh, cell/facet tags and physical names from gmsh, distributed over ``comm``.

    Parameters
    ----------
    source
        A ``.msh`` file path, or the ``gmsh`` module / ``gmsh.model`` holding a
        meshed model on ``rank`` (other ranks may pass anything).
    comm
        MPI communicator the mesh is distributed on.
    gdim
        Geometric dimension (2 or 3); read from the gmsh model when ``None``.
    rank
        The rank that reads the mesh.

    Returns
    -------
    dolfinx.io.gmsh.MeshData
        ``mesh``, ``cell_tags``, ``facet_tags``, ``physical_groups``.
    """
    import gmsh

    from gransuspension.validation import Problem, ValidationError, invalid

    is_file = isinstance(source, (str, Path))
    if gdim is not None and gdim not in (2, 3):
        raise invalid("gdim", gdim, "None (the gmsh model's dimension), 2 or 3")
    # probe on the reading rank: the file exists, is a gmsh mesh, and has
    # physical groups of cells (dolfinx reads only those), named in the error
    problem = dim = None
    if comm.rank == rank:
        name = f"mesh file {str(source)!r}" if is_file else "the gmsh model"
        own = False
        try:
            if is_file:
                if not Path(source).is_file():
                    raise _Refused(Problem("mesh", str(source), "an existing .msh file", "the file does not exist"))
                own = not gmsh.isInitialized()
                if own:
                    gmsh.initialize()
                gmsh.option.setNumber("General.Terminal", 0)
                gmsh.model.add("gs_probe")
                try:
                    gmsh.merge(str(source))
                except Exception as e:  # noqa: BLE001 - gmsh raises a bare Exception
                    why = f"gmsh cannot read it: {e}"
                    raise _Refused(Problem("mesh", str(source), "a gmsh .msh file", why)) from None
            elif not gmsh.isInitialized():
                raise _Refused(Problem("mesh", "gmsh", "a .msh path or an initialized gmsh model with a mesh"))
            dim = gmsh.model.getDimension() if gdim is None else gdim
            cells = gmsh.model.getPhysicalGroups(dim) if dim in (2, 3) else []
            if dim in (2, 3) and not cells:
                raise _Refused(Problem("mesh", str(source) if is_file else "gmsh model",
                                       f"a mesh with a physical group of its {dim}D cells",
                                       f"{name} has no {dim}D physical group (in gmsh: Physical Surface/Volume "
                                       "of the domain, Physical Curve/Surface of its boundaries)"))  # fmt: skip
        except _Refused as e:
            problem = e.problem
        finally:
            if is_file and gmsh.isInitialized():
                gmsh.model.remove()
                if own:
                    gmsh.finalize()
    problem, dim = comm.bcast((problem, dim), root=rank)
    if problem is not None:
        raise ValidationError([problem])
    if dim not in (2, 3):
        raise invalid("gdim", gdim, "None (the gmsh model's dimension), 2 or 3",
                      f"the dimension of {'the mesh file' if is_file else 'the gmsh model'} is {dim}")  # fmt: skip
    gdim = dim
    if is_file:
        return dolfinx.io.gmsh.read_from_msh(str(source), comm, rank, gdim=gdim)
    return dolfinx.io.gmsh.model_to_mesh(gmsh.model, comm, rank, gdim=gdim)


class _Refused(Exception):
    def __init__(self, problem):
        self.problem = problem
