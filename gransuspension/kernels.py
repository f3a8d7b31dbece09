r"""The spreading kernels of the coupling: how a grain is shared among mesh nodes.

One job: given the grains (centres, radii) and the mesh (P1 nodes, simplex
cells), produce each grain's **node weights** :math:`w_{ki}`, a partition of
unity over the nodes (:math:`\sum_i w_{ki} = 1` over all ranks). The coupling
(:mod:`gransuspension.coupling`) spreads a grain quantity :math:`q_k` as the
nodal density :math:`\sum_k q_k w_{ki}/m_i` (:math:`m_i` the lumped nodal volume)
and samples a nodal field at the grain as :math:`\sum_i w_{ki} f_i`, so that
:math:`\int(1-\phi) = \sum_k V_k` and the momentum exchange hold to round-off
whatever the kernel.

Kernels (``kind``), with their cost per grain and step:

- ``"cell"``: the barycentric coordinates of the grain's centre in the cell
  holding it (d + 1 nodes; cheapest). Needs cells several grain diameters wide:
  in a cell smaller than the grain the nodal porosity goes negative (clamped).
- ``"exact"`` (2D): the disk-triangle overlap. Cell K gets the part
  :math:`|D_k\cap K|` of the disk, shared among its vertices by the barycentric
  coordinates of the overlap's centroid: :math:`w_{ki} = \int_{D_k\cap K}\lambda_i/|D_k|`
  (summed over the cells of node i). So the nodal solid fraction is the lumped
  L2 projection of the grains' indicator, in [0, 1] for non-overlapping
  grains (never negative); a grain inside one cell gets the cell kernel's
  weights. Cost: the cells the disk touches, each an exact
  overlap (a few dozen flops per edge). Not smooth on the grain scale: on
  cells smaller than the grain the porosity at the grain is its own (~0), which
  the drag correlation of Eq. 19 does not model. 3D (sphere-tetrahedron) is
  not implemented.
- ``"smooth"``: the compact polynomial :math:`K(s) = (1 - s^2)^3`, s = |x_i -
  x_k|/R_k, R_k the support radius, normalised over the nodes:
  :math:`w_{ki} = m_iK_{ki}/\sum_j m_jK_{kj}`. C2 in the grain's position (the
  weights move smoothly as it crosses faces and ranks), independent of the mesh
  once R_k spans a few cells (the discrete sums converge to the integrals), and
  the peak solid fraction it gives one grain is about
  :math:`(d/R)^2` in 2D and :math:`0.82(d/R)^3` in 3D
  (:func:`smooth_peak_solid_fraction`), not the grain's own 1. Cost: the
  nodes in the ball of radius R_k, ~(2R/h)^d of them.

Measured (``benchmarks/coupling_mesh.py`` -> ``results/coupling_mesh.json``,
machine shared): on the drop scene (3485 grains, 6.7k vertices) the coupling
takes 6.4 ms per step with the cell kernel, 12.6 ms with the smooth one
(default length) and the whole step 47 against 50 ms; for one grain the
kernels cost the same. On one grain settling (2D, Re 10, cells 4 d to d/4)
the smooth kernel is never clamped and jitters by < 0.15 % at cell crossings;
the cell kernel jitters by 10-120 % and its porosity goes below 0 on cells of
d/2 and d/4; the exact one jitters by 2-13 % and is clamped from d/2 down.

**The grain's own part.** What a grain samples with these weights holds what
it put there itself (its volume in the porosity, the fluid its drag pushes,
the fluid its volume displaces, the pressure carrying its force): with the
smooth kernel at 3 d this made an isolated grain fall 4 % (3D) to 21 % (2D)
too fast. :mod:`gransuspension.selfinduced` removes it (on by default with the
smooth kernel, ``self_induced`` of the coupling); its continuum model of the
fluid's response holds where the support spans many cells: at R = 2 h the
discrete fluid answers with 1.2-1.55 times its flow (1.03 at 6 h), which left
2D terminal velocities 1-6 % fast on cells of d to 4 d. The difference is
measured once per (R/h, dt) on the fluid itself and added to the model as one
grid-scale mode (:mod:`gransuspension.ownresponse`): 2D Re 0.1 and 100 within
+0.61 % on cells of d/4 to 4 d, Re 10 -1.03 to -1.14 % from 2 d to d/4 (the
model's own bias: -1.23 % at d/4 without the grid mode), 3D within 0.12 %.

Near a wall the smooth kernel's truncated support is normalised over what is
left of it (the volume stays in the domain), so a packing against a wall is
denser there than inside it over a support radius: a 2D bed of solid
fraction 0.9 on the floor (tests/test_coupling.py) reaches 1 at 4 nodes, which
are clamped. Mirror images of the kernel at the walls would remove this; not done.

**Support radius** (smooth kernel): :math:`R_k = \max(a d_k, b h(x_k))` with d_k
the grain diameter and h(x) the local cell diameter (the P1 field of the
cells' diameters, lumped L2 projection, averaged over two more layers of cells
(:data:`~gransuspension.nodal.CELL_SIZE_SMOOTHING`), taken at the grain:
continuous as it moves), a = ``grain_factor``, b = ``cell_factor``: by
default a = 3, b = 2 in 3D and a = 4, b = 2.5 in 2D (:data:`GRAIN_FACTOR`,
:data:`CELL_FACTOR`). In 2D the grain's own part is 2 to 5 times its 3D share
(the Stokes paradox), and so is what the own-part model gets wrong: one 2D
grain settling (``benchmarks/coupling_mesh.py``, cells 4 d to d/4, Re 0.1 to
100) with a = 3, b = 2 fell 1.03-1.14 % too slowly at Re 10 from cells of 2 d
down (support 3 d, or 2 cells at 2 d); with a = 4, b = 2.5 every case is
within 0.48 %. What b does not settle: at Re 0.1 an isolated 2D grain's
velocity jitters by 0.4-0.6 % as it crosses cells wherever the support spans
2 to 3 cells (cells of 1.5 to 4 d; b = 2: 0.58 % on 4 d; 2.5: 0.39-0.58 %;
2.75: 0.50-0.58 %; 3: 0.26-0.45 %, no trend), and a wider support blurs a
bed's ends: the core of a 2D porous block of 10 cells (``tests/test_fluid_benchmarks.py``)
has the drag law's pressure gradient within +0.29, -0.38 and -1.6 % at
b = 2, 2.5 and 3. (3D: within 0.19 % and jitter 0.12 % at a = 3, b = 2.)
The price of the 2D factors: (4/3)^2 = 1.8 times the nodes per grain where
a d wins, 1.56 times where b h does; a scene whose grains are much smaller
than its cells (the drop, ``demos/drop.py``) is better served by a fixed
``length`` of its own scale. The
averaging matters where b h wins: the diameters of an unstructured mesh's
cells differ by 20-40 % from one to the next, and with the projection alone R
swung between 3.2 and 3.5 d along a 3D grain's path on cells of d, which made
its velocity jitter by 0.60 % (0.12 % with the two layers, 0.04 % at a fixed
length; Re 0.1, ``benchmarks/coupling_mesh.py``); or a fixed ``length`` [m]
given by the user, raised to :data:`LENGTH_CELLS` :math:`h(x_k)` (or
:math:`b\,h(x_k)` with a ``cell_factor`` given) where the mesh is coarser (a
support shorter than a cell would miss the grain's own nodes).

**MPI** (the fluid distributed, the grains replicated on every rank): each rank
weighs the nodes it owns (smooth) or the cells it owns (exact, cell), ghost nodes
included for the cells' vertices; the coupling adds the ghosts' shares to their
owners (``scatter_reverse``), and every rank's partial sums of a grain's weights
and samples are summed by one allreduce over the grains (N,) per quantity
(float64 on every rank, a rank that no grain's support reaches included:
:func:`grain_sums`, :func:`sum_over_ranks`): a
support may reach nodes several ranks away, beyond the one-cell ghost layer, so
no halo of nodes is needed and the result does not depend on the partition
(besides round-off).
"""

