"""Neighbour search: a cell list of the grains, rebuilt every step.

The grains are sorted by cell with a counting sort over a uniform grid
covering their bounding box (cell size: the largest diameter plus the alert
distance), so that a grain's potential partners are in the 3^dim cells around
it. Building costs O(N); measured on this machine it is a few percent of a
dense step (see ``benchmarks/grains.py``). Boundaries have their own static
grids (:meth:`gransuspension.grains.boundaries.Boundaries.grid`).
"""

from __future__ import annotations

import numba as nb
import numpy as np

__all__ = ["cell_list"]


@nb.njit(cache=True, error_model="numpy")
def cell_list(x, cell_size):
    """Sort grains into a uniform grid.

    Parameters
    ----------
    x: (N, dim) grain centres [m].
    cell_size: requested cell edge [m]; grown if the grid would have more
        than about 4 N cells (sparse clouds).

    Returns
    -------
    origin (dim,), cell edge h, dims (3,) cells per axis (1 along unused z),
    start (ncell + 1,) offsets into ``order``, order (N,) grain indices sorted
    by cell, cell (N,) each grain's linear cell index.
    """
    n, dim = x.shape
    lo = np.empty(dim)
    hi = np.empty(dim)
    for d in range(dim):
        lo[d] = np.inf
        hi[d] = -np.inf
    for i in range(n):
        for d in range(dim):
            lo[d] = min(lo[d], x[i, d])
            hi[d] = max(hi[d], x[i, d])
    if n == 0:
        for d in range(dim):
            lo[d] = 0.0
            hi[d] = 0.0
    h = cell_size
    dims = np.ones(3, dtype=np.int64)
    max_cells = 4 * n + 64
    while True:
        total = 1
        for d in range(dim):
            dims[d] = int((hi[d] - lo[d]) / h) + 1
            total *= dims[d]
        if total <= max_cells:
            break
        h *= 1.25
    ncell = dims[0] * dims[1] * dims[2]
    cell = np.empty(n, dtype=np.int64)
    start = np.zeros(ncell + 1, dtype=np.int64)
    for i in range(n):
        ix = int((x[i, 0] - lo[0]) / h)
        iy = int((x[i, 1] - lo[1]) / h)
        iz = int((x[i, 2] - lo[2]) / h) if dim == 3 else 0
        c = (ix * dims[1] + iy) * dims[2] + iz
        cell[i] = c
        start[c + 1] += 1
    for c in range(ncell):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    order = np.empty(n, dtype=np.int64)
    for i in range(n):
        order[fill[cell[i]]] = i
        fill[cell[i]] += 1
    return lo, h, dims, start, order, cell
