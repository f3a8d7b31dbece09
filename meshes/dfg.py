"""The DFG cylinder benchmarks' geometries (Schaefer & Turek 1996), graded meshes.

2D (cases 2D-1, 2D-2, 2D-3): the channel [0, 2.2] x [0, 0.41] m minus a disk of
diameter 0.1 m centred at (0.2, 0.2). 3D (case 3D-1Z, 3D-2Z): the box [0, 2.5] x
[0, 0.41] x [0, 0.41] m minus a cylinder of diameter 0.1 m along z through
(0.5, 0.2). Physical groups: "inlet" (x = 0), "outlet" (x = length), "wall" (the
channel's other sides), "cylinder" and the domain "fluid".

The mesh size grows linearly from ``h_cylinder`` on the cylinder to ``h`` at the
distance ``grading`` [m] from it (:func:`channel_cylinder_2d`).

Reference: M. Schaefer, S. Turek, "Benchmark computations of laminar flow around a
cylinder", Notes Numer. Fluid Mech. 52 (1996) 547-566.
"""

from __future__ import annotations

from gransuspension.meshes.channel_cylinder import channel_cylinder_2d, channel_cylinder_3d

#: the cylinder's diameter [m] and the channel's height [m]
DIAMETER, HEIGHT = 0.1, 0.41


def dfg_2d(h: float, h_cylinder: float | None = None, path=None, *, grading: float = 0.3) -> dict[str, int]:
    """The 2D DFG channel with the cylinder, sizes ``h`` [m] far and ``h_cylinder``
    [m] on the cylinder (default h / 4); written to ``path`` (.msh) when given.
    Returns ``{"vertices": n}``."""
    return channel_cylinder_2d(
        h,
        path,
        length=2.2,
        width=HEIGHT,
        diameter=DIAMETER,
        center=(0.2, 0.2),
        h_cylinder=h / 4 if h_cylinder is None else h_cylinder,
        grading=grading,
    )


def dfg_3d(h: float, h_cylinder: float | None = None, path=None, *, grading: float = 0.3) -> dict[str, int]:
    """The 3D DFG box with the cylinder along z (case 3D-1Z), sizes ``h`` [m] far
    and ``h_cylinder`` [m] on the cylinder (default h / 3)."""
    return channel_cylinder_3d(
        h,
        path,
        length=2.5,
        width=HEIGHT,
        depth=HEIGHT,
        diameter=DIAMETER,
        center=(0.5, 0.2),
        h_cylinder=h / 3 if h_cylinder is None else h_cylinder,
        grading=grading,
    )
