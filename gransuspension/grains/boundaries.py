"""Boundaries of infinite mass for the grain solver.

A boundary is a named *group* of geometric entities that grains cannot cross:

* analytic planes (half-spaces: grains stay on the side the normal points to);
* 2D: segments and their end vertices;
* 3D: triangles with their edges (segments) and vertices.

Segments, triangles and vertices usually come from the physical groups of a
gmsh mesh (:meth:`Boundaries.add_gmsh`): the same ``.msh`` the fluid uses. A
grain touching a face makes a face contact, touching an edge away from the
faces' interior an edge contact, a corner a vertex contact (the closest
entity wins; the others are inactive contacts of the same solver).

Each group has its own Coulomb friction coefficient (one value, or one per
grain material), may move at a prescribed translational velocity (a constant
vector or a function of time), and accumulates the contact impulse it receives
over a step, so that the force on an obstacle (Eq. 24 of the paper) is one
call: :meth:`Boundaries.force`.

The geometry of a group is stored once in its reference position; the solver
adds the group's displacement, so moving boundaries cost no re-meshing.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from collections.abc import Callable

import numba as nb
import numpy as np

from gransuspension.validation import invalid, real_array

__all__ = ["Boundaries", "KIND_GRAIN", "KIND_PLANE", "KIND_SEGMENT", "KIND_VERTEX", "KIND_TRIANGLE"]

#: Contact kinds (the ``kind`` column of a contact list).
KIND_GRAIN, KIND_PLANE, KIND_SEGMENT, KIND_VERTEX, KIND_TRIANGLE = 0, 1, 2, 3, 4


@dataclass
class _Group:
    name: str
    friction: np.ndarray  # (n_materials,) or (1,)
    velocity: np.ndarray | Callable[[float], np.ndarray] | None = None
    displacement: np.ndarray = field(default=None)  # (dim,)
    impulse: np.ndarray = field(default=None)  # (dim,) over the last step
    dt: float = 0.0  # length of the last step


def _check_friction(name: str, friction) -> np.ndarray:
    mu = np.atleast_1d(real_array(f"friction of boundary {name!r}", friction, finite=False))
    if mu.ndim != 1 or not np.all(np.isfinite(mu)) or np.any(mu < 0):
        raise invalid(f"friction of boundary {name!r}", friction,
                      "a Coulomb coefficient >= 0 [-], or a 1D array of them (one per grain material)")  # fmt: skip
    return mu


class Boundaries:
    """Named groups of boundary entities of infinite mass (see module docstring).

    Why one class of ~370 lines: the five ways to add entities (planes, boxes,
    segments, triangles, a gmsh mesh) fill the same flat arrays that the
    contact kernels read, and their checks belong with them.

    Parameters
    ----------
    dim: 2 or 3.
    """

    def __init__(self, dim: int):
        if isinstance(dim, bool) or not isinstance(dim, (int, np.integer)) or dim not in (2, 3):
            raise invalid("dim", dim, "2 or 3 (an int)")
        self.dim = dim
        self.groups: list[_Group] = []
        self.points = np.zeros((0, dim))  # reference coordinates of mesh nodes [m]
        self.entity_kind = np.zeros(0, dtype=np.int64)
        self.entity_nodes = np.zeros((0, 3), dtype=np.int64)
        self.entity_group = np.zeros(0, dtype=np.int64)
        self.plane_point = np.zeros((0, dim))
        self.plane_normal = np.zeros((0, dim))
        self.plane_group = np.zeros(0, dtype=np.int64)
        self._grid = None
        self._grid_reach = -1.0

    # ----------------------------------------------------------------- groups
    @property
    def names(self) -> list[str]:
        """Names of the groups, in index order."""
        return [g.name for g in self.groups]

    def index(self, name: str) -> int:
        """Index of group ``name``; a clear error if there is none."""
        for i, g in enumerate(self.groups):
            if g.name == name:
                return i
        raise KeyError(f"no boundary group named {name!r}; groups are {self.names}")

    def _new_group(self, name: str, friction) -> int:
        if not isinstance(name, str) or not name:
            raise invalid("name", name, "a non-empty str (the boundary group's name)")
        if name in self.names:
            raise invalid("name", name, f"a name not yet used by a boundary group (used: {self.names})")
        self.groups.append(_Group(name, _check_friction(name, friction), None, np.zeros(self.dim), np.zeros(self.dim)))
        self._grid = None
        return len(self.groups) - 1

    def set_velocity(self, name: str, velocity) -> None:
        """Prescribe the translational velocity [m/s] of group ``name``.

        ``velocity`` is a vector of length dim, a function ``t -> vector``
        (t in s), or None for a static boundary.
        """
        g = self.groups[self.index(name)]
        if velocity is None or callable(velocity):
            g.velocity = velocity
            return
        v = real_array(f"velocity of boundary {name!r}", velocity, unit="m/s", finite=False)
        if v.shape != (self.dim,) or not np.all(np.isfinite(v)):
            raise invalid(f"velocity of boundary {name!r}", velocity,
                          f"{self.dim} finite numbers [m/s], a function t [s] -> velocity, or None",
                          f"got shape {v.shape}")  # fmt: skip
        g.velocity = v

    def velocity(self, t: float) -> np.ndarray:
        """(G, dim) velocities of all groups at time t [m/s]."""
        out = np.zeros((len(self.groups), self.dim))
        for i, g in enumerate(self.groups):
            if g.velocity is None:
                continue
            v = real_array(
                f"velocity of boundary {g.name!r} at t={t:g} s",
                g.velocity(t) if callable(g.velocity) else g.velocity,
                unit="m/s",
                finite=False,
            )
            if v.shape != (self.dim,) or not np.all(np.isfinite(v)):
                why = f"its velocity function returned shape {v.shape}"
                raise invalid(
                    f"velocity of boundary {g.name!r} at t={t:g} s", v.tolist(), f"{self.dim} finite numbers [m/s]", why
                )
            out[i] = v
        return out

    @property
    def moving(self) -> bool:
        """True if any group has a prescribed velocity."""
        return any(g.velocity is not None for g in self.groups)

    def displacement(self) -> np.ndarray:
        """(G, dim) displacement of every group from its reference position [m]."""
        if not self.groups:
            return np.zeros((0, self.dim))
        return np.array([g.displacement for g in self.groups])

    def friction_table(self, n_materials: int) -> np.ndarray:
        """(G, n_materials) friction coefficient of each group with each grain material."""
        out = np.zeros((max(len(self.groups), 1), n_materials))
        for i, g in enumerate(self.groups):
            if g.friction.size == 1:
                out[i] = g.friction[0]
            elif g.friction.size >= n_materials:
                out[i] = g.friction[:n_materials]
            else:
                raise invalid(f"friction of boundary {g.name!r}", g.friction.tolist(),
                              f"one Coulomb coefficient [-] or at least {n_materials} (one per grain material)",
                              f"it gives {g.friction.size} for {n_materials} grain materials")  # fmt: skip
        return out

    # ------------------------------------------------------------ impulses
    def impulse(self, name: str) -> np.ndarray:
        """Contact impulse received by group ``name`` over the last step [N s]
        (2D: N s per metre of depth)."""
        return self.groups[self.index(name)].impulse.copy()

    def force(self, name: str) -> np.ndarray:
        """Mean contact force on group ``name`` over the last step, Eq. 24 [N]
        (2D: N per metre of depth): the sum of the contact impulses on it
        divided by the step."""
        g = self.groups[self.index(name)]
        return g.impulse / g.dt if g.dt > 0 else np.zeros(self.dim)

    # ---------------------------------------------------------- geometry in
    def add_plane(self, name: str, point, normal, friction=0.0) -> None:
        """An analytic plane through ``point`` [m]; grains stay on the side
        ``normal`` points to (it need not be unit length)."""
        p = real_array(f"point of plane {name!r}", point, shape=(self.dim,), unit="m", finite=False)
        nrm = real_array(f"normal of plane {name!r}", normal, shape=(self.dim,), finite=False)
        length = np.linalg.norm(nrm)
        if not np.all(np.isfinite(p)):
            raise invalid(f"point of plane {name!r}", point, f"{self.dim} finite numbers [m]")
        if not np.isfinite(length) or length == 0:
            raise invalid(f"normal of plane {name!r}", normal, f"{self.dim} finite numbers, not all zero")
        gid = self._new_group(name, friction)
        self.plane_point = np.vstack([self.plane_point, p])
        self.plane_normal = np.vstack([self.plane_normal, nrm / length])
        self.plane_group = np.append(self.plane_group, gid)

    def add_box(self, lo, hi, friction=0.0, prefix="wall", open_top=False) -> None:
        """The 2*dim walls of the box [lo, hi] as planes facing inward, named
        ``{prefix}_xmin``, ``{prefix}_xmax``, ... (``open_top``: no ymax/zmax)."""
        lo = real_array("lo", lo, shape=(self.dim,), unit="m", finite=False)
        hi = real_array("hi", hi, shape=(self.dim,), unit="m", finite=False)
        if not np.all(np.isfinite(lo)):
            raise invalid("lo", lo.tolist(), f"{self.dim} finite numbers [m]")
        if not np.all(np.isfinite(hi)) or np.any(hi <= lo):
            raise invalid("hi", hi.tolist(), f"{self.dim} finite numbers, each > lo={lo.tolist()} [m]")
        axes = "xyz"
        for d in range(self.dim):
            e = np.zeros(self.dim)
            e[d] = 1.0
            self.add_plane(f"{prefix}_{axes[d]}min", lo, e, friction)
            if not (open_top and d == self.dim - 1):
                self.add_plane(f"{prefix}_{axes[d]}max", hi, -e, friction)

    def _add_mesh(self, name, points, cells, friction) -> None:
        points = real_array(f"points of boundary {name!r}", points, unit="m", finite=False)
        cells = real_array(f"cells of boundary {name!r}", cells, integer=True)
        nv = self.dim  # nodes per cell: segment (2D) or triangle (3D)
        if points.ndim != 2 or points.shape[1] != self.dim or not np.all(np.isfinite(points)):
            raise invalid(f"points of boundary {name!r}", points, f"a finite (n, {self.dim}) array [m]",
                          f"got shape {points.shape}")  # fmt: skip
        if cells.ndim != 2 or cells.shape[1] != nv:
            raise invalid(f"cells of boundary {name!r}", cells, f"an (m, {nv}) array of indices into points",
                          f"got shape {cells.shape}")  # fmt: skip
        if cells.size and (cells.min() < 0 or cells.max() >= len(points)):
            raise invalid(f"cells of boundary {name!r}", cells, f"indices in [0, {len(points)}) (into points)",
                          f"got indices in [{cells.min()}, {cells.max()}]")  # fmt: skip
        gid = self._new_group(name, friction)
        used, inverse = np.unique(cells, return_inverse=True)
        cells = inverse.reshape(cells.shape) + len(self.points)
        vertices = np.arange(len(self.points), len(self.points) + len(used))
        self.points = np.vstack([self.points, points[used]])
        ents = [np.column_stack([vertices, -np.ones((len(vertices), 2), np.int64)])]
        kinds = [np.full(len(vertices), KIND_VERTEX)]
        if self.dim == 2:
            ents.append(np.column_stack([cells, -np.ones(len(cells), np.int64)]))
            kinds.append(np.full(len(cells), KIND_SEGMENT))
        else:
            edges = np.sort(np.vstack([cells[:, [0, 1]], cells[:, [1, 2]], cells[:, [2, 0]]]), axis=1)
            edges = np.unique(edges, axis=0)
            ents.append(np.column_stack([edges, -np.ones(len(edges), np.int64)]))
            kinds.append(np.full(len(edges), KIND_SEGMENT))
            ents.append(cells)
            kinds.append(np.full(len(cells), KIND_TRIANGLE))
        ents = np.vstack(ents)
        kinds = np.concatenate(kinds)
        self.entity_nodes = np.vstack([self.entity_nodes, ents])
        self.entity_kind = np.concatenate([self.entity_kind, kinds])
        self.entity_group = np.concatenate([self.entity_group, np.full(len(kinds), gid)])

    def add_segments(self, name: str, points, segments, friction=0.0) -> None:
        """2D: a group of segments (pairs of indices into ``points`` [m]) with their vertices."""
        if self.dim != 2:
            raise invalid("dim", self.dim, "2 for add_segments", "use add_triangles in 3D")
        self._add_mesh(name, points, segments, friction)

    def add_triangles(self, name: str, points, triangles, friction=0.0) -> None:
        """3D: a group of triangles (triples of indices into ``points`` [m]) with their edges and vertices."""
        if self.dim != 3:
            raise invalid("dim", self.dim, "3 for add_triangles", "use add_segments in 2D")
        self._add_mesh(name, points, triangles, friction)

    def add_gmsh(self, names, source=None, friction=0.0) -> None:
        """Add the physical groups ``names`` of a gmsh mesh as boundary groups.

        Parameters
        ----------
        names: a physical group name or a list of them; the groups of dimension
            dim-1 (curves in 2D, surfaces in 3D) with these names are read.
        source: path of a ``.msh`` file, or None for the current gmsh model
            (``gmsh.initialize()`` done and the mesh generated).
        friction: scalar, or a dict ``{name: friction}``.
        """
        import gmsh

        if isinstance(names, str):
            names = [names]
        own = False
        if source is not None:
            from pathlib import Path

            if not isinstance(source, (str, Path)) or not Path(source).is_file():
                raise FileNotFoundError(f"source={source!r}: allowed an existing gmsh mesh file (it does not exist)")
            if not gmsh.isInitialized():
                gmsh.initialize()
                own = True
            gmsh.option.setNumber("General.Terminal", 0)
            try:
                gmsh.open(str(source))
            except Exception as e:  # noqa: BLE001 - gmsh raises a bare Exception
                if own:
                    gmsh.finalize()
                raise invalid("source", str(source), "a gmsh .msh file", f"gmsh cannot read it: {e}") from None
        elif not gmsh.isInitialized():
            raise invalid("source", None, "a .msh path, or None when gmsh is initialized with a mesh generated",
                          "gmsh is not initialized")  # fmt: skip
        try:
            gdim = self.dim - 1
            available = {gmsh.model.getPhysicalName(d, t): (d, t) for d, t in gmsh.model.getPhysicalGroups(gdim)}
            if isinstance(friction, dict) and set(friction) - set(names):
                raise invalid("friction", friction, f"a coefficient >= 0 [-] or a dict keyed by the groups read, "
                              f"{list(names)}", f"unknown keys: {sorted(set(friction) - set(names))}")  # fmt: skip
            missing = [n for n in names if n not in available]
            if missing:
                where = f"mesh file {str(source)!r}" if source is not None else "the gmsh model"
                raise invalid("names", missing, f"names of {gdim}D physical groups of {where}: {sorted(available)}",
                              "unknown physical group name(s)")  # fmt: skip
            tags, coords, _ = gmsh.model.mesh.getNodes()
            coords = coords.reshape(-1, 3)[:, : self.dim]
            index = np.full(int(tags.max()) + 1 if len(tags) else 1, -1, dtype=np.int64)
            index[tags.astype(np.int64)] = np.arange(len(tags))
            for n in names:
                d, t = available[n]
                cells = []
                for ent in gmsh.model.getEntitiesForPhysicalGroup(d, t):
                    types, _, node_tags = gmsh.model.mesh.getElements(d, ent)
                    for ty, nt in zip(types, node_tags):
                        props = gmsh.model.mesh.getElementProperties(ty)
                        if props[1] != gdim:
                            continue
                        nodes = index[nt.astype(np.int64).reshape(-1, props[3])]
                        if gdim == 2 and props[5] == 4:  # quadrangles: two triangles each
                            cells.append(np.vstack([nodes[:, [0, 1, 2]], nodes[:, [0, 2, 3]]]))
                        else:  # high-order elements: keep the corner nodes
                            cells.append(nodes[:, : self.dim])
                if not cells:
                    raise invalid("names", n, f"a physical group with {gdim}D elements",
                                  "it has none: was the mesh generated?")  # fmt: skip
                mu = friction.get(n, 0.0) if isinstance(friction, dict) else friction
                self._add_mesh(n, coords, np.vstack(cells), mu)
        finally:
            if own:
                gmsh.finalize()

    # ---------------------------------------------------------- checkpoints
    def geometry_fingerprint(self) -> str:
        """SHA-256 (hex) of the geometry: group names, mesh points, entities
        and planes (a restart on other boundaries is refused even when the
        counts agree; a changed friction is a parameter the restart reports)."""
        import hashlib

        h = hashlib.sha256()
        for g in self.groups:
            h.update(g.name.encode() + b"\0")
        for a in (self.points, self.entity_kind, self.entity_nodes, self.entity_group, self.plane_point,
                  self.plane_normal, self.plane_group):  # fmt: skip
            h.update(str(a.shape).encode())
            h.update(np.ascontiguousarray(a).tobytes())
        return h.hexdigest()

    def state_dict(self) -> dict:
        """The state a run changes (copies): each group's displacement,
        impulse and last step, the contact grid's reach, and the geometry's
        fingerprint (checked by :meth:`load_state_dict`)."""
        return {
            "groups": [
                {
                    "name": g.name,
                    "displacement": np.copy(g.displacement),
                    "impulse": np.copy(g.impulse),
                    "dt": float(g.dt),
                }
                for g in self.groups
            ],  # fmt: skip
            "grid_reach": float(self._grid_reach),
            "geometry": self.geometry_fingerprint(),
        }

    def check_state_dict(self, state: dict) -> None:
        """ValueError when ``state`` is not of these boundaries (other groups
        or another geometry)."""
        names = [g["name"] for g in state["groups"]]
        if names != self.names:
            raise ValueError(f"boundary groups {names} in the checkpoint, the scene has {self.names}")
        if state.get("geometry") != self.geometry_fingerprint():
            raise ValueError("the boundaries' geometry (mesh points, entities or planes) differs from the "
                             "checkpoint's, with the same groups")  # fmt: skip

    def load_state_dict(self, state: dict) -> None:
        """Put back a :meth:`state_dict` (after :meth:`check_state_dict`)."""
        self.check_state_dict(state)
        for g, saved in zip(self.groups, state["groups"]):
            g.displacement = np.array(saved["displacement"], dtype=float)
            g.impulse = np.array(saved["impulse"], dtype=float)
            g.dt = float(saved["dt"])
        reach = float(state["grid_reach"])
        if reach > 0 and reach != self._grid_reach:
            self._grid = None
            self.grid(reach / 1.5)  # the same grid as the run had

    # ------------------------------------------------------------- the grid
    def grid(self, reach: float):
        """Per-group uniform grids of the entities in reference coordinates.

        Every entity is listed in each cell that its bounding box, grown by
        ``reach`` [m] (largest radius plus alert distance), overlaps, so that a
        query looks at one cell only. Rebuilt only when ``reach`` grows.
        """
        if self._grid is not None and reach <= self._grid_reach:
            return self._grid
        reach = 1.5 * reach  # margin so that slow radius growth does not rebuild
        G = max(len(self.groups), 1)
        dim = self.dim
        origin = np.zeros((G, dim))
        h = np.ones(G)
        dims = np.ones((G, 3), dtype=np.int64)
        offsets = np.zeros(G + 1, dtype=np.int64)
        starts = []
        lists = []
        for g in range(G):
            sel = np.flatnonzero(self.entity_group == g)
            if len(sel) == 0:
                starts.append(np.zeros(2, dtype=np.int64))
                lists.append(np.zeros(0, dtype=np.int64))
                offsets[g + 1] = offsets[g] + 1
                continue
            nodes = self.entity_nodes[sel]
            lo, hi = entity_boxes(self.points, nodes)
            lo -= reach
            hi += reach
            glo, ghi = lo.min(axis=0), hi.max(axis=0)
            hg = max(2.0 * reach, float(np.max(ghi - glo)) / 2000.0)
            while np.prod(np.ceil((ghi - glo) / hg) + 1) > 4e6:
                hg *= 1.5
            dg = np.ones(3, dtype=np.int64)
            dg[:dim] = np.floor((ghi - glo) / hg).astype(np.int64) + 1
            cs, cl = _fill_grid(lo, hi, glo, hg, dg, sel)
            origin[g], h[g], dims[g] = glo, hg, dg
            starts.append(cs)
            lists.append(cl)
            offsets[g + 1] = offsets[g] + len(cs) - 1
        # concatenate, shifting each group's starts by the entries before it
        cell_start = np.zeros(offsets[-1] + 1, dtype=np.int64)
        base = 0
        for g in range(G):
            cs = starts[g]
            cell_start[offsets[g] : offsets[g + 1] + 1] = cs + base
            base += len(lists[g])
        cell_entity = np.concatenate(lists) if lists else np.zeros(0, dtype=np.int64)
        self._grid = (origin, h, dims, offsets, cell_start, cell_entity)
        self._grid_reach = reach
        return self._grid


@nb.njit(cache=True)
def entity_boxes(points, nodes):
    """Bounding box (lo, hi), each (E, dim) [m], of each entity's nodes
    (``nodes`` padded with -1) at ``points``."""
    n, dim = nodes.shape[0], points.shape[1]
    lo = np.full((n, dim), np.inf)
    hi = np.full((n, dim), -np.inf)
    for e in range(n):
        for j in range(3):
            k = nodes[e, j]
            if k < 0:
                continue
            for d in range(dim):
                lo[e, d] = min(lo[e, d], points[k, d])
                hi[e, d] = max(hi[e, d], points[k, d])
    return lo, hi


@nb.njit(cache=True)
def _cell_range(lo, hi, e, origin, h, dims, i0, i1):
    dim = lo.shape[1]
    for d in range(3):
        if d < dim:
            i0[d] = max(0, int(np.floor((lo[e, d] - origin[d]) / h)))
            i1[d] = min(dims[d] - 1, int(np.floor((hi[e, d] - origin[d]) / h)))
        else:
            i0[d] = 0
            i1[d] = 0


@nb.njit(cache=True)
def _fill_grid(lo, hi, origin, h, dims, entity_ids):
    """Counting sort of entities into every cell their box overlaps."""
    n = lo.shape[0]
    ncell = dims[0] * dims[1] * dims[2]
    start = np.zeros(ncell + 1, dtype=np.int64)
    i0 = np.zeros(3, dtype=np.int64)
    i1 = np.zeros(3, dtype=np.int64)
    for e in range(n):
        _cell_range(lo, hi, e, origin, h, dims, i0, i1)
        for ix in range(i0[0], i1[0] + 1):
            for iy in range(i0[1], i1[1] + 1):
                for iz in range(i0[2], i1[2] + 1):
                    start[(ix * dims[1] + iy) * dims[2] + iz + 1] += 1
    for c in range(ncell):
        start[c + 1] += start[c]
    entities = np.empty(start[ncell], dtype=np.int64)
    fill = start[:-1].copy()
    for e in range(n):
        _cell_range(lo, hi, e, origin, h, dims, i0, i1)
        for ix in range(i0[0], i1[0] + 1):
            for iy in range(i0[1], i1[1] + 1):
                for iz in range(i0[2], i1[2] + 1):
                    c = (ix * dims[1] + iy) * dims[2] + iz
                    entities[fill[c]] = entity_ids[e]
                    fill[c] += 1
    return start, entities
