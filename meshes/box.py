"""A rectangle (2D) or a box (3D) with one physical group per side."""

from __future__ import annotations

from gransuspension.meshes import _gmsh


def box(h: float, dim: int = 2, lengths=(1.0, 1.0, 1.0), path=None, structured: bool = False,
        size=None) -> dict[str, int]:  # fmt: skip
    """Mesh [0, Lx] x [0, Ly] (x [0, Lz]) with size ``h`` [m] (``size``: optional
    ``f(x, y, z)`` [m], a graded mesh's local size, at most h; not with ``structured``).

    ``structured=True`` gives a transfinite simplex mesh with round(L/h) cells per
    side (so halving h halves every cell: clean convergence studies).

    Physical groups: "left" (x=0), "right" (x=Lx), "bottom" (y=0), "top" (y=Ly),
    in 3D also "front" (z=0), "back" (z=Lz); the domain is "fluid".
    Returns the number of nodes as ``{"vertices": n}``.
    """
    if dim not in (2, 3):
        raise ValueError(f"dim={dim!r}: allowed 2 or 3")
    lx, ly = lengths[0], lengths[1]
    lz = lengths[2] if dim == 3 else 0.0
    _gmsh.start(f"box{dim}d")
    occ = _gmsh.gmsh.model.occ
    tag = occ.addRectangle(0, 0, 0, lx, ly) if dim == 2 else occ.addBox(0, 0, 0, lx, ly, lz)
    occ.synchronize()
    f = dim - 1
    groups = {
        "left": _gmsh.in_box(f, (0, 0, 0), (0, ly, lz)),
        "right": _gmsh.in_box(f, (lx, 0, 0), (lx, ly, lz)),
        "bottom": _gmsh.in_box(f, (0, 0, 0), (lx, 0, lz)),
        "top": _gmsh.in_box(f, (0, ly, 0), (lx, ly, lz)),
    }
    if dim == 3:
        groups["front"] = _gmsh.in_box(f, (0, 0, 0), (lx, ly, 0))
        groups["back"] = _gmsh.in_box(f, (0, 0, lz), (lx, ly, lz))
    groups["fluid"] = [tag]
    if structured:
        mesh = _gmsh.gmsh.model.mesh
        for _, c in _gmsh.gmsh.model.getEntities(1):
            lo = _gmsh.gmsh.model.getBoundingBox(1, c)
            length = max(lo[3] - lo[0], lo[4] - lo[1], lo[5] - lo[2])
            mesh.setTransfiniteCurve(c, max(2, round(length / h) + 1))
        for _, f in _gmsh.gmsh.model.getEntities(2):
            mesh.setTransfiniteSurface(f)
        if dim == 3:
            mesh.setTransfiniteVolume(tag)
    _gmsh.finish(dim, groups, h, path, size=size)
    return {"vertices": _gmsh.num_nodes()}
