"""Linear solvers of the fluid step, as objects chosen by name.

Each strategy owns its PETSc objects and what it keeps between steps; the
:class:`~gransuspension.fluid.FluidSolver` assembles and calls, in order,
:meth:`~LinearSolver.setup` (once), then every step
:meth:`~LinearSolver.initial_guess`, :meth:`~LinearSolver.update_operator`
(after each matrix assembly), :meth:`~LinearSolver.prepare` and
:meth:`~LinearSolver.solve`; :meth:`~LinearSolver.refactor` rebuilds a kept
factorisation (a restart) and :meth:`~LinearSolver.destroy` frees everything.

- ``"direct"`` (:class:`DirectSolver`): a fresh MUMPS LU every step (in
  parallel of the matrix gathered on each rank: reproducible bit for bit);
- ``"lu"`` (:class:`ReusedLUSolver`): GMRES on an LU factorisation kept over
  steps, with a linear extrapolation in time as initial guess;
- ``"iterative"`` (:class:`IterativeSolver`): FGMRES + Schur FieldSplit on an
  AIJ copy of the matrix, the Schur approximation rebuilt every
  ``schur_every`` steps.

:func:`make_linear_solver` picks one by name (``"auto"`` by the mesh size and
the number of processes).
"""

from __future__ import annotations

import itertools

import numpy as np
from petsc4py import PETSc

import dolfinx
import dolfinx.fem.petsc

from gransuspension.validation import invalid

__all__ = [
    "AUTO_DIRECT_VERTICES",
    "AUTO_LU_VERTICES",
    "LINEAR_SOLVERS",
    "DirectSolver",
    "IterativeSolver",
    "LinearSolver",
    "ReusedLUSolver",
    "direct_options",
    "iterative_options",
    "make_linear_solver",
    "redundant_lu_options",
    "reused_lu_options",
]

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

_instances = itertools.count()

#: the floor of the Krylov stopping test, relative to the right-hand side |b|
#: (round-off: the step's change can be smaller than what the residual can reach)
ROUNDOFF_RTOL = 1e-12


# ------------------------------------------------------------ PETSc options


def redundant_lu_options(package: str) -> dict:
    """The preconditioner options of an LU factorisation reproducible bit for bit
    in parallel: PETSc's ``redundant`` PC gathers the whole matrix on each rank,
    where the sequential ``package`` (``"mumps"`` or ``"petsc"``) factorises it.

    MUMPS's parallel factorisation is not reproducible: its fronts add the
    contributions of the other rank's subtrees in the order the messages arrive.
    The same assembled system (the immersed box of tests/mpi/restart_parallel.py,
    bit for bit the same matrix and right-hand side), factorised and solved 20
    times afresh on 2 ranks, gave 2, 6 and 8 different solutions at 117, 1.9k and
    7k vertices, up to 2.5e-14 apart; so two identical runs drifted apart and a
    restart could not be bit for bit. Gathered, each rank factorises the same
    matrix sequentially: 1 solution in 20. Its cost, the linear solves of the
    box's 16 steps against MUMPS's parallel LU, 2 ranks: 0.65, 1.2 and 1.7 times
    (``"direct"``), 0.53, 1.2 and 1.4 times (``"lu"``) at those sizes
    (benchmarks/results/parallel_lu.json); SuperLU_DIST, also reproducible,
    took 2 times (its fresh LU and solve at 1.9k vertices).
    """
    return {
        "pc_type": "redundant",
        "redundant_ksp_type": "preonly",
        "redundant_pc_type": "lu",
        "redundant_pc_factor_mat_solver_type": package,
    }


def direct_options(parallel: bool = False) -> dict:
    """PETSc options of the direct solver (a fresh LU every step by MUMPS):
    robust, for small problems. ``parallel``: the gathered sequential LU of
    :func:`redundant_lu_options`, reproducible bit for bit (pass ``pc_type``
    ``lu`` and ``pc_factor_mat_solver_type`` ``mumps`` in the solver's options for
    MUMPS's parallel factorisation: faster on large meshes, not reproducible)."""
    if parallel:
        return {"ksp_type": "preonly", **redundant_lu_options("mumps")}
    return {"ksp_type": "preonly", "pc_type": "lu", "pc_factor_mat_solver_type": "mumps"}


