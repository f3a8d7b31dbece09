"""Grains distributed over MPI ranks: each rank holds and solves its own part.

:class:`DistributedGrainSolver` is a :class:`~gransuspension.grains.GrainSolver`
whose :class:`~gransuspension.grains.Grains` are only the grains this rank
owns; memory and contact work per rank fall with the number of ranks.

**Ownership.** A :class:`~gransuspension.grains.partition.Partition` of space
(recursive coordinate bisection of the free grains, deterministic: fixed ones
weigh nothing, they are not solved for) gives each grain an owner. After each
step the grains that left a rank's box migrate to their new owner with their
identity (``Grains.ids``), velocity, rotation and the warm-start impulses of
their contacts; the bisection is made again when the
largest rank holds more than ``rebalance`` times the mean number of free grains.
In an immersed scene the coupling replaces the bisection by the fluid's cells
(:class:`~gransuspension.distcoupling.CellOwnership`) and migrates the grains
once per fluid step, with its own per-grain state (``riders``).

**Ghosts.** In each part of a step every rank receives copies of the other
ranks' grains within ``2 r_max + alert`` of its own
(:class:`~gransuspension.grains.halo.Halo`), so that it sees every contact of
its grains. A grain-grain contact is solved by the owner of the grain of the
smaller id, a boundary contact by the grain's owner: each contact once.

**The contact solve across ranks** is the non-overlapping domain
decomposition of NSCD of Visseq, Martin, Iceta, Azema, Dureisseix and Alart
(Comput. Mech. 49, 2012, "Dense granular dynamics analysis by a domain
decomposition approach"; after Renouf, Dubois & Alart, J. Comput. Appl.
Math. 168, 2004): each rank runs a Gauss-Seidel sweep over its own contacts
(the kernel of :func:`~gransuspension.grains.nscd.solve_contacts`); a grain
touched by contacts of ``n_b`` ranks is given the mass ``m / n_b`` on each of
them, and after every sweep its copies are glued: its velocity becomes the
mean of the copies' (the sum of every rank's impulses on it divided by its
mass: momentum is conserved), sent back to every copy. The fixed point is the
NSCD solution (the projections of the contact laws do not depend on the
masses that scale them). Convergence is the serial test, Eq. 15, over all
ranks: a whole sweep in which no contact of any rank changed by more than
zeta (an allreduce after each sweep), so interface contacts converge to the
same criterion as interior ones. Not converged within ``max_sweeps`` sweeps:
the part is split as in the serial solver (the decision is global).
With ``solver="anderson"`` (the default) every two sweeps are combined by
Anderson's method over the impulses of all ranks (the products of the
combination summed over the ranks: every rank takes the same decision), as
:func:`~gransuspension.grains.nscd.solve_contacts_anderson` does on one;
its region phase is not used across ranks. ``solver="queue"``: plain sweeps.

**Boundaries** are replicated; their contact impulses (Eq. 24) are summed
over the ranks after each part, so ``Boundaries.force`` is the same on every
rank.

**Checkpoints** (:meth:`state_dict`, collective): each rank's grains keyed by
id and its warm-start impulses by contact, nothing gathered; a checkpoint
holds every rank's piece, :func:`whole_state` joins them by id into the layout
of :meth:`GrainSolver.state_dict`: a checkpoint of N ranks restarts on any
number of ranks, or on one with :class:`GrainSolver`.

Reductions and the ghost exchange are collective: every rank calls
:meth:`step` with the same ``dt`` (a rank with no grains too).
"""

from __future__ import annotations

import numba as nb
import numpy as np

from gransuspension.grains.anderson import (
    _GIVE_UP,
    ANDERSON_DEPTH,
    ANDERSON_EVERY,
    ANDERSON_RESTART,
    ANDERSON_STALL,
    WORKING_WIDEN,
    combine,
    history_step,
    new_history,
    residual_products,
    start_history,
    working_set,
)
from gransuspension.grains.boundaries import KIND_GRAIN
from gransuspension.grains.contacts import contact_gaps, warm_start
from gransuspension.grains.halo import Halo, allreduce, exchange_rows
from gransuspension.grains.nscd import (
    apply_impulses,
    contact_adjacency,
    grain_rows,
    pack_contacts,
    sweep_contacts,
    unpack_contacts,
)
from gransuspension.grains.partition import Partition
from gransuspension.grains.records import ContactSet, empty_contacts
from gransuspension.grains.solver import GrainSolver
from gransuspension.validation import invalid, real_array

