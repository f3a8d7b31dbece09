"""The grain time integrator: one NSCD step (Eq. 10) with sub-steps and splitting.

:class:`GrainSolver` advances a :class:`~gransuspension.grains.state.Grains`
set among :class:`~gransuspension.grains.boundaries.Boundaries`:

1. sub-steps: a step ``dt`` is cut into ``n`` equal parts when a grain (or a
   boundary) would move more than ``max_displacement`` times the smallest
   radius in one part, so that no contact is missed between detections;
2. in each part ``h``: contacts within the alert distance are detected,
   the free velocities ``u + h (g + f/m)`` are formed (Eq. 10, explicit
   external forces), the impulses of the previous step are the warm start,
   the contacts are solved (:mod:`~gransuspension.grains.nscd`: Anderson-
   accelerated Gauss-Seidel sweeps by default, or the paper's queue),
   and positions advance with the new velocities, ``q += h u``;
3. if the solve does not converge within ``max_sweeps`` solves per contact, the
   part is undone and done as two halves with half the tolerance, recursively,
   up to ``max_splits`` levels; past that the step goes on and the report says
   it did not converge.

Each call of :meth:`GrainSolver.step` returns a :class:`StepReport`.
"""

from __future__ import annotations

import math

import numpy as np

from gransuspension.grains.boundaries import KIND_GRAIN, Boundaries
from gransuspension.grains.anderson import working_margin
from gransuspension.grains.apgd import solve_contacts_apgd
from gransuspension.grains.contacts import contact_gaps, detect_contacts, warm_start
from gransuspension.grains.nscd import (
    QUEUE_BELOW,
    SWEEP_ABOVE,
    apply_impulses,
    grain_rows,
    pack_contacts,
    solve_contacts,
    solve_contacts_anderson,
    unpack_contacts,
)
from gransuspension.grains.records import ContactSet, StepReport, empty_contacts
from gransuspension.grains.state import Grains
from gransuspension.validation import invalid, number, real_array

#: the contact solvers :class:`GrainSolver` takes by name
CONTACT_SOLVERS = ("anderson", "queue", "apgd")

__all__ = ["GrainSolver", "StepReport", "ContactSet"]


def _speed_bound(u0: np.ndarray, u1: np.ndarray, relative: bool, reduce=None) -> float:
    """Largest grain speed [m/s] over a step that starts at ``u0`` and would end
    at ``u1``. ``relative``: measured from the velocity c at the centre of the
    velocities' bounding box (two grains then approach at most at twice this):
    without boundaries only relative motion makes contacts, so a cloud that
    moves as a whole (a drop, a sedimenting suspension) is not sub-stepped for
    its mean motion (Galilean invariance). ``reduce(value, op)`` (op "min" or
    "max") combines a rank's bounds with the other ranks' (None: one rank)."""
    reduce = reduce or (lambda v, op: v)
    dim = u0.shape[1]
    c = 0.0
    if relative:
        lo = np.minimum(u0.min(axis=0), u1.min(axis=0)) if len(u0) else np.full(dim, np.inf)
        hi = np.maximum(u0.max(axis=0), u1.max(axis=0)) if len(u0) else np.full(dim, -np.inf)
        c = 0.5 * (reduce(lo, "min") + reduce(hi, "max"))
    s2 = max(np.max(np.sum((u0 - c) ** 2, axis=1)), np.max(np.sum((u1 - c) ** 2, axis=1))) if len(u0) else 0.0
    return float(np.sqrt(reduce(float(s2), "max")))


def _friction_matrix(friction) -> np.ndarray:
    mu = np.atleast_2d(real_array("friction", friction))
    if mu.shape[0] != mu.shape[1] or not np.all(np.isfinite(mu)) or np.any(mu < 0):
        raise invalid("friction", friction,
                      "Coulomb coefficients >= 0 [-]: one number or a (materials x materials) table",
                      f"got shape {np.shape(friction)}")  # fmt: skip
    if not np.allclose(mu, mu.T):
        raise invalid("friction", mu.tolist(), "a symmetric (materials x materials) table of coefficients >= 0 [-]")
    return mu


