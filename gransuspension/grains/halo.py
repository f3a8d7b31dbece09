"""Ghost grains and the exchanges between MPI ranks that hold them.

One job: move rows of grain data between ranks.

* :class:`Halo`: each rank receives copies (*ghosts*) of the other ranks'
  grains within ``width`` of the bounding box of its own grains (width: the
  largest reach of a contact, ``2 r_max + alert``, so that every contact of an
  owned grain is seen), :meth:`Halo.forward` sends owned values to their
  ghosts and :meth:`Halo.reverse_add` sums values computed on ghosts into
  their owners' rows. The pattern is built once per part of a step and
  reused by every sweep of the contact solve.
* :func:`exchange_rows`: send whole rows (grains that migrate, their
  warm-start impulses) to the ranks given per row.

The per-sweep messages go through ``Alltoallv`` on float buffers whose sizes
both sides know (no pickling: measured 165 us per pickled ``alltoall`` of
180 x 6 floats on 2 ranks here); migration pickles (``alltoall``).
"""

from __future__ import annotations

import numpy as np

__all__ = ["Halo", "allreduce", "exchange_rows"]


def allreduce(comm, value, op: str):
    """``value`` (a number or a NumPy array) combined over ``comm``: op "sum",
    "min", "max" or "and". Collective."""
    from mpi4py import MPI

    mpi_op = {"sum": MPI.SUM, "min": MPI.MIN, "max": MPI.MAX, "and": MPI.LAND}[op]
    if isinstance(value, np.ndarray):
        out = np.ascontiguousarray(value, dtype=float).copy()
        comm.Allreduce(MPI.IN_PLACE, out, op=mpi_op)
        return out
    return comm.allreduce(value, op=mpi_op)


def _concat(parts, like: np.ndarray) -> np.ndarray:
    parts = [p for p in parts if p is not None and len(p)]
    if not parts:
        return np.zeros((0, *like.shape[1:]), dtype=like.dtype)
    return np.concatenate(parts)


class Halo:
    """The ghosts of one rank and the exchange pattern over them.

    Parameters
    ----------
    comm: the ranks sharing the grains.
    x: (n, dim) positions of this rank's own grains [m].
    width: reach of the ghost layer around each rank's own grains [m].

    Attributes: ``send[q]`` indices of the own grains ghosted on rank q;
    ``recv_counts[q]`` ghosts received from rank q (ghost rows are ordered by
    source rank); ``n_ghosts``.
    """

    def __init__(self, comm, x: np.ndarray, width: float):
        self.comm = comm
        dim = x.shape[1]
        lo = x.min(axis=0) if len(x) else np.full(dim, np.inf)
        hi = x.max(axis=0) if len(x) else np.full(dim, -np.inf)
        boxes = comm.allgather((lo, hi))
        me = comm.rank
        self.send = []
        for q, (qlo, qhi) in enumerate(boxes):
            if q == me or len(x) == 0 or not np.all(qlo <= qhi):
                self.send.append(np.zeros(0, dtype=np.int64))
                continue
            near = np.all((x >= qlo - width) & (x <= qhi + width), axis=1)
            self.send.append(np.flatnonzero(near))
        self.recv_counts = np.array(comm.alltoall([len(s) for s in self.send]), dtype=np.int64)
        self.n_ghosts = int(self.recv_counts.sum())
        self._offsets = np.concatenate([[0], np.cumsum(self.recv_counts)])

    def _alltoallv(self, parts: list[np.ndarray], recv_sizes: list[int]) -> list[np.ndarray]:
        """Send the float64 vector ``parts[q]`` to each rank q; receive
        ``recv_sizes[q]`` floats from each (known: no counts are exchanged)."""
        from mpi4py import MPI

        scounts = np.array([p.size for p in parts], dtype=np.int64)
        rcounts = np.array(recv_sizes, dtype=np.int64)
        sendbuf = np.concatenate(parts) if parts else np.zeros(0)
        recvbuf = np.empty(int(rcounts.sum()))
        sdispl = np.concatenate([[0], np.cumsum(scounts)[:-1]])
        rdispl = np.concatenate([[0], np.cumsum(rcounts)[:-1]])
        self.comm.Alltoallv([sendbuf, (scounts, sdispl), MPI.DOUBLE], [recvbuf, (rcounts, rdispl), MPI.DOUBLE])
        return [recvbuf[d : d + c] for d, c in zip(rdispl, rcounts)]

    def forward(self, values: np.ndarray) -> np.ndarray:
        """The ghosts' copies of ``values`` (float rows, one per own grain): (n_ghosts, ...)."""
        values = np.asarray(values, dtype=float)
        width = int(np.prod(values.shape[1:], dtype=np.int64))
        parts = [np.ascontiguousarray(values[s]).ravel() for s in self.send]
        got = self._alltoallv(parts, [int(c) * width for c in self.recv_counts])
        return np.concatenate(got).reshape(self.n_ghosts, *values.shape[1:])

    def reverse_add(self, ghost_values: np.ndarray, out: np.ndarray, flag: bool = True) -> bool:
        """Add each ghost's row of ``ghost_values`` (n_ghosts, ...) to its
        owner's row of ``out``. ``flag``: this rank's vote, carried by the same
        messages; returns whether every rank voted True (an allreduce saved)."""
        o = self._offsets
        ghost_values = np.asarray(ghost_values, dtype=float)
        width = int(np.prod(ghost_values.shape[1:], dtype=np.int64))
        vote = np.array([1.0 if flag else 0.0])
        parts = [np.concatenate([vote, ghost_values[o[q] : o[q + 1]].ravel()]) for q in range(self.comm.size)]
        back = self._alltoallv(parts, [1 + len(s) * width for s in self.send])
        for q, msg in enumerate(back):
            if len(self.send[q]):
                np.add.at(out, self.send[q], msg[1:].reshape(len(self.send[q]), *ghost_values.shape[1:]))
        return all(msg[0] > 0 for msg in back)


def exchange_rows(comm, dest: np.ndarray, rows: dict) -> dict:
    """Send row ``i`` of every array of ``rows`` to rank ``dest[i]`` (rows for
    this rank are kept); returns the rows this rank holds after, its kept ones
    first, then those received, by source rank. Collective."""
    me = comm.rank
    out = comm.alltoall([{k: v[dest == q] for k, v in rows.items()} if q != me else None
                         for q in range(comm.size)])  # fmt: skip
    kept = {k: v[dest == me] for k, v in rows.items()}
    return {k: _concat([kept[k]] + [o[k] for o in out if o is not None], rows[k]) for k in rows}