#: the contact solvers that run over ranks (the others, e.g. "apgd", on one rank only)
DISTRIBUTED_SOLVERS = ("anderson", "queue")

__all__ = ["DistributedGrainSolver"]

#: a boundary partner's key: this offset plus its entity (or plane) index; grain ids stay below it
_BOUNDARY = 1 << 31


def _work(fixed: np.ndarray) -> np.ndarray:
    """The bisection's weight of each grain: 1 for a free grain, 0 for a fixed one (a fixed grain is
    not solved for, and its contacts with other fixed grains are not made). Measured on the 6.6k
    channel on 2 ranks: by grain count the lower rank held the bed's 308 fixed grains, 3015 free
    against 3328, and the other rank waited at every exchange."""
    return (~np.asarray(fixed, dtype=bool)).astype(np.int64)


@nb.njit(cache=True)
def _glue_send(G, gv, rows, own0, ghost_l, ghost0, change, sendbuf, sd, offsets, vote):
    """The glue's first half: ``change`` (n_shared, gv) = the shared grains' rows
    of ``G`` minus their start, and the reverse message to each rank q at
    ``sd[q]``: the vote, then its ghosts' changes (rows ``offsets[q]`` to
    ``offsets[q + 1]``)."""
    for i in range(rows.shape[0]):
        for d in range(gv):
            change[i, d] = G[rows[i], d] - own0[i, d]
    for q in range(sd.shape[0]):
        k = sd[q]
        sendbuf[k] = vote
        k += 1
        for j in range(offsets[q], offsets[q + 1]):
            for d in range(gv):
                sendbuf[k] = G[ghost_l[j], d] - ghost0[j, d]
                k += 1


@nb.njit(cache=True)
def _glue_apply(G, gv, rows, own0, change, inv, recv, rd, pos, pos_start, fwd):
    """The glue's second half: add each rank's message (its vote first) to the
    shared grains it names, rank by rank; ``own0`` becomes the new rows
    ``own0 + change inv``, written into ``G``; ``fwd`` the forward message (the
    new rows of ``pos``, rank by rank). Returns whether every rank voted converged."""
    every = True
    for q in range(rd.shape[0]):
        k = rd[q]
        if recv[k] <= 0.0:
            every = False
        k += 1
        for m in range(pos_start[q], pos_start[q + 1]):
            i = pos[m]
            for d in range(gv):
                change[i, d] = change[i, d] + recv[k]
                k += 1
    for i in range(rows.shape[0]):
        for d in range(gv):
            v = own0[i, d] + change[i, d] * inv[i, 0]
            own0[i, d] = v
            G[rows[i], d] = v
    k = 0
    for m in range(pos.shape[0]):
        for d in range(gv):
            fwd[k] = own0[pos[m], d]
            k += 1
    return every


@nb.njit(cache=True)
def _glue_receive(G, gv, ghost_l, ghost0, recv):
    """The ghosts get their owners' new rows (``recv``, by source rank), also their new start."""
    k = 0
    for j in range(ghost_l.shape[0]):
        for d in range(gv):
            ghost0[j, d] = recv[k]
            G[ghost_l[j], d] = recv[k]
            k += 1


