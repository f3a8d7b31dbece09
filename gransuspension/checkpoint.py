"""Checkpoint and restart of a :class:`~gransuspension.simulation.Simulation`.

One job: put the whole state of a run into one file, atomically, and put it
back so that the run continues exactly as if it had never stopped.

**What a checkpoint holds.** The grains (every array, the revision counter),
the grain solver (time, step count, the last contact set, the warm-start
impulses, the adapted alert distance, the last report), the boundaries'
motion (displacement, impulse and step of every group), the fluid (the
blocked solution and the old one, velocity, pressure, porosity and old
porosity, drag coefficient and force density, time, step count), the
coupling's state between steps (the contact forces of the last step, the
grains' cells and barycentric coordinates, the Patankar coefficients), the
driver's counters, its random generator ``Simulation.rng``, the user's
accumulators ``Simulation.data`` (a dict the callback fills: anything that
pickles), the output writers' counters, and a fingerprint of the scene's
parameters.

**Format.** One file ``checkpoint_<step>.gsck``: a magic line, the SHA-256 of
the payload, and the payload (a pickle; open only checkpoints you trust). A
checkpoint is written to a temporary file in the same folder, flushed to
disk (fsync), then renamed over its final name (``os.replace``, atomic on
POSIX) and the folder is synced: a crash while writing leaves a stray
temporary file (ignored, removed by the next write) and the previous
checkpoints whole. The last ``keep`` checkpoints are kept. A truncated or
corrupted file fails its checksum and the restart takes the one before.

**MPI.** The grains are replicated, so rank 0 writes them. The fluid arrays
are gathered to rank 0 and stored by a key independent of the partition:
P1 degrees of freedom by the mesh node's input index
(``mesh.geometry.input_global_indices``), DG ones by the cell's input index
(``mesh.topology.original_cell_index``) and the rank of the vertex within
the cell; each grain's cell likewise. So a checkpoint restarts on the same
number of ranks, and also on a different number (the fluid's parallel
round-off then differs, as it does between runs on different rank counts).
Rank 0 reads the file and broadcasts it.

**Exactness.** On one rank a restart from step n continues bit for bit as the
uninterrupted run (tested, dry and immersed, with the direct and the reused-LU
fluid solvers: the checkpoint holds the fields the kept LU factorisation was
made of, and the restart factorises them again). On 2 ranks
it agrees to round-off (measured 3e-12 m on 1.4e-3 m of motion): the
restarted parallel direct solver factorizes afresh where the uninterrupted one
reuses its first analysis. With the iterative solver the restarted
preconditioner (Schur approximation, GAMG hierarchy) is built afresh, so the
run agrees to the linear solver's tolerance (measured, 20 steps, rtol 1e-7:
2.6e-8 relative on the solution, 4e-13 m on the grain positions).
"""

from __future__ import annotations

import hashlib
import logging
import os
import pickle
import re
from pathlib import Path

import numpy as np

__all__ = [
    "CheckpointError",
    "compare_fingerprints",
    "fingerprint",
    "gather_function",
    "latest_checkpoint",
    "list_checkpoints",
    "read_checkpoint",
    "scatter_function",
    "write_checkpoint",
]

logger = logging.getLogger("gransuspension")

MAGIC = b"GRANSUSPENSION-CHECKPOINT 1\n"
FORMAT = 1
_NAME = re.compile(r"^checkpoint_(\d+)\.gsck$")


class CheckpointError(RuntimeError):
    """A checkpoint that cannot be read or does not fit the scene."""


# ----------------------------------------------------------------- files


def checkpoint_name(step: int) -> str:
    return f"checkpoint_{int(step):09d}.gsck"


def _commit(tmp: Path, final: Path) -> None:
    """Rename the complete temporary file over its final name, then sync the folder."""
    os.replace(tmp, final)
    try:
        fd = os.open(final.parent, os.O_RDONLY)
    except OSError:  # pragma: no cover - platforms without directory fds
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover
        pass
    finally:
        os.close(fd)


