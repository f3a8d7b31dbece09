"""The paper's hopper with a cylinder (Sect. 3, Fig. 2 left), dry.

A vertical box on a funnel (``funnel_angle`` from horizontal) down to an
aperture closed by a gate during the rest; at ``t_rest`` the gate slides down
out of the way, grains leaving below the aperture are removed, and rows are
reloaded at the top while the level (99 % quantile of the free grains' heights)
is below ``reload_level`` (until ``reload_until``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gransuspension import meshes as _meshes
from gransuspension.scenes.drag import DragScene
from gransuspension.scenes.params import HopperParams

__all__ = ["HopperScene", "hopper_drag_case", "hopper_scene"]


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


class HopperScene(DragScene):
    """The hopper with a cylinder (built by :func:`hopper_scene`)."""

    kind = "hopper"
    _STATE = DragScene._STATE + ("_last_reload",)

    def __init__(self, params: HopperParams | None = None):
        self._adopt(HopperParams() if params is None else params, HopperParams)
        p, dim = self.params, self.dim
        R = 0.5 * p["diameter"]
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
        self._take_grains(gr, free, yf, yc)
        height = g["height"]
        self.reload_level = yf + (p["fill_height"] - 4 * r if p["reload_level"] is None else p["reload_level"])
        g["reload_level"] = self.reload_level
        self._last_reload = -np.inf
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


def hopper_scene(dim: int = 2, **parameters) -> HopperScene:
    """The paper's hopper with a cylinder (Sect. 3, Fig. 2 left), dry:
    ``HopperScene(HopperParams(dim=dim, **parameters))`` (:class:`HopperParams`).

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
    params = HopperParams.from_mapping({"dim": dim, **parameters}, source="hopper_scene")
    return HopperScene(params)


def hopper_drag_case(**params) -> dict:
    """As :func:`channel_drag_case`, for :func:`hopper_scene`."""
    scene = hopper_scene(**params)
    run = scene.run()
    if params.get("output"):
        run.write_csv(Path(params["output"]) / "drag.csv")
    return run.summary
