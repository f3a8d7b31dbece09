"""The fluid's fields in checkpoints: partition-independent keys and this rank's pieces.

One job: name each degree of freedom of a dolfinx function space, and the
mesh's geometry, independently of how the mesh is partitioned, so that a
checkpoint written on N ranks (each rank its own rows,
:class:`~gransuspension.h5state.Keyed`) restarts on any number:

- P1: the mesh node's input index (``mesh.geometry.input_global_indices``);
- DG0 / DG1: the cell's input index (``mesh.topology.original_cell_index``)
  and the rank of the vertex within the cell (by input index);
- quadrature points: the cell's input index and the point's rank in the cell
  by its coordinates.

Nothing is gathered: :func:`keyed_function` takes this rank's owned rows,
:func:`load_function` puts back the rows each rank owns,
:func:`mesh_fingerprint` reduces a hash of the owned nodes and cells.
"""

from __future__ import annotations

import hashlib

import numpy as np

from gransuspension.checkpoint import CheckpointError
from gransuspension.h5state import Keyed

__all__ = [
    "dof_keys",
    "field_misfit",
    "gather_function",
    "keyed_function",
    "load_function",
    "mesh_fingerprint",
    "set_fingerprint",
]


def dof_keys(V) -> tuple[np.ndarray, int]:
    """A partition-independent integer key for each local block dof of the
    function space ``V`` (P1, DG0/DG1 or quadrature points on a simplex mesh), and the block size."""
    mesh = V.mesh
    tdim = mesh.topology.dim
    el = V.ufl_element()
    degree = el.embedded_superdegree
    dofs = V.dofmap.list
    ncell = dofs.shape[0]
    n_local = V.dofmap.index_map.size_local + V.dofmap.index_map.num_ghosts
    keys = np.full(n_local, -1, dtype=np.int64)
    geo = mesh.geometry.dofmaps[0][:ncell]
    inp = np.asarray(mesh.geometry.input_global_indices, dtype=np.int64)
    if getattr(el, "is_quadrature", False):
        # quadrature points: the cell's input index, then the point's rank in the
        # cell by its coordinates (independent of the cell's vertex order)
        orig = np.asarray(mesh.topology.original_cell_index, dtype=np.int64)[:ncell]
        npts = dofs.shape[1]
        x = V.tabulate_dof_coordinates()[dofs.ravel()]
        cell = np.repeat(np.arange(ncell), npts)
        order = np.lexsort((x[:, 2], x[:, 1], x[:, 0], cell))  # by cell, then by coordinates
        rank = np.empty(ncell * npts, np.int64)
        rank[order] = np.tile(np.arange(npts), ncell)
        keys[dofs.ravel()] = orig[cell] * npts + rank
    elif not el.discontinuous:
        if degree != 1:
            raise CheckpointError(f"checkpoint: continuous fields of degree {degree} are not supported (P1 only)")
        keys[dofs.ravel()] = inp[geo[:, : dofs.shape[1]]].ravel()
    else:
        orig = np.asarray(mesh.topology.original_cell_index, dtype=np.int64)[:ncell]
        if degree == 0:
            keys[dofs[:, 0]] = orig
        elif degree == 1:
            vert = inp[geo[:, : tdim + 1]]
            rank = np.argsort(np.argsort(vert, axis=1), axis=1)  # vertex order by input index
            keys[dofs.ravel()] = (orig[:, None] * (tdim + 1) + rank[:, : dofs.shape[1]]).ravel()
        else:
            raise CheckpointError(f"checkpoint: DG fields of degree {degree} are not supported")
    return keys, V.dofmap.index_map_bs


def gather_function(f):
    """(sorted keys, values (n, bs)) of a dolfinx Function over all ranks, on
    rank 0 (None on the others). Collective."""
    V = f.function_space
    keys, bs = dof_keys(V)
    n_own = V.dofmap.index_map.size_local
    vals = f.x.array.reshape(-1, bs)[:n_own]
    comm = V.mesh.comm
    parts = comm.gather((keys[:n_own], vals.copy()), root=0)
    if comm.rank != 0:
        return None
    k = np.concatenate([p[0] for p in parts])
    v = np.concatenate([p[1] for p in parts])
    order = np.argsort(k, kind="stable")
    return k[order], v[order]


def _owned_keys(V) -> tuple[np.ndarray, np.ndarray, int]:
    """(keys of the owned block dofs, the permutation sorting them, block
    size) of ``V``, computed once per function space (kept on it)."""
    got = getattr(V, "_gransuspension_keys", None)
    if got is None:
        keys, bs = dof_keys(V)
        own = keys[: V.dofmap.index_map.size_local]
        got = (own, np.argsort(own, kind="stable"), bs)
        try:
            V._gransuspension_keys = got
        except AttributeError:  # pragma: no cover - a space that takes no attribute
            pass
    return got