from __future__ import annotations

import math
import typing

import numba as nb
import numpy as np
from mpi4py import MPI

from gransuspension.validation import invalid, number, optional_number

__all__ = [
    "CELL_FACTOR",
    "GRAIN_FACTOR",
    "KERNELS",
    "LENGTH_CELLS",
    "NodeWeights",
    "SpreadingKernel",
    "grain_sums",
    "smooth_peak_solid_fraction",
    "sum_over_ranks",
]

#: The kernels a user can choose (module docstring).
KERNELS = ("cell", "exact", "smooth")
#: a of the smooth kernel's default support radius max(a d, b h), per dimension (module docstring)
GRAIN_FACTOR = {2: 4.0, 3: 3.0}
#: b of the smooth kernel's default support radius, per dimension (module docstring)
CELL_FACTOR = {2: 2.5, 3: 2.0}
#: a support radius given as a length is raised to this many cell sizes at the grain
LENGTH_CELLS = 2.0


class NodeWeights(typing.NamedTuple):
    """Each grain's share of each node, as flat triplets (this rank's part).

    Attributes
    ----------
    grain
        (nnz,) int64 grain indices.
    node
        (nnz,) int64 local P1 node (dof) indices, owned or ghost.
    weight
        (nnz,) weights; for each grain they sum to 1 over all ranks.
    """

    grain: np.ndarray
    node: np.ndarray
    weight: np.ndarray

    def spread(self, values: np.ndarray, n_nodes: int) -> np.ndarray:
        """(n_nodes, bs) local nodal sums :math:`\\sum_k w_{ki} q_k` of the grain
        values ``values`` (N,) or (N, bs) (no ghost exchange, no division)."""
        vals = _columns(values)
        out = np.zeros((n_nodes, vals.shape[1]))
        _scatter_add(self.node, self.grain, self.weight, vals, out)
        return out

    def sample(self, nodal: np.ndarray, n_grains: int) -> np.ndarray:
        """(N, bs) this rank's part of :math:`\\sum_i w_{ki} f_i` of the nodal
        field ``nodal`` (n_nodes,) or (n_nodes, bs) (sum it over the ranks)."""
        vals = _columns(nodal)
        out = np.zeros((n_grains, vals.shape[1]))
        _scatter_add(self.grain, self.node, self.weight, vals, out)
        return out


