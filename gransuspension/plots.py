"""Figures of the paper's Sect. 3-4 (Fig. 3, 5-11), from arrays and dicts.

Every function takes plain arrays (or dicts of arrays: one entry per curve),
never solver objects, writes ``<path>.png`` and ``<path>.pdf`` (a suffix on
``path`` is dropped) and returns the two paths. The figures are
:class:`matplotlib.figure.Figure` objects saved by their own ``savefig``:
no pyplot state, no backend chosen here, so nothing needs a display and a
notebook's inline backend stays as it is. SI units on the axes unless a label
says otherwise (drag in N; N/m for 2D runs).
"""

from __future__ import annotations

from os import PathLike
from pathlib import Path

import numpy as np
from matplotlib import colormaps
from matplotlib.figure import Figure

from gransuspension import analysis
from gransuspension.validation import check_path, invalid, real_array

__all__ = [
    "plot_drag_friction",
    "plot_drag_time",
    "plot_drag_velocity",
    "plot_fstar_dimensionless",
    "plot_fstar_friction",
    "plot_janssen",
    "plot_shear_velocity",
    "plot_stress_field",
]


def _figure(nrows: int = 1, ncols: int = 1, *, figsize, squeeze: bool = True):
    """A new figure, not registered with pyplot, and its axes (as ``pyplot.subplots``)."""
    fig = Figure(figsize=figsize)
    return fig, fig.subplots(nrows, ncols, squeeze=squeeze)


def _save(fig: Figure, path) -> tuple[Path, Path]:
    """Write ``fig`` to ``<path>.png`` (150 dpi) and ``<path>.pdf``; return both paths. The
    files carry no creation date or software version, so the same data give the same bytes."""
    if isinstance(path, bytes) or not isinstance(path, (str, PathLike)) or str(path) in ("", "."):
        raise invalid("path", path, "a path (str or pathlib.Path) of the figure's files, without or with .png/.pdf")
    p = Path(path)
    if p.suffix.lower() in (".png", ".pdf"):
        p = p.with_suffix("")
    png, pdf = p.with_name(p.name + ".png"), p.with_name(p.name + ".pdf")
    for f in (png, pdf):  # writable, before any folder is made
        check_path("path", f, file=True)
    p.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=150, bbox_inches="tight", metadata={"Software": None})
    fig.savefig(pdf, bbox_inches="tight", metadata={"CreationDate": None, "Producer": None, "Creator": None})
    return png, pdf


def _series(name, data) -> dict:
    """``data``, a non-empty dict label -> arrays, or a ValidationError naming ``name``."""
    if not isinstance(data, dict) or not data:
        raise invalid(name, data, "a non-empty dict label -> arrays", f"got a {type(data).__name__}")
    return data


def _1d(name, value, unit: str = "") -> np.ndarray:
    """``value`` as a 1D array of real numbers (NaN allowed; never read from text) in ``unit``."""
    return real_array(name, value, shape=(-1,), unit=unit, finite=False)


def _same(name, value, ref_name, ref: np.ndarray, unit: str = "") -> np.ndarray:
    """:func:`_1d` of ``value``, of the length of the array ``ref`` (the argument ``ref_name``)."""
    arr = _1d(name, value, unit)
    if arr.shape != ref.shape:
        u = f" [{unit}]" if unit else ""
        raise invalid(name, value, f"an array of the shape of {ref_name} {ref.shape}{u}", f"got shape {arr.shape}")
    return arr


# ------------------------------------------------------------------ Fig. 3
def plot_drag_time(t, F, path, *, span: float = 0.5, window=None, unit: str = "N"):
    """Fig. 3: drag norm against time with its past-only moving average
    (span ``span`` [s], :func:`analysis.moving_average`) and, when
    ``window=(t0, t1)`` [s] is given, the mean over the flowing window.

    ``t`` (T,) [s]; ``F`` (T,) drag norm or (T, dim) drag vectors (Eq. 24,
    [N], 2D [N/m]: set ``unit``)."""
    t = _1d("t", t, "s")
    F_in, F = F, real_array("F", F, unit=unit, finite=False)
    if F.ndim not in (1, 2) or F.shape[0] != t.size:
        raise invalid("F", F_in, f"an array of len(t)={t.size} entries or rows [{unit}]", f"got shape {F.shape}")
    if F.ndim == 2:
        F = np.linalg.norm(F, axis=1)
    avg = analysis.moving_average(t, F, span)
    fig, ax = _figure(figsize=(6, 3.5))
    ax.plot(t, F, color="0.75", lw=0.5, label="per step")
    ax.plot(t, avg, color="k", lw=1.2, label=f"moving average ({span:g} s)")
    if window is not None:
        mean, std = analysis.window_stats(t, F, window[0], window[1])
        ax.hlines(mean, window[0], window[1], colors="tab:blue", lw=1.5, label=f"mean {mean:.3g} ± {std:.2g} {unit}")
        ax.axvspan(window[0], window[1], color="tab:blue", alpha=0.06)
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"|F| [{unit}]")
    ax.legend(fontsize=8)
    return _save(fig, path)


