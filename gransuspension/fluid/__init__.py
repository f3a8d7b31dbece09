"""The fluid: volume-averaged Navier-Stokes (VANS) solved by dolfinx + PETSc.

- :mod:`~gransuspension.fluid.mesh`: :func:`read_mesh` (gmsh, distributed over MPI);
- :mod:`~gransuspension.fluid.boundaries`: the conditions by physical name
  (:class:`Wall`, :class:`Slip`, :class:`VelocityInlet`, :class:`Outlet`) and
  what the step needs of them;
- :mod:`~gransuspension.fluid.linear`: the linear solvers, objects chosen by
  name (``"lu"``, ``"direct"``, ``"iterative"``) with their PETSc options;
- :mod:`~gransuspension.fluid.solver`: :class:`FluidSolver`, the step;
- :mod:`~gransuspension.fluid.output`: :class:`FluidOutput` (VTX for ParaView).
"""

from gransuspension.fluid.boundaries import BoundaryConditions, Outlet, Slip, VelocityInlet, Wall
from gransuspension.fluid.linear import (
    AUTO_DIRECT_VERTICES,
    AUTO_LU_VERTICES,
    LINEAR_SOLVERS,
    DirectSolver,
    IterativeSolver,
    LinearSolver,
    ReusedLUSolver,
    direct_options,
    iterative_options,
    make_linear_solver,
    redundant_lu_options,
    reused_lu_options,
)
from gransuspension.fluid.mesh import read_mesh
from gransuspension.fluid.output import FluidOutput
from gransuspension.fluid.solver import JIT_OPTIONS, FluidSolver, FluidStepInfo

__all__ = [
    "AUTO_DIRECT_VERTICES",
    "AUTO_LU_VERTICES",
    "JIT_OPTIONS",
    "LINEAR_SOLVERS",
    "BoundaryConditions",
    "DirectSolver",
    "FluidOutput",
    "FluidSolver",
    "FluidStepInfo",
    "IterativeSolver",
    "LinearSolver",
    "Outlet",
    "ReusedLUSolver",
    "Slip",
    "VelocityInlet",
    "Wall",
    "direct_options",
    "iterative_options",
    "make_linear_solver",
    "read_mesh",
    "redundant_lu_options",
    "reused_lu_options",
]
