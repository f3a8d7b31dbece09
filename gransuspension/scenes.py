"""Scene builders: the meshes, fluids and boundaries a demo starts from.

One job: turn a few geometric and physical parameters (SI units) into ready
solvers, with the paper's values as defaults where a scene has them. The mesh
scripts are :mod:`gransuspension.meshes` (gmsh API).

- :func:`fluid_box`, :func:`box_walls`: a closed box of fluid;
- :func:`channel_scene`, :func:`hopper_scene`: the paper's drag scenes
  (Sect. 3-4), a cylinder in a vertical channel (dry or immersed) or hopper
  (dry), 2D or 3D, returning a :class:`ChannelScene` / :class:`HopperScene`
  whose :meth:`~DragScene.run` records the drag on the cylinder every step
  (Eq. 24), the fluid's own force apart, the stress field (Eq. 25) with its
  Janssen fit (Eq. 26-29) and the dimensionless numbers (Eq. 30, 34), in a
  :class:`DragRun`;
- :func:`channel_drag_case`, :func:`hopper_drag_case`: one run as a flat
  dict, the case functions of :mod:`gransuspension.sweeps`.
"""

from __future__ import annotations

import math as _math
import time as _time
from collections.abc import Sequence
from dataclasses import dataclass as _dataclass
from dataclasses import field as _field
from pathlib import Path

import numpy as np
from mpi4py import MPI

from gransuspension import meshes as _meshes

__all__ = [
    "ChannelScene",
    "DragRun",
    "DragScene",
    "HopperScene",
    "StressSnapshot",
    "box_walls",
    "channel_drag_case",
    "channel_scene",
    "fluid_box",
    "hopper_drag_case",
    "hopper_scene",
]


def box_walls(dim: int) -> list[str]:
    """Physical names of the sides of :func:`gransuspension.meshes.box`."""
    return ["left", "right", "bottom", "top"] + (["front", "back"] if dim == 3 else [])


def fluid_box(
    lengths: Sequence[float],
    cell_size: float,
    *,
    density: float,
    viscosity: float,
    gravity: Sequence[float] | None = None,
    comm: MPI.Comm = MPI.COMM_WORLD,
    structured: bool = False,
    size=None,
    **fluid_options,
):
    """A closed box [0, Lx] x [0, Ly] (x [0, Lz]) of fluid with no-slip walls,
    ready for coupling (varying porosity, interaction terms, DG1 fields).

    Args:
        lengths: box sides [m], 2 (2D) or 3 (3D) values.
        cell_size: mesh size [m] (the smooth kernel, the coupling's default,
            takes any; the cell kernel needs cells several grain diameters wide).
        density: fluid density [kg/m^3]; viscosity: dynamic viscosity [Pa s].
        gravity: g [m/s^2] or None.
        comm: MPI communicator of the fluid.
        structured: a transfinite (structured simplex) mesh.
        size: optional ``f(x, y, z)`` [m], the local size of a graded mesh (at most ``cell_size``).
        fluid_options: other :class:`~gransuspension.fluid.FluidSolver` arguments.

    Returns:
        the :class:`~gransuspension.fluid.FluidSolver`.
    """
    import gmsh

    from gransuspension.fluid import FluidSolver, Wall, read_mesh

    from gransuspension.validation import real_array

    lengths = [float(v) for v in real_array("lengths", lengths, shape=(-1,), unit="m", finite=False)]
    dim = len(lengths)
    if dim not in (2, 3):
        raise ValueError(f"lengths={lengths!r}: allowed 2 (2D) or 3 (3D) side lengths [m]")
    if not all(np.isfinite(lengths)) or min(lengths) <= 0:
        raise ValueError(f"lengths={lengths!r}: allowed positive side lengths [m]")
    cell_size = float(real_array("cell_size", cell_size, shape=(), unit="m", finite=False))
    if not (np.isfinite(cell_size) and 0 < cell_size <= max(lengths)):
        raise ValueError(f"cell_size={cell_size!r}: allowed a size in (0, {max(lengths)}] [m]")
    if comm.rank == 0:
        _meshes.box(cell_size, dim, tuple(lengths) + (1.0,) * (3 - dim), structured=structured, size=size)
    md = read_mesh(gmsh, comm, gdim=dim)
    if comm.rank == 0:
        gmsh.finalize()
    opts = {"varying_porosity": True, "interaction": True, "field_degree": 1, **fluid_options}
    return FluidSolver(
        md,
        density=density,
        viscosity=viscosity,
        boundaries={name: Wall() for name in box_walls(dim)},
        gravity=gravity,
        **opts,
    )


# ======================================================================
# The paper's drag scenes (Sect. 3-4): a cylinder in a vertical channel or
# hopper, dry or immersed.
# ======================================================================
#
# Geometry (both scenes): x across, y up, z along the cylinder (3D). The
# cylinder is the regular octagon (``sides``) inscribed in the circle of
# diameter D, a prism across the whole depth in 3D. Units SI; 2D forces per
# metre of depth (N/m).
#
# Channel. Walls at x = 0 and x = width. A bed of fixed grains fills the band
# ``[bed_bottom, bed_top]``; the free grains rest on it. After ``t_rest`` the
# bed moves down at V: a free grain whose centre crosses the bed's top row
# (``y_freeze = bed_top - r``) becomes a fixed grain moving at (0, -V), a fixed
# grain whose centre passes ``bed_bottom`` is removed, and removed grains are
# put back at the top, one row of the packing at a time (the conveyor of the
# paper's Fig. 2 right, with the bed's velocity setting the flow). Reloading
# stops at ``reload_until`` (None: never).
#
# Hopper. A vertical box on a funnel (``funnel_angle`` from horizontal) down to
# an aperture closed by a gate during the rest; at ``t_rest`` the gate slides
# down out of the way, grains leaving below the aperture are removed, and rows
# are reloaded at the top while the level (99 % quantile of the free grains'
# heights) is below ``reload_level`` (until ``reload_until``).
#
# Immersed channel. The fluid fills the channel (mesh of ``cell_size``): no
# slip on the walls and the cylinder, a velocity inlet at the top injecting the
# mean velocity V (0 during the rest) and a natural outlet at the bottom; no
# reloading, and the bed grains that leave are parked below the channel.

G_DEFAULT = 9.81
#: A scene of more grains than this is refused (a unit confusion in the radius
#: is likelier than a run of days: the paper's 3D runs had 1e5 grains).
MAX_SCENE_GRAINS = 10_000_000
PAPER_DIAMETER = 0.0381


def _bad(name, value, allowed):
    """The :class:`~gransuspension.validation.ValidationError` (a ValueError)
    naming a parameter, its value and what is allowed."""
    from gransuspension.validation import Problem, ValidationError, _text

    return ValidationError([Problem(name, _text(value, 200), allowed)])


