"""The DFG cylinder benchmarks' geometries (Schaefer & Turek 1996), graded meshes.

2D (cases 2D-1, 2D-2, 2D-3): the channel [0, 2.2] x [0, 0.41] m minus a disk of
diameter 0.1 m centred at (0.2, 0.2). 3D (case 3D-1Z, 3D-2Z): the box [0, 2.5] x
[0, 0.41] x [0, 0.41] m minus a cylinder of diameter 0.1 m along z through
(0.5, 0.2). Physical groups: "inlet" (x = 0), "outlet" (x = length), "wall" (the
channel's other sides), "cylinder" and the domain "fluid".

The mesh size grows linearly from ``h_cylinder`` on the cylinder to ``h`` at the
distance ``grading`` [m] from it (a gmsh Distance + Threshold field).

Reference: M. Schaefer, S. Turek, "Benchmark computations of laminar flow around a
cylinder", Notes Numer. Fluid Mech. 52 (1996) 547-566.
"""

from __future__ import annotations

from gransuspension.meshes import _gmsh
from gransuspension.meshes.channel_cylinder import channel_groups

#: the cylinder's diameter [m] and the channel's height [m]
DIAMETER, HEIGHT = 0.1, 0.41


def dfg_2d(h: float, h_cylinder: float | None = None, path=None, *, grading: float = 0.3) -> dict[str, int]:
    """The 2D DFG channel with the cylinder, sizes ``h`` [m] far and ``h_cylinder``
    [m] on the cylinder (default h / 4); written to ``path`` (.msh) when given.
    Returns ``{"vertices": n}``."""
    _gmsh.start("dfg_2d")
    occ = _gmsh.gmsh.model.occ
    length, center = 2.2, (0.2, 0.2)
    rect = occ.addRectangle(0, 0, 0, length, HEIGHT)
    disk = occ.addDisk(center[0], center[1], 0, DIAMETER / 2, DIAMETER / 2)
    out, _ = occ.cut([(2, rect)], [(2, disk)])
    occ.synchronize()
    groups = channel_groups(1, length, HEIGHT, 0.0, center, DIAMETER)
    groups["fluid"] = [t for _, t in out]
    _graded(1, groups["cylinder"], h, h / 4 if h_cylinder is None else h_cylinder, grading)
    _gmsh.finish(2, groups, h, path, uniform=False)
    _default_size_options()
    return {"vertices": _gmsh.num_nodes()}


def dfg_3d(h: float, h_cylinder: float | None = None, path=None, *, grading: float = 0.3) -> dict[str, int]:
    """The 3D DFG box with the cylinder along z (case 3D-1Z), sizes ``h`` [m] far
    and ``h_cylinder`` [m] on the cylinder (default h / 3)."""
    _gmsh.start("dfg_3d")
    occ = _gmsh.gmsh.model.occ
    length, center = 2.5, (0.5, 0.2)
    box = occ.addBox(0, 0, 0, length, HEIGHT, HEIGHT)
    cyl = occ.addCylinder(center[0], center[1], 0, 0, 0, HEIGHT, DIAMETER / 2)
    out, _ = occ.cut([(3, box)], [(3, cyl)])
    occ.synchronize()
    groups = channel_groups(2, length, HEIGHT, HEIGHT, center, DIAMETER)
    groups["fluid"] = [t for _, t in out]
    _graded(2, groups["cylinder"], h, h / 3 if h_cylinder is None else h_cylinder, grading)
    _gmsh.finish(3, groups, h, path, uniform=False)
    _default_size_options()
    return {"vertices": _gmsh.num_nodes()}


def _graded(fdim: int, cylinder: list[int], h: float, h_cyl: float, grading: float) -> None:
    field = _gmsh.gmsh.model.mesh.field
    d = field.add("Distance")
    field.setNumbers(d, "SurfacesList" if fdim == 2 else "CurvesList", cylinder)
    field.setNumber(d, "Sampling", 200)
    t = field.add("Threshold")
    field.setNumber(t, "InField", d)
    field.setNumber(t, "SizeMin", h_cyl)
    field.setNumber(t, "SizeMax", h)
    field.setNumber(t, "DistMin", 0.0)
    field.setNumber(t, "DistMax", grading)
    field.setAsBackgroundMesh(t)
    _gmsh.gmsh.option.setNumber("Mesh.MeshSizeExtendFromBoundary", 0)
    _gmsh.gmsh.option.setNumber("Mesh.MeshSizeFromPoints", 0)
    _gmsh.gmsh.option.setNumber("Mesh.MeshSizeFromCurvature", 0)


def _default_size_options() -> None:
    """gmsh's defaults back (the options are global: later meshes must not inherit them)."""
    for name, value in (("MeshSizeExtendFromBoundary", 1), ("MeshSizeFromPoints", 1), ("MeshSizeFromCurvature", 0)):
        _gmsh.gmsh.option.setNumber(f"Mesh.{name}", value)