class _Glue:
    """After a sweep, the velocity row ``G[:, :gv]`` (u, r omega) of each grain
    that has copies on other ranks becomes its start value plus the mean of
    the changes its copies made (``share`` copies touched it; the ghosts'
    changes summed on the owner), and the ghosts get the owner's row again.
    Only the interface rows are touched (a grain without copies keeps what
    its one rank made of it). The packing and unpacking are Numba kernels
    over buffers and plans made once per part: a sweep's glue is two
    ``Alltoallv`` and three passes over the interface rows."""

    def __init__(self, G, gv, halo, own_l, ghost_l, share_own):
        self.G, self.gv, self.halo, self.ghost_l = G, gv, halo, np.ascontiguousarray(ghost_l, dtype=np.int64)
        self.n_own = len(own_l)
        self.shared = np.unique(np.concatenate([np.zeros(0, dtype=np.int64), *halo.send]))  # own, with copies
        pos = [np.searchsorted(self.shared, q) for q in halo.send]  # each rank's grains in ``shared``
        self.pos = np.concatenate([np.zeros(0, dtype=np.int64), *pos]).astype(np.int64)
        self.pos_start = np.concatenate([[0], np.cumsum([len(p) for p in pos])]).astype(np.int64)
        self.rows = np.ascontiguousarray(own_l[self.shared], dtype=np.int64)
        self.inv = np.ascontiguousarray((1.0 / share_own[self.shared])[:, None])
        self.own0 = np.ascontiguousarray(G[self.rows, :gv])
        self.ghost0 = np.ascontiguousarray(G[self.ghost_l, :gv])
        self.change = np.empty((len(self.rows), gv))
        self.reverse = halo.reverse_plan(gv, pos)
        self.forward = halo.forward_plan(gv, pos)
        self.offsets = np.ascontiguousarray(halo.offsets, dtype=np.int64)
        self.sendbuf = np.empty(self.reverse[4])
        self.fwd = np.empty(self.forward[4])

    def __call__(self, converged: bool = True) -> bool:
        """Glue; ``converged``: this rank's last sweep passed Eq. 15. Returns
        whether every rank's did (voted in the same messages)."""
        G, gv, rev = self.G, self.gv, self.reverse
        _glue_send(G, gv, self.rows, self.own0, self.ghost_l, self.ghost0, self.change, self.sendbuf, rev[1],
                   self.offsets, 1.0 if converged else 0.0)  # fmt: skip
        back = self.halo.exchange(self.sendbuf, rev)
        every = _glue_apply(G, gv, self.rows, self.own0, self.change, self.inv, back, rev[3], self.pos,
                            self.pos_start, self.fwd)  # fmt: skip
        _glue_receive(G, gv, self.ghost_l, self.ghost0, self.halo.exchange(self.fwd, self.forward))
        return bool(every)


class _OutputView:
    """The gathered grains of :meth:`DistributedGrainSolver.output_view`."""

    def __init__(self, grains, time, network):
        self.grains, self.time, self._network = grains, time, network

    def contact_forces(self):
        """(a, b, force (M, dim) [N]): the active grain-grain contacts, as indices of ``grains``."""
        return self._network