def write_checkpoint(path, state: dict, keep: int = 2) -> Path:
    """Write ``state`` to ``path`` atomically (module docstring); keep the newest
    ``keep`` checkpoints of the folder (0: all). Returns the path. One process
    (rank 0) calls it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    for stray in path.parent.glob(".checkpoint_*.tmp*"):  # left by a crash
        try:
            stray.unlink()
        except OSError:  # pragma: no cover
            pass
    payload = pickle.dumps(state, protocol=pickle.HIGHEST_PROTOCOL)
    digest = hashlib.sha256(payload).digest()
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    with open(tmp, "wb") as f:
        f.write(MAGIC)
        f.write(digest)
        f.write(len(payload).to_bytes(8, "little"))
        f.write(payload)
        f.flush()
        os.fsync(f.fileno())
    _commit(tmp, path)
    if keep:
        for old in list_checkpoints(path.parent)[:-keep]:
            if old != path:
                try:
                    old.unlink()
                except OSError:  # pragma: no cover
                    pass
    return path


def read_checkpoint(path) -> dict:
    """The state stored in ``path``; :class:`CheckpointError` if the file is not a
    whole checkpoint (truncated, corrupted, another format)."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as e:
        raise CheckpointError(f"checkpoint {str(path)!r} cannot be read: {e}") from None
    head = len(MAGIC) + 32 + 8
    if not raw.startswith(MAGIC) or len(raw) < head:
        raise CheckpointError(f"checkpoint {str(path)!r} is not a gransuspension checkpoint (or is truncated)")
    digest = raw[len(MAGIC) : len(MAGIC) + 32]
    size = int.from_bytes(raw[len(MAGIC) + 32 : head], "little")
    payload = raw[head:]
    if len(payload) != size or hashlib.sha256(payload).digest() != digest:
        raise CheckpointError(
            f"checkpoint {str(path)!r} is incomplete or corrupted ({len(payload)} of {size} bytes, checksum "
            f"{'mismatch' if len(payload) == size else 'not checked'})"
        )
    state = pickle.loads(payload)
    if not isinstance(state, dict) or state.get("format") != FORMAT:
        raise CheckpointError(f"checkpoint {str(path)!r}: format {state.get('format')!r}, this version reads {FORMAT}")
    return state


def list_checkpoints(directory) -> list[Path]:
    """Checkpoint files of ``directory``, oldest step first (temporary files excluded)."""
    d = Path(directory)
    if not d.is_dir():
        return []
    found = [(int(m.group(1)), p) for p in d.iterdir() if (m := _NAME.match(p.name)) and p.is_file()]
    return [p for _, p in sorted(found)]


def latest_checkpoint(directory) -> tuple[Path, dict] | None:
    """The newest whole checkpoint of ``directory`` and its state (damaged
    ones are skipped with a warning), or None when there is none."""
    for p in reversed(list_checkpoints(directory)):
        try:
            return p, read_checkpoint(p)
        except CheckpointError as e:
            logger.warning("%s: skipped, trying the previous checkpoint", e)
    return None


# -------------------------------------------------------- fluid fields


def _dof_keys(V) -> tuple[np.ndarray, int]:
    """A partition-independent integer key for each local block dof of the
    function space ``V`` (P1 or DG0/DG1 on a simplex mesh), and the block size."""
    mesh = V.mesh
    tdim = mesh.topology.dim
    el = V.ufl_element()
    degree = el.embedded_superdegree
    dofs = V.dofmap.list
    ncell = dofs.shape[0]
    n_local = V.dofmap.index_map.size_local + V.dofmap.index_map.num_ghosts
    keys = np.full(n_local, -1, dtype=np.int64)
    geo = mesh.geometry.dofmaps[0][:ncell]
    inp = np.asarray(mesh.geometry.input_global_indices, dtype=np.int64)
    if not el.discontinuous:
        if degree != 1:
            raise CheckpointError(f"checkpoint: continuous fields of degree {degree} are not supported (P1 only)")
        keys[dofs.ravel()] = inp[geo[:, : dofs.shape[1]]].ravel()
    else:
        orig = np.asarray(mesh.topology.original_cell_index, dtype=np.int64)[:ncell]
        if degree == 0:
            keys[dofs[:, 0]] = orig
        elif degree == 1:
            vert = inp[geo[:, : tdim + 1]]
            rank = np.argsort(np.argsort(vert, axis=1), axis=1)  # vertex order by input index
            keys[dofs.ravel()] = (orig[:, None] * (tdim + 1) + rank[:, : dofs.shape[1]]).ravel()
        else:
            raise CheckpointError(f"checkpoint: DG fields of degree {degree} are not supported")
    return keys, V.dofmap.index_map_bs


