"""Measurements of the paper's Sect. 3-4 (Eq. 24-37), on flat NumPy arrays.

SI units throughout. In 2D, grains are disks of unit depth: forces are in N
per metre of depth (N/m), "volumes" are areas (m^2 per metre of depth), so
the stress of Eq. 25 comes out in N/m^2 = Pa, as in 3D.

Contents
--------
time series (Eq. 24, Fig. 3)
    :func:`moving_average` (past-only window ``[t - span, t]``),
    :func:`window_stats` (mean and standard deviation over the flowing window).
stress (Eq. 25, Fig. 5, 7)
    :func:`regular_grid` (spacing ``sqrt(2) d``), :func:`stress_grid`,
    :func:`stress_from_solver`, :func:`principal_stresses`,
    :func:`width_averaged_profile`.
Janssen (Eq. 26-29)
    :func:`janssen_K`, :func:`janssen_y0`, :func:`janssen_wall_friction`,
    :func:`janssen_K_from_y0`, :func:`janssen_sigma0`, :func:`janssen_profile`,
    :func:`fit_janssen`.
drag number (Eq. 30-33)
    :func:`static_pressure`, :func:`drag_number`, :func:`drag_number_janssen`,
    :func:`fstar_linear`, :func:`fit_fstar_linear`, :func:`A_of_mu_p`,
    :func:`fit_A_of_mu_p`, :func:`fstar_gauss`, :func:`fit_fstar_gauss`,
    :func:`fit_friction_sweep`.
dimensionless numbers (Eq. 34-36)
    :func:`froude`, :func:`reynolds`, :func:`nominal_shear_rate`,
    :func:`modified_inertial_number` (I_m), :func:`shear_thickening_viscosity`,
    :func:`shear_thickening_number` (I_s), :func:`fit_power_law`,
    :func:`fit_collapse` (beta, and n, that collapse F* on one power law).
kinematics (Eq. 37, Fig. 11)
    :func:`grain_velocity_grid`, :func:`shear_rate_grid`,
    :func:`velocity_profile`.

Sign convention of the stress: compression positive. For a contact between
grains ``a`` and ``b``, ``f`` is the force on ``b`` and ``l = x_b - x_a``;
pushing grains give ``f . l > 0``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import njit

__all__ = [
    "Grid",
    "JanssenFit",
    "Profile",
    "A_of_mu_p",
    "drag_number",
    "drag_number_janssen",
    "fit_A_of_mu_p",
    "fit_collapse",
    "fit_friction_sweep",
    "fit_fstar_gauss",
    "fit_fstar_linear",
    "fit_janssen",
    "fit_power_law",
    "froude",
    "fstar_gauss",
    "fstar_linear",
    "grain_velocity_grid",
    "janssen_K",
    "janssen_K_from_y0",
    "janssen_profile",
    "janssen_sigma0",
    "janssen_wall_friction",
    "janssen_y0",
    "modified_inertial_number",
    "moving_average",
    "nominal_shear_rate",
    "principal_stresses",
    "regular_grid",
    "reynolds",
    "shear_rate_grid",
    "shear_thickening_number",
    "shear_thickening_viscosity",
    "static_pressure",
    "stress_from_solver",
    "stress_grid",
    "velocity_profile",
    "width_averaged_profile",
    "window_stats",
]

G = 9.81  # m/s^2, default norm of gravity


# ------------------------------------------------------------------ checks
def _array(name, value, *, ndim=None, shape=None, finite=True, dtype=float) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=dtype)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be an array of numbers, got {value!r}") from exc
    if ndim is not None and arr.ndim not in np.atleast_1d(ndim):
        raise ValueError(f"{name} must have {ndim} dimension(s), got shape {arr.shape}")
    if shape is not None:
        for k, s in enumerate(shape):
            if s is not None and (arr.ndim <= k or arr.shape[k] != s):
                want = tuple("*" if s is None else s for s in shape)
                raise ValueError(f"{name} must have shape {want}, got {arr.shape}")
    if finite and arr.size and not np.all(np.isfinite(arr)):
        bad = np.flatnonzero(~np.isfinite(arr.reshape(-1)))[:5]
        raise ValueError(f"{name} must be finite; flat entries {bad.tolist()} are not")
    return arr


def _positive(name, value, *, allow_zero=False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a number, got {value!r}") from exc
    if not math.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        rel = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name} must be finite and {rel}, got {value!r}")
    return v


def _positive_array(name, value, *, allow_zero=False) -> np.ndarray:
    arr = _array(name, value)
    if np.any(arr < 0) or (not allow_zero and np.any(arr == 0)):
        rel = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name} must be {rel} everywhere, got min {float(arr.min())!r}")
    return arr


def _index(name, value, n) -> np.ndarray:
    arr = np.asarray(value)
    if arr.ndim != 1 or (arr.size and not np.issubdtype(arr.dtype, np.integer)):
        raise ValueError(f"{name} must be a 1D integer array, got dtype {arr.dtype} shape {arr.shape}")
    arr = arr.astype(np.int64, copy=False)
    if arr.size and (arr.min() < 0 or arr.max() >= n):
        raise ValueError(f"{name} must index grains in [0, {n}), got range [{arr.min()}, {arr.max()}]")
    return arr


# --------------------------------------------------------- time series
def _time(t) -> np.ndarray:
    t = _array("t", t, ndim=1)
    if t.size and np.any(np.diff(t) <= 0):
        k = int(np.flatnonzero(np.diff(t) <= 0)[0])
        raise ValueError(f"t must be strictly increasing [s], but t[{k}]={t[k]!r} >= t[{k + 1}]={t[k + 1]!r}")
    return t


def moving_average(t, f, span: float = 0.5) -> np.ndarray:
    """Past-only moving average of a time series (Fig. 3, span t_av = 0.5 s).

    ``out[i]`` is the mean of the samples ``f[j]`` with ``t[i] - span <= t[j]
    <= t[i]`` (both ends included, to a relative 1e-9 of ``span``, so that a
    uniformly sampled series gets whole windows). Before ``t[0] + span`` the
    window is the truncated ``[t[0], t[i]]``. Irregular sampling is fine; the
    sum uses cumulative sums (no loop).

    Parameters: ``t`` (T,) strictly increasing times [s]; ``f`` (T,) or (T, k)
    samples (any unit, e.g. the drag of Eq. 24 [N]); ``span`` [s] > 0.
    Returns an array of the shape of ``f``, in its unit.
    """
    t = _time(t)
    f = _array("f", f)
    if f.ndim == 0 or f.shape[0] != t.shape[0]:
        raise ValueError(f"f must have len(t)={t.shape[0]} rows, got shape {f.shape}")
    span = _positive("span", span)
    if t.size == 0:
        return f.copy()
    f0 = f[0]  # sums of f - f[0]: a constant comes out exact, round-off stays small
    c = np.concatenate([np.zeros((1,) + f.shape[1:]), np.cumsum(f - f0, axis=0)])
    lo = np.searchsorted(t, t - span * (1.0 + 1e-9), side="left")
    hi = np.arange(1, t.size + 1)
    n = (hi - lo).reshape((-1,) + (1,) * (f.ndim - 1))
    return f0 + (c[hi] - c[lo]) / n


def window_stats(t, f, t0: float, t1: float, ddof: int = 0):
    """Mean and standard deviation of the samples with ``t0 <= t <= t1``.

    The drag of a run is reported as the mean over the flowing window (from
    the start of the flow to the stop of the reloading, Sect. 3) with its
    standard deviation. ``t`` (T,) [s], ``f`` (T,) or (T, k) [unit of f];
    ``ddof`` as in :func:`numpy.std` (0: population). Returns ``(mean, std)``
    in the unit of ``f`` (arrays of shape (k,) for 2D ``f``).
    """
    t = _time(t)
    f = _array("f", f)
    if f.ndim == 0 or f.shape[0] != t.shape[0]:
        raise ValueError(f"f must have len(t)={t.shape[0]} rows, got shape {f.shape}")
    t0 = float(t0)
    t1 = float(t1)
    if not (math.isfinite(t0) and math.isfinite(t1) and t1 >= t0):
        raise ValueError(f"the window must satisfy t0 <= t1 (finite, s), got t0={t0!r}, t1={t1!r}")
    sel = (t >= t0) & (t <= t1)
    if sel.sum() <= ddof:
        raise ValueError(
            f"the window [t0, t1]=[{t0}, {t1}] s holds {int(sel.sum())} samples; need more than ddof={ddof} "
            f"(t spans [{t[0] if t.size else None}, {t[-1] if t.size else None}])"
        )
    return f[sel].mean(axis=0), f[sel].std(axis=0, ddof=ddof)


# -------------------------------------------------------------- grids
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
    lo = _array("lo", lo, ndim=1)
    hi = _array("hi", hi, ndim=1)
    if lo.shape != hi.shape or lo.size not in (2, 3):
        raise ValueError(f"lo and hi must be two points of the same dimension 2 or 3, got {lo.shape}, {hi.shape}")
    if np.any(hi < lo):
        raise ValueError(f"hi must be >= lo on every axis, got lo={lo.tolist()}, hi={hi.tolist()}")
    d = _positive("d", d)
    s = math.sqrt(2.0) * d if spacing is None else _positive("spacing", spacing)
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
        ncell = (np.floor(ext / h).astype(np.int64) + 1)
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
    return math.pi * radius**2 if dim == 2 else 4.0 / 3.0 * math.pi * radius**3


# -------------------------------------------------------------- stress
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
        raise ValueError(f"points must have 2 or 3 columns, got shape {pts.shape}")
    x = _array("x", x, ndim=2, shape=(None, dim))
    n = x.shape[0]
    a = _index("a", a, n)
    b = _index("b", b, n)
    m = a.shape[0]
    if b.shape != (m,):
        raise ValueError(f"a and b must have the same length, got {a.shape[0]} and {b.shape[0]}")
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
            raise ValueError(f"boundary must be a tuple (a_w, point_w, f_w), got {type(boundary).__name__}") from exc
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
            raise ValueError("d must be given when the solver has no grains")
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
        raise ValueError(f"sigma must have shape (dim, dim) or (P, dim, dim) with dim 2 or 3, got {s.shape}")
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
    vals = _array("values", values, finite=False)
    if vals.ndim == 0 or vals.shape[0] != pts.shape[0]:
        raise ValueError(f"values must have len(points)={pts.shape[0]} rows, got shape {vals.shape}")
    if not (isinstance(axis, (int, np.integer)) and 0 <= axis < pts.shape[1]):
        raise ValueError(f"axis must be an integer in [0, {pts.shape[1]}), got {axis!r}")
    y = pts[:, axis]
    if y.size == 0:
        raise ValueError("points must not be empty")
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


# -------------------------------------------------------------- Janssen
def janssen_K(mu_p):
    """Coefficient of earth pressure of a poured material, Eq. 28:
    ``K = (1 - sin psi) / (1 + sin psi)`` with ``psi = atan(mu_p)``
    (dimensionless; 0.74 for mu_p = 0.15). ``mu_p`` >= 0, scalar or array."""
    mu = _positive_array("mu_p", mu_p, allow_zero=True)
    s = np.sin(np.arctan(mu))
    out = (1.0 - s) / (1.0 + s)
    return float(out) if out.ndim == 0 else out


def _y0_geometry(W, r, L):
    W = _positive_array("W", W)
    r = _positive_array("r", r, allow_zero=True)
    if np.any(W <= 2 * r):
        raise ValueError(f"W must exceed 2 r (the finite-size correction of Eq. 27), got W={W!r}, r={r!r}")
    if L is None:  # 2D per unit depth: the L -> infinity limit of Eq. 27
        return 0.5 * (W - 2 * r)
    L = _positive_array("L", L)
    if np.any(L <= 2 * r):
        raise ValueError(f"L must exceed 2 r (Eq. 27), got L={L!r}, r={r!r}")
    return (L - 2 * r) * (W - 2 * r) / (2.0 * (L + W - 4 * r))


def _scalar(out):
    out = np.asarray(out)
    return float(out) if out.ndim == 0 else out


def janssen_y0(K, mu_w, W, r, L=None):
    """Janssen length of a rectangular container, Eq. 27 [m]:
    ``y0 = (L - 2r)(W - 2r) / (2 K mu_w (L + W - 4r))``.

    ``W``, ``L`` container width and length [m], ``r`` grain radius [m],
    ``K`` Eq. 28, ``mu_w`` wall friction. ``L=None`` is the 2D case (disks of
    unit depth between two walls, the ``L -> infinity`` limit):
    ``y0 = (W - 2r) / (2 K mu_w)``.
    """
    K = _positive_array("K", K)
    mu_w = _positive_array("mu_w", mu_w)
    return _scalar(_y0_geometry(W, r, L) / (K * mu_w))


def janssen_wall_friction(y0, K, W, r, L=None):
    """Effective wall friction ``mu_w_bar`` that makes Eq. 27 give the
    fitted Janssen length ``y0`` [m] (the dotted curve of Fig. 5);
    dimensionless. Other arguments as in :func:`janssen_y0`."""
    y0 = _positive_array("y0", y0)
    K = _positive_array("K", K)
    return _scalar(_y0_geometry(W, r, L) / (K * y0))


def janssen_K_from_y0(y0, mu_w, W, r, L=None):
    """Coefficient of earth pressure ``K`` that makes Eq. 27 give ``y0`` [m]
    for the wall friction ``mu_w``; dimensionless."""
    y0 = _positive_array("y0", y0)
    mu_w = _positive_array("mu_w", mu_w)
    return _scalar(_y0_geometry(W, r, L) / (mu_w * y0))


def janssen_sigma0(y0, phi_p, rho_p, g: float = G, rho_f: float = 0.0):
    """Saturating stress of Eq. 26 [Pa]: ``sigma0 = phi_p (rho_p - rho_f) g y0``.

    ``y0`` [m], ``phi_p`` packing fraction (0, 1], ``rho_p`` grain density
    [kg/m^3], ``g`` [m/s^2]; ``rho_f`` [kg/m^3] > 0 gives the apparent
    (buoyant) weight of immersed grains (Sect. 4.2). In 2D the same formula
    holds per unit depth, with ``phi_p`` the area fraction.
    """
    y0 = _positive_array("y0", y0)
    phi = _positive("phi_p", phi_p)
    if phi > 1:
        raise ValueError(f"phi_p must lie in (0, 1], got {phi_p!r}")
    rho_p = _positive("rho_p", rho_p)
    rho_f = _positive("rho_f", rho_f, allow_zero=True)
    if rho_f >= rho_p:
        raise ValueError(f"rho_f must be < rho_p (grains that sink), got rho_f={rho_f!r}, rho_p={rho_p!r}")
    g = _positive("g", g)
    return _scalar(phi * (rho_p - rho_f) * g * y0)


def janssen_profile(y, H: float, y0: float, sigma0: float | None = None, *, Q0: float = 0.0, phi_p=None,
                    rho_p=None, g: float = G, rho_f: float = 0.0):  # fmt: skip
    """Janssen's vertical stress with a top load, Eq. 26 + Eq. 29 [Pa]:

    ``sigma_yy(y) = sigma0 (1 - exp(-(H - y)/y0)) + Q0 exp(-(H - y)/y0)``.

    ``y`` heights [m] (y up, ``H`` the top of the column [m]); ``y0`` [m];
    ``sigma0`` [Pa], or None to take ``phi_p (rho_p - rho_f) g y0``
    (:func:`janssen_sigma0`); ``Q0`` top load [Pa]. Returns an array like
    ``y`` [Pa].
    """
    y = _array("y", y)
    H = float(_array("H", H, ndim=0))
    y0 = _positive("y0", y0)
    if sigma0 is None:
        if phi_p is None or rho_p is None:
            raise ValueError("janssen_profile needs sigma0 [Pa], or phi_p and rho_p [kg/m^3] for Eq. 26")
        sigma0 = janssen_sigma0(y0, phi_p, rho_p, g, rho_f)
    sigma0 = float(_array("sigma0", sigma0, ndim=0))
    Q0 = float(_array("Q0", Q0, ndim=0))
    e = np.exp(-(H - y) / y0)
    return _scalar(sigma0 * (1.0 - e) + Q0 * e)


@dataclass
class JanssenFit:
    """Result of :func:`fit_janssen`: ``y0`` [m], ``sigma0`` [Pa], ``Q0``
    [Pa], their standard errors (``*_err``, from the fit covariance; 0 when
    fixed), ``rms`` residual [Pa], and when the geometry was given ``K``
    (Eq. 27 with the given ``mu_w``) or ``mu_w`` (the effective wall friction
    of Fig. 5, Eq. 27 with the given ``K``), else None."""

    y0: float
    sigma0: float
    Q0: float
    y0_err: float
    sigma0_err: float
    Q0_err: float
    rms: float
    K: float | None = None
    mu_w: float | None = None


def fit_janssen(y, sigma_yy, H: float, *, phi_p=None, rho_p=None, g: float = G, rho_f: float = 0.0,
                fit_Q0: bool = True, p0=None, K=None, mu_w=None, W=None, r=None, L=None) -> JanssenFit:  # fmt: skip
    """Least-squares fit of Eq. 26 + 29 to a width-averaged ``sigma_yy(y)``.

    Free parameters: ``y0`` [m], ``Q0`` [Pa] (unless ``fit_Q0=False``: Q0 =
    0) and ``sigma0`` [Pa] unless both ``phi_p`` and ``rho_p`` are given, in
    which case ``sigma0 = phi_p (rho_p - rho_f) g y0`` (Eq. 26; ``rho_f`` for
    the apparent weight). ``y`` (n,) heights [m], ``sigma_yy`` (n,) [Pa],
    ``H`` the column top [m] (with the load Q0 standing for the grains above
    it). ``p0`` optional initial guess ``(y0, [sigma0], [Q0])`` in that
    order. With the geometry (``W``, ``r``, optional ``L`` [m], Eq. 27):
    given ``mu_w``, returns the ``K`` that explains y0; given ``K`` (e.g.
    :func:`janssen_K` of mu_p), the effective wall friction ``mu_w``.
    Uses :func:`scipy.optimize.curve_fit` (scipy imported here).
    """
    y = _array("y", y, ndim=1)
    s = _array("sigma_yy", sigma_yy, ndim=1)
    if s.shape != y.shape:
        raise ValueError(f"sigma_yy must have the shape of y {y.shape}, got {s.shape}")
    H = float(_array("H", H, ndim=0))
    tied = phi_p is not None and rho_p is not None
    npar = 1 + (0 if tied else 1) + (1 if fit_Q0 else 0)
    if y.size < npar:
        raise ValueError(f"need at least {npar} points to fit, got {y.size}")
    if tied:
        coef = janssen_sigma0(1.0, phi_p, rho_p, g, rho_f)  # sigma0 per metre of y0 [Pa/m]
    from scipy.optimize import curve_fit

    def unpack(p):
        y0 = p[0]
        k = 1
        if tied:
            sig0 = coef * y0
        else:
            sig0 = p[k]
            k += 1
        q0 = p[k] if fit_Q0 else 0.0
        return y0, sig0, q0

    def model(yy, *p):
        y0, sig0, q0 = unpack(p)
        e = np.exp(-(H - yy) / y0)
        return sig0 * (1.0 - e) + q0 * e

    depth = H - y
    if p0 is None:
        smax = float(np.max(np.abs(s))) or 1.0
        y0g = smax / coef if tied else max(float(np.ptp(depth)) / 3.0, 1e-12)
        if tied:
            y0g = min(max(y0g, 1e-3 * max(float(np.ptp(depth)), 1e-12)), 1e3 * max(float(np.ptp(depth)), 1e-12))
        guess = [y0g]
        if not tied:
            guess.append(smax)
        if fit_Q0:
            guess.append(float(s[np.argmin(depth)]))
    else:
        guess = [float(v) for v in np.atleast_1d(p0)]
        if len(guess) != npar:
            raise ValueError(f"p0 must have {npar} entries (y0, [sigma0], [Q0]), got {p0!r}")
        if not guess[0] > 0:
            raise ValueError(f"p0[0] (y0 guess) must be > 0 [m], got {guess[0]!r}")
    lower = [1e-12 * max(float(np.ptp(depth)), 1.0)] + [-np.inf] * (npar - 1)
    try:
        popt, pcov = curve_fit(model, y, s, p0=guess, bounds=(lower, [np.inf] * npar), method="trf",
                               x_scale="jac", ftol=1e-15, xtol=1e-15, gtol=1e-15, max_nfev=10000)  # fmt: skip
    except RuntimeError as exc:
        raise ValueError(f"the Janssen fit did not converge from p0={guess}: {exc}") from exc
    err = np.sqrt(np.clip(np.diag(pcov), 0, None)) if np.all(np.isfinite(pcov)) else np.full(npar, np.nan)
    y0, sig0, q0 = unpack(popt)
    k = 1
    if tied:
        sig0_err = coef * err[0]
    else:
        sig0_err = err[k]
        k += 1
    q0_err = err[k] if fit_Q0 else 0.0
    rms = float(np.sqrt(np.mean((model(y, *popt) - s) ** 2)))
    out = JanssenFit(float(y0), float(sig0), float(q0), float(err[0]), float(sig0_err), float(q0_err), rms)
    if W is not None and r is not None:
        if mu_w is not None:
            out.K = float(janssen_K_from_y0(y0, mu_w, W, r, L))
        if K is not None:
            out.mu_w = float(janssen_wall_friction(y0, K, W, r, L))
    elif mu_w is not None or K is not None:
        raise ValueError("K or mu_w need the container geometry W and r [m] (and L in 3D) for Eq. 27")
    return out


# --------------------------------------------------------- drag number
def static_pressure(y_c, H: float, y0: float, phi_p: float, rho_p: float, g: float = G, rho_f: float = 0.0,
                    Q0: float = 0.0):  # fmt: skip
    """Static stress at the obstacle ``P = sigma_yy(y_c)`` from Eq. 26 (+29)
    [Pa], with the apparent weight ``(rho_p - rho_f) g`` when ``rho_f > 0``
    (Sect. 4.2). ``y_c`` obstacle height [m]; other arguments as in
    :func:`janssen_profile`."""
    return janssen_profile(y_c, H, y0, None, Q0=Q0, phi_p=phi_p, rho_p=rho_p, g=g, rho_f=rho_f)


def drag_number(F, P, D: float, W: float | None = None):
    """Dimensionless drag ``F* = F / (P D W)``, Eq. 30.

    ``F`` drag [N] (2D: N/m), ``P`` static stress at the obstacle [Pa]
    (:func:`static_pressure`; with ``rho_f`` for the apparent-weight variant
    of immersed flows), ``D`` obstacle diameter [m], ``W`` the obstacle's
    length across the flow [m] (3D). ``W=None``: 2D per unit depth, ``F* = F
    / (P D)`` with F in N/m. Arrays broadcast."""
    F = _array("F", F)
    P = _positive_array("P", P)
    D = _positive("D", D)
    w = 1.0 if W is None else _positive("W", W)
    return _scalar(F / (P * D * w))


def drag_number_janssen(F, D: float, y_c, H: float, y0: float, phi_p: float, rho_p: float, *, W=None,
                        g: float = G, rho_f: float = 0.0, Q0: float = 0.0):  # fmt: skip
    """Eq. 30 with ``P`` from Eq. 26 at the obstacle height ``y_c`` [m]:
    ``F* = F / (sigma_yy(y_c) D W)``; ``rho_f`` [kg/m^3] > 0 gives the
    apparent-weight variant of immersed flows (Sect. 4.2, Fig. 10). Units as
    in :func:`drag_number` and :func:`static_pressure`."""
    P = static_pressure(y_c, H, y0, phi_p, rho_p, g, rho_f, Q0)
    return drag_number(F, P, D, W)


def fstar_linear(mu_w, A, B):
    """Eq. 31: ``F* = A mu_w + B`` (dimensionless)."""
    return _scalar(A * _array("mu_w", mu_w) + B)


def fit_fstar_linear(mu_w, Fstar, mu_w_min: float = 0.3):
    """Least-squares fit of Eq. 31, ``F* = A mu_w + B``, on the points with
    ``mu_w >= mu_w_min`` (0.3 in the paper). Returns ``(A, B)``
    (dimensionless)."""
    mu = _array("mu_w", mu_w, ndim=1)
    fs = _array("Fstar", Fstar, ndim=1)
    if fs.shape != mu.shape:
        raise ValueError(f"Fstar must have the shape of mu_w {mu.shape}, got {fs.shape}")
    sel = mu >= mu_w_min
    if np.unique(mu[sel]).size < 2:
        raise ValueError(f"need >= 2 distinct mu_w >= mu_w_min={mu_w_min!r} to fit Eq. 31, got {mu[sel].tolist()}")
    A, B = np.polyfit(mu[sel], fs[sel], 1)
    return float(A), float(B)


def A_of_mu_p(mu_p, a: float = 2.6, b: float = 0.074):
    """Eq. 32: slope of Eq. 31 against particle friction, ``A = a / (b +
    mu_p)`` (paper: a = 2.6, b = 0.074); dimensionless."""
    mu = _positive_array("mu_p", mu_p, allow_zero=True)
    return _scalar(a / (b + mu))


def fit_A_of_mu_p(mu_p, A):
    """Fit of Eq. 32, ``A = a / (b + mu_p)``, as the straight line ``1/A =
    mu_p / a + b / a`` (least squares on 1/A; exact for exact data). Returns
    ``(a, b)``."""
    mu = _array("mu_p", mu_p, ndim=1)
    A = _array("A", A, ndim=1)
    if A.shape != mu.shape or mu.size < 2:
        raise ValueError(f"A and mu_p must have the same length >= 2, got {A.shape}, {mu.shape}")
    if np.any(A <= 0):
        raise ValueError(f"A must be > 0 for Eq. 32, got min {float(A.min())!r}")
    slope, icpt = np.polyfit(mu, 1.0 / A, 1)
    if slope <= 0:
        raise ValueError(f"1/A does not increase with mu_p (slope {slope!r}): Eq. 32 does not apply")
    return float(1.0 / slope), float(icpt / slope)


def fstar_gauss(mu_w, A, B, C, D):
    """Eq. 33: ``F* = A mu_w + B exp(-C (mu_w - D)^2)`` (dimensionless)."""
    mu = _array("mu_w", mu_w)
    return _scalar(A * mu + B * np.exp(-C * (mu - D) ** 2))


def fit_fstar_gauss(mu_w, Fstar, A: float | None = None, p0=None):
    """Least-squares fit of Eq. 33 on all ``mu_w`` (scipy ``curve_fit``).
    ``A`` given (e.g. from Eq. 31/32) is held fixed. ``p0`` initial guess of
    the free parameters ``([A], B, C, D)``. Returns ``(A, B, C, D)``."""
    from scipy.optimize import curve_fit

    mu = _array("mu_w", mu_w, ndim=1)
    fs = _array("Fstar", Fstar, ndim=1)
    if fs.shape != mu.shape:
        raise ValueError(f"Fstar must have the shape of mu_w {mu.shape}, got {fs.shape}")
    nfree = 3 if A is not None else 4
    if mu.size < nfree:
        raise ValueError(f"need >= {nfree} points to fit Eq. 33, got {mu.size}")
    if A is None:
        def model(m, A_, B, C, D):
            return A_ * m + B * np.exp(-C * (m - D) ** 2)
        if p0 is None:
            slope = np.polyfit(mu, fs, 1)[0]
            p0 = [slope, float(np.ptp(fs)) or 1.0, 10.0, float(mu[np.argmax(fs - slope * mu)])]
    else:
        Afix = float(A)

        def model(m, B, C, D):
            return Afix * m + B * np.exp(-C * (m - D) ** 2)
        if p0 is None:
            res = fs - Afix * mu
            p0 = [float(np.max(res)) or 1.0, 10.0, float(mu[np.argmax(res)])]
    if len(p0) != nfree:
        raise ValueError(f"p0 must have {nfree} entries, got {p0!r}")
    try:
        popt, _ = curve_fit(model, mu, fs, p0=p0, maxfev=20000)
    except RuntimeError as exc:
        raise ValueError(f"the Eq. 33 fit did not converge from p0={p0}: {exc}") from exc
    if A is None:
        return tuple(float(v) for v in popt)
    return (float(A),) + tuple(float(v) for v in popt)


def fit_friction_sweep(mu_p, mu_w, Fstar, mu_w_min: float = 0.3) -> dict:
    """Fits of Eq. 31-32 over a friction sweep table (Fig. 9).

    ``mu_p``, ``mu_w``, ``Fstar`` flat arrays (one row per run; repeated runs
    of a pair are averaged by the least squares). For every distinct mu_p with
    at least two mu_w >= mu_w_min, Eq. 31 gives (A, B); Eq. 32 is then fitted
    to A(mu_p) when there are >= 2 such mu_p. Returns ``{"mu_p": (k,), "A":
    (k,), "B": (k,), "a": float | None, "b": float | None}``.
    """
    mp = _array("mu_p", mu_p, ndim=1)
    mw = _array("mu_w", mu_w, ndim=1)
    fs = _array("Fstar", Fstar, ndim=1)
    if not (mp.shape == mw.shape == fs.shape):
        raise ValueError(f"mu_p, mu_w, Fstar must have one shape, got {mp.shape}, {mw.shape}, {fs.shape}")
    keys, inv = np.unique(mp, return_inverse=True)
    sel = mw >= mu_w_min
    ok = np.array([np.unique(mw[(inv == k) & sel]).size >= 2 for k in range(keys.size)], dtype=bool)
    # one line per mu_p value (k of them, not grains): closed-form least squares by bincount
    w = sel.astype(float)
    n = np.bincount(inv, weights=w, minlength=keys.size)
    sx = np.bincount(inv, weights=w * mw, minlength=keys.size)
    sy = np.bincount(inv, weights=w * fs, minlength=keys.size)
    sxx = np.bincount(inv, weights=w * mw * mw, minlength=keys.size)
    sxy = np.bincount(inv, weights=w * mw * fs, minlength=keys.size)
    with np.errstate(invalid="ignore", divide="ignore"):
        den = n * sxx - sx * sx
        A = (n * sxy - sx * sy) / den
        B = (sy - A * sx) / n
    out = {"mu_p": keys[ok], "A": A[ok], "B": B[ok], "a": None, "b": None}
    if ok.sum() >= 2 and np.all(A[ok] > 0):
        out["a"], out["b"] = fit_A_of_mu_p(keys[ok], A[ok])
    return out


# ------------------------------------------------- dimensionless numbers
def froude(V, L: float, g: float = G, rho_p: float | None = None, rho_f: float = 0.0):
    """Froude number ``Fr = V / sqrt(g' L)`` (Sect. 4.2), with the apparent
    gravity ``g' = (1 - rho_f/rho_p) g`` when immersed (``rho_p`` given).
    ``V`` [m/s], ``L`` length [m] (the obstacle D in the paper), ``g``
    [m/s^2], densities [kg/m^3]. Dimensionless."""
    V = _array("V", V)
    L = _positive("L", L)
    g = _positive("g", g)
    rho_f = _positive("rho_f", rho_f, allow_zero=True)
    if rho_p is None:
        if rho_f > 0:
            raise ValueError("froude: rho_f > 0 needs rho_p for the buoyancy correction")
        gp = g
    else:
        rho_p = _positive("rho_p", rho_p)
        if rho_f >= rho_p:
            raise ValueError(f"rho_f must be < rho_p, got rho_f={rho_f!r}, rho_p={rho_p!r}")
        gp = (1.0 - rho_f / rho_p) * g
    return _scalar(V / np.sqrt(gp * L))


def reynolds(V, D: float, rho_f: float, eta: float):
    """Reynolds number ``Re = rho_f V D / eta`` (Fig. 10b). ``V`` [m/s],
    ``D`` obstacle diameter [m], ``rho_f`` [kg/m^3], ``eta`` [Pa s]."""
    V = _array("V", V)
    D = _positive("D", D)
    rho_f = _positive_array("rho_f", rho_f)
    eta = _positive_array("eta", eta)
    return _scalar(rho_f * V * D / eta)


def nominal_shear_rate(V, D: float):
    """Shear rate of Sect. 4.2, ``gamma_dot = V / D`` [1/s] (the grain size
    neglected, D/d = 6.35). ``V`` [m/s], ``D`` [m]."""
    return _scalar(_array("V", V) / _positive("D", D))


def shear_thickening_viscosity(gamma_dot, H, n: float = 0.7):
    """Eq. 35: ``eta_s = H gamma_dot^n`` [Pa s], ``gamma_dot`` [1/s], ``H``
    [Pa s^(1+n)], ``n`` (0.7 in the paper). With ``H = eta * (1 s)^n``,
    ``eta_s`` equals the fluid viscosity ``eta`` at 1/s."""
    gd = _positive_array("gamma_dot", gamma_dot, allow_zero=True)
    H = _positive_array("H", H)
    n = float(n)
    if not math.isfinite(n):
        raise ValueError(f"n must be finite, got {n!r}")
    return _scalar(H * gd**n)


def modified_inertial_number(P, gamma_dot, d: float, rho_p: float, eta, beta: float = 39.9):
    """Modified visco-inertial number, Eq. 34 (dimensionless):
    ``I_m = sqrt((rho_p (d gamma_dot)^2 + beta eta gamma_dot) / P)``.

    ``P`` static stress [Pa] (apparent weight when immersed), ``gamma_dot``
    [1/s] (:func:`nominal_shear_rate`), ``d`` grain diameter [m], ``rho_p``
    [kg/m^3], ``eta`` [Pa s], ``beta`` (39.9 fitted in the paper). Arrays
    broadcast."""
    P = _positive_array("P", P)
    gd = _positive_array("gamma_dot", gamma_dot, allow_zero=True)
    d = _positive("d", d)
    rho_p = _positive("rho_p", rho_p)
    eta = _positive_array("eta", eta, allow_zero=True)
    beta = _positive("beta", beta, allow_zero=True)
    return _scalar(np.sqrt((rho_p * (d * gd) ** 2 + beta * eta * gd) / P))


def shear_thickening_number(P, gamma_dot, d: float, rho_p: float, H, n: float = 0.7, beta: float = 39.9):
    """Shear-thickening visco-inertial number, Eq. 36 (dimensionless):
    ``I_s = sqrt((rho_p (d gamma_dot)^2 + beta eta_s gamma_dot) / P)`` with
    ``eta_s = H gamma_dot^n`` (Eq. 35, ``H`` [Pa s^(1+n)]). Other units as
    in :func:`modified_inertial_number`."""
    eta_s = shear_thickening_viscosity(gamma_dot, H, n)
    return modified_inertial_number(P, gamma_dot, d, rho_p, eta_s, beta)


def fit_power_law(x, y):
    """Least-squares fit of ``y = c x^e`` in log-log (the power laws of
    Fig. 10c-d). ``x``, ``y`` > 0 arrays. Returns ``(c, e)``."""
    x = _positive_array("x", x)
    y = _positive_array("y", y)
    if x.shape != y.shape or x.ndim != 1 or x.size < 2:
        raise ValueError(f"x and y must be 1D of the same length >= 2, got {x.shape}, {y.shape}")
    e, lc = np.polyfit(np.log(x), np.log(y), 1)
    return float(np.exp(lc)), float(e)


def fit_collapse(Fstar, P, gamma_dot, d: float, rho_p: float, eta, *, n=None, fit_n: bool = False,
                 I_min: float = 0.0, beta_bounds=(1e-3, 1e5), n_bounds=(0.0, 2.0)) -> dict:  # fmt: skip
    """The beta (Eq. 34), and n (Eq. 35-36) if ``fit_n``, that best collapse
    F* of several runs on a single power law ``F* = c I^e`` (Fig. 10c-d).

    ``Fstar``, ``P`` [Pa], ``gamma_dot`` [1/s], ``eta`` [Pa s] flat arrays
    (one entry per run), ``d`` [m], ``rho_p`` [kg/m^3]. With ``n`` (or
    ``fit_n``) the number is I_s with ``H = eta (1 s)^n`` (Eq. 35: eta_s =
    eta at 1/s); else I_m. The power law is fitted in log-log on the runs
    with ``I >= I_min`` (the fluidised branch; 0: all); the objective is its
    residual sum of squares, minimised over log beta (and n) with scipy.
    Returns ``{"beta", "n" (None for I_m), "c", "e", "rss", "I"}``.
    """
    from scipy.optimize import minimize, minimize_scalar

    fs = _positive_array("Fstar", Fstar)
    P = _positive_array("P", P)
    gd = _positive_array("gamma_dot", gamma_dot)
    eta = _positive_array("eta", eta, allow_zero=True)
    try:
        fs, P, gd, eta = np.broadcast_arrays(fs, P, gd, eta)
    except ValueError as exc:
        raise ValueError(f"Fstar, P, gamma_dot, eta must broadcast, got {fs.shape}, {P.shape}, {gd.shape}, "
                         f"{eta.shape}") from exc
    lo, hi = (_positive("beta_bounds[0]", beta_bounds[0]), _positive("beta_bounds[1]", beta_bounds[1]))

    def number(beta, nn):
        eff = eta if nn is None else eta * gd**nn
        return np.sqrt((rho_p * (d * gd) ** 2 + beta * eff * gd) / P)

    def rss(beta, nn):
        i_m = number(beta, nn)
        sel = i_m >= I_min
        if sel.sum() < 3:
            return 1e300
        X, Y = np.log(i_m[sel]), np.log(fs[sel])
        coef = np.polyfit(X, Y, 1)
        return float(np.sum((np.polyval(coef, X) - Y) ** 2))

    if fit_n:
        best = None
        for n0 in np.linspace(n_bounds[0], n_bounds[1], 5):  # a few starts (not grains)
            r = minimize(lambda p: rss(math.exp(p[0]), p[1]), x0=[math.log(math.sqrt(lo * hi)), n0],
                         method="L-BFGS-B", bounds=[(math.log(lo), math.log(hi)), n_bounds])  # fmt: skip
            if best is None or r.fun < best.fun:
                best = r
        beta, nn = math.exp(best.x[0]), float(best.x[1])
    else:
        nn = None if n is None else float(n)
        grid = np.exp(np.linspace(math.log(lo), math.log(hi), 41))
        vals = np.array([rss(bv, nn) for bv in grid])  # 41 trial betas
        k = int(np.argmin(vals))
        a_, b_ = math.log(grid[max(k - 1, 0)]), math.log(grid[min(k + 1, grid.size - 1)])
        r = minimize_scalar(lambda q: rss(math.exp(q), nn), bounds=(a_, b_), method="bounded",
                            options={"xatol": 1e-10})  # fmt: skip
        beta = math.exp(r.x)
    i_m = number(beta, nn)
    sel = i_m >= I_min
    c, e = fit_power_law(i_m[sel], fs[sel])
    return {"beta": beta, "n": nn, "c": c, "e": e, "rss": rss(beta, nn), "I": i_m}


# ---------------------------------------------------------- kinematics
def grain_velocity_grid(points, x, u, radius: float):
    """Mean grain velocity around grid points (Sect. 4.2, Fig. 11) [m/s].

    The velocity at ``p`` is the mean of ``u`` over the grains whose centre
    lies within ``radius`` [m] of ``p`` (NaN where none). On the stress grid
    (spacing ``s = sqrt(2) d``), ``radius = s / sqrt(2) = d`` covers the
    plane. ``points`` (P, dim) [m], ``x`` (N, dim) [m], ``u`` (N, dim)
    [m/s]. Returns ``(velocity (P, dim) [m/s], count (P,))``.
    """
    pts = _array("points", points, ndim=2)
    dim = pts.shape[1]
    x = _array("x", x, ndim=2, shape=(None, dim))
    u = _array("u", u, ndim=2, shape=(x.shape[0], dim))
    R = _positive("radius", radius)
    s, count = _sum_within(pts, x, u, R)
    with np.errstate(invalid="ignore", divide="ignore"):
        v = np.where(count[:, None] > 0, s / np.maximum(count, 1)[:, None], np.nan)
    return v, count


def shear_rate_grid(velocity, shape, spacing: float):
    """Grain shear rate, Eq. 37 [1/s]: the Frobenius norm of the strain rate
    ``E = (grad u + grad u^T) / 2``, ``gamma_dot = sqrt(sum_ij E_ij^2)``.

    ``velocity`` (P, dim) [m/s] on a regular grid of ``shape`` (C order,
    axis k = coordinate k, as :func:`regular_grid` and
    :func:`grain_velocity_grid` give), ``spacing`` [m]. Derivatives by
    central differences ``(u[i+1] - u[i-1]) / (2 h)`` inside, one-sided at
    the edges (:func:`numpy.gradient`); NaN velocities propagate. Returns
    (P,) [1/s].
    """
    shape = tuple(int(s) for s in np.atleast_1d(shape))
    dim = len(shape)
    if dim not in (2, 3):
        raise ValueError(f"shape must have 2 or 3 entries, got {shape!r}")
    v = _array("velocity", velocity, ndim=2, finite=False)
    if v.shape != (int(np.prod(shape)), dim):
        raise ValueError(f"velocity must have shape ({int(np.prod(shape))}, {dim}) for grid {shape}, got {v.shape}")
    if min(shape) < 2:
        raise ValueError(f"shape needs >= 2 points on every axis for differences, got {shape!r}")
    h = _positive("spacing", spacing)
    field = v.reshape(shape + (dim,))
    grad = np.empty(shape + (dim, dim))
    for i in range(dim):  # velocity components x axes: 4 or 9 array operations
        for j in range(dim):
            grad[..., i, j] = np.gradient(field[..., i], h, axis=j)
    E = 0.5 * (grad + np.swapaxes(grad, -1, -2))
    return np.sqrt(np.sum(E**2, axis=(-1, -2))).reshape(-1)


class Profile(NamedTuple):
    """A velocity profile: bin ``centres`` [m], mean ``speed`` |u| (over the
    grains, [m/s] or divided by V), mean ``velocity`` (k, dim) [m/s], grain
    ``count`` per bin."""

    centres: np.ndarray
    speed: np.ndarray
    velocity: np.ndarray
    count: np.ndarray


def _bin_index(c: np.ndarray, bins, range) -> tuple[np.ndarray, np.ndarray]:
    """Bin edges from ``bins`` (an int: equal bins over ``range``; or edges
    [m]) and the bin of each coordinate in ``c`` (``len(edges) - 1`` for those
    outside: an extra bin the callers drop)."""
    if np.ndim(bins) == 0:
        if not (int(bins) == bins and bins >= 1):
            raise ValueError(f"bins must be an integer >= 1 or an array of edges, got {bins!r}")
        edges = np.linspace(float(range[0]), float(range[1]), int(bins) + 1)
    else:
        edges = _array("bins", bins, ndim=1)
    if edges.size < 2 or np.any(np.diff(edges) <= 0):
        raise ValueError(f"bin edges must be strictly increasing (>= 2 entries), got {edges.tolist()}")
    nb = edges.size - 1
    k = np.clip(np.searchsorted(edges, c, side="right") - 1, 0, nb - 1)
    return edges, np.where((c >= edges[0]) & (c <= edges[-1]), k, nb)


def velocity_profile(x, u, bins, axis: int = 0, *, band=None, band_axis: int = 1, V: float | None = None,
                     range=None) -> Profile:  # fmt: skip
    """Grain velocity profile across the channel (Fig. 11, right).

    Grains are binned along ``axis`` (0: across a vertical channel); only
    those with ``band[0] <= x[:, band_axis] <= band[1]`` count when ``band``
    [m] is given (e.g. one diameter above and below the cylinder). ``bins``
    int (equal bins over ``range`` [m], default the grains' extent) or edges
    [m]. ``V`` [m/s] normalises the speed (|u|/V). Returns a
    :class:`Profile`; empty bins hold NaN.
    """
    x = _array("x", x, ndim=2)
    dim = x.shape[1]
    u = _array("u", u, ndim=2, shape=(x.shape[0], dim))
    for nm, ax in (("axis", axis), ("band_axis", band_axis)):
        if not (isinstance(ax, (int, np.integer)) and 0 <= ax < dim):
            raise ValueError(f"{nm} must be an integer in [0, {dim}), got {ax!r}")
    sel = np.ones(x.shape[0], dtype=bool)
    if band is not None:
        blo, bhi = (float(v) for v in band)
        if not blo <= bhi:
            raise ValueError(f"band must be (lo, hi) with lo <= hi [m], got {band!r}")
        sel = (x[:, band_axis] >= blo) & (x[:, band_axis] <= bhi)
    c = x[sel, axis]
    us = u[sel]
    if np.ndim(bins) == 0 and range is None:
        if c.size == 0:
            raise ValueError("no grain in the band: give range=(lo, hi) [m] for the bins")
        range = (c.min(), c.max())
    edges, k = _bin_index(c, bins, range)
    nb = edges.size - 1
    cnt = np.bincount(k, minlength=nb + 1)[:nb]
    spd = np.linalg.norm(us, axis=1)
    if V is not None:
        spd = spd / _positive("V", V)
    with np.errstate(invalid="ignore", divide="ignore"):
        den = np.where(cnt > 0, cnt, 1)
        speed = np.where(cnt > 0, np.bincount(k, weights=spd, minlength=nb + 1)[:nb] / den, np.nan)
        vel = np.stack([np.bincount(k, weights=us[:, j], minlength=nb + 1)[:nb] / den for j in np.arange(dim)], 1)
    vel[cnt == 0] = np.nan
    return Profile(0.5 * (edges[:-1] + edges[1:]), speed, vel, cnt)