class DistributedGrainSolver(GrainSolver):
    """A :class:`GrainSolver` over the grains of this MPI rank (module docstring).

    Why one class of ~360 lines: the ownership, the ghosts, the migration and
    the solve across ranks all read and write the one partition of the grains
    and their warm-start impulses by key, which its checkpoints keep; the
    boxes are :mod:`~gransuspension.grains.partition`'s, the sweeps
    :mod:`~gransuspension.grains.nscd`'s and Anderson's combination
    :mod:`~gransuspension.grains.anderson`'s.

    Parameters
    ----------
    grains: every grain of the scene, the same on every rank (as a scene
        builds them); the solver keeps this rank's own (modified in place).
    boundaries: as :class:`GrainSolver` (the same on every rank).
    comm: the ranks (default ``MPI.COMM_WORLD``).
    partition: a :class:`~gransuspension.grains.partition.Partition` of
        ``comm.size`` boxes; default the bisection of the free grains.
    rebalance: bisect again when the largest rank holds more than this times
        the mean number of free grains (>= 1; ``inf``: never).
    Other keywords: :class:`GrainSolver`'s (``solver``: ``"anderson"``,
    sweeps combined by Anderson's method across the ranks, or ``"queue"``,
    plain sweeps; see the module docstring).
    """

    def __init__(self, grains, boundaries=None, *, comm=None, partition=None, rebalance: float = 1.5, **kwargs):
        from mpi4py import MPI

        self.comm = MPI.COMM_WORLD if comm is None else comm
        rebalance = float(real_array("rebalance", rebalance, shape=(), finite=False))
        if not rebalance >= 1.0:
            raise invalid("rebalance", rebalance, "a number >= 1 [-] (inf: never)",
                          "the largest rank's grains over the mean number per rank")  # fmt: skip
        self.rebalance = rebalance
        super().__init__(grains, boundaries, **kwargs)
        if self.solver not in DISTRIBUTED_SOLVERS:
            raise invalid("solver", self.solver, f"one of {DISTRIBUTED_SOLVERS} over MPI ranks")
        n_all = allreduce(self.comm, grains.n, "max")
        n_min = allreduce(self.comm, grains.n, "min")
        if n_min != n_all:
            raise invalid("grains", f"from {n_min} to {n_all} grains on the ranks",
                          "the same grains on every rank when the solver is built")  # fmt: skip
        if partition is None:
            partition = self._bisect(grains.x, grains.fixed)
        if partition.size != self.comm.size or partition.dim != self.dim:
            raise invalid("partition", f"{partition.size} boxes in {partition.dim}D",
                          f"{self.comm.size} boxes (one per rank) in {self.dim}D")  # fmt: skip
        self.partition = partition
        self._warm = None  # (key, pn, pt, h): the last part's impulses by (smaller id, partner) key
        #: the last part's exchange on this rank: ghosts received, own grains sent as ghosts, sweeps, and the
        #: bytes this rank sends and receives per sweep (the interface velocities, both ways)
        self.exchange = {"ghosts": 0, "sent": 0, "sweeps": 0, "bytes_per_sweep": 0}
        self._overlap = 0.0
        self._solve_bytes = 0
        self._local_ids = np.zeros(0, dtype=np.int64)
        #: migrate after each :meth:`step` (an immersed scene's coupling migrates once per fluid step instead)
        self.migrate_each_step = True
        #: objects whose per-grain rows travel with the grains (``grain_rows() -> dict``, ``put_grain_rows(rows)``)
        self.riders: list = []
        self._keep_own()

    # ------------------------------------------------------------ helpers
    def _reduce(self, value, op: str):
        return allreduce(self.comm, value, op)

    def _keep_own(self) -> None:
        """Drop the grains (and warm-start contacts) this rank does not own."""
        gr = self.grains
        # every rank holds every grain here: an ownership by the fluid's cells settles shared faces
        gone = getattr(self.partition, "owner_of_every", self.partition.owner)(gr.x) != self.comm.rank
        if self._warm is not None:
            key, pn, pt, h = self._warm
            mine = np.isin(key >> 32, gr.ids[~gone])
            self._warm = (key[mine], pn[mine], pt[mine], h)
        gr.remove(gone)
        gr.take_index_map()
        self._revision = gr.revision
        self._prev = None

    # ------------------------------------------------------------ stepping
    def step(self, dt: float, forces=None):
        """:meth:`GrainSolver.step` over this rank's grains (``forces``: theirs,
        (n, dim) [N]), then the grains that left the rank's box migrate.
        Collective; the report's counts are over all ranks."""
        report = super().step(dt, forces)
        if self.migrate_each_step:
            self.migrate()
        return report

    def _advance(self, h, zeta, depth, accel, invm, stats):
        gr = self.grains
        bd = self.boundaries
        dim = self.dim
        nw = 1 if dim == 2 else 3
        gv = dim + nw  # velocity columns of a grain row: u, r omega
        gi = gv  # then 1/m, r^2/I
        n = gr.n
        u0 = gr.u.copy()
        w0 = gr.omega.copy()
        gr.u += h * accel
        omega = gr.omega.reshape(n, nw)
        # ghosts: copies of the other ranks' grains within reach of a contact
        rmax = float(self._reduce(float(gr.r.max()) if n else 0.0, "max"))
        halo = Halo(self.comm, gr.x, 2.0 * rmax + self._alert())
        own = np.column_stack([gr.x, gr.u, omega, gr.r, invm, gr.inverse_inertia, gr.fixed, gr.material, gr.ids])
        ghost = halo.forward(own)
        rows = np.concatenate([own, ghost])
        order = np.argsort(rows[:, -1], kind="stable")  # local rows by id: a < b in a contact means id_a < id_b
        rows = rows[order]
        nl = len(rows)
        where = np.empty(nl, dtype=np.int64)
        where[order] = np.arange(nl)
        own_l, ghost_l = where[:n], where[n:]
        is_own = np.zeros(nl, dtype=bool)
        is_own[own_l] = True
        X, U, OM = rows[:, :dim], rows[:, dim : 2 * dim], rows[:, 2 * dim : 2 * dim + nw]
        R, IM, II = rows[:, gv + dim], rows[:, gv + dim + 1], rows[:, gv + dim + 2]
        FIX, MAT = rows[:, gv + dim + 3] > 0, rows[:, gv + dim + 4].astype(np.int64)
        ids = rows[:, -1].astype(np.int64)
        # this rank's contacts: those whose first grain (the smaller id) it owns
        c = self.detect_contacts(np.ascontiguousarray(X), np.ascontiguousarray(R), FIX)
        keep = is_own[c.a]
        c = ContactSet(c.a[keep], c.code[keep], c.kind[keep], c.group[keep], c.normal[keep], c.gap[keep],
                       c.pn[keep], c.pt[keep], h, nl)  # fmt: skip
        m = len(c)
        key = self._keys(c, ids, nl)
        if self._warm is not None and m:
            wkey, wpn, wpt, wh = self._warm
            pn, pt = warm_start(key, wkey, wpn, wpt, c.normal, h / wh)
        else:
            pn, pt = np.zeros(m), np.zeros((m, dim))
        c.pn, c.pt = pn, pt
        mu = self._contact_friction(c, MAT)
        bvel = bd.velocity(self.time)
        G = grain_rows(np.ascontiguousarray(U), np.ascontiguousarray(OM), IM, II, R, bvel.reshape(-1, dim),
                       self.rotations)  # fmt: skip
        # a grain touched by the contacts of n_b ranks has mass m / n_b on each (Visseq et al. 2012)
        touched = np.zeros(nl)
        ends_a = c.a
        ends_b = c.code[c.kind == KIND_GRAIN]
        touched[ends_a] = 1.0
        touched[ends_b] = 1.0
        share_own = touched[own_l].copy()
        halo.reverse_add(touched[ghost_l], share_own)
        share = np.ones(nl)
        share[own_l] = np.maximum(share_own, 1.0)
        share[ghost_l] = halo.forward(share[own_l])
        G[:nl, gi] *= share
        G[:nl, gi + 1] *= share
        C, ends = pack_contacts(c.a, c.code, c.kind, c.group, c.normal, self._effective_gap(c.gap, zeta), mu, pn, pt,
                                G, nl, h)  # fmt: skip
        glue = _Glue(G, gv, halo, own_l, ghost_l, share[own_l])
        apply_impulses(C, ends, G)
        glue()
        ok, sweeps = self._solve_across_ranks(C, ends, G, zeta / h, glue, self._working_margin(h, accel))
        if self._split_unconverged(ok, sweeps * m, h, zeta, depth, accel, invm, stats, u0, w0):
            return
        unpack_contacts(C, pn, pt)
        gr.u[:] = G[own_l, :dim]
        omega[:] = G[own_l, dim:gv] / gr.r[:, None]
        gr.x += h * gr.u
        if len(bvel):
            self._move_boundaries(h, bvel)
            acc = np.zeros((len(bd.groups), dim))
            nb = c.kind != KIND_GRAIN
            np.add.at(acc, c.group[nb], pn[nb, None] * c.normal[nb] + pt[nb])
            acc = self._reduce(acc, "sum")
            for i, grp in enumerate(bd.groups):
                grp.impulse += acc[i]
        # the largest overlap at the end of the part (ghosts moved with their glued velocities)
        if m:
            disp = bd.displacement() if bd.groups else np.zeros((1, dim))
            gaps = contact_gaps(X + h * G[:nl, :dim], R, c.a, c.code, c.kind, bd.points, bd.entity_nodes, disp,
                                bd.entity_group, bd.plane_point, bd.plane_normal, bd.plane_group)  # fmt: skip
            self._overlap = float(max(0.0, -gaps.min()))
        else:
            self._overlap = 0.0
        self.time += h
        self.contacts = c
        self._local_ids = ids
        self._warm = (key, pn, pt, h)
        self.exchange = {
            "ghosts": int(halo.n_ghosts),
            "sent": int(sum(len(q) for q in halo.send)),
            "sweeps": sweeps,
            "bytes_per_sweep": int(2 * 8 * gv * (halo.n_ghosts + sum(len(q) for q in halo.send))),
        }
        self._part_bytes = int(rows.nbytes + G.nbytes + C.nbytes + ends.nbytes + self._solve_bytes
                               + key.nbytes + pn.nbytes + pt.nbytes + c.normal.nbytes + c.gap.nbytes)  # fmt: skip

    def _solve_across_ranks(self, C, ends, G, zh, glue, margin=np.inf) -> tuple[bool, int]:
        """The contact solve of a part over every rank: sweeps over this rank's
        contacts, the interface velocities glued after each one, until a sweep
        passes Eq. 15 on every rank or ``max_sweeps``. With
        ``solver="anderson"`` (default) every ``ANDERSON_EVERY`` sweeps are
        combined by Anderson's method (:mod:`~gransuspension.grains.anderson`)
        over the impulses of all ranks: the residual's products are summed
        over the ranks (one allreduce of ``1 + 2 depth`` numbers), so every
        rank takes the same decision and the same coefficients, and applies
        the combination to its own contacts, glued as a sweep is. The sweeps
        and combinations go over each rank's working set (``margin`` [m/s]:
        :func:`~gransuspension.grains.anderson.working_set`); once a sweep
        passes on every rank, one over every contact verifies it, and if that
        one fails on a rank the working sets are made again with a margin
        ``WORKING_WIDEN`` times wider (the votes decide, so every rank
        agrees). ``solver="queue"``: plain sweeps over every contact.
        Returns (converged, sweeps: the passes, each with its exchange)."""
        m = C.shape[0]
        dim = self.dim
        adj_start, adj = contact_adjacency(ends, G, dim)
        order = np.arange(m, dtype=np.int32)  # every contact of this rank, in order (made once per part)
        off = np.empty(m, dtype=np.int32)
        if self.solver not in DISTRIBUTED_SOLVERS:
            raise invalid("solver", self.solver, f"one of {DISTRIBUTED_SOLVERS} over MPI ranks")
        accelerate = self.solver == "anderson"
        if not accelerate:
            margin = np.inf
        work = order if margin == np.inf else working_set(C, ends, G, margin)
        if accelerate:
            L = m * (2 if dim == 2 else 4)
            dX = np.empty((ANDERSON_DEPTH, L), dtype=np.float32)
            dF = np.empty((ANDERSON_DEPTH, L), dtype=np.float32)
            x, g, f = np.empty(L), np.empty(L), np.empty(L)
            hist, A, products = new_history(ANDERSON_DEPTH)
            start_history(C, work, x, hist)
        # the solve's own memory: the contacts of each grain, the Anderson history
        self._solve_bytes = adj_start.nbytes + adj.nbytes + (dX.nbytes + dF.nbytes + 3 * x.nbytes if accelerate else 0)
        sweeps = 0
        verifying = False  # this sweep goes over every contact, to verify the working sets' answer
        while sweeps < self.max_sweeps:
            mine = sweep_contacts(C, ends, G, zh, adj_start, adj, order if verifying else work, off)
            sweeps += 1
            if glue(bool(mine)):  # every rank's sweep passed Eq. 15
                if verifying or margin == np.inf:
                    return True, sweeps
                verifying = True
                continue
            if verifying:  # a contact left out closed on some rank: wider working sets, a fresh history
                verifying = False
                margin = max(WORKING_WIDEN * margin, zh)  # (from 0: the tolerance's velocity)
                work = working_set(C, ends, G, margin)
                if accelerate:
                    start_history(C, work, x, hist)
                continue
            if not accelerate or sweeps % ANDERSON_EVERY:
                continue
            residual_products(C, work, x, g, f, dX, dF, hist, products)
            products = self._reduce(products, "sum")
            what, gamma = history_step(hist, A, products, ANDERSON_RESTART, ANDERSON_STALL)
            if what == _GIVE_UP:  # the combinations stopped helping: plain sweeps from here
                accelerate = False
                continue
            combine(C, ends, G, work, x, g, dX, hist, what, gamma)
            glue()  # the combination's changes of the interface grains, as a sweep's (no vote)
        return False, sweeps

    @staticmethod
    def _keys(c: ContactSet, ids: np.ndarray, nl: int) -> np.ndarray:
        """Each contact's key ``id_a << 32 | partner`` (partner: the other
        grain's id, or ``_BOUNDARY`` + its boundary entity): sorted as the
        contacts are when the local rows are sorted by id."""
        grain = c.kind == KIND_GRAIN
        partner = np.where(grain, ids[np.minimum(c.code, nl - 1)] if nl else 0, _BOUNDARY + c.code - nl)
        return (ids[c.a] << 32) | partner if len(c) else np.zeros(0, dtype=np.int64)

    def _max_overlap(self) -> float:
        return self._overlap

    def migrate(self) -> None:
        """Send the grains that left this rank's part to their owner, with their
        warm-start impulses and the riders' rows; bisect again first if the ranks
        are out of balance (``rebalance``; not with an ownership by the fluid's
        cells). Collective; called by :meth:`step` (immersed: by the coupling)."""
        gr = self.grains
        size = self.comm.size
        work = _work(gr.fixed)
        total = self._reduce(int(work.sum()), "sum")
        if (size > 1 and total and isinstance(self.partition, Partition)
                and self._reduce(int(work.sum()), "max") > self.rebalance * total / size):  # fmt: skip
            self.partition = Partition.rcb(self.comm, gr.x, work)
        dest = self.partition.owner(gr.x)
        leave = dest != self.comm.rank
        if not self._reduce(int(leave.any()), "max"):
            return
        rows = gr.rows(leave)
        carried = [r.grain_rows() for r in self.riders]
        for i, c in enumerate(carried):
            rows.update({f"{i}:{k}": v[leave] for k, v in c.items()})
        got = exchange_rows(self.comm, dest[leave], rows)
        if self._warm is not None:
            key, pn, pt, h = self._warm
            lid = gr.ids[leave]
            srt = np.argsort(lid)
            first = key >> 32
            pos = np.minimum(np.searchsorted(lid[srt], first), max(len(lid) - 1, 0))
            goes = (lid[srt][pos] == first) if len(lid) else np.zeros(len(key), dtype=bool)
            wdest = np.full(len(key), self.comm.rank, dtype=np.int64)
            wdest[goes] = dest[leave][srt][pos[goes]]
            w = exchange_rows(self.comm, wdest, {"key": key, "pn": pn, "pt": pt})
            s = np.argsort(w["key"], kind="stable")
            self._warm = (w["key"][s], w["pn"][s], w["pt"][s], h)
        gr.remove(leave)
        gr.extend(got)
        gr.take_index_map()
        self._revision = gr.revision
        for i, (r, c) in enumerate(zip(self.riders, carried)):  # in the grains' new order
            r.put_grain_rows({k: np.concatenate([v[~leave], got[f"{i}:{k}"]]) for k, v in c.items()})

    # ------------------------------------------------------------- outputs
    def contact_forces(self):
        """Grain-grain contacts of this rank's last part: (id_a, id_b, force
        (M, dim) [N]) with only active contacts (the force on ``b``); ids, not
        indices (the rank's grains are a part of the scene)."""
        c = self.contacts
        sel = (c.kind == KIND_GRAIN) & (c.pn > 0)
        ids = self._local_ids
        return ids[c.a[sel]], ids[c.code[sel]], c.force[sel]

    def grain_bytes(self) -> int:
        """Bytes of this rank's grain arrays: its grains, and in the last part its
        ghosts and its grains' rows, its contacts' rows and warm-start impulses
        (the arrays, not the process)."""
        return self.grains.nbytes + getattr(self, "_part_bytes", 0)

    def output_view(self):
        """Every grain gathered by id on rank 0, for the outputs: an object with
        ``grains`` (a :class:`Grains`), ``time`` and ``contact_forces()``
        (indices of those grains); None on the other ranks. Collective."""
        rows = self.gather_grains()
        a, b, f = self.contact_forces()
        net = self.comm.gather((a, b, f), root=0)
        if self.comm.rank != 0:
            return None
        from gransuspension.grains.state import Grains

        grains = Grains(self.dim)
        grains.extend(rows)
        ia = np.concatenate([p[0] for p in net])
        ib = np.concatenate([p[1] for p in net])
        force = np.concatenate([p[2] for p in net]).reshape(-1, self.dim)
        index = (np.searchsorted(rows["ids"], ia), np.searchsorted(rows["ids"], ib), force)
        return _OutputView(grains, self.time, index)

    def warm_start_impulses(self):
        """The impulses this rank keeps for the next step's warm start: (id of
        the contact's first grain, partner (the other grain's id, or
        2^31 + its boundary entity), normal impulse (M,) [N s], tangential (M, dim) [N s])."""
        if self._warm is None:
            return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros((0, self.dim))
        key, pn, pt, _ = self._warm
        return key >> 32, key & ((1 << 32) - 1), pn.copy(), pt.copy()

    def gather_grains(self):
        """Every grain, sorted by id, as the rows of :meth:`Grains.rows`, on
        rank 0 (None on the others). Collective (for outputs, checkpoints)."""
        parts = self.comm.gather(self.grains.rows(slice(None)), root=0)
        if self.comm.rank != 0:
            return None
        rows = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
        order = np.argsort(rows["ids"], kind="stable")
        return {k: v[order] for k, v in rows.items()}

    # ---------------------------------------------------------- checkpoints
    def state_dict(self) -> dict:
        """:meth:`GrainSolver.state_dict` with this rank's piece of the grains
        and of the warm start (nothing gathered): ``grains["rows"]``, its
        grains' rows (:meth:`Grains.rows`) keyed by id, and ``prev``, its
        warm-start impulses keyed by (id << 32 | partner) with the part's
        step ``h`` (:class:`~gransuspension.h5state.Keyed`). A checkpoint holds
        every rank's piece; :func:`whole_state` joins them into one rank's
        layout, so that it restarts on any number of ranks, or on one with a
        :class:`GrainSolver`. Collective (three scalar reductions)."""
        from mpi4py import MPI

        from gransuspension.h5state import Keyed

        gr = self.grains
        rows = gr.rows(slice(None))
        n_all = int(self.comm.allreduce(gr.n, op=MPI.SUM))
        next_id = int(self.comm.allreduce(max(int(gr.next_id), int(gr.ids.max()) + 1 if gr.n else 0), op=MPI.MAX))
        key, pn, pt, h = self._warm if self._warm is not None else (np.zeros(0, np.int64), np.zeros(0),
                                                                     np.zeros((0, self.dim)), None)  # fmt: skip
        h = self.comm.allreduce(-np.inf if h is None else float(h), op=MPI.MAX)
        state = super().state_dict()
        state["grains"] = {"dim": int(self.dim), "revision": 0, "index_map": None, "n_taken": n_all,
                           "next_id": next_id, "rows": Keyed(rows["ids"], rows, self.comm)}  # fmt: skip
        state["prev"] = {"warm": Keyed(key, {"pn": pn, "pt": pt}, self.comm), "h": None if h == -np.inf else h}
        state["revision"] = 0
        state["contacts"] = {f: v for f, v in vars(empty_contacts(self.dim, n_all)).items()}
        return state

    def _bisect(self, x: np.ndarray, fixed: np.ndarray) -> Partition:
        """The bisection of grains that every rank holds whole (``x`` [m], ``fixed``), each rank giving a
        strided share of them (collective)."""
        mine = slice(self.comm.rank, None, self.comm.size)
        return Partition.rcb(self.comm, x[mine], _work(fixed[mine]))

    def load_state_dict(self, state: dict, partition: Partition | None = None) -> None:
        """Put back a :meth:`state_dict` (of this solver on any number of ranks,
        or of a :class:`GrainSolver`), given on every rank: the grains are
        shared over this solver's ranks by ``partition`` (default: bisected
        again). Collective."""
        super().load_state_dict(whole_state(state))
        gr = self.grains
        prev = self._prev
        self._warm = None
        if prev is not None:
            a, code, pn, pt, h = prev
            grain = code < gr.n
            partner = np.where(grain, gr.ids[np.minimum(code, max(gr.n - 1, 0))], _BOUNDARY + code - gr.n)
            key = (gr.ids[a] << 32) | partner
            s = np.argsort(key, kind="stable")
            self._warm = (key[s], np.asarray(pn)[s], np.asarray(pt)[s], float(h))
        if partition is None and not isinstance(self.partition, Partition):
            partition = self.partition  # an ownership by the fluid's cells stays
        self.partition = partition or self._bisect(gr.x, gr.fixed)
        self._keep_own()
        self.contacts = empty_contacts(self.dim, 0)
        self._overlap = 0.0 if self.last_report is None else float(self.last_report.max_overlap)


