"""Benchmark case files for the grain solver and simple test packings.

Numpy only: this module is imported both by the project venv (our NSCD
solver) and by the MigFlow venv (``benchmarks/migflow_grains.py``), so that
both codes start from exactly the same grains.

Case-file format (``.npz``, written by :func:`write_case`)
--------------------------------------------------------
All quantities are SI.

=================  ===========  ==============================================
field              shape/type   meaning
=================  ===========  ==============================================
``dim``            int          2 (disks) or 3 (spheres)
``positions``      (N, dim)     grain centres [m]
``radii``          (N,)         grain radii [m]
``density``        float        grain density [kg/m^3]; mass = rho*pi*r^2 in
                                2D (per metre of depth), rho*4/3*pi*r^3 in 3D
``box_lo``         (dim,)       lower corner of the box [m]
``box_hi``         (dim,)       upper corner of the box [m]; all 2*dim sides
                                of the box are fixed walls of infinite mass
``gravity``        (dim,)       gravity [m/s^2]
``dt``             float        time step [s]
``tolerance``      float        geometric tolerance zeta of Eq. 15 [m]
                                (absolute, metres)
``mu_grains``      float        Coulomb friction grain-grain
``mu_walls``       float        Coulomb friction grain-wall
``n_warmup``       int          untimed steps run before timing
``n_steps``        int          timed steps
``inertia_factor`` float        a in I = a m r^2 (optional; default 1/2 for
                                disks, 2/5 for spheres, the solid-body
                                values MigFlow also uses)
=================  ===========  ==============================================

Extra fields (e.g. ``velocities`` (N, dim) [m/s], ``description`` str) may be
stored too; :func:`read_case` returns every field it finds.
"""

from __future__ import annotations

import numpy as np

REQUIRED = (
    "dim",
    "positions",
    "radii",
    "density",
    "box_lo",
    "box_hi",
    "gravity",
    "dt",
    "tolerance",
    "mu_grains",
    "mu_walls",
    "n_warmup",
    "n_steps",
)
_SCALAR_FLOAT = ("density", "dt", "tolerance", "mu_grains", "mu_walls", "inertia_factor")
_SCALAR_INT = ("dim", "n_warmup", "n_steps")


def default_inertia_factor(dim: int) -> float:
    """Solid disk (1/2) in 2D, solid sphere (2/5) in 3D."""
    return 0.5 if int(dim) == 2 else 0.4


def _check(case: dict) -> dict:
    missing = [k for k in REQUIRED if k not in case]
    if missing:
        raise ValueError(f"case is missing fields: {missing}")
    dim = int(case["dim"])
    if dim not in (2, 3):
        raise ValueError(f"dim must be 2 or 3, got {dim}")
    x = np.asarray(case["positions"], dtype=np.float64)
    r = np.asarray(case["radii"], dtype=np.float64).reshape(-1)
    if x.ndim != 2 or x.shape[1] != dim:
        raise ValueError(f"positions must have shape (N, {dim}), got {x.shape}")
    if r.shape[0] != x.shape[0]:
        raise ValueError("radii and positions differ in length")
    if not np.all(np.isfinite(x)) or not np.all(np.isfinite(r)):
        raise ValueError("positions/radii contain NaN or inf")
    if np.any(r <= 0):
        raise ValueError("radii must be > 0")
    for k in ("box_lo", "box_hi", "gravity"):
        v = np.asarray(case[k], dtype=np.float64).reshape(-1)
        if v.shape != (dim,):
            raise ValueError(f"{k} must have shape ({dim},), got {v.shape}")
        case[k] = v
    if np.any(case["box_hi"] <= case["box_lo"]):
        raise ValueError("box_hi must be > box_lo on every axis")
    for k in _SCALAR_FLOAT:
        if k in case:
            case[k] = float(case[k])
    for k in _SCALAR_INT:
        case[k] = int(case[k])
    if case["density"] <= 0 or case["dt"] <= 0 or case["tolerance"] <= 0:
        raise ValueError("density, dt and tolerance must be > 0")
    if case["mu_grains"] < 0 or case["mu_walls"] < 0:
        raise ValueError("friction coefficients must be >= 0")
    if case["n_warmup"] < 0 or case["n_steps"] < 1:
        raise ValueError("n_warmup >= 0 and n_steps >= 1 required")
    case.setdefault("inertia_factor", default_inertia_factor(dim))
    case["positions"] = x
    case["radii"] = r
    return case


def write_case(path, **fields) -> None:
    """Write a benchmark case to ``path`` (.npz); see the module docstring.

    ``inertia_factor`` defaults to :func:`default_inertia_factor`.
    """
    case = _check(dict(fields))
    np.savez(path, **{k: np.asarray(v) for k, v in case.items()})


def read_case(path) -> dict:
    """Read a case written by :func:`write_case`; returns a dict of fields
    (scalars as Python int/float, arrays as float64 numpy arrays)."""
    with np.load(path, allow_pickle=False) as f:
        case = {k: f[k] for k in f.files}
    for k, v in case.items():
        if v.ndim == 0 and v.dtype.kind in "US":
            case[k] = str(v)
    return _check(case)


