"""Plain-data state trees in HDF5 groups, and tables keyed independently of the partition.

One job: put a ``state_dict()`` (dicts with string keys, lists, tuples, NumPy
arrays, numbers, strings, None, and :class:`Keyed` tables) into an HDF5 group
and read it back exactly (the same types, dtypes, key order and bits). It
knows nothing of what the state means; :mod:`gransuspension.checkpoint` puts
the groups into files.

**The mapping** (every group carries ``__kind__``):

- a dict with string keys: a group, ``__kind__ = "dict"``, its keys in order
  in the JSON attribute ``__keys__``, each member named by its key (``%``,
  ``/``, a leading ``__``, ``.`` and the empty key percent-escaped);
- a list or tuple: a group, ``__kind__ = "list"`` or ``"tuple"``, members
  named ``"0"``, ``"1"``..., its length in ``__len__``; a non-empty list (or
  tuple) of Python floats only, of ints only or of bools only: one dataset,
  ``__kind__ = "floats"``, ``"ints"`` or ``"bools"`` (``__tuple__`` for a tuple);
- a NumPy array of booleans or numbers: a dataset (``__kind__ = "array"``),
  its dtype and shape kept;
- a :class:`Keyed` table: a group, ``__kind__ = "keyed"``, one dataset per
  column (rows sorted by key, ``__columns__`` their names) and the key, a
  dataset of the file's ``keys`` group named by its SHA-1 in the attribute
  ``key`` (fields of one function space share one key array);
- a scalar (None, bool, int, float, str, a NumPy number): an attribute of the
  group that holds it, its type in that group's JSON attribute ``__types__``
  (``none``, ``bool``, ``int``, ``bigint`` (an int beyond 64 bits, as its
  decimal text: the random generator's state), ``float``, ``str``, or
  ``np:<dtype>``);
- anything else (a dict with keys other than strings, an array of objects or strings, an
  object of the user's ``Simulation.data``): its pickle as a ``uint8``
  dataset (``__kind__ = "pickle"``; read only files you trust). The package's
  own states need none.
"""

from __future__ import annotations

import hashlib
import json
import pickle

import numpy as np

