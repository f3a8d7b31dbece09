r"""The fluid-grain coupling: porosity, drag and the force exchange of each step.

One job: turn the grains of a :class:`~gransuspension.grains.GrainSolver` into
the fields a :class:`~gransuspension.fluid.FluidSolver` needs (porosity, drag
coefficient density G, force density F) and turn the new fluid fields back into
one force per grain (Eq. 18), with the Patankar predictor of Eq. 22-23.

**The kernel.** Everything a grain gives to the mesh is spread with one nodal
kernel (:mod:`gransuspension.kernels`: ``"cell"``, ``"exact"`` or
``"smooth"``): grain k gives node i the share :math:`w_{ki}/m_i` of a quantity,
with :math:`\sum_i w_{ki} = 1` and :math:`m_i=\int\psi_i` the lumped nodal
volume [m^3] (2D: m^2). The cell kernel's :math:`w_{ki}` are the barycentric
coordinates of the grain's centre in its cell; the smooth kernel's a compact
polynomial of its own support radius, spanning cells smaller than the grain. So

- porosity: :math:`\phi_i = 1 - \sum_k V_k w_{ki}/m_i` (P1, held in the
  solver's DG1 field, whose cell values are the nodal ones). It is continuous
  in space, and in time while a grain crosses a cell face (its weights move
  continuously): no porosity jump, no pressure jump.
  :math:`\int(1-\phi) = \sum_k V_k` exactly (partition of unity);
- the grain samples the fluid with the same weights:
  :math:`v_k = \sum_i w_{ki}v_i` (cell kernel: the P1 value at its centre),
  :math:`\phi_k = \sum_i w_{ki}\phi_i`, and :math:`\nabla p` recovered on
  the nodes (lumped L2 projection of the cell gradients) the same way;
- drag: :math:`G_i = \sum_k \gamma'_k w_{ki}/(\phi_k m_i)`,
  :math:`F_i = \sum_k\gamma'_k\hat u_k w_{ki}/m_i`, which the fluid
  integrates with the vertex rule (``lumped_interaction``), so the drag the
  fluid receives, :math:`\sum_i m_i(F_i - G_iv_i)`, is exactly minus the sum of
  the grains' drag forces: momentum is exchanged to round-off.

**The grain's own part** (``self_induced``, default with the smooth kernel;
:mod:`gransuspension.selfinduced`). The drag law is written for the flow a
grain would see without itself, so each grain's own part of what it samples is
taken away (times S(0) of the others' packing: all of it for an isolated
grain, ~3 % of it in a bed of solid fraction 0.55): :math:`\phi_k` gets its
own :math:`s_k = V_k\sum_i w_{ki}^2/m_i` back, the velocity its own wake
:math:`v_{self}` (the past steps' part explicit, in F as
:math:`\gamma'v_{self}/\phi_k`; the new step's own, linear in its force, in the
coefficient), and the coefficient the displacement and pressure factors
:math:`1/((1 + s_k/(\text{dim}\,\phi))(1 + s_k/(\text{dim}\,\phi_k)))`. The
fluid and the grain use the same corrected numbers: momentum is still
exchanged to round-off. The discrete fluid's excess over the continuum model
at the grid scale is one more mode of the model, probed on the fluid once per
(R/h, dt) (:mod:`gransuspension.ownresponse`, ``own_response``; its table
travels with the checkpoints). The grain's own share of the fluid's drag acts
at its kernel-sampled velocity, not at each node's (lagged a step:
:math:`F_i \mathrel{+}= \sum_k S_k\gamma'_k w_{ki}(v^n_i - v^n_k)/(\phi_k m_i)`,
zero in sum), as the model has it.

**Drag (Eq. 19)**: :func:`gransuspension.drag_law.drag_coefficient`.

**Patankar (Eq. 22-23).** Solving Eq. 22 for :math:`u^*` with the drag and the
pressure of the new step implicit gives
:math:`u^* - v/\phi = (\hat u - \Delta t V\nabla p_d/m - v/\phi)/(1+\Delta t\gamma/m)`,
with the known part of the prediction
:math:`\hat u = u^n + \Delta t(g + (f_c - V\rho_f g + f_e)/m)` (contact force
:math:`f_c` of the last step, hydrostatic buoyancy, extra forces :math:`f_e`) and
:math:`p_d = p - \rho_f g\cdot x` the dynamic pressure the fluid solves for. So
the fluid gets the reduced coefficient :math:`\gamma' = \gamma/(1+\Delta t\gamma/m)`
implicit in :math:`v^{n+1}` (G), the force :math:`\gamma'\hat u` (F) and the
pressure coefficient :math:`\gamma'\Delta t V/m` implicit in :math:`\nabla p_d^{n+1}`
(C; about 1 - phi where grains follow the fluid, so that the mixture then feels
the whole pressure gradient), and the grain gets
:math:`f = -V\nabla p^{n+1} - \gamma'(\hat u - \Delta tV\nabla p_d^{n+1}/m - v^{n+1}/\phi)`.
For a light grain in a viscous fluid (:math:`\Delta t\gamma/m \gg 1`) this stays
bounded where the explicit force would overshoot. Taking the pressure of the
last step in the prediction instead (explicit) was measured unstable: in a
10 Pa s fluid at dt = 1 ms the grains' speed doubled every step, each pressure
change between steps feeding back through the porosity.

**MPI.** The fluid is distributed; here the grains are replicated (every rank
holds all and runs the same grain solver on the same forces). A grain is
handled by the lowest rank owning a cell that contains it, which computes its
fluid force, the others 0 (the samples are summed over the ranks first: a
kernel's support may span several ranks): one sum-allreduce of the (N, dim)
forces (and of an (N,) ownership array) per step makes every rank's grains
identical. O(N) memory, grain solve and communication on every rank: up to
~1e5 grains. Distributed grains (each rank its own, no gather):
:class:`gransuspension.distcoupling.DistributedCoupling`.
"""

