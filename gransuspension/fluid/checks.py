"""The fluid's checks: its arguments before anything is built, its coupling fields before each step.

One job, on top of :mod:`gransuspension.validation` (whose
:class:`~gransuspension.validation.ValidationError`, a ``ValueError``, names
the parameter, its value and what is allowed): :func:`check_arguments` for
:class:`~gransuspension.fluid.FluidSolver`'s arguments, :func:`check_fields` for the porosity and the
drag coefficient the coupling wrote (collective: every rank sees the same
answer).
"""

from __future__ import annotations


import numpy as np
from mpi4py import MPI

from gransuspension.validation import invalid, number, real_array

__all__ = ["check_arguments", "check_fields"]


def check_arguments(gdim: int, *, density, viscosity, gravity, field_degree, solver, solvers, time_scheme,
                    time_schemes, mass_source, interaction, varying_porosity, refactor_iterations):  # fmt: skip
    """The arguments of :class:`~gransuspension.fluid.FluidSolver` (its
    docstring gives their meaning) for a mesh of ``gdim`` dimensions;
    ``solvers`` and ``time_schemes`` the names allowed. Returns the density
    [kg/m^3], the viscosity [Pa s] and the gravity (gdim,) [m/s^2] as numbers."""
    rho = number("density", density, 0, lo_open=True, unit="kg/m^3")
    eta = number("viscosity", viscosity, 0, lo_open=True, unit="Pa s")
    if field_degree not in (0, 1) or isinstance(field_degree, bool):
        raise invalid("field_degree", field_degree, "0 or 1")
    if solver != "auto" and solver not in solvers:
        raise invalid("solver", solver, "'auto', " + ", ".join(map(repr, solvers[:-1])) + f" or {solvers[-1]!r}")
    if time_scheme not in time_schemes:
        raise invalid("time_scheme", time_scheme, " or ".join(map(repr, time_schemes)))
    if mass_source not in ("porosity", "solid_flux"):
        raise invalid("mass_source", mass_source, "'porosity' or 'solid_flux'")
    if mass_source == "solid_flux" and not (interaction and varying_porosity):
        raise invalid("mass_source", mass_source, "'porosity' unless interaction=True and varying_porosity=True",
                      "the grains' volume flux needs both")  # fmt: skip
    n = real_array("refactor_iterations", refactor_iterations, shape=())
    if not (n == int(n) and n >= 1):
        raise invalid("refactor_iterations", refactor_iterations, "an integer >= 1")
    g = np.zeros(gdim) if gravity is None else real_array("gravity", gravity, unit="m/s^2", finite=False)
    if g.shape != (gdim,) or not np.all(np.isfinite(g)):
        raise invalid("gravity", gravity, f"{gdim} finite values [m/s^2]")
    return rho, eta, g


def _range(f, comm) -> tuple[float, float]:
    a = f.x.array
    lo = comm.allreduce(float(a.min()) if a.size else np.inf, op=MPI.MIN)
    hi = comm.allreduce(float(a.max()) if a.size else -np.inf, op=MPI.MAX)
    return lo, hi


def check_fields(fluid) -> None:
    """Before a step: the porosity fields in (0, 1] and the drag coefficient
    >= 0 [kg/(m^3 s)] (NaN fails both), or ValueError naming the field and
    its range. Collective."""
    for name in ("porosity", "porosity_old"):
        f = getattr(fluid, name)
        if f is not None:
            lo, hi = _range(f, fluid.comm)
            if not (lo > 0.0 and hi <= 1.0):
                raise ValueError(f"{name}: values in [{lo:g}, {hi:g}]; allowed (0, 1]")
    if fluid.drag_coefficient is not None:
        lo, _ = _range(fluid.drag_coefficient, fluid.comm)
        if not lo >= 0.0:
            raise ValueError(f"drag_coefficient: minimum {lo:g}; allowed finite values >= 0 [kg/(m^3 s)]")