def grain_sums(grain: np.ndarray, values: np.ndarray, n: int) -> np.ndarray:
    """(n,) float64: each grain's sum of the entries ``values`` (nnz,) of the
    grains ``grain`` (nnz,) int, 0 for the grains without entries.

    Always float64, also without entries: ``np.bincount`` of no entries is
    int64 whatever its weights, and an int64 array beside the other ranks'
    float64 ones in one sum-allreduce mixed MPI datatypes (each rank's buffer
    declares its own): the sums came out as garbage (~1e297 on 4 ranks, two of
    them without kernel entries), hence weights of ~1e-304 and a self-overlap of 0.
    """
    return np.bincount(grain, weights=values, minlength=n).astype(np.float64, copy=False)


def sum_over_ranks(comm, a: np.ndarray) -> np.ndarray:
    """A new float64 array: each entry of ``a`` summed over the ranks of
    ``comm`` (collective). The buffers are float64 on every rank whatever
    ``a``'s dtype (:func:`grain_sums`: an MPI datatype inferred per rank can differ)."""
    a = np.array(a, dtype=np.float64, order="C", copy=True)
    if comm.size > 1:
        comm.Allreduce(MPI.IN_PLACE, [a, MPI.DOUBLE], op=MPI.SUM)
    return a


def _columns(a: np.ndarray) -> np.ndarray:
    """(n, k) float64 rows of an (n,) or (n, ...) array (n may be 0: a rank without grains)."""
    a = np.asarray(a)
    return np.ascontiguousarray(a, dtype=np.float64).reshape(a.shape[0], math.prod(a.shape[1:]))


@nb.njit(cache=True)
def _scatter_add(to, frm, w, vals, out):
    """out[to[e]] += w[e] vals[frm[e]] over the entries e (one pass, all columns)."""
    nc = vals.shape[1]
    for e in range(to.shape[0]):
        i, j, we = to[e], frm[e], w[e]
        for b in range(nc):
            out[i, b] += we * vals[j, b]


