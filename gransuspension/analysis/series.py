"""Time series of a run (Eq. 24, Fig. 3): the moving average and the window statistics.

SI units; see :mod:`gransuspension.analysis`."""

from __future__ import annotations

import numpy as np

from gransuspension.analysis._checks import FitError, _array, _positive, _real, _rows
from gransuspension.validation import invalid, number


def _series(t, f) -> tuple[np.ndarray, np.ndarray]:
    """``t`` as strictly increasing times [s] and ``f`` as samples, one row per time."""
    tt = _array("t", t, ndim=1)
    if tt.size and np.any(np.diff(tt) <= 0):
        k = int(np.flatnonzero(np.diff(tt) <= 0)[0])
        raise invalid(
            "t", t, "strictly increasing times [s]", f"t[{k}]={float(tt[k])!r} >= t[{k + 1}]={float(tt[k + 1])!r}"
        )
    return tt, _rows("f", f, "t", tt.shape[0])


def moving_average(t, f, span: float = 0.5) -> np.ndarray:
    """Past-only moving average of a time series (Fig. 3, span t_av = 0.5 s).

    ``out[i]`` is the mean of the samples ``f[j]`` with ``t[i] - span <= t[j]
    <= t[i]`` (both ends included, to a relative 1e-9 of ``span``, so that a
    uniformly sampled series gets whole windows). Before ``t[0] + span`` the
    window is the truncated ``[t[0], t[i]]``. Irregular sampling is fine; the
    sum uses cumulative sums (no loop).

    Parameters: ``t`` (T,) strictly increasing times [s]; ``f`` (T,) or (T, k)
    samples (any unit, e.g. the drag of Eq. 24 [N]); ``span`` [s] > 0.
    Returns an array of the shape of ``f``, in its unit.
    """
    t, f = _series(t, f)
    span = _positive("span", span, unit="s")
    if t.size == 0:
        return f.copy()
    f0 = f[0]  # sums of f - f[0]: a constant comes out exact, round-off stays small
    c = np.concatenate([np.zeros((1,) + f.shape[1:]), np.cumsum(f - f0, axis=0)])
    lo = np.searchsorted(t, t - span * (1.0 + 1e-9), side="left")
    hi = np.arange(1, t.size + 1)
    n = (hi - lo).reshape((-1,) + (1,) * (f.ndim - 1))
    return f0 + (c[hi] - c[lo]) / n


def window_stats(t, f, t0: float, t1: float, ddof: int = 0):
    """Mean and standard deviation of the samples with ``t0 <= t <= t1``.

    The drag of a run is reported as the mean over the flowing window (from
    the start of the flow to the stop of the reloading, Sect. 3) with its
    standard deviation. ``t`` (T,) [s], ``f`` (T,) or (T, k) [unit of f];
    ``ddof`` as in :func:`numpy.std` (0: population). Returns ``(mean, std)``
    in the unit of ``f`` (arrays of shape (k,) for 2D ``f``).
    """
    t, f = _series(t, f)
    t0 = _real("t0", t0, unit="s")
    t1 = _real("t1", t1, unit="s")
    if not t1 >= t0:
        raise invalid("t1", t1, f"a time >= t0={t0!r} [s] (the window [t0, t1])")
    ddof = int(number("ddof", ddof, 0, integer=True))
    sel = (t >= t0) & (t <= t1)
    if sel.sum() <= ddof:
        raise FitError(
            f"window_stats: the window [t0, t1]=[{t0}, {t1}] s holds {int(sel.sum())} samples; need more than "
            f"ddof={ddof} (t spans [{t[0] if t.size else None}, {t[-1] if t.size else None}] s)"
        )
    return f[sel].mean(axis=0), f[sel].std(axis=0, ddof=ddof)
