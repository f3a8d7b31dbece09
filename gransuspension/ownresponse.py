r"""The discrete fluid's answer to a grain's own force: the grid-scale mode.

One job: measure, once per kind of grain, how much more (or less) flow the
discretised fluid gives a grain's own force, spread and sampled by its kernel,
than the continuum model of :mod:`gransuspension.selfinduced` predicts, and
hand that difference over as one extra mode of the model.

**Why.** The own-part model is the continuum (Fourier) response to the force
spread by the kernel. The stabilised P1 fluid answers a force spread over a
support of a few cells with more flow than the continuum: measured with the
default kernel (support 2 cell diameters) 1.55 times the model's flow at the
grain after one step, 1.26 after 40; 1.18 at a support of 3 h, 1.03 at 6 h.
The model then removes too little of the grain's own flow: 2D terminal
velocities were 1.2-6.4 % too fast on cells of d to 4 d.

**The probe** (:meth:`OwnResponse.probe`). The fluid's own step (its compiled
forms, its linear solver: nothing compiled anew), from rest, porosity 1, no
drag coefficient, homogeneous boundary values, with a constant force
:math:`f_0\hat e` spread by the kernel of the grain at its place, for
:data:`STEPS` steps of the run's dt; the kernel-sampled velocity
:math:`u_d(n)` against the continuum model's :math:`u_m(n)` for the same
force (screened only by the domain's cut, no slip). The difference is fitted
by one mode of the model's form (:func:`grid_response`),

.. math::

    a^{n} = \frac{a^{n-1} + \Delta t f_0}{1 + \Delta t\,\nu k_g^2},\qquad
    u_d - u_m = \frac{C}{\rho_f R^{dim}}a^n,

C (-) by least squares at each trial :math:`\Lambda = (k_g h)^2` of a log grid,
the best kept. The fluid's state is put back afterwards bit for bit
(:meth:`~gransuspension.fluid.FluidSolver.state_dict` and
:meth:`~gransuspension.fluid.FluidSolver.load_state_dict`; the ``"lu"``
solver's kept factorisation is rebuilt from the same fields).
The force :math:`f_0` is small enough that the flow stays linear (convection
and the stabilisation's speed dependence below 1e-6 of their scale).

**The key.** The fit is dimensionless (C, :math:`\Lambda`) and kept per
(R/h, :math:`\nu\Delta t/h^2`), binned in steps of :data:`BIN_R` and
:data:`BIN_DT` in their logarithms (R the kernel's support radius, h the cell
size at the grain; 25 % and a factor 2 wide): a run probes once per key (a
uniform mesh and a fixed dt: once), at the grain of the key farthest from the
fluid's boundary, and only where that grain is :data:`WALL` supports or more
from it (nearer, a wall changes the answer: 0.8 times the model's flow at a
cylinder, against 1.27 away from it; such grains keep the model alone until a
grain of their key is far enough). Grains whose own part is negligible are
not probed at all (the caller's ``need``; :class:`~gransuspension.selfinduced.OwnPart`
decides it from the screened steady share, from a grain's second step on: in
a packing of the immersed channel the others' drag screens most grains below
it). The table travels with the checkpoints: a restart never probes again
what the run had measured, so it goes on bit for bit.

**Cost.** :data:`STEPS` fluid steps, one state save and one restore (the
``"lu"`` solver: one factorisation) per key.

**Limits.** The probe's fluid is at rest: the grid mode's advection by the
slip is the model's (the mode is advected like a continuum mode of wave
number :math:`k_g`). The table is of the free fluid: near a wall the grain
gets the free fluid's grid mode of its key (or none). Where
:math:`12\,\nu\Delta t/h^2` is small (water on centimetre cells) the probe
sees no viscous decay and :math:`\Lambda` is poorly fixed; C still is (the
flow's excess at the first steps). A ``body_force`` of the fluid is left on during the
probe (it would be counted as the grain's); no scene of this package has one
with grains.
"""

from __future__ import annotations

import math

import numpy as np
from mpi4py import MPI

