"""The Janssen model of the static column (Eq. 26-29) and its fit to a stress profile.

SI units; see :mod:`gransuspension.analysis`."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gransuspension.analysis._checks import (
    FitError,
    _array,
    _enough,
    _like,
    _positive,
    _positive_array,
    _real,
    _scalar,
    _sinking,
)
from gransuspension.validation import invalid


G = 9.81  # m/s^2, default norm of gravity


def janssen_K(mu_p):
    """Coefficient of earth pressure of a poured material, Eq. 28:
    ``K = (1 - sin psi) / (1 + sin psi)`` with ``psi = atan(mu_p)``
    (dimensionless; 0.74 for mu_p = 0.15). ``mu_p`` >= 0, scalar or array."""
    mu = _positive_array("mu_p", mu_p, allow_zero=True)
    s = np.sin(np.arctan(mu))
    out = (1.0 - s) / (1.0 + s)
    return float(out) if out.ndim == 0 else out


def _wider(name, value, r):
    """``value`` [m] as an array > ``2 r`` everywhere (Eq. 27's finite-size correction)."""
    arr = _positive_array(name, value, unit="m")
    if np.any(arr <= 2 * r):
        raise invalid(name, value, "a length > 2 r [m] (the finite-size correction of Eq. 27)", f"r={r.tolist()!r} m")
    return arr


def _y0_geometry(W, r, L):
    r = _positive_array("r", r, allow_zero=True, unit="m")
    W = _wider("W", W, r)
    if L is None:  # 2D per unit depth: the L -> infinity limit of Eq. 27
        return 0.5 * (W - 2 * r)
    L = _wider("L", L, r)
    return (L - 2 * r) * (W - 2 * r) / (2.0 * (L + W - 4 * r))


def janssen_y0(K, mu_w, W, r, L=None):
    """Janssen length of a rectangular container, Eq. 27 [m]:
    ``y0 = (L - 2r)(W - 2r) / (2 K mu_w (L + W - 4r))``.

    ``W``, ``L`` container width and length [m], ``r`` grain radius [m],
    ``K`` Eq. 28, ``mu_w`` wall friction. ``L=None`` is the 2D case (disks of
    unit depth between two walls, the ``L -> infinity`` limit):
    ``y0 = (W - 2r) / (2 K mu_w)``.
    """
    K = _positive_array("K", K)
    mu_w = _positive_array("mu_w", mu_w)
    return _scalar(_y0_geometry(W, r, L) / (K * mu_w))


def janssen_wall_friction(y0, K, W, r, L=None):
    """Effective wall friction ``mu_w_bar`` that makes Eq. 27 give the
    fitted Janssen length ``y0`` [m] (the dotted curve of Fig. 5);
    dimensionless. Other arguments as in :func:`janssen_y0`."""
    y0 = _positive_array("y0", y0)
    K = _positive_array("K", K)
    return _scalar(_y0_geometry(W, r, L) / (K * y0))


def janssen_K_from_y0(y0, mu_w, W, r, L=None):
    """Coefficient of earth pressure ``K`` that makes Eq. 27 give ``y0`` [m]
    for the wall friction ``mu_w``; dimensionless."""
    y0 = _positive_array("y0", y0)
    mu_w = _positive_array("mu_w", mu_w)
    return _scalar(_y0_geometry(W, r, L) / (mu_w * y0))


def janssen_sigma0(y0, phi_p, rho_p, g: float = G, rho_f: float = 0.0):
    """Saturating stress of Eq. 26 [Pa]: ``sigma0 = phi_p (rho_p - rho_f) g y0``.

    ``y0`` [m], ``phi_p`` packing fraction (0, 1], ``rho_p`` grain density
    [kg/m^3], ``g`` [m/s^2]; ``rho_f`` [kg/m^3] > 0 gives the apparent
    (buoyant) weight of immersed grains (Sect. 4.2). In 2D the same formula
    holds per unit depth, with ``phi_p`` the area fraction.
    """
    y0 = _positive_array("y0", y0, unit="m")
    phi = _real("phi_p", phi_p, 0, lo_open=True)
    if phi > 1:
        raise invalid("phi_p", phi_p, "a packing fraction in (0, 1]")
    rho_p = _positive("rho_p", rho_p, unit="kg/m^3")
    rho_f = _positive("rho_f", rho_f, allow_zero=True, unit="kg/m^3")
    _sinking(rho_f, rho_p)
    g = _positive("g", g, unit="m/s^2")
    return _scalar(phi * (rho_p - rho_f) * g * y0)


def janssen_profile(y, H: float, y0: float, sigma0: float | None = None, *, Q0: float = 0.0, phi_p=None,
                    rho_p=None, g: float = G, rho_f: float = 0.0):  # fmt: skip
    """Janssen's vertical stress with a top load, Eq. 26 + Eq. 29 [Pa]:

    ``sigma_yy(y) = sigma0 (1 - exp(-(H - y)/y0)) + Q0 exp(-(H - y)/y0)``.

    ``y`` heights [m] (y up, ``H`` the top of the column [m]); ``y0`` [m];
    ``sigma0`` [Pa], or None to take ``phi_p (rho_p - rho_f) g y0``
    (:func:`janssen_sigma0`); ``Q0`` top load [Pa]. Returns an array like
    ``y`` [Pa].
    """
    y = _array("y", y)
    H = float(_array("H", H, ndim=0))
    y0 = _positive("y0", y0)
    if sigma0 is None:
        if phi_p is None or rho_p is None:
            raise invalid(
                "sigma0",
                sigma0,
                "a saturating stress [Pa], or None with phi_p and rho_p [kg/m^3] given (Eq. 26)",
                f"got phi_p={phi_p!r}, rho_p={rho_p!r}",
            )
        sigma0 = janssen_sigma0(y0, phi_p, rho_p, g, rho_f)
    sigma0 = float(_array("sigma0", sigma0, ndim=0))
    Q0 = float(_array("Q0", Q0, ndim=0))
    e = np.exp(-(H - y) / y0)
    return _scalar(sigma0 * (1.0 - e) + Q0 * e)


@dataclass
class JanssenFit:
    """Result of :func:`fit_janssen`: ``y0`` [m], ``sigma0`` [Pa], ``Q0``
    [Pa], their standard errors (``*_err``, from the fit covariance; 0 when
    fixed), ``rms`` residual [Pa], and when the geometry was given ``K``
    (Eq. 27 with the given ``mu_w``) or ``mu_w`` (the effective wall friction
    of Fig. 5, Eq. 27 with the given ``K``), else None."""

    y0: float
    sigma0: float
    Q0: float
    y0_err: float
    sigma0_err: float
    Q0_err: float
    rms: float
    K: float | None = None
    mu_w: float | None = None


def fit_janssen(y, sigma_yy, H: float, *, phi_p=None, rho_p=None, g: float = G, rho_f: float = 0.0,
                fit_Q0: bool = True, p0=None, K=None, mu_w=None, W=None, r=None, L=None) -> JanssenFit:  # fmt: skip
    """Least-squares fit of Eq. 26 + 29 to a width-averaged ``sigma_yy(y)``.

    Free parameters: ``y0`` [m], ``Q0`` [Pa] (unless ``fit_Q0=False``: Q0 =
    0) and ``sigma0`` [Pa] unless both ``phi_p`` and ``rho_p`` are given, in
    which case ``sigma0 = phi_p (rho_p - rho_f) g y0`` (Eq. 26; ``rho_f`` for
    the apparent weight). ``y`` (n,) heights [m], ``sigma_yy`` (n,) [Pa],
    ``H`` the column top [m] (with the load Q0 standing for the grains above
    it). ``p0`` optional initial guess ``(y0, [sigma0], [Q0])`` in that
    order. With the geometry (``W``, ``r``, optional ``L`` [m], Eq. 27):
    given ``mu_w``, returns the ``K`` that explains y0; given ``K`` (e.g.
    :func:`janssen_K` of mu_p), the effective wall friction ``mu_w``.
    Uses :func:`scipy.optimize.curve_fit` (scipy imported here).
    """
    y = _array("y", y, ndim=1)
    s = _like("sigma_yy", sigma_yy, "y", y)
    H = float(_array("H", H, ndim=0))
    tied = phi_p is not None and rho_p is not None
    npar = 1 + (0 if tied else 1) + (1 if fit_Q0 else 0)
    _enough("y", y, y.size, npar, f"the {npar} free parameters (y0, [sigma0], [Q0]) of the fit")
    if tied:
        coef = janssen_sigma0(1.0, phi_p, rho_p, g, rho_f)  # sigma0 per metre of y0 [Pa/m]
    from scipy.optimize import curve_fit

    def unpack(p):
        y0 = p[0]
        k = 1
        if tied:
            sig0 = coef * y0
        else:
            sig0 = p[k]
            k += 1
        q0 = p[k] if fit_Q0 else 0.0
        return y0, sig0, q0

    def model(yy, *p):
        y0, sig0, q0 = unpack(p)
        e = np.exp(-(H - yy) / y0)
        return sig0 * (1.0 - e) + q0 * e

    depth = H - y
    if p0 is None:
        smax = float(np.max(np.abs(s))) or 1.0
        y0g = smax / coef if tied else max(float(np.ptp(depth)) / 3.0, 1e-12)
        if tied:
            y0g = min(max(y0g, 1e-3 * max(float(np.ptp(depth)), 1e-12)), 1e3 * max(float(np.ptp(depth)), 1e-12))
        guess = [y0g]
        if not tied:
            guess.append(smax)
        if fit_Q0:
            guess.append(float(s[np.argmin(depth)]))
    else:
        guess = [float(v) for v in _array("p0", p0, ndim=(0, 1)).reshape(-1)]
        if len(guess) != npar:
            raise invalid("p0", p0, f"{npar} initial values (y0 [m], [sigma0 [Pa]], [Q0 [Pa]])", f"got {len(guess)}")
        _positive("p0[0]", guess[0], unit="m")  # the y0 guess
    lower = [1e-12 * max(float(np.ptp(depth)), 1.0)] + [-np.inf] * (npar - 1)
    try:
        popt, pcov = curve_fit(model, y, s, p0=guess, bounds=(lower, [np.inf] * npar), method="trf",
                               x_scale="jac", ftol=1e-15, xtol=1e-15, gtol=1e-15, max_nfev=10000)  # fmt: skip
    except RuntimeError as exc:
        raise FitError(f"fit_janssen: the fit of Eq. 26 + 29 did not converge from p0={guess}: {exc}") from exc
    err = np.sqrt(np.clip(np.diag(pcov), 0, None)) if np.all(np.isfinite(pcov)) else np.full(npar, np.nan)
    y0, sig0, q0 = unpack(popt)
    k = 1
    if tied:
        sig0_err = coef * err[0]
    else:
        sig0_err = err[k]
        k += 1
    q0_err = err[k] if fit_Q0 else 0.0
    rms = float(np.sqrt(np.mean((model(y, *popt) - s) ** 2)))
    out = JanssenFit(float(y0), float(sig0), float(q0), float(err[0]), float(sig0_err), float(q0_err), rms)
    if W is not None and r is not None:
        if mu_w is not None:
            out.K = float(janssen_K_from_y0(y0, mu_w, W, r, L))
        if K is not None:
            out.mu_w = float(janssen_wall_friction(y0, K, W, r, L))
    elif mu_w is not None or K is not None:
        given = "mu_w" if mu_w is not None else "K"
        raise invalid(
            "W, r",
            (W, r),
            f"the container width and grain radius [m] (and L [m] in 3D) when {given} is given",
            "Eq. 27 needs the geometry",
        )
    return out
