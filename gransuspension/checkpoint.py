"""Checkpoint and restart of a :class:`~gransuspension.simulation.Simulation`.

One job: put the whole state of a run into files, atomically, each rank its
own part, and put it back, on the same or another number of ranks, so that
the run continues exactly as if it had never stopped.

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
callback fills), the output writers' counters, the objects attached with
:meth:`Simulation.attach <gransuspension.simulation.Simulation.attach>` (a
scene's :class:`~gransuspension.scenes.DragScene`: its phase, drag samples
and stress snapshots), and a fingerprint of the scene's parameters. Only
plain data (dicts, lists, NumPy arrays, numbers, strings) and
:class:`~gransuspension.h5state.Keyed` tables, each rank's piece of what is
distributed: the fluid's degrees of freedom, distributed grains and their
warm-start impulses. No class of the package is stored, so a renamed
attribute cannot break an old checkpoint silently: each ``load_state_dict``
checks what it reads. This module only writes and reads the files.

**Format** (layout version :data:`FORMAT` = 3). A checkpoint is a folder
``checkpoint_<step>.gsck/`` holding

- ``rank<r>.h5``, one HDF5 file per rank that wrote it (serial h5py, each rank
  its own file): attributes ``format``, ``rank``, ``ranks``; the group
  ``state``, the state tree (:mod:`gransuspension.h5state`: dicts as groups,
  arrays as datasets, scalars as attributes, each table's rows with their
  keys); ``rank0.h5`` holds the whole tree (what is replicated over the ranks
  is written by rank 0 only) with rank 0's pieces, ``rank<r>.h5`` only rank
  r's pieces, at the same paths. Each file holds the rows its rank owns and
  no other;
- ``manifest.json``, written last: ``format``, ``step``, ``time``, ``ranks``
  and each file's ``name``, ``bytes`` and ``sha256``.

The ranks write into ``.checkpoint_<step>.gsck.tmp/``; each file is built in
memory, hashed, written and flushed to disk (fsync); rank
0 then writes the manifest, syncs the folder and renames it over its final
name (``os.replace``, atomic on POSIX; a checkpoint of the same step already
there is first moved aside). A crash while writing leaves a stray temporary
folder (removed by the next write) and the previous checkpoints whole. The
last ``keep`` checkpoints are kept. A checkpoint with a missing, truncated or
corrupted file fails its checksum and the restart takes the one before. A
manifest or file of another layout version is refused with a clear error
naming both versions; a one-file ``.gsck`` of layout 2 (a pickle, before
this layout) is refused, not read: restart it with the version that wrote it.

**MPI: nothing is gathered to one rank.** Each rank writes its own pieces,
keyed independently of the partition: P1 degrees of freedom by the mesh
node's input index (``mesh.geometry.input_global_indices``), DG ones by the
cell's input index (``mesh.topology.original_cell_index``) and the rank of
the vertex within the cell, quadrature points by the cell and the point's
rank by coordinates (:mod:`gransuspension.fluid.keyed`, which also reduces
the mesh's fingerprint without a gather); distributed grains by id, their
warm-start impulses by (grain id, partner). The collectives of a write carry a few numbers per rank
(errors, file sizes and hashes). On a restart every rank reads the manifest
and the tree of ``rank0.h5``, checks the SHA-256 of the files ``r``, ``r +
P``... (each file hashed by one rank), and reads from each rank's file only
the keys and the span of rows its own degrees of freedom need, one field and
one file at a time. Cost: each rank reads every file's key arrays (8 bytes
per degree of freedom of each function space), and with another partition
up to each field's rows; memory holds one file's piece of one field at a
time. Distributed grains are read whole by every rank (the new partition
needs every position), as the replicated grains are. So a checkpoint restarts
on the same number of ranks, and also on a different number (the fluid's
parallel round-off then differs, as it does between runs on different rank
counts). Every rank must see the checkpoint folder (a shared file system).
Measured (``benchmarks/results/checkpoint_io.json``, 17k fluid degrees of
freedom): 2.9 MB against 4.4 MB for layout 2's pickle (a function space's
keys stored once), write and restart times within the shared machine's noise
of layout 2's, on 1 and 2 ranks.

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
import json
import logging
import os
import re
import shutil
from pathlib import Path

import numpy as np

from gransuspension.h5state import Keyed, read_tree, table_info, write_keyed, write_tree

__all__ = [
    "CheckpointError",
    "Keyed",
    "checkpoint_step",
    "compare_fingerprints",
    "envelope",
    "find_checkpoint",
    "is_checkpoint",
    "latest_checkpoint",
    "list_checkpoints",
    "set_aside_after",
    "plain_record",
    "read_checkpoint",
    "write_checkpoint",
]

logger = logging.getLogger("gransuspension")

#: the first bytes of a one-file checkpoint of layout 2 (refused, recognised)
MAGIC = b"GRANSUSPENSION-CHECKPOINT 1\n"
#: The layout's version: 3 since the HDF5 folders (2: one pickle file of
#: each class's ``state_dict``; 1: the classes' private attributes). Another
#: version is refused with a clear error.
FORMAT = 3
MANIFEST = "manifest.json"
_NAME = re.compile(r"^checkpoint_(\d+)\.gsck$")


class CheckpointError(RuntimeError):
    """A checkpoint that cannot be read or does not fit the scene."""


def _h5py():
    """h5py, or a CheckpointError saying why it does not load."""
    try:
        import h5py
    except (ImportError, ValueError) as e:
        raise CheckpointError(
            f"checkpoints need h5py, which does not load ({type(e).__name__}: {e}); with "
            "dolfinx loaded first its HDF5 must be h5py's (h5py<3.16: HDF5 1.14, as "
            "dolfinx-solver's)"
        ) from None
    return h5py


# ----------------------------------------------------------------- names


def checkpoint_name(step: int) -> str:
    return f"checkpoint_{int(step):09d}.gsck"


def checkpoint_step(path) -> int | None:
    """The step of a checkpoint's name (``checkpoint_<step>.gsck``), None for another name."""
    m = _NAME.match(Path(path).name)
    return int(m.group(1)) if m else None