from gransuspension.kernels import sum_over_ranks
from gransuspension.nodal import partition_of_unity
from gransuspension.selfinduced import SelfInduced, radius_of_overlap

__all__ = ["OwnResponse", "grid_response", "STEPS"]

#: the probe's steps, the log-bin widths of the key's R/h and nu dt/h^2
STEPS, BIN_R, BIN_DT = 12, math.log(1.25), math.log(2.0)
#: the least distance to the fluid's boundary, in kernel supports R, of a grain the probe is run at
WALL = 3.0
#: the trial Lambda = (k_g h)^2 of the fit
_LAMBDAS = np.concatenate([[0.0], np.geomspace(1e-3, 1e4, 141)])


def grid_response(n: int, dt: float, rate: float) -> np.ndarray:
    """(n,) the mode's amplitude a^1..a^n [s] per unit force of a constant
    force from rest: a^m = (a^{m-1} + dt) / (1 + dt rate), ``rate`` [1/s]."""
    a, out = 0.0, np.empty(n)
    r = 1.0 / (1.0 + dt * rate)
    for m in range(n):
        a = (a + dt) * r
        out[m] = a
    return out


def fit_mode(diff: np.ndarray, dt: float, nu_over_h2: float) -> tuple[float, float]:
    """(C, Lambda) of the mode that fits ``diff`` (n,), the velocity
    difference per unit of f0 / (rho R^dim) [1/s] after steps 1..n of ``dt``
    [s], at rates ``Lambda nu/h^2`` (``nu_over_h2`` [1/s])."""
    best = (np.inf, 0.0, 0.0)
    for lam in _LAMBDAS:
        a = grid_response(diff.size, dt, lam * nu_over_h2)
        c = float(a @ diff / (a @ a))
        err = float(((diff - c * a) ** 2).sum())
        if err < best[0]:
            best = (err, c, float(lam))
    return best[1], best[2]


