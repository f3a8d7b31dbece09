"""A 2D hopper (a silo with a funnel bottom) for the dry pouring demo.

``hopper_2d`` builds the geometry in the current gmsh model and meshes its
walls: a vertical box of ``width`` x ``height`` [m] whose bottom is a funnel
sloping down at ``angle`` [degrees] to a closed outlet of width ``outlet``
[m]. The wall curves are the physical group ``"walls"``, the fluid region the
physical surface ``"inside"`` (so the same file serves an immersed scene).

Run as a script to write ``hopper.msh``::

    python -m gransuspension.meshes.hopper hopper.msh
"""

from __future__ import annotations

import math
import sys

import gmsh


def hopper_2d(width=0.15, height=0.25, outlet=0.03, angle=30.0, mesh_size=0.01):
    """Create the hopper in the current gmsh model and generate its mesh."""
    drop = 0.5 * (width - outlet) * math.tan(math.radians(angle))
    pts = [
        (-0.5 * outlet, 0.0),
        (0.5 * outlet, 0.0),
        (0.5 * width, drop),
        (0.5 * width, height),
        (-0.5 * width, height),
        (-0.5 * width, drop),
    ]
    occ = gmsh.model.occ
    tags = [occ.addPoint(x, y, 0.0, mesh_size) for x, y in pts]
    lines = [occ.addLine(tags[i], tags[(i + 1) % len(tags)]) for i in range(len(tags))]
    loop = occ.addCurveLoop(lines)
    surface = occ.addPlaneSurface([loop])
    occ.synchronize()
    # the top (line 3 -> 4) is open: grains are poured through it
    walls = [line for i, line in enumerate(lines) if i != 3]
    gmsh.model.addPhysicalGroup(1, walls, name="walls")
    gmsh.model.addPhysicalGroup(1, [lines[3]], name="top")
    gmsh.model.addPhysicalGroup(2, [surface], name="inside")
    gmsh.option.setNumber("Mesh.MeshSizeMax", mesh_size)
    gmsh.model.mesh.generate(2)
    return drop


if __name__ == "__main__":
    gmsh.initialize()
    gmsh.option.setNumber("General.Terminal", 0)
    hopper_2d()
    gmsh.write(sys.argv[1] if len(sys.argv) > 1 else "hopper.msh")
    gmsh.finalize()
