"""The part the drag scenes share: building, running and measuring a drag run.

:class:`DragScene` builds the grains' mesh walls, the optional fluid and the
:class:`~gransuspension.simulation.Simulation` from a
:class:`~gransuspension.scenes.params.SceneParams`, runs it while recording the
drag on the cylinder (Eq. 24), the fluid's own force and the stress field
(Eq. 25), and summarises the run (Eq. 26-34). The channel and the hopper
(:mod:`~gransuspension.scenes.channel`, :mod:`~gransuspension.scenes.hopper`)
add their geometry and their management of the flow.

Geometry (both scenes): x across, y up, z along the cylinder (3D). The
cylinder is the regular octagon (``sides``) inscribed in the circle of
diameter D, a prism across the whole depth in 3D. SI units; 2D forces per
metre of depth (N/m).
"""

from __future__ import annotations

import time

import numpy as np
from mpi4py import MPI

from gransuspension import provenance
from gransuspension.scenes.params import MAX_SCENE_GRAINS, SceneParams
from gransuspension.scenes.records import DragRun, StressSnapshot
from gransuspension.validation import invalid, number

__all__ = ["DragScene"]


class DragScene:
    """Common part of :func:`channel_scene` and :func:`hopper_scene`: the grains,
    boundaries, optional fluid, the :class:`~gransuspension.simulation.Simulation`,
    and the measurements of a drag run.

    Attributes: ``simulation``, ``solver`` (GrainSolver), ``grains``,
    ``boundaries``, ``fluid`` (None when dry), ``cylinder`` (the boundary
    group name of the obstacle, "cylinder"), ``geometry`` (dict of the
    numbers the measurement needs, SI: ``width``, ``depth`` (3D) or None,
    ``D``, ``x_c``, ``y_c`` (cylinder centre), ``H`` (initial column top),
    ``y_floor`` (bottom of the free grains' column), ``radius``,
    ``cylinder_area``, ...), ``params`` (every parameter, resolved), ``dim``.
    """

    kind = "scene"

    # ------------------------------------------------------------ building
    def _adopt(self, params: SceneParams, kind: type) -> None:
        """Take the scene's parameters (a ``kind`` instance, checked when it was
        made): ``parameters`` the resolved set, ``params`` its plain dict."""
        if not isinstance(params, kind):
            raise invalid("params", params, f"a {kind.__name__} (or None: the defaults)")
        self.parameters = params.resolved()
        self.params = self.parameters.as_dict()
        self.dim = self.parameters.dim
        self.immersed = self.parameters.immersed
        self.rng = np.random.default_rng(self.parameters.seed)

    def _grain_count(self, fits: float) -> int:
        """The number of free grains: ``n_grains``, or the ``fits`` grains the
        column of ``fill_height`` holds at the scene's packing fraction; an
        ``n_grains`` larger than that is refused (it would raise the column
        above ``fill_height`` and grow the domain with it)."""
        p = self.params
        fits = int(round(fits))
        rmax = p["radius"] * (1 + p["polydispersity"])
        section = p["width"] * (p["depth"] if self.dim == 3 else 1.0)
        bed = p.get("bed_thickness", 0.0) * section / (2.1 * rmax) ** self.dim
        if p["n_grains"] is None and fits + bed > MAX_SCENE_GRAINS:
            raise invalid("radius", p["radius"], f"a radius for which the scene holds at most {MAX_SCENE_GRAINS:.0e} "
                       f"grains: radius={p['radius']:g} m with fill_height={p['fill_height']:g} m and width="
                       f"{p['width']:g} m makes ~{fits + bed:.2g} (radii are in metres; or give n_grains)")  # fmt: skip
        if p["n_grains"] is None:
            return fits
        if p["n_grains"] > fits:
            raise invalid("n_grains", p["n_grains"], f"at most {fits}, the grains a column of fill_height="
                       f"{p['fill_height']:g} m holds (give a larger fill_height for more grains)")  # fmt: skip
        return int(p["n_grains"])

    def _radii(self, n):
        p = self.params
        r, s = p["radius"], p["polydispersity"]
        return self.rng.uniform(1 - s, 1 + s, n) * r

    def _lattice(self, y_start, n, inside, y_stop=np.inf, stagger=False):
        """Up to ``n`` loose lattice sites from ``y_start`` up (rows of spacing
        2.1 r_max; 2D square rows randomly shifted, 3D square layers staggered
        body-centred, 2.1 r_max / sqrt(2) apart), kept where
        ``inside(xy) `` holds; stops at ``y_stop``. Returns (sites, dim)."""
        p = self.params
        dim = self.dim
        rmax = p["radius"] * (1 + p["polydispersity"])
        s = 2.1 * rmax
        W = p["width"]
        L = p["depth"] if dim == 3 else None
        xs = np.arange(1.05 * rmax, W - 1.05 * rmax + 1e-12, s)
        zs = np.arange(1.05 * rmax, L - 1.05 * rmax + 1e-12, s) if dim == 3 else np.zeros(1)
        out = []
        count, row, y = 0, 0, y_start
        dy = s if dim == 2 else s / np.sqrt(2.0)  # 3D: staggered (body-centred) layers, packing 0.55
        while count < n and y < y_stop:
            # square rows, each shifted by a random fraction of the spacing: the
            # lattice collapses into a disordered packing (a staggered one would
            # settle into a crystal that carries the weight straight down)
            if stagger:  # rows shifted by 0 and s/2 in turn: no gap a grain passes (the bed)
                shift = 0.5 * s * (row % 2) if dim == 2 else 0.0
            else:
                shift = self.rng.uniform(0.0, 0.5 * s) if dim == 2 else 0.0
            xr = xs + shift
            xr = xr[xr <= W - 1.05 * rmax]
            if dim == 2:
                pts = np.column_stack([xr, np.full(len(xr), y)])
                ok = inside(pts)
                sites = pts[ok]
            else:
                off = 0.5 * s if row % 2 else 0.0
                X, Z = np.meshgrid(xr + off, zs + off, indexing="ij")
                X, Z = X.ravel(), Z.ravel()
                keep = (X <= W - 1.05 * rmax) & (Z <= L - 1.05 * rmax)
                X, Z = X[keep], Z[keep]
                pts = np.column_stack([X, np.full(len(X), y)])
                ok = inside(pts)
                sites = np.column_stack([X[ok], np.full(int(ok.sum()), y), Z[ok]])
            out.append(sites)
            count += len(sites)
            row += 1
            y += dy
        sites = np.vstack(out) if out else np.zeros((0, dim))
        sites = sites[:n]
        jitter = self.rng.uniform(-0.04, 0.04, sites.shape) * rmax
        return sites + jitter

    def _clear_of_cylinder(self, pts, margin):
        g = self.geometry
        if not self.params.get("cylinder", True):
            return np.ones(len(pts), dtype=bool)
        d = np.linalg.norm(pts[:, :2] - np.array([g["x_c"], g["y_c"]]), axis=1)
        return d > 0.5 * g["D"] + margin

    def _finish(self, mesh_builder, boundary_names, fluid_boundaries=None, extra_boundaries=None, guards=None):
        """Mesh (gmsh), grain boundaries, solver, fluid, simulation."""
        import gmsh

        from gransuspension import Boundaries, GrainSolver
        from gransuspension.simulation import Simulation

        p = self.params
        dim = self.dim
        comm = MPI.COMM_WORLD
        immersed = self.immersed
        if comm.rank == 0 or not immersed:
            mesh_builder()
        walls = Boundaries(dim)
        if comm.rank == 0 or not immersed:
            friction = {"walls": p["mu_w"], "cylinder": p["mu_w"] if p["mu_c"] is None else p["mu_c"]}
            if boundary_names:
                walls.add_gmsh(boundary_names, friction={n: friction[n] for n in boundary_names if n in friction})
        if extra_boundaries is not None:
            extra_boundaries(walls)
        self.boundaries = walls
        self.fluid = None
        self._fluid_forms = None
        if immersed:
            from gransuspension.fluid import FluidSolver, read_mesh

            md = read_mesh(gmsh, comm, gdim=dim)
            self.mesh_data = md
            gvec = [0.0] * dim
            gvec[1] = -p["gravity"]
            self.fluid = FluidSolver(md, density=p["fluid_density"], viscosity=p["fluid_viscosity"],
                                     boundaries=fluid_boundaries, gravity=gvec, varying_porosity=True,
                                     interaction=True, field_degree=1, mass_source=p["mass_source"],
                                     solver=p["fluid_solver"])  # fmt: skip
            if "cylinder" in md.physical_groups:
                self._fluid_forms = self._cylinder_force_forms(md)
        if gmsh.isInitialized():
            if p.get("mesh_path"):
                gmsh.write(str(p["mesh_path"]))
            gmsh.finalize()
        if immersed and comm.size > 1:  # the grain boundaries of rank 0's mesh, whole, on every rank
            walls = self.boundaries = comm.bcast(walls if comm.rank == 0 else None, root=0)
        gravity = np.zeros(dim)
        gravity[1] = -p["gravity"]
        self.solver = GrainSolver(self.grains, walls, gravity=gravity, friction=p["mu_p"], tolerance=p["tolerance"])
        self.simulation = Simulation(self.solver, self.fluid, output=p["output"], output_every=p["output_every"],
                                     progress_every=p["progress_every"], guards=guards,
                                     fluid_volume_factor=p["fluid_volume_factor"],
                                     validate=not (immersed and getattr(self, "grains_outside_fluid",
                                                                        False)),
                                     checkpoint_every=p["checkpoint_every"],
                                     checkpoint_dir=p["checkpoint_dir"])  # fmt: skip
        self.cylinder = "cylinder" if p.get("cylinder", True) else None
        self._record = self._new_record()
        self.simulation.attach("scene", self)  # the scene's state goes into the checkpoints

    def _cylinder_force_forms(self, md):
        """UFL facet integrals of the fluid's traction on the cylinder (one per
        component): ``int (p_d n - 2 eta phi d(v/phi) n) ds`` with the mesh's
        outward normal n (into the cylinder) and the dynamic pressure
        ``p_d = p - rho g.x`` (the hydrostatic part, the cylinder's buoyancy
        ``-rho_f g A``, is left out: it is no flow force)."""
        import dolfinx
        import ufl

        fl = self.fluid
        mesh = fl.mesh
        tag = md.physical_groups["cylinder"].tag
        ds = ufl.Measure("ds", domain=mesh, subdomain_data=md.facet_tags)(tag)
        n = ufl.FacetNormal(mesh)
        x = ufl.SpatialCoordinate(mesh)
        g = ufl.as_vector([float(c) for c in fl.gravity])
        pd = fl.p - fl.density * ufl.dot(g, x)
        phi = fl.porosity
        tau = 2.0 * fl.viscosity * phi * ufl.sym(ufl.grad(fl.v / phi))
        traction = pd * n - ufl.dot(tau, n)
        return [dolfinx.fem.form(traction[i] * ds) for i in range(self.dim)]

    def fluid_velocity(self) -> float | None:
        """Mean interstitial fluid velocity downward [m/s] in a band from one to
        three D above the cylinder (below the fluid's top): ``-int v_y / int phi``
        over the band (the grains' mean velocity V when the fluid is carried
        along without slip); None when dry."""
        if self.fluid is None:
            return None
        import dolfinx
        import ufl

        if getattr(self, "_band_forms", None) is None:
            g = self.geometry
            fl = self.fluid
            x = ufl.SpatialCoordinate(fl.mesh)
            lo = g["y_c"] + g["D"]
            hi = min(g["y_c"] + 3 * g["D"], g.get("fluid_top") or np.inf)
            if hi <= lo:
                lo, hi = g["y_c"] - 1.5 * g["D"], g["y_c"] - 0.5 * g["D"]
            band = ufl.conditional(ufl.And(ufl.ge(x[1], lo), ufl.le(x[1], hi)), 1.0, 0.0)
            self._band_forms = (dolfinx.fem.form(band * fl.v[1] * ufl.dx),
                                dolfinx.fem.form(band * fl.porosity * ufl.dx))  # fmt: skip
        comm = self.fluid.comm
        a, b = (comm.allreduce(dolfinx.fem.assemble_scalar(f), op=MPI.SUM) for f in self._band_forms)
        return float(-a / b) if b > 0 else float("nan")

    def fluid_force(self) -> np.ndarray | None:
        """The fluid's own force on the cylinder now (dim,) [N] (2D: N/m), without
        buoyancy (see :meth:`_cylinder_force_forms`); None when dry."""
        if self._fluid_forms is None:
            return None
        import dolfinx

        comm = self.fluid.comm
        return np.array([comm.allreduce(dolfinx.fem.assemble_scalar(f), op=MPI.SUM) for f in self._fluid_forms])

    # ----------------------------------------------------------- measuring
    def stress_snapshot(self) -> StressSnapshot:
        """Eq. 25 on the grid of spacing sqrt(2) d over the column, its width
        average, the Janssen fit above the cylinder and P at the cylinder."""
        from gransuspension import analysis

        p, g = self.params, self.geometry
        gr = self.grains
        if self.solver.contacts.n_grains != gr.n:
            raise RuntimeError("stress_snapshot: grains were added or removed since the last step; "
                               "take it right after a step")  # fmt: skip
        d = 2.0 * p["radius"]
        free = ~gr.fixed
        y_free = gr.x[free, 1]
        top = float(np.quantile(y_free, 0.99)) + p["radius"] if y_free.size else g["H"]
        lo = [0.0, g["y_floor"]] + ([0.0] if self.dim == 3 else [])
        hi = [p["width"], max(top, g["y_floor"] + d)] + ([p["depth"]] if self.dim == 3 else [])
        grid = analysis.regular_grid(lo, hi, d)
        sigma = analysis.stress_from_solver(self.solver, grid.points, d)
        if self.cylinder is not None:
            inside = np.linalg.norm(grid.points[:, :2] - [g["x_c"], g["y_c"]], axis=1) < 0.5 * g["D"]
            sigma[inside] = np.nan
        # the width-averaged profile: Eq. 25 on a grid four times denser (spacing
        # d/2, the same volumes, overlapping) averaged over the width and over
        # rows one d high: the slab average of the same stress, less noisy
        fine = analysis.regular_grid(lo, hi, d, spacing=0.5 * d)
        sf = analysis.stress_from_solver(self.solver, fine.points, d)
        if self.cylinder is not None:
            near = np.linalg.norm(fine.points[:, :2] - [g["x_c"], g["y_c"]], axis=1) < 0.5 * g["D"]
            sf[near] = np.nan
        edges = np.arange(g["y_floor"], hi[1] + 0.5 * d, d)
        if edges.size < 2:
            edges = np.array([g["y_floor"], hi[1]])
        y, syy, _ = analysis.width_averaged_profile(fine.points, sf[:, 1, 1], bins=edges)
        _, sxx, _ = analysis.width_averaged_profile(fine.points, sf[:, 0, 0], bins=edges)
        # packing fraction of the column between the floor and the top, cylinder left out
        area = p["width"] * (top - g["y_floor"]) * (p["depth"] if self.dim == 3 else 1.0)
        if self.cylinder is not None:
            area -= g["cylinder_area"] * (p["depth"] if self.dim == 3 else 1.0)
        sel = free & (gr.x[:, 1] >= g["y_floor"]) & (gr.x[:, 1] <= top)
        phi = float(gr.volume[sel].sum() / area) if area > 0 else float("nan")
        y_lo = g["y_floor"] + d
        if self.cylinder is not None:
            y_lo = max(y_lo, g["y_c"] + 0.5 * g["D"] + g["D"])
        y_hi = top - d
        snap = StressSnapshot(self.simulation.time, grid.points, grid.shape, grid.axes, grid.spacing, sigma,
                              y, syy, sxx, top, phi, (y_lo, y_hi))  # fmt: skip
        rows = (y >= y_lo) & (y <= y_hi) & np.isfinite(syy)
        if rows.sum() >= 4:
            L = p["depth"] if self.dim == 3 else None
            try:
                # the rows reach the free surface: no top load (Q0 = 0, Eq. 26 alone;
                # a free Q0 makes the fit degenerate on columns ~1-2 y0 tall)
                fit = analysis.fit_janssen(y[rows], syy[rows], top, fit_Q0=False)
            except ValueError:
                fit = None
            snap.fit = fit
            if fit is not None and fit.y0 > 0:
                deep = rows & (top - y >= fit.y0)
                use = deep if deep.sum() >= 2 else rows
                K = float(np.mean(sxx[use]) / np.mean(syy[use])) if np.mean(syy[use]) > 0 else float("nan")
                snap.K = K
                if np.isfinite(K) and K > 0:
                    snap.mu_w_eff = float(analysis.janssen_wall_friction(fit.y0, K, p["width"], p["radius"], L))
                if self.cylinder is not None:
                    snap.P = float(analysis.janssen_profile(g["y_c"], top, fit.y0, fit.sigma0, Q0=fit.Q0))
        return snap

    # ------------------------------------------------------------- running
    def _start_flow(self):  # pragma: no cover - overridden
        raise NotImplementedError

    def _manage(self):  # pragma: no cover - overridden
        """Per-step bookkeeping after a step (freeze, remove, reload)."""
        raise NotImplementedError

    def run(self, t_end: float | None = None, dt: float | None = None, callback=None, *,
            sample_every: int = 20) -> DragRun:  # fmt: skip
        """Run to ``t_end`` [s] (default ``t_rest + t_flow``) with steps ``dt``
        [s] (default the scene's), recording the drag on the cylinder every
        step (Eq. 24: ``Boundaries.force``), the fluid's own force (immersed),
        the grain count, the stress field at the end of the rest (static)
        and at the end (flowing), and the mean grain velocity on the grid
        every ``sample_every`` steps of the flowing window (Eq. 37 shear
        rate). ``callback(scene, info)`` after each step. Returns a
        :class:`DragRun` whose ``summary`` holds the measurements.

        The recordings belong to the scene (:meth:`state_dict`): a second call
        goes on from where the first stopped, and a scene restarted from a
        checkpoint (:meth:`restart`) goes on with the samples recorded before
        it, so that its summary is the uninterrupted run's. The run takes whole
        steps of ``dt`` up to the last at or before ``t_end``."""
        from gransuspension import analysis

        p = self.params
        number("sample_every", sample_every, 1, integer=True)
        if callback is not None and not callable(callback):
            raise invalid("callback", callback, "a callable callback(scene, info) or None")
        t_end = p["t_rest"] + p["t_flow"] if t_end is None else number("t_end", t_end, unit="s")
        dt = p["dt"] if dt is None else number("dt", dt, 0, lo_open=True, unit="s")
        if t_end <= self.simulation.time:
            raise invalid("t_end", t_end, f"a time after the present one ({self.simulation.time:g} s)")
        rec = self._record
        times, drag, ffl, count, conv = rec["times"], rec["drag"], rec["fluid_force"], rec["count"], rec["converged"]
        fluid_speed = rec["fluid_speed"]
        tic = time.perf_counter()
        if not self.flowing and self.simulation.time >= p["t_rest"] - 1e-12:
            if self.static is None:
                self.static = self.stress_snapshot()
            self._start_flow()

        def after(sim, info):
            t = sim.time
            times.append(t)
            drag.append(self.boundaries.force(self.cylinder) if self.cylinder else np.zeros(self.dim))
            if self.fluid is not None:
                f = self.fluid_force()
                ffl.append(f if f is not None else np.full(self.dim, np.nan))
            count.append(self.grains.n - int(np.count_nonzero(getattr(self, "_parked", ()))))
            conv.append(bool(info.grains.converged))
            if not self.flowing and t >= p["t_rest"] - 1e-9 * max(1.0, p["t_rest"]):
                self.static = self.stress_snapshot()
                self._start_flow()
            elif self.flowing:
                if sim.steps_until(t_end, dt) == 0:  # the last step: before grains are removed
                    rec["flowing"] = self.stress_snapshot()
                self._manage()
                rec["k"] += 1
                if self._grid is not None and rec["k"] % sample_every == 0 and t >= self.window[0]:
                    v, c = analysis.grain_velocity_grid(self._grid.points, self.grains.x, self.grains.u,
                                                        2.0 * p["radius"])  # fmt: skip
                    v = np.where(c[:, None] > 0, v, 0.0)
                    if rec["vel_sum"] is None:
                        rec["vel_sum"], rec["vel_n"] = np.zeros_like(v), np.zeros(len(v))
                    rec["vel_sum"] += v * c[:, None]
                    rec["vel_n"] += c
                    if self.fluid is not None:
                        fluid_speed.append(self.fluid_velocity())
            if callback is not None:
                callback(self, info)

        self.simulation.run(t_end, dt, callback=after)
        self.simulation.close()
        run = DragRun(np.array(times), np.array(drag).reshape(-1, self.dim),
                      np.array(ffl).reshape(-1, self.dim) if self.fluid is not None else None,
                      np.array(count), np.array(conv, dtype=bool), static=self.static)  # fmt: skip
        if self.flowing:
            run.flowing = rec["flowing"]
            vel_sum, vel_n = rec["vel_sum"], rec["vel_n"]
            if vel_sum is not None:
                with np.errstate(invalid="ignore", divide="ignore"):
                    run.velocity = np.where(vel_n[:, None] > 0, vel_sum / np.maximum(vel_n, 1)[:, None], np.nan)
                run.shear_rate = analysis.shear_rate_grid(run.velocity, self._grid.shape, self._grid.spacing)
        self.wall_seconds = self.wall_seconds + time.perf_counter() - tic
        self.fluid_speed = float(np.nanmean(fluid_speed)) if fluid_speed else float("nan")
        self.last_run = run
        run.summary = self.summary(run)
        run.provenance = {"scene": self.kind, "parameters": self.parameters.as_dict(), **provenance.stamp()}
        return run

    # --------------------------------------------------------- checkpoints
    @staticmethod
    def _new_record() -> dict:
        """What :meth:`run` records, kept over its calls (a second call goes on
        recording: ``run(t1)`` then ``run(t2)`` records what ``run(t2)`` does)."""
        return {"times": [], "drag": [], "fluid_force": [], "count": [], "converged": [], "fluid_speed": [],
                "vel_sum": None, "vel_n": None, "k": 0, "flowing": None}  # fmt: skip

    #: the scene's own state besides the grains, boundaries and fluid (those
    #: are the simulation's): the phase and counters of the subclasses
    _STATE = ("flowing", "measured_speed", "_speed", "wall_seconds", "removed", "reloaded")

    @staticmethod
    def _snapshot_state(snap):
        if snap is None:
            return None
        from gransuspension.checkpoint import plain_record

        d = plain_record(snap)
        d["fit"] = plain_record(snap.fit)
        return d

    @staticmethod
    def _snapshot_from_state(d):
        if d is None:
            return None
        from gransuspension.analysis import JanssenFit

        d = dict(d)
        fit = d.pop("fit")
        return StressSnapshot(**d, fit=None if fit is None else JanssenFit(**fit))

    def state_dict(self) -> dict:
        """The scene's own state, plain data: its phase (``flowing``), the
        static stress snapshot, everything :meth:`run` recorded (drag samples,
        grain counts, the flowing snapshot, the velocity sums), the counters
        of its management (removed, reloaded, parked grains...) and its random
        generator (reloads draw from it). The grains, boundaries and fluid are
        the :class:`~gransuspension.simulation.Simulation`'s; the scene
        attaches itself to it, so its checkpoints hold both."""
        rec = self._record
        out = {k: (np.copy(v) if isinstance(v, np.ndarray) else (list(v) if isinstance(v, list) else v))
               for k, v in ((k, getattr(self, k)) for k in self._STATE)}  # fmt: skip
        out["kind"] = self.kind
        out["static"] = self._snapshot_state(self.static)
        out["record"] = {**{k: [np.copy(x) if isinstance(x, np.ndarray) else x for x in rec[k]]
                            for k in ("times", "drag", "fluid_force", "count", "converged", "fluid_speed")},
                         "vel_sum": None if rec["vel_sum"] is None else rec["vel_sum"].copy(),
                         "vel_n": None if rec["vel_n"] is None else rec["vel_n"].copy(),
                         "k": int(rec["k"]), "flowing": self._snapshot_state(rec["flowing"])}  # fmt: skip
        out["rng"] = self.rng.bit_generator.state
        return out

    def load_state_dict(self, state: dict) -> None:
        """Put back a :meth:`state_dict`: the run goes on in the phase it
        was in, with its samples and snapshots (ValueError if it is another
        kind of scene)."""
        if state.get("kind") != self.kind:
            raise ValueError(f"scene state of a {state.get('kind')!r} scene, this is a {self.kind!r} scene")
        static = self._snapshot_from_state(state["static"])
        r = state["record"]
        flowing_snap = self._snapshot_from_state(r["flowing"])
        for k in self._STATE:
            v = state[k]
            setattr(self, k, list(v) if isinstance(v, list) else (np.copy(v) if isinstance(v, np.ndarray) else v))
        self.static = static
        self._record = {**{k: list(r[k]) for k in ("times", "drag", "fluid_force", "count", "converged",
                                                   "fluid_speed")},
                        "vel_sum": None if r["vel_sum"] is None else np.array(r["vel_sum"]),
                        "vel_n": None if r["vel_n"] is None else np.array(r["vel_n"]),
                        "k": int(r["k"]), "flowing": flowing_snap}  # fmt: skip
        self.rng.bit_generator.state = state["rng"]
        self._grid = self._flow_grid() if self.flowing else None

    def restart(self, path=None, **options):
        """Restart the scene (built with the same parameters) from a
        checkpoint: :meth:`Simulation.restart
        <gransuspension.simulation.Simulation.restart>` with the scene's own
        state; then :meth:`run` goes on to its end as the uninterrupted run."""
        return self.simulation.restart(path, **options)

    def _flow_grid(self):
        """The velocity grid of the flowing window: 1.5 D around the cylinder's height."""
        from gransuspension import analysis

        p, g = self.params, self.geometry
        d = 2 * p["radius"]
        lo = [0.0, max(g["y_floor"], g["y_c"] - 1.5 * g["D"])] + ([0.0] if self.dim == 3 else [])
        hi = [p["width"], g["y_c"] + 1.5 * g["D"]] + ([p["depth"]] if self.dim == 3 else [])
        return analysis.regular_grid(lo, hi, d)

    @property
    def window(self) -> tuple[float, float]:
        """The flowing window [s]: from ``t_rest + transient`` to the stop of the
        reloading (or the end of the run)."""
        p = self.params
        end = p["t_rest"] + p["t_flow"] if p["reload_until"] is None else min(p["reload_until"],
                                                                               p["t_rest"] + p["t_flow"])
        return (p["t_rest"] + p["transient"], end)

    def summary(self, run: DragRun) -> dict:
        """Flat dict of the parameters and measurements of ``run`` (one row of a
        sweep's table): drag mean and std of |F| and of -F_y over the flowing
        window [N or N/m], the fluid's own force (``fluid_force_mean`` and
        ``_std``: its component along the mean drag; ``fluid_force_norm_mean``:
        the mean of its norm, fluctuations included) and ``fluid_ratio``, the
        mean over the drag, the
        Janssen numbers (y0 [m], sigma0 [Pa], Q0 [Pa], K, mu_w_eff, phi_p), P
        [Pa], F* (Eq. 30), Fr (buoyancy-corrected when immersed), Re and I_m
        (Eq. 34, eta = 0 when dry), the measured grain speed at the cylinder's
        height [m/s], the grain count range and the wall time [s]."""
        from gransuspension import analysis

        p, g = self.params, self.geometry
        out = {k: v for k, v in p.items() if isinstance(v, (int, float, str, bool)) or v is None}
        for k in ("output", "checkpoint_dir", "checkpoint_every"):  # where it ran, not what
            out.pop(k, None)
        out["scene"] = self.kind
        nan = float("nan")
        t = run.t
        t0, t1 = self.window
        sel = (t >= t0) & (t <= t1)
        norm = np.linalg.norm(run.drag, axis=1) if len(t) else np.zeros(0)
        if sel.sum() >= 2:
            out["drag_mean"], out["drag_std"] = (float(v) for v in analysis.window_stats(t, norm, t0, t1))
            out["drag_y_mean"] = float(-run.drag[sel, 1].mean())
            out["window_samples"] = int(sel.sum())
        else:
            out["drag_mean"] = out["drag_std"] = out["drag_y_mean"] = nan
            out["window_samples"] = int(sel.sum())
        rest = t < p["t_rest"]
        out["drag_static"] = float(norm[rest][-max(1, int(0.1 / p["dt"])):].mean()) if rest.any() else nan
        if run.fluid_force is not None and sel.sum() >= 2:
            # along the grains' mean drag: the mean and the fluctuation apart
            mean_drag = run.drag[sel].mean(axis=0)
            e = mean_drag / np.linalg.norm(mean_drag) if np.linalg.norm(mean_drag) > 0 else -np.eye(self.dim)[1]
            along = run.fluid_force[sel] @ e
            out["fluid_force_mean"] = float(np.nanmean(along))
            out["fluid_force_std"] = float(np.nanstd(along))
            out["fluid_force_norm_mean"] = float(np.nanmean(np.linalg.norm(run.fluid_force[sel], axis=1)))
            out["fluid_force_y_mean"] = float(-np.nanmean(run.fluid_force[sel, 1]))
            out["fluid_ratio"] = out["fluid_force_mean"] / out["drag_mean"] if out["drag_mean"] > 0 else nan
            out["buoyancy"] = float(p["fluid_density"] * p["gravity"] * g["cylinder_area"]
                                    * (p["depth"] if self.dim == 3 else 1.0))  # fmt: skip
        else:
            for key in ("fluid_force_mean", "fluid_force_std", "fluid_force_norm_mean", "fluid_force_y_mean",
                        "fluid_ratio", "buoyancy"):
                out[key] = nan
        st = run.static
        for key in ("y0", "sigma0", "Q0"):
            out[key] = float(getattr(st.fit, key)) if st is not None and st.fit is not None else nan
        out["K"] = st.K if st is not None else nan
        out["mu_w_eff"] = st.mu_w_eff if st is not None else nan
        out["phi_p"] = st.phi_p if st is not None else nan
        out["H"] = st.H if st is not None else nan
        out["P"] = st.P if st is not None else nan
        rho_f = p.get("fluid_density") or 0.0
        eta = p.get("fluid_viscosity") or 0.0
        W = p["depth"] if self.dim == 3 else None
        P = out["P"]
        out["Fstar"] = float(analysis.drag_number(out["drag_mean"], P, g["D"], W)) \
            if np.isfinite(P) and P > 0 and np.isfinite(out["drag_mean"]) else nan  # fmt: skip
        V = self.flow_velocity_nominal
        out["V_measured"] = self.measured_speed
        out["V_fluid"] = getattr(self, "fluid_speed", nan)
        if V is not None and V > 0:
            # the apparent weight of a grain the fluid sees with fluid_volume_factor of its volume
            rho_b = rho_f * p["fluid_volume_factor"]
            out["Fr"] = float(analysis.froude(V, g["D"], p["gravity"], p["density"], rho_b))
            out["Re"] = float(analysis.reynolds(V, g["D"], rho_f, eta)) if rho_f > 0 else nan
            if np.isfinite(P) and P > 0:
                gd = analysis.nominal_shear_rate(V, g["D"])
                out["I_m"] = float(analysis.modified_inertial_number(P, gd, 2 * p["radius"], p["density"], eta))
            else:
                out["I_m"] = nan
        else:
            out["Fr"] = out["Re"] = out["I_m"] = nan
        out["n_min"] = int(run.n_grains.min()) if len(run.n_grains) else self.grains.n
        out["n_max"] = int(run.n_grains.max()) if len(run.n_grains) else self.grains.n
        out["n_initial"] = int(self.n_initial)
        out["converged_fraction"] = float(run.converged.mean()) if len(run.converged) else nan
        out["wall_seconds"] = float(self.wall_seconds)
        return out

    @property
    def flow_velocity_nominal(self):
        """The flow velocity the scene prescribes [m/s] (channel: V; hopper: the
        measured speed)."""
        return self.params.get("V")

    def _band_speed(self):
        """Mean downward speed [m/s] of the free grains in a band one D high at
        the cylinder's height (the flow velocity of the hopper)."""
        g = self.geometry
        gr = self.grains
        sel = (~gr.fixed) & (np.abs(gr.x[:, 1] - g["y_c"]) <= 0.5 * g["D"])
        return float(-gr.u[sel, 1].mean()) if sel.any() else float("nan")

