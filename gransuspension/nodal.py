"""The fluid mesh as the coupling sees it: cells, nodes and their sums.

One job: the geometry and the nodal arithmetic that spreading grains onto a
simplex mesh needs, apart from what is spread (:mod:`gransuspension.coupling`)
and with which weights (:mod:`gransuspension.kernels`):

- each owned cell's affine map, as an origin x0 and the inverse Jacobian, so
  that the barycentric coordinates of a point x are
  ``lambda_{1..d} = Jinv (x - x0)``, ``lambda_0 = 1 - sum``; the gradients of
  the barycentric functions and the cells' volumes [m^3] (2D: m^2);
- the lumped nodal volumes ``m_i = int psi_i`` [m^3] of the P1 space and the
  local cell size at the nodes [m];
- :meth:`NodalMesh.find_cells`: the owned cell holding each point (a walk
  from last step's cell across the faces the point lies beyond, the
  bounding-box tree for the others);
- :meth:`NodalMesh.nodal_density`: nodal sums summed over the ranks (reverse
  scatter) and divided by ``m_i``; :meth:`NodalMesh.to_dg` /
  :meth:`NodalMesh.from_dg`: nodal values into and out of a DG1 field;
  :meth:`NodalMesh.nodal_gradient`: the lumped L2 projection of a P1 field's
  cell gradients onto the nodes; :meth:`NodalMesh.cells_to_nodes`: that of one
  value per cell; :meth:`NodalMesh.smoothed`: a nodal field averaged over one
  layer of cells (the local cell size gets two such passes);
- cells by their input index (:meth:`NodalMesh.input_cells`,
  :meth:`NodalMesh.local_cells`), which do not depend on the partition, for
  checkpoints.

Every array is this rank's: owned cells, local nodes with ghosts.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from mpi4py import MPI

import dolfinx
import dolfinx.geometry
import ufl

__all__ = ["NodalMesh", "partition_of_unity", "CELL_SIZE_SMOOTHING"]

#: faces a point may be walked across from its guessed cell before the bounding-box tree is searched for it
#: (a grain moves less than a cell a step: on the drop scene, 3,484 grains on 1.5 mm cells, the walk placed
#: all 1,855 grains that had changed cell in a step, none was left to the tree)
WALK_HOPS = 4
#: the barycentric tolerance of "inside a cell" (a point on a shared face is in both)
INSIDE_EPS = 1e-12

#: passes of :meth:`NodalMesh.smoothed` over the local cell size: the smooth kernel's support radius
#: follows it (R = max(3 d, 2 h)), and on an unstructured mesh the cell diameters differ by 20-40 % from
#: one cell to the next, so without smoothing R jitters as a grain crosses cells
CELL_SIZE_SMOOTHING = 2


def partition_of_unity(lam: np.ndarray) -> np.ndarray:
    """Barycentric coordinates (n, d+1) of points inside a cell up to round-off:
    clipped to [0, 1] and summing to 1 (a kernel built on them stays a partition of unity)."""
    lam = np.clip(lam, 0.0, None)
    return lam / lam.sum(axis=1, keepdims=True)


def facet_neighbours(mesh, n_cells: int) -> np.ndarray:
    """(n_cells, d+1) int32: the owned cell across the face opposite each
    cell's local vertex i (the face where the barycentric coordinate
    lambda_i vanishes), -1 where there is none (the boundary, or a ghost cell)."""
    top = mesh.topology
    tdim = top.dim
    for a, b in ((tdim, tdim - 1), (tdim - 1, tdim), (tdim - 1, 0), (tdim, 0)):
        top.create_connectivity(a, b)
    nv = tdim + 1
    c2f = top.connectivity(tdim, tdim - 1).array.reshape(-1, nv)[:n_cells]
    c2v = top.connectivity(tdim, 0).array.reshape(-1, nv)[:n_cells]
    f2v = top.connectivity(tdim - 1, 0).array.reshape(-1, tdim)
    # the face opposite vertex i: the one of the cell's faces without it
    holds = (f2v[c2f][:, None, :, :] == c2v[:, :, None, None]).any(axis=3)  # (C, vertex i, face j)
    opposite = np.take_along_axis(c2f, np.argmin(holds, axis=2), axis=1)  # (C, d+1) face ids
    f2c = top.connectivity(tdim - 1, tdim)
    off, cells = f2c.offsets, f2c.array
    first = cells[off[opposite]]
    second = np.where(off[opposite + 1] - off[opposite] == 2, cells[np.minimum(off[opposite] + 1, cells.size - 1)], -1)
    own = np.arange(n_cells)[:, None]
    other = np.where(first == own, second, first)
    other[(other >= n_cells) | (other == own)] = -1
    return other.astype(np.int32)


@nb.njit(cache=True)
def _walk(Jinv, x0, neighbours, cell, x, eps, hops, lam):
    """From each point's guessed ``cell`` (-1: none), walk across the face
    of its most negative barycentric coordinate until a cell holds it (up to
    ``hops`` faces): the cell found, -1 where none (walked off the owned cells,
    or too far); ``lam`` (n, d+1) gets the barycentric coordinates there."""
    n, d = x.shape
    out = np.full(n, -1, dtype=np.int64)
    for p in range(n):
        c = cell[p]
        for _ in range(hops + 1):
            if c < 0:
                break
            s = 0.0
            worst, low = 0, 0.0
            for i in range(d):
                v = 0.0
                for j in range(d):
                    v += Jinv[c, i, j] * (x[p, j] - x0[c, j])
                lam[p, i + 1] = v
                s += v
                if v < low:
                    worst, low = i + 1, v
            lam[p, 0] = 1.0 - s
            if lam[p, 0] < low:
                worst, low = 0, lam[p, 0]
            if low >= -eps:
                out[p] = c
                break
            c = neighbours[c, worst]
    return out


class NodalMesh:
    """The owned cells and the P1 nodes of a fluid's mesh (module docstring).

    Parameters
    ----------
    Q
        the fluid's scalar P1 space (its velocity space must share the dofmap).
    dg
        a DG1 space of the same mesh (the fluid's porosity field's), whose
        cell dofs the coupling's fields are written into.
    """

    def __init__(self, Q, dg):
        mesh = Q.mesh
        self.dim = dim = mesh.geometry.dim
        tdim = mesh.topology.dim
        self.mesh = mesh
        self.n_cells = n_cells = mesh.topology.index_map(tdim).size_local
        self.n_owned_nodes = Q.dofmap.index_map.size_local
        gdofs = mesh.geometry.dofmaps[0][:n_cells]
        X = mesh.geometry.x[:, :dim][gdofs]  # (C, d+1, d)
        self.x0 = X[:, 0].copy()
        J = np.transpose(X[:, 1:] - X[:, :1], (0, 2, 1))  # columns are edges
        self.Jinv = np.linalg.inv(J)
        #: dofs of each cell's vertices, in the cell's vertex order (C, d+1)
        self.nodes = Q.dofmap.list[:n_cells].astype(np.int64)
        self._dg = dg.dofmap.list[:n_cells].astype(np.int64)
        self._dg_blocked = bool(np.array_equal(self._dg.ravel(), np.arange(self._dg.size)))
        # gradient of each barycentric function in each cell: (C, d+1, d)
        grad = np.zeros((n_cells, dim + 1, dim))
        grad[:, 1:, :] = self.Jinv
        grad[:, 0, :] = -self.Jinv.sum(axis=1)
        self.barycentric_gradient = grad
        #: the owned cells' volumes [m^3] (2D: m^2)
        self.cell_volume = np.abs(np.linalg.det(J)) / math.factorial(dim)
        self._scratch = dolfinx.fem.Function(Q)
        m = self._scratch
        psi = ufl.TestFunction(Q)
        m.x.array[:] = 0.0
        dolfinx.fem.assemble_vector(m.x.array, dolfinx.fem.form(psi * ufl.dx))
        m.x.scatter_reverse(dolfinx.la.InsertMode.add)
        m.x.scatter_forward()
        #: lumped nodal volumes m_i [m^3] (2D: m^2), local nodes with ghosts
        self.nodal_volume = m.x.array.copy()
        self._tree = dolfinx.geometry.bb_tree(mesh, tdim, entities=np.arange(n_cells, dtype=np.int32))
        self._neighbours = facet_neighbours(mesh, n_cells)
        # the local cell size at the nodes: lumped L2 projection of the cell diameters
        diam = mesh.h(tdim, np.arange(n_cells, dtype=np.int32)) if n_cells else np.zeros(0)
        h = self.cells_to_nodes(diam)
        for _ in range(CELL_SIZE_SMOOTHING):
            h = self.smoothed(h)
        #: the local cell diameter at each node [m]
        self.node_cell_size = h
        self._input_index = np.asarray(mesh.topology.original_cell_index, dtype=np.int64)[:n_cells]

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(dim,), (dim,): the lowest and highest coordinates of the whole mesh [m] (collective)."""
        xg = self.mesh.geometry.x[:, : self.dim]
        lo = xg.min(axis=0) if xg.size else np.full(self.dim, np.inf)
        hi = xg.max(axis=0) if xg.size else np.full(self.dim, -np.inf)
        comm = self.mesh.comm
        if comm.size > 1:
            lo, hi = lo.copy(), hi.copy()
            comm.Allreduce(MPI.IN_PLACE, lo, op=MPI.MIN)
            comm.Allreduce(MPI.IN_PLACE, hi, op=MPI.MAX)
        return lo, hi

    # ----------------------------------------------------------- location
    def barycentric(self, cells: np.ndarray, x: np.ndarray) -> np.ndarray:
        """(n, d+1) barycentric coordinates of the points ``x`` (n, dim) [m] in the local ``cells`` (n,)."""
        lam = np.einsum("kij,kj->ki", self.Jinv[cells], x - self.x0[cells])
        return np.column_stack([1.0 - lam.sum(axis=1), lam])

    def find_cells(self, x: np.ndarray, guess: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, int]:
        """This rank's owned cell holding each point, without communication.

        Parameters
        ----------
        x
            (n, dim) points [m].
        guess
            (n,) a cell per point to try first (-1: none), as last step's cells;
            kept where it still holds the point, else walked from across the face
            the point lies beyond (up to :data:`WALK_HOPS` faces, owned cells only);
            the bounding-box tree is searched for the points the walk does not place.

        Returns
        -------
        cell : (n,) int64
            The local cell holding each point (the first candidate that does), -1 where none.
        lam : (n, dim + 1)
            The point's barycentric coordinates in ``cell`` (rows of -1 cells: 0).
        searched : int
            How many points the tree was searched for (their walk failed or the guess was -1).
        """
        n, eps = x.shape[0], INSIDE_EPS
        guess = np.full(n, -1, dtype=np.int64) if guess is None else np.asarray(guess, dtype=np.int64)
        guess = np.where(guess < self.n_cells, guess, -1)  # an owned cell or none: the walk reads its rows
        lam_all = np.zeros((n, self.dim + 1))
        cell = _walk(self.Jinv, self.x0, self._neighbours, guess, np.ascontiguousarray(x, dtype=np.float64), eps,
                     WALK_HOPS, lam_all)  # fmt: skip
        ok = cell >= 0
        lam_all[~ok] = 0.0
        todo = np.flatnonzero(~ok)
        cell[todo] = -1
        if todo.size:
            pts = np.zeros((todo.size, 3))
            pts[:, : self.dim] = x[todo]
            hits = dolfinx.geometry.compute_collisions_points(self._tree, pts)
            # exact containment from the candidate cells (barycentric test)
            offs, links = hits.offsets, hits.array.astype(np.int64)
            counts = np.diff(offs)
            owner = np.repeat(np.arange(todo.size), counts)
            if links.size:
                lam = self.barycentric(links, x[todo][owner])
                good = lam.min(axis=1) >= -eps
                # first containing candidate of each point
                first = np.full(todo.size, -1, dtype=np.int64)
                idx = np.flatnonzero(good)[::-1]
                first[owner[idx]] = idx
                found = first >= 0
                cell[todo[found]] = links[first[found]]
                lam_all[todo[found]] = lam[first[found]]
        return cell, lam_all, int(todo.size)

    # ------------------------------------------------------- nodal fields
    def cells_to_nodes(self, values: np.ndarray) -> np.ndarray:
        """(n_nodes,) the lumped L2 projection of one value per owned cell (n_cells,)
        onto the nodes (collective): at each node, the mean of its cells' values
        weighted by their volumes."""
        share = np.repeat(values * self.cell_volume / (self.dim + 1), self.dim + 1)
        sums = np.bincount(self.nodes.ravel(), weights=share, minlength=self.nodal_volume.size)
        return self.nodal_density(sums[:, None])[:, 0]

    def smoothed(self, f: np.ndarray) -> np.ndarray:
        """(n_nodes,) a nodal field averaged over one layer of cells (collective):
        each cell takes the mean of its vertices' values, each node the lumped
        L2 projection of those cell values (:meth:`cells_to_nodes`; constants are kept)."""
        return self.cells_to_nodes(f[self.nodes].mean(axis=1))

    def nodal_density(self, sums: np.ndarray) -> np.ndarray:
        """Local nodal sums (n_nodes, k) summed over the ranks that share each
        node (reverse scatter, collective) and divided by the nodal volume:
        a density per m^3 (2D: m^2). Overwrites and returns ``sums``."""
        f = self._scratch
        for c in range(sums.shape[1]):
            f.x.array[:] = sums[:, c]
            f.x.scatter_reverse(dolfinx.la.InsertMode.add)
            f.x.scatter_forward()
            sums[:, c] = f.x.array / self.nodal_volume
        return sums

    def to_dg(self, target, nodal: np.ndarray) -> None:
        """Write nodal (P1) values (n_nodes,) or (n_nodes, bs) into a DG1 Function (scalar or vector)."""
        bs = target.function_space.dofmap.index_map_bs
        arr = target.x.array.reshape(-1, bs)
        vals = nodal.reshape(nodal.shape[0], -1)
        if self._dg_blocked:  # cell c's DG dofs are (d+1)c ... (d+1)c + d: one gather
            np.take(vals, self.nodes, axis=0, out=arr[: self._dg.size].reshape(self.nodes.shape + (bs,)))
        else:
            arr[self._dg.ravel()] = vals[self.nodes.ravel()]
        target.x.scatter_forward()

    def from_dg(self, f, bs: int) -> np.ndarray:
        """(n_nodes, bs) the nodal values of a DG1 Function written by :meth:`to_dg`."""
        out = np.zeros((self.nodal_volume.size, bs))
        out[self.nodes.ravel()] = f.x.array.reshape(-1, bs)[self._dg.ravel()]
        return out

    def nodal_gradient(self, p: np.ndarray) -> np.ndarray:
        """(n_nodes, dim) lumped L2 projection onto P1 of the cell gradients of
        the P1 field whose local nodal values are ``p`` (n_nodes,): at each node
        the volume-weighted mean of the gradients of the cells around it [unit of p / m]."""
        pc = p[self.nodes]  # (C, d+1)
        cell_grad = np.einsum("ci,cij->cj", pc, self.barycentric_gradient)
        cell_grad *= (self.cell_volume / (self.dim + 1))[:, None]
        nodes = self.nodes.ravel()
        out = np.empty((self.nodal_volume.size, self.dim))
        for k in range(self.dim):
            out[:, k] = np.bincount(nodes, weights=np.repeat(cell_grad[:, k], self.dim + 1),
                                    minlength=self.nodal_volume.size)  # fmt: skip
        return self.nodal_density(out)

    # ------------------------------------------------ partition-free cells
    def input_cells(self, cell: np.ndarray) -> np.ndarray:
        """The input (mesh file) index of each local cell in ``cell`` (-1 stays -1)."""
        out = np.full(cell.shape[0], -1, dtype=np.int64)
        own = cell >= 0
        out[own] = self._input_index[cell[own]]
        return out

    def local_cells(self, input_cell: np.ndarray) -> np.ndarray:
        """The local owned cell of each input index (-1 where this rank does not own it)."""
        order = np.argsort(self._input_index)
        cell = np.full(input_cell.shape[0], -1, dtype=np.int64)
        have = np.flatnonzero(input_cell >= 0)
        if have.size and order.size:
            pos = np.minimum(np.searchsorted(self._input_index[order], input_cell[have]), order.size - 1)
            hit = self._input_index[order][pos] == input_cell[have]
            cell[have[hit]] = order[pos[hit]]
        return cell
