r"""The coupling of distributed grains: each rank spreads and samples its own grains and its ghosts.

One job: :class:`DistributedCoupling` is the :class:`~gransuspension.coupling.Coupling`
of a :class:`~gransuspension.grains.DistributedGrainSolver`, whose ranks hold only
their own grains; nothing is gathered to a rank, no array over all the grains is
reduced. The physics (porosity, Patankar, Eq. 18-23, the grain's own part) is the
base class's, line for line; what changes is who holds which grain and how a
grain's nodal sums are completed.

**Ownership** (:class:`CellOwnership`): a grain belongs to the rank owning the
fluid cell that holds its centre (:meth:`~gransuspension.nodal.NodalMesh.find_cells`
over the owned cells). It replaces the solver's bisection when the coupling is
built (the grains migrate to their cells' owners) and is kept on a restart. After
each fluid step (:meth:`DistributedCoupling.record_step`, not after each grain
part: the forces of the step are rows of the grains as they were) the grains that
left their rank's cells migrate, with the per-grain state the coupling carries
over the steps: the last step's contact force (Eq. 22's prediction) and the
grain's own-part modes (:mod:`gransuspension.selfinduced`). To find where a
grain went, only the grains that left a rank's cells are gathered (one
``allgather`` of their positions); one in no rank's cells stays where it is. A
grain on a face shared by two ranks' cells stays on the rank that holds it (at
the start and on a restart: the lowest rank, as the replicated coupling takes).

**Ghosts** (:class:`~gransuspension.grains.halo.Halo`, made once per step in
:meth:`DistributedCoupling.locate`): a grain's kernel reaches nodes of other
ranks (the smooth kernel's support spans several cells); the owner sends a copy
(centre, diameter, id) to every rank one of whose boxes its reach meets (the
rank's owned nodes for the smooth kernel, its owned cells for the others, in
at most 64 boxes; smooth:
the support radius R_k, computed by the owner from the cell size at the grain;
exact: its radius plus the largest cell's reach; cell: none, the cell's nodes
are the owner's, owned or ghost). Each rank computes the weights of its own
grains and its ghosts over **its owned nodes** (smooth) or **its owned cells**
(cell, exact), each node and each cell being owned by one rank: a grain's weight
on a node is computed once, by one rank. The weights' normalisation (their sum
over all ranks) and the cell size at a ghost are completed by a reverse sum
into the owner and a forward copy back (:meth:`_row_totals`). The kernel
weighs the rows in the order of the grains' ids: each node's sum adds the
same grains in the same order as the replicated coupling's, so on 2 ranks the
fields and forces are bit for bit the replicated grains' (two parts add alike
in either order), and a restart, whose ranks hold their rows in another
order, is bit for bit too. So

- spreading: the values of the own grains are forwarded to their ghosts
  (one ``Alltoallv`` of their rows), each rank sums its rows into its nodes, and
  the fluid's reverse scatter adds the nodes it shares (as for replicated grains);
- sampling: each rank's part of a grain's sum (its nodes) is added into the
  owner's row by one reverse ``Alltoallv`` (:meth:`_row_sums`); the owner
  then holds the whole sample, and computes the grain's force (Eq. 23).

Per step and ghost: ``dim + 2`` floats forward at location (centre, diameter,
id), the cell size and the normalisation back and forth (4), then per spread
its values forward (porosity 1; the fluid's fields ``dim + 2``; the solid flux
``dim + 2``) and per sample its part back (porosity and velocity ``1 + dim``;
velocity and pressure gradient ``2 dim``; the drag coefficient 1; the own
part's overlap 1): ``5 dim + 12`` floats (without the solid flux) in about 11
``Alltoallv``, plus scalar reductions (counts, the largest Patankar number,
the porosity's minimum). The cell boxes are exchanged once.

Identities: the weights of a grain sum to 1 over the ranks whatever the
partition, so the spread volume is the grains' volume and the fluid's drag
minus the grains' to round-off, as with replicated grains
(``tests/mpi/immersed_distributed.py``).
"""

from __future__ import annotations

