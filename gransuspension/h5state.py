"""Plain-data state trees in HDF5 groups, and tables keyed independently of the partition.

One job: put a ``state_dict()`` (dicts with string keys, lists, tuples, NumPy
arrays, numbers, strings, None, and :class:`Keyed` tables) into an HDF5 group
and read it back exactly (the same types, dtypes, key order and bits). It
knows nothing of what the state means; :mod:`gransuspension.checkpoint` puts
the groups into files.

**The mapping.** Each container is a group with ``__kind__`` and, in the JSON
attribute ``__members__``, the type of each member that is not a group
(``[tag, value]`` for a scalar):

- a dict with string keys: ``__kind__ = "dict"``, its keys in order in the
  JSON attribute ``__keys__``, each member named by its key (``%``, ``/``, a
  leading ``__``, ``.`` and the empty key percent-escaped);
- a list or tuple: ``__kind__ = "list"`` or ``"tuple"``, members named
  ``"0"``, ``"1"``..., its length in ``__len__``;
- a non-empty list (or tuple) of Python floats only, of ints only or of bools
  only: one dataset (``["floats", is_tuple]``, ``"ints"``, ``"bools"``);
- a NumPy array of booleans or numbers: a dataset (``["array"]``), its dtype
  and shape kept;
- a :class:`Keyed` table: a group, ``__kind__ = "keyed"``, one dataset per
  column (rows sorted by key) and the key, a dataset of the file's ``keys``
  group named by its SHA-1 (fields of one function space share one key
  array), described by the JSON attribute ``__table__`` (``key``,
  ``columns``, ``n``);
- a scalar: ``["none"]``, ``["bool", v]``, ``["int", v]``, ``["bigint",
  "<decimal>"]`` (beyond 64 bits: the random generator's state), ``["float",
  v]`` (JSON's shortest repr: exact; NaN and infinities as Python writes
  them), ``["str", v]``, ``["np:<dtype>", v]`` (a NumPy number);
- anything else (a dict with keys other than strings, an array of objects or
  strings, an object of the user's ``Simulation.data``): its pickle as a
  ``uint8`` dataset (``["pickle"]``; read only files you trust). The
  package's own states need none.
"""

from __future__ import annotations

import hashlib
import json
import pickle
from collections.abc import Mapping

import numpy as np

from gransuspension.validation import invalid, real_array

__all__ = ["Keyed", "read_tree", "table_info", "write_keyed", "write_tree"]

_INT64 = (-(2**63), 2**63 - 1)


class Keyed:
    """Rows keyed by a partition-independent integer (a mesh node's input
    index, a grain's id...): a rank's piece of a distributed table in a
    ``state_dict``, or, read back from a checkpoint, the union of every rank's
    piece (read from the files when asked, never held whole unless asked).

    Parameters
    ----------
    key
        (n,) integer keys of this rank's rows (each key once over all ranks).
    columns
        name -> array with n rows.
    comm
        the communicator of an in-memory piece: :meth:`whole` and
        :meth:`total` then reduce over it (collective); None for one process.
    order
        the permutation that sorts ``key``, when known (computed otherwise).
    """

    def __init__(self, key, columns: dict, comm=None, order=None):
        key = real_array("key", key, shape=(-1,), integer=True)
        if not isinstance(columns, Mapping):
            raise invalid("columns", columns, "a dict name -> array with one row per key")
        cols = {str(k): np.asarray(v) for k, v in columns.items()}
        for k, v in cols.items():
            if v.shape[:1] != key.shape:
                raise invalid(f"columns[{k!r}]", v, f"an array with one row per key ({key.size} rows)",
                              f"got shape {v.shape}")  # fmt: skip
        order = np.argsort(key, kind="stable") if order is None else order
        cols = {k: v[order] for k, v in cols.items()}
        self.columns = tuple(cols)
        self._pieces = [_MemoryPiece(key[order], cols)]
        self._comm = comm if comm is not None and comm.size > 1 else None

    @classmethod
    def from_pieces(cls, pieces: list, columns: tuple) -> Keyed:
        """A table made of pieces read from files (each with ``n``,
        ``key()``, ``meta(name)`` and ``rows(name, lo, hi)``)."""
        self = cls.__new__(cls)
        self.columns, self._pieces, self._comm = tuple(columns), list(pieces), None
        return self

    @property
    def local(self):
        """The in-memory piece (for writing): (sorted keys, columns); None when read from files."""
        p = self._pieces[0]
        return (p.key(), p.cols) if isinstance(p, _MemoryPiece) and len(self._pieces) == 1 else None

    def total(self) -> int:
        """The number of rows over all pieces (collective for an in-memory piece under MPI)."""
        n = sum(p.n for p in self._pieces)
        return int(self._comm.allreduce(n)) if self._comm is not None else n

    def row_shape(self, name: str) -> tuple[tuple, np.dtype]:
        """(shape of one row, dtype) of a column."""
        return self._pieces[0].meta(name)

    def take(self, keys, names=None) -> dict | None:
        """The rows of ``keys`` (any order) as name -> array, or None when a
        key is in no piece. Reads of each piece only the span of rows it
        needs; an in-memory piece under MPI answers for its own rows only."""
        keys = np.asarray(keys, dtype=np.int64)
        names = self.columns if names is None else tuple(names)
        out = {}
        for nm in names:
            shape, dtype = self.row_shape(nm)
            out[nm] = np.zeros((len(keys), *shape), dtype=dtype)
        found = np.zeros(len(keys), dtype=bool)
        for p in self._pieces:
            pk = p.key()
            if len(pk) == 0 or len(keys) == 0:
                continue
            pos = np.minimum(np.searchsorted(pk, keys), len(pk) - 1)
            hit = pk[pos] == keys
            if not hit.any():
                continue
            lo, hi = int(pos[hit].min()), int(pos[hit].max()) + 1
            for nm in names:
                out[nm][hit] = p.rows(nm, lo, hi)[pos[hit] - lo]
            found |= hit
        return out if found.all() else None

    def whole(self) -> tuple[np.ndarray, dict]:
        """(every key, sorted; every column in that order): all pieces
        (gathered over ``comm`` for an in-memory piece: collective)."""
        parts = [(p.key(), {nm: p.rows(nm, 0, p.n) for nm in self.columns}) for p in self._pieces]
        if self._comm is not None:
            parts = [q for got in self._comm.allgather(parts) for q in got]
        key = np.concatenate([k for k, _ in parts]) if parts else np.zeros(0, np.int64)
        order = np.argsort(key, kind="stable")
        cols = {nm: np.concatenate([c[nm] for _, c in parts])[order] for nm in self.columns}
        return key[order], cols