from __future__ import annotations

import math
import typing
import warnings

import numpy as np
from mpi4py import MPI

import dolfinx
import ufl

from gransuspension.drag_law import drag_coefficient
from gransuspension.kernels import KERNELS, SpreadingKernel, grain_sums, sum_over_ranks
from gransuspension.nodal import NodalMesh, partition_of_unity
from gransuspension.ownresponse import OwnResponse
from gransuspension.selfinduced import OwnPart
from gransuspension.preflight import check_coupling

__all__ = ["Coupling", "CouplingInfo", "drag_coefficient"]


class CouplingInfo(typing.NamedTuple):
    """What :meth:`Coupling.prepare` measured.

    Attributes
    ----------
    located
        grains found in the mesh (on some rank).
    outside
        grains outside the fluid domain (no fluid force on them).
    relocated
        grains that left the cell of the last step.
    min_porosity
        smallest nodal porosity before clamping (-).
    clamped
        nodes whose porosity was raised to ``min_porosity``.
    max_patankar
        largest dt gamma / m over the grains (-): above ~1 the
        explicit force would be unstable and Patankar is what keeps the step.
    """

    located: int
    outside: int
    relocated: int
    min_porosity: float
    clamped: int
    max_patankar: float


class Coupling:
    r"""Porosity, drag and force exchange between grains and a fluid (module docstring).

    Why one class of ~470 lines (~80 of them this docstring): the location of
    the grains in the mesh, the kernel weights, the Patankar prediction and
    the record of the last step are one state shared by the spreading (before
    the fluid step) and the sampling (after it), and its checkpoints keep it
    whole; the mesh's cells and nodal sums are
    :class:`~gransuspension.nodal.NodalMesh`', the weights
    :mod:`~gransuspension.kernels`', the grain's own part
    :mod:`~gransuspension.selfinduced`', the drag law
    :mod:`~gransuspension.drag_law`'s, the argument checks
    :mod:`~gransuspension.preflight`'s and the forms the fluid's.

    Parameters
    ----------
    grains
        the :class:`~gransuspension.grains.GrainSolver` of the grains.
    fluid
        a :class:`~gransuspension.fluid.FluidSolver` built with
        ``varying_porosity=True, interaction=True, field_degree=1`` on a
        simplex mesh.
    min_porosity
        the nodal porosity is kept above this (-), in (0, 1):
        with the cell kernel a cell smaller than its grains would otherwise
        give phi <= 0 (the smooth and exact kernels do not, unless grains
        overlap). Clamped nodes are counted in :class:`CouplingInfo` and
        warned about once.
    volume_factor
        the fraction f of each grain's volume V the fluid sees,
        in (0, 1]: the porosity, the buoyancy and the pressure force take
        f V and the drag (Eq. 19) the diameter of f V (a grain of the same
        mass, smaller and denser). 1: the grains as they are. In 2D a disk
        packing (solid fraction ~0.83) is nearly impermeable, which no 3D
        packing is; MigFlow's 2D drag testcase gives the fluid 0.7 of each
        disk's area (its ``ratio_2d_3d``), the porosity of a sphere packing.
    kernel
        how grains are spread over the nodes and sample the fluid:
        ``"smooth"`` (default: right on any mesh, cells larger or smaller
        than the grains), ``"cell"`` (cheapest; cells several grain
        diameters wide) or ``"exact"`` (2D disk-triangle overlap);
        :mod:`gransuspension.kernels` gives their costs.
    kernel_length
        the smooth kernel's support radius [m]; None: three
        grain diameters or two local cell diameters, the larger.
    self_induced
        remove each grain's own part from the fields it samples (porosity,
        velocity, displacement and pressure, :mod:`gransuspension.selfinduced`):
        the drag law then sees the undisturbed flow. None (default): on with
        the smooth kernel, off with the others.

    Usage each fluid step ``dt`` (what :class:`~gransuspension.simulation.Simulation` does)::

        coupling.prepare(dt, extra_forces)   # porosity, G, F from the grains
        fluid.step(dt)
        f = coupling.grain_forces()          # Eq. 23 with v^{n+1}, p^{n+1}
        grains.step(dt, forces=f + extra_forces)
    """

    def __init__(self, grains, fluid, *, min_porosity: float = 0.05, volume_factor: float = 1.0,
                 kernel: str = "smooth", kernel_length: float | None = None,
                 self_induced: bool | None = None):  # fmt: skip
        check_coupling(grains, fluid, min_porosity, volume_factor, kernel, kernel_length, self_induced, kernels=KERNELS)
        mesh = fluid.mesh
        self.grains, self.fluid = grains, fluid
        self.dim = dim = fluid.gdim
        self.comm = mesh.comm
        self.min_porosity = float(min_porosity)
        self.volume_factor = float(volume_factor)
        self._warned = False

        #: the owned cells and the nodes (:class:`~gransuspension.nodal.NodalMesh`)
        self.mesh_nodes = nm = NodalMesh(fluid.Q, fluid.porosity.function_space)
        self.n_cells = nm.n_cells
        self.nodal_volume = nm.nodal_volume
        self._grad_p_step = -1
        self._grad_p = None
        self.kernel = SpreadingKernel(
            kernel, comm=self.comm, dim=dim, node_x=fluid.Q.tabulate_dof_coordinates(),
            n_owned=nm.n_owned_nodes, nodal_volume=nm.nodal_volume, node_cell_size=nm.node_cell_size,
            cell_nodes=nm.nodes, x0=nm.x0, Jinv=nm.Jinv,
            length=None if kernel_length is None else float(kernel_length),
        )  # fmt: skip

        on = kernel == "smooth" if self_induced is None else bool(self_induced)
        # the domain cuts the slowest modes (2D: the Stokes paradox): they decay at least at the rate of
        # the box's slowest viscous mode, nu sum_i (pi / L_i)^2
        lo, hi = nm.bounds()
        #: each grain's own part (:class:`~gransuspension.selfinduced.OwnPart`), None when off
        self.self_induced = OwnPart(dim, float(np.sum((math.pi / (hi - lo)) ** 2))) if on else None
        #: the discrete fluid's grid modes of the own part (:class:`~gransuspension.ownresponse.OwnResponse`)
        self.own_response = OwnResponse(self) if on else None
        self._v_self = np.zeros((grains.grains.n, dim))

        n = grains.grains.n
        self.cell = np.full(n, -1, dtype=np.int64)  # local cell of each owned grain, else -1
        self.bary = np.zeros((n, dim + 1))
        self.active = np.zeros(n, dtype=bool)  # grains some rank owns (the same on every rank)
        self._gamma = np.zeros(n)
        self._uhat = np.zeros((n, dim))
        self._phi_k = np.ones(n)
        self._dt_v_m = np.zeros(n)
        self._revision = None
        self.last_info: CouplingInfo | None = None
        # the grains are there from the start: phi^{n-1} = phi^n = phi(x^0), so
        # the first step sees no porosity change
        self.locate()
        phi0 = self.porosity()[0]
        self.mesh_nodes.to_dg(fluid.porosity, phi0)
        self.mesh_nodes.to_dg(fluid.porosity_old, phi0)

    # ---------------------------------------------------------- location
    def find_cells(self, x: np.ndarray, guess: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, int]:
        """This rank's owned cell holding each point, without communication and
        without touching the location cache (:meth:`~gransuspension.nodal.NodalMesh.find_cells`)."""
        return self.mesh_nodes.find_cells(x, guess)

    def outside(self, x: np.ndarray, guess: np.ndarray | None = None) -> np.ndarray:
        """Indices of the points ``x`` (n, dim) [m], the same on every rank, that
        no rank's cells hold (collective); ``guess`` as in :meth:`find_cells`.
        The location cache is not touched."""
        found = (self.find_cells(x, guess)[0] >= 0).astype(np.int32)
        if self.comm.size > 1:
            total = np.empty_like(found)
            self.comm.Allreduce(found, total, op=MPI.MAX)
            found = total
        return np.flatnonzero(found == 0)

    def locate(self) -> int:
        """Find each grain's cell: keep last step's cell when it still holds the
        grain, else search the bounding-box tree (:meth:`find_cells`); settle
        shared faces and rank boundaries by the lowest rank; and weigh the
        nodes with the kernel (collective). Returns the number of relocated
        grains."""
        gr = self.grains.grains
        n, x = gr.n, gr.x
        if self._revision != gr.revision or self.cell.shape[0] != n:
            self.cell = np.full(n, -1, dtype=np.int64)
            self.bary = np.zeros((n, self.dim + 1))
            self.active = np.zeros(n, dtype=bool)
            self._revision = gr.revision
        cell, lam, searched = self.find_cells(x, self.cell)
        found = cell >= 0
        self.cell = cell
        self.bary[found] = partition_of_unity(lam[found])
        # one owner per grain: the lowest rank that found it
        size = self.comm.size
        if size > 1:
            mine = np.where(cell >= 0, self.comm.rank, size).astype(np.int32)
            low = np.empty_like(mine)
            self.comm.Allreduce(mine, low, op=MPI.MIN)
            cell[low != self.comm.rank] = -1
            self.active = low < size
        else:
            self.active = found
        self.node_weights = self.kernel.weights(gr.x, 2.0 * gr.r, self.cell, self.bary, np.flatnonzero(self.cell >= 0))
        return int(self.comm.allreduce(searched, op=MPI.SUM)) if size > 1 else searched

    # ------------------------------------------------------------ spreading
    def spread(self, values: np.ndarray) -> np.ndarray:
        """Nodal densities sum_k values_k w_ki / m_i (summed over the ranks,
        collective): ``values`` (N,) or (N, k) over all grains [unit of the
        values] -> local nodal array (n_nodes,) or (n_nodes, k) [unit / m^3]
        (2D: / m^2), in one pass over the kernel's weights."""
        sums = self.mesh_nodes.nodal_density(self.node_weights.spread(self._rows(values), self.nodal_volume.size))
        return sums[:, 0] if values.ndim == 1 else sums

    def sample(self, nodal: np.ndarray) -> np.ndarray:
        """(N, bs) the kernel's samples sum_i w_ki f_i of a local nodal field
        (n_nodes,) or (n_nodes, bs) at every grain, the same on every rank
        (collective; 0 for the grains no rank holds)."""
        return self._row_sums(self.node_weights.sample(nodal, self._n_rows()))

    # the kernel's rows: here every grain (the same on every rank); the distributed coupling's are
    # the rank's own grains and its ghosts (:mod:`gransuspension.distcoupling`)
    def _rows(self, values: np.ndarray) -> np.ndarray:
        return values

    def _n_rows(self) -> int:
        return self.grains.grains.n

    def _row_sums(self, a: np.ndarray) -> np.ndarray:
        """Each grain's sum over the ranks of the rows' parts ``a`` (collective)."""
        return self._sum_over_ranks(a)

    # ------------------------------------------------------------------ step
    def porosity(self) -> tuple[np.ndarray, float, int]:
        """Nodal porosity of the grains' present positions (local array, with
        ghosts), its unclamped minimum and the number of clamped nodes."""
        solid = self.spread(self.fluid_volume())
        phi = 1.0 - solid
        low = float(self.comm.allreduce(float(phi.min()) if phi.size else 1.0, op=MPI.MIN))
        n_own = self.fluid.Q.dofmap.index_map.size_local
        clamped = int(self.comm.allreduce(int(np.count_nonzero(phi[:n_own] < self.min_porosity)), op=MPI.SUM))
        if clamped and not self._warned:
            self._warned = True
            why = {"cell": "the cells there are too small for the grains (use kernel='smooth' or cells several "
                          "grain diameters wide)",
                   "exact": "the exact overlap resolves grains larger than cells (phi ~ 0 inside them), which the "
                            "drag law does not model (use kernel='smooth')",
                   "smooth": "grains overlap or pack densely against a wall there"}[self.kernel.kind]  # fmt: skip
            warnings.warn(
                f"porosity {low:.3g} below min_porosity={self.min_porosity:g} at {clamped} nodes, clamped: {why}",
                stacklevel=3,
            )
        return np.clip(phi, self.min_porosity, 1.0), low, clamped

    def prepare(self, dt: float, extra_forces: np.ndarray | None = None) -> CouplingInfo:
        """Before the fluid step of length ``dt`` [s]: locate the grains, hand
        the porosity over (phi^{n-1} <- phi^n <- grains), and write G and F from
        the Patankar prediction (module docstring). ``extra_forces`` (N, dim)
        [N] are the non-fluid forces besides gravity that the grains will get."""
        fl, gs = self.fluid, self.grains
        gr = gs.grains
        rho, eta = float(fl.density.value), float(fl.viscosity.value)
        # with the last step's weights: before locate
        si = self.self_induced
        beta = None if si is None else si.advance(gr.n, gr.revision, rho, eta)
        relocated = self.locate()
        act = np.flatnonzero(self.active)  # every rank: the grains' weights may reach its nodes
        phi_nodal, low, clamped = self.porosity()
        fl.advance_porosity()
        self.mesh_nodes.to_dg(fl.porosity, phi_nodal)

        v = fl.v.x.array.reshape(-1, self.dim)
        sampled = self.sample(np.column_stack([phi_nodal, self.kernel.node_cell_size, v]))[act]
        phi_k, h_k, v_k = sampled[:, 0], sampled[:, 1], sampled[:, 2:]
        n = gr.n
        self._v_self = np.zeros((n, self.dim))
        factor = np.ones(act.size)
        d = 2.0 * gr.r[act] * self.volume_factor ** (1.0 / self.dim)
        if si is not None:
            w = self.node_weights
            overlap = self._row_sums(grain_sums(w.grain, w.weight**2 / self.nodal_volume[w.node], self._n_rows()))
            x_act = gr.x[act]

            def grid(need, R):  # the discrete fluid's grid modes, probed where the table lacks them
                return self.own_response.modes(x_act, d, R, h_k, dt, eta / rho, need)

            phi_k, v_self, slip_factor, factor = si.own_part(
                act, dt, phi_k, v_k, gr.u, overlap, self.fluid_volume(act), beta, rho, eta,
                lambda slip, phi: drag_coefficient(d, slip, phi, rho, eta, self.dim), h=h_k,
                grid=grid)  # fmt: skip
            self._v_self[act] = v_self
            slip = (gr.u[act] - (v_k - v_self) / phi_k[:, None]) * slip_factor[:, None]
        else:
            slip = gr.u[act] - v_k / phi_k[:, None]
        gamma = factor * drag_coefficient(d, np.linalg.norm(slip, axis=1), phi_k, rho, eta, self.dim)
        invm = gr.inverse_mass[act]
        # the known forces: contacts, extra forces and the hydrostatic buoyancy;
        # the dynamic pressure's force is implicit (the fluid's C term)
        vol = self.fluid_volume(act)
        force = self.contact_forces()[act] - vol[:, None] * (rho * fl.gravity)
        if extra_forces is not None:
            force += np.asarray(extra_forces, dtype=float)[act]
        free = ~gr.fixed[act]
        uhat = gr.u[act] + dt * np.where(free[:, None], gs.gravity + force * invm[:, None], 0.0)
        patankar = dt * gamma * invm
        gamma_p = gamma / (1.0 + patankar)
        dt_v_m = dt * vol * invm  # [m^3 s/kg]; 0 for fixed grains

        self._gamma = np.zeros(n)
        self._uhat = np.zeros((n, self.dim))
        self._phi_k = np.ones(n)
        self._gamma[act], self._uhat[act], self._phi_k[act] = gamma_p, uhat, phi_k
        self._dt_v_m = np.zeros(n)
        self._dt_v_m[act] = dt_v_m
        explicit = self._uhat + self._v_self / self._phi_k[:, None]  # the undisturbed fluid's part: explicit
        # the own share of the fluid's drag at the grain's sampled velocity, not the nodes' (zero in sum,
        # lagged a step): F_i += sum_k S_k gamma'_k w_ki (v_i - v_k) / (phi_k m_i), the own part's S_k
        own = np.zeros(n)
        if si is not None:
            own[act] = si.structure * gamma_p / phi_k
            explicit[act] -= (si.structure / phi_k)[:, None] * v_k
        nodal = self.spread(np.column_stack([self._gamma * self._dt_v_m, self._gamma / self._phi_k, own,
                                              self._gamma[:, None] * explicit]))  # fmt: skip
        self.mesh_nodes.to_dg(fl.pressure_drag, nodal[:, 0])
        self.mesh_nodes.to_dg(fl.drag_coefficient, nodal[:, 1])
        if si is not None:  # the others' drag at each grain, for the next step's screening
            si.screen(self.sample(nodal[:, 1])[:, 0], self._gamma / self._phi_k * si.overlap, rho)
        force = nodal[:, 3:] + nodal[:, 2:3] * v
        self.mesh_nodes.to_dg(fl.force_density, np.ascontiguousarray(force))
        if fl.solid_flux is not None:
            b = np.zeros(n)
            b[act] = dt * gamma_p * invm
            self._solid_flux(b)

        located = int(act.size)
        info = CouplingInfo(
            located=located,
            outside=n - located,
            relocated=relocated,
            min_porosity=low,
            clamped=clamped,
            max_patankar=float(self.comm.allreduce(float(patankar.max()) if patankar.size else 0.0, op=MPI.MAX)),
        )
        self.last_info = info
        return info

    def _solid_flux(self, b) -> None:
        """The grains' volume flux of the new step, ``q0 + B v - K grad p`` (the
        fluid's ``mass_source="solid_flux"``), from each grain's end-of-step
        velocity without new contacts: ``u = (1 - b)(uhat - dt V grad p_d / m)
        + b v/phi`` with ``b = dt gamma'/m`` (the drag's share, in [0, 1))."""
        fl = self.fluid
        vol = self.fluid_volume()
        keep = vol * (1.0 - b)
        base = keep[:, None] * self._uhat + (vol * b / self._phi_k)[:, None] * self._v_self
        nodal = self.spread(np.column_stack([vol * b / self._phi_k, keep * self._dt_v_m, base]))
        self.mesh_nodes.to_dg(fl.solid_flux, np.ascontiguousarray(nodal[:, 2:]))
        self.mesh_nodes.to_dg(fl.solid_flux_drag, nodal[:, 0])
        self.mesh_nodes.to_dg(fl.solid_flux_pressure, nodal[:, 1])

    def record_step(self, dt: float, u_before: np.ndarray, forces: np.ndarray | None) -> None:
        """After the grain step: keep the mean contact force of the whole step
        [N], ``m (u^{n+1} - u^n)/dt - m g - forces``, for the next prediction
        (Eq. 22's p^n/dt). From the velocities, so it holds over all the grain
        solver's sub-steps (the solver's own contact set is its last part only,
        whose impulse over a short part is spiky after a collision)."""
        gr, gs = self.grains.grains, self.grains
        f = gr.m[:, None] * ((gr.u - u_before) / dt - gs.gravity)
        if forces is not None:
            f -= forces
        f[gr.fixed] = 0.0
        self._contact = (gr.revision, f)

    def contact_forces(self) -> np.ndarray:
        """(N, dim) mean contact force [N] on each grain over the last step
        (:meth:`record_step`; before it, the solver's last contact set)."""
        gr = self.grains.grains
        rec = getattr(self, "_contact", None)
        if rec is not None and rec[0] == gr.revision and rec[1].shape[0] == gr.n:
            return rec[1]
        return self.grains.contacts.grain_forces(gr.n)

    def _samples_after_step(self) -> tuple[np.ndarray, np.ndarray]:
        """(N, dim) fluid velocity and (N, dim) pressure gradient [Pa/m] sampled
        at the grains by the kernel. Collective under MPI: every rank calls it.

        The gradient of the P1 pressure is constant per cell and jumps across
        faces; a grain force that jumps there pushes grains together at the
        faces (measured on the drop scene: the cloud clumps and its speed
        depends on the mesh). So the gradient is recovered on the nodes (the
        volume-weighted mean of the cells around each node, i.e. its lumped L2
        projection onto P1) and interpolated at the grain like the velocity.
        """
        if self._grad_p_step != self.fluid.steps:
            self._grad_p_step = self.fluid.steps
            self._grad_p = self.mesh_nodes.nodal_gradient(self.fluid.p.x.array)
        both = self.sample(np.column_stack([self.fluid.v.x.array.reshape(-1, self.dim), self._grad_p]))
        return both[:, : self.dim], both[:, self.dim :]

    def grain_forces(self) -> np.ndarray:
        r"""After the fluid step: the fluid force on every grain (Eq. 23) [N]
        (2D: N/m), (N, dim), the same on every rank:
        :math:`-V\nabla p^{n+1} - \gamma'(\hat u - \Delta t V\nabla p_d^{n+1}/m - v^{n+1}/\phi)`."""
        gr = self.grains.grains
        owned = np.flatnonzero(self.cell >= 0)
        out = np.zeros((gr.n, self.dim))
        v, grad_p = self._samples_after_step()  # collective: every rank, grains or not
        drag = np.zeros_like(out)
        if owned.size:
            drag[owned] = self._drag(owned, v[owned], grad_p[owned])
            out[owned] = drag[owned] - self.fluid_volume(owned)[:, None] * grad_p[owned]
        if self.comm.size > 1:
            both = self._sum_over_ranks(np.hstack([out, drag]))
            out, drag = both[:, : self.dim], both[:, self.dim :]
        if self.self_induced is not None:
            self.self_induced.record_drag(drag)  # the force the fluid got is minus this: the modes' next step
        return out

    def _drag(self, owned: np.ndarray, v: np.ndarray, grad_p: np.ndarray) -> np.ndarray:
        """Drag on the grains ``owned`` [N] from the fluid velocity ``v`` and
        pressure gradient ``grad_p`` at them: gamma' times the slip of their
        Patankar velocity, which holds the force of the new dynamic pressure."""
        fl = self.fluid
        grad_pd = grad_p - float(fl.density.value) * fl.gravity
        ustar = self._uhat[owned] - self._dt_v_m[owned, None] * grad_pd
        return -self._gamma[owned, None] * (ustar - (v - self._v_self[owned]) / self._phi_k[owned, None])

    def drag_forces(self) -> np.ndarray:
        """The drag part of :meth:`grain_forces` [N] on this rank's grains (zero
        elsewhere): the momentum the fluid loses to them."""
        gr = self.grains.grains
        owned = np.flatnonzero(self.cell >= 0)
        out = np.zeros((gr.n, self.dim))
        v, grad_p = self._samples_after_step()
        out[owned] = self._drag(owned, v[owned], grad_p[owned])
        return out

    def fluid_drag(self) -> np.ndarray:
        r"""The drag force the fluid receives [N] (dim,), summed over the domain
        (this rank's owned nodes): :math:`\sum_i m_i(F_i - G_i v_i - C_i\nabla p_{d,i})`,
        from the nodal G, F, C of :meth:`prepare`, the present velocity and the
        recovered dynamic-pressure gradient (what the vertex rule integrates)."""
        fl = self.fluid
        n_own = fl.Q.dofmap.index_map.size_local
        nodal = lambda f, bs: self.mesh_nodes.from_dg(f, bs)[:n_own]  # noqa: E731
        G, F = nodal(fl.drag_coefficient, 1)[:, 0], nodal(fl.force_density, self.dim)
        C = nodal(fl.pressure_drag, 1)
        self._samples_after_step()
        grad_pd = self._grad_p[:n_own] - float(fl.density.value) * fl.gravity
        v = fl.v.x.array.reshape(-1, self.dim)[:n_own]
        return (self.nodal_volume[:n_own, None] * (F - G[:, None] * v - C * grad_pd)).sum(axis=0)

    def fluid_volume(self, which=slice(None)) -> np.ndarray:
        """The grains' volumes as the fluid sees them [m^3] (2D: m^2):
        ``volume_factor`` times their own (for the grains ``which``)."""
        return self.volume_factor * self.grains.grains.volume[which]

    def solid_volume(self) -> float:
        r""":math:`\int(1-\phi)` [m^3] (2D: m^2) of the fluid's porosity field."""
        fl = self.fluid
        form = dolfinx.fem.form((1.0 - fl.porosity) * ufl.dx(domain=fl.mesh))
        return float(self.comm.allreduce(dolfinx.fem.assemble_scalar(form), op=MPI.SUM))

    # ---------------------------------------------------------- checkpoints
    def _original_cells(self) -> tuple[np.ndarray, np.ndarray]:
        """Each grain's cell as its input index (-1: none) and barycentric
        coordinates, the same on every rank (collective)."""
        orig = self.mesh_nodes.input_cells(self.cell)
        own = self.cell >= 0
        bary = np.where(own[:, None], self.bary, 0.0)
        if self.comm.size > 1:
            o, b = np.empty_like(orig), np.empty_like(bary)
            self.comm.Allreduce(orig, o, op=MPI.MAX)
            self.comm.Allreduce(bary, b, op=MPI.SUM)
            orig, bary = o, b
        return orig, bary

    def _sum_over_ranks(self, a: np.ndarray) -> np.ndarray:  # of values only a grain's handling rank holds
        return sum_over_ranks(self.comm, a)

    def state_dict(self) -> dict:
        """The coupling's state between steps, the same on every rank
        (collective): the contact forces of the last step, each grain's cell
        (by the cell's input index: partition-independent) and barycentric
        coordinates, the Patankar coefficients, the last info (a dict)."""
        from gransuspension.checkpoint import plain_record

        orig, bary = self._original_cells()
        own = self.cell >= 0
        n = self.cell.shape[0]  # the location cache's grains (== grains.n unless grains were added since)
        gamma = self._gamma if self._gamma.shape[0] == n else np.zeros(n)
        uhat = self._uhat if self._uhat.shape[0] == n else np.zeros((n, self.dim))
        phi_k = self._phi_k if self._phi_k.shape[0] == n else np.ones(n)
        contact = getattr(self, "_contact", None)
        info = getattr(self, "last_info", None)
        return {
            "contact": None if contact is None else (int(contact[0]), contact[1].copy()),
            "cell": orig,
            "bary": bary,
            "revision": self._revision,
            "gamma": self._sum_over_ranks(np.where(own, gamma, 0.0)),
            "uhat": self._sum_over_ranks(np.where(own[:, None], uhat, 0.0)),
            "phi_k": self._sum_over_ranks(np.where(own, phi_k, 0.0)),
            "warned": bool(self._warned),
            "last_info": plain_record(info),
            "self_induced": None if self.self_induced is None else self.self_induced.state_dict(),
            "own_response": None if self.own_response is None else self.own_response.state_dict(),
        }  # fmt: skip

    def load_state_dict(self, state: dict) -> None:
        """Put back a :meth:`state_dict` (on every rank): the cells are found
        again by their input index on this partition."""
        try:
            info = None if state["last_info"] is None else CouplingInfo(**state["last_info"])
        except TypeError as e:
            raise ValueError(f"coupling state: last info of another layout ({e})") from None
        cell = self.mesh_nodes.local_cells(state["cell"])
        self.cell = cell
        self.bary = np.array(state["bary"], copy=True)
        self._revision = state["revision"]
        mine = cell >= 0
        self._gamma = np.where(mine, state["gamma"], 0.0)
        self._uhat = np.where(mine[:, None], state["uhat"], 0.0)
        self._phi_k = np.where(mine, state["phi_k"], 1.0)
        if state["contact"] is None:
            if hasattr(self, "_contact"):
                del self._contact
        else:
            self._contact = (state["contact"][0], state["contact"][1].copy())
        self._warned = state["warned"]
        self.last_info = info
        if self.self_induced is not None:
            self.self_induced.load_state_dict(state.get("self_induced"), self._revision)
            self.own_response.load_state_dict(state.get("own_response"))
        self._grad_p_step = -1  # the cached pressure gradient: recomputed from the restored p