def is_checkpoint(path) -> bool:
    """Whether ``path`` is one checkpoint (by its name or its manifest), not a folder of them."""
    p = Path(path)
    return checkpoint_step(p) is not None or (p / MANIFEST).is_file()


def list_checkpoints(directory) -> list[Path]:
    """Checkpoints of ``directory``, oldest step first (temporary folders
    excluded; one-file checkpoints of layout 2 included, to be refused clearly)."""
    d = Path(directory)
    if not d.is_dir():
        return []
    found = [(int(m.group(1)), p) for p in d.iterdir() if (m := _NAME.match(p.name))]
    return [p for _, p in sorted(found)]


# ---------------------------------------------------------------- writing


def _size_rank(comm) -> tuple[int, int]:
    return (1, 0) if comm is None else (comm.size, comm.rank)


def _agree(comm, err: BaseException | None, path) -> None:
    """Collective: raise on every rank when one failed (its own exception on
    that rank, a CheckpointError naming it on the others)."""
    size, _ = _size_rank(comm)
    msgs = [None if err is None else repr(err)] if size == 1 else comm.allgather(None if err is None else repr(err))
    if err is not None:
        raise err
    for r, m in enumerate(msgs):
        if m is not None:
            raise CheckpointError(f"checkpoint: rank {r} failed to write {path}: {m}")


def _remove(p: Path) -> None:
    try:
        shutil.rmtree(p) if p.is_dir() and not p.is_symlink() else p.unlink()
    except OSError:  # pragma: no cover
        pass


def _fsync_dir(d: Path) -> None:
    try:
        fd = os.open(d, os.O_RDONLY)
    except OSError:  # pragma: no cover - platforms without directory fds
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover
        pass
    finally:
        os.close(fd)