def smooth_peak_solid_fraction(dim: int, d: float, radius: float) -> float:
    r"""Solid fraction (-) at the centre of one grain of diameter d [m] spread
    by the smooth kernel of support ``radius`` [m] (continuum limit):
    :math:`V K(0)/\int K`, with :math:`\int K = \pi R^2/4` (2D), :math:`4\pi R^3\cdot 16/315` (3D)."""
    if dim == 2:
        return (math.pi * d**2 / 4) / (math.pi * radius**2 / 4)
    return (math.pi * d**3 / 6) / (4 * math.pi * radius**3 * 16 / 315)


class SpreadingKernel:
    """The node weights of the grains on this rank's part of a simplex mesh.

    Parameters
    ----------
    kind
        ``"cell"``, ``"exact"`` (2D) or ``"smooth"`` (module docstring).
    comm
        the mesh's communicator.
    dim
        2 or 3.
    node_x
        (n_nodes, dim) coordinates [m] of the local P1 nodes (owned first, then ghosts).
    n_owned
        number of owned nodes.
    nodal_volume
        (n_nodes,) lumped nodal volumes [m^3] (2D: m^2), ghosts' included.
    node_cell_size
        (n_nodes,) the local cell size h [m] at each node, a
        continuous field the same on every partition (the coupling's lumped
        L2 projection of the cell diameters).
    cell_nodes
        (C, dim + 1) local nodes of the owned cells, in the cells' vertex order.
    x0, Jinv
        (C, dim) first vertex and (C, dim, dim) inverse Jacobian of
        each owned cell (barycentric coordinates ``Jinv (x - x0)``).
    length
        the smooth kernel's support radius [m] (None: from the grain
        and cell sizes).
    grain_factor, cell_factor
        a and b of the default support radius (None:
        :data:`GRAIN_FACTOR` and :data:`CELL_FACTOR` of the dimension).
        A given ``length`` is raised to ``cell_factor h`` if given, else to
        :data:`LENGTH_CELLS` ``h``.
    """

    def __init__(self, kind: str, *, comm, dim, node_x, n_owned, nodal_volume, node_cell_size, cell_nodes, x0, Jinv,
                 length: float | None = None, grain_factor: float | None = None,
                 cell_factor: float | None = None):  # fmt: skip
        if kind not in KERNELS:
            raise invalid("kernel", kind, f"one of {KERNELS}")
        if kind == "exact" and dim != 2:
            why = "'exact' is 2D only (disk-triangle overlap; the sphere-tetrahedron overlap is not)"
            raise invalid("kernel", kind, "'smooth' or 'cell' in 3D", why)
        self.kind, self.comm, self.dim = kind, comm, dim
        self.length = optional_number("kernel_length", length, 0, lo_open=True, unit="m")
        self.grain_factor = number("grain_factor", GRAIN_FACTOR[dim] if grain_factor is None else grain_factor, 0,
                                   lo_open=True)  # fmt: skip
        self.cell_factor = number("cell_factor", CELL_FACTOR[dim] if cell_factor is None else cell_factor, 0,
                                  lo_open=True)  # fmt: skip
        #: the least support of a given ``length``, in cell sizes at the grain
        self.length_cells = LENGTH_CELLS if cell_factor is None else self.cell_factor
        self.n_nodes = node_x.shape[0]
        self._cell_nodes = np.ascontiguousarray(cell_nodes, dtype=np.int64)
        self._x0, self._Jinv = np.ascontiguousarray(x0), np.ascontiguousarray(Jinv)
        self._mass = np.ascontiguousarray(nodal_volume[:n_owned])
        self.node_cell_size = np.asarray(node_cell_size, dtype=float)
        X = np.ascontiguousarray(node_x[:, :dim])[self._cell_nodes]  # (C, d+1, d)
        # point grids of the owned nodes (smooth) and of the owned cells' centroids (exact)
        if kind == "smooth":
            h = self.node_cell_size[:n_owned]
            self._grid = _Grid(np.ascontiguousarray(node_x[:n_owned, :dim]), float(np.median(h)) if h.size else None)
        elif kind == "exact":
            centroid = X.mean(axis=1)
            #: the largest distance from an owned cell's centroid to its vertices [m]
            self.cell_reach = float(np.sqrt(((X - centroid[:, None]) ** 2).sum(-1)).max()) if X.shape[0] else 0.0
            self._tri = np.ascontiguousarray(X)
            self._grid = _Grid(np.ascontiguousarray(centroid))

    # ------------------------------------------------------------------
    def support_radius(self, d: np.ndarray, cell: np.ndarray, bary: np.ndarray, owned: np.ndarray,
                       total=None) -> np.ndarray:  # fmt: skip
        """(N,) support radius R_k [m] of the smooth kernel (collective):
        ``max(a d, b h(x))`` or ``max(length, b h(x))``, h(x) the local cell size
        at the grain, from the rank that owns it (``owned``: its grains, with
        their ``cell`` and barycentric ``bary``); 0 for grains no rank owns.
        ``total(a)``: each grain's sum over the ranks of a per-grain array (default: an allreduce)."""
        h = np.zeros(d.shape[0])
        if owned.size:
            h[owned] = np.einsum("ki,ki->k", bary[owned], self.node_cell_size[self._cell_nodes[cell[owned]]])
        h = self._total(total, h)
        if self.length is None:
            base, b = self.grain_factor * d, self.cell_factor
        else:
            base, b = np.full(d.shape[0], self.length), self.length_cells
        return np.where(h > 0, np.maximum(base, b * h), 0.0)

    def weights(self, x: np.ndarray, d: np.ndarray, cell: np.ndarray, bary: np.ndarray,
                owned: np.ndarray, total=None) -> NodeWeights:  # fmt: skip
        """The node weights of the grains (collective).

        Parameters
        ----------
        x
            (N, dim) grain centres [m], the same on every rank.
        d
            (N,) grain diameters [m] (as the fluid sees them).
        cell, bary
            the local cell (-1: none) and barycentric coordinates of
            each grain's centre (:meth:`Coupling.locate`).
        owned
            the grains this rank owns (their centre is in its cells), each
            grain owned by one rank at most; the others get no weights.
        total
            ``total(a)``: each grain's sum over the ranks of a per-grain
            array ``a`` (N,); default an allreduce, the grains being the
            same on every rank (distributed grains: :mod:`gransuspension.distcoupling`).
        """
        n = x.shape[0]
        if self.kind == "cell":
            nodes = self._cell_nodes[cell[owned]]
            return NodeWeights(np.repeat(owned, self.dim + 1), nodes.ravel(), bary[owned].ravel().copy())
        if self.kind == "smooth":
            R = self.support_radius(d, cell, bary, owned, total)
            live = np.flatnonzero(R > 0)
            g, node, r2 = self._grid.ball(np.ascontiguousarray(x[live]), R[live])
            grain, raw = _smooth_raw(g, node, r2, live, R, self._mass)
        else:  # exact
            live = np.zeros(n, dtype=bool)
            live[owned] = True
            live = np.flatnonzero(self._total(total, live.astype(np.float64)) > 0)
            r = 0.5 * d[live]
            g, c, _ = self._grid.ball(np.ascontiguousarray(x[live]), r + self.cell_reach)
            xl = np.ascontiguousarray(x[live])
            w = _disk_cell_weights(xl, r, g, c, self._tri, self._x0, self._Jinv)  # (pairs, 3)
            grain = np.repeat(live[g], 3)
            node = self._cell_nodes[c].ravel()
            raw = w.ravel()
        norm = self._total(total, grain_sums(grain, raw, n))
        if self.kind == "exact":
            keep = raw > 0
            grain, node, raw = grain[keep], node[keep], raw[keep]
        return NodeWeights(grain, node, _normalised(grain, raw, norm))

    def _total(self, total, a: np.ndarray) -> np.ndarray:
        return sum_over_ranks(self.comm, a) if total is None else total(a)