class _MemoryPiece:
    def __init__(self, key, cols):
        self._key, self.cols, self.n = key, cols, len(key)

    def key(self):
        return self._key

    def meta(self, name):
        v = self.cols[name]
        return v.shape[1:], v.dtype

    def rows(self, name, lo, hi):
        return self.cols[name][lo:hi]


# ------------------------------------------------------------------ writing


def _link(k: str) -> str:
    """The HDF5 name of a dict key: ``%`` and ``/`` percent-escaped, a leading
    ``__`` (kept for the layout's attributes) as ``%5F_``, ``.`` as ``%2E``, the empty key as ``%``."""
    n = k.replace("%", "%25").replace("/", "%2F")
    if n.startswith("__"):
        n = "%5F" + n[1:]
    return {"": "%", ".": "%2E"}.get(n, n)


def _homogeneous(v) -> str | None:
    if not v:
        return None
    for kind, typ in (("floats", float), ("bools", bool), ("ints", int)):
        if all(type(x) is typ for x in v):
            if kind == "ints" and not all(_INT64[0] <= x <= _INT64[1] for x in v):
                return None
            return kind
    return None


def _scalar(v) -> list | None:
    """[type tag, JSON value] of a scalar leaf, or None (floats exact: JSON
    writes their shortest repr, NaN and infinities as Python's json does)."""
    if v is None:
        return ["none"]
    t = type(v)
    if t is int:
        return ["int", v] if _INT64[0] <= v <= _INT64[1] else ["bigint", str(v)]
    if t in (bool, float, str):
        return [t.__name__, v]
    if isinstance(v, np.generic) and v.dtype.kind in "biuf":
        return ["np:" + v.dtype.str, v.item()]
    return None


def _put(group, name: str, v, members: dict, keys_group) -> None:
    if isinstance(v, Keyed):
        _put_keyed(group.create_group(name), v, keys_group)
    elif isinstance(v, dict) and all(type(k) is str for k in v):
        write_tree(group.create_group(name), v, keys_group)
    elif type(v) in (list, tuple):
        kind = _homogeneous(v)
        if kind is None:
            write_tree(group.create_group(name), v, keys_group)
        else:
            group.create_dataset(name, data=np.array(v, dtype={"floats": np.float64, "bools": np.bool_,
                                                                "ints": np.int64}[kind]))  # fmt: skip
            members[name] = [kind, type(v) is tuple]
    elif isinstance(v, np.ndarray) and v.dtype.kind in "biufc" and not v.dtype.fields:
        group.create_dataset(name, data=v)
        members[name] = ["array"]
    elif (leaf := _scalar(v)) is not None:
        members[name] = leaf
    else:
        group.create_dataset(name, data=np.frombuffer(pickle.dumps(v, protocol=pickle.HIGHEST_PROTOCOL), np.uint8))
        members[name] = ["pickle"]


