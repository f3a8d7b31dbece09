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

    is_file = isinstance(source, (str, Path))
    if gdim is None:
        dim = None
        if comm.rank == rank:
            if is_file:
                if not Path(source).exists():
                    dim = f"mesh file {str(source)!r} does not exist"
                else:
                    started = not gmsh.isInitialized()
                    if started:
                        gmsh.initialize()
                    gmsh.option.setNumber("General.Terminal", 0)
                    gmsh.model.add("gs_probe")
                    gmsh.merge(str(source))
                    dim = gmsh.model.getDimension()
                    gmsh.model.remove()
                    if started:
                        gmsh.finalize()
            else:
                dim = gmsh.model.getDimension()
        dim = comm.bcast(dim, root=rank)
        if isinstance(dim, str):
            raise ValueError(dim)
        gdim = dim
    if gdim not in (2, 3):
        raise ValueError(f"gdim={gdim!r}: allowed 2 or 3")
    if is_file:
        return dolfinx.io.gmsh.read_from_msh(str(source), comm, rank, gdim=gdim)
    return dolfinx.io.gmsh.model_to_mesh(gmsh.model, comm, rank, gdim=gdim)
