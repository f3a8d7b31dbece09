"""Boundary conditions of the fluid, by gmsh physical name.

The conditions a user names (:class:`Wall`, :class:`Slip`,
:class:`VelocityInlet`, :class:`Outlet`) and :class:`BoundaryConditions`, which
turns them into what the step needs: the facets of each boundary (checked to
cover the exterior), the outlets of the forms, the facet tags of the weak slip
condition, the Dirichlet rows of the blocked system with their values at a
time, and the pressure pin of a closed domain.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence

import numpy as np
from mpi4py import MPI

import dolfinx

from gransuspension.validation import invalid, real_array

__all__ = ["BoundaryConditions", "Outlet", "Slip", "VelocityInlet", "Wall"]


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

    Parameters
    ----------
    velocity
        A constant vector (gdim values) or a callable ``velocity(x, t)`` taking
        the points ``x`` [m] as a (3, N) array and the time ``t`` [s], returning
        a (gdim, N) array. Called once per step when callable.
    """

    velocity: Callable | Sequence[float]

    def __post_init__(self):
        if not callable(self.velocity):
            real_array("VelocityInlet velocity", self.velocity, unit="m/s")


@dataclasses.dataclass(frozen=True)
class Outlet:
    """Open boundary with a given pressure (do-nothing: no viscous traction).

    Parameters
    ----------
    pressure
        Total pressure [Pa] at the reference point ``x_ref`` of the solver;
        along the outlet the pressure is hydrostatic,
        ``pressure + rho g . (x - x_ref)``. 0 gives the natural outlet.
    """

    pressure: float = 0.0

    def __post_init__(self):
        real_array("Outlet pressure", self.pressure, shape=(), unit="Pa")


def _uniform_velocity(c: np.ndarray) -> Callable:
    """``f(x, t)``: the velocity ``c`` [m/s] at every point of ``x`` (gdim, n), at every time."""
    return lambda x, t: np.tile(c[:, None], (1, x.shape[1]))