def gather_function(f):
    """(sorted keys, values (n, bs)) of a dolfinx Function over all ranks, on
    rank 0 (None on the others). Collective."""
    V = f.function_space
    keys, bs = _dof_keys(V)
    n_own = V.dofmap.index_map.size_local
    vals = f.x.array.reshape(-1, bs)[:n_own]
    comm = V.mesh.comm
    parts = comm.gather((keys[:n_own], vals.copy()), root=0)
    if comm.rank != 0:
        return None
    k = np.concatenate([p[0] for p in parts])
    v = np.concatenate([p[1] for p in parts])
    order = np.argsort(k, kind="stable")
    return k[order], v[order]


def _locate_keys(f, keys: np.ndarray, values: np.ndarray):
    """(index of each owned dof in ``keys`` or None when the stored field does
    not fit this function space, owned count, block size)."""
    V = f.function_space
    mine, bs = _dof_keys(V)
    n_own = V.dofmap.index_map.size_local
    own = mine[:n_own]
    if len(keys) == 0 or values.shape[1:] != (bs,):
        return None, n_own, bs
    idx = np.minimum(np.searchsorted(keys, own), len(keys) - 1)
    return (idx if np.array_equal(keys[idx], own) else None), n_own, bs


def _misfit(comm, f, keys, values, name) -> str | None:
    """Collective: an error message if the stored field does not fit on some rank."""
    from mpi4py import MPI

    idx, _, _ = _locate_keys(f, keys, values)
    n_dofs = f.function_space.dofmap.index_map.size_global
    bad = comm.allreduce(int(idx is None or len(keys) != n_dofs), op=MPI.MAX)
    if bad:
        return (f"checkpoint: the fluid field {name!r} does not fit this mesh (different mesh or function space: "
                f"{len(keys)} stored degrees of freedom, {n_dofs} here)")  # fmt: skip
    return None


def scatter_function(f, keys: np.ndarray, values: np.ndarray, name: str = "field") -> None:
    """Set a Function from :func:`gather_function`'s output (given on every rank). Collective."""
    msg = _misfit(f.function_space.mesh.comm, f, keys, values, name)
    if msg:
        raise CheckpointError(msg)
    idx, n_own, bs = _locate_keys(f, keys, values)
    f.x.array.reshape(-1, bs)[:n_own] = values[idx]
    f.x.scatter_forward()


# -------------------------------------------------------- fingerprint


def _num(x):
    a = np.asarray(x, dtype=float)
    return float(a) if a.ndim == 0 else a.tolist()


def fingerprint(sim) -> dict:
    """The parameters of a scene that a restart should not change silently:
    grain solver and grains, boundaries, fluid and driver settings."""
    gs = sim.grains
    g = gs.grains
    free = ~g.fixed
    rho = g.m[free] / g.volume[free] if free.any() else np.zeros(1)
    fp = {
        "dim": int(g.dim),
        "grains": int(g.n),
        "fixed grains": int(np.count_nonzero(g.fixed)),
        "radius min [m]": float(g.r.min()) if g.n else 0.0,
        "radius max [m]": float(g.r.max()) if g.n else 0.0,
        "grain density min [kg/m^3]": float(rho.min()),
        "grain density max [kg/m^3]": float(rho.max()),
        "initial positions (sha1)": hashlib.sha1(np.ascontiguousarray(g.x).tobytes()).hexdigest()[:16],
        "gravity [m/s^2]": _num(gs.gravity),
        "friction": _num(gs.friction),
        "tolerance [m]": float(gs.tolerance),
        "max_sweeps": int(gs.max_sweeps),
        "max_splits": int(gs.max_splits),
        "max_displacement": float(gs.max_displacement),
        "overlap_recovery": float(gs.overlap_recovery),
        "verify": bool(gs.verify),
        "alert [m]": None if gs.alert is None else float(gs.alert),
        "boundaries": [g_.name for g_ in gs.boundaries.groups],
        "boundary friction": [_num(g_.friction) for g_ in gs.boundaries.groups],
        "boundary entities": int(len(gs.boundaries.entity_kind) + len(gs.boundaries.plane_group)),
        "grain_substeps": int(sim.grain_substeps),
        "fluid": sim.fluid is not None,
    }
    fl = sim.fluid
    if fl is not None:
        m = fl.mesh
        tdim = m.topology.dim
        fp.update({
            "fluid density [kg/m^3]": float(fl.density.value),
            "viscosity [Pa s]": float(fl.viscosity.value),
            "fluid gravity [m/s^2]": _num(fl.gravity),
            "mesh vertices": int(m.geometry.index_map().size_global),
            "mesh cells": int(m.topology.index_map(tdim).size_global),
            "mesh cell size min/max [m]": [float(h) for h in _cell_sizes(fl)],
            "fluid solver": str(fl.solver_kind),
            "fluid mass source": str(getattr(fl, "mass_source", "porosity")),
            "min_porosity": float(sim.coupling.min_porosity),
            "fluid volume factor": float(sim.coupling.volume_factor),
        })  # fmt: skip
    return fp