import numpy as np
from mpi4py import MPI

from gransuspension.coupling import Coupling, CouplingInfo
from gransuspension.grains.halo import Halo, allreduce
from gransuspension.h5state import Keyed
from gransuspension.nodal import partition_of_unity
from gransuspension.validation import described

__all__ = ["CellOwnership", "DistributedCoupling"]


def _reaches(x: np.ndarray, reach: np.ndarray, lo: np.ndarray, hi: np.ndarray, chunk: int = 4096) -> np.ndarray:
    """(n,) whether the ball of ``reach`` [m] around each point of ``x`` (n, dim)
    meets one of the boxes ``lo``, ``hi`` (b, dim) (``chunk`` points at a time)."""
    out = np.zeros(len(x), dtype=bool)
    for s in range(0, len(x), chunk):
        xs = x[s : s + chunk, None]
        gap = np.maximum(np.maximum(lo[None] - xs, xs - hi[None]), 0.0)  # (chunk, b, dim)
        out[s : s + chunk] = ((gap**2).sum(axis=2) < (reach[s : s + chunk] ** 2)[:, None]).any(axis=1)
    return out


class CellOwnership:
    """Grains owned by the rank owning the fluid cell that holds their centre.

    The ownership of a :class:`~gransuspension.grains.DistributedGrainSolver`
    in an immersed scene (in the place of its
    :class:`~gransuspension.grains.partition.Partition`).

    Parameters
    ----------
    mesh_nodes
        the coupling's :class:`~gransuspension.nodal.NodalMesh`.
    comm
        the fluid's (and the grains') ranks.
    guess
        ``guess(n)``: (n,) a local cell to try first for each of this rank's
        ``n`` grains (-1: none), or None.
    """

    def __init__(self, mesh_nodes, comm, guess=None):
        self.mesh_nodes, self.comm, self.guess = mesh_nodes, comm, guess
        self.size, self.dim = comm.size, mesh_nodes.dim

    def owner(self, x: np.ndarray) -> np.ndarray:
        """The owning rank of each of this rank's grains at ``x`` (n, dim) [m]
        (collective): this rank where its cells hold the centre, else the lowest
        rank whose cells do (only these grains' centres are gathered), else
        this rank (outside the mesh)."""
        guess = None if self.guess is None else self.guess(len(x))
        lost = np.flatnonzero(self.mesh_nodes.find_cells(x, guess)[0] < 0)
        out = np.full(len(x), self.comm.rank, dtype=np.int64)
        if self.comm.size == 1:
            return out
        parts = self.comm.allgather(np.ascontiguousarray(x[lost]))
        if not sum(len(p) for p in parts):
            return out
        start = int(sum(len(p) for p in parts[: self.comm.rank]))
        claim = self._lowest(np.concatenate(parts))[start : start + len(lost)]
        out[lost] = np.where(claim < self.size, claim, self.comm.rank)
        return out

    def owner_of_every(self, x: np.ndarray) -> np.ndarray:
        """The owner of each grain when every rank holds every grain (the
        start, a restart; collective, of every grain): the lowest rank whose
        cells hold its centre, rank 0 where none does."""
        claim = self._lowest(np.asarray(x, dtype=float))
        return np.where(claim < self.size, claim, 0)

    def _lowest(self, x: np.ndarray) -> np.ndarray:
        """The lowest rank whose cells hold each point of ``x`` (the same on every rank), ``size`` where none."""
        found = self.mesh_nodes.find_cells(x)[0] >= 0
        claim = np.where(found, self.comm.rank, self.size).astype(np.int64)
        if self.comm.size > 1:
            self.comm.Allreduce(MPI.IN_PLACE, claim, op=MPI.MIN)
        return claim


