"""The drag number F* (Eq. 30) and its fits against the friction coefficients (Eq. 31-33, Fig. 8-9).

SI units; see :mod:`gransuspension.analysis`."""

from __future__ import annotations


import numpy as np

from gransuspension.analysis._checks import FitError, _array, _enough, _like, _positive, _positive_array, _scalar
from gransuspension.validation import invalid
from gransuspension.analysis.janssen import G, janssen_profile


def static_pressure(y_c, H: float, y0: float, phi_p: float, rho_p: float, g: float = G, rho_f: float = 0.0,
                    Q0: float = 0.0):  # fmt: skip
    """Static stress at the obstacle ``P = sigma_yy(y_c)`` from Eq. 26 (+29)
    [Pa], with the apparent weight ``(rho_p - rho_f) g`` when ``rho_f > 0``
    (Sect. 4.2). ``y_c`` obstacle height [m]; other arguments as in
    :func:`janssen_profile`."""
    return janssen_profile(y_c, H, y0, None, Q0=Q0, phi_p=phi_p, rho_p=rho_p, g=g, rho_f=rho_f)


def drag_number(F, P, D: float, W: float | None = None):
    """Dimensionless drag ``F* = F / (P D W)``, Eq. 30.

    ``F`` drag [N] (2D: N/m), ``P`` static stress at the obstacle [Pa]
    (:func:`static_pressure`; with ``rho_f`` for the apparent-weight variant
    of immersed flows), ``D`` obstacle diameter [m], ``W`` the obstacle's
    length across the flow [m] (3D). ``W=None``: 2D per unit depth, ``F* = F
    / (P D)`` with F in N/m. Arrays broadcast."""
    F = _array("F", F)
    P = _positive_array("P", P)
    D = _positive("D", D)
    w = 1.0 if W is None else _positive("W", W)
    return _scalar(F / (P * D * w))


def drag_number_janssen(F, D: float, y_c, H: float, y0: float, phi_p: float, rho_p: float, *, W=None,
                        g: float = G, rho_f: float = 0.0, Q0: float = 0.0):  # fmt: skip
    """Eq. 30 with ``P`` from Eq. 26 at the obstacle height ``y_c`` [m]:
    ``F* = F / (sigma_yy(y_c) D W)``; ``rho_f`` [kg/m^3] > 0 gives the
    apparent-weight variant of immersed flows (Sect. 4.2, Fig. 10). Units as
    in :func:`drag_number` and :func:`static_pressure`."""
    P = static_pressure(y_c, H, y0, phi_p, rho_p, g, rho_f, Q0)
    return drag_number(F, P, D, W)


def fstar_linear(mu_w, A, B):
    """Eq. 31: ``F* = A mu_w + B`` (dimensionless)."""
    return _scalar(A * _array("mu_w", mu_w) + B)


def fit_fstar_linear(mu_w, Fstar, mu_w_min: float = 0.3):
    """Least-squares fit of Eq. 31, ``F* = A mu_w + B``, on the points with
    ``mu_w >= mu_w_min`` (0.3 in the paper). Returns ``(A, B)``
    (dimensionless)."""
    mu = _array("mu_w", mu_w, ndim=1)
    fs = _like("Fstar", Fstar, "mu_w", mu)
    sel = mu >= mu_w_min
    if np.unique(mu[sel]).size < 2:
        raise invalid(
            "mu_w",
            mu_w,
            f">= 2 distinct values >= mu_w_min={mu_w_min!r} (to fit the line of Eq. 31)",
            f"got {np.unique(mu[sel]).size}",
        )
    A, B = np.polyfit(mu[sel], fs[sel], 1)
    return float(A), float(B)


def A_of_mu_p(mu_p, a: float = 2.6, b: float = 0.074):
    """Eq. 32: slope of Eq. 31 against particle friction, ``A = a / (b +
    mu_p)`` (paper: a = 2.6, b = 0.074); dimensionless."""
    mu = _positive_array("mu_p", mu_p, allow_zero=True)
    return _scalar(a / (b + mu))


def fit_A_of_mu_p(mu_p, A):
    """Fit of Eq. 32, ``A = a / (b + mu_p)``, as the straight line ``1/A =
    mu_p / a + b / a`` (least squares on 1/A; exact for exact data). Returns
    ``(a, b)``."""
    mu = _array("mu_p", mu_p, ndim=1)
    _enough("mu_p", mu_p, mu.size, 2, "the line 1/A(mu_p) of Eq. 32")
    A = _positive_array("A", _like("A", A, "mu_p", mu))
    slope, icpt = np.polyfit(mu, 1.0 / A, 1)
    if slope <= 0:
        raise FitError(
            f"fit_A_of_mu_p: 1/A does not increase with mu_p (least-squares slope {float(slope)!r}), "
            f"so Eq. 32 (A = a / (b + mu_p), a > 0) does not describe these data: mu_p={mu.tolist()}, A={A.tolist()}"
        )
    return float(1.0 / slope), float(icpt / slope)


