"""The force on a body and point values from P1 nodal fields: one post-processing
for both codes (numpy only: runs in .venv and in .venv-migflow).

The force of the fluid on the body S is the volume integral of John & Matthies
(Int. J. Numer. Meth. Fluids 37, 2001), exact for the discrete solution's weak
residual:

.. math::

    F_i = -\\int_\\Omega \\rho\\frac{v - v_{old}}{\\Delta t}\\cdot\\psi_i
          + \\rho\\,(\\nabla v\\,v)\\cdot\\psi_i + 2\\eta\\,d(v):\\nabla\\psi_i
          - p\\,\\nabla\\cdot\\psi_i \\;[N\\ (2D: N/m)]

with :math:`\\psi_i` the P1 field equal to :math:`e_i` at the nodes of S and 0
elsewhere; every product of P1 fields is integrated exactly (P1 mass matrix).
SI units.
"""

from __future__ import annotations

import numpy as np


class P1Mesh:
    """A simplex mesh with P1 nodal fields: points (N, gdim) [m], cells (M, gdim+1)."""

    def __init__(self, points: np.ndarray, cells: np.ndarray):
        self.x = np.asarray(points, float)
        self.cells = np.asarray(cells, np.int64)
        self.gdim = d = self.x.shape[1]
        xc = self.x[self.cells]  # (M, d+1, d)
        J = np.transpose(xc[:, 1:] - xc[:, :1], (0, 2, 1))  # (M, d, d): columns edges
        self.volume = np.abs(np.linalg.det(J)) / (1 if d == 1 else (2 if d == 2 else 6))
        Jinv = np.linalg.inv(J)  # grad lambda_k for k >= 1: rows of Jinv
        g = np.empty((len(self.cells), d + 1, d))
        g[:, 1:] = Jinv
        g[:, 0] = -Jinv.sum(axis=1)
        self.grad = g  # (M, d+1, d) gradients of the barycentric coordinates [1/m]
        n = d + 1
        self.mass = (np.ones((n, n)) + np.eye(n)) / (n * (n + 1))  # int lambda_k lambda_l / |K|

    def locate(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(cell index, barycentric coordinates (P, d+1)) of each point (inside the mesh)."""
        pts = np.atleast_2d(np.asarray(points, float))[:, : self.gdim]
        cells, bary = [], []
        x0 = self.x[self.cells[:, 0]]
        for p in pts:
            lam = np.einsum("mij,mj->mi", self.grad[:, 1:], p - x0)
            lam = np.column_stack([1.0 - lam.sum(axis=1), lam])
            c = int(np.argmax(lam.min(axis=1)))
            cells.append(c)
            bary.append(lam[c])
        return np.array(cells), np.array(bary)

    def evaluate(self, field: np.ndarray, located) -> np.ndarray:
        """Values of a nodal field (N,) or (N, k) at points ``located`` by :meth:`locate`."""
        cells, bary = located
        f = np.asarray(field, float)
        return np.einsum("pk,pk...->p...", bary, f[self.cells[cells]])


class BodyForce:
    """The volume-integral force on the body whose nodes are ``body`` (bool mask or
    indices) of ``mesh`` (a :class:`P1Mesh`), for density ``rho`` [kg/m^3] and
    viscosity ``eta`` [Pa s]."""

    def __init__(self, mesh: P1Mesh, body, rho: float, eta: float):
        self.mesh = mesh
        mask = np.zeros(len(mesh.x))
        mask[np.asarray(body)] = 1.0
        # the cells touching the body, and per cell grad(sum of the body's hats)
        m = mask[mesh.cells]
        self.active = np.nonzero(m.sum(axis=1) > 0)[0]
        self.m = m[self.active]  # (A, d+1)
        self.g = np.einsum("ak,akj->aj", self.m, mesh.grad[self.active])  # (A, d)
        self.rho, self.eta = float(rho), float(eta)

    def __call__(
        self,
        v: np.ndarray,
        p: np.ndarray,
        v_old: np.ndarray | None = None,
        dt: float | None = None,
        rate: np.ndarray | None = None,
    ):
        """Force [N] (2D: per unit depth [N/m]) from nodal velocity v (N, d) [m/s] and
        pressure p (N,) [Pa]; with ``v_old`` and ``dt`` [s] the inertia term of an
        implicit Euler step, (v - v_old)/dt, or with ``rate`` (N, d) [m/s^2] that of
        the scheme's own discrete time derivative (BDF2's)."""
        me, a = self.mesh, self.active
        cells = me.cells[a]
        vol = me.volume[a]
        vc = np.asarray(v, float)[cells][..., : me.gdim]  # (A, d+1, d)
        grad_v = np.einsum("aki,akj->aij", vc, me.grad[a])  # (A, d, d): d v_i / d x_j
        sym = 0.5 * (grad_v + np.transpose(grad_v, (0, 2, 1)))
        pbar = np.asarray(p, float).reshape(-1)[cells].mean(axis=1)
        visc = 2.0 * self.eta * np.einsum("aij,aj->ai", sym, self.g)
        pres = pbar[:, None] * self.g
        # nodal (grad v) v per cell (linear in the cell), times the body's hats: mass matrix
        conv = np.einsum("aij,akj->aki", grad_v, vc)  # (A, d+1, d)
        inertia = self.rho * conv
        if rate is not None:
            inertia = inertia + self.rho * np.asarray(rate, float)[cells][..., : me.gdim]
        elif v_old is not None:
            inertia = inertia + self.rho * (vc - np.asarray(v_old, float)[cells][..., : me.gdim]) / dt
        mass_term = np.einsum("kl,akd,al->ad", me.mass, inertia, self.m)
        density = (visc - pres) + mass_term
        return -np.einsum("a,ad->d", vol, density)


def match_nodes(x_from: np.ndarray, x_to: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """Index ``i`` such that ``x_from[i]`` is ``x_to`` (same point sets, any order);
    ValueError when they differ by more than ``tol`` [m]."""
    a, b = np.asarray(x_from, float), np.asarray(x_to, float)
    d = min(a.shape[1], b.shape[1])
    a, b = a[:, :d], b[:, :d]
    ia = np.lexsort(np.round(a / tol).T[::-1])
    ib = np.lexsort(np.round(b / tol).T[::-1])
    out = np.empty(len(b), np.int64)
    out[ib] = ia
    if len(a) != len(b) or np.max(np.abs(a[out] - b)) > 10 * tol:
        raise ValueError("match_nodes: the two meshes' nodes differ")
    return out
