"""The paper's two scenes with a cylinder (Sect. 3, Fig. 2): a vertical channel
and a vertical hopper, 2D or 3D, around an octagonal prism of diameter D.

Both are built in the current gmsh model (OCC kernel), meshed with a uniform
size ``h`` [m] and optionally written to ``path`` (.msh 4.1). The same mesh
serves the grains (walls and cylinder as segments in 2D, triangles in 3D,
read with ``Boundaries.add_gmsh``) and the fluid (the domain "fluid").

Coordinates: x across the channel, y up (against gravity), z (3D) along the
cylinder axis. The cylinder is a regular polygon of ``sides`` sides (8: the
paper's octagonal prism) inscribed in the circle of diameter D, with a flat
face on top (facing the flow).

Physical groups:

- vertical channel: "inlet" (top, y = height), "outlet" (bottom, y = bottom),
  "walls" (x = 0, x = width; in 3D also z = 0 and z = depth), "cylinder",
  the domain "fluid";
- hopper: "inlet" (top), "aperture" (the opening at the bottom, y = 0),
  "walls" (sides and funnel; in 3D also the flat front and back), "cylinder",
  "fluid".

Run as a script to write both 2D meshes::

    python -m gransuspension.meshes.cylinder_scenes
"""

from __future__ import annotations

import math

from gransuspension.meshes import _gmsh

DIAMETER = 0.0381  # m, Chehata et al.'s cylinder, the paper's obstacle


def polygon_points(center, diameter: float = DIAMETER, sides: int = 8) -> list[tuple[float, float]]:
    """Vertices (x, y) [m] of the regular ``sides``-gon inscribed in the circle of
    ``diameter`` around ``center``, with a horizontal face on top."""
    if sides < 3:
        raise ValueError(f"sides={sides!r}: allowed an integer >= 3")
    R = 0.5 * diameter
    off = math.pi / 2 - math.pi / sides  # first vertex: right end of the top face
    return [(center[0] + R * math.cos(off + 2 * math.pi * k / sides),
             center[1] + R * math.sin(off + 2 * math.pi * k / sides)) for k in range(sides)]  # fmt: skip


def _surface(outline, holes):
    occ = _gmsh.gmsh.model.occ

    def loop(pts):
        tags = [occ.addPoint(x, y, 0.0) for x, y in pts]
        lines = [occ.addLine(tags[i], tags[(i + 1) % len(tags)]) for i in range(len(tags))]
        return occ.addCurveLoop(lines)

    outer = loop(outline)
    inner = [loop(h) for h in holes]
    return occ.addPlaneSurface([outer] + inner)


def _build(name, dim, outline, hole, depth, classify, h, path):
    """Mesh the 2D ``outline`` minus ``hole`` (or its extrusion by ``depth`` in 3D)
    with physical groups from ``classify(bbox) -> name``."""
    if dim not in (2, 3):
        raise ValueError(f"dim={dim!r}: allowed 2 or 3")
    if not (h > 0):
        raise ValueError(f"h={h!r}: allowed a mesh size > 0 [m]")
    _gmsh.start(name)
    gmsh = _gmsh.gmsh
    occ = gmsh.model.occ
    surf = _surface(outline, [hole] if hole else [])
    if dim == 3:
        out = occ.extrude([(2, surf)], 0.0, 0.0, depth)
        domain = [t for d, t in out if d == 3]
    else:
        domain = [surf]
    occ.synchronize()
    fdim = dim - 1
    groups: dict[str, list[int]] = {}
    for _, tag in gmsh.model.getEntities(fdim):
        box = gmsh.model.getBoundingBox(fdim, tag)
        groups.setdefault(classify(box), []).append(tag)
    groups.pop(None, None)
    groups["fluid"] = domain
    _gmsh.finish(dim, groups, h, path)
    return {"vertices": _gmsh.num_nodes()}


