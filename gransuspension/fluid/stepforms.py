"""The forms of the fluid step, compiled once, and the quadrature fields they carry.

One job: build the implicit VANS step's forms (:func:`gransuspension.forms.vans.vans_step`)
for a :class:`~gransuspension.fluid.FluidSolver`'s spaces and fields, compile
them once with :data:`JIT_OPTIONS`, and keep up to date the two fields the
forms read besides the solution:

- the velocity subscale v' at the quadrature points (dynamic subscales: steady
  states independent of dt), evaluated from each new solution
  (:meth:`StepForms.update_subscale`);
- the recovered viscous stress of v^n (the residual's viscous term), a lumped
  L2 projection onto P1 (:meth:`StepForms.recover_viscous_stress`).

The boundary integrals: the outlets' pressure (a Constant per outlet, by name,
that changing never recompiles) and the weak slip condition on facets normal
to no axis, from the solver's :class:`~gransuspension.fluid.boundaries.BoundaryConditions`.
"""

from __future__ import annotations

import hashlib
import os
import platform

import basix.ufl
import numpy as np
import ufl
from mpi4py import MPI
from petsc4py import PETSc

import dolfinx
import dolfinx.fem.petsc
from gransuspension.forms import vans

__all__ = ["JIT_OPTIONS", "NATIVE_ENV", "StepForms", "compile_form", "native_flags"]

#: the variable that turns off the host-specific code of the step's kernels
#: (``GRANSUSPENSION_NATIVE_JIT=0``: portable -O3 code only)
NATIVE_ENV = "GRANSUSPENSION_NATIVE_JIT"


def native_flags() -> list[str]:
    """``-march=native`` and a define naming the host CPU (LLVM's name and
    feature string, hashed, as Numba keys its own cache): the define enters
    the JIT cache's module name, so a cache shared between machines (a
    cluster's home directory) never hands one CPU's instructions to another.
    Empty off x86-64 and AArch64, or with ``GRANSUSPENSION_NATIVE_JIT=0``."""
    if os.environ.get(NATIVE_ENV, "1").strip() == "0":
        return []
    if platform.machine().lower() not in ("x86_64", "amd64", "aarch64", "arm64"):
        return []
    import llvmlite.binding as llvm  # Numba's

    host = llvm.get_host_cpu_name() + llvm.get_host_cpu_features().flatten()
    return ["-march=native", f"-DGRANSUSPENSION_HOST_{hashlib.sha1(host.encode()).hexdigest()[:16]}"]


#: compiler flags of the step's kernels: -O3, the fast-math flags short of
#: -ffinite-math-only (NaN and inf keep their meaning, so the NaN guards still
#: see them) and :func:`native_flags`. Measured on the drop scene's matrix
#: (13k cells, P1-P1 blocked): 12.2 ms with dolfinx's default -O2, 8.5 ms with
#: the -O3 and fast-math flags (before the self-induced fields: 15.1 ms since),
#: 11.6 against 15.1 ms with -march=native (the subscale 2.3 against 3.0 ms);
#: round-off level differences only.
JIT_OPTIONS = {
    "cffi_extra_compile_args": [
        "-O3", "-g0", "-fno-math-errno", "-fno-trapping-math", "-fassociative-math",
        "-fno-signed-zeros", "-freciprocal-math", *native_flags(),
    ]
}  # fmt: skip


def compile_form(form) -> dolfinx.fem.Form:
    """A UFL form compiled with :data:`JIT_OPTIONS`."""
    return dolfinx.fem.form(form, jit_options=JIT_OPTIONS)