def _write_file(path: Path, data: bytes) -> None:
    with open(path, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())


def _commit(tmp: Path, final: Path) -> None:
    """Rename the complete temporary folder over its final name, then sync the parent folder."""
    os.replace(tmp, final)
    _fsync_dir(final.parent)


def _rank_file(state: dict, rank: int, size: int) -> bytes:
    """The HDF5 image of one rank's file (built in memory, whole once closed)."""
    import io

    h5py = _h5py()
    buf = io.BytesIO()
    with h5py.File(buf, "w", libver=("v110", "v110")) as f:
        f.attrs["format"] = FORMAT
        f.attrs["rank"] = rank
        f.attrs["ranks"] = size
        tree, keys = f.create_group("state"), f.create_group("keys")
        if rank == 0:
            write_tree(tree, state, keys)
        else:
            write_keyed(tree, state, keys)
    return buf.getvalue()


def write_checkpoint(path, state: dict, comm=None, keep: int = 2) -> Path:
    """Write ``state`` (:func:`envelope`: this rank's) as the checkpoint
    folder ``path`` (module docstring), collectively over ``comm`` (None: one
    process); keep the newest ``keep`` checkpoints of the folder (0: all).
    Returns the path. A failure on any rank raises on every rank."""
    path = Path(path)
    size, rank = _size_rank(comm)
    tmp = path.with_name(f".{path.name}.tmp")
    err = None
    if rank == 0:
        try:
            if path.exists() and not (path.is_dir() and (path / MANIFEST).is_file()):
                raise CheckpointError(f"checkpoint: {str(path)!r} is in the way: allowed a new path or a checkpoint "
                                      f"folder (with {MANIFEST}) to replace")  # fmt: skip
            path.parent.mkdir(parents=True, exist_ok=True)
            for stray in path.parent.glob(".checkpoint_*.tmp*"):  # left by a crash
                _remove(stray)
            tmp.mkdir()
        except BaseException as e:  # noqa: BLE001 - every rank must learn of it
            err = e
    _agree(comm, err, path)
    entry = None
    try:
        image = _rank_file(state, rank, size)
        entry = {"name": f"rank{rank}.h5", "bytes": len(image), "sha256": hashlib.sha256(image).hexdigest()}
        _write_file(tmp / entry["name"], image)
        del image
    except BaseException as e:  # noqa: BLE001
        err = e
    _agree(comm, err, path)
    entries = [entry] if size == 1 else comm.gather(entry, root=0)  # a name, a size and a hash per rank
    if rank == 0:
        try:
            manifest = {"format": FORMAT, "step": state.get("step"), "time": state.get("time"), "ranks": size,
                        "files": entries}  # fmt: skip
            _write_file(tmp / MANIFEST, json.dumps(manifest, indent=1).encode())
            _fsync_dir(tmp)
            old = path.with_name(f".{path.name}.tmp.old") if path.exists() else None
            if old is not None:
                os.replace(path, old)
            _commit(tmp, path)
            if old is not None:
                _remove(old)
            if keep:
                for p in list_checkpoints(path.parent)[:-keep]:
                    if p != path:
                        _remove(p)
        except BaseException as e:  # noqa: BLE001
            err = e
    _agree(comm, err, path)
    return path


# ---------------------------------------------------------------- reading


def _agreed(comm, msg: str | None) -> None:
    """Collective: raise CheckpointError on every rank with the first rank's message, if any."""
    size, _ = _size_rank(comm)
    msgs = [msg] if size == 1 else comm.allgather(msg)
    first = next((m for m in msgs if m is not None), None)
    if first is not None:
        raise CheckpointError(first)