class _Grid:
    """A uniform grid (cell list) of fixed points for ball queries, of bins
    ``size`` [m] wide (None: about 2 points per bin on average), at most 8
    bins per point (graded meshes: the fine part's size, not too many bins)."""

    def __init__(self, pts: np.ndarray, size: float | None = None):
        self.pts = pts
        n, dim = pts.shape
        self.dim = dim
        if n == 0:
            self.lo = np.zeros(dim)
            self.size = 1.0
            self.dims = np.ones(dim, dtype=np.int64)
        else:
            self.lo = pts.min(axis=0)
            ext = pts.max(axis=0) - self.lo
            vol = float(np.prod(np.maximum(ext, 1e-300)))
            self.size = (2.0 * vol / n) ** (1.0 / dim) if size is None else max(size, (vol / (8 * n)) ** (1 / dim))
            self.size = max(self.size, 1e-12 * float(ext.max()) + 1e-300)
            self.dims = np.maximum(np.ceil(ext / self.size).astype(np.int64), 1)
        self._last = 0
        b = self._bins(pts)
        self.order = np.argsort(b, kind="stable").astype(np.int64)
        self.starts = np.searchsorted(b[self.order], np.arange(int(np.prod(self.dims)) + 1)).astype(np.int64)

    def _bins(self, pts):
        ijk = np.clip(((pts - self.lo) / self.size).astype(np.int64), 0, self.dims - 1)
        flat = np.zeros(pts.shape[0], dtype=np.int64)
        for k in range(self.dim):
            flat = flat * self.dims[k] + ijk[:, k]
        return flat

    def ball(self, x: np.ndarray, R: np.ndarray):
        """Pairs (query, point, squared distance) with distance < R[query]."""
        out = _ball_pairs(x, np.ascontiguousarray(R, dtype=np.float64), self.pts, self.order, self.starts,
                          self.lo, self.size, self.dims, capacity=1.25 * self._last)  # fmt: skip
        self._last = out[0].shape[0]
        return out