__all__ = ["Keyed", "read_tree", "write_keyed", "write_tree"]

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
    """

    def __init__(self, key, columns: dict, comm=None):
        key = np.asarray(key, dtype=np.int64)
        order = np.argsort(key, kind="stable")
        cols = {str(k): np.asarray(v)[order] for k, v in columns.items()}
        for k, v in cols.items():
            if v.shape[:1] != key.shape:
                raise ValueError(f"Keyed: column {k!r} has {v.shape[:1]} rows, the key {key.shape}")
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


def _scalar(v) -> tuple[str, object] | None:
    """(type tag, attribute value) of a scalar leaf, or None."""
    if v is None:
        return "none", ""
    t = type(v)
    if t is bool:
        return "bool", np.bool_(v)
    if t is int:
        return ("int", np.int64(v)) if _INT64[0] <= v <= _INT64[1] else ("bigint", str(v))
    if t is float:
        return "float", np.float64(v)
    if t is str:
        return "str", v
    if isinstance(v, np.generic) and v.dtype.kind in "biufc":
        return "np:" + v.dtype.str, v
    return None


def _dataset(group, name, data, kind, **attrs):
    ds = group.create_dataset(name, data=data)
    ds.attrs["__kind__"] = kind
    for k, a in attrs.items():
        ds.attrs[k] = a
    return ds


def _put(group, name: str, v, types: dict, keys_group) -> None:
    if isinstance(v, Keyed):
        _put_keyed(group.create_group(name), v, keys_group)
    elif isinstance(v, dict) and all(type(k) is str for k in v):
        write_tree(group.create_group(name), v, keys_group)
    elif isinstance(v, (list, tuple)) and type(v) in (list, tuple):
        kind = _homogeneous(v)
        if kind is not None:
            dtype = {"floats": np.float64, "bools": np.bool_, "ints": np.int64}[kind]
            _dataset(group, name, np.array(v, dtype=dtype), kind, __tuple__=type(v) is tuple)
        else:
            write_tree(group.create_group(name), v, keys_group)
    elif isinstance(v, np.ndarray) and v.dtype.kind in "biufc" and not v.dtype.fields:
        _dataset(group, name, v, "array")
    elif (s := _scalar(v)) is not None:
        types[name] = s[0]
        group.attrs[name] = s[1]
    else:
        _dataset(group, name, np.frombuffer(pickle.dumps(v, protocol=pickle.HIGHEST_PROTOCOL), np.uint8), "pickle")


def write_tree(group, tree, keys_group) -> None:
    """Write ``tree`` (a dict with name keys, a list or a tuple) into the
    empty HDF5 ``group``; :class:`Keyed` keys go to ``keys_group``."""
    types: dict[str, str] = {}
    if isinstance(tree, dict):
        group.attrs["__kind__"] = "dict"
        group.attrs["__keys__"] = json.dumps(list(tree))
        items = ((_link(k), v) for k, v in tree.items())
    else:
        group.attrs["__kind__"] = "tuple" if isinstance(tree, tuple) else "list"
        group.attrs["__len__"] = len(tree)
        items = ((str(i), v) for i, v in enumerate(tree))
    for k, v in items:
        _put(group, k, v, types, keys_group)
    group.attrs["__types__"] = json.dumps(types)


def _put_keyed(group, table: Keyed, keys_group) -> None:
    local = table.local
    if local is None:
        raise ValueError("write_tree: a Keyed table read from files cannot be written again")
    key, cols = local
    key = np.ascontiguousarray(key, dtype=np.int64)
    digest = hashlib.sha1(key.tobytes()).hexdigest()
    if digest not in keys_group:
        keys_group.create_dataset(digest, data=key)
    group.attrs["__kind__"] = "keyed"
    group.attrs["key"] = digest
    group.attrs["__columns__"] = json.dumps(list(cols))
    group.attrs["n"] = len(key)
    for nm, v in cols.items():
        group.create_dataset(nm, data=np.ascontiguousarray(v))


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


def _scalar_back(tag: str, v):
    if tag == "none":
        return None
    if tag == "bool":
        return bool(v)
    if tag == "int":
        return int(v)
    if tag == "bigint":
        return int(v)
    if tag == "float":
        return float(v)
    if tag == "str":
        return str(v)
    if tag.startswith("np:"):
        return np.dtype(tag[3:]).type(v)
    raise ValueError(f"unknown scalar type {tag!r}")


def _get(node, keyed):
    kind = node.attrs.get("__kind__")
    if kind in ("dict", "list", "tuple"):
        return read_tree(node, keyed)
    if kind == "keyed":
        return keyed(node.name)
    data = node[()]
    if kind == "array":
        return np.array(data) if node.shape == () else data
    if kind in ("floats", "ints", "bools"):
        out = data.tolist()
        return tuple(out) if node.attrs.get("__tuple__", False) else out
    if kind == "pickle":
        return pickle.loads(np.asarray(data, np.uint8).tobytes())
    raise ValueError(f"{node.name}: unknown kind {kind!r}")


def read_tree(group, keyed):
    """The tree :func:`write_tree` wrote into ``group``; each :class:`Keyed`
    table is ``keyed(path of its group in the file)``. ValueError on a group it
    does not know (a damaged file)."""
    kind = group.attrs.get("__kind__")
    types = json.loads(group.attrs.get("__types__", "{}"))
    if kind == "dict":
        keys = json.loads(group.attrs["__keys__"])
        names = [_link(k) for k in keys]
    elif kind in ("list", "tuple"):
        names = [str(i) for i in range(int(group.attrs["__len__"]))]
    else:
        raise ValueError(f"{group.name}: not a state group (kind {kind!r})")
    vals = [_scalar_back(types[k], group.attrs[k]) if k in types else _get(group[k], keyed) for k in names]
    if kind == "dict":
        return dict(zip(keys, vals))
    return tuple(vals) if kind == "tuple" else vals
