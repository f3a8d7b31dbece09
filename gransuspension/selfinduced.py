r"""The grain's own disturbance in the fields it samples: the self-induced correction.

One job: estimate, for each grain, the part of the kernel-sampled fluid fields
that the grain itself put there, so that the drag law (Eq. 19), written for
the *undisturbed* flow around a grain, is not fed the grain's own wake.

**Why.** A grain spreads its volume and its drag over the nodes with the
kernel's weights :math:`w_{ki}` (:mod:`gransuspension.kernels`) and samples the
fields with the same weights. What it samples then holds its own part:

1. porosity: :math:`\phi_k = 1 - \sum_j V_j\sum_i w_{ki}w_{ji}/m_i` contains
   the grain's own :math:`s_k = V_k\sum_i w_{ki}^2/m_i` (the kernel's
   self-overlap; 0.064 in 2D and 0.03 in 3D at a support of 3 d): an isolated
   grain sees :math:`\phi = 1 - s_k`, not 1;
2. velocity: the fluid it pushes, the regularised (unsteady, Oseen) Stokeslet
   of its force spread by the kernel, sampled at its centre by the kernel;
3. displacement: the fluid its moving volume displaces (continuity:
   :math:`\nabla\cdot v = -\partial\phi/\partial t`), at its centre
   :math:`-(s_k/\text{dim})\,W` (the longitudinal part of :math:`-W(1-\phi)`,
   W its slip);
4. pressure: the longitudinal part of its force density is carried by the
   pressure, whose gradient at its centre is :math:`(s_k/\text{dim})F/V_k`:
   the grain would feel :math:`1 + s_k/\text{dim}` times its drag.

The velocity (2) makes the grain fall too fast (it drags its fluid along:
+4 % in 3D and +7..+21 % in 2D on the terminal velocity, Re 0.1-10, support
3 d), the others too slow.

**The velocity model (2).** The fluid's momentum equation, linearised about
the undisturbed flow seen from the grain (slip W, speed of the disturbance
small against W: the kernel spreads the force over many grain volumes),
screened by the other grains' drag (Brinkman: :math:`\beta = G_{others}/\rho_f`)
and discretised in time like the fluid (backward Euler), is solved for each
grain's own force :math:`F_k(t)` (the force it gave the fluid over the past
steps) in Fourier modes :math:`(k, \mu = \hat k\cdot\hat W)`:

.. math::

    a^{n+1}_{k\mu} = \frac{a^n_{k\mu} + \Delta t\,F^{n+1}}{1 + \Delta t(\nu k^2 + \beta + \mathrm i\,k|W|\mu)},
    \qquad u_{self} = \frac{1}{\rho_f}\int\frac{d^dk}{(2\pi)^d}|\hat K(k)|^2\,
    (1 - (\hat k\cdot\hat F)^2)\,\mathrm{Re}\,a_{k\mu}

(the solenoidal projection: the longitudinal part is (4)), :math:`\hat K` the
transform of the smooth kernel's shape :math:`(1-s^2)^3` at the support
radius :math:`R_k` whose self-overlap :math:`\int K^2` is the grain's
discrete :math:`s_k/V_k` (any kernel: the cell kernel gets the R of its
weights). Quadrature: ``N_Q`` radial nodes in :math:`q = kR` (log-spaced
Gauss from 1e-3 to 1.5, Gauss from 1.5 to 12), ``N_MU`` nodes in :math:`\mu`
clustered at 0 (Oseen's wake: a Lorentzian of width :math:`\nu k/W`, 0.5 %
down to widths of 1e-3). The state is ``N_Q * N_MU`` complex vectors per grain.
Exact for a force along the slip (the drag always is; a past force along
another direction is advected as if along the present one). The early-time
limit is the impulse spread over the kernel, :math:`(2/3)\int F\,dt\int K^2/\rho_f`
(3D), the steady Stokes limit :math:`F\langle 1/r\rangle_{KK}/(6\pi\eta)`, and
in 2D the Stokes paradox is cut by time or Oseen's length :math:`\nu/W`, never
by the domain: no walls (the disturbance near a no-slip wall is overestimated).

**Dense packings.** In a suspension the field sampled at a grain is the mean
field (what the drag law's porosity correction is written for) plus its own
part times :math:`S(0)`, the structure factor of the grains at zero wave
number: with the pair correlation g(r) of the grains, the neighbours are
missing where the grain is (:math:`n\int(g-1) = S(0) - 1`), and that hole
takes away its own part but for :math:`S(0)` of it (kernel wider than the
correlation length). For hard spheres :math:`S(0) = (1-c)^4/(1+4c+4c^2-4c^3+c^4)`
(Carnahan-Starling), for hard disks :math:`(1-c)^3/(1+c)`, c the solid fraction
of the others at the grain: 1 for an isolated grain (the whole own part
removed), 0.03 in a bed of c = 0.55, 0.005 at 0.8 (nearly nothing removed:
the drag law's mean porosity and slip are what the fields hold). Every part
(1-4) is removed times :math:`S(0)`.

**Momentum.** The corrections enter the coupling as a velocity (2) added to the
explicit force density and the slip, a porosity (1) and a drag coefficient
(3, 4) used by the grain and the fluid alike (:mod:`gransuspension.coupling`):
the fluid still receives exactly minus the grains' drag.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from scipy.special import j0

__all__ = ["OwnPart", "SelfInduced", "kernel_self_overlap", "structure_factor"]

#: radial and angular quadrature nodes of the mode model
N_Q, N_MU = 14, 6
#: the own part's share of the slip once settled (:meth:`OwnPart.settled_share`: gamma S times the
#: steady, screened Stokes response, over phi) below which the grid mode is left out: the mode changes
#: the response by at most ~55 % (measured, support 2 cells), so the drag by at most ~1 %
NEGLIGIBLE = 0.02


def _shape_integral(power: int, dim: int) -> float:
    r""":math:`\int_0^1 (1-s^2)^{power} s^{dim-1} ds`."""
    return 0.5 * math.gamma(dim / 2) * math.gamma(power + 1) / math.gamma(power + 1 + dim / 2)


def kernel_self_overlap(dim: int, radius) -> np.ndarray:
    r""":math:`\int K^2` [1/m^dim] of the normalised smooth kernel of support ``radius`` [m]."""
    area = 2 * math.pi if dim == 2 else 4 * math.pi  # the unit sphere's surface
    c = _shape_integral(6, dim) / (area * _shape_integral(3, dim) ** 2)
    return c / np.asarray(radius, dtype=float) ** dim


def radius_of_overlap(dim: int, overlap) -> np.ndarray:
    r"""The support radius [m] of the smooth kernel whose :math:`\int K^2` is ``overlap`` [1/m^dim]."""
    return (kernel_self_overlap(dim, 1.0) / np.asarray(overlap, dtype=float)) ** (1.0 / dim)


def structure_factor(dim: int, c) -> np.ndarray:
    """S(0) (-) of hard spheres (3D, Carnahan-Starling) or hard disks (2D) at solid fraction ``c``."""
    c = np.clip(np.asarray(c, dtype=float), 0.0, 0.95)
    if dim == 2:
        return (1 - c) ** 3 / (1 + c)
    return (1 - c) ** 4 / (1 + 4 * c + 4 * c**2 - 4 * c**3 + c**4)


def _transform(dim: int, q: np.ndarray) -> np.ndarray:
    """Fourier transform of the normalised kernel shape (1 - s^2)^3 (support 1) at wave numbers q."""
    s, w = np.polynomial.legendre.leggauss(200)
    s, w = 0.5 * (s + 1), 0.5 * w
    shape = (1 - s**2) ** 3
    qs = np.outer(q, s)
    if dim == 3:
        kern = np.sinc(qs / np.pi) * s**2
    else:
        kern = j0(qs) * s
    return (kern * shape * w).sum(axis=1) / _shape_integral(3, dim)


def _angular_weights(dim: int):
    """(mu, w): the ``N_MU`` direction cosines of the modes, clustered at 0
    (where Oseen's wake concentrates the steady response), and their weights
    times the solenoidal projection (3D: the mean over mu in [0, 1] of
    1 - mu^2; 2D: the mean over theta of sin^2, (2/pi) int_0^1 sqrt(1 - mu^2) d mu)."""
    t, wt = np.polynomial.legendre.leggauss(N_MU)
    t, wt = 0.5 * (t + 1), 0.5 * wt
    a = 6.0
    mu = (np.exp(a * t) - 1) / (np.exp(a) - 1)
    wmu = wt * a * np.exp(a * t) / (np.exp(a) - 1)
    if dim == 3:
        return mu, (1 - mu**2) * wmu
    return mu, (2 / math.pi) * np.sqrt(1 - mu**2) * wmu


def _mode_weights(dim: int):
    """(q, mu, c): the modes' wave numbers q = kR, direction cosines and weights
    c (the integral's measure times |K^|^2 and the projection), so that
    u = sum_j c_j Re a_j / (rho R^dim)."""
    n_log = (3 * N_Q) // 7
    x, wx = np.polynomial.legendre.leggauss(n_log)
    lo, mid, hi = math.log(1e-3), math.log(1.5), 12.0  # |K^(q)|^2 q^2 < 1e-4 of its peak beyond 12
    q1 = np.exp(lo + (mid - lo) * 0.5 * (x + 1))
    w1 = (mid - lo) * 0.5 * wx * q1
    x, wx = np.polynomial.legendre.leggauss(N_Q - n_log)
    q2 = 1.5 + (hi - 1.5) * 0.5 * (x + 1)
    w2 = (hi - 1.5) * 0.5 * wx
    q, wq = np.concatenate([q1, q2]), np.concatenate([w1, w2])
    mu, angular = _angular_weights(dim)
    spectrum = _transform(dim, q) ** 2
    if dim == 3:  # d^3k/(2 pi)^3
        radial = q**2 * wq * spectrum / (2 * math.pi**2)
    else:  # d^2k/(2 pi)^2
        radial = q * wq * spectrum / (2 * math.pi)
    Q, MU = np.meshgrid(q, mu, indexing="ij")
    C = np.outer(radial, angular)
    return Q.ravel().copy(), MU.ravel().copy(), C.ravel().copy()


def _f64(a) -> np.ndarray:
    """``a`` as a C-contiguous float64 array (what the kernels take)."""
    return np.ascontiguousarray(a, dtype=np.float64)


@nb.njit(cache=True, inline="always")
def _reciprocal(lam, om):
    """Real and imaginary parts of 1 / (lam + i om)."""
    inv = 1.0 / (lam * lam + om * om)
    return lam * inv, -om * inv


@nb.njit(cache=True, inline="always")
def _inverse(dt, nu, q, R, W, mu, beta):
    """Real and imaginary parts of 1 / (1 + dt (nu q^2/R^2 + beta + i q W mu / R))."""
    return _reciprocal(1.0 + dt * (nu * (q / R) ** 2 + beta), dt * q * W * mu / R)


#: LLVM's fast-math flags short of "no NaNs/infs" (a NaN still reaches the
#: guards): reassociation lets the mode sums vectorise. Measured on 3,484
#: grains x 84 modes in the (N, modes, dim) layout of before: 2.4-2.8 ms a call,
#: against 4.8 ms (cached factors) and 8.9 ms (not cached) with strict IEEE
#: order; results equal to 1e-15.
_FAST = {"nsz", "arcp", "contract", "reassoc"}


@nb.njit(cache=True, inline="always", fastmath=_FAST)
def _mode_factors(re, im, dt, nu, R, W, beta, qq, qmu):
    """Fill ``re``, ``im`` with each mode's factor 1 / (1 + dt (nu q^2/R^2 + beta + i q W mu / R))
    (``qq`` = q^2, ``qmu`` = q mu per mode)."""
    a0, a1, a2 = dt * nu / (R * R), 1.0 + dt * beta, dt * W / R
    for j in range(qq.shape[0]):
        re[j], im[j] = _reciprocal(a1 + a0 * qq[j], a2 * qmu[j])


#: The mode sums stream the amplitudes once a step (N x 84 x dim complex: 9.4 MB
#: for the drop scene's 3,484 disks, read and written), so they are bound by the
#: memory, not the arithmetic: the modes are the fastest index (each grain's
#: dimension's real and imaginary parts contiguous runs of the 84 modes) and the
#: factors are computed again, two divisions a mode, rather than kept (another
#: N x 84 complex array through the memory). Measured on 3,484 grains, the other
#: core busy: 1.66 against 2.07 ms in 2D and 2.08 against 2.63 ms in 3D for the
#: (N, modes, dim) layout with the new step's factors kept for the next advance.
@nb.njit(cache=True, fastmath=_FAST)
def _modes(amp, old, f0, dt0, R0, W0, b0, f1, dt1, R1, W1, b1, nu, q, mu, c, dim):
    """With ``old``: advance the amplitudes over the last step (force f0, dt0,
    R0, W0, b0), in place; then return (N, dim) the velocity sum_j c_j
    Re[(a_j + dt1 f1) / (1 + dt1 (nu q^2/R1^2 + b1 + i q W1 mu/R1))] / R1^dim
    of the new step (times 1/rho by the caller), in one pass; the last column:
    the response to the new step's own force, sum_j c_j dt1 Re[1/(...)] / R1^dim.
    ``amp`` (N, dim, 2, M): the complex amplitudes' real (``[:, :, 0]``) and
    imaginary (``[:, :, 1]``) parts, mode by mode."""
    n, nd, _, m = amp.shape
    out = np.zeros((n, nd + 1))
    qq, qmu = q * q, q * mu
    g0r, g0i, g1r, g1i = np.empty(m), np.empty(m), np.empty(m), np.empty(m)
    for k in range(n):
        advance = old and R0[k] > 0.0
        new = R1[k] > 0.0
        Rd = 1.0
        if advance:
            _mode_factors(g0r, g0i, dt0, nu, R0[k], W0[k], b0[k], qq, qmu)
        if new:
            _mode_factors(g1r, g1i, dt1, nu, R1[k], W1[k], b1[k], qq, qmu)
            s = 0.0
            for j in range(m):
                s += c[j] * g1r[j]
            Rd = R1[k] ** dim
            out[k, nd] = dt1 * s / Rd
        for b in range(nd):
            ar, ai = amp[k, b, 0], amp[k, b, 1]
            if advance:
                df = dt0 * f0[k, b]
                for j in range(m):
                    xr = ar[j] + df
                    xi = ai[j]
                    ar[j] = xr * g0r[j] - xi * g0i[j]
                    ai[j] = xr * g0i[j] + xi * g0r[j]
            if new:
                df = dt1 * f1[k, b]
                s = 0.0
                for j in range(m):
                    s += c[j] * ((ar[j] + df) * g1r[j] - ai[j] * g1i[j])
                out[k, b] = s / Rd
    return out


@nb.njit(cache=True, fastmath=_FAST)
def _steady(R, beta, nu, q, c, dim):
    """(N,) sum_j c_j / (nu q_j^2/R^2 + beta) / R^dim of :meth:`SelfInduced.steady` (times 1/rho by the caller)."""
    out = np.empty(R.shape[0])
    for k in range(R.shape[0]):
        a = nu / R[k] ** 2
        s = 0.0
        for j in range(q.shape[0]):
            s += c[j] / (a * q[j] * q[j] + beta[k])
        out[k] = s / R[k] ** dim
    return out


@nb.njit(cache=True)
def _grid_modes(amp, old, f0, dt0, k0, W0, b0, f1, dt1, k1, W1, b1, weight, nu, mu, cmu):
    """The grid mode (:mod:`gransuspension.ownresponse`) of each grain, as
    :func:`_modes` for one wave number per grain (``k0``, ``k1`` [1/m]) over the
    direction cosines ``mu`` with the weights ``cmu`` (sum 1): with ``old``
    advance ``amp`` (N, M, dim) over the last step in place; return (N, dim + 1)
    ``weight`` times the new step's velocity sum and, last column, its part
    per unit force of the new step."""
    n, m, nd = amp.shape
    out = np.zeros((n, nd + 1))
    for k in range(n):
        for j in range(m):
            if old:
                fr, fi = _inverse(dt0, nu, k0[k], 1.0, W0[k], mu[j], b0[k])  # q / R = k
                for b in range(nd):
                    ar = amp[k, j, b].real + dt0 * f0[k, b]
                    ai = amp[k, j, b].imag
                    amp[k, j, b] = complex(ar * fr - ai * fi, ar * fi + ai * fr)
            if weight[k] != 0.0:
                fr, fi = _inverse(dt1, nu, k1[k], 1.0, W1[k], mu[j], b1[k])
                w = weight[k] * cmu[j]
                for b in range(nd):
                    ar = amp[k, j, b].real + dt1 * f1[k, b]
                    out[k, b] += w * (ar * fr - amp[k, j, b].imag * fi)
                out[k, nd] += w * dt1 * fr
    return out


class SelfInduced:
    """The mode model of each grain's own velocity disturbance (module docstring).

    Parameters
    ----------
    dim
        2 or 3.

    Attributes
    ----------
    amplitudes
        (N, dim, 2, N_Q * N_MU) the complex mode amplitudes [N s] (2D: N s/m):
        real (``[:, :, 0]``) and imaginary (``[:, :, 1]``) parts, mode by mode.
        Set it to that or to the complex (N, N_Q * N_MU, dim) array of a
        checkpoint of before 2026-12-25 (converted).
    """

    def __init__(self, dim: int):
        self.dim = dim
        self.q, self.mu, self.c = _mode_weights(dim)
        self.amplitudes = np.zeros((0, dim, 2, self.q.size))

    @property
    def amplitudes(self) -> np.ndarray:
        """(N, dim, 2, N_Q * N_MU) the mode amplitudes' real and imaginary parts [N s] (2D: N s/m)."""
        return self._amplitudes

    @amplitudes.setter
    def amplitudes(self, value) -> None:
        a = np.asarray(value)
        m = self.q.size
        if np.iscomplexobj(a) and a.ndim == 3 and a.shape[1:] == (m, self.dim):  # the layout of before
            a = np.stack([a.real, a.imag], axis=-1).transpose(0, 2, 3, 1)
        if a.ndim != 4 or a.shape[1:] != (self.dim, 2, m) or np.iscomplexobj(a):
            raise ValueError(f"SelfInduced.amplitudes: an array of shape {a.shape} ({a.dtype}); allowed: real "
                             f"(N, {self.dim}, 2, {m}) or complex (N, {m}, {self.dim})")  # fmt: skip
        self._amplitudes = np.ascontiguousarray(a, dtype=np.float64)

    def resize(self, n: int) -> None:
        """Start afresh for ``n`` grains (no disturbance yet) if the count changed."""
        if self.amplitudes.shape[0] != n:
            self.amplitudes = np.zeros((n, self.dim, 2, self.q.size))

    def steady(self, radius, beta, rho, nu) -> np.ndarray:
        """(N,) the steady velocity per unit of a constant force [m/(N s)] (2D:
        m^2/(N s)) of kernels of ``radius`` (N,) [m] > 0 with the screening
        ``beta`` (N,) [1/s], fluid density ``rho`` [kg/m^3] and kinematic
        viscosity ``nu`` [m^2/s], without advection (an upper bound: the slip's
        advection only lowers it): sum_j c_j / (nu q_j^2/R^2 + beta) / (rho R^dim)."""
        return _steady(_f64(radius), _f64(beta), float(nu), self.q, self.c, self.dim) / rho

    def velocity(self, force, dt, radius, slip, beta, rho, nu, *, last=None) -> tuple[np.ndarray, np.ndarray]:
        """(N, dim) the grains' own velocity [m/s] after a step ``dt`` [s] with the force
        ``force`` (N, dim) [N] (2D: N/m) on the fluid, for the kernels' ``radius``
        (N,) [m] (0: no grain), slip speeds ``slip`` (N,) [m/s], screening rates
        ``beta`` (N,) [1/s], fluid density ``rho`` [kg/m^3] and kinematic viscosity
        ``nu`` [m^2/s]. ``last``: (force, dt, radius, slip, beta) of the step taken
        since the last call, to advance the amplitudes with first (None: none).
        Also returns (N,) the part per unit force of the new step [m/(N s)]
        (2D: m^2/(N s)): the velocity is linear in ``force``, with this slope."""
        new = (_f64(force), float(dt), _f64(radius), _f64(slip), _f64(beta))
        old = new if last is None else (_f64(last[0]), float(last[1]), _f64(last[2]), _f64(last[3]), _f64(last[4]))
        u = _modes(self.amplitudes, last is not None, *old, *new, float(nu), self.q, self.mu, self.c, self.dim)
        return u[:, :-1] / rho, u[:, -1] / rho


class OwnPart:
    """Each grain's own part of what it samples, over the steps of a
    :class:`~gransuspension.coupling.Coupling` (module docstring): the mode
    model (:class:`SelfInduced`) and what links one step to the next (the
    last prediction, the fluid's force, the screening by the others' drag).

    Parameters
    ----------
    dim
        2 or 3.
    k_domain2
        The domain's cut of the slowest modes, ``sum_i (pi / L_i)^2``
        [1/m^2] over the box's extents ``L_i`` (2D: what bounds the Stokes
        paradox).

    Attributes
    ----------
    modes
        The :class:`SelfInduced` mode amplitudes.
    overlap
        (N,) each grain's ``sum_i w_ki^2 / m_i`` of the last step [1/m^3].
    beta
        (N,) the others' drag at each grain over rho of the last step [1/s].
    """

    def __init__(self, dim: int, k_domain2: float):
        self.dim = dim
        self.modes = SelfInduced(dim)
        self.k_domain2 = float(k_domain2)
        self.pending = None  # (dt, R, W, beta, F): the last prediction, to advance the modes with
        self.drag = None  # (N, dim) the drag of the last grain forces [N]
        self.last = None  # the last step's (force, dt, R, W, beta), to advance the modes with
        self.overlap = np.zeros(0)
        self.beta = np.zeros(0)
        self.structure = np.zeros(0)  # (N_act,) the last own_part's S(0) of the grains
        self.settled = np.zeros(0)  # (N_act,) the last own_part's settled own share of the slip (-)
        self.removed = np.zeros((0, dim))  # (N, dim) the last own_part's velocity taken away [m/s]
        self.revision = None
        mu, w = _angular_weights(dim)
        self._grid_mu, self._grid_w = mu, w / w.sum()
        #: (N, N_MU, dim) the grid modes' amplitudes [N s] (2D: N s/m) and (N,) their wave numbers [1/m]
        self.grid = np.zeros((0, N_MU, dim), dtype=np.complex128)
        self.grid_k = np.zeros(0)

    def advance(self, n: int, revision: int, rho: float, eta: float) -> np.ndarray:
        r"""Before a step's locate: advance the modes over the last step with
        the force the fluid got then (minus the drag :meth:`record_drag` kept;
        the prediction if none), and return the screening rates beta (N,)
        [1/s] of the others' drag, :math:`(\sum_i w_{ki}G_i - \gamma'_k
        s_k/(\phi_kV_k))/\rho_f` with the last step's weights and G (0 for an
        isolated grain), plus the domain's cut. ``n`` grains of ``revision``
        (another count or revision: the modes start afresh); ``rho``
        [kg/m^3], ``eta`` [Pa s]."""
        if self.revision != revision or self.modes.amplitudes.shape[0] != n or self.overlap.shape[0] != n:
            self.modes.resize(0)
            self.modes.resize(n)
            self.grid, self.grid_k = np.zeros((n, N_MU, self.dim), dtype=np.complex128), np.zeros(n)
            self.removed = np.zeros((n, self.dim))
            self.pending, self.drag, self.last, self.revision = None, None, None, revision
            self.beta = np.zeros(0)  # the others' drag: not yet known for these grains
            return np.full(n, eta / rho * self.k_domain2)
        self.last = None
        if self.pending is not None:  # advanced with the new step's prediction (one pass)
            dt, R, W, beta, force = self.pending
            if self.drag is not None and self.drag.shape == force.shape:
                force = -self.drag
            self.last = (force, dt, R, W, beta)
        beta = self.beta if self.beta.shape[0] == n else np.zeros(n)
        return beta + eta / rho * self.k_domain2

    def own_part(self, act, dt, phi_k, v_k, u, overlap, volume, beta, rho, eta, coefficient, h=None, grid=None):
        """Each grain's own part of what it sampled, for the grains ``act``
        with their velocities ``u`` (N, dim) [m/s], sampled porosity ``phi_k``
        and fluid velocity ``v_k`` [m/s], ``overlap`` (N,) ``sum_i w_ki^2/m_i``
        [1/m^3] summed over the ranks, fluid volumes ``volume`` (N_act,)
        [m^3], the screening ``beta`` [1/s] of :meth:`advance`, the step
        ``dt`` [s]; ``coefficient(slip, phi)`` the drag coefficient [kg/s] of
        slip speeds [m/s] at porosities; ``grid(need, R)``: the (C, Lambda) (N_act,)
        of the discrete fluid's grid mode (:class:`~gransuspension.ownresponse.OwnResponse`)
        of the grains ``need`` (bool, N_act) with supports ``R`` [m], on cells
        ``h`` (N_act,) [m] (None: no grid mode). Returns the porosity without it, the
        velocity to take away (N_act, dim) [m/s], the factor of the slip
        (displacement) and of the drag coefficient (displacement, pressure
        and the new step's own implicit part)."""
        dim = self.dim
        n = u.shape[0]
        self.overlap = overlap
        s = volume * overlap[act]  # the grain's own solid fraction at itself
        S = structure_factor(dim, 1.0 - phi_k - s) if act.size else np.ones(0)
        self.structure = S
        phi_u = np.minimum(phi_k + S * s, 1.0)
        R = np.zeros(n)
        R[act] = radius_of_overlap(dim, overlap[act])
        W = np.zeros(n)
        W[act] = np.linalg.norm(u[act] - v_k / phi_k[:, None], axis=1)  # the slip the wake is advected by
        force = np.zeros((n, dim)) if self.drag is None or self.drag.shape[0] != n else -self.drag
        # the past forces' part (explicit) and the slope of the new step's own (implicit, in the coefficient)
        v_own, slope = self.modes.velocity(np.zeros((n, dim)), dt, R, W, beta, rho, eta / rho, last=self.last)
        a = S * s / (dim * phi_u)  # displacement
        b = S * s / (dim * phi_k)  # pressure (the fluid's -phi grad p carries the longitudinal force)
        factor = 1.0 / ((1.0 + a) * (1.0 + b))
        # F = gamma (slip + S slope F / phi) -> gamma / (1 - g), g = gamma S slope / phi, before Patankar
        # (which then keeps the step's force below m slip / dt); g at most 0.9: beyond, the model's step
        # would move the kernel's fluid faster than the grain
        gamma = factor * coefficient(W[act], phi_u)
        g = gamma * S * slope[act] / phi_u
        if grid is not None:  # the discrete fluid's excess over the model, where the own part is not negligible
            # once the others' drag is known (from the grains' second step on): an unscreened estimate
            # would call every grain of a packing's first step non-negligible
            need = np.zeros(act.size, dtype=bool)
            if self.beta.shape[0] == n and act.size:
                self.settled = gamma * S * self.modes.steady(R[act], beta[act], rho, eta / rho) / phi_u
                need = self.settled > NEGLIGIBLE
            v_grid, slope_grid = self._grid_part(act, grid(need, R[act]), h, dt, R, W, beta, rho, eta)
            v_own, slope = v_own + v_grid, slope + slope_grid
            g = gamma * S * slope[act] / phi_u
        self.pending, self.last = (dt, R, W, beta, force), None
        g = np.minimum(g, 0.9)
        self.removed = np.zeros((n, dim))
        self.removed[act] = S[:, None] * v_own[act]
        return phi_u, self.removed[act], 1.0 / (1.0 + a), factor / (1.0 - g)

    def _grid_part(self, act, modes, h, dt, R, W, beta, rho, eta):
        """(N, dim) the grid modes' velocity [m/s] and (N,) its slope (as
        :meth:`SelfInduced.velocity`) of the new step, after advancing them over
        the last (:attr:`last`), for the (C, Lambda) ``modes`` of the grains ``act``."""
        n, dim = R.shape[0], self.dim
        C, lam = modes
        k, weight = np.zeros(n), np.zeros(n)
        k[act], weight[act] = np.sqrt(lam) / h, C / R[act] ** dim
        if self.grid.shape[0] != n or self.grid_k.shape[0] != n:
            self.grid, self.grid_k = np.zeros((n, N_MU, dim), dtype=np.complex128), np.zeros(n)
        old = self.last is not None
        f0, dt0, _, W0, b0 = self.last if old else (np.zeros((n, dim)), dt, R, W, beta)
        out = _grid_modes(self.grid, old, _f64(f0), float(dt0), self.grid_k, _f64(W0), _f64(b0),
                          np.zeros((n, dim)), float(dt), k, _f64(W), _f64(beta), weight, eta / rho, self._grid_mu,
                          self._grid_w)  # fmt: skip
        self.grid_k = k
        self.grid[weight == 0.0] = 0.0  # the grains without a grid mode: none kept (it starts from rest)
        return out[:, :dim] / rho, out[:, dim] / rho

    def screen(self, others, own, rho: float) -> None:
        """Keep the others' drag at each grain for the next step's screening:
        ``others`` (N,) the sampled drag coefficient field [kg/(m^3 s)],
        ``own`` (N,) each grain's own part of it, ``rho`` [kg/m^3]."""
        self.beta = np.maximum(others - own, 0.0) / rho

    def record_drag(self, drag: np.ndarray) -> None:
        """The drag on the grains (N, dim) [N]: the fluid got minus this, the modes' next step."""
        self.drag = drag

    def grain_rows(self, n: int) -> dict:
        """Each of the ``n`` grains' rows of the per-grain arrays, to travel with
        it (distributed grains' migration) or be keyed by its id (checkpoints);
        {} when they are not of these grains (the modes then start afresh)."""
        rows = {"amplitudes": self.modes.amplitudes, "overlap": self.overlap, "beta": self.beta,
                "grid": self.grid, "grid_k": self.grid_k, "removed": self.removed}  # fmt: skip
        if self.drag is not None:
            rows["drag"] = self.drag
        if self.pending is not None:
            rows.update(zip(("pending_R", "pending_W", "pending_beta", "pending_force"), self.pending[1:]))
        return rows if all(np.shape(v)[:1] == (n,) for v in rows.values()) else {}

    def put_grain_rows(self, rows: dict, revision: int, pending_dt: float | None = None) -> None:
        """Put back :meth:`grain_rows` in the grains' new order (of ``revision``);
        ``pending_dt`` [s]: the pending prediction's step, when it is not this object's own."""
        if not rows:
            self.revision = None
            return
        dt = self.pending[0] if pending_dt is None and self.pending is not None else pending_dt
        self.modes.amplitudes = np.array(rows["amplitudes"], copy=True)
        self.overlap, self.beta = np.array(rows["overlap"], copy=True), np.array(rows["beta"], copy=True)
        self._put_grid(rows)
        self.drag = rows.get("drag")
        names = ("pending_R", "pending_W", "pending_beta", "pending_force")
        self.pending = (dt, *(rows[k] for k in names)) if "pending_R" in rows and dt is not None else None
        self.revision = revision

    def state_dict(self) -> dict:
        """The modes and what links the steps (plain data)."""
        return {"amplitudes": self.modes.amplitudes.copy(), "pending": self.pending, "drag": self.drag,
                "overlap": self.overlap.copy(), "beta": self.beta.copy(), "grid": self.grid.copy(),
                "grid_k": self.grid_k.copy(), "removed": self.removed.copy()}  # fmt: skip

    def _put_grid(self, state: dict) -> None:
        """The grid modes of a state (zero for the grains of one without them)."""
        n = self.modes.amplitudes.shape[0]
        self.grid = np.array(state.get("grid", np.zeros((n, N_MU, self.dim), dtype=np.complex128)), copy=True)
        self.grid_k = np.array(state.get("grid_k", np.zeros(n)), dtype=float, copy=True)
        self.removed = np.array(state.get("removed", np.zeros((n, self.dim))), dtype=float, copy=True)

    def load_state_dict(self, state: dict | None, revision: int) -> None:
        """Put back a :meth:`state_dict` of grains of ``revision``; None (a
        checkpoint without it): the modes start afresh."""
        if state is None:
            self.revision = None
            return
        self.modes.amplitudes = np.array(state["amplitudes"], copy=True)
        self.pending, self.drag = state["pending"], state["drag"]
        self.overlap = np.array(state["overlap"], copy=True)
        self.beta = np.array(state["beta"], copy=True)
        self._put_grid(state)
        self.revision = revision
