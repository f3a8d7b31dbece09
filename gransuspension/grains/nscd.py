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
  it. When the queue is empty, one sweep over all contacts verifies Eq. 15
  for every one of them (the queue alone lets a contact's neighbours change
  it by many sub-threshold amounts: measured, residual overlaps of 1 to 6
  zeta); any contact off the tolerance restarts the queue. Converged means
  that a whole sweep changed no contact by more than zeta, so the
  linearised gap at the end of the step is within zeta of zero.
  ``max_solves`` bounds the work.

Layout, for speed: the solver packs each contact into one row of a float
array (normal, d/h, mu, 1/W, thresholds, impulses, partner velocity, lever
arms, inverse masses: one or two cache lines) and each grain's velocity and
spin into one row of ``V`` ((N, 3) in 2D, (N, 6) in 3D), so that a contact
solve touches three rows instead of a dozen arrays. Measured on a 16k-grain
2D packing this halved the cost of a solve against one array per quantity.

Impulses: ``pn`` [N s] (scalar, >= 0, pushes ``a`` away from its partner
along ``-n``) and ``pt`` [N s], the tangential impulse on the partner (on
``a`` it is ``-pt``); in 2D the tangential impulse is a scalar along
``t = (-n_y, n_x)``. In 2D they are per metre of depth.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from gransuspension.grains.boundaries import KIND_GRAIN

__all__ = ["pack_contacts", "unpack_contacts", "apply_impulses", "solve_contacts", "NCOL"]

# column layout of a packed contact row
NX = 0  # normal: 2 or 3 columns, then
# (offsets below are relative to dim)
#   dim+0 d/h, dim+1 mu, dim+2 1/W_NN, dim+3 1/W_TT, dim+4 thr_N, dim+5 thr_T,
#   dim+6 P_N, dim+7.. P_T (1 column in 2D, 3 in 3D), then partner velocity (dim),
#   then r_a, r_b, r_a/I_a, r_b/I_b, 1/m_a, 1/m_b
NCOL = {2: 2 + 6 + 1 + 1 + 2 + 6, 3: 3 + 6 + 1 + 3 + 3 + 6}


@nb.njit(cache=True, error_model="numpy")
def pack_contacts(a, code, kind, normal, gap, mu, vb, pn, pt, invm, invI, r, h, zeta, rotations):
    """Rows of contact data for the solve kernels.

    ``pt`` is (M, dim) (the 2D tangential impulse is stored as a vector,
    projected here on ``t``). Returns ``(C, ends)``: C (M, NCOL) floats, ends
    (M, 2) grain indices (-1: boundary). The grain rows ``V`` the kernels
    update are ``[u | omega]``, built by the caller.
    """
    m, dim = normal.shape
    nt = 1 if dim == 2 else 3
    ncol = dim + 6 + 1 + nt + dim + 6
    C = np.zeros((m, ncol))
    ends = np.empty((m, 2), dtype=np.int64)
    o = dim
    ov = dim + 7 + nt
    for k in range(m):
        ia = a[k]
        grain = kind[k] == KIND_GRAIN
        ib = code[k] if grain else -1
        ends[k, 0] = ia
        ends[k, 1] = ib
        for d in range(dim):
            C[k, d] = normal[k, d]
        ima = invm[ia]
        imb = invm[ib] if grain else 0.0
        ra = r[ia]
        rb = r[ib] if grain else 0.0
        fa = invI[ia] * ra if rotations else 0.0
        fb = (invI[ib] * rb if grain else 0.0) if rotations else 0.0
        wn = ima + imb
        wt = wn + ra * fa + rb * fb
        C[k, o + 0] = gap[k] / h
        C[k, o + 1] = mu[k]
        if wn > 0.0:
            C[k, o + 2] = 1.0 / wn
            C[k, o + 3] = 1.0 / wt
            C[k, o + 4] = zeta / (wn * h)
            C[k, o + 5] = zeta / (wt * h)
        C[k, o + 6] = pn[k]
        if dim == 2:
            C[k, o + 7] = -pt[k, 0] * normal[k, 1] + pt[k, 1] * normal[k, 0]
        else:
            for d in range(3):
                C[k, o + 7 + d] = pt[k, d]
        if not grain:
            for d in range(dim):
                C[k, ov + d] = vb[k, d]
        C[k, ov + dim + 0] = ra
        C[k, ov + dim + 1] = rb
        C[k, ov + dim + 2] = fa
        C[k, ov + dim + 3] = fb
        C[k, ov + dim + 4] = ima
        C[k, ov + dim + 5] = imb
    return C, ends


@nb.njit(cache=True, error_model="numpy")
def unpack_contacts(C, pn, pt):
    """Impulses back from the packed rows (inverse of pack)."""
    m, dim = pt.shape
    o = dim
    for k in range(m):
        pn[k] = C[k, o + 6]
        if dim == 2:
            t = C[k, o + 7]
            pt[k, 0] = -t * C[k, 1]
            pt[k, 1] = t * C[k, 0]
        else:
            for d in range(3):
                pt[k, d] = C[k, o + 7 + d]


