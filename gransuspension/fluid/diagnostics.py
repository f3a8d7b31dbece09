"""What a fluid's last step did, measured from its fields: the mass balance and the velocity's time derivative.

One job: the diagnostics a user or a benchmark reads after
:meth:`~gransuspension.fluid.FluidSolver.step` (the forces on a body need the
velocity's discrete time derivative of the scheme that made it); each
function takes the solver and changes nothing.
"""

from __future__ import annotations

import numpy as np
import ufl
from mpi4py import MPI

import dolfinx

__all__ = ["mass_balance", "velocity_rate"]


def mass_balance(fluid) -> tuple[float, float]:
    """Global mass balance of the last step (collective): (integral of
    (phi^n - phi^{n-1})/dt [m^3/s], boundary flux of v [m^3/s]); their sum
    vanishes to solver tolerance with ``mass_source="porosity"``. With
    ``"solid_flux"`` the flux is that of the grains' volume flux instead (0
    in a closed domain) and the sum is what the porosity change and the
    grains' flux differ by. The forms are compiled at the first call
    (:meth:`~gransuspension.fluid.FluidSolver.cached_form`)."""
    mesh, phi, phi_old = fluid.mesh, fluid.porosity, fluid.porosity_old
    fs = (
        None
        if phi_old is None
        else fluid.cached_form("mass source", lambda: (phi - phi_old) / fluid.dt * ufl.dx(domain=mesh))
    )
    fb = fluid.cached_form("boundary flux", lambda: ufl.dot(fluid.v, ufl.FacetNormal(mesh)) * ufl.ds)
    s = 0.0 if fs is None else dolfinx.fem.assemble_scalar(fs)
    return (fluid.comm.allreduce(s, op=MPI.SUM), fluid.comm.allreduce(dolfinx.fem.assemble_scalar(fb), op=MPI.SUM))


def velocity_rate(fluid) -> np.ndarray:
    r"""The last step's discrete time derivative of the superficial velocity
    at the P1 nodes [m/s^2], (N, gdim) (local, with ghosts): the scheme's
    :math:`(c_0 v^{n+1} - c_1 v^n + c_2 v^{n-1})/\Delta t` (implicit Euler:
    :math:`(v^{n+1} - v^n)/\Delta t`)."""
    bs, d = fluid.gdim + 1, fluid.gdim
    v = fluid.w.x.array.reshape(-1, bs)[:, :d]
    v_old = fluid.w_old.x.array.reshape(-1, bs)[:, :d]
    dt = float(fluid.dt.value)
    c = fluid.time_coefficients
    if c is None:
        return (v - v_old) / dt
    c0, c1, c2, _ = c
    return (c0 * v - c1 * v_old + c2 * fluid.w_older.x.array.reshape(-1, bs)[:, :d]) / dt