def _cell_sizes(fluid):
    from gransuspension.validation import fluid_cell_size

    return fluid_cell_size(fluid)


def compare_fingerprints(old: dict, new: dict) -> list[str]:
    """Human-readable differences ``"name: old -> new"`` between two fingerprints."""
    out = []
    for k in sorted(set(old) | set(new), key=lambda s: (s not in old, s)):
        a, b = old.get(k, "(absent)"), new.get(k, "(absent)")
        same = a == b
        if not same and isinstance(a, (float, list)) and isinstance(b, (float, list)):
            try:
                same = np.shape(a) == np.shape(b) and np.allclose(a, b, rtol=1e-12, atol=0.0)
            except TypeError:
                same = False
        if not same:
            out.append(f"{k}: {a!r} -> {b!r}")
    return out


# --------------------------------------------------------- capture / restore

_GRAIN_ARRAYS = ("x", "u", "omega", "r", "m", "inertia", "fixed", "material")
_FLUID_FIELDS = ("w", "w_old", "w_prev", "v", "p", "porosity", "porosity_old", "drag_coefficient", "pressure_drag",
                 "force_density", "solid_flux", "solid_flux_drag", "solid_flux_pressure")
#: fields a restart may drop: the "lu" solver's initial guess (another solver kind ignores it)
_OPTIONAL_FIELDS = ("w_prev",)


def _coupling_original_cells(cp) -> tuple[np.ndarray, np.ndarray]:
    """Each grain's cell as its input index (-1: none) and barycentric
    coordinates, the same on every rank (collective)."""
    from mpi4py import MPI

    n = cp.cell.shape[0]
    orig_all = np.asarray(cp.fluid.mesh.topology.original_cell_index, dtype=np.int64)
    orig = np.full(n, -1, dtype=np.int64)
    own = cp.cell >= 0
    orig[own] = orig_all[cp.cell[own]]
    bary = np.where(own[:, None], cp.bary, 0.0)
    if cp.comm.size > 1:
        o, b = np.empty_like(orig), np.empty_like(bary)
        cp.comm.Allreduce(orig, o, op=MPI.MAX)
        cp.comm.Allreduce(bary, b, op=MPI.SUM)
        orig, bary = o, b
    return orig, bary


def _sum_over_ranks(comm, a: np.ndarray) -> np.ndarray:
    from mpi4py import MPI

    if comm is None or comm.size == 1:
        return a.copy()
    out = np.empty_like(a)
    comm.Allreduce(np.ascontiguousarray(a), out, op=MPI.SUM)
    return out


def _capture_factorisation(fl) -> dict | None:
    """The ``"lu"`` fluid solver's kept factorisation, as the fields it was
    made of (a restart factorises them again: bit for bit on one rank)."""
    kept = fl.linear.kept_factorisation()
    if kept is None:
        return None
    dt, fields = kept
    return {"dt": dt, "fields": {k: gather_function(f) for k, f in fields.items()}}


def _restore_factorisation(fl, saved: dict | None) -> None:
    fl.linear.forget()
    if saved is None or fl.factor_fields is None:
        return  # factorised afresh at the next step
    for name, (keys, values) in saved["fields"].items():
        scatter_function(fl.factor_fields[name], keys, values, f"factorised {name}")
    fl.refactorise(saved["dt"])


