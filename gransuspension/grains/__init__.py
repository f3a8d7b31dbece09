"""Grains: Nonsmooth Contact Dynamics for disks (2D) and spheres (3D).

Split as a particle code is (after JAX-MD): the state (:mod:`.state`), the
space and its walls (:mod:`.boundaries`), neighbour lists (:mod:`.neighbours`),
the interactions (:mod:`.contacts`, :mod:`.nscd`, :mod:`.anderson`) and the
integrator (:mod:`.solver`) with what a step reports (:mod:`.records`); over
MPI ranks, the space partition (:mod:`.partition`), the ghost exchange
(:mod:`.halo`) and the distributed integrator (:mod:`.distributed`).
"""

from gransuspension.grains.boundaries import Boundaries
from gransuspension.grains.distributed import DistributedGrainSolver
from gransuspension.grains.records import ContactSet, StepReport
from gransuspension.grains.solver import GrainSolver
from gransuspension.grains.state import Grains

__all__ = ["Boundaries", "ContactSet", "DistributedGrainSolver", "GrainSolver", "Grains", "StepReport"]
