r"""The fluid: volume-averaged Navier-Stokes (VANS) solved by dolfinx + PETSc.

One job: advance the fluid of an unresolved FEM-DEM simulation by one implicit
step (Eq. 20-21 of the reference paper), on a gmsh mesh distributed over MPI. The
forms are in :mod:`gransuspension.forms.vans`; this module owns the mesh, the
boundary conditions, the PETSc objects (created once, reused every step) and the
output. SI units throughout.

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

import dataclasses
import itertools
import math
import time
import typing
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import ufl
from mpi4py import MPI
from petsc4py import PETSc

import dolfinx
import dolfinx.fem.petsc
import dolfinx.io.gmsh
from gransuspension.forms import vans

__all__ = [
    "FluidSolver",
    "FluidStepInfo",
    "Outlet",
    "Slip",
    "VelocityInlet",
    "Wall",
    "read_mesh",
]


# ---------------------------------------------------------------- mesh input


def read_mesh(source, comm: MPI.Comm = MPI.COMM_WORLD, gdim: int | None = None, rank: int = 0):
    """Mesh, cell/facet tags and physical names from gmsh, distributed over ``comm``.

    Args:
        source: a ``.msh`` file path, or the ``gmsh`` module / ``gmsh.model`` holding
            a meshed model on ``rank`` (other ranks may pass anything).
        comm: MPI communicator the mesh is distributed on.
        gdim: geometric dimension (2 or 3); read from the gmsh model when ``None``.
        rank: the rank that reads the mesh.

    Returns:
        ``dolfinx.io.gmsh.MeshData`` (``mesh``, ``cell_tags``, ``facet_tags``,
        ``physical_groups``).
    """
    import gmsh

    is_file = isinstance(source, (str, Path))
    if gdim is None:
        dim = None
        if comm.rank == rank:
            if is_file:
                if not Path(source).exists():
                    dim = f"mesh file {str(source)!r} does not exist"
                else:
                    started = not gmsh.isInitialized()
                    if started:
                        gmsh.initialize()
                    gmsh.option.setNumber("General.Terminal", 0)
                    gmsh.model.add("gs_probe")
                    gmsh.merge(str(source))
                    dim = gmsh.model.getDimension()
                    gmsh.model.remove()
                    if started:
                        gmsh.finalize()
            else:
                dim = gmsh.model.getDimension()
        dim = comm.bcast(dim, root=rank)
        if isinstance(dim, str):
            raise ValueError(dim)
        gdim = dim
    if gdim not in (2, 3):
        raise ValueError(f"gdim={gdim!r}: allowed 2 or 3")
    if is_file:
        return dolfinx.io.gmsh.read_from_msh(str(source), comm, rank, gdim=gdim)
    return dolfinx.io.gmsh.model_to_mesh(gmsh.model, comm, rank, gdim=gdim)


# ------------------------------------------------------- boundary conditions


@dataclasses.dataclass(frozen=True)
class Wall:
    """No slip: v = 0 [m/s] on the boundary."""


@dataclasses.dataclass(frozen=True)
class Slip:
    """Free slip: no flow through the boundary (v . n = 0) and no tangential
    viscous traction (the natural condition of the viscous term).

    On facets normal to a coordinate axis (the walls of a box or of a channel)
    the normal component is set strongly, by rows: where such walls meet a
    :class:`Wall` or :class:`VelocityInlet`, those win, and where walls normal
    to different axes meet (a box's edges and corners), each of those
    components is 0. On other facets (an inclined wall, a polygonal cylinder)
    no normal flow is imposed weakly, by a penalty (``weak_slip`` of
    :func:`gransuspension.forms.vans.vans_step`). MigFlow's
    ``set_wall_boundary`` without a velocity is this condition.
    """


@dataclasses.dataclass(frozen=True)
class VelocityInlet:
    """Prescribed superficial velocity [m/s].

    Args:
        velocity: a constant vector (gdim values) or a callable ``velocity(x, t)``
            taking the points ``x`` [m] as a (3, N) array and the time ``t`` [s],
            returning a (gdim, N) array. Called once per step when callable.
    """

    velocity: Callable | Sequence[float]


@dataclasses.dataclass(frozen=True)
class Outlet:
    """Open boundary with a given pressure (do-nothing: no viscous traction).

    Args:
        pressure: total pressure [Pa] at the reference point ``x_ref`` of the solver;
            along the outlet the pressure is hydrostatic,
            ``pressure + rho g . (x - x_ref)``. 0 gives the natural outlet.
    """

    pressure: float = 0.0


class FluidStepInfo(typing.NamedTuple):
    """What one :meth:`FluidSolver.step` did: time [s] reached, Krylov iterations,
    final residual norm, assembly and solve wall time [s]."""

    time: float
    iterations: int
    residual: float
    assemble_seconds: float
    solve_seconds: float


# ------------------------------------------------------------ PETSc options


def direct_options() -> dict:
    """PETSc options of the direct solver (MUMPS LU): robust, for small problems."""
    return {"ksp_type": "preonly", "pc_type": "lu", "pc_factor_mat_solver_type": "mumps"}


def reused_lu_options(rtol: float = 1e-7, package: str = "petsc") -> dict:
    """PETSc options of the reused-LU solver: GMRES preconditioned by an LU
    factorisation that is kept over steps (:attr:`FluidSolver.refactor_iterations`
    decides when it is redone), relative tolerance ``rtol`` on the
    unpreconditioned residual (right preconditioning: the scaled continuity rows
    make it bound the mass balance, as for :func:`iterative_options`),
    warm-started from the previous step.

    ``package``: ``"petsc"`` (serial; factorises the blocked BAIJ matrix with
    the quotient minimum-degree ordering: on the 2D drop mesh, 20k unknowns,
    83 ms to factor and 1.5 ms per triangular solve, against 200 ms / 2.7 ms
    with nested dissection and 50 ms / 4.6 ms for MUMPS) or ``"mumps"``
    (parallel). A factorisation kept over 40 steps of the drop scene still
    converges in 3-4 iterations: the operator changes slowly from one step to
    the next.
    """
    opts = {
        "ksp_type": "gmres",
        "ksp_pc_side": "right",  # the tolerance on the true residual, as for FGMRES
        "ksp_rtol": rtol,
        "ksp_atol": 1e-30,
        # the reference of rtol and of the divergence test is |b| (a nonzero initial
        # guess): a fluid at rest with small forces has an initial residual far above
        # 1e4 |b| (PETSc's default divtol) that one LU-preconditioned step removes
        "ksp_divtol": 1e30,
        "ksp_max_it": 200,
        "ksp_gmres_restart": 50,
        "ksp_initial_guess_nonzero": True,
        "pc_type": "lu",
        "pc_factor_mat_solver_type": package,
    }
    if package == "petsc":
        opts["pc_factor_mat_ordering_type"] = "qmd"
    return opts


def iterative_options(rtol: float = 1e-7) -> dict:
    """PETSc options of the iterative solver: FGMRES preconditioned by a Schur
    FieldSplit (velocity: block Jacobi ILU(0); pressure: one GAMG cycle on the
    assembled Schur approximation of :func:`gransuspension.forms.vans.schur_approximation`),
    relative tolerance ``rtol`` on the unpreconditioned residual (FGMRES). The
    continuity rows are scaled (``continuity_scale`` of the forms) so that this
    tolerance also bounds the global mass balance: measured ~1e-6 of the inflow
    per step at rtol 1e-7, ~1e-10 at rtol 1e-10 (2D channel, 10-20 iterations).
    """
    return {
        "ksp_type": "fgmres",
        "ksp_rtol": rtol,
        "ksp_atol": 1e-30,
        "ksp_max_it": 500,
        "ksp_gmres_restart": 150,
        "ksp_initial_guess_nonzero": True,  # the previous step: ~30% fewer iterations
        "pc_type": "fieldsplit",
        "pc_fieldsplit_type": "schur",
        "pc_fieldsplit_schur_fact_type": "upper",
        "fieldsplit_u_ksp_type": "preonly",
        "fieldsplit_u_pc_type": "bjacobi",
        "fieldsplit_u_sub_pc_type": "ilu",
        "fieldsplit_p_ksp_type": "preonly",
        "fieldsplit_p_pc_type": "gamg",
        "fieldsplit_p_pc_use_amat": False,
    }


# ---------------------------------------------------------------- validation


def _uniform_velocity(c: np.ndarray) -> Callable:
    """``f(x, t)``: the velocity ``c`` [m/s] at every point of ``x`` (gdim, n), at every time."""
    return lambda x, t: np.tile(c[:, None], (1, x.shape[1]))


def _positive(name: str, value) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}={value!r}: allowed a positive finite number") from None
    if not (math.isfinite(x) and x > 0):
        raise ValueError(f"{name}={value!r}: allowed a positive finite number")
    return x


def _check_porosity(name: str, f: dolfinx.fem.Function) -> None:
    comm = f.function_space.mesh.comm
    a = f.x.array
    lo = comm.allreduce(float(a.min()) if a.size else 1.0, op=MPI.MIN)
    hi = comm.allreduce(float(a.max()) if a.size else 1.0, op=MPI.MAX)
    if not (lo > 0.0 and hi <= 1.0):
        raise ValueError(f"{name}: values in [{lo:g}, {hi:g}]; allowed (0, 1]")


def _check_nonnegative(name: str, f: dolfinx.fem.Function) -> None:
    comm = f.function_space.mesh.comm
    a = f.x.array
    lo = comm.allreduce(float(a.min()) if a.size else 0.0, op=MPI.MIN)
    if not lo >= 0.0:
        raise ValueError(f"{name}: minimum {lo:g}; allowed finite values >= 0 [kg/(m^3 s)]")


# -------------------------------------------------------------------- solver

_instances = itertools.count()
#: compiler flags of the step's kernels: -O3 and the fast-math flags short of
#: -ffinite-math-only (NaN and inf keep their meaning, so the NaN guards still
#: see them). Measured on the drop scene's matrix (13k cells): 12.2 ms with
#: dolfinx's default -O2, 8.5 ms with these; round-off level differences only.
JIT_OPTIONS = {
    "cffi_extra_compile_args": [
        "-O3", "-g0", "-fno-math-errno", "-fno-trapping-math", "-fassociative-math",
        "-fno-signed-zeros", "-freciprocal-math",
    ]
}  # fmt: skip

#: "auto" solver in parallel: MUMPS up to this many vertices, else FGMRES + FieldSplit
#: (measured: 2D channel, 4k vertices: 0.050 s MUMPS vs 0.025 s iterative per step;
#: 3D, 1.3k: 0.076 vs 0.094 s).
AUTO_DIRECT_VERTICES = 2000
#: "auto" solver on one process: the reused LU up to this many vertices (by
#: dimension), else FGMRES + FieldSplit. Measured solve seconds per step, reused
#: LU against FGMRES: 2D drop scene, 6.7k vertices, 0.012 vs 0.039; 2D channel,
#: 14k: 0.043 vs 0.041, 39k: 0.18 vs 0.13, 94k: 0.64 vs 0.37 (the fill of the
#: factors grows faster than the mesh); 3D channel, 1.3k: 0.003 vs 0.010, 18.5k:
#: 0.65 vs 0.30 (and 85 s for the first factorisation).
AUTO_LU_VERTICES = {2: 12_000, 3: 4_000}


class FluidSolver:
    r"""Implicit VANS step (Eq. 20-21) on a gmsh mesh, P1-P1 PSPG/SUPG/LSIC.

    Changeable between steps without recompiling: ``viscosity.value`` [Pa s],
    ``outlet_pressure[name].value`` [Pa], the coefficient Functions, dt (an
    argument of :meth:`step`). Density and gravity are fixed at construction (the
    hydrostatic pressure is precomputed from them).

    Args:
        mesh_data: the output of :func:`read_mesh`.
        density: fluid density rho [kg/m^3] > 0.
        viscosity: dynamic viscosity eta [Pa s] > 0.
        boundaries: ``{physical name: Wall() | Slip() | VelocityInlet(...) | Outlet(...)}``;
            every exterior facet must be in one of them. Without an ``Outlet`` the
            domain is closed: the pressure is pinned at one vertex and shifted so
            that its mean is ``mean_pressure``.
        gravity: g [m/s^2] (gdim values) or ``None`` (no gravity).
        varying_porosity: ``True`` when the porosity changes in time: Eq. 20 gets
            :math:`(\phi^n-\phi^{n-1})/\Delta t` and :attr:`porosity_old` exists.
        interaction: ``True`` to include the fluid-grain terms :math:`F - G v`
            (:attr:`drag_coefficient`, :attr:`force_density`).
        body_force: optional callable ``body_force(x, t, dt)`` of the UFL spatial
            coordinate and the ``Constant`` time [s] of the new step and step [s],
            returning an extra force density [N/m^3] (UFL vector), e.g. a
            manufactured source.
        field_degree: degree of the DG spaces of porosity, G and F (0 or 1).
        mean_pressure: mean total pressure [Pa] of a closed domain.
        pressure_reference: the point x_ref [m] of the hydrostatic reference
            (default: the origin).
        solver: ``"lu"`` (GMRES on an LU factorisation reused over steps,
            :func:`reused_lu_options`), ``"direct"`` (a fresh MUMPS LU every step),
            ``"iterative"`` (FGMRES + Schur FieldSplit) or ``"auto"``: on one
            process ``"lu"`` up to :data:`AUTO_LU_VERTICES` vertices, in parallel
            ``"direct"`` up to :data:`AUTO_DIRECT_VERTICES`, else ``"iterative"``. The
            iterative solver's preconditioner is built for time-dominated steps
            (dt small against h^2/nu and h/|v|, the granular-flow regime); for
            steady-like Stokes steps on large meshes check its iteration counts.
        petsc_options: PETSc options overriding the defaults of the chosen solver
            (:func:`reused_lu_options`, :func:`direct_options`,
            :func:`iterative_options`), without prefix.
        quadrature_degree: quadrature degree of all integrals.
        t0: initial time [s].
        schur_every: the iterative solver's Schur-complement approximation (and
            its GAMG hierarchy) is rebuilt every ``schur_every`` steps and whenever
            dt changes (it only preconditions: the solution does not depend on it).
        mass_source: ``"porosity"`` (Eq. 20: the porosity change of the last
            step) or ``"solid_flux"`` (the mixture's incompressibility with the
            grains' volume flux of the new step, implicit in the new velocity and
            pressure: :mod:`gransuspension.forms.vans`; needs ``interaction`` and
            ``varying_porosity``). The second keeps dense immersed packings stable
            where the first, one step late, lets the pressure and the grains
            oscillate (measured: the 2D immersed channel, porosity 0.1-0.15,
            blows up at t = 0.7 s with the first and runs with the second).
            :attr:`solid_flux`, :attr:`solid_flux_drag` and
            :attr:`solid_flux_pressure` hold its coefficients.
        refactor_iterations: the ``"lu"`` solver factorises again at the next step
            when a solve needed more than this many iterations, and whenever dt
            changes (the factorisation only preconditions: the solution does not
            depend on it). Measured on the drop scene: 1 iteration on a fresh
            factorisation, 3-4 after 40 steps.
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
    ):
        self.mesh = mesh = mesh_data.mesh
        self.facet_tags = mesh_data.facet_tags
        self.comm = comm = mesh.comm
        gdim = self.gdim = mesh.geometry.dim
        rho = _positive("density", density)
        eta = _positive("viscosity", viscosity)
        if field_degree not in (0, 1):
            raise ValueError(f"field_degree={field_degree!r}: allowed 0 or 1")
        if solver not in ("auto", "lu", "direct", "iterative"):
            raise ValueError(f"solver={solver!r}: allowed 'auto', 'lu', 'direct' or 'iterative'")
        if mass_source not in ("porosity", "solid_flux"):
            raise ValueError(f"mass_source={mass_source!r}: allowed 'porosity' or 'solid_flux'")
        if mass_source == "solid_flux" and not (interaction and varying_porosity):
            raise ValueError("mass_source='solid_flux' needs interaction=True and varying_porosity=True")
        if not (int(refactor_iterations) == refactor_iterations and refactor_iterations >= 1):
            raise ValueError(f"refactor_iterations={refactor_iterations!r}: allowed an integer >= 1")
        g = np.zeros(gdim) if gravity is None else np.asarray(gravity, dtype=float)
        if g.shape != (gdim,) or not np.all(np.isfinite(g)):
            raise ValueError(f"gravity={gravity!r}: allowed {gdim} finite values [m/s^2]")
        self._facets = self._boundary_facets(mesh_data, boundaries)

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
        self.gravity = g
        self.t = float(t0)
        x_ref = np.zeros(3) if pressure_reference is None else np.asarray(pressure_reference, float)
        xq = self.Q.tabulate_dof_coordinates()
        self._hydrostatic = rho * ((xq[:, :gdim] - x_ref[:gdim]) @ g)
        self.mean_pressure = float(mean_pressure)

        # forms
        # one facet tagging for the forms' boundary integrals (dolfinx wants a
        # single one): the mesh's, with the slip facets normal to no axis (the
        # weak condition) under a tag of their own
        form_tags, slip_tag = self._weak_slip_tags(boundaries)
        ds = ufl.Measure("ds", domain=mesh, subdomain_data=form_tags)
        outlets, self.outlet_pressure = [], {}
        for name, bc in boundaries.items():
            if isinstance(bc, Outlet):
                pc = const(float(bc.pressure))
                self.outlet_pressure[name] = pc
                tag = mesh_data.physical_groups[name].tag
                outlets.append(vans.Outlet(ds(tag, metadata={"quadrature_degree": quadrature_degree}), pc))
        self.closed = not outlets
        weak_slip = None if slip_tag is None else ds(slip_tag, metadata={"quadrature_degree": quadrature_degree})
        source = None
        if body_force is not None:
            source = body_force(ufl.SpatialCoordinate(mesh), self.time, self.dt)
        ncells = mesh.topology.index_map(mesh.topology.dim).size_global
        volume = comm.allreduce(
            dolfinx.fem.assemble_scalar(dolfinx.fem.form(dolfinx.fem.Constant(mesh, 1.0) * ufl.dx)), op=MPI.SUM
        )
        cell_size = const((volume / ncells) ** (1.0 / gdim))
        self.forms = vans.vans_step(
            W, self.w_old, self.porosity, self.density, self.viscosity, self.dt,
            phi_old=self.porosity_old, drag=self.drag_coefficient, force=self.force_density, source=source,
            pressure_drag=self.pressure_drag, solid_flux=solid_flux,
            outlets=outlets, weak_slip=weak_slip, quadrature_degree=quadrature_degree, pressure_space=self.Q,
            continuity_scale=self.density * cell_size / self.dt,
        )  # fmt: skip
        self._a = dolfinx.fem.form(self.forms.a, jit_options=JIT_OPTIONS)
        self._L = dolfinx.fem.form(self.forms.L, jit_options=JIT_OPTIONS)

        # Dirichlet rows, pressure pin
        self._bc_setup(boundaries, mesh_data, xq)

        # linear algebra, created once
        nverts = mesh.geometry.index_map().size_global
        if solver == "auto":
            if comm.size == 1:
                solver = "lu" if nverts <= AUTO_LU_VERTICES[gdim] else "iterative"
            else:
                solver = "direct" if nverts <= AUTO_DIRECT_VERTICES else "iterative"
        self.solver_kind = solver
        self.refactor_iterations = int(refactor_iterations)
        self._keep_factor = False  # whether the next step may reuse the LU factorisation
        self.w_prev = None  # the "lu" solver's solution before w_old (initial guess)
        self._w_prev_dt = None
        self.factor_fields = None  # the matrix coefficients of the kept factorisation
        self._factor_dt = None  # dt of the factorisation
        # assembled blocked (BAIJ: ~30% cheaper insertion); FieldSplit needs an AIJ copy
        self._A_block = dolfinx.fem.petsc.create_matrix(self._a, kind="baij")
        self._A_block.setOption(PETSc.Mat.Option.KEEP_NONZERO_PATTERN, True)
        self.A = self._A_block
        if solver == "iterative":  # an AIJ copy made by MatConvert, so later converts reuse it
            dolfinx.fem.petsc.assemble_matrix(self._A_block, self._a)  # fills the pattern
            self._A_block.assemble()
            self.A = self._A_block.convert("aij", out=PETSc.Mat())
        self.schur_every = int(schur_every)
        self._schur_state = None
        self.b = dolfinx.fem.petsc.create_vector(W)
        self.x = self.w.x.petsc_vec
        self.ksp = self._make_ksp(solver, petsc_options or {})
        if solver == "lu":
            self.w_prev = dolfinx.fem.Function(W, name="solution_previous")
            self.factor_fields = {
                name: dolfinx.fem.Function(f.function_space, name=f"factorised_{name}")
                for name, f in self._matrix_coefficients().items()
            }

        self._mean_form = dolfinx.fem.form(self.p * ufl.dx)
        self._volume = volume
        self._balance_forms = None
        self._steps = 0
        self._update_views()

    # ---------------------------------------------------------- set-up helpers

    def _boundary_facets(self, mesh_data, boundaries) -> dict:
        """Facet indices per named boundary; check names, kinds and coverage."""
        mesh, ft = mesh_data.mesh, mesh_data.facet_tags
        fdim = mesh.topology.dim - 1
        groups = {n: g for n, g in mesh_data.physical_groups.items() if g.dim == fdim}
        if not isinstance(boundaries, dict) or not boundaries:
            raise ValueError(f"boundaries={boundaries!r}: allowed a dict "
                             "{physical name: Wall() | Slip() | VelocityInlet(...) | Outlet(...)}")
        facets = {}
        for name, bc in boundaries.items():
            if name not in groups:
                raise ValueError(
                    f"boundaries: unknown physical name {name!r}; the mesh's facet groups are {sorted(groups)}"
                )
            if not isinstance(bc, (Wall, Slip, VelocityInlet, Outlet)):
                raise ValueError(f"boundaries[{name!r}]={bc!r}: allowed Wall(), Slip(), VelocityInlet(...) "
                                 "or Outlet(...)")
            if isinstance(bc, Outlet) and not math.isfinite(float(bc.pressure)):
                raise ValueError(f"boundaries[{name!r}].pressure={bc.pressure!r}: allowed a finite number [Pa]")
            facets[name] = ft.find(groups[name].tag)
        mesh.topology.create_connectivity(fdim, fdim + 1)
        exterior = dolfinx.mesh.exterior_facet_indices(mesh.topology)
        covered = np.unique(np.concatenate([f for f in facets.values()] + [np.zeros(0, np.int32)]))
        missing = self.comm.allreduce(int(np.setdiff1d(exterior, covered).size), op=MPI.SUM)
        if missing:
            unused = sorted(set(groups) - set(boundaries))
            raise ValueError(
                f"boundaries: {missing} exterior facets have no condition; "
                f"given {sorted(boundaries)}, facet groups not given: {unused}"
            )
        return facets

    def _bc_setup(self, boundaries, mesh_data, xq) -> None:
        """Owned Dirichlet nodes, their W rows, and the inlet evaluators."""
        gdim, fdim = self.gdim, self.mesh.topology.dim - 1
        n_owned = self.Q.dofmap.index_map.size_local
        inlets, walls, slips = [], [], []
        for name, bc in boundaries.items():
            if isinstance(bc, Outlet):
                continue
            if isinstance(bc, Slip):
                slips.append(self._slip_rows(name, n_owned))
                continue
            nodes = dolfinx.fem.locate_dofs_topological(self.Q, fdim, self._facets[name])
            nodes = nodes[nodes < n_owned]
            (walls if isinstance(bc, Wall) else inlets).append((nodes, bc))
        all_nodes = np.unique(np.concatenate([n for n, _ in inlets + walls] + [np.zeros(0, np.int32)]))
        self._bc_nodes = all_nodes.astype(np.int32)
        self._inlets = []
        for nodes, bc in inlets:
            where = np.searchsorted(all_nodes, nodes)
            vel = bc.velocity
            if not callable(vel):
                c = np.asarray(vel, dtype=float)
                if c.shape != (gdim,):
                    raise ValueError(f"VelocityInlet velocity={vel!r}: allowed {gdim} values [m/s] or a callable")
                vel = _uniform_velocity(c)
            self._inlets.append((where, xq[nodes].T.copy(), vel))
        wall_nodes = np.concatenate([n for n, _ in walls] + [np.zeros(0, np.int32)])
        self._wall_where = np.searchsorted(all_nodes, wall_nodes)
        bs = gdim + 1
        rows = (self._bc_nodes[:, None] * bs + np.arange(gdim)[None, :]).ravel()
        # slip: the normal component only, where no wall or inlet sets them all
        slip_rows = np.unique(np.concatenate(slips + [np.zeros(0, np.int64)]))
        slip_rows = slip_rows[~np.isin(slip_rows // bs, all_nodes)]
        rows = np.concatenate([rows, slip_rows.astype(rows.dtype)])
        # pressure pin of a closed domain: the vertex with the smallest (x, y, z)
        self._pin = None
        if self.closed:
            key = xq[:n_owned, 0] + 1e-3 * xq[:n_owned, 1] + 1e-6 * xq[:n_owned, 2]
            local = (float(key.min()), self.comm.rank) if n_owned else (np.inf, self.comm.rank)
            best = self.comm.allreduce(local, op=MPI.MINLOC)
            if best[1] == self.comm.rank:
                self._pin = int(np.argmin(key))
                rows = np.append(rows, self._pin * bs + gdim)
        self._bc_rows = rows.astype(np.int32)
        self._bc_values = np.zeros(rows.size)

    def _slip_axes(self, name: str) -> np.ndarray:
        """(facets, gdim) bool: the coordinate axis each facet of the named
        boundary is normal to (its vertices share that coordinate); a row of
        no True is a facet normal to no axis. Computed once per boundary (the
        weak-slip tags and the strong rows both use it)."""
        cache = self.__dict__.setdefault("_slip_axes_cache", {})
        if name in cache:
            return cache[name]
        mesh, fdim, gdim = self.mesh, self.mesh.topology.dim - 1, self.gdim
        x = mesh.geometry.x[dolfinx.mesh.entities_to_geometry(mesh, fdim, self._facets[name])][..., :gdim]
        flat = np.zeros((0, gdim), dtype=bool)
        if x.size:
            spread = np.ptp(x, axis=1)  # (facets, gdim): extent of each facet per axis
            scale = np.maximum(spread.max(axis=1, keepdims=True), np.abs(x).max(axis=(1, 2))[:, None])
            flat = spread <= 1e-9 * scale
            flat[flat.sum(axis=1) != 1] = False
        cache[name] = flat
        return flat

    def _slip_rows(self, name: str, n_owned: int) -> np.ndarray:
        """Rows (blocked local index node*(gdim+1) + axis) of the normal velocity
        component on the axis-normal facets of the named slip boundary."""
        fdim, gdim = self.mesh.topology.dim - 1, self.gdim
        flat, facets = self._slip_axes(name), self._facets[name]
        rows = [np.zeros(0, np.int64)]
        for axis in range(gdim):
            nodes = dolfinx.fem.locate_dofs_topological(self.Q, fdim, facets[flat[:, axis]])
            rows.append(nodes[nodes < n_owned].astype(np.int64) * (gdim + 1) + axis)
        return np.unique(np.concatenate(rows))

    def _weak_slip_tags(self, boundaries):
        """(facet tags, tag): the mesh's facet tags with the slip facets normal
        to no axis (the weak, penalty condition of
        :func:`gransuspension.forms.vans.vans_step`) moved to a new tag; the
        tag is None (and the tags the mesh's) when there are none on any rank."""
        ft, fdim = self.facet_tags, self.mesh.topology.dim - 1
        oblique = [self._facets[n][~self._slip_axes(n).any(axis=1)] for n, bc in boundaries.items()
                   if isinstance(bc, Slip)]  # fmt: skip
        oblique = np.unique(np.concatenate(oblique + [np.zeros(0, np.int32)])).astype(np.int32)
        if not self.comm.allreduce(int(oblique.size), op=MPI.SUM):
            return ft, None
        tag = self.comm.allreduce(int(ft.values.max()) if ft.values.size else 0, op=MPI.MAX) + 1
        values = ft.values.copy()
        values[np.isin(ft.indices, oblique)] = tag
        return dolfinx.mesh.meshtags(self.mesh, fdim, ft.indices, values), tag

    def _make_ksp(self, solver: str, user: dict) -> PETSc.KSP:
        """KSP with the default options of ``solver`` overridden by ``user``."""
        prefix = f"gs_fluid_{next(_instances)}_"
        opts = PETSc.Options()
        defaults = {
            "direct": direct_options,
            "iterative": iterative_options,
            "lu": lambda: reused_lu_options(package="petsc" if self.comm.size == 1 else "mumps"),
        }[solver]()
        for k, v in {**defaults, **user}.items():
            opts[prefix + k] = v
        ksp = PETSc.KSP().create(self.comm)
        ksp.setOptionsPrefix(prefix)
        ksp.setOperators(self.A)
        self.Sp = None
        if opts.getString(prefix + "pc_type", "") == "fieldsplit":
            bs = self.gdim + 1
            imap = self.W.dofmap.index_map
            owned = imap.local_range[0] * bs + np.arange(imap.size_local * bs, dtype=np.int32)
            is_u = PETSc.IS().createGeneral(owned[owned % bs != self.gdim], comm=self.comm)
            is_p = PETSc.IS().createGeneral(owned[owned % bs == self.gdim], comm=self.comm)
            pc = ksp.getPC()
            pc.setType("fieldsplit")
            pc.setFieldSplitIS(("u", is_u), ("p", is_p))
            self._a_schur = dolfinx.fem.form(self.forms.a_schur, jit_options=JIT_OPTIONS)
            self.Sp = dolfinx.fem.petsc.create_matrix(self._a_schur)
            self.Sp.setOption(PETSc.Mat.Option.KEEP_NONZERO_PATTERN, True)
            ksp.setFromOptions()
            if "pc_fieldsplit_schur_precondition" not in user:  # else the user's choice
                pc.setFieldSplitSchurPreType(PETSc.PC.FieldSplitSchurPreType.USER, self.Sp)
        else:
            ksp.setFromOptions()
        self._opts_prefix = prefix
        self._opts_keys = [prefix + k for k in {**defaults, **user}]
        return ksp

    @property
    def steps(self) -> int:
        """Number of steps taken (:meth:`step` calls that succeeded, over a restart too)."""
        return self._steps

    def max_inlet_speed(self, t: float) -> float:
        """Largest speed [m/s] the velocity inlets prescribe at time ``t`` [s],
        over all ranks (collective); 0 without inlets."""
        local = 0.0
        for _, x, vel in self._inlets:
            if x.shape[1]:
                vals = np.asarray(vel(x, t), dtype=float).reshape(self.gdim, -1)
                local = max(local, float(np.sqrt((vals**2).sum(axis=0)).max()))
        return float(self.comm.allreduce(local, op=MPI.MAX))

    def clear_options(self) -> None:
        """Remove this solver's entries from the global PETSc options database
        (after the first solve has read them all, or on destroy; a solver set
        up again, as after a restart, calls it after its first solve)."""
        opts = PETSc.Options()
        for k in self._opts_keys:
            if opts.hasName(k):
                opts.delValue(k)
        self._opts_keys = []

    # ------------------------------------------------------------------ step

    def step(self, dt: float) -> FluidStepInfo:
        """Advance the fluid by ``dt`` [s] > 0: assemble, solve, update v and p.

        The coupling writes :attr:`porosity` (and :attr:`porosity_old`,
        :attr:`drag_coefficient`, :attr:`force_density` when enabled) before.
        Raises ValueError on a bad dt or porosity (before assembly) and
        RuntimeError when the linear solver does not converge.
        """
        dt = _positive("dt", dt)
        _check_porosity("porosity", self.porosity)
        if self.porosity_old is not None:
            _check_porosity("porosity_old", self.porosity_old)
        if self.drag_coefficient is not None:
            _check_nonnegative("drag_coefficient", self.drag_coefficient)
        self.dt.value = dt
        t_new = self.t + dt
        self.time.value = t_new
        self.w_old.x.array[:] = self.w.x.array
        if self.w_prev is not None:  # initial guess: linear extrapolation in time
            if self._w_prev_dt == dt:
                self.w.x.array[:] = 2.0 * self.w_old.x.array - self.w_prev.x.array
            self.w_prev.x.array[:] = self.w_old.x.array
            self._w_prev_dt = dt

        tic = time.perf_counter()
        self._assemble(t_new)
        toc = time.perf_counter()
        reason, its, res = self._solve(dt)
        self.w.x.scatter_forward()
        finite = self.comm.allreduce(bool(np.all(np.isfinite(self.w.x.array))), op=MPI.LAND)
        if reason < 0 or not finite:
            names = {v: k for k, v in vars(PETSc.KSP.ConvergedReason).items() if isinstance(v, int)}
            raise RuntimeError(
                f"fluid linear solve failed at t={t_new:g} s (dt={dt:g} s): KSP reason "
                f"{names.get(reason, reason)} after {its} iterations, residual {res:.3e}, "
                f"finite solution: {finite}. Check the time step, the boundary conditions, "
                f"or change the PETSc options (prefix {self._opts_prefix!r})."
            )
        self.t = t_new
        if self._steps == 0:
            self.clear_options()
        self._steps += 1
        self._update_views()
        return FluidStepInfo(t_new, its, res, toc - tic, time.perf_counter() - toc)

    def _solve(self, dt: float) -> tuple[int, int, float]:
        """Solve A x = b; (KSP reason, iterations, residual norm). The ``"lu"``
        solver keeps its factorisation while solves take at most
        :attr:`refactor_iterations` iterations and dt is unchanged; a solve
        that fails on a kept factorisation is redone on a fresh one."""
        ksp = self.ksp
        if self.solver_kind != "lu":
            ksp.solve(self.b, self.x)
            return ksp.getConvergedReason(), ksp.getIterationNumber(), ksp.getResidualNorm()
        fresh = not self._keep_factor or self._factor_dt != dt
        x0 = None if fresh else self.x.copy()
        ksp.getPC().setReusePreconditioner(not fresh)
        ksp.solve(self.b, self.x)
        reason, its = ksp.getConvergedReason(), ksp.getIterationNumber()
        if reason <= 0 and not fresh:  # the kept factorisation failed: a fresh one
            fresh = True
            x0.copy(self.x)
            ksp.getPC().setReusePreconditioner(False)
            ksp.solve(self.b, self.x)
            reason, its = ksp.getConvergedReason(), ksp.getIterationNumber()
        if fresh:  # what the new factorisation was made of (for a restart)
            for name, f in self._matrix_coefficients().items():
                self.factor_fields[name].x.array[:] = f.x.array
            self._factor_dt = dt
        self._keep_factor = 0 < reason and its <= self.refactor_iterations
        if x0 is not None:
            x0.destroy()
        return reason, its, ksp.getResidualNorm()

    def _matrix_coefficients(self) -> dict:
        """The fields the step matrix depends on (besides dt and the constants)."""
        fields = {"w_old": self.w_old, "porosity": self.porosity,
                  "drag_coefficient": self.drag_coefficient, "pressure_drag": self.pressure_drag,
                  "solid_flux_drag": self.solid_flux_drag, "solid_flux_pressure": self.solid_flux_pressure}  # fmt: skip
        return {k: f for k, f in fields.items() if f is not None}

    def refactorise(self, dt: float) -> None:
        """Rebuild the ``"lu"`` solver's kept factorisation from
        :attr:`factor_fields` and ``dt`` [s] (a restart: the run then goes on as
        if never stopped). The current fields are left as they are."""
        if self.solver_kind != "lu":
            return
        current = {k: f.x.array.copy() for k, f in self._matrix_coefficients().items()}
        dt_now = float(self.dt.value)
        for k, f in self._matrix_coefficients().items():
            f.x.array[:] = self.factor_fields[k].x.array
        self.dt.value = dt
        try:
            self._assemble_matrix()
            self.ksp.getPC().setReusePreconditioner(False)
            self.ksp.setUp()
            self._factor_dt, self._keep_factor = dt, True
        finally:
            for k, f in self._matrix_coefficients().items():
                f.x.array[:] = current[k]
            self.dt.value = dt_now

    def _assemble_matrix(self) -> None:
        """The step matrix with its Dirichlet rows (and its AIJ copy)."""
        A = self._A_block
        A.zeroEntries()
        dolfinx.fem.petsc.assemble_matrix(A, self._a)
        A.assemble()
        A.zeroRowsLocal(self._bc_rows, diag=1.0)
        if self.A is not A:
            A.convert("aij", out=self.A)

    def _assemble(self, t: float) -> None:
        """Matrix and right-hand side without BCs, then Dirichlet rows by hand
        (faster than lifting: no second pass of the matrix kernel)."""
        b = self.b
        self._assemble_matrix()
        if self.Sp is not None:
            state = (float(self.dt.value), self._steps // max(self.schur_every, 1))
            if state != self._schur_state:
                self._schur_state = state
                self.Sp.zeroEntries()
                dolfinx.fem.petsc.assemble_matrix(self.Sp, self._a_schur)
                self.Sp.assemble()
                if self._pin is not None:
                    self.Sp.zeroRowsLocal(np.array([self._pin], np.int32), diag=1.0)
        with b.localForm() as bl:
            bl.set(0.0)
        dolfinx.fem.petsc.assemble_vector(b, self._L)
        b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        vals = self._dirichlet_values(t)
        barr, xarr = b.array_w, self.x.array_w
        barr[self._bc_rows] = vals
        xarr[self._bc_rows] = vals

    def _dirichlet_values(self, t: float) -> np.ndarray:
        """Values of the Dirichlet rows at time ``t`` (walls win at shared nodes)."""
        gdim = self.gdim
        vals = np.zeros((self._bc_nodes.size, gdim))
        for where, x, vel in self._inlets:
            vals[where] = np.asarray(vel(x, t), dtype=float).reshape(gdim, -1).T
        vals[self._wall_where] = 0.0
        out = self._bc_values
        out[: vals.size] = vals.ravel()
        return out

    def _update_views(self) -> None:
        """v and total p from the blocked solution (pressure shifted when closed)."""
        bs = self.gdim + 1
        arr = self.w.x.array.reshape(-1, bs)
        self.v.x.array.reshape(-1, self.gdim)[:] = arr[:, : self.gdim]
        self.p.x.array[:] = arr[:, self.gdim] + self._hydrostatic
        if self.closed:
            mean = self.comm.allreduce(dolfinx.fem.assemble_scalar(self._mean_form), op=MPI.SUM)
            shift = self.mean_pressure - mean / self._volume
            self.p.x.array[:] += shift
            arr[:, self.gdim] += shift

    # ------------------------------------------------------------ diagnostics

    @property
    def pressure_dynamic(self) -> np.ndarray:
        """Dynamic pressure p - rho g.(x - x_ref) [Pa] at the P1 nodes (local, with ghosts)."""
        return self.p.x.array - self._hydrostatic

    def mass_balance(self) -> tuple[float, float]:
        """Global mass balance of the last step: (integral of (phi^n - phi^{n-1})/dt
        [m^3/s], boundary flux of v [m^3/s]); their sum vanishes to solver
        tolerance with ``mass_source="porosity"``. With ``"solid_flux"`` the flux
        is that of the grains' volume flux instead (0 in a closed domain) and the
        sum is what the porosity change and the grains' flux differ by."""
        if self._balance_forms is None:
            n = ufl.FacetNormal(self.mesh)
            src = 0 if self.porosity_old is None else (self.porosity - self.porosity_old) / self.dt
            self._balance_forms = (
                dolfinx.fem.form(src * ufl.dx(domain=self.mesh)) if self.porosity_old is not None else None,
                dolfinx.fem.form(ufl.dot(self.v, n) * ufl.ds),
            )
        fs, fb = self._balance_forms
        s = 0.0 if fs is None else dolfinx.fem.assemble_scalar(fs)
        return (
            self.comm.allreduce(s, op=MPI.SUM),
            self.comm.allreduce(dolfinx.fem.assemble_scalar(fb), op=MPI.SUM),
        )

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
        """Free the PETSc objects."""
        self.clear_options()
        for obj in {id(o): o for o in (self.ksp, self.A, self._A_block, self.b, self.Sp)}.values():
            if obj is not None:
                obj.destroy()


class FluidOutput:
    """VTX output of a :class:`FluidSolver` (call :meth:`write` each output time)."""

    def __init__(self, solver: FluidSolver, directory, suffix: str = ""):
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
        for wr in self._writers:
            wr.close()
