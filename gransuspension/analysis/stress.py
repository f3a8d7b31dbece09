"""The stress tensor of Eq. 25 on a grid, its principal values and its width-averaged profile (Fig. 5, 7).

SI units; see :mod:`gransuspension.analysis`."""

from __future__ import annotations


import numpy as np

from gransuspension.analysis._checks import _array, _axis, _index, _positive, _rows
from gransuspension.validation import invalid
from gransuspension.analysis.grids import _ball_volume, _bin_index, _sum_within


def stress_grid(
    points,
    x,
    a,
    b,
    f,
    d: float,
    *,
    radius: float | None = None,
    volume: float | None = None,
    contact_points=None,
    branch=None,
    boundary=None,
    return_count: bool = False,
):
    """Discrete stress tensor on grid points, Eq. 25 [Pa].

    ``sigma_ij(p) = (1/V) sum_{beta in V(p)} f_i^beta l_j^beta``: the sum runs
    over the contacts whose contact point lies in the ball of radius
    ``radius`` around ``p`` (distance <= radius). The paper's choice (default):
    ``V = pi d^3/6`` in 3D, the ball of diameter ``d`` (radius ``d/2``); in 2D
    the disk of diameter ``d``, ``V = pi d^2/4`` [m^2 per metre of depth],
    which with forces in N/m gives sigma in N/m^2 = Pa.

    Parameters
    ----------
    points: (P, dim) grid points [m] (e.g. :func:`regular_grid`, spacing
        ``sqrt(2) d``).
    x: (N, dim) grain centres [m].
    a, b: (M,) grain indices of the grain-grain contacts.
    f: (M, dim) contact force on ``b`` [N] (2D: N/m), as
        ``GrainSolver.contact_forces()`` returns it.
    d: grain diameter [m] (sets the default radius ``d/2`` and volume).
    radius: averaging radius [m]; default ``d/2``.
    volume: V [m^3] (2D: m^2); default the ball of ``radius`` (``pi d^3/6``,
        2D ``pi d^2/4``). Set it apart from ``radius`` for a whole-sample
        average (``radius`` large, ``volume`` the sample's).
    contact_points: (M, dim) contact locations [m]; default the midpoint of
        the centres.
    branch: (M, dim) branch vectors l [m]; default ``x[b] - x[a]``.
    boundary: optional contacts of grains with walls/obstacles, a tuple
        ``(a_w, point_w, f_w)``: grain index (Mw,), contact point (Mw, dim)
        [m], force on the boundary (Mw, dim) [N]; their branch vector runs
        from the grain centre to the contact point, ``point_w - x[a_w]``.
    return_count: also return the (P,) number of contacts in each volume.

    Returns
    -------
    sigma: (P, dim, dim) [Pa], ``sigma[p, i, j] = (1/V) sum f_i l_j``,
    compression positive (not symmetrised; see :func:`principal_stresses`).
    """
    pts = _array("points", points, ndim=2)
    dim = pts.shape[1]
    if dim not in (2, 3):
        raise invalid("points", points, "an array of shape (P, 2) or (P, 3) [m]", f"got shape {pts.shape}")
    x = _array("x", x, ndim=2, shape=(None, dim))
    n = x.shape[0]
    a = _index("a", a, n)
    b = _index("b", b, n)
    m = a.shape[0]
    if b.shape != (m,):
        raise invalid("b", b, f"as many grain indices as a ({m})", f"got {b.shape[0]}")
    f = _array("f", f, ndim=2, shape=(m, dim)) if m else np.zeros((0, dim))
    d = _positive("d", d)
    R = 0.5 * d if radius is None else _positive("radius", radius)
    V = _ball_volume(dim, R) if volume is None else _positive("volume", volume)
    if branch is None:
        lvec = x[b] - x[a]
    else:
        lvec = _array("branch", branch, ndim=2, shape=(m, dim)) if m else np.zeros((0, dim))
    if contact_points is None:
        loc = 0.5 * (x[a] + x[b])
    else:
        loc = _array("contact_points", contact_points, ndim=2, shape=(m, dim)) if m else np.zeros((0, dim))
    if boundary is not None:
        try:
            aw, pw, fw = boundary
        except (TypeError, ValueError) as exc:
            raise invalid(
                "boundary", boundary, "a tuple (a_w, point_w, f_w)", f"got type {type(boundary).__name__}"
            ) from exc
        aw = _index("boundary a_w", aw, n)
        mw = aw.shape[0]
        pw = _array("boundary point_w", pw, ndim=2, shape=(mw, dim)) if mw else np.zeros((0, dim))
        fw = _array("boundary f_w", fw, ndim=2, shape=(mw, dim)) if mw else np.zeros((0, dim))
        f = np.concatenate([f, fw])
        lvec = np.concatenate([lvec, pw - x[aw]])
        loc = np.concatenate([loc, pw])
    fl = (f[:, :, None] * lvec[:, None, :]).reshape(-1, dim * dim)
    s, count = _sum_within(pts, loc, fl, R)
    sigma = s.reshape(-1, dim, dim) / V
    return (sigma, count) if return_count else sigma