def whole_state(state: dict) -> dict:
    """A :meth:`DistributedGrainSolver.state_dict` (each rank's piece, read
    from a checkpoint or in memory) in the layout of one rank's
    :meth:`GrainSolver.state_dict`: every grain, sorted by id, and the warm
    start by grain index in id order (the contacts of grains removed since
    are dropped). Another state is returned as it is. Collective for
    in-memory pieces under MPI (they are gathered); local for a checkpoint's."""
    g = state["grains"]
    if "rows" not in g:
        return state
    _, rows = g["rows"].whole()
    ids = rows["ids"]
    n_all = len(ids)
    grains = {k: v for k, v in g.items() if k != "rows"}
    grains.update(rows, n_taken=n_all, next_id=max(int(g["next_id"]), int(ids.max()) + 1 if n_all else 0))
    key, w = state["prev"]["warm"].whole()
    prev = None
    if state["prev"]["h"] is not None:
        pn, pt = w["pn"], w["pt"]
        partner = key & ((1 << 32) - 1)
        grain = partner < _BOUNDARY
        a = np.minimum(np.searchsorted(ids, key >> 32), max(n_all - 1, 0))
        b = np.minimum(np.searchsorted(ids, np.where(grain, partner, 0)), max(n_all - 1, 0))
        alive = (ids[a] == key >> 32) & (~grain | (ids[b] == partner)) if n_all else np.zeros(len(key), bool)
        code = np.where(grain, b, n_all + partner - _BOUNDARY)
        prev = [a[alive], code[alive], pn[alive], pt[alive], float(state["prev"]["h"])]
    return {**state, "grains": grains, "prev": prev}
