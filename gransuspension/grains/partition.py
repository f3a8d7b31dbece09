"""Which MPI rank owns which grain: a recursive coordinate bisection (RCB).

One job: cut space into one box per rank so that each box holds about the
same number of grains (or of their weights: the distributed solver weighs
the grains it solves for, the free ones), the same cut for the same grains whatever rank holds
them (deterministic: the cuts depend only on the global set of positions and
the number of ranks), and tell the owner of any point.

The bisection (Berger & Bokhari, IEEE Trans. Comput. 36, 1987): the ranks
``[lo, hi)`` of a region are split in two halves ``[lo, mid)`` and
``[mid, hi)``; the region's grains are cut by a plane normal to the axis of
their largest extent, at the coordinate that leaves ``(mid - lo) / (hi - lo)``
of them below (found by bisection on the coordinate, one allreduce of a count
per try); each half is cut again until one rank is left. The outer faces of
the boxes are at infinity, so that every point of space has an owner.

Dry scenes use it (:class:`~gransuspension.grains.distributed.DistributedGrainSolver`);
explicit slabs (:meth:`Partition.slabs`) serve tests and users who know their
scene (a rank may then own an empty region).
"""

from __future__ import annotations

import numpy as np

from gransuspension.validation import invalid, number, real_array

__all__ = ["Partition"]

#: bisection steps on a cut's coordinate: the cut is placed within 2^-BISECTIONS of the region's extent
BISECTIONS = 48


class Partition:
    """Boxes of space, one per rank, as a binary tree of axis-aligned cuts.

    ``nodes`` rows: ``(axis, left, right)`` and ``cuts`` the plane of each
    node [m]; a child ``>= 0`` is a node, ``-1 - rank`` a leaf (the rank's
    box). Points with ``x[axis] < cut`` go left.
    """

    def __init__(self, dim: int, size: int, nodes: np.ndarray, cuts: np.ndarray):
        self.dim = int(dim)
        self.size = int(size)
        self.nodes = np.asarray(nodes, dtype=np.int64).reshape(-1, 3)  # axis, left, right
        self.cuts = np.asarray(cuts, dtype=float).reshape(-1)

    # ---------------------------------------------------------- building
    @classmethod
    def rcb(cls, comm, x: np.ndarray, weights: np.ndarray | None = None) -> Partition:
        """The recursive coordinate bisection of the grains at ``x`` (this
        rank's part of them, (n, dim) [m]) over ``comm``'s ranks, each cut
        leaving each side its share of the grains' integer ``weights`` (n,)
        (default 1 each: a share of the grains). Collective."""
        from gransuspension.grains.halo import allreduce

        x = np.asarray(x, dtype=float)
        w = np.ones(len(x), dtype=np.int64) if weights is None else np.asarray(weights, dtype=np.int64)
        dim = x.shape[1]
        size = comm.size
        nodes: list[list[int]] = []
        cuts: list[float] = []

        def split(lo: int, hi: int, pts: np.ndarray, wts: np.ndarray) -> int:
            if hi - lo == 1:
                return -1 - lo
            mid = lo + (hi - lo) // 2
            total = allreduce(comm, int(wts.sum()), "sum")
            ext_lo = np.min(pts, axis=0) if len(pts) else np.full(dim, np.inf)
            ext_hi = np.max(pts, axis=0) if len(pts) else np.full(dim, -np.inf)
            ext_lo = allreduce(comm, ext_lo, "min")
            ext_hi = allreduce(comm, ext_hi, "max")
            if total == 0:
                axis, cut = 0, 0.0
            else:
                axis = int(np.argmax(ext_hi - ext_lo))
                target = total * (mid - lo) // (hi - lo)
                order = np.argsort(pts[:, axis], kind="stable")
                coord = pts[order, axis]
                weight_below = np.concatenate([[0], np.cumsum(wts[order])])  # of the first k sorted grains
                a, b = float(ext_lo[axis]), float(ext_hi[axis])
                for _ in range(BISECTIONS):
                    c = 0.5 * (a + b)
                    below = allreduce(comm, int(weight_below[np.searchsorted(coord, c)]), "sum")
                    if below < target:
                        a = c
                    else:
                        b = c
                cut = 0.5 * (a + b)
            k = len(nodes)
            nodes.append([axis, 0, 0])
            cuts.append(cut)
            below = pts[:, axis] < cut
            nodes[k][1] = split(lo, mid, pts[below], wts[below])
            nodes[k][2] = split(mid, hi, pts[~below], wts[~below])
            return k

        split(0, size, x, w)
        return cls(dim, size, np.array(nodes, dtype=np.int64).reshape(-1, 3), np.array(cuts))

    @classmethod
    def slabs(cls, dim: int, axis: int, cuts) -> Partition:
        """Slabs normal to ``axis``: rank k owns ``cuts[k-1] <= x[axis] < cuts[k]``
        (len(cuts) + 1 ranks; ``cuts`` increasing [m])."""
        axis = number("axis", axis, 0, dim, hi_open=True, integer=True)
        cuts = real_array("cuts", cuts, unit="m").reshape(-1)
        if np.any(np.diff(cuts) <= 0):
            raise invalid("cuts", cuts.tolist(), "increasing positions [m] along the axis")
        nodes = []
        for k in range(len(cuts)):  # a chain: node k splits rank k from the ranks above
            right = k + 1 if k + 1 < len(cuts) else -1 - (k + 1)
            nodes.append([axis, -1 - k, right])
        return cls(dim, len(cuts) + 1, np.array(nodes, dtype=np.int64).reshape(-1, 3), cuts)

    # ---------------------------------------------------------- queries
    def owner(self, x: np.ndarray) -> np.ndarray:
        """The rank owning each point of ``x`` (n, dim) [m]."""
        x = np.asarray(x, dtype=float)
        out = np.zeros(len(x), dtype=np.int64)
        if len(self.nodes) == 0:
            return out
        node = np.zeros(len(x), dtype=np.int64)
        active = np.ones(len(x), dtype=bool)
        while np.any(active):
            idx = np.flatnonzero(active)
            nd = node[idx]
            go_left = x[idx, self.nodes[nd, 0]] < self.cuts[nd]
            child = np.where(go_left, self.nodes[nd, 1], self.nodes[nd, 2])
            leaf = child < 0
            out[idx[leaf]] = -1 - child[leaf]
            active[idx[leaf]] = False
            node[idx[~leaf]] = child[~leaf]
        return out

    def state_dict(self) -> dict:
        """The cuts, plain arrays."""
        return {"dim": self.dim, "size": self.size, "nodes": self.nodes.copy(), "cuts": self.cuts.copy()}