class GrainSolver:
    """NSCD time integrator for grains among boundaries.

    Why one class of ~430 lines: one step (detection, warm start, packing,
    the contact solve, splitting, the overlap limit, the integration) reads
    and writes the same per-step state, which its checkpoints keep; the
    kernels are functions of :mod:`~gransuspension.grains.neighbours`,
    :mod:`~gransuspension.grains.contacts`, :mod:`~gransuspension.grains.nscd`
    and :mod:`~gransuspension.grains.anderson`.

    Parameters
    ----------
    grains: the grain set (modified in place by :meth:`step`).
    boundaries: walls, obstacles, planes (optional).
    gravity: acceleration vector [m/s^2], e.g. ``(0, -9.81)``.
    friction: grain-grain Coulomb coefficient ``mu_p``: a scalar, or a
        symmetric table indexed by the grains' ``material``. Grain-boundary
        friction is the boundary group's own.
    tolerance: geometric tolerance ``zeta`` of Eq. 15 [m] (the paper: 1e-6 m).
    max_sweeps: the queue gives up after ``max_sweeps`` times the number of
        contacts single-contact solves (then the part is split).
    max_splits: deepest recursive halving of a part that does not converge.
    alert: alert distance [m]: pairs closer than this at the start of a part
        are potential contacts. Default: adapted every step to
        ``4 v_max h`` (twice the largest relative displacement in a part),
        between ``0.05 r_min`` and ``2 max_displacement r_min``.
    max_displacement: sub-step so that no grain moves more than this fraction
        of the smallest radius in one part (0 < value <= 1).
    rotations: solve grain rotations. Default (None): only when some friction
        coefficient is positive (frictionless scenes skip them).
    overlap_recovery: fraction of an existing overlap (negative gap ``d``)
        pushed out within a step, in [0, 1]. For gaps ``d >= 0`` the normal law
        is always Algorithm 1's ``max(0, U_N - d/dt)``. Default 0: an
        overlapping pair may not approach further but is not pushed apart
        (as in MigFlow 1.4). 1 applies the law literally to ``d < 0`` too; the
        push-out velocity, up to ``zeta/dt``, then stays in the grains and a
        pile never comes to rest: measured on 400 poured 3 mm beads at
        zeta = 1e-6 m after 1.5 s, kinetic energy 8e-5 J/m and wall load 3 %
        above the weight with 1 (25 % off without ``verify``), against
        1.5e-9 J/m and 0.008 % with 0 (0.01 gives 1.5e-5 J/m, 0.3 %). The
        price of 0: overlaps made by impacts (the constant local frame of
        Eq. 10) stay, 1e-5 m (0.3 % of r) in that run.
    overlap_limit: overlaps deeper than this [m] are pushed back towards it,
        by at most ``tolerance`` per step (a push-out speed of at most
        ``tolerance / h``, the solver's own velocity tolerance, so that a
        resting pile is not stirred). Each converged step may leave an
        overlap of up to zeta that nothing else takes back: without a limit
        the overlaps of a resting pile creep (measured: 2e-6 to 5.5e-5 m over
        1 s of the 3D channel's rest at zeta = 1e-6 m). Default (None):
        ``5 * tolerance``; ``float("inf")`` turns it off. Tried and left: a
        split impulse (the solve with the push for the positions, the same
        solve continued without it for the velocities and wall loads). It
        halved the 3D channel's resting kinetic energy (1.8e-12 to 8.1e-13 J,
        median over the last second of the 5 s rest, with a queue hand-over
        near rest; see :mod:`~gransuspension.grains.anderson`), but the 2D
        Janssen column of ``tests/test_scenes.py`` settled nearer
        hydrostatic (deep sigma_yy 0.46 of hydrostatic against 0.38, y0
        0.15 m against 0.11 m): the push's small velocities are part of how
        a settling column mobilises its wall friction.
    verify: end the queue on a sweep over all contacts that confirms Eq. 15
        for every one (default). False stops when the queue empties, as the
        paper's algorithm does: cheaper, but the residual overlap then
        reaches several zeta (the sum of neighbours' sub-threshold changes).
        Only for ``solver="queue"``.
    solver: the contact solver. ``"anderson"`` (default): Gauss-Seidel
        sweeps with Anderson acceleration
        (:func:`~gransuspension.grains.nscd.solve_contacts_anderson`, over
        the contacts that carry an impulse or may close within the step:
        see benchmarks/flow.py and the README for its time against the
        queue's in the flowing 3D channel); ``"queue"``: the paper's queue
        Gauss-Seidel (:func:`~gransuspension.grains.nscd.solve_contacts`);
        ``"apgd"``: Nesterov-accelerated projected gradient
        (:func:`~gransuspension.grains.apgd.solve_contacts_apgd`: on the
        flowing 3D channel states 1.7-3.6 times Anderson's work and 1.4-3.1
        times its time, benchmarks/solvers.py; one rank only). All stop on
        the same test: a whole sweep with no contact changed by more than
        ``tolerance`` (Eq. 15).
    """

    def __init__(
        self,
        grains: Grains,
        boundaries: Boundaries | None = None,
        *,
        gravity=None,
        friction=0.0,
        tolerance: float = 1e-6,
        max_sweeps: int = 2000,
        max_splits: int = 4,
        alert: float | None = None,
        max_displacement: float = 0.25,
        rotations: bool | None = None,
        overlap_recovery: float = 0.0,
        overlap_limit: float | None = None,
        verify: bool = True,
        solver: str = "anderson",
    ):
        if not isinstance(grains, Grains):
            raise TypeError(f"grains must be a Grains, got {type(grains).__name__}")
        dim = grains.dim
        if boundaries is None:
            boundaries = Boundaries(dim)
        if boundaries.dim != dim:
            raise invalid("boundaries", f"Boundaries({boundaries.dim})", f"boundaries of the grains' dimension, {dim}")
        # numbers are numbers: text, booleans and None where a number is due are refused (real_array)
        g = np.zeros(dim) if gravity is None else real_array("gravity", gravity, shape=(dim,), unit="m/s^2")
        tolerance = float(real_array("tolerance", tolerance, shape=(), unit="m"))
        if not tolerance > 0:
            raise invalid("tolerance", tolerance, "a length > 0 [m]", "zeta of Eq. 15, e.g. 1e-6 m")
        max_sweeps = int(real_array("max_sweeps", max_sweeps, shape=(), integer=True))
        if max_sweeps < 1:
            raise invalid("max_sweeps", max_sweeps, "an integer >= 1")
        max_splits = int(real_array("max_splits", max_splits, shape=(), integer=True))
        if max_splits < 0:
            raise invalid("max_splits", max_splits, "an integer >= 0")
        max_displacement = float(real_array("max_displacement", max_displacement, shape=()))
        if not (0 < max_displacement <= 1):
            raise invalid("max_displacement", max_displacement, "a number in (0, 1] (a fraction of the radius)")
        overlap_recovery = float(real_array("overlap_recovery", overlap_recovery, shape=()))
        if not (0.0 <= overlap_recovery <= 1.0):
            raise invalid("overlap_recovery", overlap_recovery, "a number in [0, 1]")
        if alert is not None:
            alert = float(real_array("alert", alert, shape=(), unit="m"))
            if not alert > 0:
                raise invalid("alert", alert, "None or a distance > 0 [m]")
        if solver not in CONTACT_SOLVERS:
            raise invalid("solver", solver, f"one of {CONTACT_SOLVERS}")
        self.grains = grains
        self.boundaries = boundaries
        self.dim = dim
        self.gravity = g
        self.friction = _friction_matrix(friction)
        self.tolerance = float(tolerance)
        self.max_sweeps = int(max_sweeps)
        self.max_splits = int(max_splits)
        self.alert = alert
        self.max_displacement = float(max_displacement)
        self._rotations = rotations
        self.verify = bool(verify)
        self.solver = solver
        self.overlap_recovery = float(overlap_recovery)
        self.set_overlap_limit(overlap_limit)
        self.time = 0.0
        self.step_count = 0
        self.contacts = empty_contacts(dim, grains.n)
        self._prev = None  # (a, code, pn, pt, h, n_grains, revision) for the warm start
        grains.take_index_map()
        self._revision = grains.revision
        self.last_report: StepReport | None = None
        self._step_alert = 2.0 * self.max_displacement * (float(grains.r.min()) if grains.n else 1.0)

    # ------------------------------------------------------------ properties
    @property
    def rotations(self) -> bool:
        """Whether rotations are solved (see the constructor)."""
        if self._rotations is not None:
            return bool(self._rotations)
        wall_mu = [np.max(g.friction) for g in self.boundaries.groups]
        return bool(np.max(self.friction) > 0 or (wall_mu and max(wall_mu) > 0))

    def _alert(self) -> float:
        return self.alert if self.alert is not None else self._step_alert

    # ----------------------------------------------------------------- step
    def step(self, dt: float, forces=None) -> StepReport:
        """Advance by ``dt`` [s] with external ``forces`` (N, dim) [N] on the
        grains (besides gravity; 2D: N per metre), constant over the step.

        Returns the :class:`StepReport` of the step.
        """
        dt = number("dt", dt, 0, lo_open=True, unit="s")
        gr = self.grains
        n = gr.n
        if forces is None:
            f = np.zeros((n, self.dim))
        else:
            f = real_array("forces", forces, shape=(n, self.dim), unit="N")
        self._remap_warm_start()
        for grp in self.boundaries.groups:
            grp.impulse[:] = 0.0
            grp.dt = dt
        if self._reduce(n, "sum") == 0:  # nothing to solve: the clock and the moving boundaries go on
            self._move_boundaries(dt, self.boundaries.velocity(self.time))
            self.time += dt
            self.step_count += 1
            self.contacts = empty_contacts(self.dim, 0)
            self.last_report = StepReport(self.time, 0, 0, 0, 0.0, True, 0, 1, 0.0)
            return self.last_report
        invm = gr.inverse_mass
        accel = np.where(gr.fixed[:, None], 0.0, self.gravity[None, :] + f * invm[:, None])
        # sub-steps from the largest displacement the free velocities allow
        vmax = _speed_bound(gr.u, gr.u + dt * accel, not self.boundaries.groups, self._reduce)
        bv = self.boundaries.velocity(self.time)
        if len(bv):
            vmax += float(np.max(np.linalg.norm(bv, axis=1)))
        rmin = float(self._reduce(float(gr.r.min()) if n else np.inf, "min"))
        substeps = max(1, int(math.ceil(vmax * dt / (self.max_displacement * rmin))))
        h = dt / substeps
        # alert distance: twice the largest relative displacement of a part
        # with a safety factor of 2 (4 v h), at least 0.05 r_min, at most
        # 2 max_displacement r_min; a quiet packing lists only near contacts
        self._step_alert = min(2.0 * self.max_displacement * rmin, max(0.05 * rmin, 4.0 * vmax * h))
        stats = {"solves": 0, "converged": True, "splits": 0}
        for _ in range(substeps):
            self._advance(h, self.tolerance, 0, accel, invm, stats)
        self.step_count += 1
        c = self.contacts
        contacts = int(self._reduce(len(c), "sum"))
        report = StepReport(
            time=self.time,
            contacts=contacts,
            active=int(self._reduce(int(np.count_nonzero(c.pn > 0)), "sum")),
            solves=int(self._reduce(stats["solves"], "sum")),
            sweeps=self._reduce(stats.get("last_solves", 0), "sum") / max(contacts, 1),
            converged=stats["converged"],
            splits=stats["splits"],
            substeps=substeps,
            max_overlap=float(self._reduce(self._max_overlap(), "max")),
        )
        self.last_report = report
        return report

    def total_grains(self) -> int:
        """Number of grains over all the ranks that share them (collective when
        they are distributed)."""
        return int(self._reduce(self.grains.n, "sum"))

    def _working_margin(self, h, accel) -> float:
        """The Anderson solver's working-set margin [m/s]: ``WORKING_MARGIN``
        times the velocity the step's accelerations give over ``h`` (the larger
        of |g| and the grains' rms acceleration), the scale by which a contact
        is pushed towards closing within one step."""
        a = float(np.sqrt(np.mean(np.sum(accel * accel, axis=1)))) if len(accel) else 0.0
        return working_margin(h, max(float(np.linalg.norm(self.gravity)), a))

    def _reduce(self, value, op: str):
        """``value`` combined over the ranks that share the grains (op: "sum",
        "min" or "max"); on one rank, the value itself."""
        return value

    def _advance(self, h, zeta, depth, accel, invm, stats):
        gr = self.grains
        bd = self.boundaries
        u0 = gr.u.copy()
        w0 = gr.omega.copy()
        c = self.detect_contacts()
        m = len(c)
        # warm start: last step's impulses, scaled to this part's length
        if self._prev is not None and m:
            pa, pc, ppn, ppt, ph = self._prev
            S = gr.n + len(bd.entity_kind) + len(bd.plane_group)
            pn, pt = warm_start(c.a * S + c.code, pa * S + pc, ppn, ppt, c.normal, h / ph)
        else:
            pn, pt = np.zeros(m), np.zeros((m, self.dim))
        c.pn, c.pt, c.h = pn, pt, h
        # free velocities (Eq. 10), then the warm-start impulses
        gr.u += h * accel
        rot = self.rotations
        mu = self._contact_friction(c)
        bvel = bd.velocity(self.time)
        nb = c.kind != KIND_GRAIN
        omega = gr.omega.reshape(gr.n, -1)  # (N, 1) view in 2D
        # one row per grain (velocity, r x spin, 1/m, r^2/I), then one per boundary group
        G = grain_rows(gr.u, omega, invm, gr.inverse_inertia, gr.r, bvel.reshape(-1, self.dim), rot)
        gap = self._effective_gap(c.gap, zeta)
        C, ends = pack_contacts(c.a, c.code, c.kind, c.group, c.normal, gap, mu, pn, pt, G, gr.n, h)
        apply_impulses(C, ends, G)
        max_solves = self.max_sweeps * max(m, 1)
        if self.solver == "anderson":
            solves, ok = solve_contacts_anderson(C, ends, G, zeta / h, max_solves, queue_below=QUEUE_BELOW[self.dim],
                                                 margin=self._working_margin(h, accel))  # fmt: skip
        elif self.solver == "apgd":
            solves, ok = solve_contacts_apgd(C, ends, G, zeta / h, max_solves)
        else:
            solves, ok = solve_contacts(
                C, ends, G, zeta / h, max_solves, self.verify, SWEEP_ABOVE, QUEUE_BELOW[self.dim]
            )
        if self._split_unconverged(ok, solves, h, zeta, depth, accel, invm, stats, u0, w0):
            return
        unpack_contacts(C, pn, pt)
        gr.u[:] = G[: gr.n, : self.dim]
        omega[:] = G[: gr.n, self.dim : self.dim + omega.shape[1]] / gr.r[:, None]
        # positions (Eq. 10: q^{n+1} = q^n + h u^{n+1}); fixed grains move at their prescribed u
        gr.x += h * gr.u
        if len(bvel):
            self._move_boundaries(h, bvel)
            if np.any(nb):
                imp = c.pn[nb, None] * c.normal[nb] + c.pt[nb]
                acc = np.zeros((len(bd.groups), self.dim))
                np.add.at(acc, c.group[nb], imp)
                for i, grp in enumerate(bd.groups):
                    grp.impulse += acc[i]
        self.time += h
        self.contacts = c
        self._prev = (c.a, c.code, pn, pt, h)

    def _split_unconverged(self, ok, solves, h, zeta, depth, accel, invm, stats, u0, w0) -> bool:
        """Count a part's solves; if it did not converge (``ok`` False) and may
        still split, undo it (velocities back to ``u0``, ``w0``) and do it as
        two halves with half the tolerance: True (the part is done). Past
        ``max_splits`` the step goes on, reported not converged."""
        stats["solves"] += solves
        stats["last_solves"] = solves
        if not ok and depth < self.max_splits:
            self.grains.u[:] = u0
            self.grains.omega[:] = w0
            stats["splits"] = max(stats["splits"], depth + 1)
            for _ in range(2):
                self._advance(0.5 * h, 0.5 * zeta, depth + 1, accel, invm, stats)
            return True
        if not ok:
            stats["converged"] = False
        return False

    def _move_boundaries(self, h: float, bvel: np.ndarray) -> None:
        """Advance the moving boundary groups by ``h`` [s] at their velocities ``bvel`` (groups, dim) [m/s]."""
        for i, grp in enumerate(self.boundaries.groups):
            if grp.velocity is not None:
                grp.displacement += h * bvel[i]

    @property
    def overlap_limit(self) -> float:
        """Overlaps deeper than this [m] are pushed back (see the constructor)."""
        return 5.0 * self.tolerance if self._overlap_limit is None else float(self._overlap_limit)

    def set_overlap_limit(self, limit: float | None) -> None:
        """Set the overlap limit [m] (None: ``5 * tolerance``; inf: none)."""
        if limit is not None:
            limit = float(real_array("overlap_limit", limit, shape=(), unit="m", finite=False))
            if not limit > 0:
                raise invalid("overlap_limit", limit, "None, a length > 0 [m] or inf (no limit)")
        self._overlap_limit = limit

    def _effective_gap(self, gap: np.ndarray, zeta: float) -> np.ndarray:
        """The gap the normal law sees: overlaps scaled by ``overlap_recovery``,
        and those deeper than ``overlap_limit`` pushed back by at most ``zeta``."""
        if self.overlap_recovery == 1.0:
            return gap
        scaled = np.where(gap < 0, self.overlap_recovery * gap, gap)
        limit = self.overlap_limit
        if not math.isfinite(limit):
            return scaled
        excess = np.maximum(gap + limit, -zeta)  # < 0 only beyond the limit
        return np.where(gap < -limit, np.minimum(scaled, excess), scaled)

    def _contact_friction(self, c: ContactSet, material: np.ndarray | None = None) -> np.ndarray:
        """Friction coefficient of each contact of ``c`` (``material``: the
        grains' that ``c`` indexes, default this solver's grains')."""
        mat = self.grains.material if material is None else material
        nmat = max(int(mat.max()) + 1 if len(mat) else 1, self.friction.shape[0])
        table = self.friction
        if table.shape[0] == 1 and nmat > 1:
            table = np.full((nmat, nmat), table[0, 0])
        elif table.shape[0] < nmat:
            raise invalid("friction", f"a {table.shape[0]}x{table.shape[0]} table",
                          f"a table with a row and column for each grain material, 0 to {nmat - 1}")  # fmt: skip
        mu = np.empty(len(c))
        gg = c.kind == KIND_GRAIN
        ma = mat[c.a]
        mu[gg] = table[ma[gg], mat[c.code[gg]]]
        if np.any(~gg):
            wall = self.boundaries.friction_table(nmat)
            mu[~gg] = wall[c.group[~gg], ma[~gg]]
        return mu

    def detect_contacts(self, x=None, r=None, fixed=None) -> ContactSet:
        """The potential contacts (a :class:`ContactSet`, gaps [m]) within the
        alert distance among grains at ``x`` (n, dim) [m] of radii ``r`` (n,)
        [m], ``fixed`` (n,) (default: this solver's grains, now) and with the
        boundaries; collective when the grains are distributed."""
        gr = self.grains
        if x is None:
            x, r, fixed = gr.x, gr.r, gr.fixed
        bd = self.boundaries
        alert = self._alert()
        rmax = float(self._reduce(float(r.max()) if len(r) else 0.0, "max"))
        grid = bd.grid(rmax + alert)
        disp = bd.displacement() if bd.groups else np.zeros((1, self.dim))
        pg = bd.plane_group if len(bd.plane_group) else np.zeros(0, dtype=np.int64)
        cap = getattr(self, "_capacity", 8 * len(r) + 64)
        while True:
            out = detect_contacts(
                x, r, fixed, alert, cap,
                bd.points, bd.entity_kind, bd.entity_nodes, bd.entity_group,
                *grid, disp, bd.plane_point, bd.plane_normal, pg,
            )  # fmt: skip
            if out[-1] >= 0:
                break
            cap = int(1.5 * -out[-1]) + 64
        self._capacity = max(cap, int(1.25 * out[-1]) + 64)
        a, code, kind, group, normal, gap, _ = out
        return ContactSet(
            a, code, kind, group, normal, gap, np.zeros(len(a)), np.zeros((len(a), self.dim)), 1.0, len(r)
        )

    def _max_overlap(self) -> float:
        c = self.contacts
        if len(c) == 0:
            return 0.0
        bd = self.boundaries
        disp = bd.displacement() if bd.groups else np.zeros((1, self.dim))
        gaps = contact_gaps(
            self.grains.x, self.grains.r, c.a, c.code, c.kind, bd.points, bd.entity_nodes, disp,
            bd.entity_group, bd.plane_point, bd.plane_normal, bd.plane_group,
        )  # fmt: skip
        return float(max(0.0, -gaps.min()))

    def _remap_warm_start(self) -> None:
        """After grains were added or removed, renumber the stored contacts."""
        gr = self.grains
        if gr.revision == self._revision:
            return
        if self._prev is None:
            gr.take_index_map()
            self._revision = gr.revision
            return
        mp = gr.take_index_map()
        pa, pc, ppn, ppt, ph = self._prev
        n_old = len(mp)
        keep_a = mp[pa]
        grain = pc < n_old
        code = np.where(grain, mp[np.minimum(pc, n_old - 1)], pc - n_old + gr.n)
        ok = (keep_a >= 0) & (~grain | (code >= 0))
        self._prev = (keep_a[ok], code[ok], ppn[ok], ppt[ok], ph)
        self._revision = gr.revision

    # ------------------------------------------------------------- outputs
    def contact_forces(self):
        """Grain-grain contact network of the last step: (a, b, force (M, dim) [N])
        with only active contacts; the force is the one on ``b``."""
        c = self.contacts
        sel = (c.kind == KIND_GRAIN) & (c.pn > 0)
        return c.a[sel], c.code[sel], c.force[sel]

    def output_view(self):
        """What the grain output writes (``.grains``, ``.time``,
        :meth:`contact_forces`): this solver; a distributed one gathers its
        grains by id to rank 0 (collective)."""
        return self

    # ---------------------------------------------------------- checkpoints
    def state_dict(self) -> dict:
        """The whole state of the solver between steps (copies, plain NumPy
        arrays, numbers and dicts): its grains' and boundaries'
        (:meth:`Grains.state_dict`, :meth:`Boundaries.state_dict`), time and
        step count, the last contact set and the warm-start impulses, the
        adapted alert distance, the last report, the contact solver and the
        overlap limit."""
        import dataclasses

        from gransuspension.checkpoint import plain_record

        c = self.contacts
        return {
            "grains": self.grains.state_dict(),
            "boundaries": self.boundaries.state_dict(),
            "time": float(self.time),
            "step_count": int(self.step_count),
            "step_alert": float(self._step_alert),
            "prev": None if self._prev is None else [np.copy(v) if isinstance(v, np.ndarray) else v
                                                     for v in self._prev],
            "contacts": {f.name: np.copy(getattr(c, f.name)) if isinstance(getattr(c, f.name), np.ndarray)
                         else getattr(c, f.name) for f in dataclasses.fields(c)},
            "last_report": plain_record(self.last_report),
            "revision": int(self._revision),
            "solver": str(self.solver),
            "overlap_limit": self._overlap_limit,
        }  # fmt: skip

    def load_state_dict(self, state: dict) -> None:
        """Put back a :meth:`state_dict`: the run goes on as if it had not
        stopped (the contact solver and the overlap limit come back too: they
        shape the trajectory). ValueError, with nothing changed, when the
        state is not of these grains and boundaries."""
        if "rows" in state["grains"]:  # a distributed solver's pieces (read from a checkpoint)
            from gransuspension.grains.distributed import whole_state

            state = whole_state(state)
        self.boundaries.check_state_dict(state["boundaries"])
        if state["grains"]["dim"] != self.dim:
            raise ValueError(f"grain solver state: {state['grains']['dim']}D grains, the solver is {self.dim}D")
        if state["solver"] not in CONTACT_SOLVERS:
            raise ValueError(f"grain solver state: contact solver {state['solver']!r}, allowed {CONTACT_SOLVERS}")
        try:
            contacts = ContactSet(**{k: np.copy(v) if isinstance(v, np.ndarray) else v
                                     for k, v in state["contacts"].items()})  # fmt: skip
            report = None if state["last_report"] is None else StepReport(**state["last_report"])
        except TypeError as e:
            raise ValueError(f"grain solver state: contacts or report of another layout ({e})") from None
        self.grains.load_state_dict(state["grains"])
        self.boundaries.load_state_dict(state["boundaries"])
        self.time = float(state["time"])
        self.step_count = int(state["step_count"])
        self._step_alert = float(state["step_alert"])
        prev = state["prev"]
        self._prev = None if prev is None else tuple(np.copy(v) if isinstance(v, np.ndarray) else v for v in prev)
        self.contacts = contacts
        self.last_report = report
        self._revision = int(state["revision"])
        self.solver = state["solver"]
        self.set_overlap_limit(state["overlap_limit"])
