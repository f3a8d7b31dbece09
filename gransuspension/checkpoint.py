"""Checkpoint and restart of a :class:`~gransuspension.simulation.Simulation`.

One job: put the whole state of a run into one file, atomically, and put it
back so that the run continues exactly as if it had never stopped.

**What a checkpoint holds.** :meth:`Simulation.state_dict
<gransuspension.simulation.Simulation.state_dict>`, which gathers the
``state_dict()`` of each stateful class: the
:class:`~gransuspension.grains.GrainSolver` (time, step count, the last
contact set, the warm-start impulses, the adapted alert distance, the last
report, the contact solver and overlap limit) with its
:class:`~gransuspension.grains.Grains` (every array, the revision counter) and
:class:`~gransuspension.grains.Boundaries` (displacement, impulse and step of
every group, and a fingerprint of their geometry), the
:class:`~gransuspension.fluid.FluidSolver` (its fields, clock, kept
factorisation and a fingerprint of the mesh's geometry), the
:class:`~gransuspension.coupling.Coupling` (the contact forces of the last
step, the grains' cells and barycentric coordinates, the Patankar
coefficients), the driver's counters, its random generator
``Simulation.rng``, the user's accumulators ``Simulation.data`` (a dict the
callback fills: anything that pickles), the output writers' counters, the
objects attached with :meth:`Simulation.attach
<gransuspension.simulation.Simulation.attach>` (a scene's
:class:`~gransuspension.scenes.DragScene`: its phase, drag samples and
stress snapshots), and a fingerprint of the scene's parameters. Only plain
data: dicts, lists, NumPy arrays, numbers and strings (no class of the
package is pickled, so a renamed attribute cannot break an old checkpoint
silently: each ``load_state_dict`` checks what it reads). This module only
writes and reads the files; the layout is versioned (:data:`FORMAT`), and a
checkpoint of another version is refused with a clear error.

**Format.** One file ``checkpoint_<step>.gsck``: a magic line, the SHA-256 of
the payload, and the payload (a pickle; open only checkpoints you trust). A
checkpoint is written to a temporary file in the same folder, flushed to
disk (fsync), then renamed over its final name (``os.replace``, atomic on
POSIX) and the folder is synced: a crash while writing leaves a stray
temporary file (ignored, removed by the next write) and the previous
checkpoints whole. The last ``keep`` checkpoints are kept. A truncated or
corrupted file fails its checksum and the restart takes the one before.

**MPI.** Replicated grains (:class:`~gransuspension.grains.GrainSolver`)
are written by rank 0; distributed ones
(:class:`~gransuspension.grains.DistributedGrainSolver`) are gathered to
rank 0 by grain id into the same layout (warm-start impulses keyed by grain
index in id order), so a dry run checkpointed on N ranks restarts on any
number of ranks, or on one with a ``GrainSolver``. The fluid arrays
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
    "checkpoint_step",
    "compare_fingerprints",
    "envelope",
    "field_misfit",
    "gather_function",
    "latest_checkpoint",
    "list_checkpoints",
    "plain_record",
    "read_checkpoint",
    "scatter_function",
    "write_checkpoint",
]

logger = logging.getLogger("gransuspension")

MAGIC = b"GRANSUSPENSION-CHECKPOINT 1\n"
#: The layout's version: 2 since issue 17 (each class's ``state_dict``; 1 held
#: the classes' private attributes and pickled NamedTuples). Another version is
#: refused with a clear error.
FORMAT = 2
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
    try:
        state = pickle.loads(payload)
    except Exception as e:  # noqa: BLE001 - a class the payload names may be gone
        raise CheckpointError(f"checkpoint {str(path)!r} cannot be unpacked ({type(e).__name__}: {e})") from None
    fmt = state.get("format") if isinstance(state, dict) else None
    if fmt != FORMAT:
        older = " (an older layout: restart it with the gransuspension version that wrote it)" if \
            isinstance(fmt, int) and fmt < FORMAT else ""  # fmt: skip
        raise CheckpointError(f"checkpoint {str(path)!r}: layout version {fmt!r}, this version reads {FORMAT}{older}")
    return state


def checkpoint_step(path) -> int | None:
    """The step of a checkpoint file's name (``checkpoint_<step>.gsck``), None for another name."""
    m = _NAME.match(Path(path).name)
    return int(m.group(1)) if m else None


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
    function space ``V`` (P1, DG0/DG1 or quadrature points on a simplex mesh), and the block size."""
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
    if getattr(el, "is_quadrature", False):
        # quadrature points: the cell's input index, then the point's rank in the
        # cell by its coordinates (independent of the cell's vertex order)
        orig = np.asarray(mesh.topology.original_cell_index, dtype=np.int64)[:ncell]
        npts = dofs.shape[1]
        x = V.tabulate_dof_coordinates()[dofs.ravel()]
        cell = np.repeat(np.arange(ncell), npts)
        order = np.lexsort((x[:, 2], x[:, 1], x[:, 0], cell))  # by cell, then by coordinates
        rank = np.empty(ncell * npts, np.int64)
        rank[order] = np.tile(np.arange(npts), ncell)
        keys[dofs.ravel()] = orig[cell] * npts + rank
    elif not el.discontinuous:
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


def field_misfit(comm, f, keys, values, name) -> str | None:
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
    msg = field_misfit(f.function_space.mesh.comm, f, keys, values, name)
    if msg:
        raise CheckpointError(msg)
    idx, n_own, bs = _locate_keys(f, keys, values)
    f.x.array.reshape(-1, bs)[:n_own] = values[idx]
    f.x.scatter_forward()


# -------------------------------------------------------- fingerprint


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


# ---------------------------------------------------------- the layout


def plain_record(record) -> dict | None:
    """A report (dataclass or NamedTuple) as a plain dict of its fields, for a
    ``state_dict`` (None stays None); ``Type(**d)`` builds it again and fails
    loudly if a field was renamed."""
    import dataclasses

    if record is None:
        return None
    if dataclasses.is_dataclass(record):
        return {f.name: getattr(record, f.name) for f in dataclasses.fields(record)}
    return dict(record._asdict())


def envelope(state: dict) -> dict:
    """The file's layout around :meth:`Simulation.state_dict
    <gransuspension.simulation.Simulation.state_dict>`: ``format`` (this
    layout's version, :data:`FORMAT`), ``step``, ``time`` and ``fingerprint``
    (read without unpacking the rest) and ``state``."""
    return {"format": FORMAT, "step": int(state["driver"]["step_count"]), "time": float(state["grain_solver"]["time"]),
            "fingerprint": state["fingerprint"], "state": state}  # fmt: skip