def fstar_gauss(mu_w, A, B, C, D):
    """Eq. 33: ``F* = A mu_w + B exp(-C (mu_w - D)^2)`` (dimensionless)."""
    mu = _array("mu_w", mu_w)
    return _scalar(A * mu + B * np.exp(-C * (mu - D) ** 2))


def fit_fstar_gauss(mu_w, Fstar, A: float | None = None, p0=None):
    """Least-squares fit of Eq. 33 on all ``mu_w`` (scipy ``curve_fit``).
    ``A`` given (e.g. from Eq. 31/32) is held fixed. ``p0`` initial guess of
    the free parameters ``([A], B, C, D)``. Returns ``(A, B, C, D)``."""
    from scipy.optimize import curve_fit

    mu = _array("mu_w", mu_w, ndim=1)
    fs = _like("Fstar", Fstar, "mu_w", mu)
    nfree = 3 if A is not None else 4
    _enough("mu_w", mu_w, mu.size, nfree, f"the {nfree} free parameters of Eq. 33")
    if A is None:

        def model(m, A_, B, C, D):
            return A_ * m + B * np.exp(-C * (m - D) ** 2)

        if p0 is None:
            slope = np.polyfit(mu, fs, 1)[0]
            p0 = [slope, float(np.ptp(fs)) or 1.0, 10.0, float(mu[np.argmax(fs - slope * mu)])]
    else:
        Afix = float(A)

        def model(m, B, C, D):
            return Afix * m + B * np.exp(-C * (m - D) ** 2)

        if p0 is None:
            res = fs - Afix * mu
            p0 = [float(np.max(res)) or 1.0, 10.0, float(mu[np.argmax(res)])]
    if len(p0) != nfree:
        names = "(A, B, C, D)" if A is None else "(B, C, D), A held fixed"
        raise invalid("p0", p0, f"{nfree} initial values {names}", f"got {len(p0)}")
    try:
        popt, _ = curve_fit(model, mu, fs, p0=p0, maxfev=20000)
    except RuntimeError as exc:
        raise FitError(f"fit_fstar_gauss: the Eq. 33 fit did not converge from p0={p0}: {exc}") from exc
    if A is None:
        return tuple(float(v) for v in popt)
    return (float(A),) + tuple(float(v) for v in popt)


def fit_friction_sweep(mu_p, mu_w, Fstar, mu_w_min: float = 0.3) -> dict:
    """Fits of Eq. 31-32 over a friction sweep table (Fig. 9).

    ``mu_p``, ``mu_w``, ``Fstar`` flat arrays (one row per run; repeated runs
    of a pair are averaged by the least squares). For every distinct mu_p with
    at least two mu_w >= mu_w_min, Eq. 31 gives (A, B); Eq. 32 is then fitted
    to A(mu_p) when there are >= 2 such mu_p. Returns ``{"mu_p": (k,), "A":
    (k,), "B": (k,), "a": float | None, "b": float | None}``.
    """
    mp = _array("mu_p", mu_p, ndim=1)
    mw = _like("mu_w", mu_w, "mu_p", mp)
    fs = _like("Fstar", Fstar, "mu_p", mp)
    keys, inv = np.unique(mp, return_inverse=True)
    sel = mw >= mu_w_min
    ok = np.array([np.unique(mw[(inv == k) & sel]).size >= 2 for k in range(keys.size)], dtype=bool)
    # one line per mu_p value (k of them, not grains): closed-form least squares by bincount
    w = sel.astype(float)
    n = np.bincount(inv, weights=w, minlength=keys.size)
    sx = np.bincount(inv, weights=w * mw, minlength=keys.size)
    sy = np.bincount(inv, weights=w * fs, minlength=keys.size)
    sxx = np.bincount(inv, weights=w * mw * mw, minlength=keys.size)
    sxy = np.bincount(inv, weights=w * mw * fs, minlength=keys.size)
    with np.errstate(invalid="ignore", divide="ignore"):
        den = n * sxx - sx * sx
        A = (n * sxy - sx * sy) / den
        B = (sy - A * sx) / n
    out = {"mu_p": keys[ok], "A": A[ok], "B": B[ok], "a": None, "b": None}
    if ok.sum() >= 2 and np.all(A[ok] > 0):
        out["a"], out["b"] = fit_A_of_mu_p(keys[ok], A[ok])
    return out