# ------------------------------------------------------------------ Fig. 5
def plot_janssen(profiles: dict, path, *, fits: dict | None = None, cylinder=None, unit: str = "Pa"):
    """Fig. 5: width-averaged ``sigma_yy`` against height, with Janssen
    curves (Eq. 26, 29).

    ``profiles``: label -> ``(y [m], sigma_yy [Pa])`` (solid lines).
    ``fits``: label -> dict of :func:`analysis.janssen_profile` arguments
    (``H``, ``y0``, ``sigma0`` or ``phi_p``/``rho_p``, ``Q0``...; optional
    ``style`` "--" or ":"), drawn over the range of the profiles.
    ``cylinder``: ``(y_lo, y_hi)`` [m], shaded grey."""
    profiles = _series("profiles", profiles)
    fig, ax = _figure(figsize=(4.5, 5))
    ymin, ymax = np.inf, -np.inf
    for label, (y, s) in profiles.items():
        y, s = _1d(f"profiles[{label!r}] y", y), _1d(f"profiles[{label!r}] sigma_yy", s)
        ax.plot(s, y, "-", label=label)
        if y.size:
            ymin, ymax = min(ymin, y.min()), max(ymax, y.max())
    if fits:
        yy = np.linspace(ymin, ymax, 200) if np.isfinite(ymin) else np.linspace(0, 1, 200)
        for label, kw in fits.items():
            kw = dict(kw)
            style = kw.pop("style", "--")
            H, y0 = kw.pop("H"), kw.pop("y0")
            sig0 = kw.pop("sigma0", None)
            ax.plot(analysis.janssen_profile(yy, H, y0, sig0, **kw), yy, style, color="k", lw=1, label=label)
    if cylinder is not None:
        ax.axhspan(cylinder[0], cylinder[1], color="0.85", zorder=0)
    ax.set_xlabel(f"σ_yy [{unit}]")
    ax.set_ylabel("y [m]")
    ax.legend(fontsize=8)
    return _save(fig, path)


# ------------------------------------------------------------------ Fig. 6
def plot_drag_velocity(series: dict, path, *, unit: str = "N"):
    """Fig. 6: mean drag against flow velocity.

    ``series``: label -> ``(V [m/s], F_mean [N], F_std [N] or None)``; a
    label starting with "exp" is drawn as markers only (experimental data).
    Velocities are shown in mm/s as in the paper."""
    series = _series("series", series)
    fig, ax = _figure(figsize=(5, 3.5))
    for label, item in series.items():
        V, F = _1d(f"series[{label!r}] V", item[0]), _1d(f"series[{label!r}] F", item[1])
        err = None if len(item) < 3 or item[2] is None else _1d(f"series[{label!r}] std", item[2])
        fmt = "o" if str(label).lower().startswith("exp") else "s-"
        ax.errorbar(V * 1e3, F, yerr=err, fmt=fmt, ms=4, capsize=2, label=label)
    ax.set_xlabel("V [mm/s]")
    ax.set_ylabel(f"F [{unit}]")
    ax.set_ylim(bottom=0)
    ax.legend(fontsize=8)
    return _save(fig, path)