class OwnResponse:
    """The table of grid modes of a coupling, probed on demand (module docstring).

    Parameters
    ----------
    coupling
        the :class:`~gransuspension.coupling.Coupling` (or its distributed
        subclass) whose fluid, kernel and own-part model are probed.

    Attributes
    ----------
    keys
        (K, 2) int64 the probed keys (bins of R/h and nu dt/h^2).
    values
        (K, 2) their (C, Lambda) (-).
    probes
        the probes run by this object (not counting the table it was given).
    last_probe
        (u_d, u_m) of the last probe: the discrete and the model's velocity per
        unit force [m/(N s)] (2D: m^2/(N s)) after each of its steps.
    """

    def __init__(self, coupling):
        self.coupling = coupling
        self.keys = np.zeros((0, 2), dtype=np.int64)
        self.values = np.zeros((0, 2))
        self.probes = 0
        self.last_probe = None
        self._boundary = None  # the fluid's boundary facets' midpoints (a KD-tree), built on first use

    @staticmethod
    def key(R, h, dt: float, nu: float) -> np.ndarray:
        """(N, 2) the bins of R/h and nu dt/h^2 of supports ``R`` [m] on cells ``h`` [m]."""
        R, h = np.asarray(R, dtype=float), np.asarray(h, dtype=float)
        return np.column_stack([np.rint(np.log(R / h) / BIN_R), np.rint(np.log(nu * dt / h**2) / BIN_DT)]).astype(
            np.int64
        )

    def _find(self, keys: np.ndarray) -> np.ndarray:
        """(N,) the row of each key in the table, -1 when absent."""
        out = np.full(keys.shape[0], -1, dtype=np.int64)
        for j, k in enumerate(self.keys):
            out[np.all(keys == k, axis=1)] = j
        return out

    def modes(self, x, d, R, h, dt: float, nu: float, need) -> tuple[np.ndarray, np.ndarray]:
        """(C, Lambda) (N,) of the grains at ``x`` (N, dim) [m], of diameters
        ``d`` (N,) [m] as the fluid sees them, supports ``R`` and cell sizes
        ``h`` [m], the step ``dt`` [s], viscosity ``nu`` [m^2/s]; probing the
        keys of the grains ``need`` (bool, N) that the table lacks, the same
        on every rank (collective). (0, 0) for the grains not needed."""
        n = np.asarray(R).shape[0]
        C, lam = np.zeros(n), np.zeros(n)
        if n:
            keys = self.key(np.where(need, R, 1.0), np.where(need, h, 1.0), dt, nu)
            rows = self._find(keys)
            missing = np.flatnonzero(need & (rows < 0))
        else:
            keys, rows, missing = np.zeros((0, 2), np.int64), np.zeros(0, np.int64), np.zeros(0, np.int64)
        # one probe per new key, at the place of its grain farthest from the fluid's boundary (the first
        # such grain of the lowest rank), the same on every rank; only grains WALL supports or more from
        # the boundary are probed (nearer, the probe would measure the wall, not the grid)
        local = {}
        if missing.size:
            far = self.boundary_distance(np.asarray(x)[missing])
            keep = far >= WALL * np.asarray(R)[missing]
            cand, dist = missing[keep], far[keep]
            uniq, which = np.unique(keys[cand], axis=0, return_inverse=True)
            for j, k in enumerate(uniq):  # per new key (few), not per grain
                of = np.flatnonzero(which.ravel() == j)
                i = cand[of[np.argmax(dist[of])]]  # the first of the farthest
                local[tuple(int(v) for v in k)] = (float(dist[of].max()), np.array(x[i], dtype=float), float(d[i]),
                                                   float(h[i]))  # fmt: skip
        comm = self.coupling.comm
        merged = {}
        for part in comm.allgather(local) if comm.size > 1 else [local]:
            for k, v in part.items():
                if k not in merged or v[0] > merged[k][0]:
                    merged[k] = v
        for k in sorted(merged):
            _, xk, dk, hk = merged[k]
            c, la = self.probe(xk, dk, hk, dt)
            self.keys = np.vstack([self.keys, np.array(k, dtype=np.int64)[None]])
            self.values = np.vstack([self.values, [[c, la]]])
        if merged and n:
            rows = self._find(keys)
        sel = need & (rows >= 0) if n else np.zeros(0, dtype=bool)
        C[sel], lam[sel] = self.values[rows[sel], 0], self.values[rows[sel], 1]
        return C, lam

    def boundary_distance(self, x: np.ndarray) -> np.ndarray:
        """(N,) the distance [m] of the points ``x`` (N, dim) [m] to the nearest
        midpoint of the fluid mesh's boundary facets (all ranks'; within half a
        cell of the distance to the boundary)."""
        if self._boundary is None:
            from dolfinx import mesh as dmesh
            from scipy.spatial import cKDTree

            cp = self.coupling
            msh = cp.fluid.mesh
            tdim = msh.topology.dim
            msh.topology.create_connectivity(tdim - 1, tdim)
            facets = dmesh.exterior_facet_indices(msh.topology)
            mid = dmesh.compute_midpoints(msh, tdim - 1, facets)[:, : cp.dim]
            if cp.comm.size > 1:
                mid = np.vstack(cp.comm.allgather(mid))
            self._boundary = cKDTree(mid) if mid.shape[0] else False
        if self._boundary is False:
            return np.full(x.shape[0], np.inf)
        return self._boundary.query(np.asarray(x, dtype=float))[0]

    def _weights(self, x: np.ndarray, d: float):
        """The kernel's node weights (this rank's part) of a grain of diameter
        ``d`` [m] at ``x`` (dim,) [m], the same point on every rank (collective)."""
        cp = self.coupling
        cell, lam, _ = cp.mesh_nodes.find_cells(x[None])
        bary = np.zeros((1, cp.dim + 1))
        if cell[0] >= 0:
            bary[:] = partition_of_unity(lam)
        if cp.comm.size > 1:  # the lowest rank that holds it owns it
            low = cp.comm.allreduce(cp.comm.rank if cell[0] >= 0 else cp.comm.size, op=MPI.MIN)
            if low != cp.comm.rank:
                cell[0] = -1
        owned = np.flatnonzero(cell >= 0)
        return cp.kernel.weights(x[None], np.array([d]), cell, bary, owned)

    def _total(self, a: np.ndarray) -> np.ndarray:
        return sum_over_ranks(self.coupling.comm, a)

    def probe(self, x: np.ndarray, d: float, h: float, dt: float) -> tuple[float, float]:
        """(C, Lambda) of the grain of diameter ``d`` [m] at ``x`` [m] on cells
        ``h`` [m], at the step ``dt`` [s]: :data:`STEPS` steps of the fluid
        (module docstring), whose state is put back after (collective)."""
        cp = self.coupling
        fl, dim, si = cp.fluid, cp.dim, cp.self_induced
        rho, eta = float(fl.density.value), float(fl.viscosity.value)
        nu = eta / rho
        w = self._weights(x, d)
        m = cp.nodal_volume
        overlap = float(self._total(np.array([np.sum(w.weight**2 / m[w.node])]))[0])
        R = float(radius_of_overlap(dim, overlap))
        e = np.zeros(dim)
        g = np.asarray(fl.gravity, dtype=float)[:dim] if fl.gravity is not None else np.zeros(dim)
        if np.linalg.norm(g) > 0:
            e = g / np.linalg.norm(g)
        else:
            e[0] = 1.0
        # the continuum model of the same force, screened by the domain's cut only
        model = SelfInduced(dim)
        model.resize(1)
        beta = np.array([nu * si.k_domain2])
        one = np.ones((1, dim)) * e
        Ra, W0 = np.array([R]), np.zeros(1)
        u_m = np.empty(STEPS)
        for s in range(STEPS):
            last = None if s == 0 else (one, dt, Ra, W0, beta)
            u_m[s] = model.velocity(one, dt, Ra, W0, beta, rho, nu, last=last)[0][0] @ e
        # a force small enough for a linear answer: its flow 1e-6 of nu/h and h/dt
        f0 = 1e-6 * min(nu / h, h / dt) / max(abs(u_m[-1]), 1e-300)
        saved = fl.state_dict()
        inlet, outlets = fl.bcs.values, {k: float(c.value) for k, c in fl.outlet_pressure.items()}
        try:
            zero = np.zeros_like(inlet(fl.t))
            fl.bcs.values = lambda t: zero
            for c in fl.outlet_pressure.values():
                c.value = 0.0
            for f in (fl.w, fl.w_old, fl.w_older, fl.w_prev, fl.drag_coefficient, fl.pressure_drag,
                      fl.solid_flux, fl.solid_flux_drag, fl.solid_flux_pressure):  # fmt: skip
                if f is not None:
                    f.x.array[:] = 0.0
            for f in (fl.porosity, fl.porosity_old):
                if f is not None:
                    f.x.array[:] = 1.0
            fl.subscale.x.array[:] = 0.0
            force = cp.mesh_nodes.nodal_density(w.spread(f0 * e[None], m.size))
            cp.mesh_nodes.to_dg(fl.force_density, np.ascontiguousarray(force))
            fl.set_clock(fl.t, 0, dt)
            u_d = np.empty(STEPS)
            for s in range(STEPS):
                fl.step(dt)
                u_d[s] = self._total(w.sample(fl.v.x.array.reshape(-1, dim), 1))[0] @ e / f0
        finally:
            fl.bcs.values = inlet
            for k, c in fl.outlet_pressure.items():
                c.value = outlets[k]
            fl.load_state_dict(saved)
        self.probes += 1
        scale = 1.0 / (rho * R**dim)
        self.last_probe = (u_d.copy(), u_m.copy())
        return fit_mode((u_d - u_m) / scale, dt, nu / h**2)

    def state_dict(self) -> dict:
        """The table (plain arrays)."""
        return {"keys": self.keys.copy(), "values": self.values.copy()}

    def load_state_dict(self, state: dict | None) -> None:
        """Put back a :meth:`state_dict`; None (a checkpoint without it): an empty table."""
        if state is None:
            self.keys, self.values = np.zeros((0, 2), dtype=np.int64), np.zeros((0, 2))
            return
        self.keys = np.array(state["keys"], dtype=np.int64).reshape(-1, 2)
        self.values = np.array(state["values"], dtype=float).reshape(-1, 2)
