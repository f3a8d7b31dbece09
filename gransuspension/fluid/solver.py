r"""The fluid step: :class:`FluidSolver`, the implicit VANS step (Eq. 20-21).

One job: advance the fluid of an unresolved FEM-DEM simulation by one implicit
step, on a gmsh mesh distributed over MPI: the spaces and fields, the forms of
:mod:`gransuspension.forms.vans` compiled once, their assembly every step with
the Dirichlet rows of :class:`~gransuspension.fluid.boundaries.BoundaryConditions`,
the solve by a :class:`~gransuspension.fluid.linear.LinearSolver` (PETSc objects
created once, reused every step) and the diagnostics. SI units throughout.

Pressure: the solver works with the dynamic pressure
:math:`p_d = p - \rho\,g\cdot(x - x_{ref})`, which is exact for Eq. 21 (the weight
:math:`\phi\rho g` and the pressure force :math:`\phi\nabla p` share the factor
:math:`\phi`) and keeps the hydrostatic part out of the linear solve. The total
pressure :math:`p` is :attr:`FluidSolver.p`.

Coupling interface (all dolfinx Functions, updated in place):

- :attr:`FluidSolver.v` superficial velocity [m/s] (P1 vector), :attr:`FluidSolver.p`
  total pressure [Pa] (P1), both valid after :meth:`FluidSolver.step`;
- :attr:`FluidSolver.porosity` :math:`\phi^n` and :attr:`FluidSolver.porosity_old`
  :math:`\phi^{n-1}` (DG, -), :attr:`FluidSolver.drag_coefficient` G [kg/(m^3 s)] and
  :attr:`FluidSolver.force_density` F [N/m^3] and :attr:`FluidSolver.pressure_drag`
  C (-) (DG): written by the coupling before :meth:`FluidSolver.step`; the fluid
  momentum gets :math:`F - G v - C\nabla p`.
"""

from __future__ import annotations

import time
import typing
from collections.abc import Callable, Sequence

import numpy as np
import ufl
from mpi4py import MPI
from petsc4py import PETSc

import dolfinx
import dolfinx.fem.petsc
from gransuspension.fluid import diagnostics
from gransuspension.fluid.boundaries import BoundaryConditions
from gransuspension.fluid.checks import check_arguments, check_fields
from gransuspension.validation import number
from gransuspension.fluid.linear import LINEAR_SOLVERS, LinearSolver, make_linear_solver
from gransuspension.fluid.output import FluidOutput
from gransuspension.fluid.stepforms import JIT_OPTIONS, StepForms, compile_form
from gransuspension.forms import vans

__all__ = ["JIT_OPTIONS", "FluidSolver", "FluidStepInfo"]


class FluidStepInfo(typing.NamedTuple):
    """What one :meth:`FluidSolver.step` did: time [s] reached, Krylov iterations,
    final residual norm, assembly and solve wall time [s]."""

    time: float
    iterations: int
    residual: float
    assemble_seconds: float
    solve_seconds: float


# -------------------------------------------------------------------- solver


