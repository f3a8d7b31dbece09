"""VTX (ADIOS2) output of the fluid fields, for ParaView."""

from __future__ import annotations

from pathlib import Path

import dolfinx.io

__all__ = ["FluidOutput"]


class FluidOutput:
    """VTX output of a :class:`~gransuspension.fluid.FluidSolver`: v and p in
    ``fluid<suffix>.bp``, the porosity in ``porosity<suffix>.bp`` (call
    :meth:`write` each output time).

    Parameters
    ----------
    solver
        The fluid solver whose fields are written.
    directory
        Output directory (made by rank 0 when missing).
    suffix
        Appended to the file names (a restarted run writes new files: VTX
        cannot append).
    """

    def __init__(self, solver, directory, suffix: str = ""):
        d = Path(directory)
        if solver.comm.rank == 0:
            d.mkdir(parents=True, exist_ok=True)
        solver.comm.barrier()
        self._writers = [
            dolfinx.io.VTXWriter(solver.comm, d / f"fluid{suffix}.bp", [solver.v, solver.p], engine="BP4"),
            dolfinx.io.VTXWriter(solver.comm, d / f"porosity{suffix}.bp", [solver.porosity], engine="BP4"),
        ]

    def write(self, t: float) -> None:
        """Write the current fields at time ``t`` [s]."""
        for wr in self._writers:
            wr.write(float(t))

    def close(self) -> None:
        """Close the files."""
        for wr in self._writers:
            wr.close()
