"""The silo of the flowing grain benchmark: geometry and case, shared by both codes.

A square 3D silo (y up) of glass beads (r = 3 mm +- 5 %, 2500 kg/m^3,
mu_p = 0.15, mu_w = 0.3, the paper's values) discharging through a square
orifice in the middle of its floor. The walls are one gmsh physical group
``walls`` (the four sides and the floor with its hole, triangles), written
to a ``.msh`` that both codes load: ours with ``Boundaries.add_gmsh``,
MigFlow with ``ParticleProblem.load_msh_boundaries`` (triangles, edges and
vertices in both). Grains falling ``drop`` below the floor leave the
simulation in both codes.

Numpy, scipy (``overlap.py``) and gmsh only: importable from both venvs.
"""

from __future__ import annotations

import numpy as np

from overlap import max_overlap

#: the scene [m, kg/m^3, s]: width (x) and depth (z) of the silo, its height, the orifice's side, the
#: free grains' fill height, the grains and their friction, the step and zeta
PARAMS = dict(width=0.08, depth=0.08, height=0.25, orifice=0.03, fill=0.16, radius=3e-3, polydispersity=0.05,
              density=2500.0, mu_p=0.15, mu_w=0.3, inertia_factor=0.4, dt=1e-3, tolerance=1e-6, drop=0.02,
              gravity=9.81, seed=0)  # fmt: skip


def write_mesh(path, p=PARAMS, size=0.02) -> None:
    """The silo's walls as one physical surface group ``walls`` (gmsh, triangles of about ``size``)."""
    import gmsh

    W, D, H, a = p["width"], p["depth"], p["height"], p["orifice"]
    gmsh.initialize()
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.model.add("silo")
        geo = gmsh.model.geo

        def pt(x, y, z):
            return geo.addPoint(x, y, z, size)

        def loop(pts):
            lines = [geo.addLine(pts[i], pts[(i + 1) % len(pts)]) for i in range(len(pts))]
            return geo.addCurveLoop(lines), lines

        b = [pt(0, 0, 0), pt(W, 0, 0), pt(W, 0, D), pt(0, 0, D)]
        t = [pt(0, H, 0), pt(W, H, 0), pt(W, H, D), pt(0, H, D)]
        x0, x1, z0, z1 = 0.5 * (W - a), 0.5 * (W + a), 0.5 * (D - a), 0.5 * (D + a)
        hole = [pt(x0, 0, z0), pt(x1, 0, z0), pt(x1, 0, z1), pt(x0, 0, z1)]
        outer, _ = loop(b)
        inner, _ = loop(hole)
        surfaces = [geo.addPlaneSurface([outer, inner])]
        for i in range(4):
            side, _ = loop([b[i], b[(i + 1) % 4], t[(i + 1) % 4], t[i]])
            surfaces.append(geo.addPlaneSurface([side]))
        geo.synchronize()
        gmsh.model.addPhysicalGroup(2, surfaces, name="walls")
        gmsh.model.mesh.generate(2)
        gmsh.write(str(path))
    finally:
        gmsh.finalize()


def lattice(p=PARAMS) -> tuple[np.ndarray, np.ndarray]:
    """Grain centres on a jittered cubic lattice filling the silo up to
    ``fill`` (1.05 r_max spacing from the walls) and their radii (seeded)."""
    rng = np.random.default_rng(p["seed"])
    rmax = p["radius"] * (1 + p["polydispersity"])
    step = 2.02 * rmax
    xs = np.arange(1.05 * rmax, p["width"] - rmax, step)
    zs = np.arange(1.05 * rmax, p["depth"] - rmax, step)
    ys = np.arange(1.05 * rmax, p["fill"], step)
    X, Y, Z = np.meshgrid(xs, ys, zs, indexing="ij")
    x = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])
    x[:, [0, 2]] += rng.uniform(-0.005, 0.005, (len(x), 2)) * rmax
    r = p["radius"] * rng.uniform(1 - p["polydispersity"], 1 + p["polydispersity"], len(x))
    return x, r


def masses(r, p=PARAMS) -> np.ndarray:
    """Sphere masses [kg]."""
    return p["density"] * 4.0 / 3.0 * np.pi * r**3


def side_overlap(x, r, p=PARAMS) -> float:
    """Largest overlap [m] of the grains with the four side walls (centres inside the silo)."""
    inside = x[:, 1] > 0
    if not inside.any():
        return 0.0
    xi, ri = x[inside], r[inside]
    d = np.minimum.reduce([xi[:, 0], p["width"] - xi[:, 0], xi[:, 2], p["depth"] - xi[:, 2]])
    return float(max(0.0, np.max(ri - d)))


def overlap_now(x, r, p=PARAMS) -> float:
    """Largest overlap [m] of the grains still in the silo: grain pairs and side walls (both codes)."""
    inside = x[:, 1] > -p["drop"]
    return max(max_overlap(x[inside], r[inside]), side_overlap(x, r, p))


def summarise(rec: dict, gone: int, p=PARAMS) -> dict:
    """One code's numbers over the timed window (both codes): ``rec`` holds per
    step ``cpu`` [s], ``sweeps``, ``converged``, ``overlap`` [m] and
    ``grains``; ``gone`` grains left through the orifice during it."""
    cpu = np.array(rec["cpu"])
    n = float(np.mean(rec["grains"]))
    return {"seconds_per_step": float(np.median(cpu)), "us_per_grain_step": float(np.median(cpu) / n * 1e6),
            "sweeps": float(np.median(rec["sweeps"])), "converged_fraction": float(np.mean(rec["converged"])),
            "max_overlap": float(np.max(rec["overlap"])), "discharge_rate": gone / (len(cpu) * p["dt"]),
            "n_grains_mean": n, "window_steps": len(cpu)}  # fmt: skip
