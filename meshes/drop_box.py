"""The 2D box of MigFlow's drop example, refined along the cloud's path.

The box is [-W/2, W/2] x [-H/2, H/2] (MigFlow's ``examples/drop.py``: W = 0.1 m,
H = 2 m) with physical groups "Bottom", "Top", "Lateral" (its names) and
"domain". MigFlow refines around the grains and re-meshes every 10 steps; here
the mesh is fixed, with size ``fine`` inside the rectangle [-R, R] x [y_lo, y_hi]
(the cloud's path) and growing linearly to ``coarse`` over ``blend`` outside.
"""

from __future__ import annotations

from gransuspension.meshes import _gmsh


def drop_box(
    width: float = 0.1,
    height: float = 2.0,
    path_box=(-0.012, 0.012, 0.7, 1.0),
    fine: float = 0.0015,
    coarse: float = 0.015,
    blend: float = 0.05,
    path=None,
) -> dict[str, int]:
    """Mesh the drop box (sizes in metres); ``path_box`` = (x_lo, x_hi, y_lo, y_hi)
    of the fine region. Returns ``{"vertices": n}``."""
    gmsh = _gmsh.gmsh
    _gmsh.start("drop_box")
    occ = gmsh.model.occ
    x0, y0 = -width / 2, -height / 2
    tag = occ.addRectangle(x0, y0, 0, width, height)
    occ.synchronize()
    groups = {
        "Bottom": _gmsh.in_box(1, (x0, y0, 0), (x0 + width, y0, 0)),
        "Top": _gmsh.in_box(1, (x0, y0 + height, 0), (x0 + width, y0 + height, 0)),
        "Lateral": _gmsh.in_box(1, (x0, y0, 0), (x0, y0 + height, 0))
        + _gmsh.in_box(1, (x0 + width, y0, 0), (x0 + width, y0 + height, 0)),
        "domain": [tag],
    }
    field = gmsh.model.mesh.field
    box = field.add("Box")
    field.setNumber(box, "VIn", fine)
    field.setNumber(box, "VOut", coarse)
    field.setNumber(box, "XMin", path_box[0])
    field.setNumber(box, "XMax", path_box[1])
    field.setNumber(box, "YMin", path_box[2])
    field.setNumber(box, "YMax", path_box[3])
    field.setNumber(box, "Thickness", blend)
    field.setAsBackgroundMesh(box)
    gmsh.option.setNumber("Mesh.MeshSizeExtendFromBoundary", 0)
    gmsh.option.setNumber("Mesh.MeshSizeFromPoints", 0)
    gmsh.option.setNumber("Mesh.MeshSizeFromCurvature", 0)
    for name, tags in groups.items():
        gmsh.model.addPhysicalGroup(2 if name == "domain" else 1, tags, name=name)
    gmsh.option.setNumber("Mesh.MeshSizeMin", fine)
    gmsh.option.setNumber("Mesh.MeshSizeMax", coarse)
    gmsh.model.mesh.generate(2)
    if path is not None:
        gmsh.option.setNumber("Mesh.MshFileVersion", 4.1)
        gmsh.write(str(path))
    return {"vertices": _gmsh.num_nodes()}