@nb.njit(cache=True, inline="always", error_model="numpy")
def _apply(C, ends, V, k, dpn, dt0, dt1, dt2, dim):
    """Add the impulse change (normal dpn, tangential dt*) of contact k to
    the velocities of its grains."""
    a = ends[k, 0]
    b = ends[k, 1]
    nt = 1 if dim == 2 else 3
    ov = dim + 7 + nt
    fa = C[k, ov + dim + 2]
    fb = C[k, ov + dim + 3]
    ima = C[k, ov + dim + 4]
    imb = C[k, ov + dim + 5]
    if dim == 2:
        nx = C[k, 0]
        ny = C[k, 1]
        jx = dpn * nx - dt0 * ny
        jy = dpn * ny + dt0 * nx
        V[a, 0] -= ima * jx
        V[a, 1] -= ima * jy
        V[a, 2] -= fa * dt0
        if b >= 0:
            V[b, 0] += imb * jx
            V[b, 1] += imb * jy
            V[b, 2] -= fb * dt0
    else:
        nx = C[k, 0]
        ny = C[k, 1]
        nz = C[k, 2]
        V[a, 0] -= ima * (dpn * nx + dt0)
        V[a, 1] -= ima * (dpn * ny + dt1)
        V[a, 2] -= ima * (dpn * nz + dt2)
        cx = ny * dt2 - nz * dt1
        cy = nz * dt0 - nx * dt2
        cz = nx * dt1 - ny * dt0
        V[a, 3] -= fa * cx
        V[a, 4] -= fa * cy
        V[a, 5] -= fa * cz
        if b >= 0:
            V[b, 0] += imb * (dpn * nx + dt0)
            V[b, 1] += imb * (dpn * ny + dt1)
            V[b, 2] += imb * (dpn * nz + dt2)
            V[b, 3] -= fb * cx
            V[b, 4] -= fb * cy
            V[b, 5] -= fb * cz


@nb.njit(cache=True, error_model="numpy")
def apply_impulses(C, ends, V):
    """Add the velocity changes of the packed impulses (the warm start)."""
    m = C.shape[0]
    dim = 2 if V.shape[1] == 3 else 3
    o = dim
    for k in range(m):
        if C[k, o + 6] == 0.0:
            continue
        if dim == 2:
            _apply(C, ends, V, k, C[k, o + 6], C[k, o + 7], 0.0, 0.0, 2)
        else:
            _apply(C, ends, V, k, C[k, o + 6], C[k, o + 7], C[k, o + 8], C[k, o + 9], 3)


@nb.njit(cache=True, error_model="numpy")
def contact_adjacency(n_grains, ends, C):
    """CSR lists of the contacts of each grain of finite mass (the contacts
    whose solution changes when that grain's velocity changes)."""
    m = ends.shape[0]
    dim = 2 if C.shape[1] == 18 else 3  # NCOL[2]
    nt = 1 if dim == 2 else 3
    oi = dim + 7 + nt + dim + 4
    start = np.zeros(n_grains + 1, dtype=np.int64)
    for k in range(m):
        if C[k, oi] > 0:
            start[ends[k, 0] + 1] += 1
        if ends[k, 1] >= 0 and C[k, oi + 1] > 0:
            start[ends[k, 1] + 1] += 1
    for i in range(n_grains):
        start[i + 1] += start[i]
    fill = start[:-1].copy()
    lst = np.empty(start[n_grains], dtype=np.int64)
    for k in range(m):
        if C[k, oi] > 0:
            lst[fill[ends[k, 0]]] = k
            fill[ends[k, 0]] += 1
        if ends[k, 1] >= 0 and C[k, oi + 1] > 0:
            lst[fill[ends[k, 1]]] = k
            fill[ends[k, 1]] += 1
    return start, lst


