"""gransuspension: unresolved FEM-DEM simulation of immersed granular flows.

Grains are solved by Nonsmooth Contact Dynamics (Numba kernels,
:mod:`gransuspension.grains`); the fluid by volume-averaged Navier-Stokes
(UFL forms in :mod:`gransuspension.forms`, dolfinx + PETSc in
:mod:`gransuspension.fluid`). SI units throughout.
"""

# dolfinx comes either from the "solver" extra (the dolfinx-solver-real wheels,
# whose dolfinx_solver must be imported before dolfinx or petsc4py so that one
# MPI library is loaded: doing it here, before any submodule, makes every import
# path safe) or from conda, spack or a system install (no dolfinx_solver).
try:
    import dolfinx_solver  # noqa: F401
except ImportError:  # dolfinx from elsewhere, or a dry install without the fluid
    pass

from gransuspension.grains import (  # noqa: E402
    Boundaries,
    GrainSolver,
    Grains,
    StepReport,
)

__all__ = ["Boundaries", "GrainSolver", "Grains", "StepReport"]
__version__ = "0.1.0"
