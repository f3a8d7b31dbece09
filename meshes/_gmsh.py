"""Small helpers shared by the geometry scripts (gmsh OCC kernel)."""

from __future__ import annotations

import gmsh


def start(name: str) -> None:
    """Initialise gmsh if needed (quiet) and open a new model called ``name``."""
    if not gmsh.isInitialized():
        gmsh.initialize()
    gmsh.option.setNumber("General.Terminal", 0)
    gmsh.model.add(name)


def in_box(dim: int, lo, hi, eps: float = 1e-7) -> list[int]:
    """Tags of the entities of dimension ``dim`` inside the box [lo, hi] (3 coords)."""
    ents = gmsh.model.getEntitiesInBoundingBox(
        lo[0] - eps, lo[1] - eps, lo[2] - eps, hi[0] + eps, hi[1] + eps, hi[2] + eps, dim
    )
    return [tag for _, tag in ents]


def finish(dim: int, groups: dict[str, list[int]], h: float, path=None, size=None, uniform: bool = True) -> None:
    """Add the physical groups (facets of dimension dim-1, domain of dim), mesh with
    size ``h`` [m] and write ``path`` (a .msh file, format 4.1) when given.
    ``size``: optional ``f(x, y, z) -> local size`` [m] of a graded mesh (at most h);
    ``uniform=False``: ``h`` is the largest size, a size field set before gives the rest."""
    gmsh.model.occ.synchronize()
    for name, tags in groups.items():
        d = dim if name == "fluid" else dim - 1
        gmsh.model.addPhysicalGroup(d, tags, name=name)
    gmsh.option.setNumber("Mesh.MeshSizeMin", h if (size is None and uniform) else 0.0)
    gmsh.option.setNumber("Mesh.MeshSizeMax", h)
    if size is not None:
        gmsh.option.setNumber("Mesh.MeshSizeExtendFromBoundary", 0)
        gmsh.option.setNumber("Mesh.MeshSizeFromPoints", 0)
        gmsh.model.mesh.setSizeCallback(lambda e_dim, tag, x, y, z, lc: min(lc, float(size(x, y, z))))
    gmsh.model.mesh.generate(dim)
    if path is not None:
        gmsh.option.setNumber("Mesh.MshFileVersion", 4.1)
        gmsh.write(str(path))


def num_nodes() -> int:
    """Number of mesh nodes of the current model."""
    return len(gmsh.model.mesh.getNodes()[0])