def keyed_function(f) -> Keyed:
    """This rank's owned degrees of freedom of a dolfinx Function as a
    :class:`~gransuspension.h5state.Keyed` table (column ``values``: (n, block
    size)), keyed independently of the partition; no communication."""
    own, order, bs = _owned_keys(f.function_space)
    vals = f.x.array.reshape(-1, bs)[: len(own)]
    return Keyed(own, {"values": vals}, comm=f.function_space.mesh.comm, order=order)


def field_misfit(f, table: Keyed, name: str) -> str | None:
    """An error message if the stored field does not fit this function space
    (another number of degrees of freedom or block size), the same on every
    rank. Collective for an in-memory table under MPI."""
    V = f.function_space
    n_dofs, bs = V.dofmap.index_map.size_global, V.dofmap.index_map_bs
    total = table.total()
    shape = table.row_shape("values")[0] if table.columns == ("values",) else None
    if total != n_dofs or shape != (bs,):
        return (f"checkpoint: the fluid field {name!r} does not fit this mesh (different mesh or function space: "
                f"{total} stored degrees of freedom of block size {shape}, {n_dofs} of ({bs},) here)")  # fmt: skip
    return None


def load_function(f, table: Keyed, name: str = "field") -> None:
    """Set a Function from a :func:`keyed_function` table (read from a
    checkpoint written on any number of ranks, or this rank's own): each rank
    takes the rows of the degrees of freedom it owns. Collective."""
    from mpi4py import MPI

    msg = field_misfit(f, table, name)
    if msg:
        raise CheckpointError(msg)
    V = f.function_space
    own, _, bs = _owned_keys(V)
    n_own = len(own)
    got = table.take(own, ("values",))
    if V.mesh.comm.allreduce(int(got is None), op=MPI.MAX):
        raise CheckpointError(f"checkpoint: the fluid field {name!r} does not fit this mesh (degrees of freedom of "
                              "this mesh missing from the checkpoint)")  # fmt: skip
    f.x.array.reshape(-1, bs)[:n_own] = got["values"]
    f.x.scatter_forward()


def _mix(z: np.ndarray) -> np.ndarray:
    """splitmix64's finaliser on uint64 arrays (wrapping arithmetic)."""
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


def set_fingerprint(comm, *tables: np.ndarray) -> str:
    """A fingerprint (hex) of sets of rows of 8-byte items (each rank passing
    the rows it owns, each row on one rank), independent of the partition
    and of the rows' order: per set the row count, the sum and the xor of a
    64-bit hash of each row. Collective (three reductions of a few numbers;
    nothing gathered)."""
    from mpi4py import MPI

    out = []
    for rows in tables:
        a = np.ascontiguousarray(rows)
        a = a.reshape(len(a), -1).view(np.uint64) if a.size else np.zeros((len(a), 1), np.uint64)
        h = _mix(np.full(len(a), a.shape[1] + 0x9E3779B97F4A7C15, dtype=np.uint64))
        for j in range(a.shape[1]):
            h = _mix(h ^ a[:, j])
        s = np.array([len(a), np.sum(h, dtype=np.uint64)], dtype=np.uint64)
        x = np.array([np.bitwise_xor.reduce(h) if len(h) else 0], dtype=np.uint64)
        if comm is not None and comm.size > 1:
            s2, x2 = np.empty_like(s), np.empty_like(x)
            comm.Allreduce(s, s2, op=MPI.SUM)
            comm.Allreduce(x, x2, op=MPI.BXOR)
            s, x = s2, x2
        out.append((a.shape[1], int(s[0]), int(s[1]), int(x[0])))
    return hashlib.sha256(repr(out).encode()).hexdigest()


def mesh_fingerprint(mesh) -> str:
    """A fingerprint (hex) of the mesh's geometry: its node coordinates by
    input index and its cells by their nodes' input indices, the same for
    every partition (:func:`set_fingerprint`; collective, nothing gathered)."""
    gdim = mesh.geometry.dim
    n_own = mesh.geometry.index_map().size_local
    inp = np.asarray(mesh.geometry.input_global_indices, dtype=np.int64)
    x = np.ascontiguousarray(mesh.geometry.x[:n_own, :gdim], dtype=np.float64)
    nodes = np.column_stack([inp[:n_own].view(np.uint64), x.view(np.uint64)])
    tdim = mesh.topology.dim
    n_cells = mesh.topology.index_map(tdim).size_local
    cells = np.sort(inp[mesh.geometry.dofmaps[0][:n_cells]], axis=1)
    return set_fingerprint(mesh.comm, nodes, cells)