class BoundaryConditions:
    """The named conditions of one mesh, checked, and what the step needs of them.

    Parameters
    ----------
    mesh_data
        The output of :func:`~gransuspension.fluid.read_mesh`.
    boundaries
        ``{physical name: Wall() | Slip() | VelocityInlet(...) | Outlet(...)}``;
        every exterior facet must be in one of them.

    Attributes
    ----------
    conditions : dict
        The ``boundaries`` given.
    facets : dict
        Local facet indices of each named boundary.
    closed : bool
        No :class:`Outlet`: the pressure is fixed up to a constant (pinned at
        one vertex by :meth:`setup_rows`).
    rows, pin
        After :meth:`setup_rows`: the Dirichlet rows of the blocked system
        (local indices ``node * (gdim + 1) + component``), and the local node of
        the pressure pin on the rank that holds it (None elsewhere or when open).

    Raises
    ------
    ValueError
        On an unknown name, a condition of another kind, a non-finite outlet
        pressure or exterior facets left without a condition.
    """

    def __init__(self, mesh_data, boundaries: dict):
        self.mesh = mesh = mesh_data.mesh
        self.comm = mesh.comm
        self.gdim = mesh.geometry.dim
        self.facet_tags = mesh_data.facet_tags
        self.physical_groups = mesh_data.physical_groups
        self.facets = self._boundary_facets(boundaries)
        self.conditions = dict(boundaries)
        self.closed = not any(isinstance(bc, Outlet) for bc in boundaries.values())
        self._slip_axes_cache: dict[str, np.ndarray] = {}
        self.rows = self.pin = None
        self._inlets: list = []

    # ------------------------------------------------------------ checks
    def _boundary_facets(self, boundaries) -> dict:
        """Facet indices per named boundary; check names, kinds and coverage."""
        mesh, ft = self.mesh, self.facet_tags
        fdim = mesh.topology.dim - 1
        groups = {n: g for n, g in self.physical_groups.items() if g.dim == fdim}
        if not isinstance(boundaries, dict) or not boundaries:
            allowed = "a non-empty dict {physical name: Wall() | Slip() | VelocityInlet(...) | Outlet(...)}"
            raise invalid("boundaries", boundaries, allowed)
        facets = {}
        for name, bc in boundaries.items():
            if name not in groups:
                raise invalid("boundaries key", name, f"a physical name of the mesh's facet groups, {sorted(groups)}",
                              f"unknown physical name (of dimension {fdim})")  # fmt: skip
            if not isinstance(bc, (Wall, Slip, VelocityInlet, Outlet)):
                raise invalid(f"boundaries[{name!r}]", bc, "Wall(), Slip(), VelocityInlet(...) or Outlet(...)",
                              f"got a {type(bc).__name__}")  # fmt: skip
            if isinstance(bc, Outlet):
                real_array(f"boundaries[{name!r}].pressure", bc.pressure, shape=(), unit="Pa")
            if isinstance(bc, VelocityInlet) and not callable(bc.velocity):
                real_array(f"boundaries[{name!r}].velocity", bc.velocity, shape=(self.gdim,), unit="m/s")
            facets[name] = ft.find(groups[name].tag)
        mesh.topology.create_connectivity(fdim, fdim + 1)
        exterior = dolfinx.mesh.exterior_facet_indices(mesh.topology)
        covered = np.unique(np.concatenate([f for f in facets.values()] + [np.zeros(0, np.int32)]))
        missing = self.comm.allreduce(int(np.setdiff1d(exterior, covered).size), op=MPI.SUM)
        if missing:
            unused = sorted(set(groups) - set(boundaries))
            raise invalid("boundaries", sorted(boundaries), "conditions on every exterior facet",
                          f"{missing} exterior facets have none; facet groups not given: {unused}")  # fmt: skip
        return facets

    # ------------------------------------------------------------ forms
    def outlets(self) -> list[tuple[str, int, float]]:
        """``(name, facet tag, pressure [Pa])`` of each :class:`Outlet`."""
        return [(name, self.physical_groups[name].tag, float(bc.pressure))
                for name, bc in self.conditions.items() if isinstance(bc, Outlet)]  # fmt: skip

    def weak_slip_tags(self):
        """(facet tags, tag): the mesh's facet tags with the slip facets normal
        to no axis (the weak, penalty condition of
        :func:`gransuspension.forms.vans.vans_step`) moved to a new tag; the
        tag is None (and the tags the mesh's) when there are none on any rank."""
        ft, fdim = self.facet_tags, self.mesh.topology.dim - 1
        oblique = [self.facets[n][~self._slip_axes(n).any(axis=1)] for n, bc in self.conditions.items()
                   if isinstance(bc, Slip)]  # fmt: skip
        oblique = np.unique(np.concatenate(oblique + [np.zeros(0, np.int32)])).astype(np.int32)
        if not self.comm.allreduce(int(oblique.size), op=MPI.SUM):
            return ft, None
        tag = self.comm.allreduce(int(ft.values.max()) if ft.values.size else 0, op=MPI.MAX) + 1
        values = ft.values.copy()
        values[np.isin(ft.indices, oblique)] = tag
        return dolfinx.mesh.meshtags(self.mesh, fdim, ft.indices, values), tag

    def _slip_axes(self, name: str) -> np.ndarray:
        """(facets, gdim) bool: the coordinate axis each facet of the named
        boundary is normal to (its vertices share that coordinate); a row of
        no True is a facet normal to no axis. Computed once per boundary (the
        weak-slip tags and the strong rows both use it)."""
        cache = self._slip_axes_cache
        if name in cache:
            return cache[name]
        mesh, fdim, gdim = self.mesh, self.mesh.topology.dim - 1, self.gdim
        x = mesh.geometry.x[dolfinx.mesh.entities_to_geometry(mesh, fdim, self.facets[name])][..., :gdim]
        flat = np.zeros((0, gdim), dtype=bool)
        if x.size:
            spread = np.ptp(x, axis=1)  # (facets, gdim): extent of each facet per axis
            scale = np.maximum(spread.max(axis=1, keepdims=True), np.abs(x).max(axis=(1, 2))[:, None])
            flat = spread <= 1e-9 * scale
            flat[flat.sum(axis=1) != 1] = False
        cache[name] = flat
        return flat

    # ------------------------------------------------------------ rows
    def _slip_rows(self, name: str, Q, n_owned: int) -> np.ndarray:
        """Rows (blocked local index node*(gdim+1) + axis) of the normal velocity
        component on the axis-normal facets of the named slip boundary."""
        fdim, gdim = self.mesh.topology.dim - 1, self.gdim
        flat, facets = self._slip_axes(name), self.facets[name]
        rows = [np.zeros(0, np.int64)]
        for axis in range(gdim):
            nodes = dolfinx.fem.locate_dofs_topological(Q, fdim, facets[flat[:, axis]])
            rows.append(nodes[nodes < n_owned].astype(np.int64) * (gdim + 1) + axis)
        return np.unique(np.concatenate(rows))

    def setup_rows(self, Q, xq: np.ndarray) -> None:
        """Owned Dirichlet nodes, their rows in the blocked system, the inlet
        evaluators and the pressure pin of a closed domain.

        Parameters
        ----------
        Q
            The P1 pressure space (its nodes are the blocked space's).
        xq
            (nodes, 3) coordinates of its dofs [m].
        """
        gdim, fdim = self.gdim, self.mesh.topology.dim - 1
        n_owned = Q.dofmap.index_map.size_local
        inlets, walls, slips = [], [], []
        for name, bc in self.conditions.items():
            if isinstance(bc, Outlet):
                continue
            if isinstance(bc, Slip):
                slips.append(self._slip_rows(name, Q, n_owned))
                continue
            nodes = dolfinx.fem.locate_dofs_topological(Q, fdim, self.facets[name])
            nodes = nodes[nodes < n_owned]
            (walls if isinstance(bc, Wall) else inlets).append((nodes, bc))
        all_nodes = np.unique(np.concatenate([n for n, _ in inlets + walls] + [np.zeros(0, np.int32)]))
        self._bc_nodes = all_nodes.astype(np.int32)
        self._inlets = []
        for nodes, bc in inlets:
            where = np.searchsorted(all_nodes, nodes)
            vel = bc.velocity
            if not callable(vel):
                c = real_array("VelocityInlet velocity", vel, shape=(gdim,), unit="m/s")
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
        self.pin = None
        if self.closed:
            key = xq[:n_owned, 0] + 1e-3 * xq[:n_owned, 1] + 1e-6 * xq[:n_owned, 2]
            local = (float(key.min()), self.comm.rank) if n_owned else (np.inf, self.comm.rank)
            best = self.comm.allreduce(local, op=MPI.MINLOC)
            if best[1] == self.comm.rank:
                self.pin = int(np.argmin(key))
                rows = np.append(rows, self.pin * bs + gdim)
        self.rows = rows.astype(np.int32)
        self._values = np.zeros(rows.size)

    def values(self, t: float) -> np.ndarray:
        """Values of the Dirichlet :attr:`rows` at time ``t`` [s] (walls win at
        shared nodes; slip rows and the pin: 0). The array is reused."""
        gdim = self.gdim
        vals = np.zeros((self._bc_nodes.size, gdim))
        for where, x, vel in self._inlets:
            vals[where] = np.asarray(vel(x, t), dtype=float).reshape(gdim, -1).T
        vals[self._wall_where] = 0.0
        out = self._values
        out[: vals.size] = vals.ravel()
        return out

    def max_inlet_speed(self, t: float) -> float:
        """Largest speed [m/s] the velocity inlets prescribe at time ``t`` [s],
        over all ranks (collective); 0 without inlets."""
        local = 0.0
        for _, x, vel in self._inlets:
            if x.shape[1]:
                vals = np.asarray(vel(x, t), dtype=float).reshape(self.gdim, -1)
                local = max(local, float(np.sqrt((vals**2).sum(axis=0)).max()))
        return float(self.comm.allreduce(local, op=MPI.MAX))