def reused_lu_options(rtol: float = 1e-7, package: str = "petsc", parallel: bool = False) -> dict:
    """PETSc options of the reused-LU solver: GMRES preconditioned by an LU
    factorisation that is kept over steps (:attr:`FluidSolver.refactor_iterations`
    decides when it is redone), relative tolerance ``rtol`` on the
    unpreconditioned residual (right preconditioning: the scaled continuity rows
    make it bound the mass balance, as for :func:`iterative_options`),
    warm-started from the previous step.

    ``package``: ``"petsc"`` (serial; factorises the blocked BAIJ matrix with
    the quotient minimum-degree ordering: on the 2D drop mesh, 20k unknowns,
    83 ms to factor and 1.5 ms per triangular solve, against 200 ms / 2.7 ms
    with nested dissection and 50 ms / 4.6 ms for MUMPS) or ``"mumps"``.
    ``parallel``: the factorisation gathered on each rank
    (:func:`redundant_lu_options`, reproducible bit for bit) by ``package``.
    A factorisation kept over 40 steps of the drop scene still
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
        # modified Gram-Schmidt: the classical one's multi-vector dot products
        # round differently with the work vectors' memory layout, so a restarted
        # run (same operator, right-hand side, guess and factors, checked) drifted
        # from the uninterrupted one by 1 ulp a solve; with it, bit for bit. At
        # 3-5 iterations a solve the extra dots cost nothing measurable
        "ksp_gmres_modifiedgramschmidt": "",
        "ksp_initial_guess_nonzero": True,
    }
    if parallel:
        opts.update(redundant_lu_options(package))
        prefix = "redundant_"
    else:
        opts.update({"pc_type": "lu", "pc_factor_mat_solver_type": package})
        prefix = ""
    if package == "petsc":
        opts[prefix + "pc_factor_mat_ordering_type"] = "qmd"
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


# ------------------------------------------------------------ strategies


class LinearSolver:
    """One KSP on the step matrix of a fluid solver; the base of the strategies.

    Parameters
    ----------
    fluid
        The :class:`~gransuspension.fluid.FluidSolver` it solves for (its
        communicator, spaces, forms, boundary conditions, coefficients, ``dt``).
    options
        PETSc options overriding :meth:`default_options`, without prefix. With
        ``pc_type`` ``fieldsplit`` the velocity and pressure splits are set and
        the Schur approximation assembled (:meth:`prepare`).

    Attributes
    ----------
    name : str
        The name it is chosen by (:data:`LINEAR_SOLVERS`).
    ksp, A, Sp
        The KSP, its operator (the assembled matrix or a copy) and the Schur
        approximation matrix (None without a fieldsplit), after :meth:`setup`.
    prefix : str
        Its PETSc options prefix (unique per solver).
    w_prev, w_prev_dt, factor_fields
        What :class:`ReusedLUSolver` keeps between steps (None here).
    """

    name = ""

    def __init__(self, fluid, options: dict | None = None):
        self.fluid = fluid
        self.user = dict(options or {})
        self.ksp = self.A = self.Sp = None
        self.prefix = ""
        self.w_prev = self.w_prev_dt = self.factor_fields = None
        self._keys: list[str] = []
        self._schur_state = None
        self.change_rtol = None
        self._tolerance = 0.0

    def default_options(self) -> dict:
        """The PETSc options of this strategy (without prefix)."""
        raise NotImplementedError

    def operator(self, A_block: PETSc.Mat) -> PETSc.Mat:
        """The matrix the KSP works on, made from the assembled blocked one."""
        return A_block

    def setup(self, A_block: PETSc.Mat) -> None:
        """Create the KSP on :meth:`operator` with the default options overridden
        by the user's (written to the global options database under
        :attr:`prefix` until :meth:`clear_options`), and the fieldsplit when asked."""
        fl = self.fluid
        self.A = self.operator(A_block)
        prefix = f"gs_fluid_{next(_instances)}_"
        opts = PETSc.Options()
        merged = {**self.default_options(), **self.user}
        for k, v in merged.items():
            opts[prefix + k] = v
        ksp = PETSc.KSP().create(fl.comm)
        ksp.setOptionsPrefix(prefix)
        ksp.setOperators(self.A)
        if opts.getString(prefix + "pc_type", "") == "fieldsplit":
            bs = fl.gdim + 1
            imap = fl.W.dofmap.index_map
            owned = imap.local_range[0] * bs + np.arange(imap.size_local * bs, dtype=np.int32)
            is_u = PETSc.IS().createGeneral(owned[owned % bs != fl.gdim], comm=fl.comm)
            is_p = PETSc.IS().createGeneral(owned[owned % bs == fl.gdim], comm=fl.comm)
            pc = ksp.getPC()
            pc.setType("fieldsplit")
            pc.setFieldSplitIS(("u", is_u), ("p", is_p))
            self._a_schur = fl.compile(fl.forms.a_schur)
            self.Sp = dolfinx.fem.petsc.create_matrix(self._a_schur)
            self.Sp.setOption(PETSc.Mat.Option.KEEP_NONZERO_PATTERN, True)
            ksp.setFromOptions()
            if "pc_fieldsplit_schur_precondition" not in self.user:  # else the user's choice
                pc.setFieldSplitSchurPreType(PETSc.PC.FieldSplitSchurPreType.USER, self.Sp)
        else:
            ksp.setFromOptions()
        self.ksp = ksp
        self.prefix = prefix
        self._keys = [prefix + k for k in merged]
        # the tolerance on the step's change (set_tolerance); none for a direct solve
        self.change_rtol = None if ksp.getType() == "preonly" else ksp.getTolerances()[0]
        if self.change_rtol is not None:
            ksp.setConvergenceTest(self._converged)

    def update_operator(self, A_block: PETSc.Mat) -> None:
        """After each assembly of the blocked matrix: refresh a copy of it."""
        if self.A is not A_block:
            A_block.convert("aij", out=self.A)

    def prepare(self, dt: float) -> None:
        """Before a solve at step ``dt`` [s]: the Schur approximation (with a
        fieldsplit), rebuilt every ``schur_every`` steps and when dt changes
        (it only preconditions: the solution does not depend on it)."""
        if self.Sp is None:
            return
        fl = self.fluid
        state = (float(fl.dt.value), fl.steps // max(fl.schur_every, 1))
        if state != self._schur_state:
            self._schur_state = state
            self.Sp.zeroEntries()
            dolfinx.fem.petsc.assemble_matrix(self.Sp, self._a_schur)
            self.Sp.assemble()
            if fl.closed:  # MatZeroRows is collective: every rank, the pin's or none
                pin = [] if fl.bcs.pin is None else [fl.bcs.pin]
                self.Sp.zeroRowsLocal(np.array(pin, np.int32), diag=1.0)

    def initial_guess(self, dt: float) -> None:
        """Set the fluid's solution, holding the previous step's, to the initial
        guess of a step ``dt`` [s]: kept as it is here."""

    def solve(self, b: PETSc.Vec, x: PETSc.Vec, dt: float) -> tuple[int, int, float]:
        """Solve A x = b (``x`` holds the initial guess); (KSP reason,
        iterations, residual norm)."""
        self.set_tolerance(b)
        self.ksp.solve(b, x)
        return self.ksp.getConvergedReason(), self.ksp.getIterationNumber(), self.ksp.getResidualNorm()

    def set_tolerance(self, b: PETSc.Vec) -> None:
        """The step's stopping test, relative to the change it solves for: the
        residual norm must fall below ``ksp_rtol`` times that of the previous
        step's solution in this step's system, :math:`|b - A w^n|` (the size
        of the step's change), or below :data:`ROUNDOFF_RTOL` |b|.

        PETSc's own test (relative to |b| with a nonzero initial guess) lets a
        good initial guess pass with no iteration at all: the extrapolated guess
        of the reused LU met rtol 1e-7 with zero iterations and a steady state
        was never reached (the velocity change per step stalled at 1e-5 of the
        velocity, DFG 2D-1)."""
        if self.change_rtol is None:
            return
        A = self.A
        r = b.duplicate()
        A.mult(self.fluid.w_old.x.petsc_vec, r)
        r.aypx(-1.0, b)
        change = r.norm()
        r.destroy()
        self._tolerance = max(self.change_rtol * change, ROUNDOFF_RTOL * b.norm())

    def _converged(self, ksp, its, rnorm):
        """The KSP's stopping test (:meth:`set_tolerance`), with at least one
        iteration: an initial guess that meets the tolerance is still improved
        (accepted as it is, the reused LU's extrapolated guess made a steady
        state drift by a constant 3e-10 of the velocity per step, DFG 2D-1)."""
        reason = PETSc.KSP.ConvergedReason
        if not np.isfinite(rnorm):
            return reason.DIVERGED_NANORINF
        if rnorm <= self._tolerance and (its >= 1 or rnorm == 0.0):
            return reason.CONVERGED_ATOL
        if its >= ksp.getTolerances()[3]:
            return reason.DIVERGED_MAX_IT
        return reason.ITERATING

    def refactor(self, dt: float) -> None:
        """Rebuild a kept factorisation from :attr:`factor_fields` and ``dt``
        (a restart): nothing is kept here."""

    def kept_factorisation(self) -> tuple[float, dict] | None:
        """``(dt, fields)`` the kept factorisation was made of, None when none is kept."""
        return None

    def forget(self) -> None:
        """Drop what the preconditioner was built from (a restart): the next
        solve builds it anew."""
        self._schur_state = None

    def clear_options(self) -> None:
        """Remove this solver's entries from the global PETSc options database
        (after the first solve has read them all, or on destroy)."""
        opts = PETSc.Options()
        for k in self._keys:
            if opts.hasName(k):
                opts.delValue(k)
        self._keys = []

    def destroy(self) -> None:
        """Clear the options, free the KSP, the operator copy and the Schur matrix
        (not the blocked matrix: the fluid solver's)."""
        self.clear_options()
        for obj in (self.ksp, self.Sp):
            if obj is not None:
                obj.destroy()


class DirectSolver(LinearSolver):
    """A fresh MUMPS LU factorisation every step (:func:`direct_options`)."""

    name = "direct"

    def default_options(self) -> dict:
        return direct_options(parallel=self.fluid.comm.size > 1)


class IterativeSolver(LinearSolver):
    """FGMRES + Schur FieldSplit (:func:`iterative_options`) on an AIJ copy of
    the blocked matrix (FieldSplit needs AIJ)."""

    name = "iterative"

    def default_options(self) -> dict:
        return iterative_options()

    def operator(self, A_block: PETSc.Mat) -> PETSc.Mat:
        # an AIJ copy made by MatConvert, so that later converts reuse it
        dolfinx.fem.petsc.assemble_matrix(A_block, self.fluid.matrix_form)  # fills the pattern
        A_block.assemble()
        return A_block.convert("aij", out=PETSc.Mat())

    def destroy(self) -> None:
        super().destroy()
        self.A.destroy()


class ReusedLUSolver(LinearSolver):
    """GMRES on an LU factorisation kept over steps (:func:`reused_lu_options`,
    PETSc's LU on one process; in parallel MUMPS on the matrix gathered on each
    rank, :func:`redundant_lu_options`).

    The factorisation is kept while solves take at most the fluid's
    ``refactor_iterations`` iterations and dt is unchanged; a solve that fails
    on a kept factorisation is redone on a fresh one. The initial guess is the
    linear extrapolation in time of the last two solutions (same dt).
    """

    name = "lu"

    def __init__(self, fluid, options: dict | None = None):
        super().__init__(fluid, options)
        self.keep_factor = False  # whether the next step may reuse the factorisation
        self.factor_dt = None  # dt of the factorisation

    def default_options(self) -> dict:
        parallel = self.fluid.comm.size > 1
        return reused_lu_options(package="mumps" if parallel else "petsc", parallel=parallel)

    def setup(self, A_block: PETSc.Mat) -> None:
        super().setup(A_block)
        fl = self.fluid
        self.w_prev = dolfinx.fem.Function(fl.W, name="solution_previous")
        # the matrix coefficients of the kept factorisation
        self.factor_fields = {
            name: dolfinx.fem.Function(f.function_space, name=f"factorised_{name}")
            for name, f in fl.matrix_coefficients().items()
        }

    def initial_guess(self, dt: float) -> None:
        fl = self.fluid
        if self.w_prev_dt == dt:
            fl.w.x.array[:] = 2.0 * fl.w_old.x.array - self.w_prev.x.array
        self.w_prev.x.array[:] = fl.w_old.x.array
        self.w_prev_dt = dt

    def solve(self, b: PETSc.Vec, x: PETSc.Vec, dt: float) -> tuple[int, int, float]:
        ksp = self.ksp
        fresh = not self.keep_factor or self.factor_dt != dt
        x0 = None if fresh else x.copy()
        ksp.getPC().setReusePreconditioner(not fresh)
        self.set_tolerance(b)
        ksp.solve(b, x)
        reason, its = ksp.getConvergedReason(), ksp.getIterationNumber()
        if reason <= 0 and not fresh:  # the kept factorisation failed: a fresh one
            fresh = True
            x0.copy(x)
            ksp.getPC().setReusePreconditioner(False)
            ksp.solve(b, x)
            reason, its = ksp.getConvergedReason(), ksp.getIterationNumber()
        if fresh:  # what the new factorisation was made of (for a restart)
            for name, f in self.fluid.matrix_coefficients().items():
                self.factor_fields[name].x.array[:] = f.x.array
            self.factor_dt = dt
        self.keep_factor = 0 < reason and its <= self.fluid.refactor_iterations
        if x0 is not None:
            x0.destroy()
        return reason, its, ksp.getResidualNorm()

    def refactor(self, dt: float) -> None:
        """Factorise the matrix of :attr:`factor_fields` at ``dt`` [s] and keep
        it; the fluid's current fields and dt are left as they are."""
        fl = self.fluid
        coefficients = fl.matrix_coefficients()
        current = {k: f.x.array.copy() for k, f in coefficients.items()}
        dt_now = float(fl.dt.value)
        for k, f in coefficients.items():
            f.x.array[:] = self.factor_fields[k].x.array
        fl.dt.value = dt
        try:
            fl.assemble_matrix()
            self.ksp.getPC().setReusePreconditioner(False)
            self.ksp.setUp()
            self.factor_dt, self.keep_factor = dt, True
        finally:
            for k, f in coefficients.items():
                f.x.array[:] = current[k]
            fl.dt.value = dt_now

    def kept_factorisation(self) -> tuple[float, dict] | None:
        if not self.keep_factor:
            return None
        return float(self.factor_dt), self.factor_fields

    def forget(self) -> None:
        super().forget()
        self.keep_factor = False


#: the strategies by name
LINEAR_SOLVERS: dict[str, type[LinearSolver]] = {
    cls.name: cls for cls in (ReusedLUSolver, DirectSolver, IterativeSolver)
}


def make_linear_solver(name: str, fluid, options: dict | None = None) -> LinearSolver:
    """The strategy called ``name`` for ``fluid`` (not set up yet).

    Parameters
    ----------
    name
        A key of :data:`LINEAR_SOLVERS` or ``"auto"``: on one process ``"lu"``
        up to :data:`AUTO_LU_VERTICES` vertices, in parallel ``"direct"`` up to
        :data:`AUTO_DIRECT_VERTICES`, else ``"iterative"``.
    fluid
        The fluid solver (its mesh decides ``"auto"``).
    options
        PETSc options overriding the strategy's defaults.
    """
    if name == "auto":
        nverts = fluid.mesh.geometry.index_map().size_global
        if fluid.comm.size == 1:
            name = "lu" if nverts <= AUTO_LU_VERTICES[fluid.gdim] else "iterative"
        else:
            name = "direct" if nverts <= AUTO_DIRECT_VERTICES else "iterative"
    if name not in LINEAR_SOLVERS:
        names = ["'auto'", *map(repr, LINEAR_SOLVERS)]
        raise invalid("solver", name, ", ".join(names[:-1]) + f" or {names[-1]}")
    return LINEAR_SOLVERS[name](fluid, options)