def capture(sim, driver: dict) -> dict | None:
    """The whole state of ``sim`` (module docstring) as a dict on rank 0, None
    on the other ranks. Collective under MPI. ``driver``: the simulation's own
    counters and user data."""
    gs = sim.grains
    gr = gs.grains
    c = gs.contacts
    state = {
        "format": FORMAT,
        "step": int(sim.step_count),
        "time": float(gs.time),
        "fingerprint": sim._fingerprint,
        "grains": {**{k: getattr(gr, k).copy() for k in _GRAIN_ARRAYS}, "revision": int(gr.revision)},
        "solver": {
            "time": float(gs.time),
            "step_count": int(gs.step_count),
            "step_alert": float(gs._step_alert),
            "prev": None if gs._prev is None else tuple(np.copy(a) if isinstance(a, np.ndarray) else a
                                                        for a in gs._prev),
            "contacts": {f: (np.copy(getattr(c, f)) if isinstance(getattr(c, f), np.ndarray) else getattr(c, f))
                         for f in ("a", "code", "kind", "group", "normal", "gap", "pn", "pt", "h", "n_grains")},
            "last_report": gs.last_report,
            "revision": int(gs._revision),
        },  # fmt: skip
        "boundaries": {
            "groups": [
                {"name": g.name, "displacement": np.copy(g.displacement), "impulse": np.copy(g.impulse),
                 "dt": float(g.dt)}
                for g in gs.boundaries.groups
            ],
            "grid_reach": float(gs.boundaries._grid_reach),
        },
        "driver": driver,
    }
    fl, cp = sim.fluid, sim.coupling
    if fl is not None:
        fields = {}
        for name in _FLUID_FIELDS:
            f = getattr(fl, name)
            if f is not None:
                fields[name] = gather_function(f)
        orig, bary = _coupling_original_cells(cp)
        own = (cp.cell >= 0)[:, None]
        contact = getattr(cp, "_contact", None)
        n = cp.cell.shape[0]  # the location cache's grains (== gr.n unless grains were added since)
        gamma = cp._gamma if cp._gamma.shape[0] == n else np.zeros(n)
        uhat = cp._uhat if cp._uhat.shape[0] == n else np.zeros((n, cp.dim))
        phi_k = cp._phi_k if cp._phi_k.shape[0] == n else np.ones(n)
        state["fluid"] = {"t": float(fl.t), "steps": int(fl.steps), "dt": float(fl.dt.value), "fields": fields,
                          "w_prev_dt": fl.linear.w_prev_dt, "factor": _capture_factorisation(fl)}  # fmt: skip
        state["coupling"] = {
            "contact": None if contact is None else (int(contact[0]), contact[1].copy()),
            "cell": orig,
            "bary": bary,
            "revision": cp._revision,
            "gamma": _sum_over_ranks(cp.comm, np.where(own[:, 0], gamma, 0.0)),
            "uhat": _sum_over_ranks(cp.comm, np.where(own, uhat, 0.0)),
            "phi_k": _sum_over_ranks(cp.comm, np.where(own[:, 0], phi_k, 0.0)),
            "warned": bool(cp._warned),
            "last_info": cp.last_info,
        }
    rank = 0 if sim.comm is None else sim.comm.rank
    return state if rank == 0 else None


def check_fit(sim, state: dict) -> None:
    """Raise :class:`CheckpointError` (on every rank) if ``state`` cannot go into
    ``sim``: dimension, boundary groups, dry or immersed, fluid mesh. Collective."""
    gs = sim.grains
    gr = gs.grains
    gd = state["grains"]
    if gd["x"].shape[1] != gr.dim:
        raise CheckpointError(f"checkpoint: {gd['x'].shape[1]}D grains, the scene is {gr.dim}D")
    names = [g["name"] for g in state["boundaries"]["groups"]]
    if names != gs.boundaries.names:
        raise CheckpointError(f"checkpoint: boundary groups {names}, the scene has {gs.boundaries.names}")
    fl = sim.fluid
    if (fl is None) != (state.get("fluid") is None):
        raise CheckpointError(
            f"checkpoint of a {'dry' if state.get('fluid') is None else 'immersed'} scene, "
            f"the scene is {'dry' if fl is None else 'immersed'}"
        )
    if fl is not None:
        for name, (keys, values) in state["fluid"]["fields"].items():
            f = getattr(fl, name, None)
            if f is None and name in _OPTIONAL_FIELDS:
                continue
            if f is None:
                raise CheckpointError(f"checkpoint holds the fluid field {name!r}, which this fluid solver lacks")
            msg = _misfit(fl.comm, f, keys, values, name)
            if msg:
                raise CheckpointError(msg)