# ------------------------------------------------------------------ Fig. 7
def plot_stress_field(points, sigma, path, *, cylinder=None, style: str = "ellipse", scale: float | None = None,
                      walls=None):  # fmt: skip
    """Fig. 7: principal stresses on the grid as ellipses (axes along the
    principal directions, lengths proportional to |sigma_k|) or crosses.

    ``points`` (P, 2) [m] (a 3D field: pass a slice's in-plane coordinates
    and 2x2 tensors); ``sigma`` (P, 2, 2) [Pa] (:func:`analysis.stress_grid`);
    ``cylinder`` ``(xc, yc, D)`` [m]; ``scale`` [m/Pa] (default: the largest
    stress spans 0.9 grid spacing); ``walls`` ``(x_lo, x_hi)`` [m]."""
    from matplotlib.collections import EllipseCollection, LineCollection
    from matplotlib.patches import Circle

    pts = real_array("points", points, shape=(-1, 2), unit="m", finite=False)
    sig = real_array("sigma", sigma, shape=(pts.shape[0], 2, 2), unit="Pa", finite=False)
    if style not in ("ellipse", "cross"):
        raise invalid("style", style, "'ellipse' or 'cross'")
    w, v = analysis.principal_stresses(sig)
    mag = np.abs(w)
    if scale is None:
        if pts.shape[0] > 1:
            dif = np.diff(np.unique(np.round(pts[:, 0], 12)))
            h = float(dif.min()) if dif.size else 1.0
        else:
            h = 1.0
        scale = 0.9 * h / max(float(mag.max()), 1e-300)
    fig, ax = _figure(figsize=(5, 6))
    ang = np.degrees(np.arctan2(v[:, 1, 0], v[:, 0, 0]))
    if style == "ellipse":
        colours = colormaps["viridis"](mag[:, 0] / max(mag.max(), 1e-300))
        ec = EllipseCollection(mag[:, 0] * scale, mag[:, 1] * scale, ang, units="xy", offsets=pts,
                               offset_transform=ax.transData, facecolors="none", edgecolors=colours,
                               linewidths=0.6)  # fmt: skip
        ax.add_collection(ec)
    else:
        segs = []
        for k in (0, 1):  # the two principal directions
            half = 0.5 * scale * mag[:, k, None] * v[:, :, k]
            segs.append(np.stack([pts - half, pts + half], axis=1))
        cols = np.where(np.concatenate([w[:, 0] >= 0, w[:, 1] >= 0]), "tab:blue", "tab:red")
        ax.add_collection(LineCollection(np.concatenate(segs), colors=cols, linewidths=0.7))
    if cylinder is not None:
        xc, yc, D = cylinder
        ax.add_patch(Circle((xc, yc), 0.5 * D, color="0.6"))
    if walls is not None:
        for xw in walls:
            ax.axvline(xw, color="k", lw=1)
    ax.set_aspect("equal")
    ax.autoscale_view()
    pad = 0.5 * scale * float(mag.max())
    ax.set_xlim(pts[:, 0].min() - pad, pts[:, 0].max() + pad)
    ax.set_ylim(pts[:, 1].min() - pad, pts[:, 1].max() + pad)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title("principal stresses" + (" (ellipses)" if style == "ellipse" else " (blue: compression)"), fontsize=9)
    return _save(fig, path)


# ---------------------------------------------------------------- Fig. 8-9
def plot_drag_friction(mu_p, mu_w, F, path, *, mu_p_line: float = 0.45, unit: str = "N"):
    """Fig. 8: left, drag against ``mu_w`` at ``mu_p = mu_p_line``; right,
    the drag over the (mu_w, mu_p) plane.

    ``mu_p``, ``mu_w``, ``F`` flat arrays, one entry per run [-, -, N];
    repeated pairs are averaged."""
    mp = _1d("mu_p", mu_p)
    mw, F = _same("mu_w", mu_w, "mu_p", mp), _same("F", F, "mu_p", mp, unit)
    kp, ip = np.unique(np.round(mp, 10), return_inverse=True)
    kw, iw = np.unique(np.round(mw, 10), return_inverse=True)
    cell = ip * kw.size + iw
    n = np.bincount(cell, minlength=kp.size * kw.size)
    s = np.bincount(cell, weights=F, minlength=kp.size * kw.size)
    with np.errstate(invalid="ignore", divide="ignore"):
        M = np.where(n > 0, s / np.maximum(n, 1), np.nan).reshape(kp.size, kw.size)
    fig, (a1, a2) = _figure(1, 2, figsize=(9, 3.8))
    row = int(np.argmin(np.abs(kp - mu_p_line)))
    a1.plot(kw, M[row], "o-")
    a1.set_xlabel("μ_w")
    a1.set_ylabel(f"F [{unit}]")
    a1.set_title(f"μ_p = {kp[row]:g}", fontsize=9)
    if kp.size > 1 and kw.size > 1:
        im = a2.pcolormesh(kw, kp, M, shading="nearest", cmap="viridis")
        fig.colorbar(im, ax=a2, label=f"F [{unit}]")
    else:
        a2.scatter(mw, mp, c=F, cmap="viridis")
    a2.set_xlabel("μ_w")
    a2.set_ylabel("μ_p")
    return _save(fig, path)