class StepForms:
    """The compiled forms of one fluid's step (module docstring).

    Parameters
    ----------
    fluid
        the :class:`~gransuspension.fluid.FluidSolver` being built: its
        spaces (``W``, ``Q``), fields (``w``, ``w_old``, ``w_older``,
        ``porosity``...), constants (``density``, ``viscosity``, ``dt``,
        ``time``) and boundary conditions ``bcs`` are read, not kept.
    body_force
        optional ``f(x, t, dt) -> UFL vector`` [N/m^3], a source in the momentum equation.
    quadrature_degree
        of every integral and of the subscale's quadrature points.
    viscous_residual
        keep the recovered viscous stress in the stabilisation's residual.
    time_coefficients
        BDF2's Constants ``(c0, c1, c2, e)``, None with implicit Euler.
    solid_flux
        the grains' volume flux fields (:class:`~gransuspension.forms.vans.SolidFlux`) or None.

    Attributes
    ----------
    forms
        the UFL forms (:class:`~gransuspension.forms.vans.VANSForms`: ``a``, ``L``, ``a_schur``...).
    matrix, rhs
        the compiled step matrix and right-hand side.
    subscale, viscous_stress
        the quadrature field v' [m/s] and the P1 viscous stress [Pa] (None without ``viscous_residual``).
    outlet_pressure
        the Constant [Pa] of each outlet, by boundary name.
    volume
        the domain's volume [m^3] (2D: m^2).
    """

    def __init__(self, fluid, *, body_force, quadrature_degree: int, viscous_residual: bool, time_coefficients,
                 solid_flux):  # fmt: skip
        mesh, comm, gdim = fluid.mesh, fluid.comm, fluid.gdim
        self.mesh, self.gdim = mesh, gdim
        const = lambda x: dolfinx.fem.Constant(mesh, PETSc.ScalarType(x))  # noqa: E731
        # one facet tagging for the forms' boundary integrals (dolfinx wants a
        # single one): the mesh's, with the slip facets normal to no axis (the
        # weak condition) under a tag of their own
        form_tags, slip_tag = fluid.bcs.weak_slip_tags()
        ds = ufl.Measure("ds", domain=mesh, subdomain_data=form_tags)
        md = {"quadrature_degree": quadrature_degree}
        outlets, self.outlet_pressure = [], {}
        for name, tag, pressure in fluid.bcs.outlets():
            pc = const(pressure)
            self.outlet_pressure[name] = pc
            outlets.append(vans.Outlet(ds(tag, metadata=md), pc))
        weak_slip = None if slip_tag is None else ds(slip_tag, metadata=md)
        source = None if body_force is None else body_force(ufl.SpatialCoordinate(mesh), fluid.time, fluid.dt)
        ncells = mesh.topology.index_map(mesh.topology.dim).size_global
        one = dolfinx.fem.form(dolfinx.fem.Constant(mesh, 1.0) * ufl.dx)
        self.volume = comm.allreduce(dolfinx.fem.assemble_scalar(one), op=MPI.SUM)
        cell_size = const((self.volume / ncells) ** (1.0 / gdim))
        qe = basix.ufl.quadrature_element(mesh.basix_cell(), value_shape=(gdim,), degree=quadrature_degree)
        self.subscale = dolfinx.fem.Function(dolfinx.fem.functionspace(mesh, qe), name="subscale")
        self.viscous_stress = None
        if viscous_residual:
            T = dolfinx.fem.functionspace(mesh, ("Lagrange", 1, (gdim, gdim)))
            self.viscous_stress = dolfinx.fem.Function(T, name="viscous_stress")
        self.forms = vans.vans_step(
            fluid.W, fluid.w_old, fluid.porosity, fluid.density, fluid.viscosity, fluid.dt,
            phi_old=fluid.porosity_old, drag=fluid.drag_coefficient, force=fluid.force_density, source=source,
            pressure_drag=fluid.pressure_drag, solid_flux=solid_flux,
            outlets=outlets, weak_slip=weak_slip, quadrature_degree=quadrature_degree, pressure_space=fluid.Q,
            continuity_scale=fluid.density * cell_size / fluid.dt, subscale=self.subscale, solution=fluid.w,
            viscous_stress=self.viscous_stress, u_older=fluid.w_older, time_coefficients=time_coefficients,
        )  # fmt: skip
        self._stress_vec = None
        if viscous_residual:
            v_old, _ = vans.split_velocity_pressure(fluid.w_old, gdim)
            self._stress_form = compile_form(
                vans.viscous_stress_form(T, v_old, fluid.porosity, fluid.viscosity, quadrature_degree)
            )
            lumped = dolfinx.fem.petsc.assemble_vector(dolfinx.fem.form(ufl.TestFunction(fluid.Q) * ufl.dx))
            lumped.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
            lumped.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
            with lumped.localForm() as loc:
                self._lumped = loc.array.copy()
            lumped.destroy()
            self._stress_vec = dolfinx.fem.petsc.create_vector(T)
        self.matrix = compile_form(self.forms.a)
        self.rhs = compile_form(self.forms.L)
        self._subscale_expr = dolfinx.fem.Expression(
            self.forms.subscale, self.subscale.function_space.element.interpolation_points, jit_options=JIT_OPTIONS
        )
        dofs = self.subscale.function_space.dofmap.list
        self._subscale_cells = np.arange(dofs.shape[0], dtype=np.int32)
        # the quadrature space numbers its dofs cell by cell (always, in 0.11):
        # the expression then writes straight into the field's array
        self._subscale_in_place = dofs.size * gdim == self.subscale.x.array.size and np.array_equal(
            dofs.ravel(), np.arange(dofs.size)
        )

    def recover_viscous_stress(self) -> None:
        """The nodal viscous stress of v^n [Pa]: lumped L2 projection (one vector assembly); nothing without it."""
        if self.viscous_stress is None:
            return
        b = self._stress_vec
        with b.localForm() as loc:
            loc.set(0.0)
        dolfinx.fem.petsc.assemble_vector(b, self._stress_form)
        b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        b.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
        n2 = self.gdim * self.gdim
        with b.localForm() as loc:
            self.viscous_stress.x.array.reshape(-1, n2)[:] = loc.array.reshape(-1, n2) / self._lumped[:, None]

    def update_subscale(self) -> None:
        """v'^{n+1} at the quadrature points from the new solution (evaluated
        before it is written: the expression reads v'^n)."""
        V, cells = self.subscale.function_space, self._subscale_cells
        if self._subscale_in_place:  # the coefficients are packed (copied) before the values are written
            values = self.subscale.x.array.reshape(cells.size, -1, self.gdim)
            self._subscale_expr.eval(self.mesh, cells, values=values)
            return
        values = self._subscale_expr.eval(self.mesh, cells)
        self.subscale.x.array.reshape(-1, self.gdim)[V.dofmap.list.ravel()] = values.reshape(-1, self.gdim)

    def destroy(self) -> None:
        """Free the PETSc vector of the stress recovery."""
        if self._stress_vec is not None:
            self._stress_vec.destroy()
            self._stress_vec = None
