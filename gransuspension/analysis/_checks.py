"""Argument checks of the measurements: the project's one validation layer
(:mod:`gransuspension.validation`), in the shapes the measurements take.

Each check raises :class:`~gransuspension.validation.ValidationError` (a
``ValueError``) naming the argument, its value and what is allowed; nothing
is read from text. What the data give and no argument could fix (a fit that
does not converge, no sample in a window, a trend a model cannot take) is a
:class:`FitError`, also a ``ValueError``. SI units; see
:mod:`gransuspension.analysis`."""

from __future__ import annotations

import numpy as np

from gransuspension.validation import invalid, number, real_array


class FitError(ValueError):
    """A measurement the data do not allow, with well-formed arguments: a fit
    that did not converge, no sample (or grain) in the window (or band)
    asked for, data whose trend the model cannot take (Eq. 32 with 1/A not
    increasing in mu_p). A ``ValueError``, so ``except ValueError`` callers
    catch it as they catch a bad argument."""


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


def _real(name, value, lo=None, *, lo_open=False, unit="") -> float:
    """``value`` (a number or a 0-d array) as a finite float >= ``lo`` (``lo_open``: > ``lo``), in ``unit``."""
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value.item()
    return float(number(name, value, lo, lo_open=lo_open, unit=unit))


def _positive(name, value, *, allow_zero=False, unit="") -> float:
    """``value`` as a finite number > 0 (``allow_zero``: >= 0), in ``unit``."""
    return _real(name, value, 0, lo_open=not allow_zero, unit=unit)


def _positive_array(name, value, *, allow_zero=False, ndim=None, unit="") -> np.ndarray:
    """``value`` as a finite array (of ``ndim`` dimensions, as :func:`_array`),
    > 0 everywhere (``allow_zero``: >= 0), in ``unit``."""
    arr = _array(name, value, ndim=ndim)
    if np.any(arr < 0) or (not allow_zero and np.any(arr == 0)):
        u = f" [{unit}]" if unit else ""
        allowed = f"real numbers {'>= 0' if allow_zero else '> 0'} everywhere{u}"
        raise invalid(name, value, allowed, f"got min {float(arr.min())!r}")
    return arr


def _like(name, value, ref_name, ref: np.ndarray, *, finite=True) -> np.ndarray:
    """``value`` as an array of the shape of the array ``ref`` (the argument
    ``ref_name``), e.g. ``Fstar`` beside ``mu_w``."""
    arr = _array(name, value, finite=finite)
    if arr.shape != ref.shape:
        raise invalid(name, value, f"an array of the shape of {ref_name} {ref.shape}", f"got shape {arr.shape}")
    return arr


def _rows(name, value, ref_name, n: int, *, finite=True) -> np.ndarray:
    """``value`` as an array of ``n`` rows (one per entry of ``ref_name``), any
    trailing shape."""
    arr = _array(name, value, finite=finite)
    if arr.ndim == 0 or arr.shape[0] != n:
        raise invalid(name, value, f"an array of len({ref_name})={n} rows", f"got shape {arr.shape}")
    return arr


def _enough(name, value, n_have: int, n_need: int, what: str):
    """Refuse ``value`` (the argument ``name``) holding fewer than ``n_need``
    points, ``what`` saying why (e.g. "the 4 free parameters of Eq. 33")."""
    if n_have < n_need:
        raise invalid(name, value, f">= {n_need} points ({what})", f"got {n_have}")


def _axis(name, value, dim: int) -> int:
    """``value`` as a coordinate axis: an integer in ``[0, dim)``."""
    if isinstance(value, bool) or not (isinstance(value, (int, np.integer)) and 0 <= value < dim):
        raise invalid(name, value, f"an integer in [0, {dim}) (a coordinate axis of dimension {dim})")
    return int(value)


def _sinking(rho_f: float, rho_p: float):
    """Refuse a fluid as dense as the grains or more (``rho_f >= rho_p`` [kg/m^3]):
    the apparent weight ``(rho_p - rho_f) g`` must pull the grains down."""
    if rho_f >= rho_p:
        raise invalid("rho_f", rho_f, f"a density < rho_p={rho_p!r} [kg/m^3]", "grains that sink (apparent weight > 0)")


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
