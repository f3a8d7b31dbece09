"""Grain state: flat arrays of disks (2D) or spheres (3D).

One :class:`Grains` object holds every grain of a scene as flat NumPy arrays,
the layout the Numba kernels work on directly:

========================  ===========  ========================================
attribute                 shape        meaning [unit]
========================  ===========  ========================================
``x``                     (N, dim)     centre position [m]
``u``                     (N, dim)     velocity [m/s]
``omega``                 (N,) / (N,3) angular velocity [rad/s] (scalar in 2D)
``r``                     (N,)         radius [m]
``m``                     (N,)         mass [kg] (2D: kg per metre of depth)
``inertia``               (N,)         moment of inertia ``a m r^2`` [kg m^2]
``fixed``                 (N,)         True for a grain of prescribed velocity
``material``              (N,)         material index (selects the friction)
``ids``                   (N,)         global grain id (int64): identity kept when
                                       grains move between MPI ranks
========================  ===========  ========================================

Conventions. In 3D a grain is a sphere of mass ``rho 4/3 pi r^3``. In 2D a grain
is a disk of unit depth, mass ``rho pi r^2`` (kg per metre), as in MigFlow.
The moment of inertia is ``I = a m r^2`` with ``a = 2/5`` by default (the solid
sphere; the reference paper uses it in 2D too), settable per grain for hollow
grains. Fixed grains (the "fixed bed") have infinite mass for the contact
solver: they move at the velocity stored in ``u``, which the user prescribes,
and external forces do not act on them.
"""

from __future__ import annotations

import numpy as np

from gransuspension.validation import invalid, real_array

__all__ = ["Grains", "grain_volume"]


def grain_volume(dim: int, radius):
    """Volume [m^3] of a sphere of ``radius`` [m] (``dim`` 2: the area [m^2] of a disk,
    per metre of depth); ``radius`` a number or an array."""
    return np.pi * radius**2 if dim == 2 else 4.0 / 3.0 * np.pi * radius**3


def _require_finite(name: str, value: np.ndarray, unit: str) -> None:
    if not np.all(np.isfinite(value)):
        bad = np.flatnonzero(~np.isfinite(np.asarray(value).reshape(len(value), -1)).all(axis=1))
        raise invalid(f"{name}[{bad[0]}]", value[bad[0]].tolist(), f"finite numbers [{unit}]",
                      f"{bad.size} row(s) are not, e.g. {bad[:5].tolist()}")  # fmt: skip


def _broadcast(name: str, value, n: int, dtype=float) -> np.ndarray:
    arr = real_array(name, value, finite=False, integer=dtype is np.int64, logical=dtype is bool)
    if arr.ndim == 0:
        arr = np.full(n, arr, dtype=dtype)
    if arr.shape != (n,):
        raise invalid(name, value, f"one value or one per grain, shape ({n},)", f"got shape {arr.shape}")
    return arr