def restore(sim, state: dict) -> None:
    """Put ``state`` (from :func:`capture`, on every rank) into ``sim``'s objects,
    after :func:`check_fit` (nothing is changed when it does not fit)."""
    from gransuspension.grains.solver import ContactSet

    check_fit(sim, state)
    gs = sim.grains
    gr = gs.grains
    gd = state["grains"]
    for k in _GRAIN_ARRAYS:
        setattr(gr, k, gd[k].copy())
    gr.revision = gd["revision"]
    gr._map = None
    gr._n_taken = gr.n
    sd = state["solver"]
    gs.time = sd["time"]
    gs.step_count = sd["step_count"]
    gs._step_alert = sd["step_alert"]
    gs._prev = None if sd["prev"] is None else tuple(np.copy(a) if isinstance(a, np.ndarray) else a for a in sd["prev"])
    gs.contacts = ContactSet(**{k: (np.copy(v) if isinstance(v, np.ndarray) else v) for k, v in sd["contacts"].items()})
    gs.last_report = sd["last_report"]
    gs._revision = sd["revision"]
    bd = gs.boundaries
    groups = state["boundaries"]["groups"]
    names = [g["name"] for g in groups]
    if names != bd.names:
        raise CheckpointError(f"checkpoint: boundary groups {names}, the scene has {bd.names}")
    for g, saved in zip(bd.groups, groups):
        g.displacement = saved["displacement"].copy()
        g.impulse = saved["impulse"].copy()
        g.dt = saved["dt"]
    reach = state["boundaries"]["grid_reach"]
    if reach > 0 and reach != bd._grid_reach:
        bd._grid = None
        bd.grid(reach / 1.5)  # the same grid as the run had
    fl, cp = sim.fluid, sim.coupling
    if (fl is None) != (state.get("fluid") is None):
        raise CheckpointError(
            f"checkpoint of a {'dry' if state.get('fluid') is None else 'immersed'} scene, "
            f"the scene is {'dry' if fl is None else 'immersed'}"
        )
    if fl is not None:
        fd = state["fluid"]
        for name, (keys, values) in fd["fields"].items():
            f = getattr(fl, name)
            if f is None and name in _OPTIONAL_FIELDS:
                continue
            if f is None:
                raise CheckpointError(f"checkpoint holds the fluid field {name!r}, which this fluid solver lacks")
            scatter_function(f, keys, values, name)
        fl.set_clock(fd["t"], fd["steps"], fd["dt"])
        fl.linear.forget()  # the preconditioner is built anew (the factorisation: below)
        fl.linear.w_prev_dt = fd.get("w_prev_dt")
        _restore_factorisation(fl, fd.get("factor"))
        cd = state["coupling"]
        n = cd["cell"].shape[0]
        orig_all = np.asarray(fl.mesh.topology.original_cell_index, dtype=np.int64)[: cp.n_cells]
        order = np.argsort(orig_all)
        cell = np.full(n, -1, dtype=np.int64)
        have = np.flatnonzero(cd["cell"] >= 0)
        if have.size and order.size:
            pos = np.minimum(np.searchsorted(orig_all[order], cd["cell"][have]), order.size - 1)
            hit = orig_all[order][pos] == cd["cell"][have]
            cell[have[hit]] = order[pos[hit]]
        cp.cell = cell
        cp.bary = cd["bary"].copy()
        cp._revision = cd["revision"]
        mine = cell >= 0
        cp._gamma = np.where(mine, cd["gamma"], 0.0)
        cp._uhat = np.where(mine[:, None], cd["uhat"], 0.0)
        cp._phi_k = np.where(mine, cd["phi_k"], 1.0)
        if cd["contact"] is None:
            if hasattr(cp, "_contact"):
                del cp._contact
        else:
            cp._contact = (cd["contact"][0], cd["contact"][1].copy())
        cp._warned = cd["warned"]
        cp.last_info = cd["last_info"]
        if hasattr(cp, "_grad_p_step"):  # a cache of the pressure gradient: recomputed from the restored p
            cp._grad_p_step = -1
