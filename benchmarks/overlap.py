"""Largest residual interpenetration of a packing in a box.

One function, used on the results of both codes (ours and MigFlow's), so that
the "max overlap" of the grain benchmark is measured the same way for both.
Numpy + scipy.spatial.cKDTree only; importable from both venvs.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree


def max_overlap(positions, radii, box_lo=None, box_hi=None) -> float:
    """Largest interpenetration [m] in the packing, 0.0 if there is none.

    - grain pairs: ``r_a + r_b - |x_a - x_b|``;
    - grain-wall pairs, for each of the 2*dim sides of the box
      ``[box_lo, box_hi]``: ``r - (distance from the centre to the wall)``,
      i.e. ``r - (x_k - lo_k)`` and ``r - (hi_k - x_k)``; a centre that has
      gone through a wall gives an overlap larger than r.

    ``box_lo`` / ``box_hi`` may be None (no walls).
    """
    x = np.asarray(positions, dtype=np.float64)
    r = np.asarray(radii, dtype=np.float64).reshape(-1)
    if x.ndim != 2 or x.shape[0] != r.shape[0]:
        raise ValueError("positions must be (N, dim) and radii (N,)")
    n = x.shape[0]
    worst = 0.0
    if n == 0:
        return worst
    if box_lo is not None:
        lo = np.asarray(box_lo, dtype=np.float64).reshape(-1)
        worst = max(worst, float(np.max(r[:, None] - (x - lo[None, :]))))
    if box_hi is not None:
        hi = np.asarray(box_hi, dtype=np.float64).reshape(-1)
        worst = max(worst, float(np.max(r[:, None] - (hi[None, :] - x))))
    if n >= 2:
        tree = cKDTree(x)
        pairs = tree.query_pairs(2.0 * float(r.max()), output_type="ndarray")
        if pairs.size:
            a, b = pairs[:, 0], pairs[:, 1]
            d = np.linalg.norm(x[a] - x[b], axis=1)
            worst = max(worst, float(np.max(r[a] + r[b] - d)))
    return max(worst, 0.0)