def plot_fstar_friction(mu_p, mu_w, Fstar, path, *, fits: dict | None = None):
    """Fig. 9: ``F*`` (Eq. 30) against ``mu_w``, one curve per ``mu_p``,
    with the fits of Eq. 33 (``fits``: mu_p -> (A, B, C, D)) or Eq. 31
    (mu_p -> (A, B)) as solid lines.

    ``mu_p``, ``mu_w``, ``Fstar`` flat arrays, one entry per run."""
    mp = _1d("mu_p", mu_p)
    mw, fs = _same("mu_w", mu_w, "mu_p", mp), _same("Fstar", Fstar, "mu_p", mp)
    fig, ax = _figure(figsize=(5, 3.8))
    keys = np.unique(mp)
    cmap = colormaps["plasma"]
    mm = np.linspace(mw.min(), mw.max(), 100) if mw.size else np.linspace(0, 0.6, 100)
    for k, key in enumerate(keys):  # one curve per friction value
        c = cmap(k / max(keys.size - 1, 1))
        sel = mp == key
        o = np.argsort(mw[sel])
        ax.plot(mw[sel][o], fs[sel][o], "o", ms=3, color=c, label=f"μ_p = {key:g}")
        if fits and key in fits:
            p = fits[key]
            yy = analysis.fstar_gauss(mm, *p) if len(p) == 4 else analysis.fstar_linear(mm, *p)
            ax.plot(mm, yy, "-", color=c, lw=1)
    ax.set_xlabel("μ_w")
    ax.set_ylabel("F*")
    ax.legend(fontsize=7, ncol=2)
    return _save(fig, path)


# ----------------------------------------------------------------- Fig. 10
def plot_fstar_dimensionless(series: dict, path, *, power_laws: dict | None = None):
    """Fig. 10: ``F*`` against (a) V [m/s], (b) Re, (c) I_m, (d) I_s.

    ``series``: label (e.g. "rho_f=1000, eta=0.01") -> dict with ``Fstar``
    and any of ``V``, ``Re``, ``I_m``, ``I_s`` (arrays of one length);
    missing keys leave their panel out for that series. ``power_laws``:
    ``{"I_m": (c, e), "I_s": (c, e)}`` from :func:`analysis.fit_power_law`,
    drawn as dashed lines. Re, I_m, I_s on log axes."""
    series = _series("series", series)
    keys = [("V", "V [m/s]"), ("Re", "Re"), ("I_m", "I_m"), ("I_s", "I_s")]
    known = tuple(k for k, _ in keys)
    for label, d in series.items():
        if not isinstance(d, dict) or "Fstar" not in d:
            raise invalid(f"series[{label!r}]", d, f"a dict with 'Fstar' and any of {known}", "no 'Fstar'")
        for q in d:
            if q != "Fstar" and q not in known:
                raise invalid(f"series[{label!r}] quantity", q, f"'Fstar' or one of {known}")
    for q in power_laws or {}:
        if q not in known:
            raise invalid("power_laws quantity", q, f"one of {known}")
    fig, axes = _figure(2, 2, figsize=(9, 7))
    for (key, xl), ax, tag in zip(keys, axes.ravel(), "abcd"):
        lo, hi = np.inf, -np.inf
        for label, d in series.items():
            if key not in d:
                continue
            x = _1d(f"series[{label!r}][{key!r}]", d[key], "m/s" if key == "V" else "")
            y = _same(f"series[{label!r}]['Fstar']", d["Fstar"], f"series[{label!r}][{key!r}]", x)
            o = np.argsort(x)
            ax.plot(x[o], y[o], "o-", ms=3, label=label)
            if x.size:
                lo, hi = min(lo, x.min()), max(hi, x.max())
        if power_laws and key in power_laws and np.isfinite(lo) and lo > 0:
            c, e = power_laws[key]
            xx = np.geomspace(lo, hi, 50)
            ax.plot(xx, c * xx**e, "k--", lw=1, label=f"{c:.3g} {key}^{e:.3g}")
        if key != "V" and np.isfinite(lo) and lo > 0:
            ax.set_xscale("log")
        ax.set_xlabel(xl)
        ax.set_ylabel("F*")
        ax.set_title(f"{tag}", loc="left", fontsize=9)
    axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    return _save(fig, path)