def vertical_channel(
    dim: int = 2,
    *,
    width: float = 0.1,
    height: float = 0.8,
    depth: float = 0.05,
    center=(0.05, 0.3),
    diameter: float = DIAMETER,
    sides: int = 8,
    cylinder: bool = True,
    h: float = 0.015,
    path=None,
    bottom: float = 0.0,
) -> dict[str, int]:
    """Vertical channel [0, width] x [bottom, height] (x [0, depth] in 3D) [m] with a
    ``sides``-gon cylinder of ``diameter`` at ``center`` = (x, y) [m] (along z in
    3D; none when ``cylinder=False``). Returns ``{"vertices": n}``."""
    eps = 1e-5 * max(width, height)
    hole = polygon_points(center, diameter, sides) if cylinder else None
    if hole is not None:
        xs, ys = [p[0] for p in hole], [p[1] for p in hole]
        if min(xs) <= eps or max(xs) >= width - eps or min(ys) <= bottom + eps or max(ys) >= height - eps:
            raise ValueError(f"center={center!r}, diameter={diameter!r}: the cylinder must lie inside the channel")
    R = 0.5 * diameter

    def classify(b):
        x0, y0, z0, x1, y1, z1 = b
        if hole is not None and x0 >= center[0] - R - eps and x1 <= center[0] + R + eps \
                and y0 >= center[1] - R - eps and y1 <= center[1] + R + eps:  # fmt: skip
            return "cylinder"
        if y0 >= height - eps:
            return "inlet"
        if y1 <= bottom + eps:
            return "outlet"
        return "walls"

    if not height > bottom:
        raise ValueError(f"height={height!r}: allowed a height above bottom={bottom!r} [m]")
    outline = [(0.0, bottom), (width, bottom), (width, height), (0.0, height)]
    return _build(f"vertical_channel_{dim}d", dim, outline, hole, depth, classify, h, path)


def hopper_points(width: float, height: float, aperture: float, angle: float) -> list[tuple[float, float]]:
    """Outline of the hopper: a vertical box [0, width] x [y_f, height] on a funnel
    sloping at ``angle`` [degrees from horizontal] down to the aperture
    [(width - aperture)/2, (width + aperture)/2] at y = 0."""
    yf = 0.5 * (width - aperture) * math.tan(math.radians(angle))
    a0, a1 = 0.5 * (width - aperture), 0.5 * (width + aperture)
    return [(a0, 0.0), (a1, 0.0), (width, yf), (width, height), (0.0, height), (0.0, yf)]


def hopper_with_cylinder(
    dim: int = 2,
    *,
    width: float = 0.1,
    height: float = 0.8,
    depth: float = 0.05,
    aperture: float = 0.04,
    angle: float = 60.0,
    center=(0.05, 0.3),
    diameter: float = DIAMETER,
    sides: int = 8,
    cylinder: bool = True,
    h: float = 0.015,
    path=None,
) -> dict[str, int]:
    """Vertical hopper (outline of :func:`hopper_points`, extruded by ``depth`` in
    3D) with the cylinder at ``center``. Returns ``{"vertices": n, "funnel_top": y_f}``."""
    pts = hopper_points(width, height, aperture, angle)
    yf = pts[2][1]
    eps = 1e-5 * max(width, height)
    hole = polygon_points(center, diameter, sides) if cylinder else None
    if hole is not None:
        xs, ys = [p[0] for p in hole], [p[1] for p in hole]
        if min(xs) <= eps or max(xs) >= width - eps or min(ys) <= yf + eps or max(ys) >= height - eps:
            raise ValueError(
                f"center={center!r}, diameter={diameter!r}: the cylinder must lie in the vertical part "
                f"(y in ({yf:.4g}, {height}), x in (0, {width}))"
            )
    R = 0.5 * diameter
    a0, a1 = pts[0][0], pts[1][0]

    def classify(b):
        x0, y0, z0, x1, y1, z1 = b
        if hole is not None and x0 >= center[0] - R - eps and x1 <= center[0] + R + eps \
                and y0 >= center[1] - R - eps and y1 <= center[1] + R + eps:  # fmt: skip
            return "cylinder"
        if y0 >= height - eps:
            return "inlet"
        if y1 <= eps and x0 >= a0 - eps and x1 <= a1 + eps:
            return "aperture"
        return "walls"

    out = _build(f"hopper_{dim}d", dim, pts, hole, depth, classify, h, path)
    out["funnel_top"] = yf
    return out


if __name__ == "__main__":
    vertical_channel(path="vertical_channel.msh")
    hopper_with_cylinder(path="hopper_cylinder.msh")
    _gmsh.gmsh.finalize()