def _manifest(path: Path) -> dict:
    where = f"checkpoint {str(path)!r}"
    if path.is_file():
        with open(path, "rb") as f:
            head = f.read(len(MAGIC))
        if head == MAGIC:
            raise CheckpointError(f"{where}: layout version 2 (one pickle file), this version reads {FORMAT} only "
                                  f"(a folder of rank<r>.h5 files and {MANIFEST}): an older layout, restart it with "
                                  "the gransuspension version that wrote it")  # fmt: skip
        raise CheckpointError(f"{where} is not a gransuspension checkpoint")
    if not path.is_dir():
        raise CheckpointError(f"{where} cannot be read: no such folder")
    try:
        m = json.loads((path / MANIFEST).read_text())
    except FileNotFoundError:
        raise CheckpointError(f"{where} is incomplete or corrupted (no {MANIFEST}: its write did not end)") from None
    except (OSError, ValueError) as e:
        raise CheckpointError(f"{where} is incomplete or corrupted ({MANIFEST}: {e})") from None
    fmt = m.get("format") if isinstance(m, dict) else None
    if fmt != FORMAT:
        older = " (an older layout: restart it with the gransuspension version that wrote it)" if \
            isinstance(fmt, int) and fmt < FORMAT else ""  # fmt: skip
        raise CheckpointError(f"{where}: layout version {fmt!r}, this version reads {FORMAT} only{older}")
    files = m.get("files")
    if not (isinstance(files, list) and files and m.get("ranks") == len(files)
            and all(isinstance(e, dict) and {"name", "bytes", "sha256"} <= set(e) for e in files)):  # fmt: skip
        raise CheckpointError(f"{where} is incomplete or corrupted ({MANIFEST} lists no whole set of files)")
    return m


def _verify(path: Path, entry: dict) -> str | None:
    """An error message if a file is missing, of another size or fails its checksum."""
    f = path / entry["name"]
    where = f"checkpoint {str(path)!r} is incomplete or corrupted"
    try:
        n = f.stat().st_size
        if n != entry["bytes"]:
            return f"{where} ({entry['name']}: {n} of {entry['bytes']} bytes)"
        h = hashlib.sha256()
        with open(f, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 22), b""):
                h.update(block)
    except OSError as e:
        return f"{where} ({entry['name']}: {e})"
    return None if h.hexdigest() == entry["sha256"] else f"{where} ({entry['name']}: checksum mismatch)"


class _FilePiece:
    """One rank's piece of a :class:`Keyed` table in its file, read when asked."""

    def __init__(self, file: Path, group: str, cache: dict):
        self.file, self.group, self._cache = file, group, cache
        self.n, self._digest, self._meta = 0, None, {}

    def load_meta(self, f) -> None:
        g = f[self.group]
        if g.attrs.get("__kind__") != "keyed":
            raise KeyError(f"{self.group} is not a table")
        info = table_info(g)
        self.n, self._digest = int(info["n"]), str(info["key"])
        self._meta = {nm: (g[nm].shape[1:], g[nm].dtype) for nm in info["columns"]}

    def key(self) -> np.ndarray:
        k = (self.file, self._digest)
        if k not in self._cache:
            with _h5py().File(self.file, "r") as f:
                self._cache[k] = f["keys"][self._digest][()]
        return self._cache[k]

    def meta(self, name):
        return self._meta[name]

    def rows(self, name, lo, hi):
        with _h5py().File(self.file, "r") as f:
            return f[self.group][name][lo:hi]


def _read_tree(path: Path, manifest: dict) -> dict:
    h5py = _h5py()
    files = [path / e["name"] for e in manifest["files"]]
    cache: dict = {}
    pieces: dict[Path, list] = {f: [] for f in files}

    def keyed(group: str) -> Keyed:
        ps = [_FilePiece(f, group, cache) for f in files]
        for f, p in zip(files, ps):
            pieces[f].append(p)
        return Keyed.from_pieces(ps, tuple(table_info(root[group])["columns"]))

    for r, f in enumerate(files):
        with h5py.File(f, "r") as h:
            fmt, rank, ranks = (h.attrs.get(k) for k in ("format", "rank", "ranks"))
            fmt, rank, ranks = (None if v is None else v.item() for v in (fmt, rank, ranks))
            if (fmt, rank, ranks) != (FORMAT, r, len(files)):
                raise CheckpointError(
                    f"checkpoint {str(path)!r}: {f.name} of layout version {fmt!r} (rank {rank!r} "
                    f"of {ranks!r}), this version reads {FORMAT} only (rank {r} of {len(files)})"
                )
            if r == 0:
                root = h
                state = read_tree(h["state"], keyed)
            for p in pieces[f]:
                p.load_meta(h)
    return state