def _number(name, value, lo=None, hi=None, *, lo_open=False, hi_open=False, unit="", integer=False):
    """A finite number in [lo, hi] (open ends by flag), else ValueError naming
    it; never read from text (``"0.003"`` is refused)."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise _bad(name, value, f"a finite {'integer' if integer else 'number'}{(' [' + unit + ']') if unit else ''}")
    v = float(value)
    if integer and (v != int(v)):
        raise _bad(name, value, "an integer")
    lo_txt = "" if lo is None else (f"> {lo}" if lo_open else f">= {lo}")
    hi_txt = "" if hi is None else (f"< {hi}" if hi_open else f"<= {hi}")
    rng = " and ".join(t for t in (lo_txt, hi_txt) if t)
    u = f" [{unit}]" if unit else ""
    ok = _math.isfinite(v)
    if lo is not None:
        ok = ok and (v > lo if lo_open else v >= lo)
    if hi is not None:
        ok = ok and (v < hi if hi_open else v <= hi)
    if not ok:
        raise _bad(name, value, f"a finite {'integer' if integer else 'number'} {rng}{u}".rstrip())
    return int(v) if integer else v


def _optional(name, value, *args, **kwargs):
    return None if value is None else _number(name, value, *args, **kwargs)


@_dataclass
class StressSnapshot:
    """Eq. 25 on the grid at one time, with its width-averaged profile and
    Janssen fit (Eq. 26-29).

    Attributes: ``time`` [s]; ``points`` (P, dim) [m], ``shape``, ``axes``
    and ``spacing`` [m] of the grid (:func:`analysis.regular_grid`);
    ``sigma`` (P, dim, dim) [Pa] (NaN inside the cylinder); ``y`` (rows,)
    [m], ``sigma_yy`` and ``sigma_xx`` (rows,) [Pa] width averages; ``H``
    the column top [m]; ``phi_p`` the packing fraction of the column;
    ``fit`` the :class:`analysis.JanssenFit` of Eq. 26 (y0 and sigma0 free,
    Q0 = 0: the rows reach the free surface H; None if it failed) on the rows
    ``fit_range`` = (y_lo, y_hi) [m]; ``K`` = sigma_xx/sigma_yy over the
    saturated fitted rows; ``mu_w_eff`` the effective wall friction of Eq. 27
    with that K; ``P`` = sigma_yy at the cylinder height from the fit [Pa].
    """

    time: float
    points: np.ndarray
    shape: tuple
    axes: tuple
    spacing: float
    sigma: np.ndarray
    y: np.ndarray
    sigma_yy: np.ndarray
    sigma_xx: np.ndarray
    H: float
    phi_p: float
    fit_range: tuple
    fit: object = None
    K: float = float("nan")
    mu_w_eff: float = float("nan")
    P: float = float("nan")

    def plane(self):
        """In-plane (x, y) points and 2x2 tensors (a 3D grid: the middle z layer)."""
        if self.points.shape[1] == 2:
            return self.points, self.sigma
        z = self.points[:, 2]
        zc = self.axes[2][len(self.axes[2]) // 2]
        sel = np.isclose(z, zc)
        return self.points[sel][:, :2], self.sigma[sel][:, :2, :2]


@_dataclass
class DragRun:
    """What :meth:`DragScene.run` recorded.

    Attributes: ``t`` (T,) step end times [s]; ``drag`` (T, dim) contact force
    on the cylinder, Eq. 24 [N] (2D: N/m); ``fluid_force`` (T, dim) the
    fluid's own force on the cylinder (dynamic pressure and viscous stress,
    buoyancy left out) [N] or None (dry); ``n_grains`` (T,) grains present
    (fixed bed included); ``converged`` (T,) bool; ``static`` the
    :class:`StressSnapshot` at the end of the rest (None if the run started
    after it); ``flowing`` the snapshot at the end of the run; ``velocity``
    (P, dim) mean grain velocity on the flowing snapshot's grid over the
    flowing window [m/s] (None before the flow); ``shear_rate`` (P,) Eq. 37
    [1/s]; ``summary`` dict of the measurements (:meth:`DragScene.summary`).
    """

    t: np.ndarray
    drag: np.ndarray
    fluid_force: np.ndarray | None
    n_grains: np.ndarray
    converged: np.ndarray
    static: StressSnapshot | None = None
    flowing: StressSnapshot | None = None
    velocity: np.ndarray | None = None
    shear_rate: np.ndarray | None = None
    summary: dict = _field(default_factory=dict)

    def write_csv(self, path, span: float = 0.5) -> Path:
        """The drag time series: t [s], drag components and norm [N or N/m],
        its past-only moving average (``span`` [s], Fig. 3), the fluid's own
        force (when immersed) and the grain count. Written atomically."""
        from gransuspension import analysis

        dim = self.drag.shape[1]
        norm = np.linalg.norm(self.drag, axis=1)
        cols = {"t": self.t}
        for k, ax in enumerate("xyz"[:dim]):
            cols[f"F{ax}"] = self.drag[:, k]
        cols["F_norm"] = norm
        cols["F_norm_avg"] = analysis.moving_average(self.t, norm, span) if len(self.t) else norm
        if self.fluid_force is not None:
            for k, ax in enumerate("xyz"[:dim]):
                cols[f"Ffluid{ax}"] = self.fluid_force[:, k]
        cols["n_grains"] = self.n_grains
        return _write_table(path, cols)

    def write_tables(self, directory) -> list[Path]:
        """Write ``drag.csv`` (:meth:`write_csv`), ``stress_static.csv`` and
        ``stress_flowing.csv`` (:meth:`write_stress`, the snapshots there are)
        and ``summary.json`` into ``directory``; returns the paths."""
        import json

        from gransuspension.validation import check_path

        d = check_path("directory", directory)
        d.mkdir(parents=True, exist_ok=True)
        paths = [self.write_csv(d / "drag.csv")]
        for which in ("static", "flowing"):
            if getattr(self, which) is not None:
                paths.append(self.write_stress(d / f"stress_{which}.csv", which))
        summary = d / "summary.json"
        tmp = summary.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(_json_ready(self.summary), indent=1, allow_nan=False))
        tmp.replace(summary)
        return paths + [summary]

    def write_stress(self, path, which: str = "static") -> Path:
        """One snapshot's stress field as CSV: x, y[, z], sigma_ij [Pa], and the
        principal stresses [Pa] with the angle of the first [rad] (Fig. 7)."""
        from gransuspension import analysis

        snap = getattr(self, which)
        if snap is None:
            raise ValueError(f"which={which!r}: this run has no {which} snapshot")
        dim = snap.points.shape[1]
        cols = {ax: snap.points[:, k] for k, ax in enumerate("xyz"[:dim])}
        for i in range(dim):
            for j in range(dim):
                cols[f"s{'xyz'[i]}{'xyz'[j]}"] = snap.sigma[:, i, j]
        ok = np.all(np.isfinite(snap.sigma.reshape(len(snap.sigma), -1)), axis=1)
        w = np.full((len(ok), dim), np.nan)
        ang = np.full(len(ok), np.nan)
        if ok.any():
            ww, vv = analysis.principal_stresses(snap.sigma[ok])
            w[ok] = ww
            ang[ok] = np.arctan2(vv[:, 1, 0], vv[:, 0, 0])
        for k in range(dim):
            cols[f"s{k + 1}"] = w[:, k]
        cols["angle1"] = ang
        return _write_table(path, cols)


def _json_ready(value):
    """``value`` with NaN and infinities as None (JSON ``null``: NaN is not
    JSON), NumPy scalars and arrays as Python numbers and lists, and any
    other object as its text."""
    if isinstance(value, dict):
        return {str(k): _json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_json_ready(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float):
        return value if _math.isfinite(value) else None
    if isinstance(value, (bool, int, str)) or value is None:
        return value
    return str(value)


def _write_table(path, cols: dict) -> Path:
    """CSV of equal-length columns, written to a temporary name then renamed."""
    import os

    from gransuspension.validation import check_path

    p = check_path("path", path, file=True)
    p.parent.mkdir(parents=True, exist_ok=True)
    names = list(cols)
    data = np.column_stack([np.asarray(cols[n], dtype=float) for n in names]) if names else np.zeros((0, 0))
    tmp = p.with_name(p.name + ".tmp")
    np.savetxt(tmp, data, delimiter=",", header=",".join(names), comments="", fmt="%.10g")
    os.replace(tmp, p)
    return p


def _segment_distance(pts, a, b):
    """Distances from points (n, 2) to the segment a-b."""
    ab = b - a
    t = np.clip(((pts - a) @ ab) / max(float(ab @ ab), 1e-300), 0.0, 1.0)
    return np.linalg.norm(pts - (a + t[:, None] * ab), axis=1)


def _inside_polygon(pts, poly):
    """Even-odd rule: points (n, 2) inside the polygon (m, 2)."""
    x, y = pts[:, 0], pts[:, 1]
    inside = np.zeros(len(pts), dtype=bool)
    m = len(poly)
    for i in range(m):  # over polygon edges (a handful)
        x0, y0 = poly[i]
        x1, y1 = poly[(i + 1) % m]
        cross = (y0 > y) != (y1 > y)
        with np.errstate(divide="ignore", invalid="ignore"):
            xi = x0 + (y - y0) * (x1 - x0) / (y1 - y0)
        inside ^= cross & (x < xi)
    return inside


class DragScene:
    """Common part of :func:`channel_scene` and :func:`hopper_scene`: the grains,
    boundaries, optional fluid, the :class:`~gransuspension.simulation.Simulation`,
    and the measurements of a drag run.

    Attributes: ``simulation``, ``solver`` (GrainSolver), ``grains``,
    ``boundaries``, ``fluid`` (None when dry), ``cylinder`` (the boundary
    group name of the obstacle, "cylinder"), ``geometry`` (dict of the
    numbers the measurement needs, SI: ``width``, ``depth`` (3D) or None,
    ``D``, ``x_c``, ``y_c`` (cylinder centre), ``H`` (initial column top),
    ``y_floor`` (bottom of the free grains' column), ``radius``,
    ``cylinder_area``, ...), ``params`` (every parameter, resolved), ``dim``.
    """

    kind = "scene"

    # ------------------------------------------------------------ building
    def _common_checks(self, p):
        from gransuspension.validation import check_path

        if isinstance(p["dim"], bool) or not isinstance(p["dim"], (int, np.integer)) or p["dim"] not in (2, 3):
            raise _bad("dim", p["dim"], "2 or 3")
        if not isinstance(p["cylinder"], (bool, np.bool_)):
            raise _bad("cylinder", p["cylinder"], "True or False")
        for name in ("output_every", "progress_every"):
            _number(name, p[name], 0, integer=True)
        check_path("output", p["output"])
        check_path("checkpoint_dir", p["checkpoint_dir"])
        _number("checkpoint_every", p["checkpoint_every"], 0, integer=True)
        if p["mesh_path"] is not None:
            check_path("mesh_path", p["mesh_path"], file=True)
            if Path(p["mesh_path"]).suffix != ".msh":
                raise _bad("mesh_path", str(p["mesh_path"]), "a path ending in .msh (gmsh's format)")
        for name, unit in (("width", "m"), ("radius", "m"), ("density", "kg/m^3"), ("diameter", "m"),
                           ("dt", "s"), ("tolerance", "m"), ("gravity", "m/s^2")):  # fmt: skip
            _number(name, p[name], 0, lo_open=True, unit=unit)
        if p["dim"] == 3:
            _number("depth", p["depth"], 0, lo_open=True, unit="m")
        _number("polydispersity", p["polydispersity"], 0, 0.5, hi_open=True)
        for name in ("mu_p", "mu_w"):
            _number(name, p[name], 0, unit="")
        if p["mu_c"] is not None:
            _number("mu_c", p["mu_c"], 0)
        _number("t_rest", p["t_rest"], 0, unit="s")
        _number("t_flow", p["t_flow"], 0, unit="s")
        _optional("reload_until", p["reload_until"], 0, unit="s")
        _number("sides", p["sides"], 3, integer=True)
        if not isinstance(p["seed"], (int, np.integer)) or isinstance(p["seed"], bool) or p["seed"] < 0:
            raise _bad("seed", p["seed"], "an integer >= 0")
        _number("transient", p["transient"], 0, unit="s")
        if p["fluid_volume_factor"] is None:  # MigFlow's ratio_2d_3d: a disk packing with a sphere packing's porosity
            p["fluid_volume_factor"] = 0.7 if p["dim"] == 2 else 1.0
        _number("fluid_volume_factor", p["fluid_volume_factor"], 0, 1, lo_open=True, unit="")
        if p["kernel"] not in ("cell", "exact", "smooth") or (p["kernel"] == "exact" and p["dim"] != 2):
            raise _bad("kernel", p["kernel"], "'smooth', 'cell' or (2D) 'exact'")
        if p["fluid_solver"] not in ("auto", "lu", "direct", "iterative"):
            raise _bad("fluid_solver", p["fluid_solver"], "'auto', 'lu', 'direct' or 'iterative'")
        if p["fluid_walls"] not in ("slip", "slip_walls", "no_slip"):
            raise _bad("fluid_walls", p["fluid_walls"], "'slip', 'slip_walls' or 'no_slip'")
        if p["cylinder"] and p["diameter"] >= p["width"] - 4 * p["radius"]:
            raise _bad("diameter", p["diameter"], f"< width - 4 radius = {p['width'] - 4 * p['radius']:.4g} m "
                       "(grains must pass beside the cylinder)")  # fmt: skip
        if p["width"] < 6 * p["radius"]:
            raise _bad("width", p["width"], f">= 6 radius = {6 * p['radius']:.4g} m")

    def _grain_count(self, fits: float) -> int:
        """The number of free grains: ``n_grains``, or the ``fits`` grains the
        column of ``fill_height`` holds at the scene's packing fraction; an
        ``n_grains`` larger than that is refused (it would raise the column
        above ``fill_height`` and grow the domain with it)."""
        p = self.params
        fits = int(round(fits))
        rmax = p["radius"] * (1 + p["polydispersity"])
        section = p["width"] * (p["depth"] if self.dim == 3 else 1.0)
        bed = p.get("bed_thickness", 0.0) * section / (2.1 * rmax) ** self.dim
        if p["n_grains"] is None and fits + bed > MAX_SCENE_GRAINS:
            raise _bad("radius", p["radius"], f"a radius for which the scene holds at most {MAX_SCENE_GRAINS:.0e} "
                       f"grains: radius={p['radius']:g} m with fill_height={p['fill_height']:g} m and width="
                       f"{p['width']:g} m makes ~{fits + bed:.2g} (radii are in metres; or give n_grains)")  # fmt: skip
        if p["n_grains"] is None:
            return fits
        if p["n_grains"] > fits:
            raise _bad("n_grains", p["n_grains"], f"at most {fits}, the grains a column of fill_height="
                       f"{p['fill_height']:g} m holds (give a larger fill_height for more grains)")  # fmt: skip
        return int(p["n_grains"])

    def _radii(self, n):
        p = self.params
        r, s = p["radius"], p["polydispersity"]
        return self.rng.uniform(1 - s, 1 + s, n) * r

    def _lattice(self, y_start, n, inside, y_stop=np.inf, stagger=False):
        """Up to ``n`` loose lattice sites from ``y_start`` up (rows of spacing
        2.1 r_max; 2D square rows randomly shifted, 3D square layers staggered
        body-centred, 2.1 r_max / sqrt(2) apart), kept where
        ``inside(xy) `` holds; stops at ``y_stop``. Returns (sites, dim)."""
        p = self.params
        dim = self.dim
        rmax = p["radius"] * (1 + p["polydispersity"])
        s = 2.1 * rmax
        W = p["width"]
        L = p["depth"] if dim == 3 else None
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
                shift = self.rng.uniform(0.0, 0.5 * s) if dim == 2 else 0.0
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
        jitter = self.rng.uniform(-0.04, 0.04, sites.shape) * rmax
        return sites + jitter

    def _clear_of_cylinder(self, pts, margin):
        g = self.geometry
        if not self.params.get("cylinder", True):
            return np.ones(len(pts), dtype=bool)
        d = np.linalg.norm(pts[:, :2] - np.array([g["x_c"], g["y_c"]]), axis=1)
        return d > 0.5 * g["D"] + margin

    def _finish(self, mesh_builder, boundary_names, fluid_boundaries=None, extra_boundaries=None, guards=None):
        """Mesh (gmsh), grain boundaries, solver, fluid, simulation."""
        import gmsh

        from gransuspension import Boundaries, GrainSolver
        from gransuspension.simulation import Simulation

        p = self.params
        dim = self.dim
        comm = MPI.COMM_WORLD
        immersed = self.immersed
        if comm.rank == 0 or not immersed:
            mesh_builder()
        walls = Boundaries(dim)
        if comm.rank == 0 or not immersed:
            friction = {"walls": p["mu_w"], "cylinder": p["mu_w"] if p["mu_c"] is None else p["mu_c"]}
            if boundary_names:
                walls.add_gmsh(boundary_names, friction={n: friction[n] for n in boundary_names if n in friction})
        if extra_boundaries is not None:
            extra_boundaries(walls)
        self.boundaries = walls
        self.fluid = None
        self._fluid_forms = None
        if immersed:
            from gransuspension.fluid import FluidSolver, read_mesh

            md = read_mesh(gmsh, comm, gdim=dim)
            self.mesh_data = md
            gvec = [0.0] * dim
            gvec[1] = -p["gravity"]
            self.fluid = FluidSolver(md, density=p["fluid_density"], viscosity=p["fluid_viscosity"],
                                     boundaries=fluid_boundaries, gravity=gvec, varying_porosity=True,
                                     interaction=True, field_degree=1, mass_source=p["mass_source"],
                                     solver=p["fluid_solver"])  # fmt: skip
            if "cylinder" in md.physical_groups:
                self._fluid_forms = self._cylinder_force_forms(md)
        if gmsh.isInitialized():
            if p.get("mesh_path"):
                gmsh.write(str(p["mesh_path"]))
            gmsh.finalize()
        if immersed and comm.size > 1:  # the grain boundaries of rank 0's mesh, whole, on every rank
            walls = self.boundaries = comm.bcast(walls if comm.rank == 0 else None, root=0)
        gravity = np.zeros(dim)
        gravity[1] = -p["gravity"]
        self.solver = GrainSolver(self.grains, walls, gravity=gravity, friction=p["mu_p"], tolerance=p["tolerance"])
        self.simulation = Simulation(self.solver, self.fluid, output=p["output"], output_every=p["output_every"],
                                     progress_every=p["progress_every"], guards=guards,
                                     fluid_volume_factor=p["fluid_volume_factor"], kernel=p["kernel"],
                                     validate=not (immersed and getattr(self, "grains_outside_fluid",
                                                                        False)),
                                     checkpoint_every=p["checkpoint_every"],
                                     checkpoint_dir=p["checkpoint_dir"])  # fmt: skip
        self.cylinder = "cylinder" if p.get("cylinder", True) else None
        self._record = self._new_record()
        self.simulation.attach("scene", self)  # the scene's state goes into the checkpoints

    def _cylinder_force_forms(self, md):
        """UFL facet integrals of the fluid's traction on the cylinder (one per
        component): ``int (p_d n - 2 eta phi d(v/phi) n) ds`` with the mesh's
        outward normal n (into the cylinder) and the dynamic pressure
        ``p_d = p - rho g.x`` (the hydrostatic part, the cylinder's buoyancy
        ``-rho_f g A``, is left out: it is no flow force)."""
        import dolfinx
        import ufl

        fl = self.fluid
        mesh = fl.mesh
        tag = md.physical_groups["cylinder"].tag
        ds = ufl.Measure("ds", domain=mesh, subdomain_data=md.facet_tags)(tag)
        n = ufl.FacetNormal(mesh)
        x = ufl.SpatialCoordinate(mesh)
        g = ufl.as_vector([float(c) for c in fl.gravity])
        pd = fl.p - fl.density * ufl.dot(g, x)
        phi = fl.porosity
        tau = 2.0 * fl.viscosity * phi * ufl.sym(ufl.grad(fl.v / phi))
        traction = pd * n - ufl.dot(tau, n)
        return [dolfinx.fem.form(traction[i] * ds) for i in range(self.dim)]

    def fluid_velocity(self) -> float | None:
        """Mean interstitial fluid velocity downward [m/s] in a band from one to
        three D above the cylinder (below the fluid's top): ``-int v_y / int phi``
        over the band (the grains' mean velocity V when the fluid is carried
        along without slip); None when dry."""
        if self.fluid is None:
            return None
        import dolfinx
        import ufl

        if getattr(self, "_band_forms", None) is None:
            g = self.geometry
            fl = self.fluid
            x = ufl.SpatialCoordinate(fl.mesh)
            lo = g["y_c"] + g["D"]
            hi = min(g["y_c"] + 3 * g["D"], g.get("fluid_top") or np.inf)
            if hi <= lo:
                lo, hi = g["y_c"] - 1.5 * g["D"], g["y_c"] - 0.5 * g["D"]
            band = ufl.conditional(ufl.And(ufl.ge(x[1], lo), ufl.le(x[1], hi)), 1.0, 0.0)
            self._band_forms = (dolfinx.fem.form(band * fl.v[1] * ufl.dx),
                                dolfinx.fem.form(band * fl.porosity * ufl.dx))  # fmt: skip
        comm = self.fluid.comm
        a, b = (comm.allreduce(dolfinx.fem.assemble_scalar(f), op=MPI.SUM) for f in self._band_forms)
        return float(-a / b) if b > 0 else float("nan")

    def fluid_force(self) -> np.ndarray | None:
        """The fluid's own force on the cylinder now (dim,) [N] (2D: N/m), without
        buoyancy (see :meth:`_cylinder_force_forms`); None when dry."""
        if self._fluid_forms is None:
            return None
        import dolfinx

        comm = self.fluid.comm
        return np.array([comm.allreduce(dolfinx.fem.assemble_scalar(f), op=MPI.SUM) for f in self._fluid_forms])

    # ----------------------------------------------------------- measuring
    def stress_snapshot(self) -> StressSnapshot:
        """Eq. 25 on the grid of spacing sqrt(2) d over the column, its width
        average, the Janssen fit above the cylinder and P at the cylinder."""
        from gransuspension import analysis

        p, g = self.params, self.geometry
        gr = self.grains
        if self.solver.contacts.n_grains != gr.n:
            raise RuntimeError("stress_snapshot: grains were added or removed since the last step; "
                               "take it right after a step")  # fmt: skip
        d = 2.0 * p["radius"]
        free = ~gr.fixed
        y_free = gr.x[free, 1]
        top = float(np.quantile(y_free, 0.99)) + p["radius"] if y_free.size else g["H"]
        lo = [0.0, g["y_floor"]] + ([0.0] if self.dim == 3 else [])
        hi = [p["width"], max(top, g["y_floor"] + d)] + ([p["depth"]] if self.dim == 3 else [])
        grid = analysis.regular_grid(lo, hi, d)
        sigma = analysis.stress_from_solver(self.solver, grid.points, d)
        if self.cylinder is not None:
            inside = np.linalg.norm(grid.points[:, :2] - [g["x_c"], g["y_c"]], axis=1) < 0.5 * g["D"]
            sigma[inside] = np.nan
        # the width-averaged profile: Eq. 25 on a grid four times denser (spacing
        # d/2, the same volumes, overlapping) averaged over the width and over
        # rows one d high: the slab average of the same stress, less noisy
        fine = analysis.regular_grid(lo, hi, d, spacing=0.5 * d)
        sf = analysis.stress_from_solver(self.solver, fine.points, d)
        if self.cylinder is not None:
            near = np.linalg.norm(fine.points[:, :2] - [g["x_c"], g["y_c"]], axis=1) < 0.5 * g["D"]
            sf[near] = np.nan
        edges = np.arange(g["y_floor"], hi[1] + 0.5 * d, d)
        if edges.size < 2:
            edges = np.array([g["y_floor"], hi[1]])
        y, syy, _ = analysis.width_averaged_profile(fine.points, sf[:, 1, 1], bins=edges)
        _, sxx, _ = analysis.width_averaged_profile(fine.points, sf[:, 0, 0], bins=edges)
        # packing fraction of the column between the floor and the top, cylinder left out
        area = p["width"] * (top - g["y_floor"]) * (p["depth"] if self.dim == 3 else 1.0)
        if self.cylinder is not None:
            area -= g["cylinder_area"] * (p["depth"] if self.dim == 3 else 1.0)
        sel = free & (gr.x[:, 1] >= g["y_floor"]) & (gr.x[:, 1] <= top)
        phi = float(gr.volume[sel].sum() / area) if area > 0 else float("nan")
        y_lo = g["y_floor"] + d
        if self.cylinder is not None:
            y_lo = max(y_lo, g["y_c"] + 0.5 * g["D"] + g["D"])
        y_hi = top - d
        snap = StressSnapshot(self.simulation.time, grid.points, grid.shape, grid.axes, grid.spacing, sigma,
                              y, syy, sxx, top, phi, (y_lo, y_hi))  # fmt: skip
        rows = (y >= y_lo) & (y <= y_hi) & np.isfinite(syy)
        if rows.sum() >= 4:
            L = p["depth"] if self.dim == 3 else None
            try:
                # the rows reach the free surface: no top load (Q0 = 0, Eq. 26 alone;
                # a free Q0 makes the fit degenerate on columns ~1-2 y0 tall)
                fit = analysis.fit_janssen(y[rows], syy[rows], top, fit_Q0=False)
            except ValueError:
                fit = None
            snap.fit = fit
            if fit is not None and fit.y0 > 0:
                deep = rows & (top - y >= fit.y0)
                use = deep if deep.sum() >= 2 else rows
                K = float(np.mean(sxx[use]) / np.mean(syy[use])) if np.mean(syy[use]) > 0 else float("nan")
                snap.K = K
                if np.isfinite(K) and K > 0:
                    snap.mu_w_eff = float(analysis.janssen_wall_friction(fit.y0, K, p["width"], p["radius"], L))
                if self.cylinder is not None:
                    snap.P = float(analysis.janssen_profile(g["y_c"], top, fit.y0, fit.sigma0, Q0=fit.Q0))
        return snap

    # ------------------------------------------------------------- running
    def _start_flow(self):  # pragma: no cover - overridden
        raise NotImplementedError

    def _manage(self):  # pragma: no cover - overridden
        """Per-step bookkeeping after a step (freeze, remove, reload)."""
        raise NotImplementedError

    def run(self, t_end: float | None = None, dt: float | None = None, callback=None, *,
            sample_every: int = 20) -> DragRun:  # fmt: skip
        """Run to ``t_end`` [s] (default ``t_rest + t_flow``) with steps ``dt``
        [s] (default the scene's), recording the drag on the cylinder every
        step (Eq. 24: ``Boundaries.force``), the fluid's own force (immersed),
        the grain count, the stress field at the end of the rest (static)
        and at the end (flowing), and the mean grain velocity on the grid
        every ``sample_every`` steps of the flowing window (Eq. 37 shear
        rate). ``callback(scene, info)`` after each step. Returns a
        :class:`DragRun` whose ``summary`` holds the measurements.

        The recordings belong to the scene (:meth:`state_dict`): a second call
        goes on from where the first stopped, and a scene restarted from a
        checkpoint (:meth:`restart`) goes on with the samples recorded before
        it, so that its summary is the uninterrupted run's. The run takes whole
        steps of ``dt`` up to the last at or before ``t_end``."""
        from gransuspension import analysis

        p = self.params
        _number("sample_every", sample_every, 1, integer=True)
        if callback is not None and not callable(callback):
            raise _bad("callback", callback, "a callable callback(scene, info) or None")
        t_end = p["t_rest"] + p["t_flow"] if t_end is None else _number("t_end", t_end, unit="s")
        dt = p["dt"] if dt is None else _number("dt", dt, 0, lo_open=True, unit="s")
        if t_end <= self.simulation.time:
            raise _bad("t_end", t_end, f"a time after the present one ({self.simulation.time:g} s)")
        rec = self._record
        times, drag, ffl, count, conv = rec["times"], rec["drag"], rec["fluid_force"], rec["count"], rec["converged"]
        fluid_speed = rec["fluid_speed"]
        tic = _time.perf_counter()
        if not self.flowing and self.simulation.time >= p["t_rest"] - 1e-12:
            if self.static is None:
                self.static = self.stress_snapshot()
            self._start_flow()

        def after(sim, info):
            t = sim.time
            times.append(t)
            drag.append(self.boundaries.force(self.cylinder) if self.cylinder else np.zeros(self.dim))
            if self.fluid is not None:
                f = self.fluid_force()
                ffl.append(f if f is not None else np.full(self.dim, np.nan))
            count.append(self.grains.n - int(np.count_nonzero(getattr(self, "_parked", ()))))
            conv.append(bool(info.grains.converged))
            if not self.flowing and t >= p["t_rest"] - 1e-9 * max(1.0, p["t_rest"]):
                self.static = self.stress_snapshot()
                self._start_flow()
            elif self.flowing:
                if sim.steps_until(t_end, dt) == 0:  # the last step: before grains are removed
                    rec["flowing"] = self.stress_snapshot()
                self._manage()
                rec["k"] += 1
                if self._grid is not None and rec["k"] % sample_every == 0 and t >= self.window[0]:
                    v, c = analysis.grain_velocity_grid(self._grid.points, self.grains.x, self.grains.u,
                                                        2.0 * p["radius"])  # fmt: skip
                    v = np.where(c[:, None] > 0, v, 0.0)
                    if rec["vel_sum"] is None:
                        rec["vel_sum"], rec["vel_n"] = np.zeros_like(v), np.zeros(len(v))
                    rec["vel_sum"] += v * c[:, None]
                    rec["vel_n"] += c
                    if self.fluid is not None:
                        fluid_speed.append(self.fluid_velocity())
            if callback is not None:
                callback(self, info)

        self.simulation.run(t_end, dt, callback=after)
        self.simulation.close()
        run = DragRun(np.array(times), np.array(drag).reshape(-1, self.dim),
                      np.array(ffl).reshape(-1, self.dim) if self.fluid is not None else None,
                      np.array(count), np.array(conv, dtype=bool), static=self.static)  # fmt: skip
        if self.flowing:
            run.flowing = rec["flowing"]
            vel_sum, vel_n = rec["vel_sum"], rec["vel_n"]
            if vel_sum is not None:
                with np.errstate(invalid="ignore", divide="ignore"):
                    run.velocity = np.where(vel_n[:, None] > 0, vel_sum / np.maximum(vel_n, 1)[:, None], np.nan)
                run.shear_rate = analysis.shear_rate_grid(run.velocity, self._grid.shape, self._grid.spacing)
        self.wall_seconds = self.wall_seconds + _time.perf_counter() - tic
        self.fluid_speed = float(np.nanmean(fluid_speed)) if fluid_speed else float("nan")
        self.last_run = run
        run.summary = self.summary(run)
        return run

    # --------------------------------------------------------- checkpoints
    @staticmethod
    def _new_record() -> dict:
        """What :meth:`run` records, kept over its calls (a second call goes on
        recording: ``run(t1)`` then ``run(t2)`` records what ``run(t2)`` does)."""
        return {"times": [], "drag": [], "fluid_force": [], "count": [], "converged": [], "fluid_speed": [],
                "vel_sum": None, "vel_n": None, "k": 0, "flowing": None}  # fmt: skip

    #: the scene's own state besides the grains, boundaries and fluid (those
    #: are the simulation's): the phase and counters of the subclasses
    _STATE = ("flowing", "measured_speed", "_speed", "wall_seconds", "removed", "reloaded")

    @staticmethod
    def _snapshot_state(snap):
        if snap is None:
            return None
        from gransuspension.checkpoint import plain_record

        d = plain_record(snap)
        d["fit"] = plain_record(snap.fit)
        return d

    @staticmethod
    def _snapshot_from_state(d):
        if d is None:
            return None
        from gransuspension.analysis import JanssenFit

        d = dict(d)
        fit = d.pop("fit")
        return StressSnapshot(**d, fit=None if fit is None else JanssenFit(**fit))

    def state_dict(self) -> dict:
        """The scene's own state, plain data: its phase (``flowing``), the
        static stress snapshot, everything :meth:`run` recorded (drag samples,
        grain counts, the flowing snapshot, the velocity sums), the counters
        of its management (removed, reloaded, parked grains...) and its random
        generator (reloads draw from it). The grains, boundaries and fluid are
        the :class:`~gransuspension.simulation.Simulation`'s; the scene
        attaches itself to it, so its checkpoints hold both."""
        rec = self._record
        out = {k: (np.copy(v) if isinstance(v, np.ndarray) else (list(v) if isinstance(v, list) else v))
               for k, v in ((k, getattr(self, k)) for k in self._STATE)}  # fmt: skip
        out["kind"] = self.kind
        out["static"] = self._snapshot_state(self.static)
        out["record"] = {**{k: [np.copy(x) if isinstance(x, np.ndarray) else x for x in rec[k]]
                            for k in ("times", "drag", "fluid_force", "count", "converged", "fluid_speed")},
                         "vel_sum": None if rec["vel_sum"] is None else rec["vel_sum"].copy(),
                         "vel_n": None if rec["vel_n"] is None else rec["vel_n"].copy(),
                         "k": int(rec["k"]), "flowing": self._snapshot_state(rec["flowing"])}  # fmt: skip
        out["rng"] = self.rng.bit_generator.state
        return out

    def load_state_dict(self, state: dict) -> None:
        """Put back a :meth:`state_dict`: the run goes on in the phase it
        was in, with its samples and snapshots (ValueError if it is another
        kind of scene)."""
        if state.get("kind") != self.kind:
            raise ValueError(f"scene state of a {state.get('kind')!r} scene, this is a {self.kind!r} scene")
        static = self._snapshot_from_state(state["static"])
        r = state["record"]
        flowing_snap = self._snapshot_from_state(r["flowing"])
        for k in self._STATE:
            v = state[k]
            setattr(self, k, list(v) if isinstance(v, list) else (np.copy(v) if isinstance(v, np.ndarray) else v))
        self.static = static
        self._record = {**{k: list(r[k]) for k in ("times", "drag", "fluid_force", "count", "converged",
                                                   "fluid_speed")},
                        "vel_sum": None if r["vel_sum"] is None else np.array(r["vel_sum"]),
                        "vel_n": None if r["vel_n"] is None else np.array(r["vel_n"]),
                        "k": int(r["k"]), "flowing": flowing_snap}  # fmt: skip
        self.rng.bit_generator.state = state["rng"]
        self._grid = self._flow_grid() if self.flowing else None

    def restart(self, path=None, **options):
        """Restart the scene (built with the same parameters) from a
        checkpoint: :meth:`Simulation.restart
        <gransuspension.simulation.Simulation.restart>` with the scene's own
        state; then :meth:`run` goes on to its end as the uninterrupted run."""
        return self.simulation.restart(path, **options)

    def _flow_grid(self):
        """The velocity grid of the flowing window: 1.5 D around the cylinder's height."""
        from gransuspension import analysis

        p, g = self.params, self.geometry
        d = 2 * p["radius"]
        lo = [0.0, max(g["y_floor"], g["y_c"] - 1.5 * g["D"])] + ([0.0] if self.dim == 3 else [])
        hi = [p["width"], g["y_c"] + 1.5 * g["D"]] + ([p["depth"]] if self.dim == 3 else [])
        return analysis.regular_grid(lo, hi, d)

    @property
    def window(self) -> tuple[float, float]:
        """The flowing window [s]: from ``t_rest + transient`` to the stop of the
        reloading (or the end of the run)."""
        p = self.params
        end = p["t_rest"] + p["t_flow"] if p["reload_until"] is None else min(p["reload_until"],
                                                                               p["t_rest"] + p["t_flow"])
        return (p["t_rest"] + p["transient"], end)

    def summary(self, run: DragRun) -> dict:
        """Flat dict of the parameters and measurements of ``run`` (one row of a
        sweep's table): drag mean and std of |F| and of -F_y over the flowing
        window [N or N/m], the fluid's own force (``fluid_force_mean`` and
        ``_std``: its component along the mean drag; ``fluid_force_norm_mean``:
        the mean of its norm, fluctuations included) and ``fluid_ratio``, the
        mean over the drag, the
        Janssen numbers (y0 [m], sigma0 [Pa], Q0 [Pa], K, mu_w_eff, phi_p), P
        [Pa], F* (Eq. 30), Fr (buoyancy-corrected when immersed), Re and I_m
        (Eq. 34, eta = 0 when dry), the measured grain speed at the cylinder's
        height [m/s], the grain count range and the wall time [s]."""
        from gransuspension import analysis

        p, g = self.params, self.geometry
        out = {k: v for k, v in p.items() if isinstance(v, (int, float, str, bool)) or v is None}
        for k in ("output", "checkpoint_dir", "checkpoint_every"):  # where it ran, not what
            out.pop(k, None)
        out["scene"] = self.kind
        nan = float("nan")
        t = run.t
        t0, t1 = self.window
        sel = (t >= t0) & (t <= t1)
        norm = np.linalg.norm(run.drag, axis=1) if len(t) else np.zeros(0)
        if sel.sum() >= 2:
            out["drag_mean"], out["drag_std"] = (float(v) for v in analysis.window_stats(t, norm, t0, t1))
            out["drag_y_mean"] = float(-run.drag[sel, 1].mean())
            out["window_samples"] = int(sel.sum())
        else:
            out["drag_mean"] = out["drag_std"] = out["drag_y_mean"] = nan
            out["window_samples"] = int(sel.sum())
        rest = t < p["t_rest"]
        out["drag_static"] = float(norm[rest][-max(1, int(0.1 / p["dt"])):].mean()) if rest.any() else nan
        if run.fluid_force is not None and sel.sum() >= 2:
            # along the grains' mean drag: the mean and the fluctuation apart
            mean_drag = run.drag[sel].mean(axis=0)
            e = mean_drag / np.linalg.norm(mean_drag) if np.linalg.norm(mean_drag) > 0 else -np.eye(self.dim)[1]
            along = run.fluid_force[sel] @ e
            out["fluid_force_mean"] = float(np.nanmean(along))
            out["fluid_force_std"] = float(np.nanstd(along))
            out["fluid_force_norm_mean"] = float(np.nanmean(np.linalg.norm(run.fluid_force[sel], axis=1)))
            out["fluid_force_y_mean"] = float(-np.nanmean(run.fluid_force[sel, 1]))
            out["fluid_ratio"] = out["fluid_force_mean"] / out["drag_mean"] if out["drag_mean"] > 0 else nan
            out["buoyancy"] = float(p["fluid_density"] * p["gravity"] * g["cylinder_area"]
                                    * (p["depth"] if self.dim == 3 else 1.0))  # fmt: skip
        else:
            for key in ("fluid_force_mean", "fluid_force_std", "fluid_force_norm_mean", "fluid_force_y_mean",
                        "fluid_ratio", "buoyancy"):
                out[key] = nan
        st = run.static
        for key in ("y0", "sigma0", "Q0"):
            out[key] = float(getattr(st.fit, key)) if st is not None and st.fit is not None else nan
        out["K"] = st.K if st is not None else nan
        out["mu_w_eff"] = st.mu_w_eff if st is not None else nan
        out["phi_p"] = st.phi_p if st is not None else nan
        out["H"] = st.H if st is not None else nan
        out["P"] = st.P if st is not None else nan
        rho_f = p.get("fluid_density") or 0.0
        eta = p.get("fluid_viscosity") or 0.0
        W = p["depth"] if self.dim == 3 else None
        P = out["P"]
        out["Fstar"] = float(analysis.drag_number(out["drag_mean"], P, g["D"], W)) \
            if np.isfinite(P) and P > 0 and np.isfinite(out["drag_mean"]) else nan  # fmt: skip
        V = self.flow_velocity_nominal
        out["V_measured"] = self.measured_speed
        out["V_fluid"] = getattr(self, "fluid_speed", nan)
        if V is not None and V > 0:
            # the apparent weight of a grain the fluid sees with fluid_volume_factor of its volume
            rho_b = rho_f * p["fluid_volume_factor"]
            out["Fr"] = float(analysis.froude(V, g["D"], p["gravity"], p["density"], rho_b))
            out["Re"] = float(analysis.reynolds(V, g["D"], rho_f, eta)) if rho_f > 0 else nan
            if np.isfinite(P) and P > 0:
                gd = analysis.nominal_shear_rate(V, g["D"])
                out["I_m"] = float(analysis.modified_inertial_number(P, gd, 2 * p["radius"], p["density"], eta))
            else:
                out["I_m"] = nan
        else:
            out["Fr"] = out["Re"] = out["I_m"] = nan
        out["n_min"] = int(run.n_grains.min()) if len(run.n_grains) else self.grains.n
        out["n_max"] = int(run.n_grains.max()) if len(run.n_grains) else self.grains.n
        out["n_initial"] = int(self.n_initial)
        out["converged_fraction"] = float(run.converged.mean()) if len(run.converged) else nan
        out["wall_seconds"] = float(self.wall_seconds)
        return out

    @property
    def flow_velocity_nominal(self):
        """The flow velocity the scene prescribes [m/s] (channel: V; hopper: the
        measured speed)."""
        return self.params.get("V")

    def _band_speed(self):
        """Mean downward speed [m/s] of the free grains in a band one D high at
        the cylinder's height (the flow velocity of the hopper)."""
        g = self.geometry
        gr = self.grains
        sel = (~gr.fixed) & (np.abs(gr.x[:, 1] - g["y_c"]) <= 0.5 * g["D"])
        return float(-gr.u[sel, 1].mean()) if sel.any() else float("nan")


class ChannelScene(DragScene):
    """The channel with a cylinder (built by :func:`channel_scene`)."""

    kind = "channel"
    _STATE = DragScene._STATE + ("_deficit", "_parked", "_n_parked")

    def __init__(self, **p):
        self.params = p
        self.dim = dim = p["dim"]
        self._common_checks(p)
        _number("V", p["V"], 0, unit="m/s")
        _number("fill_height", p["fill_height"], 0, lo_open=True, unit="m")
        _number("cylinder_height", p["cylinder_height"], 0, lo_open=True, unit="m")
        _number("bed_thickness", p["bed_thickness"], 2 * p["radius"], unit="m")
        _number("headroom", p["headroom"], 0, unit="m")
        _number("cell_size", p["cell_size"], 0, lo_open=True, unit="m")
        if p["reload"] is None:
            p["reload"] = p["fluid_density"] is None
        if p["reload"] and p["fluid_density"] is not None:
            raise _bad("reload", p["reload"], "False (or None) in an immersed channel: a grain added inside the "
                       "fluid expels its volume in one step (porosity jump); the column descends instead")  # fmt: skip
        if (p["fluid_density"] is None) != (p["fluid_viscosity"] is None):
            raise _bad("fluid_density" if p["fluid_density"] is None else "fluid_viscosity", None,
                       "both fluid_density and fluid_viscosity, or neither (a dry scene)")  # fmt: skip
        self.immersed = p["fluid_density"] is not None
        if p["mass_source"] is None:  # 2D disk packings (porosity ~0.15) need the implicit solid flux
            p["mass_source"] = "solid_flux" if dim == 2 else "porosity"
        if p["mass_source"] not in ("porosity", "solid_flux"):
            raise _bad("mass_source", p["mass_source"], "None, 'porosity' or 'solid_flux'")
        if self.immersed and dim == 3 and p["fluid_walls"] == "no_slip" and p["depth"] < 3 * p["cell_size"]:
            import warnings

            warnings.warn(f"depth={p['depth']!r} m is less than 3 fluid cells (cell_size={p['cell_size']!r} m): "
                          "the no-slip front and back walls then hold nearly every node, and the fluid cannot "
                          "move with the grains (docs/results.md)", stacklevel=3)  # fmt: skip
        if self.immersed:
            _number("fluid_density", p["fluid_density"], 0, p["density"], lo_open=True, hi_open=True,
                    unit="kg/m^3 (below the grain density)")  # fmt: skip
            _number("fluid_viscosity", p["fluid_viscosity"], 0, lo_open=True, unit="Pa s")
        if p["n_grains"] is not None:
            _number("n_grains", p["n_grains"], 1, integer=True)
        R = 0.5 * p["diameter"]
        if p["cylinder"] and p["cylinder_height"] - R < 2 * p["radius"]:
            raise _bad("cylinder_height", p["cylinder_height"], f">= D/2 + 2 r = {R + 2 * p['radius']:.4g} m "
                       "(the cylinder above the bed)")  # fmt: skip
        if p["cylinder"] and p["cylinder_height"] + R > p["fill_height"] - 2 * p["radius"]:
            raise _bad("cylinder_height", p["cylinder_height"],
                       f"<= fill_height - D/2 - 2 r = {p['fill_height'] - R - 2 * p['radius']:.4g} m "
                       "(the cylinder inside the column)")  # fmt: skip
        self.rng = np.random.default_rng(p["seed"])
        r, W = p["radius"], p["width"]
        rmax = r * (1 + p["polydispersity"])
        bed_bottom = p["bed_margin"]
        bed_top = bed_bottom + p["bed_thickness"]
        xc, yc = 0.5 * W, bed_top + p["cylinder_height"]
        sides = int(p["sides"])
        area = 0.5 * sides * R**2 * np.sin(2 * np.pi / sides)
        self.geometry = g = {"width": W, "depth": p["depth"] if dim == 3 else None, "D": p["diameter"],
                             "x_c": xc, "y_c": yc, "bed_bottom": bed_bottom, "bed_top": bed_top,
                             "y_freeze": bed_top - r, "y_floor": bed_top, "radius": r,
                             "cylinder_area": area if p["cylinder"] else 0.0}  # fmt: skip
        from gransuspension import Grains

        vol_mean = np.pi * r**2 * (1 + p["polydispersity"] ** 2 / 3) if dim == 2 else \
            4 / 3 * np.pi * r**3 * (1 + p["polydispersity"] ** 2)  # fmt: skip
        phi_guess = 0.82 if dim == 2 else 0.60
        col = W * p["fill_height"] - (area if p["cylinder"] else 0.0)
        if dim == 3:
            col *= p["depth"]
        n = self._grain_count(phi_guess * col / vol_mean)
        gr = Grains(dim)
        # the bed: staggered rows of fixed grains filling [bed_bottom, bed_top]
        every = lambda q: np.ones(len(q), bool)  # noqa: E731
        bed = self._lattice(bed_bottom + r, 10**9, every, y_stop=bed_top - r + 1e-9, stagger=True)
        if len(bed) == 0:
            bed = self._lattice(bed_bottom + r, 10**9, every, y_stop=bed_bottom + r + 1e-9, stagger=True)
        gr.add(bed, self._radii(len(bed)), p["density"], fixed=True)
        self.n_bed = len(bed)
        # the free grains: a loose lattice above the bed, clear of the cylinder
        clear = (lambda q: self._clear_of_cylinder(q, 1.05 * rmax)) if p["cylinder"] else \
            (lambda q: np.ones(len(q), bool))  # fmt: skip
        free = self._lattice(bed_top + 1.05 * rmax, n, clear)
        gr.add(free, self._radii(len(free)), p["density"])
        self.grains = gr
        self.n_initial = gr.n
        top = float(free[:, 1].max()) + rmax if len(free) else bed_top
        height = max(top, yc + R + 2 * rmax) + p["headroom"] + 2.2 * rmax
        g["height"] = height
        g["H"] = top
        self.n_row = len(self._lattice(0.0, 10**9, lambda q: np.ones(len(q), bool), y_stop=1e-9))
        self.flowing = False
        self.static = None
        self.measured_speed = float("nan")
        self._speed = []
        self.wall_seconds = 0.0
        self._deficit = 0
        self._grid = None
        self._parked = np.zeros(gr.n, dtype=bool)
        self._n_parked = 0
        self.removed = 0  # bed grains that left (removed, or parked when immersed)
        self.reloaded = 0  # grains put back at the top
        # the fluid mesh: from the middle of the bed (the bed grains leave it
        # through its open bottom and are removed below it) to the channel's
        # top (a layer of clear fluid above the column): no grain appears or
        # vanishes inside the fluid, whose porosity would jump
        mesh_bottom, mesh_top = 0.0, height
        g["fluid_bottom"], g["fluid_top"] = (mesh_bottom, mesh_top) if self.immersed else (None, None)
        g["remove_below"] = bed_bottom

        def build_mesh():
            _meshes.vertical_channel(dim, width=W, height=mesh_top, bottom=mesh_bottom, depth=p["depth"],
                                     center=(xc, yc), diameter=p["diameter"], sides=sides,
                                     cylinder=p["cylinder"], h=p["cell_size"])  # fmt: skip

        fb = None
        from gransuspension.guards import Guards

        guards = Guards(escape_margin=height)
        if self.immersed:
            from gransuspension.fluid import Outlet, VelocityInlet, Wall

            def inlet(x, t):
                out = np.zeros((dim, x.shape[1]))
                out[1] = -self._inlet_speed * self._ramp(t)
                return out

            # clear fluid injected at the top with the mean velocity V of the
            # mixture (so that in the column the fluid's interstitial mean
            # velocity is the grains' V), natural outlet at the bottom
            from gransuspension.fluid import Slip

            fw = p["fluid_walls"]
            fb = {"inlet": VelocityInlet(inlet), "outlet": Outlet(0.0), "walls": Wall() if fw == "no_slip" else Slip()}
            if p["cylinder"]:
                fb["cylinder"] = Slip() if fw == "slip" else Wall()
            self._fluid_boundaries = fb
            guards = Guards(escape="off")  # grains above and below the fluid by design
            # (and so no validation: Simulation's refuses free grains outside the mesh)
            self.grains_outside_fluid = True
        self._inlet_speed = 0.0
        self._finish(build_mesh, ["walls"] + (["cylinder"] if p["cylinder"] else []), fb, None, guards)
        if self.immersed:
            self._inlet_speed = p["V"] * self._inlet_flux_factor()
            g["inlet_velocity"] = self._inlet_speed

    def _inlet_flux_factor(self) -> float:
        """Inlet area over the flux of the inlet's nodal profile (1 at the inlet
        nodes, 0 where they touch a no-slip wall, as the solver sets them): the factor
        that makes the injected flux exactly V times the inlet area."""
        import dolfinx
        import ufl

        from gransuspension.fluid import Wall

        fl, md = self.fluid, self.mesh_data
        fdim = fl.mesh.topology.dim - 1
        tag = md.physical_groups["inlet"].tag
        w = dolfinx.fem.Function(fl.Q)
        inlet = dolfinx.fem.locate_dofs_topological(fl.Q, fdim, md.facet_tags.find(tag))
        w.x.array[inlet] = 1.0
        for name, bc in self._fluid_boundaries.items():
            if isinstance(bc, Wall) and name in md.physical_groups:
                f = md.facet_tags.find(md.physical_groups[name].tag)
                w.x.array[dolfinx.fem.locate_dofs_topological(fl.Q, fdim, f)] = 0.0
        w.x.scatter_forward()
        ds = ufl.Measure("ds", domain=fl.mesh, subdomain_data=md.facet_tags)(tag)
        comm = fl.comm
        flux = comm.allreduce(dolfinx.fem.assemble_scalar(dolfinx.fem.form(w * ds)), op=MPI.SUM)
        area = comm.allreduce(dolfinx.fem.assemble_scalar(dolfinx.fem.form(1.0 * ds)), op=MPI.SUM)
        return float(area / flux) if flux > 0 else 1.0

    def _ramp(self, t):
        """Fraction of V the bed (and the inlet) has at time t: 0 during the rest,
        rising linearly to 1 over ``ramp`` seconds."""
        p = self.params
        if t <= p["t_rest"] + 1e-12:
            return 0.0
        return 1.0 if p["ramp"] <= 0 else min(1.0, (t - p["t_rest"]) / p["ramp"])

    def _bed_velocity(self):
        """The bed's velocity over the next step (0, -V ramp(t + dt)) [m/s]."""
        p = self.params
        v = np.zeros(self.dim)
        v[1] = -p["V"] * self._ramp(self.simulation.time + p["dt"])
        return v

    def _start_flow(self):
        """The bed starts moving down at V (ramped over ``ramp``)."""
        gr = self.grains
        gr.u[gr.fixed] = self._bed_velocity()
        self.flowing = True
        self._grid = self._flow_grid()

    def _park(self, idx):
        """Move grains ``idx`` to rest in a block below the channel (x across it,
        rows 2.2 r_max apart downward from 0.1 m below the bottom)."""
        p = self.params
        gr = self.grains
        rmax = p["radius"] * (1 + p["polydispersity"])
        per = max(self.n_row, 1)
        k = self._n_parked + np.arange(len(idx))
        row, col = np.divmod(k, per)
        x = np.zeros((len(idx), self.dim))
        x[:, 0] = 1.05 * rmax + 2.2 * rmax * (col % per)
        x[:, 1] = -0.1 - 2.2 * rmax * row
        if self.dim == 3:
            x[:, 2] = 0.5 * p["depth"]
        gr.x[idx] = x
        gr.u[idx] = 0.0
        gr.omega[idx] = 0.0
        self._parked[idx] = True
        self._n_parked += len(idx)

    def _manage(self):
        p, g = self.params, self.geometry
        gr = self.grains
        t = self.simulation.time
        if self._parked.shape[0] != gr.n:
            self._parked = np.zeros(gr.n, dtype=bool)
        # freeze free grains entering the bed; remove bed grains leaving it
        newly = (~gr.fixed) & (gr.x[:, 1] < g["y_freeze"])
        gr.fixed[newly] = True
        gr.u[gr.fixed & ~self._parked] = self._bed_velocity()
        if newly.any():
            gr.omega[newly] = 0.0
        gone = gr.fixed & (gr.x[:, 1] < g["remove_below"])
        if self.immersed:
            # immersed: park the bed grains that leave (fixed, at rest, in a block
            # below the channel, out of the fluid) rather than remove them, so that
            # the grain indices, and with them the coupling's record of the last
            # step's contact forces (the Patankar prediction), stay valid
            gone &= ~self._parked
        if gone.any():
            if self.immersed:
                self._park(np.flatnonzero(gone))
            else:
                gr.remove(gone)
            self._deficit += int(gone.sum())
            self.removed += int(gone.sum())
        if t >= self.window[0]:
            self._speed.append(self._band_speed())
            self.measured_speed = float(np.nanmean(self._speed))
        # reload at the top, one row at a time
        reload = p["reload"] and (p["reload_until"] is None or t < p["reload_until"])
        if reload and self._deficit >= self.n_row:
            free = ~gr.fixed
            rmax = p["radius"] * (1 + p["polydispersity"])
            y = (float(gr.x[free, 1].max()) if free.any() else g["y_floor"]) + 2.2 * rmax
            if y + rmax <= g["height"]:
                row = self._lattice(y, self.n_row, lambda q: np.ones(len(q), bool))
                gr.add(row, self._radii(len(row)), p["density"], velocities=np.tile([0.0, -p["V"], 0.0][: self.dim],
                                                                                   (len(row), 1)))  # fmt: skip
                self._deficit -= len(row)
                self.reloaded += len(row)


class HopperScene(DragScene):
    """The hopper with a cylinder (built by :func:`hopper_scene`)."""

    kind = "hopper"
    _STATE = DragScene._STATE + ("_last_reload",)

    def __init__(self, **p):
        self.params = p
        self.dim = dim = p["dim"]
        self._common_checks(p)
        _number("fill_height", p["fill_height"], 0, lo_open=True, unit="m")
        _number("cylinder_height", p["cylinder_height"], 0, lo_open=True, unit="m")
        _number("aperture", p["aperture"], 4 * p["radius"], p["width"], hi_open=True, unit="m")
        _number("funnel_angle", p["funnel_angle"], 0, 90, lo_open=True, hi_open=True, unit="degrees")
        _number("gate_speed", p["gate_speed"], 0, lo_open=True, unit="m/s")
        _number("gate_drop", p["gate_drop"], 4 * p["radius"], unit="m")
        _number("headroom", p["headroom"], 0, unit="m")
        _number("cell_size", p["cell_size"], 0, lo_open=True, unit="m")
        _optional("reload_level", p["reload_level"], 0, p["fill_height"], lo_open=True, unit="m above the funnel top")
        _optional("reload_interval", p["reload_interval"], 0, unit="s")
        if p["n_grains"] is not None:
            _number("n_grains", p["n_grains"], 1, integer=True)
        self.immersed = False
        R = 0.5 * p["diameter"]
        if p["cylinder"] and p["cylinder_height"] - R < 2 * p["radius"]:
            raise _bad("cylinder_height", p["cylinder_height"], f">= D/2 + 2 r = {R + 2 * p['radius']:.4g} m "
                       "(above the funnel)")  # fmt: skip
        if p["cylinder"] and p["cylinder_height"] + R > p["fill_height"] - 2 * p["radius"]:
            raise _bad("cylinder_height", p["cylinder_height"],
                       f"<= fill_height - D/2 - 2 r = {p['fill_height'] - R - 2 * p['radius']:.4g} m")  # fmt: skip
        self.rng = np.random.default_rng(p["seed"])
        r, W = p["radius"], p["width"]
        rmax = r * (1 + p["polydispersity"])
        outline0 = np.array(_meshes.cylinder_scenes.hopper_points(W, 1.0, p["aperture"], p["funnel_angle"]))
        yf = float(outline0[2, 1])
        xc, yc = 0.5 * W, yf + p["cylinder_height"]
        sides = int(p["sides"])
        area = 0.5 * sides * R**2 * np.sin(2 * np.pi / sides)
        self.geometry = g = {"width": W, "depth": p["depth"] if dim == 3 else None, "D": p["diameter"],
                             "x_c": xc, "y_c": yc, "funnel_top": yf, "y_floor": yf, "radius": r,
                             "aperture": p["aperture"], "cylinder_area": area if p["cylinder"] else 0.0,
                             "y_remove": -4 * r}  # fmt: skip
        from gransuspension import Grains

        vol_mean = np.pi * r**2 * (1 + p["polydispersity"] ** 2 / 3) if dim == 2 else \
            4 / 3 * np.pi * r**3 * (1 + p["polydispersity"] ** 2)  # fmt: skip
        phi_guess = 0.82 if dim == 2 else 0.60
        funnel_area = 0.5 * (W + p["aperture"]) * yf
        col = W * p["fill_height"] + funnel_area - (area if p["cylinder"] else 0.0)
        if dim == 3:
            col *= p["depth"]
        n = self._grain_count(phi_guess * col / vol_mean)
        tall = np.array(_meshes.cylinder_scenes.hopper_points(W, 100.0, p["aperture"], p["funnel_angle"]))
        self._outline = tall

        def inside(q):
            ok = _inside_polygon(q, tall)
            for i in range(len(tall)):  # the six sides
                ok &= _segment_distance(q, tall[i], tall[(i + 1) % len(tall)]) > 1.05 * rmax
            if p["cylinder"]:
                ok &= self._clear_of_cylinder(q, 1.05 * rmax)
            return ok

        self._inside = inside
        free = self._lattice(1.05 * rmax, n, inside)
        gr = Grains(dim)
        gr.add(free, self._radii(len(free)), p["density"])
        self.grains = gr
        self.n_initial = gr.n
        top = float(free[:, 1].max()) + rmax if len(free) else yf
        height = max(top, yc + R + 2 * rmax) + p["headroom"] + 2.2 * rmax
        g["height"] = height
        g["H"] = top
        self.reload_level = yf + (p["fill_height"] - 4 * r if p["reload_level"] is None else p["reload_level"])
        g["reload_level"] = self.reload_level
        self.flowing = False
        self.static = None
        self.measured_speed = float("nan")
        self._speed = []
        self.wall_seconds = 0.0
        self._grid = None
        self._last_reload = -np.inf
        self.removed = 0
        self.reloaded = 0
        a0, a1 = 0.5 * (W - p["aperture"]), 0.5 * (W + p["aperture"])

        def gate(walls):
            e = 2 * rmax
            if dim == 2:
                walls.add_segments("gate", [(a0 - e, 0.0), (a1 + e, 0.0)], [(0, 1)], friction=p["mu_w"])
            else:
                L = p["depth"]
                pts = [(a0 - e, 0.0, 0.0), (a1 + e, 0.0, 0.0), (a1 + e, 0.0, L), (a0 - e, 0.0, L)]
                walls.add_triangles("gate", pts, [(0, 1, 2), (0, 2, 3)], friction=p["mu_w"])
            t0, t1 = p["t_rest"], p["t_rest"] + p["gate_drop"] / p["gate_speed"]
            down = np.zeros(dim)
            down[1] = -p["gate_speed"]
            walls.set_velocity("gate", lambda t: down if t0 <= t < t1 else np.zeros(dim))

        def build_mesh():
            _meshes.hopper_with_cylinder(dim, width=W, height=height, depth=p["depth"], aperture=p["aperture"],
                                          angle=p["funnel_angle"], center=(xc, yc), diameter=p["diameter"],
                                          sides=sides, cylinder=p["cylinder"], h=p["cell_size"])  # fmt: skip

        names = ["walls"] + (["cylinder"] if p["cylinder"] else [])
        self._finish(build_mesh, names, None, gate)

    @property
    def flow_velocity_nominal(self):
        """The hopper's flow velocity: the measured mean grain speed at the
        cylinder's height over the flowing window [m/s]."""
        v = self.measured_speed
        return v if np.isfinite(v) else None

    def _start_flow(self):
        """The gate slides down (its velocity function starts at t_rest)."""
        self.flowing = True
        self._grid = self._flow_grid()

    def _manage(self):
        p, g = self.params, self.geometry
        gr = self.grains
        t = self.simulation.time
        gone = gr.x[:, 1] < g["y_remove"]
        if gone.any():
            gr.remove(gone)
            self.removed += int(gone.sum())
        if t >= self.window[0]:
            self._speed.append(self._band_speed())
            self.measured_speed = float(np.nanmean(self._speed))
        reload = p["reload_until"] is None or t < p["reload_until"]
        interval = p["reload_interval"] or 0.0
        if reload and gr.n and t - self._last_reload >= interval - 1e-12:
            level = float(np.quantile(gr.x[:, 1], 0.99))
            rmax = p["radius"] * (1 + p["polydispersity"])
            y = float(gr.x[:, 1].max()) + 2.2 * rmax
            if level < self.reload_level and y + rmax <= g["height"]:
                row = self._lattice(y, 10**9, self._inside, y_stop=y + 1e-9)
                gr.add(row, self._radii(len(row)), p["density"])
                self.reloaded += len(row)
                self._last_reload = t


_COMMON_DEFAULTS = dict(
    width=0.1, depth=0.05, radius=3e-3, polydispersity=0.05, density=2500.0, diameter=PAPER_DIAMETER, sides=8,
    cylinder=True, mu_p=0.15, mu_w=0.3, mu_c=None, t_rest=5.0, t_flow=5.0, transient=0.0, reload_until=None,
    dt=1e-3, tolerance=1e-6, gravity=G_DEFAULT, cell_size=0.0125, seed=0, n_grains=None, headroom=0.03,
    output=None, output_every=0, progress_every=0, mesh_path=None, mass_source=None, fluid_volume_factor=None,
    fluid_walls="slip", checkpoint_every=0, checkpoint_dir=None, fluid_solver="auto", kernel="smooth",
)


def channel_scene(
    dim: int = 2,
    *,
    width: float = 0.1,
    depth: float = 0.05,
    fill_height: float = 0.6,
    cylinder_height: float = 0.15,
    V: float = 0.064,
    fluid_density: float | None = None,
    fluid_viscosity: float | None = None,
    bed_thickness: float = 0.018,
    bed_margin: float = 0.02,
    reload: bool | None = None,
    ramp: float = 0.1,
    **options,
) -> ChannelScene:
    """The paper's channel with a cylinder (Sect. 3, Fig. 2 right; Sect. 4.2
    when immersed), ready to :meth:`~DragScene.run`.

    Geometry [m]: a vertical channel ``width`` across (x; 3D: ``depth`` along
    the cylinder, z), a bed of fixed grains ``bed_thickness`` thick starting
    ``bed_margin`` above the channel bottom, the free grains filling
    ``fill_height`` above the bed (their number from a packing fraction of
    0.82 in 2D, 0.60 in 3D, or ``n_grains``), the cylinder (``sides``-gon
    inscribed in ``diameter``) centred across the channel ``cylinder_height``
    above the bed (``cylinder=False``: none, the Janssen column).

    Grains: ``radius`` 3 mm, uniform in ``radius * (1 +- polydispersity)``
    (0.05: the paper's 0.95r-1.05r), ``density`` 2500 kg/m^3, friction
    ``mu_p`` (grain-grain, 0.15) and ``mu_w`` (walls, 0.3), ``mu_c``
    (cylinder; None: ``mu_w`` as in the paper). Packing from ``seed``.

    Flow: at rest for ``t_rest`` (5 s), then the bed moves down at ``V``
    (64 mm/s, reached linearly over ``ramp`` s) for ``t_flow``; grains leaving the bed are reloaded at the top
    (``reload``; default: True when dry, False when immersed) until ``reload_until`` [s] (None: the whole run). The drag
    mean is taken over ``[t_rest + transient, min(reload_until, end)]``.
    Time step ``dt`` (1e-3 s), geometric tolerance ``tolerance`` (zeta of
    Eq. 15, 1e-6 m), ``gravity`` (9.81 m/s^2).

    Fluid: with ``fluid_density`` [kg/m^3] and ``fluid_viscosity`` [Pa s]
    the channel is filled with fluid on a mesh of ``cell_size`` (12.5 mm: D/3,
    2 grain diameters; docs/results.md has the fluid's own force on the
    cylinder against it) up to the channel's top (clear fluid above the
    column): free slip on the walls and the cylinder (``fluid_walls="slip"``,
    as MigFlow's own drag testcase gives its cylinder, whose side walls move
    with the flow; ``"slip_walls"``: on the walls only, no slip on the
    cylinder; ``"no_slip"``: the paper's stated condition, which on
    cells two grains wide holds the fluid at the wall nodes while the grains
    slide past, and so forces it through the packing: the fluid's own force
    on the cylinder is then 19 % of the drag in 3D, docs/results.md),
    clear fluid injected at the top
    with the mixture's mean velocity V (0 during the rest, ramped as the bed;
    the nodal inflow profile is scaled so that the flux is exactly V times
    the inlet area), so that in the column the fluid's mean interstitial
    velocity is the grains' (measured: ``V_fluid`` in the summary), natural
    outlet at the bottom. The bed grains that leave are parked at rest below
    the channel instead of removed (the coupling keeps its grain indices),
    and there is no reloading (a grain added inside the fluid would expel its
    volume in one step): the column descends by ``V t_flow``, which leaves
    the stress at the cylinder saturated while the column above it stays a
    few Janssen lengths high. The 'outside' guard and the Simulation's
    validation are off for it (parked grains are outside the fluid by
    design). ``mass_source`` is the fluid's (:class:`~gransuspension.fluid.FluidSolver`);
    None: ``"solid_flux"`` in 2D, where disk packings leave a porosity of
    ~0.15 and the porosity source of Eq. 20 was measured to blow up within a
    second, ``"porosity"`` (the paper's) in 3D. ``fluid_volume_factor``: the
    fraction of each grain's volume the fluid sees (porosity, buoyancy,
    pressure force; the drag with the diameter of that volume); None: 0.7 in
    2D, as MigFlow's 2D drag testcase (``ratio_2d_3d``): a dense disk packing
    (solid fraction 0.83, porosity 0.17, nearly impermeable by Eq. 19) then
    has the porosity of a 3D sphere packing (0.42), and 1 in 3D.
    Without them the scene is dry and builds no fluid.

    ``fluid_solver``: the :class:`~gransuspension.fluid.FluidSolver`'s
    ``solver`` ("auto"). ``kernel``: the coupling's spreading kernel
    (:class:`~gransuspension.simulation.Simulation`; "smooth").

    Output: ``output`` directory of the ParaView series (every
    ``output_every`` steps), ``progress_every`` progress lines, ``mesh_path``
    to keep the .msh; ``checkpoint_every`` and ``checkpoint_dir`` as the
    :class:`~gransuspension.simulation.Simulation`'s (the checkpoints hold the
    scene's own state too: :meth:`~DragScene.restart` with the same
    parameters, then :meth:`~DragScene.run`, writes the uninterrupted run's
    summary). Returns a :class:`ChannelScene`; bad parameters raise
    ValueError naming the parameter, its value and what is allowed.
    """
    unknown = set(options) - set(_COMMON_DEFAULTS)
    if unknown:
        named = {"dim", "fill_height", "cylinder_height", "V", "fluid_density", "fluid_viscosity", "bed_thickness",
                 "bed_margin", "reload", "ramp"}
        raise ValueError(f"unknown parameter(s) {sorted(unknown)}: allowed {sorted(set(_COMMON_DEFAULTS) | named)}")
    p = dict(_COMMON_DEFAULTS)
    p.update(options)
    p.update(dim=dim, width=width, depth=depth, fill_height=fill_height, cylinder_height=cylinder_height, V=V,
             fluid_density=fluid_density, fluid_viscosity=fluid_viscosity, bed_thickness=bed_thickness,
             bed_margin=bed_margin, reload=reload, ramp=ramp)  # fmt: skip
    if reload is not None and not isinstance(reload, (bool, np.bool_)):
        raise _bad("reload", reload, "True, False or None")
    _number("bed_margin", bed_margin, 0, unit="m")
    _number("ramp", ramp, 0, unit="s")
    return ChannelScene(**p)


def hopper_scene(
    dim: int = 2,
    *,
    width: float = 0.1,
    depth: float = 0.05,
    fill_height: float = 0.6,
    cylinder_height: float = 0.15,
    aperture: float = 0.03,
    funnel_angle: float = 60.0,
    reload_level: float | None = None,
    reload_interval: float | None = None,
    gate_speed: float = 1.0,
    gate_drop: float = 0.1,
    **options,
) -> HopperScene:
    """The paper's hopper with a cylinder (Sect. 3, Fig. 2 left), dry.

    A vertical box ``width`` across (3D: ``depth`` deep) on a funnel sloping
    at ``funnel_angle`` [degrees from horizontal] down to an ``aperture`` [m]
    at y = 0, closed by a gate during the rest; grains fill ``fill_height``
    above the funnel top (the cylinder ``cylinder_height`` above it). At
    ``t_rest`` the gate slides down (``gate_speed`` [m/s], by ``gate_drop``
    [m]); grains leaving below the aperture are removed; while the level (the
    99 % quantile of the grains' heights) is below ``reload_level`` [m above
    the funnel top; default fill_height - 4 r] a row is added at the top
    (above the highest grain), at most every ``reload_interval`` [s]
    (default None: every step), until ``reload_until``. The flow velocity is measured: the
    mean downward grain speed in a band one D high at the cylinder's height.
    Other parameters as in :func:`channel_scene` (no fluid). Returns a
    :class:`HopperScene`.
    """
    unknown = set(options) - set(_COMMON_DEFAULTS)
    if unknown:
        raise ValueError(f"unknown parameter(s) {sorted(unknown)}: allowed {sorted(_COMMON_DEFAULTS)} and the "
                         "hopper's own (see hopper_scene)")  # fmt: skip
    p = dict(_COMMON_DEFAULTS)
    p.update(options)
    p.update(dim=dim, width=width, depth=depth, fill_height=fill_height, cylinder_height=cylinder_height,
             aperture=aperture, funnel_angle=funnel_angle, reload_level=reload_level,
             reload_interval=reload_interval, gate_speed=gate_speed, gate_drop=gate_drop)  # fmt: skip
    return HopperScene(**p)


def channel_drag_case(**params) -> dict:
    """One channel run for a sweep (:mod:`gransuspension.sweeps`): builds
    :func:`channel_scene` from ``params`` (JSON-friendly values), runs it and
    returns its :meth:`~DragScene.summary`. With ``output``, also writes
    ``drag.csv`` and ``stress_static.csv`` there."""
    scene = channel_scene(**params)
    run = scene.run()
    if params.get("output"):
        out = Path(params["output"])
        run.write_csv(out / "drag.csv")
        if run.static is not None:
            run.write_stress(out / "stress_static.csv")
    return run.summary


def hopper_drag_case(**params) -> dict:
    """As :func:`channel_drag_case`, for :func:`hopper_scene`."""
    scene = hopper_scene(**params)
    run = scene.run()
    if params.get("output"):
        run.write_csv(Path(params["output"]) / "drag.csv")
    return run.summary