def stress_from_solver(solver, points, d: float | None = None, *, radius=None, volume=None,
                       boundaries: bool = True, return_count: bool = False):  # fmt: skip
    """Eq. 25 from a :class:`~gransuspension.GrainSolver`'s last contacts [Pa].

    Uses ``solver.contacts`` (the active ones, ``pn > 0``): force on the
    partner ``(pn n + pt) / h`` [N] (2D: N/m); branch ``(r_a + r_b + gap) n``
    for grain pairs (the centre-to-centre vector of the contact frame) and
    ``(r_a + gap) n`` to the contact point for boundary contacts (walls,
    obstacle) when ``boundaries``; contact point ``x_a + (r_a + gap/2) n``
    (grain pairs) or ``x_a + (r_a + gap) n`` (boundaries). ``d`` defaults to
    twice the mean radius [m]; ``radius``, ``volume`` as in
    :func:`stress_grid`. Returns sigma (P, dim, dim) [Pa].
    """
    gr = solver.grains
    c = solver.contacts
    if d is None:
        if gr.n == 0:
            raise invalid("d", d, "a grain diameter > 0 [m] when the solver has no grains (else the mean 2 r)")
        d = 2.0 * float(np.mean(gr.r))
    act = c.pn > 0
    gg = act & (c.kind == 0)
    a = c.a[gg]
    b = c.code[gg]
    nrm = c.normal[gg]
    gap = c.gap[gg]
    r = gr.r
    branch = (r[a] + r[b] + gap)[:, None] * nrm
    loc = gr.x[a] + (r[a] + 0.5 * gap)[:, None] * nrm
    bnd = None
    if boundaries:
        nb = act & (c.kind != 0)
        aw = c.a[nb]
        pw = gr.x[aw] + (r[aw] + c.gap[nb])[:, None] * c.normal[nb]
        bnd = (aw, pw, c.force[nb])
    return stress_grid(points, gr.x, a, b, c.force[gg], d, radius=radius, volume=volume, contact_points=loc,
                       branch=branch, boundary=bnd, return_count=return_count)  # fmt: skip


def principal_stresses(sigma):
    """Principal stresses and directions (the ellipses of Fig. 7).

    ``sigma`` (dim, dim) or (P, dim, dim) [Pa]; its symmetric part
    ``(sigma + sigma^T)/2`` is diagonalised (Eq. 25 is symmetric only on
    average). Returns ``(values, vectors)``: values (..., dim) [Pa] in
    decreasing order (the most compressive first, compression positive),
    vectors (..., dim, dim) with ``vectors[..., :, k]`` the unit direction of
    ``values[..., k]``.
    """
    s = _array("sigma", sigma)
    if s.ndim < 2 or s.shape[-1] != s.shape[-2] or s.shape[-1] not in (2, 3):
        raise invalid(
            "sigma", sigma, "an array of shape (dim, dim) or (P, dim, dim), dim 2 or 3 [Pa]", f"got shape {s.shape}"
        )
    sym = 0.5 * (s + np.swapaxes(s, -1, -2))
    w, v = np.linalg.eigh(sym)
    return w[..., ::-1], v[..., ::-1]


def width_averaged_profile(points, values, axis: int = 1, bins=None):
    """Average of ``values`` over the other axes, as a function of the
    coordinate ``axis`` (Fig. 5: ``sigma_yy(y)`` averaged over the width).

    ``points`` (P, dim) [m]; ``values`` (P,) or (P, ...) (e.g. ``sigma[:, 1,
    1]`` [Pa]); NaN values are left out of the mean (mark excluded points,
    e.g. inside the obstacle, with NaN). ``bins``: None groups points by
    their exact coordinate (a regular grid's rows, to 1e-9 of the range);
    an int gives that many equal bins over the range; an array gives bin
    edges [m]. Returns ``(coordinate, mean, count)``: bin coordinates [m]
    (row values or bin centres), means in the unit of ``values`` (NaN for
    empty bins), counts of non-NaN values.
    """
    pts = _array("points", points, ndim=2)
    vals = _rows("values", values, "points", pts.shape[0], finite=False)
    y = pts[:, _axis("axis", axis, pts.shape[1])]
    if y.size == 0:
        raise invalid("points", points, "at least one point (P >= 1) [m]", f"got shape {pts.shape}")
    if bins is None:
        scale = max(float(np.ptp(y)), 1e-300)
        key = np.round((y - y.min()) / scale * 1e9).astype(np.int64)
        uniq, inv = np.unique(key, return_inverse=True)
        nb = uniq.size
        coord = np.bincount(inv, weights=y, minlength=nb) / np.bincount(inv, minlength=nb)
    else:
        edges, inv = _bin_index(y, bins, (y.min(), y.max()) if y.size else None)
        nb = edges.size - 1
        coord = 0.5 * (edges[:-1] + edges[1:])
    flat = vals.reshape(vals.shape[0], -1)
    ok = np.isfinite(flat)
    mean = np.empty((nb, flat.shape[1]))
    cnt = np.empty((nb, flat.shape[1]), dtype=np.int64)
    for j in range(flat.shape[1]):  # over value components, not grains
        w = np.where(ok[:, j], flat[:, j], 0.0)
        s = np.bincount(inv, weights=w, minlength=nb + 1)[:nb]
        c = np.bincount(inv, weights=ok[:, j].astype(float), minlength=nb + 1)[:nb]
        with np.errstate(invalid="ignore", divide="ignore"):
            mean[:, j] = np.where(c > 0, s / np.where(c > 0, c, 1), np.nan)
        cnt[:, j] = c.astype(np.int64)
    shape = (nb,) + vals.shape[1:]
    if vals.ndim == 1:
        return coord, mean[:, 0], cnt[:, 0]
    return coord, mean.reshape(shape), cnt.reshape(shape)