class Grains:
    """All grains of a scene, as flat arrays (see the module docstring).

    Parameters
    ----------
    dim:
        2 (disks) or 3 (spheres).

    Grains are added with :meth:`add` and removed with :meth:`remove`, also
    during a run (reloading): the solver keeps the warm-start impulses of the
    grains that stay.
    """

    def __init__(self, dim: int):
        if isinstance(dim, bool) or not isinstance(dim, (int, np.integer)) or dim not in (2, 3):
            raise invalid("dim", dim, "2 or 3 (an int)")
        self.dim = dim
        self.x = np.zeros((0, dim))
        self.u = np.zeros((0, dim))
        self.omega = np.zeros(0) if dim == 2 else np.zeros((0, 3))
        self.r = np.zeros(0)
        self.m = np.zeros(0)
        self.inertia = np.zeros(0)
        self.fixed = np.zeros(0, dtype=bool)
        self.material = np.zeros(0, dtype=np.int64)
        self.ids = np.zeros(0, dtype=np.int64)
        #: the id the next added grain gets (ids are never reused)
        self.next_id = 0
        #: Incremented whenever grains are added or removed; the solver uses it
        #: to remap its warm-start contacts.
        self.revision = 0
        self._map: np.ndarray | None = None  # old -> new indices since the last take
        self._n_taken = 0

    # ------------------------------------------------------------------ size
    def __len__(self) -> int:
        return len(self.r)

    @property
    def n(self) -> int:
        """Number of grains."""
        return len(self.r)

    @property
    def nbytes(self) -> int:
        """Bytes of the grain arrays (the module docstring's table)."""
        return int(sum(getattr(self, k).nbytes for k in self._ARRAYS))

    @property
    def volume(self) -> np.ndarray:
        """Grain volumes [m^3] (2D: disk areas [m^2], per metre of depth)."""
        return grain_volume(self.dim, self.r)

    @property
    def inverse_mass(self) -> np.ndarray:
        """1/m [1/kg], zero for fixed grains (infinite mass)."""
        inv = np.zeros_like(self.m)
        free = ~self.fixed
        inv[free] = 1.0 / self.m[free]
        return inv

    @property
    def inverse_inertia(self) -> np.ndarray:
        """1/I [1/(kg m^2)], zero for fixed grains."""
        inv = np.zeros_like(self.inertia)
        free = ~self.fixed
        inv[free] = 1.0 / self.inertia[free]
        return inv

    # ------------------------------------------------------------- add/remove
    def add(
        self,
        positions,
        radii,
        density,
        velocities=None,
        *,
        fixed=False,
        material=0,
        inertia_factor=0.4,
    ) -> np.ndarray:
        """Append grains and return their indices.

        Parameters
        ----------
        positions: (n, dim) centres [m].
        radii: scalar or (n,) radii [m], > 0 (polydisperse radii welcome).
        density: scalar or (n,) density [kg/m^3], > 0.
        velocities: (n, dim) initial velocities [m/s], zero by default. For a
            fixed grain this is its prescribed velocity.
        fixed: scalar or (n,) bool: grains of infinite mass moving at their
            prescribed velocity (a "fixed bed").
        material: scalar or (n,) int >= 0, index into the solver's friction table.
        inertia_factor: ``a`` in ``I = a m r^2`` (2/5: solid sphere), in (0, 1].
        """
        x = real_array("positions", positions, unit="m", finite=False)
        if x.ndim == 1 and x.size == self.dim:
            x = x.reshape(1, self.dim)
        if x.ndim != 2 or x.shape[1] != self.dim:
            raise invalid("positions", positions, f"an (n, {self.dim}) array [m]", f"got shape {x.shape}")
        n = len(x)
        _require_finite("positions", x, "m")
        r = _broadcast("radii", radii, n)
        if not np.all(np.isfinite(r)) or np.any(r <= 0):
            i = int(np.flatnonzero(~(np.isfinite(r) & (r > 0)))[0])
            raise invalid(f"radii[{i}]", float(r[i]), "a finite radius > 0 [m]")
        rho = _broadcast("density", density, n)
        if not np.all(np.isfinite(rho)) or np.any(rho <= 0):
            i = int(np.flatnonzero(~(np.isfinite(rho) & (rho > 0)))[0])
            raise invalid(f"density[{i}]", float(rho[i]), "a finite density > 0 [kg/m^3]")
        a = _broadcast("inertia_factor", inertia_factor, n)
        if np.any(~(a > 0) | (a > 1)):
            i = int(np.flatnonzero(~(a > 0) | (a > 1))[0])
            raise invalid(f"inertia_factor[{i}]", float(a[i]), "a number in (0, 1] [-] (2/5: a solid sphere)")
        if velocities is None:
            v = np.zeros((n, self.dim))
        else:
            v = real_array("velocities", velocities, unit="m/s", finite=False).copy()
            if v.ndim == 1 and v.size == self.dim:
                v = np.tile(v, (n, 1))
            if v.shape != (n, self.dim):
                raise invalid("velocities", velocities, f"None, {self.dim} numbers or an ({n}, {self.dim}) array [m/s]",
                              f"got shape {v.shape}")  # fmt: skip
            _require_finite("velocities", v, "m/s")
        fx = _broadcast("fixed", fixed, n, dtype=bool)
        mat = _broadcast("material", material, n, dtype=np.int64)
        if np.any(mat < 0):
            i = int(np.flatnonzero(mat < 0)[0])
            raise invalid(f"material[{i}]", int(mat[i]), "an integer >= 0 (a row of the friction table)")
        m = rho * grain_volume(self.dim, r)
        start = self.n
        self.x = np.concatenate([self.x, x])
        self.u = np.concatenate([self.u, v])
        om = np.zeros(n) if self.dim == 2 else np.zeros((n, 3))
        self.omega = np.concatenate([self.omega, om])
        self.r = np.concatenate([self.r, r])
        self.m = np.concatenate([self.m, m])
        self.inertia = np.concatenate([self.inertia, a * m * r**2])
        self.fixed = np.concatenate([self.fixed, fx])
        self.material = np.concatenate([self.material, mat])
        self.ids = np.concatenate([self.ids, np.arange(self.next_id, self.next_id + n, dtype=np.int64)])
        self.next_id += n
        self.revision += 1
        return np.arange(start, start + n)

    def remove(self, mask) -> np.ndarray:
        """Remove the grains where ``mask`` is True (or the given indices).

        Returns the map from old to new indices (-1 for removed grains), which
        the solver uses to keep the warm start of the remaining contacts.
        """
        mask = np.asarray(mask)
        if mask.dtype != bool:
            idx = real_array("mask", mask, integer=True)
            if idx.size and (idx.min() < -self.n or idx.max() >= self.n):
                raise invalid("mask", mask, f"booleans of shape ({self.n},) or grain indices in [-{self.n}, {self.n})")
            mask = np.zeros(self.n, dtype=bool)
            mask[idx] = True
        if mask.shape != (self.n,):
            raise invalid("mask", mask, f"booleans of shape ({self.n},) or grain indices", f"got shape {mask.shape}")
        keep = ~mask
        new_index = np.full(self.n, -1, dtype=np.int64)
        new_index[keep] = np.arange(int(keep.sum()))
        for name in self._ARRAYS:
            setattr(self, name, getattr(self, name)[keep])
        prev = self._map if self._map is not None else np.arange(self._n_taken)
        self._map = np.where(prev >= 0, new_index[np.maximum(prev, 0)], -1) if len(prev) else prev
        self.revision += 1
        return new_index

    def take_index_map(self) -> np.ndarray:
        """Map from the indices at the previous call to the current ones (-1:
        removed since), and start a new record. Used by the solver."""
        m = self._map if self._map is not None else np.arange(self._n_taken)
        self._map = None
        self._n_taken = self.n
        return m

    # ---------------------------------------------------------- migration
    _ARRAYS = ("x", "u", "omega", "r", "m", "inertia", "fixed", "material", "ids")

    def rows(self, index) -> dict:
        """Copies of every array at ``index`` (a mask or indices): the grains
        whole, as :meth:`extend` takes them (MPI migration, gathering)."""
        return {k: getattr(self, k)[index].copy() for k in self._ARRAYS}

    def extend(self, rows: dict) -> np.ndarray:
        """Append whole grains given as :meth:`rows` (their ids kept) and return
        their indices."""
        start = self.n
        for k in self._ARRAYS:
            setattr(self, k, np.concatenate([getattr(self, k), np.asarray(rows[k], dtype=getattr(self, k).dtype)]))
        if len(rows["ids"]):
            self.next_id = max(self.next_id, int(np.max(rows["ids"])) + 1)
        self.revision += 1
        return np.arange(start, self.n)

    # ---------------------------------------------------------- checkpoints

    def state_dict(self) -> dict:
        """The whole state (copies): every array of the module docstring, the
        dimension, the revision counter and the index map of the grains added
        or removed since the solver last took it (:meth:`take_index_map`: a
        checkpoint after a removal keeps the warm start of the grains that
        stay); plain NumPy arrays and numbers."""
        return {"dim": int(self.dim), "revision": int(self.revision),
                "index_map": None if self._map is None else self._map.copy(), "n_taken": int(self._n_taken),
                "next_id": int(self.next_id),
                **{k: getattr(self, k).copy() for k in self._ARRAYS}}  # fmt: skip

    def load_state_dict(self, state: dict) -> None:
        """Put back a :meth:`state_dict`; ValueError (nothing changed) when it
        is another dimension or misses an array."""
        state = dict(state)
        if "ids" not in state and "r" in state:  # a state written before grains had ids
            state["ids"] = np.arange(len(state["r"]), dtype=np.int64)
        missing = [k for k in ("dim", "revision", *self._ARRAYS) if k not in state]
        if missing:
            raise ValueError(f"grain state: {missing} missing")
        if state["dim"] != self.dim:
            raise ValueError(f"grain state: {state['dim']}D grains, these are {self.dim}D")
        n = len(state["r"])
        for k in self._ARRAYS:
            if len(state[k]) != n:
                raise ValueError(f"grain state: {k} has {len(state[k])} entries, r has {n}")
        for k in self._ARRAYS:
            setattr(self, k, np.array(state[k], copy=True))
        self.revision = int(state["revision"])
        self._map = None if state.get("index_map") is None else np.array(state["index_map"], dtype=np.int64)
        self._n_taken = int(state.get("n_taken", self.n))
        self.next_id = int(state.get("next_id", int(self.ids.max()) + 1 if self.n else 0))

    # ------------------------------------------------------------- summaries
    def kinetic_energy(self) -> float:
        """Translational + rotational kinetic energy of the free grains [J]."""
        free = ~self.fixed
        e = 0.5 * np.sum(self.m[free] * np.sum(self.u[free] ** 2, axis=1))
        om = self.omega[free]
        w2 = om**2 if self.dim == 2 else np.sum(om**2, axis=1)
        return float(e + 0.5 * np.sum(self.inertia[free] * w2))

    def momentum(self) -> np.ndarray:
        """Total linear momentum of the free grains [kg m/s]."""
        free = ~self.fixed
        return (self.m[free, None] * self.u[free]).sum(axis=0)
