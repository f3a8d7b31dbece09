"""Loose lattices the drag scenes pour their grains from.

One job: the initial positions of a scene's grains, as rows of sites that
collapse into a disordered packing when the grains fall (:func:`lattice_sites`).
"""

from __future__ import annotations

import numpy as np

__all__ = ["lattice_sites"]


def lattice_sites(
    rng,
    dim: int,
    width: float,
    depth: float | None,
    rmax: float,
    y_start: float,
    n: int,
    inside,
    *,
    y_stop: float = np.inf,
    stagger: bool = False,
) -> np.ndarray:
    """Up to ``n`` loose lattice sites from ``y_start`` up (rows of spacing
    2.1 r_max; 2D square rows randomly shifted, 3D square layers staggered
    body-centred, 2.1 r_max / sqrt(2) apart), kept where
    ``inside(xy)`` holds (xy: (m, 2) points [m], returns (m,) bool); stops at
    ``y_stop`` [m]. The columns span ``[0, width]`` (3D: ``[0, depth]`` in z)
    at 1.05 ``rmax`` [m] from its sides; each site is jittered by up to
    0.04 rmax, drawn from ``rng`` (a ``numpy.random.Generator``). Returns the
    (k, dim) sites [m], k <= n."""
    s = 2.1 * rmax
    W = width
    L = depth
    xs = np.arange(1.05 * rmax, W - 1.05 * rmax + 1e-12, s)
    zs = np.arange(1.05 * rmax, L - 1.05 * rmax + 1e-12, s) if dim == 3 else np.zeros(1)
    out = []
    count, row, y = 0, 0, y_start
    dy = s if dim == 2 else s / np.sqrt(2.0)  # 3D: staggered (body-centred) layers, packing 0.55
    while count < n and y < y_stop:
        # square rows, each shifted by a random fraction of the spacing: the
        # lattice collapses into a disordered packing (a staggered one would
        # settle into a crystal that carries the weight straight down)
        if stagger:  # rows shifted by 0 and s/2 in turn: no gap a grain passes (the bed)
            shift = 0.5 * s * (row % 2) if dim == 2 else 0.0
        else:
            shift = rng.uniform(0.0, 0.5 * s) if dim == 2 else 0.0
        xr = xs + shift
        xr = xr[xr <= W - 1.05 * rmax]
        if dim == 2:
            pts = np.column_stack([xr, np.full(len(xr), y)])
            ok = inside(pts)
            sites = pts[ok]
        else:
            off = 0.5 * s if row % 2 else 0.0
            X, Z = np.meshgrid(xr + off, zs + off, indexing="ij")
            X, Z = X.ravel(), Z.ravel()
            keep = (X <= W - 1.05 * rmax) & (Z <= L - 1.05 * rmax)
            X, Z = X[keep], Z[keep]
            pts = np.column_stack([X, np.full(len(X), y)])
            ok = inside(pts)
            sites = np.column_stack([X[ok], np.full(int(ok.sum()), y), Z[ok]])
        out.append(sites)
        count += len(sites)
        row += 1
        y += dy
    sites = np.vstack(out) if out else np.zeros((0, dim))
    sites = sites[:n]
    jitter = rng.uniform(-0.04, 0.04, sites.shape) * rmax
    return sites + jitter
