"""Argument checks of the measurements (ValueError naming the argument).

SI units; see :mod:`gransuspension.analysis`."""

from __future__ import annotations

import math

import numpy as np



def _array(name, value, *, ndim=None, shape=None, finite=True, dtype=float) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=dtype)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be an array of numbers, got {value!r}") from exc
    if ndim is not None and arr.ndim not in np.atleast_1d(ndim):
        raise ValueError(f"{name} must have {ndim} dimension(s), got shape {arr.shape}")
    if shape is not None:
        for k, s in enumerate(shape):
            if s is not None and (arr.ndim <= k or arr.shape[k] != s):
                want = tuple("*" if s is None else s for s in shape)
                raise ValueError(f"{name} must have shape {want}, got {arr.shape}")
    if finite and arr.size and not np.all(np.isfinite(arr)):
        bad = np.flatnonzero(~np.isfinite(arr.reshape(-1)))[:5]
        raise ValueError(f"{name} must be finite; flat entries {bad.tolist()} are not")
    return arr


def _positive(name, value, *, allow_zero=False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a number, got {value!r}") from exc
    if not math.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        rel = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name} must be finite and {rel}, got {value!r}")
    return v


def _positive_array(name, value, *, allow_zero=False) -> np.ndarray:
    arr = _array(name, value)
    if np.any(arr < 0) or (not allow_zero and np.any(arr == 0)):
        rel = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name} must be {rel} everywhere, got min {float(arr.min())!r}")
    return arr


def _index(name, value, n) -> np.ndarray:
    arr = np.asarray(value)
    if arr.ndim != 1 or (arr.size and not np.issubdtype(arr.dtype, np.integer)):
        raise ValueError(f"{name} must be a 1D integer array, got dtype {arr.dtype} shape {arr.shape}")
    arr = arr.astype(np.int64, copy=False)
    if arr.size and (arr.min() < 0 or arr.max() >= n):
        raise ValueError(f"{name} must index grains in [0, {n}), got range [{arr.min()}, {arr.max()}]")
    return arr

def _scalar(out):
    out = np.asarray(out)
    return float(out) if out.ndim == 0 else out