def read_checkpoint(path, comm=None) -> dict:
    """The state stored in the checkpoint folder ``path`` (its tables read
    lazily: :class:`~gransuspension.h5state.Keyed`), collectively over ``comm``
    (None: one process). :class:`CheckpointError` on every rank if it is not a
    whole checkpoint (a file missing, truncated or corrupted, another layout version)."""
    path = Path(path)
    size, rank = _size_rank(comm)
    manifest, msg = None, None
    try:
        manifest = _manifest(path)
    except CheckpointError as e:
        msg = str(e)
    _agreed(comm, msg)
    files = manifest["files"]
    for i in range(rank, len(files), size):  # each file hashed by one rank
        msg = msg or _verify(path, files[i])
    _agreed(comm, msg)
    state = None
    try:
        state = _read_tree(path, manifest)
    except CheckpointError as e:
        msg = str(e)
    except (OSError, KeyError, ValueError) as e:
        msg = f"checkpoint {str(path)!r} cannot be read ({type(e).__name__}: {e})"
    _agreed(comm, msg)
    if isinstance(state, dict) and isinstance(state.get("state"), dict) and "fingerprint" in state["state"]:
        state["fingerprint"] = state["state"]["fingerprint"]
    return state


def latest_checkpoint(directory, comm=None) -> tuple[Path, dict] | None:
    """The newest whole checkpoint of ``directory`` and its state (damaged
    ones are skipped with a warning), or None when there is none. Collective."""
    _, rank = _size_rank(comm)
    for p in reversed(list_checkpoints(directory)):
        try:
            return p, read_checkpoint(p, comm)
        except CheckpointError as e:
            if rank == 0:
                logger.warning("%s: skipped, trying the previous checkpoint", e)
    return None


def find_checkpoint(where, comm=None) -> tuple[Path, dict]:
    """The checkpoint ``where`` names and its state: ``where`` is a checkpoint
    folder, or a directory whose newest whole checkpoint is taken (damaged
    ones skipped). :class:`CheckpointError` when there is none, saying why
    the newest was skipped. Collective."""
    where = Path(where)
    if not (where.is_dir() and not is_checkpoint(where)):
        return where, read_checkpoint(where, comm)
    found = latest_checkpoint(where, comm)
    if found is None:
        err = f"restart: no whole checkpoint in {str(where)!r}"
        files = list_checkpoints(where)
        if files:
            try:
                read_checkpoint(files[-1], comm)
            except CheckpointError as e:
                err += f" (the newest, {files[-1].name}, skipped: {e})"
        raise CheckpointError(err)
    return found


def set_aside_after(directory, step: int) -> list[Path]:
    """Rename the checkpoints of ``directory`` after ``step`` to
    ``<name>.abandoned`` (those of a continuation a restart from ``step``
    abandons: they are then neither the latest nor kept over new ones).
    Returns their old paths. Call on one rank."""
    later = [p for p in list_checkpoints(directory) if (checkpoint_step(p) or -1) > step]
    for p in later:
        p.rename(p.with_name(p.name + ".abandoned"))
    return later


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
    layout's version, :data:`FORMAT`), ``step``, ``time`` (also in the
    manifest) and ``state``. :func:`read_checkpoint` adds ``fingerprint``
    (the state's)."""
    return {"format": FORMAT, "step": int(state["driver"]["step_count"]), "time": float(state["grain_solver"]["time"]),
            "state": state}  # fmt: skip