def plot_fig10(runs: dict, path, *, fits: dict | None = None):
    """Fig. 10 of an immersed sweep: :func:`plot_fstar_dimensionless` with
    one series per fluid (density, viscosity) of ``runs``
    (:func:`analysis.immersed_runs`), I_m and I_s from the constants of
    ``fits`` (``{"I_m": fit, "I_s": fit}`` of :func:`analysis.fit_collapse`,
    their power laws drawn; None: the paper's beta = 39.9 and n = 0.7)."""
    from gransuspension import analysis

    P, gd, d, rho_p, eta = runs["P"], runs["gamma_dot"], runs["d"], runs["rho_p"], runs["fluid_viscosity"]
    fm, fs = (fits or {}).get("I_m"), (fits or {}).get("I_s")
    I_m = analysis.modified_inertial_number(P, gd, d, rho_p, eta, **({"beta": fm["beta"]} if fm else {}))
    I_s = analysis.shear_thickening_number(P, gd, d, rho_p, eta, **({"beta": fs["beta"], "n": fs["n"]} if fs else {}))
    series = {}
    for rho_f, mu in sorted({(a, b) for a, b in zip(runs["fluid_density"], eta)}):  # the fluids (a few)
        sel = (runs["fluid_density"] == rho_f) & (eta == mu)
        series[f"rho_f={rho_f:g}, eta={mu:g}"] = {"V": runs["V"][sel], "Re": runs["Re"][sel], "I_m": I_m[sel],
                                                  "I_s": I_s[sel], "Fstar": runs["Fstar"][sel]}  # fmt: skip
    laws = {k: (f["c"], f["e"]) for k, f in (fits or {}).items() if k in ("I_m", "I_s")}
    return plot_fstar_dimensionless(series, path, power_laws=laws or None)


# ----------------------------------------------------------------- Fig. 11
def plot_shear_velocity(axes_xy, shear_rate, path, *, profiles: dict | None = None, cylinder=None,
                        smooth: int = 3):  # fmt: skip
    """Fig. 11: grain shear rate map (Eq. 37) and normalised velocity
    profiles across the channel.

    ``axes_xy``: ``(x_axis, y_axis)`` grid coordinates [m] of a regular grid
    (:attr:`analysis.Grid.axes`); ``shear_rate`` (nx*ny,) in C order or
    (nx, ny) [1/s] (:func:`analysis.shear_rate_grid`); ``profiles``: label ->
    ``(x [m], |u|/V)`` drawn as grey dots with a running mean over
    ``smooth`` points (the black line); ``cylinder`` ``(xc, yc, D)`` [m]."""
    from matplotlib.patches import Circle

    xa, ya = _1d("axes_xy[0]", axes_xy[0], "m"), _1d("axes_xy[1]", axes_xy[1], "m")
    g = real_array("shear_rate", shear_rate, unit="1/s", finite=False)
    if g.size != xa.size * ya.size:
        n = xa.size * ya.size
        raise invalid("shear_rate", shear_rate, f"nx*ny={xa.size}*{ya.size}={n} entries, (n,) or (nx, ny) [1/s]",
                      f"got shape {g.shape}")  # fmt: skip
    g = g.reshape(xa.size, ya.size)
    npan = 2 if profiles else 1
    fig, axs = _figure(1, npan, figsize=(4.5 * npan, 5), squeeze=False)
    ax = axs[0, 0]
    im = ax.pcolormesh(xa, ya, g.T, shading="nearest", cmap="magma")
    fig.colorbar(im, ax=ax, label="shear rate [1/s]")
    if cylinder is not None:
        ax.add_patch(Circle((cylinder[0], cylinder[1]), 0.5 * cylinder[2], color="0.6"))
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    if profiles:
        ax2 = axs[0, 1]
        k = max(int(smooth), 1)
        for label, (x, s) in profiles.items():
            x, s = _1d(f"profiles[{label!r}] x", x), _1d(f"profiles[{label!r}] speed", s)
            ok = np.isfinite(s)
            ax2.plot(x[ok], s[ok], ".", color="0.6", ms=4)
            if ok.sum() >= k:
                ker = np.ones(k)
                sm = np.convolve(s[ok], ker, mode="same") / np.convolve(np.ones(ok.sum()), ker, mode="same")
                ax2.plot(x[ok], sm, "-", lw=1.2, label=label)
        ax2.set_xlabel("x [m]")
        ax2.set_ylabel("|u| / V")
        ax2.legend(fontsize=8)
    fig.tight_layout()
    return _save(fig, path)
