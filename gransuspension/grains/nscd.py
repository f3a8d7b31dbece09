"""Nonsmooth Contact Dynamics: the contact impulses of one time step.

The kernels solve, for every potential contact of a step of length ``h``,
the perfectly inelastic Signorini-Coulomb problem of Sect. 2.1 (Eq. 1-5, 10-14)
with the queue Gauss-Seidel of Sect. 2.1.5:

* one contact (Algorithm 1): the relative velocity of the contact points is
  computed, the contact's own previous impulse is removed (the free velocity),
  the normal impulse is ``P_N = max(0, (U_N - d/h) / W_NN)`` (``U_N`` the
  approach velocity, ``d`` the gap at the start of the step: the gap at the end
  of the step is then >= 0 to first order) and the tangential impulse is the
  sticking one clipped to the Coulomb cone, ``|P_T| <= mu P_N``; the change is
  applied to both grains (translation and, with friction, rotation).
  ``W_NN = 1/m_a + 1/m_b`` and ``W_TT = W_NN + r_a^2/I_a + r_b^2/I_b`` are the
  Delassus terms of Eq. 11-12 (``1/m = 0`` for boundaries and fixed grains);
  with equal inertia factors this is Algorithm 1's redistribution
  ``c_i = m_j/(m_i+m_j)`` and the factor ``(a+1)/a``.
* all contacts: a FIFO work queue holds every contact at first; when the
  correction of a solved contact changed by more than the tolerance
  (Eq. 15: ``|dP_N| W_NN h > zeta`` or ``|dP_T| W_TT h > zeta``), the contacts
  sharing one of its (finite-mass) grains are queued again if they are not in
  it. The queue empties at convergence; ``max_solves`` bounds the work.

Impulses are stored per contact: ``pn`` [N s] (scalar, >= 0, pushes ``a``
away from its partner along ``-n``) and ``pt`` (dim,) [N s], the tangential
impulse on the partner (on ``a`` it is ``-pt``). In 2D they are per metre of
depth.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from gransuspension.grains.boundaries import KIND_GRAIN

__all__ = ["contact_adjacency", "apply_impulses", "solve_contacts_2d", "solve_contacts_3d"]


@nb.njit(cache=True)
def contact_adjacency(n_grains, ca, cb, kind, invm):
    """CSR lists of the contacts of each grain of finite mass (the contacts
    whose solution changes when that grain's velocity changes)."""
    m = ca.shape[0]
    start = np.zeros(n_grains + 1, dtype=np.int64)
    for k in range(m):
        if invm[ca[k]] > 0:
            start[ca[k] + 1] += 1
        if kind[k] == KIND_GRAIN and invm[cb[k]] > 0:
            start[cb[k] + 1] += 1
    for i in range(n_grains):
        start[i + 1] += start[i]
    fill = start[:-1].copy()
    lst = np.empty(start[n_grains], dtype=np.int64)
    for k in range(m):
        if invm[ca[k]] > 0:
            lst[fill[ca[k]]] = k
            fill[ca[k]] += 1
        if kind[k] == KIND_GRAIN and invm[cb[k]] > 0:
            lst[fill[cb[k]]] = k
            fill[cb[k]] += 1
    return start, lst


@nb.njit(cache=True)
def apply_impulses(u, omega, invm, invI, r, ca, cb, kind, cn, pn, pt, rotations):
    """Add the velocity changes of the impulses ``pn``, ``pt`` (warm start).
    ``omega`` is (N, 1) in 2D (a view of the scalar angular velocities)."""
    m, dim = cn.shape
    for k in range(m):
        if pn[k] == 0.0:
            continue
        a = ca[k]
        b = cb[k]
        grain = kind[k] == KIND_GRAIN
        for d in range(dim):
            j = pn[k] * cn[k, d] + pt[k, d]
            u[a, d] -= invm[a] * j
            if grain:
                u[b, d] += invm[b] * j
        if rotations:
            if dim == 2:
                c = cn[k, 0] * pt[k, 1] - cn[k, 1] * pt[k, 0]
                omega[a, 0] -= invI[a] * r[a] * c
                if grain:
                    omega[b, 0] -= invI[b] * r[b] * c
            else:
                cx = cn[k, 1] * pt[k, 2] - cn[k, 2] * pt[k, 1]
                cy = cn[k, 2] * pt[k, 0] - cn[k, 0] * pt[k, 2]
                cz = cn[k, 0] * pt[k, 1] - cn[k, 1] * pt[k, 0]
                omega[a, 0] -= invI[a] * r[a] * cx
                omega[a, 1] -= invI[a] * r[a] * cy
                omega[a, 2] -= invI[a] * r[a] * cz
                if grain:
                    omega[b, 0] -= invI[b] * r[b] * cx
                    omega[b, 1] -= invI[b] * r[b] * cy
                    omega[b, 2] -= invI[b] * r[b] * cz


@nb.njit(cache=True, inline="always")
def _requeue(k, a, b, grain, invm, adj_start, adj, queue, inq, tail, count, m):
    for side in range(2):
        g = a if side == 0 else b
        if side == 1 and not grain:
            break
        if invm[g] == 0.0:
            continue
        for s in range(adj_start[g], adj_start[g + 1]):
            j = adj[s]
            if j != k and not inq[j]:
                inq[j] = True
                queue[tail] = j
                tail += 1
                if tail == m:
                    tail = 0
                count += 1
    return tail, count


@nb.njit(cache=True)
def solve_contacts_2d(u, omega, invm, invI, r, ca, cb, kind, cn, cd, cmu, cvb, pn, pt, h, zeta, max_solves, rotations):
    """Queue Gauss-Seidel for disks (``omega`` as an (N, 1) view). Updates ``u``, ``omega``, ``pn``, ``pt``
    in place; returns (number of contact solves, converged)."""
    m = ca.shape[0]
    if m == 0:
        return 0, True
    adj_start, adj = contact_adjacency(u.shape[0], ca, cb, kind, invm)
    queue = np.arange(m)
    inq = np.ones(m, dtype=np.bool_)
    head = 0
    tail = 0
    count = m
    solves = 0
    while count > 0:
        if solves >= max_solves:
            return solves, False
        k = queue[head]
        head += 1
        if head == m:
            head = 0
        count -= 1
        inq[k] = False
        solves += 1
        a = ca[k]
        b = cb[k]
        grain = kind[k] == KIND_GRAIN
        nx = cn[k, 0]
        ny = cn[k, 1]
        ima = invm[a]
        ra = r[a]
        if grain:
            imb = invm[b]
            rb = r[b]
            iib = invI[b]
            vbx = u[b, 0]
            vby = u[b, 1]
            wb = omega[b, 0]
        else:
            imb = 0.0
            rb = 0.0
            iib = 0.0
            vbx = cvb[k, 0]
            vby = cvb[k, 1]
            wb = 0.0
        wn = ima + imb
        if wn == 0.0:
            continue
        # relative velocity of the contact points, a minus partner (t = (-ny, nx))
        wa = omega[a, 0]
        sx = u[a, 0] - vbx - (wa * ra + wb * rb) * ny
        sy = u[a, 1] - vby + (wa * ra + wb * rb) * nx
        un = sx * nx + sy * ny  # approach velocity
        p_old = pn[k]
        p_new = (un + wn * p_old - cd[k] / h) / wn
        if p_new < 0.0:
            p_new = 0.0
        dpn = p_new - p_old
        mu = cmu[k]
        dpt = 0.0
        wt = wn
        t_old = 0.0
        t_new = 0.0
        if mu > 0.0:
            if rotations:
                wt = wn + ra * ra * invI[a] + rb * rb * iib
            t_old = -pt[k, 0] * ny + pt[k, 1] * nx
            st = -sx * ny + sy * nx
            t_new = (st + wt * t_old) / wt
            lim = mu * p_new
            if t_new > lim:
                t_new = lim
            elif t_new < -lim:
                t_new = -lim
            dpt = t_new - t_old
        if dpn != 0.0 or dpt != 0.0:
            jx = dpn * nx - dpt * ny
            jy = dpn * ny + dpt * nx
            u[a, 0] -= ima * jx
            u[a, 1] -= ima * jy
            if rotations:
                omega[a, 0] -= invI[a] * ra * dpt
            if grain:
                u[b, 0] += imb * jx
                u[b, 1] += imb * jy
                if rotations:
                    omega[b, 0] -= iib * rb * dpt
            pn[k] = p_new
            pt[k, 0] = -t_new * ny
            pt[k, 1] = t_new * nx
        if abs(dpn) * wn * h > zeta or abs(dpt) * wt * h > zeta:
            tail, count = _requeue(k, a, b, grain, invm, adj_start, adj, queue, inq, (head + count) % m, count, m)
    return solves, True


@nb.njit(cache=True)
def solve_contacts_3d(u, omega, invm, invI, r, ca, cb, kind, cn, cd, cmu, cvb, pn, pt, h, zeta, max_solves, rotations):
    """Queue Gauss-Seidel for spheres. Updates ``u``, ``omega``, ``pn``, ``pt``
    in place; returns (number of contact solves, converged)."""
    m = ca.shape[0]
    if m == 0:
        return 0, True
    adj_start, adj = contact_adjacency(u.shape[0], ca, cb, kind, invm)
    queue = np.arange(m)
    inq = np.ones(m, dtype=np.bool_)
    head = 0
    count = m
    solves = 0
    while count > 0:
        if solves >= max_solves:
            return solves, False
        k = queue[head]
        head += 1
        if head == m:
            head = 0
        count -= 1
        inq[k] = False
        solves += 1
        a = ca[k]
        b = cb[k]
        grain = kind[k] == KIND_GRAIN
        nx = cn[k, 0]
        ny = cn[k, 1]
        nz = cn[k, 2]
        ima = invm[a]
        ra = r[a]
        if grain:
            imb = invm[b]
            rb = r[b]
            iib = invI[b]
            vbx = u[b, 0]
            vby = u[b, 1]
            vbz = u[b, 2]
            wbx = omega[b, 0]
            wby = omega[b, 1]
            wbz = omega[b, 2]
        else:
            imb = 0.0
            rb = 0.0
            iib = 0.0
            vbx = cvb[k, 0]
            vby = cvb[k, 1]
            vbz = cvb[k, 2]
            wbx = 0.0
            wby = 0.0
            wbz = 0.0
        wn = ima + imb
        if wn == 0.0:
            continue
        # contact point velocities: u_a + w_a x (r_a n) and u_b - w_b x (r_b n)
        ox = omega[a, 0] * ra + wbx * rb
        oy = omega[a, 1] * ra + wby * rb
        oz = omega[a, 2] * ra + wbz * rb
        sx = u[a, 0] - vbx + (oy * nz - oz * ny)
        sy = u[a, 1] - vby + (oz * nx - ox * nz)
        sz = u[a, 2] - vbz + (ox * ny - oy * nx)
        un = sx * nx + sy * ny + sz * nz
        p_old = pn[k]
        p_new = (un + wn * p_old - cd[k] / h) / wn
        if p_new < 0.0:
            p_new = 0.0
        dpn = p_new - p_old
        mu = cmu[k]
        dtx = 0.0
        dty = 0.0
        dtz = 0.0
        dpt = 0.0
        wt = wn
        if mu > 0.0:
            if rotations:
                wt = wn + ra * ra * invI[a] + rb * rb * iib
            # free slip = current slip + W_TT * own old impulse
            tx = sx - un * nx + wt * pt[k, 0]
            ty = sy - un * ny + wt * pt[k, 1]
            tz = sz - un * nz + wt * pt[k, 2]
            tx /= wt
            ty /= wt
            tz /= wt
            norm = np.sqrt(tx * tx + ty * ty + tz * tz)
            lim = mu * p_new
            if norm > lim:
                f = lim / norm
                tx *= f
                ty *= f
                tz *= f
            dtx = tx - pt[k, 0]
            dty = ty - pt[k, 1]
            dtz = tz - pt[k, 2]
            dpt = np.sqrt(dtx * dtx + dty * dty + dtz * dtz)
        if dpn != 0.0 or dpt != 0.0:
            jx = dpn * nx + dtx
            jy = dpn * ny + dty
            jz = dpn * nz + dtz
            u[a, 0] -= ima * jx
            u[a, 1] -= ima * jy
            u[a, 2] -= ima * jz
            if grain:
                u[b, 0] += imb * jx
                u[b, 1] += imb * jy
                u[b, 2] += imb * jz
            if rotations and dpt != 0.0:
                cx = ny * dtz - nz * dty
                cy = nz * dtx - nx * dtz
                cz = nx * dty - ny * dtx
                fa = invI[a] * ra
                omega[a, 0] -= fa * cx
                omega[a, 1] -= fa * cy
                omega[a, 2] -= fa * cz
                if grain:
                    fb = iib * rb
                    omega[b, 0] -= fb * cx
                    omega[b, 1] -= fb * cy
                    omega[b, 2] -= fb * cz
            pn[k] = p_new
            pt[k, 0] += dtx
            pt[k, 1] += dty
            pt[k, 2] += dtz
        if abs(dpn) * wn * h > zeta or dpt * wt * h > zeta:
            tail, count = _requeue(k, a, b, grain, invm, adj_start, adj, queue, inq, (head + count) % m, count, m)
    return solves, True