def _ball_pairs(x, R, pts, order, starts, lo, size, dims, capacity=0):
    """Pairs (query, point, squared distance) with distance < R[query]: one
    pass into arrays of ``capacity`` entries, a second only if they overflow."""
    cap = max(int(capacity), 1024)
    qi, pi, d2 = np.empty(cap, dtype=np.int64), np.empty(cap, dtype=np.int64), np.empty(cap)
    total = _ball_impl(x, R, pts, order, starts, lo, size, dims, qi, pi, d2)
    if total > cap:
        qi, pi, d2 = np.empty(total, dtype=np.int64), np.empty(total, dtype=np.int64), np.empty(total)
        _ball_impl(x, R, pts, order, starts, lo, size, dims, qi, pi, d2)
    return qi[:total], pi[:total], d2[:total]


@nb.njit(cache=True)
def _ball_impl(x, R, pts, order, starts, lo, size, dims, qi, pi, d2):
    """Fill (qi, pi, d2) while they have room; return the number of pairs."""
    n, dim = x.shape
    cap = qi.shape[0]
    cur = np.empty(dim, dtype=np.int64)
    lo_i = np.empty(dim, dtype=np.int64)
    hi_i = np.empty(dim, dtype=np.int64)
    count = 0
    for q in range(n):
        empty = False
        for k in range(dim):
            lo_i[k] = max(int(math.floor((x[q, k] - R[q] - lo[k]) / size)), 0)
            hi_i[k] = min(int(math.floor((x[q, k] + R[q] - lo[k]) / size)), dims[k] - 1)
            if lo_i[k] > hi_i[k]:
                empty = True
            cur[k] = lo_i[k]
        if empty:
            continue
        R2 = R[q] * R[q]
        while True:
            flat = 0
            for k in range(dim):
                flat = flat * dims[k] + cur[k]
            for s in range(starts[flat], starts[flat + 1]):
                p = order[s]
                r2 = 0.0
                for k in range(dim):
                    dx = pts[p, k] - x[q, k]
                    r2 += dx * dx
                if r2 < R2:
                    if count < cap:
                        qi[count] = q
                        pi[count] = p
                        d2[count] = r2
                    count += 1
            k = dim - 1  # the next bin of the box
            while k >= 0:
                cur[k] += 1
                if cur[k] <= hi_i[k]:
                    break
                cur[k] = lo_i[k]
                k -= 1
            if k < 0:
                break
    return count


@nb.njit(cache=True)
def _smooth_raw(g, node, r2, live, R, mass):
    """Grain indices and raw weights m_i (1 - s^2)^3 of the ball pairs."""
    grain = np.empty(g.shape[0], dtype=np.int64)
    raw = np.empty(g.shape[0])
    for e in range(g.shape[0]):
        k = live[g[e]]
        grain[e] = k
        s = 1.0 - r2[e] / (R[k] * R[k])
        raw[e] = mass[node[e]] * s * s * s
    return grain, raw


