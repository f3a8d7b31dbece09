"""Regular grids over a column, and the sum of grain values within a radius of each grid point (Numba).

SI units; see :mod:`gransuspension.analysis`."""

from __future__ import annotations

import math
import numbers
from typing import NamedTuple

import numpy as np

from gransuspension.grains.state import grain_volume
from numba import njit

from gransuspension.analysis._checks import _array, _like, _positive
from gransuspension.validation import invalid


class Grid(NamedTuple):
    """A regular grid: ``points`` (P, dim) [m] in C order of ``shape``
    (axis k of ``shape`` is coordinate k), ``spacing`` [m], ``axes`` the
    coordinates along each axis [m]."""

    points: np.ndarray
    shape: tuple
    spacing: float
    axes: tuple


def regular_grid(lo, hi, d: float, spacing: float | None = None) -> Grid:
    """Regular grid of the stress measurement (Eq. 25): points ``sqrt(2) d``
    apart (``d`` the grain diameter [m]) filling the box ``[lo, hi]`` [m],
    centred in it. ``spacing`` [m] overrides ``sqrt(2) d``. Returns a
    :class:`Grid` (points in C order of its shape, first axis = x)."""
    lo_ = _array("lo", lo, ndim=1)
    if lo_.size not in (2, 3):
        raise invalid("lo", lo, "a point of 2 or 3 coordinates [m]", f"got shape {lo_.shape}")
    hi_ = _like("hi", hi, "lo", lo_)
    if np.any(hi_ < lo_):
        raise invalid("hi", hi, f"a point >= lo={lo_.tolist()} on every axis [m]")
    lo, hi = lo_, hi_
    d = _positive("d", d, unit="m")
    s = math.sqrt(2.0) * d if spacing is None else _positive("spacing", spacing, unit="m")
    axes = []
    for k in range(lo.size):
        n = int(math.floor((hi[k] - lo[k]) / s * (1 + 1e-12))) + 1
        off = 0.5 * ((hi[k] - lo[k]) - (n - 1) * s)
        axes.append(lo[k] + off + s * np.arange(n))
    mesh = np.meshgrid(*axes, indexing="ij")
    pts = np.stack([m.reshape(-1) for m in mesh], axis=1)
    return Grid(pts, tuple(len(a) for a in axes), s, tuple(axes))


@njit(cache=True)
def _scatter_within(points3, order, start, lo3, h, ncell, loc3, values, r2, out, count):  # pragma: no cover - numba
    """For every source k and every point p with |points[p] - loc[k]|^2 <= r2:
    out[p] += values[k], count[p] += 1. Points are bucketed in cells of size
    h >= sqrt(r2) (one ring of neighbour cells)."""
    nx, ny, nz = ncell[0], ncell[1], ncell[2]
    K = values.shape[1]
    for k in range(loc3.shape[0]):
        cx = int(math.floor((loc3[k, 0] - lo3[0]) / h))
        cy = int(math.floor((loc3[k, 1] - lo3[1]) / h))
        cz = int(math.floor((loc3[k, 2] - lo3[2]) / h))
        for ix in range(max(cx - 1, 0), min(cx + 2, nx)):
            for iy in range(max(cy - 1, 0), min(cy + 2, ny)):
                for iz in range(max(cz - 1, 0), min(cz + 2, nz)):
                    c = (ix * ny + iy) * nz + iz
                    for s in range(start[c], start[c + 1]):
                        p = order[s]
                        dx = points3[p, 0] - loc3[k, 0]
                        dy = points3[p, 1] - loc3[k, 1]
                        dz = points3[p, 2] - loc3[k, 2]
                        if dx * dx + dy * dy + dz * dz <= r2:
                            for j in range(K):
                                out[p, j] += values[k, j]
                            count[p] += 1


def _sum_within(points: np.ndarray, loc: np.ndarray, values: np.ndarray, radius: float):
    """(P, K) sums of ``values`` (M, K) over the sources ``loc`` (M, dim)
    within ``radius`` of each point, and the (P,) counts."""
    P, dim = points.shape
    K = values.shape[1]
    out = np.zeros((P, K))
    count = np.zeros(P, dtype=np.int64)
    if P == 0 or loc.shape[0] == 0:
        return out, count
    pad = np.zeros((P, 3))
    pad[:, :dim] = points
    lpad = np.zeros((loc.shape[0], 3))
    lpad[:, :dim] = loc
    lo = pad.min(axis=0)
    ext = pad.max(axis=0) - lo
    h = max(radius, 1e-300)
    cap = 8 * P + 1024
    while True:
        ncell = np.floor(ext / h).astype(np.int64) + 1
        if int(np.prod(ncell)) <= cap:
            break
        h *= 2.0
    idx = np.minimum(np.floor((pad - lo) / h).astype(np.int64), ncell - 1)
    flat = (idx[:, 0] * ncell[1] + idx[:, 1]) * ncell[2] + idx[:, 2]
    order = np.argsort(flat, kind="stable").astype(np.int64)
    start = np.zeros(int(np.prod(ncell)) + 1, dtype=np.int64)
    start[1:] = np.cumsum(np.bincount(flat, minlength=int(np.prod(ncell))))
    _scatter_within(pad, order, start, lo, float(h), ncell, lpad, np.ascontiguousarray(values, dtype=float),
                    radius * radius, out, count)  # fmt: skip
    return out, count


def _ball_volume(dim: int, radius: float) -> float:
    return float(grain_volume(dim, radius))


def _bin_index(c: np.ndarray, bins, range) -> tuple[np.ndarray, np.ndarray]:
    """Bin edges from ``bins`` (an int: equal bins over ``range``; or edges
    [m]) and the bin of each coordinate in ``c`` (``len(edges) - 1`` for those
    outside: an extra bin the callers drop)."""
    if np.ndim(bins) == 0:
        nbin = bins.item() if isinstance(bins, np.ndarray) else bins
        if isinstance(nbin, bool) or not isinstance(nbin, numbers.Real) or not (math.isfinite(nbin) and nbin >= 1):
            nbin = 0.5  # refused below
        if nbin != int(nbin):
            raise invalid("bins", bins, "an integer >= 1 (equal bins over range) or an array of >= 2 edges [m]")
        lo, hi = _array("range", range, shape=(2,))
        if not lo < hi:
            raise invalid(
                "range",
                range,
                "(lo, hi) with lo < hi [m] (the extent of the equal bins)",
                "where range is not given: the extent of the data",
            )
        edges = np.linspace(lo, hi, int(nbin) + 1)
    else:
        edges = _array("bins", bins, ndim=1)
        if edges.size < 2 or np.any(np.diff(edges) <= 0):
            raise invalid(
                "bins", bins, "an array of >= 2 strictly increasing bin edges [m]", f"got shape {edges.shape}"
            )
    nb = edges.size - 1
    k = np.clip(np.searchsorted(edges, c, side="right") - 1, 0, nb - 1)
    return edges, np.where((c >= edges[0]) & (c <= edges[-1]), k, nb)