@nb.njit(cache=True, error_model="numpy")
def solve_contacts(C, ends, V, max_solves, verify=True):
    """Queue Gauss-Seidel over packed contacts (see the module docstring).

    Updates ``C`` (impulses) and ``V`` (velocities) in place; returns
    (number of single-contact solves, converged).
    """
    m = C.shape[0]
    if m == 0:
        return 0, True
    dim = 2 if V.shape[1] == 3 else 3
    nt = 1 if dim == 2 else 3
    o = dim
    ov = dim + 7 + nt
    adj_start, adj = contact_adjacency(V.shape[0], ends, C)
    queue = np.arange(m)
    inq = np.ones(m, dtype=np.bool_)
    head = 0
    count = m
    solves = 0
    violated = False  # did the current verification sweep find a contact off Eq. 15?
    verifying = m  # contacts left in the first sweep (the first one verifies nothing)
    while True:
        if count == 0:
            if not verify or (not violated and verifying == 0):
                break
            # the queue is empty: one more sweep over every contact verifies
            # that none would change by more than the tolerance (the queue
            # alone leaves the sum of sub-threshold changes of neighbours)
            for j in range(m):
                queue[j] = j
                inq[j] = True
            head = 0
            count = m
            verifying = m
            violated = False
        if solves >= max_solves:
            return solves, False
        if verifying > 0:
            verifying -= 1
        k = queue[head]
        head += 1
        if head == m:
            head = 0
        count -= 1
        inq[k] = False
        solves += 1
        iwn = C[k, o + 2]
        if iwn == 0.0:
            continue
        a = ends[k, 0]
        b = ends[k, 1]
        ra = C[k, ov + dim + 0]
        rb = C[k, ov + dim + 1]
        mu = C[k, o + 1]
        p_old = C[k, o + 6]
        if dim == 2:
            nx = C[k, 0]
            ny = C[k, 1]
            if b >= 0:
                vbx = V[b, 0]
                vby = V[b, 1]
                wb = V[b, 2]
            else:
                vbx = C[k, ov]
                vby = C[k, ov + 1]
                wb = 0.0
            w = V[a, 2] * ra + wb * rb
            sx = V[a, 0] - vbx - w * ny
            sy = V[a, 1] - vby + w * nx
            p_new = (sx * nx + sy * ny - C[k, o]) * iwn + p_old
            if p_new < 0.0:
                p_new = 0.0
            dpn = p_new - p_old
            dt0 = 0.0
            if mu > 0.0:
                t_old = C[k, o + 7]
                t_new = (sy * nx - sx * ny) * C[k, o + 3] + t_old
                lim = mu * p_new
                if t_new > lim:
                    t_new = lim
                elif t_new < -lim:
                    t_new = -lim
                dt0 = t_new - t_old
                C[k, o + 7] = t_new
            dt1 = 0.0
            dt2 = 0.0
            dtn = abs(dt0)
        else:
            nx = C[k, 0]
            ny = C[k, 1]
            nz = C[k, 2]
            if b >= 0:
                vbx = V[b, 0]
                vby = V[b, 1]
                vbz = V[b, 2]
                ox = V[a, 3] * ra + V[b, 3] * rb
                oy = V[a, 4] * ra + V[b, 4] * rb
                oz = V[a, 5] * ra + V[b, 5] * rb
            else:
                vbx = C[k, ov]
                vby = C[k, ov + 1]
                vbz = C[k, ov + 2]
                ox = V[a, 3] * ra
                oy = V[a, 4] * ra
                oz = V[a, 5] * ra
            # relative velocity of the contact points: u_a - u_b + (w_a r_a + w_b r_b) x n
            sx = V[a, 0] - vbx + (oy * nz - oz * ny)
            sy = V[a, 1] - vby + (oz * nx - ox * nz)
            sz = V[a, 2] - vbz + (ox * ny - oy * nx)
            un = sx * nx + sy * ny + sz * nz
            p_new = (un - C[k, o]) * iwn + p_old
            if p_new < 0.0:
                p_new = 0.0
            dpn = p_new - p_old
            dt0 = 0.0
            dt1 = 0.0
            dt2 = 0.0
            dtn = 0.0
            if mu > 0.0:
                iwt = C[k, o + 3]
                t0 = C[k, o + 7]
                t1 = C[k, o + 8]
                t2 = C[k, o + 9]
                tx = (sx - un * nx) * iwt + t0
                ty = (sy - un * ny) * iwt + t1
                tz = (sz - un * nz) * iwt + t2
                norm2 = tx * tx + ty * ty + tz * tz
                lim = mu * p_new
                if norm2 > lim * lim:
                    f = lim / np.sqrt(norm2)
                    tx *= f
                    ty *= f
                    tz *= f
                dt0 = tx - t0
                dt1 = ty - t1
                dt2 = tz - t2
                C[k, o + 7] = tx
                C[k, o + 8] = ty
                C[k, o + 9] = tz
                dtn = np.sqrt(dt0 * dt0 + dt1 * dt1 + dt2 * dt2)
        C[k, o + 6] = p_new
        if dpn != 0.0 or dtn != 0.0:
            _apply(C, ends, V, k, dpn, dt0, dt1, dt2, dim)
        if abs(dpn) > C[k, o + 4] or dtn > C[k, o + 5]:
            violated = True
            # Eq. 15 not met: queue again the contacts of both grains
            for side in range(2):
                g = a if side == 0 else b
                if g < 0:
                    continue
                for s in range(adj_start[g], adj_start[g + 1]):
                    j = adj[s]
                    if j != k and not inq[j]:
                        inq[j] = True
                        tail = head + count
                        if tail >= m:
                            tail -= m
                        queue[tail] = j
                        count += 1
    return solves, True