class FluidSolver:
    r"""Implicit VANS step (Eq. 20-21) on a gmsh mesh, P1-P1 PSPG/SUPG/LSIC.

    Why one class of ~530 lines (~140 of them this docstring): the fields, the
    assembled operator and the clock are one state that every step and the
    checkpoints use together; the boundary conditions
    (:mod:`~gransuspension.fluid.boundaries`), the linear solvers
    (:mod:`~gransuspension.fluid.linear`), the compiled forms with their
    subscale and stress recovery (:mod:`~gransuspension.fluid.stepforms`),
    the argument checks (:mod:`~gransuspension.fluid.checks`), the
    diagnostics (:mod:`~gransuspension.fluid.diagnostics`), the mesh reading
    and the output are modules of their own, the forms pure UFL in
    :mod:`gransuspension.forms`.

    Changeable between steps without recompiling: ``viscosity.value`` [Pa s],
    ``outlet_pressure[name].value`` [Pa], the coefficient Functions, dt (an
    argument of :meth:`step`). Density and gravity are fixed at construction (the
    hydrostatic pressure is precomputed from them).

    Parameters
    ----------
    mesh_data
        The output of :func:`read_mesh`.
    density
        Fluid density rho [kg/m^3] > 0.
    viscosity
        Dynamic viscosity eta [Pa s] > 0.
    boundaries
        ``{physical name: Wall() | Slip() | VelocityInlet(...) | Outlet(...)}``;
        every exterior facet must be in one of them. Without an ``Outlet`` the
        domain is closed: the pressure is pinned at one vertex and shifted so
        that its mean is ``mean_pressure``.
    gravity
        G [m/s^2] (gdim values) or ``None`` (no gravity).
    varying_porosity
        ``True`` when the porosity changes in time: Eq. 20 gets
        :math:`(\phi^n-\phi^{n-1})/\Delta t` and :attr:`porosity_old` exists.
    interaction
        ``True`` to include the fluid-grain terms :math:`F - G v`
        (:attr:`drag_coefficient`, :attr:`force_density`).
    body_force
        Optional callable ``body_force(x, t, dt)`` of the UFL spatial
        coordinate and the ``Constant`` time [s] of the new step and step [s],
        returning an extra force density [N/m^3] (UFL vector), e.g. a
        manufactured source.
    field_degree
        Degree of the DG spaces of porosity, G and F (0 or 1).
    mean_pressure
        Mean total pressure [Pa] of a closed domain.
    pressure_reference
        The point x_ref [m] of the hydrostatic reference
        (default: the origin).
    solver
        ``"lu"`` (GMRES on an LU factorisation reused over steps,
        :func:`reused_lu_options`), ``"direct"`` (a fresh MUMPS LU every step),
        ``"iterative"`` (FGMRES + Schur FieldSplit) or ``"auto"``: on one
        process ``"lu"`` up to :data:`AUTO_LU_VERTICES` vertices, in parallel
        ``"direct"`` up to :data:`AUTO_DIRECT_VERTICES`, else ``"iterative"``. The
        iterative solver's preconditioner is built for time-dominated steps
        (dt small against h^2/nu and h/|v|, the granular-flow regime); for
        steady-like Stokes steps on large meshes check its iteration counts.
        The strategy is the object :attr:`linear` (:mod:`gransuspension.fluid.linear`).
    petsc_options
        PETSc options overriding the defaults of the chosen solver
        (:func:`reused_lu_options`, :func:`direct_options`,
        :func:`iterative_options`), without prefix.
    quadrature_degree
        Quadrature degree of all integrals.
    t0
        Initial time [s].
    schur_every
        The iterative solver's Schur-complement approximation (and
        its GAMG hierarchy) is rebuilt every ``schur_every`` steps and whenever
        dt changes (it only preconditions: the solution does not depend on it).
    mass_source
        ``"porosity"`` (Eq. 20: the porosity change of the last
        step) or ``"solid_flux"`` (the mixture's incompressibility with the
        grains' volume flux of the new step, implicit in the new velocity and
        pressure: :mod:`gransuspension.forms.vans`; needs ``interaction`` and
        ``varying_porosity``). The second keeps dense immersed packings stable
        where the first, one step late, lets the pressure and the grains
        oscillate (measured: the 2D immersed channel, porosity 0.1-0.15,
        blows up at t = 0.7 s with the first and runs with the second).
        :attr:`solid_flux`, :attr:`solid_flux_drag` and
        :attr:`solid_flux_pressure` hold its coefficients.
    viscous_residual
        Give the stabilisation residual its viscous term from the recovered
        (nodal, lumped-projected) viscous stress of the last step
        (:func:`gransuspension.forms.vans.viscous_stress_form`; consistent in
        a steady state); ``False`` leaves it out (zero for P1 in each cell).
    refactor_iterations
        The ``"lu"`` solver factorises again at the next step
        when a solve needed more than this many iterations, and whenever dt
        changes (the factorisation only preconditions: the solution does not
        depend on it). Measured on the drop scene: 1 iteration on a fresh
        factorisation, 3-4 after 40 steps.
    time_scheme
        ``"bdf2"`` (default): the momentum equation by variable-step BDF2, the
        convection linearised by Newton's method about the velocity extrapolated
        from the two last steps, the first step (and a step over 2.41 times the
        last) implicit Euler (:func:`gransuspension.forms.vans.bdf2_coefficients`);
        second order in time. ``"euler"``: implicit Euler with the advecting
        velocity of the last step (Eq. 21 as in the paper), first order. Steady
        states are the same with both, whatever dt. Measured on DFG 2D-2
        (Re = 100, 4.5k vertices): Strouhal number 0.296 / 0.299 at dt = 10 / 5 ms
        with BDF2, 0.262 / 0.279 with Euler (reference 0.295-0.305).
    """

    def __init__(
        self,
        mesh_data,
        *,
        density: float,
        viscosity: float,
        boundaries: dict,
        gravity: Sequence[float] | None = None,
        varying_porosity: bool = False,
        interaction: bool = False,
        body_force: Callable | None = None,
        field_degree: int = 1,
        mean_pressure: float = 0.0,
        pressure_reference: Sequence[float] | None = None,
        solver: str = "auto",
        petsc_options: dict | None = None,
        quadrature_degree: int = 2,
        t0: float = 0.0,
        schur_every: int = 10,
        refactor_iterations: int = 8,
        mass_source: str = "porosity",
        viscous_residual: bool = True,
        time_scheme: str = "bdf2",
    ):
        self.mesh = mesh = mesh_data.mesh
        self.facet_tags = mesh_data.facet_tags
        self.comm = mesh.comm
        gdim = self.gdim = mesh.geometry.dim
        rho, eta, g = check_arguments(
            gdim, density=density, viscosity=viscosity, gravity=gravity, field_degree=field_degree, solver=solver,
            solvers=tuple(LINEAR_SOLVERS), time_scheme=time_scheme, time_schemes=vans.TIME_SCHEMES,
            mass_source=mass_source, interaction=interaction, varying_porosity=varying_porosity,
            refactor_iterations=refactor_iterations,
        )  # fmt: skip
        self.bcs = BoundaryConditions(mesh_data, boundaries)

        # spaces and fields
        bs = gdim + 1
        self.W = W = dolfinx.fem.functionspace(mesh, ("Lagrange", 1, (bs,)))
        self.Q, qmaps = W.sub(gdim).collapse()
        qmap = np.asarray(qmaps[0])
        self.V = dolfinx.fem.functionspace(mesh, ("Lagrange", 1, (gdim,)))
        nodes = np.arange(len(qmap))
        if not np.array_equal(qmap, nodes * bs + gdim) or not np.allclose(
            self.V.tabulate_dof_coordinates(), self.Q.tabulate_dof_coordinates()
        ):
            raise RuntimeError("unexpected dof layout of the blocked P1 space")
        D = dolfinx.fem.functionspace(mesh, ("DG", field_degree))
        self.w = dolfinx.fem.Function(W, name="solution")
        self.w_old = dolfinx.fem.Function(W, name="solution_old")
        self.time_scheme = time_scheme
        # BDF2: the solution before w_old (v^{n-1}) and the step's coefficients
        self.w_older = self._time_coefficients = None
        if time_scheme == "bdf2":
            self.w_older = dolfinx.fem.Function(W, name="solution_older")
        self.v = dolfinx.fem.Function(self.V, name="velocity")
        self.p = dolfinx.fem.Function(self.Q, name="pressure")
        self.porosity = dolfinx.fem.Function(D, name="porosity")
        self.porosity.x.array[:] = 1.0
        self.porosity_old = None
        if varying_porosity:
            self.porosity_old = dolfinx.fem.Function(D, name="porosity_old")
            self.porosity_old.x.array[:] = 1.0
        self.drag_coefficient = self.force_density = self.pressure_drag = None
        if interaction:
            DV = dolfinx.fem.functionspace(mesh, ("DG", field_degree, (gdim,)))
            self.drag_coefficient = dolfinx.fem.Function(D, name="drag_coefficient")
            self.pressure_drag = dolfinx.fem.Function(D, name="pressure_drag")
            self.force_density = dolfinx.fem.Function(DV, name="force_density")
        self.mass_source = mass_source
        self.solid_flux = self.solid_flux_drag = self.solid_flux_pressure = None
        solid_flux = None
        if mass_source == "solid_flux":
            self.solid_flux = dolfinx.fem.Function(DV, name="solid_flux")
            self.solid_flux_drag = dolfinx.fem.Function(D, name="solid_flux_drag")
            self.solid_flux_pressure = dolfinx.fem.Function(D, name="solid_flux_pressure")
            solid_flux = vans.SolidFlux(self.solid_flux, self.solid_flux_drag, self.solid_flux_pressure)

        # constants (changing them never recompiles)
        const = lambda x: dolfinx.fem.Constant(mesh, PETSc.ScalarType(x))  # noqa: E731
        self.density, self.viscosity = const(rho), const(eta)
        self.dt, self.time = const(1.0), const(t0)
        self._dt_last = None  # the last step [s] (BDF2's previous step), None before the first
        if time_scheme == "bdf2":
            self._time_coefficients = tuple(const(c) for c in vans.bdf2_coefficients(1.0, None))
        self.gravity = g
        self.t = float(t0)
        x_ref = np.zeros(3) if pressure_reference is None else np.asarray(pressure_reference, float)
        xq = self.Q.tabulate_dof_coordinates()
        self._hydrostatic = rho * ((xq[:, :gdim] - x_ref[:gdim]) @ g)
        self.mean_pressure = float(mean_pressure)

        # forms, compiled once, with the quadrature fields they carry
        self.closed = self.bcs.closed
        self.step_forms = sf = StepForms(self, body_force=body_force, quadrature_degree=quadrature_degree,
                                         viscous_residual=viscous_residual,
                                         time_coefficients=self._time_coefficients, solid_flux=solid_flux)  # fmt: skip
        self.forms, self.matrix_form, self.rhs_form = sf.forms, sf.matrix, sf.rhs
        self.subscale, self.viscous_stress, self.outlet_pressure = sf.subscale, sf.viscous_stress, sf.outlet_pressure
        volume = sf.volume

        # Dirichlet rows, pressure pin
        self.bcs.setup_rows(self.Q, xq)

        # linear algebra, created once: the blocked matrix (BAIJ: ~30% cheaper
        # insertion) and the strategy that solves with it
        self.refactor_iterations = int(refactor_iterations)
        self.schur_every = int(schur_every)
        self._A_block = dolfinx.fem.petsc.create_matrix(self.matrix_form, kind="baij")
        self._A_block.setOption(PETSc.Mat.Option.KEEP_NONZERO_PATTERN, True)
        self.linear: LinearSolver = make_linear_solver(solver, self, petsc_options)
        self.linear.setup(self._A_block)
        self.b = dolfinx.fem.petsc.create_vector(W)
        self.x = self.w.x.petsc_vec

        self._mean_form = dolfinx.fem.form(self.p * ufl.dx)
        self._volume = volume
        self._cached_forms: dict = {}
        self._steps = 0
        self._update_views()

    # ------------------------------------------------------------ accessors

    def compile(self, form) -> dolfinx.fem.Form:
        """A UFL form of this solver compiled with :data:`~gransuspension.fluid.stepforms.JIT_OPTIONS`."""
        return compile_form(form)

    @property
    def solver_kind(self) -> str:
        """The linear solver's name: ``"lu"``, ``"direct"`` or ``"iterative"``."""
        return self.linear.name

    @property
    def ksp(self) -> PETSc.KSP:
        """The linear solver's KSP."""
        return self.linear.ksp

    @property
    def w_prev(self) -> dolfinx.fem.Function | None:
        """The ``"lu"`` solver's solution before :attr:`w_old` (its initial guess), else None."""
        return self.linear.w_prev

    @property
    def factor_fields(self) -> dict | None:
        """The matrix coefficients of the ``"lu"`` solver's kept factorisation, else None."""
        return self.linear.factor_fields

    @property
    def time_coefficients(self) -> tuple[float, ...] | None:
        """BDF2's ``(c0, c1, c2, e)`` of the last step
        (:func:`gransuspension.forms.vans.bdf2_coefficients`), None with ``"euler"``."""
        if self._time_coefficients is None:
            return None
        return tuple(float(c.value) for c in self._time_coefficients)

    def velocity_rate(self) -> np.ndarray:
        """(N, gdim) the last step's time derivative of v at the nodes [m/s^2]
        (:func:`~gransuspension.fluid.diagnostics.velocity_rate`)."""
        return diagnostics.velocity_rate(self)

    def cached_form(self, name: str, build: Callable) -> dolfinx.fem.Form:
        """The form ``build()`` compiled (dolfinx's default flags) at the first call for ``name``, kept after."""
        if name not in self._cached_forms:
            self._cached_forms[name] = dolfinx.fem.form(build())
        return self._cached_forms[name]

    @property
    def steps(self) -> int:
        """Number of steps taken (:meth:`step` calls that succeeded, over a restart too)."""
        return self._steps

    def set_clock(self, t: float, steps: int, dt: float) -> None:
        """Set the time ``t`` [s], the step count and the last step ``dt`` [s]
        (a restart from a checkpoint)."""
        self.t = t
        self._steps = steps
        self.dt.value = dt
        self._dt_last = dt if steps > 0 else None
        self.time.value = t

    def max_inlet_speed(self, t: float) -> float:
        """Largest speed [m/s] the velocity inlets prescribe at time ``t`` [s],
        over all ranks (collective); 0 without inlets."""
        return self.bcs.max_inlet_speed(t)

    def clear_options(self) -> None:
        """Remove this solver's entries from the global PETSc options database
        (after the first solve has read them all, or on destroy; a solver set
        up again, as after a restart, calls it after its first solve)."""
        self.linear.clear_options()

    # ------------------------------------------------------------------ step

    def step(self, dt: float) -> FluidStepInfo:
        """Advance the fluid by ``dt`` [s] > 0: assemble, solve, update v and p.

        The coupling writes :attr:`porosity` (and :attr:`porosity_old`,
        :attr:`drag_coefficient`, :attr:`force_density` when enabled) before.
        Raises ValueError on a bad dt or porosity (before assembly) and
        RuntimeError when the linear solver does not converge.
        """
        dt = number("dt", dt, 0, lo_open=True, unit="s")
        check_fields(self)
        self.dt.value = dt
        t_new = self.t + dt
        self.time.value = t_new
        if self.w_older is not None:
            coefficients = vans.bdf2_coefficients(dt, self._dt_last)
            if coefficients != self.time_coefficients:
                # a kept preconditioner is always one of this step's coefficients
                # (a restart factorises again with the saved ones)
                self.linear.forget()
                for c, value in zip(self._time_coefficients, coefficients):
                    c.value = value
            self.w_older.x.array[:] = self.w_old.x.array
        self.w_old.x.array[:] = self.w.x.array
        self.step_forms.recover_viscous_stress()
        self.linear.initial_guess(dt)

        tic = time.perf_counter()
        self._assemble(t_new)
        toc = time.perf_counter()
        reason, its, res = self.linear.solve(self.b, self.x, dt)
        self.w.x.scatter_forward()
        finite = self.comm.allreduce(bool(np.all(np.isfinite(self.w.x.array))), op=MPI.LAND)
        if reason < 0 or not finite:
            names = {v: k for k, v in vars(PETSc.KSP.ConvergedReason).items() if isinstance(v, int)}
            raise RuntimeError(
                f"fluid linear solve failed at t={t_new:g} s (dt={dt:g} s): KSP reason "
                f"{names.get(reason, reason)} after {its} iterations, residual {res:.3e}, "
                f"finite solution: {finite}. Check the time step, the boundary conditions, "
                f"or change the PETSc options (prefix {self.linear.prefix!r})."
            )
        self.t = t_new
        self._dt_last = dt
        self.step_forms.update_subscale()
        if self._steps == 0:
            self.clear_options()
        self._steps += 1
        self._update_views()
        return FluidStepInfo(t_new, its, res, toc - tic, time.perf_counter() - toc)

    def matrix_coefficients(self) -> dict:
        """The fields the step matrix depends on (besides dt and the constants), by name."""
        fields = {"w_old": self.w_old, "w_older": self.w_older, "porosity": self.porosity,
                  "drag_coefficient": self.drag_coefficient, "pressure_drag": self.pressure_drag,
                  "solid_flux_drag": self.solid_flux_drag, "solid_flux_pressure": self.solid_flux_pressure}  # fmt: skip
        return {k: f for k, f in fields.items() if f is not None}

    def refactorise(self, dt: float) -> None:
        """Rebuild the ``"lu"`` solver's kept factorisation from
        :attr:`factor_fields` and ``dt`` [s] (a restart: the run then goes on as
        if never stopped). The current fields are left as they are."""
        self.linear.refactor(dt)

    def assemble_matrix(self) -> None:
        """The step matrix with its Dirichlet rows (and the linear solver's copy of it)."""
        A = self._A_block
        A.zeroEntries()
        dolfinx.fem.petsc.assemble_matrix(A, self.matrix_form)
        A.assemble()
        A.zeroRowsLocal(self.bcs.rows, diag=1.0)
        self.linear.update_operator(A)

    def _assemble(self, t: float) -> None:
        """Matrix and right-hand side without BCs, then Dirichlet rows by hand
        (faster than lifting: no second pass of the matrix kernel)."""
        b = self.b
        self.assemble_matrix()
        self.linear.prepare(float(self.dt.value))
        with b.localForm() as bl:
            bl.set(0.0)
        dolfinx.fem.petsc.assemble_vector(b, self.rhs_form)
        b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        vals = self.bcs.values(t)
        rows = self.bcs.rows
        barr, xarr = b.array_w, self.x.array_w
        barr[rows] = vals
        xarr[rows] = vals

    def _update_views(self) -> None:
        """v and total p from the blocked solution. Closed: the view's pressure
        is shifted to its mean; the solution keeps the pin's value (shifted too,
        the next step's change ``|b - A w^n|``, the linear solver's stopping
        scale, held the pin's residual, ~ the hydrostatic pressure: on a 2D
        box the iterative solver stopped at 1e-7 of it, and a grain's probe of
        the fluid's own answer, ``ownresponse``, got 300 times its flow)."""
        bs = self.gdim + 1
        arr = self.w.x.array.reshape(-1, bs)
        self.v.x.array.reshape(-1, self.gdim)[:] = arr[:, : self.gdim]
        self.p.x.array[:] = arr[:, self.gdim] + self._hydrostatic
        if self.closed:
            mean = self.comm.allreduce(dolfinx.fem.assemble_scalar(self._mean_form), op=MPI.SUM)
            shift = self.mean_pressure - mean / self._volume
            self.p.x.array[:] += shift

    # ------------------------------------------------------------ diagnostics

    @property
    def pressure_dynamic(self) -> np.ndarray:
        """Dynamic pressure p - rho g.(x - x_ref) [Pa] at the P1 nodes (local, with ghosts)."""
        return self.p.x.array - self._hydrostatic

    def mass_balance(self) -> tuple[float, float]:
        """The last step's (porosity change, boundary flux) [m^3/s], whose sum
        vanishes (:func:`~gransuspension.fluid.diagnostics.mass_balance`). Collective."""
        return diagnostics.mass_balance(self)

    def advance_porosity(self, values: np.ndarray | None = None) -> None:
        """porosity_old <- porosity, then porosity <- values (DG dof array, local
        with ghosts) when given: the hand-over for a new step."""
        if self.porosity_old is None:
            raise ValueError("advance_porosity: the solver was built with varying_porosity=False")
        self.porosity_old.x.array[:] = self.porosity.x.array
        if values is not None:
            self.porosity.x.array[:] = values

    def output(self, directory, suffix: str = "") -> FluidOutput:
        """A writer of v, p (``fluid<suffix>.bp``) and porosity
        (``porosity<suffix>.bp``) in ``directory``: VTX/ADIOS2 files that
        ParaView opens (a restarted run writes new ones: VTX cannot append)."""
        return FluidOutput(self, directory, suffix)

    def destroy(self) -> None:
        """Free the PETSc objects (matrices, vectors, the linear solver's KSP);
        the solver cannot step afterwards. Called on leaving a ``with`` block."""
        if getattr(self, "_destroyed", False):
            return
        self.linear.destroy()
        self._A_block.destroy()
        self.b.destroy()
        self.step_forms.destroy()
        self._destroyed = True

    def __enter__(self) -> FluidSolver:
        """``with FluidSolver(...) as fluid:`` frees its PETSc objects at the end."""
        return self

    def __exit__(self, *exc) -> None:
        self.destroy()

    # ---------------------------------------------------------- checkpoints
    #: the fields of a checkpoint (those the solver has), and those a restart
    #: may drop (the "lu" solver's initial guess: another solver kind ignores it)
    STATE_FIELDS = ("w", "w_old", "w_prev", "v", "p", "subscale", "porosity", "porosity_old",
                    "drag_coefficient", "pressure_drag", "force_density",
                    "solid_flux", "solid_flux_drag", "solid_flux_pressure")  # fmt: skip
    OPTIONAL_FIELDS = ("w_prev",)

    def geometry_fingerprint(self) -> str:
        """A fingerprint (hex) of the mesh: the node coordinates by input
        index and the cells by their nodes' input indices, the same on every
        rank and for every partition (collective; nothing gathered:
        :func:`~gransuspension.fluid.keyed.mesh_fingerprint`). A restart on
        another mesh with the same counts is refused by it."""
        from gransuspension.fluid.keyed import mesh_fingerprint

        return mesh_fingerprint(self.mesh)

    def state_dict(self) -> dict:
        """The fluid's state between steps, on every rank (collective: the
        fingerprint's reductions): this rank's piece of every field of
        :attr:`STATE_FIELDS` it has (its owned degrees of freedom keyed
        independently of the partition:
        :func:`~gransuspension.fluid.keyed.keyed_function`; nothing gathered),
        the clock, the ``"lu"`` solver's initial-guess step and kept
        factorisation (as the fields it was made of), and the mesh's fingerprint."""
        from gransuspension.fluid.keyed import keyed_function

        fields = {name: keyed_function(getattr(self, name)) for name in self.STATE_FIELDS
                  if getattr(self, name, None) is not None}  # fmt: skip
        kept = self.linear.kept_factorisation()
        factor = None
        if kept is not None:
            dt, ff = kept
            factor = {"dt": dt, "fields": {k: keyed_function(f) for k, f in ff.items()}}
        return {"t": float(self.t), "steps": int(self.steps), "dt": float(self.dt.value), "fields": fields,
                "w_prev_dt": self.linear.w_prev_dt, "factor": factor, "mesh": self.geometry_fingerprint(),
                "time_scheme": self.time_scheme, "time_coefficients": self.time_coefficients}  # fmt: skip

    def check_state_dict(self, state: dict) -> None:
        """ValueError (on every rank) when ``state`` does not fit this solver:
        another mesh (geometry, not only counts), a missing field, another
        ``time_scheme``. Collective."""
        from gransuspension.fluid.keyed import field_misfit

        scheme = state.get("time_scheme", "euler")  # checkpoints before BDF2: implicit Euler
        if scheme != self.time_scheme:
            raise ValueError(f"checkpoint: the fluid ran with time_scheme={scheme!r}, this solver has "
                             f"time_scheme={self.time_scheme!r}: build it with the checkpoint's scheme")  # fmt: skip
        for name, table in state["fields"].items():
            f = getattr(self, name, None)
            if f is None and name in self.OPTIONAL_FIELDS:
                continue
            if f is None:
                raise ValueError(f"the checkpoint holds the fluid field {name!r}, which this fluid solver lacks")
            msg = field_misfit(f, table, name)
            if msg:
                raise ValueError(msg)
        if state.get("mesh") != self.geometry_fingerprint():
            raise ValueError("checkpoint: the fluid mesh has the checkpoint's counts but another geometry (node "
                             "coordinates or cells): the checkpoint does not fit this mesh")  # fmt: skip

    def load_state_dict(self, state: dict) -> None:
        """Put back a :meth:`state_dict` (read from a checkpoint of any number
        of ranks, or this rank's own; collective): each rank takes the
        degrees of freedom it owns of each field, the clock, BDF2's last
        coefficients, and the kept factorisation factorised again from its
        fields (bit for bit on one rank)."""
        from gransuspension.fluid.keyed import load_function

        self.check_state_dict(state)
        for name, table in state["fields"].items():
            f = getattr(self, name)
            if f is None and name in self.OPTIONAL_FIELDS:
                continue
            load_function(f, table, name)
        self.set_clock(state["t"], state["steps"], state["dt"])
        if state.get("time_coefficients") is not None:
            for c, value in zip(self._time_coefficients, state["time_coefficients"]):
                c.value = value
        self.linear.forget()  # the preconditioner is built anew
        self.linear.w_prev_dt = state.get("w_prev_dt")
        saved = state.get("factor")
        if saved is not None and self.factor_fields is not None:
            for name, table in saved["fields"].items():
                load_function(self.factor_fields[name], table, f"factorised {name}")
            self.refactorise(saved["dt"])