@nb.njit(cache=True)
def _normalised(grain, raw, total):
    out = np.empty(raw.shape[0])
    for e in range(raw.shape[0]):
        out[e] = raw[e] / total[grain[e]]
    return out


@nb.njit(cache=True, inline="always")
def _sector(ux, uy, wx, wy, r):
    """Signed area and first moments of the disk sector from direction u to w."""
    th = math.atan2(ux * wy - uy * wx, ux * wx + uy * wy)
    a = math.atan2(uy, ux)
    b = a + th
    r3 = r * r * r / 3.0
    return 0.5 * r * r * th, r3 * (math.sin(b) - math.sin(a)), r3 * (math.cos(a) - math.cos(b))


@nb.njit(cache=True, inline="always")
def _edge(ax, ay, bx, by, r):
    """Signed area and first moments of disk(0, r) cut by the triangle (0, a, b)."""
    dx, dy = bx - ax, by - ay
    A = dx * dx + dy * dy
    B = 2.0 * (ax * dx + ay * dy)
    C = ax * ax + ay * ay - r * r
    disc = B * B - 4.0 * A * C
    if A <= 0.0:
        return 0.0, 0.0, 0.0
    if disc <= 0.0:
        return _sector(ax, ay, bx, by, r)
    sq = math.sqrt(disc)
    s1 = min(max((-B - sq) / (2.0 * A), 0.0), 1.0)
    s2 = min(max((-B + sq) / (2.0 * A), 0.0), 1.0)
    if s1 >= s2:
        return _sector(ax, ay, bx, by, r)
    p1x, p1y = ax + s1 * dx, ay + s1 * dy
    p2x, p2y = ax + s2 * dx, ay + s2 * dy
    area, mx, my = 0.0, 0.0, 0.0
    if s1 > 0.0:
        a1, x1, y1 = _sector(ax, ay, p1x, p1y, r)
        area += a1
        mx += x1
        my += y1
    t = 0.5 * (p1x * p2y - p1y * p2x)
    area += t
    mx += t * (p1x + p2x) / 3.0
    my += t * (p1y + p2y) / 3.0
    if s2 < 1.0:
        a2, x2, y2 = _sector(p2x, p2y, bx, by, r)
        area += a2
        mx += x2
        my += y2
    return area, mx, my


@nb.njit(cache=True)
def disk_triangle(cx, cy, r, tri):
    """Area [m^2] and centroid (x, y) [m] of the overlap of the disk (cx, cy, r)
    with the triangle ``tri`` (3, 2); centroid = the centre where the area is 0."""
    area, mx, my = 0.0, 0.0, 0.0
    for e in range(3):
        f = (e + 1) % 3
        a, x, y = _edge(tri[e, 0] - cx, tri[e, 1] - cy, tri[f, 0] - cx, tri[f, 1] - cy, r)
        area += a
        mx += x
        my += y
    if area < 0.0:  # clockwise triangle
        area, mx, my = -area, -mx, -my
    if area <= 0.0:
        return 0.0, cx, cy
    return area, cx + mx / area, cy + my / area


@nb.njit(cache=True)
def _disk_cell_weights(x, r, g, c, tri, x0, Jinv):
    """(pairs, 3): overlap area of disk g[p] with cell c[p] times the barycentric
    coordinates of the overlap's centroid in that cell."""
    out = np.zeros((g.shape[0], 3))
    for p in range(g.shape[0]):
        k, K = g[p], c[p]
        area, px, py = disk_triangle(x[k, 0], x[k, 1], r[k], tri[K])
        if area <= 0.0:
            continue
        ex, ey = px - x0[K, 0], py - x0[K, 1]
        l1 = min(max(Jinv[K, 0, 0] * ex + Jinv[K, 0, 1] * ey, 0.0), 1.0)
        l2 = min(max(Jinv[K, 1, 0] * ex + Jinv[K, 1, 1] * ey, 0.0), 1.0)
        l0 = max(1.0 - l1 - l2, 0.0)
        s = l0 + l1 + l2
        out[p, 0] = area * l0 / s
        out[p, 1] = area * l1 / s
        out[p, 2] = area * l2 / s
    return out