def lattice_packing(
    dim: int,
    n_grains: int,
    radius: float,
    polydispersity: float = 0.05,
    seed: int = 0,
    aspect=None,
    lattice: str = "square",
):
    """A quick dense-ish packing for tests (not settled).

    Grains sit on a square (2D) / cubic (3D) lattice of spacing
    ``2*(1+p)*radius`` (p = polydispersity) filling the lower part of a box;
    radii are uniform in ``[(1-p) r, (1+p) r]``; centres are jittered by at
    most the free space left, so that no two grains and no grain and wall
    overlap. The lattice is about square/cubic (``n**(1/dim)`` grains per
    side; ``aspect`` = grains per side along each axis overrides it); the box
    has the lattice's width and is 1.5 times its height (gravity along the
    last axis is assumed), so the top wall is not touched.

    ``lattice="hex"`` uses a triangular lattice (2D) or an FCC lattice (ABC
    stacked triangular layers, 3D) of nearest-neighbour distance
    ``2*(1+p)*radius`` instead, in a box ``ceil(n**(1/dim))`` spacings wide:
    it is already close to a stable dense packing under gravity (the square /
    cubic stack collapses when it is settled, which makes settling slow).
    Jitter then is isotropic, at most 0.9*(spacing/2 - r) from the site.

    Returns ``positions (N, dim), radii (N,), box_lo (dim,), box_hi (dim,)``
    with N == n_grains.
    """
    if lattice not in ("square", "hex"):
        raise ValueError("lattice must be 'square' or 'hex'")
    dim = int(dim)
    if lattice == "hex":
        return _hex_packing(dim, int(n_grains), float(radius), float(polydispersity), seed)
    rng, rmin, rmax, h = _lattice_setup(dim, n_grains, radius, polydispersity, seed)
    if aspect is None:
        m = int(np.ceil(n_grains ** (1.0 / dim)))
        counts = [m] * dim
        # Fewer layers if the square/cube is not needed in full.
        base = m ** (dim - 1)
        counts[-1] = int(np.ceil(n_grains / base))
    else:
        counts = [int(c) for c in aspect]
        if len(counts) != dim or np.prod(counts) < n_grains:
            raise ValueError("aspect must give dim counts with product >= n")
    axes = [np.arange(c) for c in counts]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, dim)
    # Fill layer by layer from the bottom (last axis).
    order = np.lexsort(tuple(grid[:, k] for k in range(dim)))
    grid = grid[order][:n_grains]
    radii = rng.uniform(rmin, rmax, n_grains)
    centres = (grid + 0.5) * h
    # Jitter inside the free space of each lattice cell: |jitter| <= h/2 - r
    # per axis keeps every grain in its own cell, so no overlaps.
    free = (0.5 * h - radii)[:, None]
    jitter = rng.uniform(-1.0, 1.0, (n_grains, dim)) * free * 0.9
    positions = centres + jitter
    box_lo = np.zeros(dim)
    box_hi = np.array(counts, dtype=np.float64) * h
    box_hi[-1] *= 1.5
    return positions, radii, box_lo, box_hi


def _lattice_setup(dim, n_grains, radius, polydispersity, seed):
    """Checked inputs -> (rng, rmin, rmax, lattice spacing: a gap of 0.1 % of rmax)."""
    if dim not in (2, 3):
        raise ValueError("dim must be 2 or 3")
    if n_grains < 1 or radius <= 0 or not (0 <= polydispersity < 1):
        raise ValueError("need n_grains >= 1, radius > 0, 0 <= p < 1")
    rmax = (1.0 + polydispersity) * radius
    rmin = (1.0 - polydispersity) * radius
    return np.random.default_rng(seed), rmin, rmax, 2.0 * rmax * 1.001


def _hex_packing(dim, n_grains, radius, polydispersity, seed):
    rng, rmin, rmax, h = _lattice_setup(dim, n_grains, radius, polydispersity, seed)
    m = int(np.ceil(n_grains ** (1.0 / dim)))
    width = m * h
    pts = []
    count = 0
    k = 0
    while count < n_grains:
        # One horizontal layer (2D: a row; 3D: a triangular layer).
        if dim == 2:
            x = 0.5 * h + (k % 2) * 0.5 * h + h * np.arange(m + 1)
            x = x[x <= width - 0.5 * h + 1e-12 * h]
            layer = np.stack([x, np.full(x.shape, 0.5 * h + k * h * np.sqrt(3) / 2)], axis=1)
        else:
            nj = int(np.ceil(width / (h * np.sqrt(3) / 2))) + 2
            i, j = np.meshgrid(np.arange(-2, m + 2), np.arange(-2, nj), indexing="ij")
            sx = (k % 3) * 0.5 * h
            sy = (k % 3) * h / (2.0 * np.sqrt(3))
            x = 0.5 * h + i * h + (j % 2) * 0.5 * h + sx
            y = 0.5 * h + j * h * np.sqrt(3) / 2 + sy
            inside = (
                (x >= 0.5 * h - 1e-12 * h)
                & (x <= width - 0.5 * h + 1e-12 * h)
                & (y >= 0.5 * h - 1e-12 * h)
                & (y <= width - 0.5 * h + 1e-12 * h)
            )
            x, y = x[inside], y[inside]
            layer = np.stack([x, y, np.full(x.shape, 0.5 * h + k * h * np.sqrt(2.0 / 3.0))], axis=1)
        pts.append(layer)
        count += len(layer)
        k += 1
    sites = np.concatenate(pts)[:n_grains]
    radii = rng.uniform(rmin, rmax, n_grains)
    # Isotropic jitter of norm <= 0.9 (h/2 - r): |x_a - x_b| >= h - (h/2 - r_a)
    # - (h/2 - r_b) = r_a + r_b, and a grain stays h/2 - (h/2 - r) = r from a
    # wall at most, so nothing overlaps.
    d = rng.normal(size=(n_grains, dim))
    d /= np.linalg.norm(d, axis=1)[:, None]
    u = rng.uniform(0.0, 1.0, n_grains) ** (1.0 / dim)
    positions = sites + d * (0.9 * u * (0.5 * h - radii))[:, None]
    box_lo = np.zeros(dim)
    box_hi = np.full(dim, width)
    box_hi[-1] = 1.5 * (sites[:, -1].max() + 0.5 * h)
    return positions, radii, box_lo, box_hi