def write_tree(group, tree, keys_group) -> None:
    """Write ``tree`` (a dict with string keys, a list or a tuple) into the
    empty HDF5 ``group``; :class:`Keyed` keys go to ``keys_group``."""
    members: dict[str, list] = {}
    if isinstance(tree, dict):
        group.attrs["__kind__"] = "dict"
        group.attrs["__keys__"] = json.dumps(list(tree))
        items = ((_link(k), v) for k, v in tree.items())
    else:
        group.attrs["__kind__"] = "tuple" if isinstance(tree, tuple) else "list"
        group.attrs["__len__"] = len(tree)
        items = ((str(i), v) for i, v in enumerate(tree))
    for k, v in items:
        _put(group, k, v, members, keys_group)
    group.attrs["__members__"] = json.dumps(members)


def _put_keyed(group, table: Keyed, keys_group) -> None:
    local = table.local
    if local is None:
        raise invalid("tree", "a Keyed table read from files", "Keyed tables held in memory",
                      "one read from a checkpoint cannot be written again: build one of its whole() rows")  # fmt: skip
    key, cols = local
    key = np.ascontiguousarray(key, dtype=np.int64)
    digest = hashlib.sha1(key.tobytes()).hexdigest()
    if digest not in keys_group:
        keys_group.create_dataset(digest, data=key)
    group.attrs["__kind__"] = "keyed"
    group.attrs["__table__"] = json.dumps({"key": digest, "columns": list(cols), "n": len(key)})
    for nm, v in cols.items():
        group.create_dataset(nm, data=np.ascontiguousarray(v))


def table_info(group) -> dict:
    """``key`` (the name of its keys in the file's ``keys`` group), ``columns``
    and ``n`` (its rows) of a table's group."""
    return json.loads(group.attrs["__table__"])


def write_keyed(group, tree, keys_group) -> int:
    """Write only the :class:`Keyed` tables of ``tree``, each at its path
    below ``group`` (a rank's pieces, the rest being rank 0's); returns how many."""
    count = 0

    def walk(node, path):
        nonlocal count
        if isinstance(node, Keyed):
            _put_keyed(group.create_group(path), node, keys_group)
            count += 1
        elif isinstance(node, dict) and all(type(k) is str for k in node):
            for k, v in node.items():
                walk(v, f"{path}/{_link(k)}" if path else _link(k))
        elif type(node) in (list, tuple) and _homogeneous(node) is None:
            for i, v in enumerate(node):
                walk(v, f"{path}/{i}" if path else str(i))

    walk(tree, "")
    return count


# ------------------------------------------------------------------ reading


def _member(group, name, m, keyed):
    tag = m[0]
    if tag == "none":
        return None
    if tag in ("int", "bool", "float", "str"):
        return m[1]
    if tag == "bigint":
        return int(m[1])
    if tag.startswith("np:"):
        return np.dtype(tag[3:]).type(m[1])
    ds = group[name]
    if tag == "array":
        return np.array(ds[()]) if ds.shape == () else ds[()]
    if tag in ("floats", "ints", "bools"):
        out = ds[()].tolist()
        return tuple(out) if m[1] else out
    if tag == "pickle":
        return pickle.loads(np.asarray(ds[()], np.uint8).tobytes())
    raise ValueError(f"{group.name}/{name}: unknown member type {tag!r}")


def read_tree(group, keyed):
    """The tree :func:`write_tree` wrote into ``group``; each :class:`Keyed`
    table is ``keyed(path of its group in the file)``. ValueError on a group it
    does not know (a damaged file)."""
    kind = group.attrs.get("__kind__")
    members = json.loads(group.attrs.get("__members__", "{}"))
    if kind == "dict":
        keys = json.loads(group.attrs["__keys__"])
        names = [_link(k) for k in keys]
    elif kind in ("list", "tuple"):
        names = [str(i) for i in range(int(group.attrs["__len__"]))]
    else:
        raise ValueError(f"{group.name}: not a state group (kind {kind!r})")
    vals = []
    for k in names:
        if k in members:
            vals.append(_member(group, k, members[k], keyed))
        else:
            child = group[k]
            vals.append(keyed(child.name) if child.attrs.get("__kind__") == "keyed" else read_tree(child, keyed))
    if kind == "dict":
        return dict(zip(keys, vals))
    return tuple(vals) if kind == "tuple" else vals