class DistributedCoupling(Coupling):
    """The :class:`~gransuspension.coupling.Coupling` of distributed grains (module docstring).

    Parameters as :class:`~gransuspension.coupling.Coupling`'s; ``grains`` a
    :class:`~gransuspension.grains.DistributedGrainSolver` over the fluid's
    ranks. Building it re-owns the grains by the fluid's cells (collective).
    """

    def __init__(self, grains, fluid, **kwargs):
        if grains.comm.size != fluid.comm.size or grains.comm.rank != fluid.comm.rank:
            raise described("grains", f"a DistributedGrainSolver on {grains.comm.size} ranks",
                            f"one over the fluid's {fluid.comm.size} ranks, in the same order")  # fmt: skip
        self._halo = None
        self._ownership = None
        super().__init__(grains, fluid, **kwargs)

    # ---------------------------------------------------------- ownership
    def _own_by_cells(self) -> None:
        """Give the grains the ownership by cell and migrate them to it; exchange the cell boxes (once)."""
        gs = self.grains
        self._boxes = self.comm.allgather(self._part_boxes())
        reach = getattr(self.kernel, "cell_reach", 0.0)
        self._cell_reach = float(allreduce(self.comm, reach, "max"))
        self._ownership = CellOwnership(self.mesh_nodes, self.comm, self._guess)
        gs.partition = self._ownership
        gs.migrate_each_step = False
        gs.riders.append(self)
        gs.migrate()

    def _part_boxes(self, bins: int = 64) -> np.ndarray:
        """(b, 2, dim) what another rank's grain must reach to be weighed here, as
        at most ``bins`` boxes [m]: the owned nodes (smooth kernel) or the owned
        cells (each box holding its cells whole), binned on a grid over them."""
        dim, nm = self.dim, self.mesh_nodes
        if self.kernel.kind == "smooth":
            X = self.fluid.Q.tabulate_dof_coordinates()[: nm.n_owned_nodes, None, :dim]  # (n, 1, d)
        else:
            X = nm.mesh.geometry.x[:, :dim][nm.mesh.geometry.dofmaps[0][: nm.n_cells]]  # (C, d+1, d)
        if not len(X):
            return np.zeros((0, 2, dim))
        centre = X.mean(axis=1)
        lo, hi = centre.min(axis=0), centre.max(axis=0)
        k = int(np.ceil(bins ** (1.0 / dim)))
        ijk = np.clip(((centre - lo) / np.maximum(hi - lo, 1e-300) * k).astype(np.int64), 0, k - 1)
        flat = np.ravel_multi_index(tuple(ijk.T), (k,) * dim)
        used, which = np.unique(flat, return_inverse=True)
        boxes = np.empty((len(used), 2, dim))
        boxes[:, 0], boxes[:, 1] = np.inf, -np.inf
        np.minimum.at(boxes[:, 0], which, X.min(axis=1))
        np.maximum.at(boxes[:, 1], which, X.max(axis=1))
        return boxes

    def _guess(self, n: int):
        return self.cell if self.cell.shape[0] == n and self._revision == self.grains.grains.revision else None

    def grain_rows(self) -> dict:
        """The per-grain state that travels with a migrating grain: its local cell
        (a guess on its rank), the last step's contact force, its own-part modes;
        the arrays that every rank has (collective: one allgather of their names)."""
        gr = self.grains.grains
        n = gr.n
        rows = {}
        if self._guess(n) is not None:
            rows.update(cell=self.cell, rank=np.full(n, self.comm.rank))
        rec = getattr(self, "_contact", None)
        if rec is not None and rec[0] == gr.revision and rec[1].shape[0] == n:
            rows["contact"] = rec[1]
        if self.self_induced is not None:
            rows.update({"si:" + k: v for k, v in self.self_induced.grain_rows(n).items()})
        names = set.intersection(*(set(r) for r in self.comm.allgather(sorted(rows))))
        return {k: v for k, v in rows.items() if k in names}

    def put_grain_rows(self, rows: dict) -> None:
        """Take the rows of :meth:`grain_rows` in the grains' new order (after a migration)."""
        gr = self.grains.grains
        if "cell" in rows:
            self.cell = np.where(rows["rank"] == self.comm.rank, rows["cell"], -1)
            self.bary = np.zeros((gr.n, self.dim + 1))
            self._revision = gr.revision
        if "contact" in rows:
            self._contact = (gr.revision, rows["contact"])
        if self.self_induced is not None:
            self.self_induced.put_grain_rows({k[3:]: v for k, v in rows.items() if k.startswith("si:")}, gr.revision)

    # ------------------------------------------------------------ location
    def locate(self) -> int:
        """Find the own grains' cells (last step's cell first), send the
        ghosts their kernels reach, and weigh the nodes of this rank's own
        grains and its ghosts (collective). Returns the number of relocated grains."""
        if self._ownership is None:
            self._own_by_cells()
        gr = self.grains.grains
        n, dim = gr.n, self.dim
        if self._guess(n) is None:
            self.cell = np.full(n, -1, dtype=np.int64)
            self.bary = np.zeros((n, dim + 1))
            self._revision = gr.revision
        cell, lam, searched = self.find_cells(gr.x, self.cell)
        found = cell >= 0
        self.cell = cell
        self.bary[found] = partition_of_unity(lam[found])
        self.active = found
        owned = np.flatnonzero(found)
        d = 2.0 * gr.r
        if self.kernel.kind == "smooth":
            reach = self.kernel.support_radius(d, cell, self.bary, owned, total=lambda a: a)
        elif self.kernel.kind == "exact":
            reach = np.where(found, 0.5 * d + self._cell_reach, 0.0)
        else:
            reach = np.zeros(n)
        self._halo = Halo.from_send(self.comm, self._ghost_sends(gr.x, reach))
        ghost = self._halo.forward(np.column_stack([gr.x, d, gr.ids]))
        g = self._halo.n_ghosts
        # the kernel weighs the rows in the order of the grains' ids: each node's sums then add the grains
        # in the order the replicated coupling does, whatever rows a rank holds (bit for bit on 2 ranks)
        order = np.argsort(np.concatenate([gr.ids, ghost[:, dim + 1].astype(np.int64)]), kind="stable")
        where = np.empty_like(order)
        where[order] = np.arange(order.size)
        x = np.vstack([gr.x, ghost[:, :dim]])[order]
        cells = np.concatenate([cell, np.full(g, -1, dtype=np.int64)])[order]
        bary = np.vstack([self.bary, np.zeros((g, dim + 1))])[order]

        def total(a):  # the rows' sums over the ranks, in the sorted order
            return self._row_totals(a[where])[order]

        w = self.kernel.weights(x, np.concatenate([d, ghost[:, dim]])[order], cells, bary, np.sort(where[owned]),
                                total=total)  # fmt: skip
        self.node_weights = w._replace(grain=order[w.grain])
        return int(allreduce(self.comm, searched, "sum"))

    def _ghost_sends(self, x: np.ndarray, reach: np.ndarray) -> list:
        """For each rank q, the own grains whose reach meets one of q's cell boxes
        (:meth:`_part_boxes`; first their union's box; none to this rank)."""
        send = []
        live = np.flatnonzero(reach > 0)
        for q, boxes in enumerate(self._boxes):
            if q == self.comm.rank or not len(live) or not len(boxes):
                send.append(np.zeros(0, dtype=np.int64))
                continue
            near = live[_reaches(x[live], reach[live], boxes.min(axis=0)[None, 0], boxes.max(axis=0)[None, 1])]
            send.append(near[_reaches(x[near], reach[near], boxes[:, 0], boxes[:, 1])])
        return send

    def outside(self, x: np.ndarray, guess: np.ndarray | None = None) -> np.ndarray:
        """Indices of this rank's grains at ``x`` that no rank's cells hold: those
        its own cells do not (a grain in another rank's cell has migrated there)."""
        return np.flatnonzero(self.find_cells(x, guess)[0] < 0)

    # ------------------------------------------------- the kernel's rows
    def _rows(self, values: np.ndarray) -> np.ndarray:
        """The own grains' ``values`` and their ghosts' copies (collective)."""
        values = np.asarray(values, dtype=float)
        return np.concatenate([values, self._halo.forward(values)])

    def _n_rows(self) -> int:
        return self.grains.grains.n + self._halo.n_ghosts

    def _row_sums(self, a: np.ndarray) -> np.ndarray:
        """(n, ...) each own grain's sum of the rows' parts ``a`` (n + ghosts, ...)
        over the ranks: its ghosts' parts added into it (collective)."""
        n = self.grains.grains.n
        out = np.array(a[:n], dtype=float, copy=True)
        self._halo.reverse_add(a[n:], out)
        return out

    def _row_totals(self, a: np.ndarray) -> np.ndarray:
        """The sums of :meth:`_row_sums` on the own rows and on their ghosts (collective)."""
        own = self._row_sums(a)
        return np.concatenate([own, self._halo.forward(own)])

    def _sum_over_ranks(self, a: np.ndarray) -> np.ndarray:
        return np.array(a, copy=True)  # each grain's values are its owner's only

    # ------------------------------------------------------------------ step
    def prepare(self, dt: float, extra_forces: np.ndarray | None = None) -> CouplingInfo:
        """:meth:`Coupling.prepare` over the own grains; the counts of the info over all ranks."""
        info = super().prepare(dt, extra_forces)
        located, outside = allreduce(self.comm, np.array([info.located, info.outside], dtype=float), "sum")
        self.last_info = info._replace(located=int(located), outside=int(outside))
        return self.last_info

    def record_step(self, dt: float, u_before: np.ndarray, forces: np.ndarray | None) -> None:
        """:meth:`Coupling.record_step`, then the grains that left their rank's
        cells migrate with their state (collective)."""
        super().record_step(dt, u_before, forces)
        self.grains.migrate()

    def contact_forces(self) -> np.ndarray:
        """(n, dim) the own grains' mean contact force [N] over the last step (0 before one)."""
        gr = self.grains.grains
        rec = getattr(self, "_contact", None)
        ok = rec is not None and rec[0] == gr.revision and rec[1].shape[0] == gr.n
        return rec[1] if ok else np.zeros((gr.n, self.dim))

    # ---------------------------------------------------------- checkpoints
    def state_dict(self) -> dict:
        """The coupling's state between steps, this rank's rows keyed by grain id
        (:class:`~gransuspension.h5state.Keyed`, nothing gathered): the last
        step's contact forces and the own-part modes; the info, the warning flag."""
        from gransuspension.checkpoint import plain_record

        gr = self.grains.grains
        rows = self.grain_rows()
        every = lambda ok: bool(allreduce(self.comm, bool(ok), "and"))  # noqa: E731
        contact = Keyed(gr.ids, {"f": rows["contact"]}, self.comm) if every("contact" in rows) else None
        si = None
        if self.self_induced is not None:
            own = {k[3:]: v for k, v in rows.items() if k.startswith("si:")}
            if every("drag" in own and "pending_R" in own):  # every array, the pending prediction's too
                si = {"rows": Keyed(gr.ids, own, self.comm), "pending_dt": float(self.self_induced.pending[0])}
        table = None if self.own_response is None else self.own_response.state_dict()
        return {"distributed": True, "contact": contact, "self_induced": si, "own_response": table,
                "warned": bool(self._warned),
                "last_info": plain_record(self.last_info)}  # fmt: skip

    def load_state_dict(self, state: dict) -> None:
        """Put back a :meth:`state_dict` (read from a checkpoint of any number of
        ranks): each rank takes the rows of the grains it owns now."""
        if not state.get("distributed"):
            raise ValueError("coupling state of replicated grains: restart it with a GrainSolver")
        gr = self.grains.grains
        info = state["last_info"]
        self.last_info = None if info is None else CouplingInfo(**info)
        self._warned = bool(state["warned"])
        self._grad_p_step = -1
        self.__dict__.pop("_contact", None)
        got = None if state["contact"] is None else state["contact"].take(gr.ids)
        if got is not None:
            self._contact = (gr.revision, got["f"])
        si = self.self_induced
        if si is not None:
            got = None if state["self_induced"] is None else state["self_induced"]["rows"].take(gr.ids)
            dt = None if got is None else state["self_induced"]["pending_dt"]
            si.put_grain_rows(got or {}, gr.revision, pending_dt=dt)
            self.own_response.load_state_dict(state.get("own_response"))
