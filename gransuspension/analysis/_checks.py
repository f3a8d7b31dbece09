"""Argument checks of the measurements: the project's one validation layer
(:mod:`gransuspension.validation`), in the shapes the measurements take.

Each check raises :class:`~gransuspension.validation.ValidationError` (a
``ValueError``) naming the argument, its value and what is allowed; nothing
is read from text. SI units; see :mod:`gransuspension.analysis`."""

from __future__ import annotations

import numpy as np

from gransuspension.validation import invalid, number, real_array


def _array(name, value, *, ndim=None, shape=None, finite=True, dtype=float) -> np.ndarray:
    """``value`` as an array of real numbers (:func:`~gransuspension.validation.real_array`)
    with ``ndim`` dimensions (an int or a tuple of those allowed) and ``shape``
    (None for any length along an axis)."""
    arr = real_array(name, value, finite=finite, integer=np.issubdtype(np.dtype(dtype), np.integer))
    if ndim is not None and arr.ndim not in np.atleast_1d(ndim):
        raise invalid(name, value, f"an array of {ndim} dimension(s)", f"got shape {arr.shape}")
    if shape is not None:
        for k, s in enumerate(shape):
            if s is not None and (arr.ndim <= k or arr.shape[k] != s):
                want = tuple("*" if s is None else s for s in shape)
                raise invalid(name, value, f"an array of shape {want}", f"got shape {arr.shape}")
    return arr


def _positive(name, value, *, allow_zero=False) -> float:
    """``value`` as a finite number > 0 (``allow_zero``: >= 0)."""
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value.item()
    return float(number(name, value, 0, lo_open=not allow_zero))


def _positive_array(name, value, *, allow_zero=False) -> np.ndarray:
    """``value`` as a finite array, > 0 everywhere (``allow_zero``: >= 0)."""
    arr = _array(name, value)
    if np.any(arr < 0) or (not allow_zero and np.any(arr == 0)):
        raise invalid(
            name, value, f"real numbers {'>= 0' if allow_zero else '> 0'} everywhere", f"got min {float(arr.min())!r}"
        )
    return arr


def _index(name, value, n) -> np.ndarray:
    """``value`` as a 1D array of grain indices in ``[0, n)``."""
    arr = np.asarray(value)
    if arr.ndim != 1 or (arr.size and not np.issubdtype(arr.dtype, np.integer)):
        raise invalid(name, value, "a 1D array of integers", f"got dtype {arr.dtype} shape {arr.shape}")
    arr = arr.astype(np.int64, copy=False)
    if arr.size and (arr.min() < 0 or arr.max() >= n):
        raise invalid(name, value, f"grain indices in [0, {n})", f"got range [{arr.min()}, {arr.max()}]")
    return arr


def _scalar(out):
    """A float for a 0-d result, else the array."""
    out = np.asarray(out)
    return float(out) if out.ndim == 0 else out
