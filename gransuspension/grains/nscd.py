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
array (2D: normal, d/h, mu, 1/W_NN, 1/W_TT, impulses: 8 floats, one cache
line; 3D: 11 floats) and each grain into one row of ``G``: velocity, spin times radius (the
surface velocity it gives), 1/m and r^2/I (2D: 8 floats with padding, 3D: 8:
one cache line each). A boundary contact's
partner is a row of ``G`` too, one per boundary group, with the group's
velocity and 1/m = r = 0, so that every contact reads the same two rows and
adds to both (zero to the boundary's). Indices are int32. Per-grain
quantities live in the grain rows only: the contact rows stay small, and a
solve touches three cache lines in 2D.

The queue, when saturated: the first pass is one sweep over all contacts in
order; after a sweep that found at most ``QUEUE_BELOW`` of the contacts off
the tolerance the FIFO queue takes over (the contacts of their grains), and
while more than ``SWEEP_ABOVE`` of the contacts are queued the kernel sweeps
all of them in order instead, so that in a dense packing far from converged
it does not pay the re-queuing of every neighbour of every solved contact.
A sweep solves a superset of what the queue holds, and convergence is the
same test: a whole sweep that changes no contact by more than zeta.
Measured on the 16k-grain benchmark packings at zeta = 1e-4 r (2000 solves
per contact): 2D 72 -> 19 ns per solve, 3D 47 -> 33 ns, with the small rows,
the sweeps and the solve written once in the kernel's loop (a helper taking
arrays, even inlined, costs atomic reference counts per call: 31 -> 19 ns
in 2D).

Dense flow: in a flowing packing the queue needs 150-700 sweeps per step
(measured on states captured in the flowing channel, benchmarks/flow_states.py):
a correction spreads like a diffusion through the hyperstatic network, and
every sweep changes the status of a few contacts. The default solver,
:func:`solve_contacts_anderson`, runs plain sweeps (the same solve, in
order) and combines the last few sweep images by Anderson's method, over a
working set (the contacts that carry an impulse or are within a margin of
closing: half the contacts of a flowing packing are open and stay open, and
cost a sweep 31 ns each against a closed one's 39); it stops on the same
test, a whole plain sweep over every contact with no contact changed by more
than zeta. Tried on the same states and left (2D channel, median sweeps: queue
250, plain sweeps 170-770): sweeps ordered along gravity (top-down, and
symmetric): 295; over-relaxation 1.3-1.7: 570-690 (worse); a coarse
correction by piecewise-constant stress per aggregate of 4-16 diameters
(Galerkin, then projected): no gain (that space holds 0.1 % of the error's
energy); an extrapolated warm start: 7-30 % more. On the 3D states (queue
190-404 sweeps, Anderson 52-128): Anderson's depth 2-8 and its restarts
change nothing (the few status changes of each sweep limit it, not the
history); a mixing factor of 1.5 saves 6 %, 0.4-0.8 costs 6-40 %; handing
over to the queue once few contacts are off costs 2-3 times more.

What limits the sweeps there (3D states, plain sweeps traced one by one):
after 50 sweeps about 1k contacts are off the tolerance and their largest
change falls by only 0.5 % per sweep; each of them changes by 1-6 zeta per
sweep while the grains' velocities change 40 times less (a contact's
correction is undone by its neighbours': impulses shuffled around
self-equilibrated loops of the hyperstatic network, over ~900 contacts,
90 % of the change in ~3k of 33k). They sit in one region of the flow; the
Anderson solver can go over to the contacts within two grain hops of those
still off once at most 2 % are (25-40 % fewer solves on the 3D states, none
on the 2D one), but that option is off by default: the contacts outside the
region then miss the sub-tolerance changes that, over the steps of a
settling column, mobilise the wall friction (the Janssen saturation of a 2D
column was lost; :func:`~gransuspension.grains.anderson.solve_contacts_anderson`).
Tried there and left: contact orders along gravity (up,
down), away from the cylinder, random: within 10 % of the given order;
Anderson's residual weighted by the Delassus terms (the norm of Eq. 15):
20-25 % more sweeps; one combination per sweep: 18 % fewer sweeps, 30 %
more time (a combination costs 1.3-1.4 sweeps); the combination's passes
fused into one: slower (the separate loops vectorise); grains and contacts
reordered for locality: the same sweep time (the rows fit in cache); the
combination's velocities combined as the impulses are (a pass over the
grains, the contacts the projection moves added one by one): 0.57 against
0.59 ms over 18.7k contacts (55 % of them slide, on their cone, and are
projected by every combination); a sweep-only loop without the queue's
branches: 7 % faster, not worth a second copy of the solve; contact rows
and grain rows in single precision: the same time (the solve is bound by
its arithmetic and the chain from one contact's update to the next's read,
not by memory).

Global solvers (issue 12; benchmarks/solvers.py, results/solvers.json, the
same Eq. 15 sweep to end): APGD (:mod:`~gransuspension.grains.apgd`)
converges on every captured state, in 1.7-3.6 times Anderson's
sweeps-equivalent on the 3D ones (a W product costs 0.4-0.45 of a sweep, an
APGD step with its projection about one) and 1.4-3.1 times its time
(selectable, ``solver="apgd"``; parallel by construction); NSCG
(:mod:`~gransuspension.grains.nscg`: 4-6k of 33k contacts projected per
step, the conjugacy never builds), MPGP (:mod:`~gransuspension.grains.mpgp`:
some free contact is always about to open, the feasible conjugate step is ~0
and it falls back to projected gradient) and the semismooth Newton
(:mod:`~gransuspension.grains.ssnewton`: the statuses keep changing, the
inner system is singular; it stalls at 1-3 zeta/h) need 775 to over 1000.

Impulses: ``pn`` [N s] (scalar, >= 0, pushes ``a`` away from its partner
along ``-n``) and ``pt`` [N s], the tangential impulse on the partner (on
``a`` it is ``-pt``); in 2D the tangential impulse is a scalar along
``t = (-n_y, n_x)``. In 2D they are per metre of depth.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from gransuspension.grains.boundaries import KIND_GRAIN

__all__ = [
    "grain_rows",
    "pack_contacts",
    "unpack_contacts",
    "apply_impulses",
    "solve_contacts",
    "sweep_contacts",
    "contact_adjacency",
    "NCOL",
    "GCOL",
]

# contact row: normal (dim columns), then, from o = dim:
#   o+0 d/h, o+1 mu, o+2 1/W_NN, o+3 1/W_TT, o+4 P_N, o+5.. P_T (1 column in 2D, 3 in 3D)
NCOL = {2: 8, 3: 11}
# grain row: u (dim), r omega (1 or 3: the spin's velocity at the surface),
# then at gi = dim + (1 or 3): 1/m, r^2/I (one cache line in 2D and 3D)
GCOL = {2: 8, 3: 8}

#: sweep instead of queueing while more than this fraction of the contacts is queued
SWEEP_ABOVE = 0.5
#: back to the queue after a sweep that found at most this fraction of the contacts off the tolerance
#: (per dimension: a queued solve costs about 1.5 times a swept one in 3D; measured on the 16k-grain
#: 3D packing at the 2000-solve cap, 0.1 gave 40 ns per solve and 0.02 32 ns, converging in as few
#: solves on the 1k and 4k ones)
QUEUE_BELOW = {2: 0.1, 3: 0.02}


def _aligned(shape):
    """A zeroed float64 array starting on a 64-byte boundary (a row of 8
    floats is then exactly one cache line)."""
    size = int(np.prod(shape))
    buf = np.zeros(size + 8)
    off = (-buf.ctypes.data % 64) // 8
    return buf[off : off + size].reshape(shape)


def grain_rows(u, omega, invm, invI, r, bvel, rotations):
    """The grain rows ``G`` the kernels update: ``[u | r omega | 1/m, r^2/I]``
    (``r^2/I = 0`` without rotations), then one row per boundary group (its
    velocity; 1/m = 0: the partner of the group's contacts). The spin comes
    back as ``G[:, dim:gi] / r``."""
    n, dim = u.shape
    nw = 1 if dim == 2 else 3
    gi = dim + nw
    G = _aligned((n + len(bvel), GCOL[dim]))
    G[:n, :dim] = u
    G[:n, dim:gi] = omega.reshape(n, nw) * r[:, None]
    G[:n, gi] = invm
    if rotations:
        G[:n, gi + 1] = r * (invI * r)
    if len(bvel):
        G[n:, :dim] = bvel
    return G


def pack_contacts(a, code, kind, group, normal, gap, mu, pn, pt, G, n_grains, h):
    """Rows of contact data for the solve kernels: ``(C, ends)``, C (M, NCOL)
    floats, ends (M, 2) int32 rows of ``G`` (the partner of a boundary
    contact: its group's row ``n_grains + group``). ``pt`` is (M, dim) (the 2D
    tangential impulse is stored as a vector, projected here on ``t``)."""
    m, dim = normal.shape
    C = _aligned((m, NCOL[dim]))
    ends = np.empty((m, 2), dtype=np.int32)
    _pack(a, code, kind, group, normal, gap, mu, pn, pt, G, n_grains, h, C, ends)
    return C, ends


@nb.njit(cache=True, error_model="numpy")
def _pack(a, code, kind, group, normal, gap, mu, pn, pt, G, n_grains, h, C, ends):
    m, dim = normal.shape
    gi = 3 if dim == 2 else 6
    o = dim
    for k in range(m):
        ia = a[k]
        ib = code[k] if kind[k] == KIND_GRAIN else n_grains + group[k]
        ends[k, 0] = ia
        ends[k, 1] = ib
        for d in range(dim):
            C[k, d] = normal[k, d]
        wn = G[ia, gi] + G[ib, gi]
        wt = wn + G[ia, gi + 1] + G[ib, gi + 1]
        C[k, o + 0] = gap[k] / h
        C[k, o + 1] = mu[k]
        if wn > 0.0:
            C[k, o + 2] = 1.0 / wn
            C[k, o + 3] = 1.0 / wt
        C[k, o + 4] = pn[k]
        if dim == 2:
            C[k, o + 5] = -pt[k, 0] * normal[k, 1] + pt[k, 1] * normal[k, 0]
        else:
            for d in range(3):
                C[k, o + 5 + d] = pt[k, d]


@nb.njit(cache=True, error_model="numpy")
def unpack_contacts(C, pn, pt):
    """Impulses back from the packed rows (inverse of pack)."""
    m, dim = pt.shape
    o = dim
    for k in range(m):
        pn[k] = C[k, o + 4]
        if dim == 2:
            t = C[k, o + 5]
            pt[k, 0] = -t * C[k, 1]
            pt[k, 1] = t * C[k, 0]
        else:
            for d in range(3):
                pt[k, d] = C[k, o + 5 + d]


@nb.njit(cache=True, inline="always", error_model="numpy")
def apply_one(C, G, k, a, b, dpn, dt0, dt1, dt2, dim):
    """Add the impulse change (normal dpn, tangential dt*) of contact k to
    the velocities of its grains a and b (b: a boundary row adds zero)."""
    if dim == 2:
        ima = G[a, 3]
        imb = G[b, 3]
        fa = G[a, 4]
        fb = G[b, 4]
        nx = C[k, 0]
        ny = C[k, 1]
        jx = dpn * nx - dt0 * ny
        jy = dpn * ny + dt0 * nx
        G[a, 0] -= ima * jx
        G[a, 1] -= ima * jy
        G[a, 2] -= fa * dt0
        G[b, 0] += imb * jx
        G[b, 1] += imb * jy
        G[b, 2] -= fb * dt0
    else:
        ima = G[a, 6]
        imb = G[b, 6]
        fa = G[a, 7]
        fb = G[b, 7]
        nx = C[k, 0]
        ny = C[k, 1]
        nz = C[k, 2]
        jx = dpn * nx + dt0
        jy = dpn * ny + dt1
        jz = dpn * nz + dt2
        G[a, 0] -= ima * jx
        G[a, 1] -= ima * jy
        G[a, 2] -= ima * jz
        cx = ny * dt2 - nz * dt1
        cy = nz * dt0 - nx * dt2
        cz = nx * dt1 - ny * dt0
        G[a, 3] -= fa * cx
        G[a, 4] -= fa * cy
        G[a, 5] -= fa * cz
        G[b, 0] += imb * jx
        G[b, 1] += imb * jy
        G[b, 2] += imb * jz
        G[b, 3] -= fb * cx
        G[b, 4] -= fb * cy
        G[b, 5] -= fb * cz


@nb.njit(cache=True, error_model="numpy")
def apply_impulses(C, ends, G, sign=1.0):
    """Add the velocity changes of the packed impulses (the warm start);
    ``sign = -1`` takes them away (the free velocities back)."""
    m = C.shape[0]
    dim = 2 if C.shape[1] == 8 else 3
    o = dim
    for k in range(m):
        if C[k, o + 4] == 0.0:
            continue
        a = ends[k, 0]
        b = ends[k, 1]
        if dim == 2:
            apply_one(C, G, k, a, b, sign * C[k, o + 4], sign * C[k, o + 5], 0.0, 0.0, 2)
        else:
            apply_one(C, G, k, a, b, sign * C[k, o + 4], sign * C[k, o + 5], sign * C[k, o + 6], sign * C[k, o + 7], 3)


@nb.njit(cache=True, error_model="numpy")
def contact_adjacency(ends, G, dim):
    """CSR lists of the contacts of each grain of finite mass (the contacts
    whose solution changes when that grain's velocity changes)."""
    m = ends.shape[0]
    n = G.shape[0]
    gi = 3 if dim == 2 else 6
    start = np.zeros(n + 1, dtype=np.int32)
    for k in range(m):
        for s in range(2):
            g = ends[k, s]
            if G[g, gi] > 0.0:
                start[g + 1] += 1
    for i in range(n):
        start[i + 1] += start[i]
    fill = start[:-1].copy()
    lst = np.empty(start[n], dtype=np.int32)
    for k in range(m):
        for s in range(2):
            g = ends[k, s]
            if G[g, gi] > 0.0:
                lst[fill[g]] = k
                fill[g] += 1
    return start, lst


@nb.njit(cache=True, error_model="numpy")
def solve_contacts(C, ends, G, zh, max_solves, verify=True, sweep_above=SWEEP_ABOVE, queue_below=0.1):
    """Gauss-Seidel over packed contacts, queue or sweeps (see the module
    docstring); ``zh = zeta / h``.

    Updates ``C`` (impulses) and ``G`` (velocities) in place; returns
    (number of single-contact solves, converged).
    """
    m = C.shape[0]
    if m == 0:
        return 0, True
    dim = 2 if C.shape[1] == 8 else 3
    adj_start, adj = contact_adjacency(ends, G, dim)
    solves, ok, _ = gauss_seidel(
        C,
        ends,
        G,
        zh,
        max_solves,
        verify,
        sweep_above,
        queue_below,
        adj_start,
        adj,
        np.arange(m, dtype=np.int32),
        np.empty(m, dtype=np.int32),
    )
    return solves, ok


@nb.njit(cache=True, error_model="numpy")
def gauss_seidel(C, ends, G, zh, max_solves, verify, sweep_above, queue_below, adj_start, adj, order, off):
    """The kernel of :func:`solve_contacts`, given the contacts of each grain
    (``adj_start``, ``adj``: :func:`contact_adjacency`). A sweep solves the
    contacts ``order`` (int32 indices into ``C``: all of them, ``arange(m)``,
    or the part of them an accelerated solve works on), in that order; the
    contacts a sweep finds off the tolerance go into ``off`` (int32, length
    ``len(C)``: after the return its first ``last_off`` entries are those of
    the last whole sweep, while that sweep was followed by no queue pass).
    With ``max_solves = len(order)`` and ``queue_below = 0`` it is one sweep.
    Returns (solves, converged: a whole sweep found none off, how many
    contacts the last whole sweep found off the tolerance)."""
    m = C.shape[0]
    ms = order.shape[0]
    dim = 2 if C.shape[1] == 8 else 3
    o = dim
    queue = np.empty(m, dtype=np.int32)
    inq = np.zeros(m, dtype=np.bool_)
    limit = sweep_above * m
    sweeping = True  # the first pass is a sweep over every contact
    pos = 0  # next contact of the sweep
    n_off = 0
    last_off = m  # contacts the last whole sweep found off the tolerance
    head = 0
    count = 0
    solves = 0
    # one loop with one copy of the solve (inlined helpers taking arrays
    # cost reference counting per call)
    while True:
        if sweeping:
            if pos == ms:
                # end of a sweep
                last_off = n_off
                if n_off == 0:
                    return solves, True, 0  # none changed by more than zeta: converged
                if n_off > queue_below * m:
                    pos = 0
                    n_off = 0
                    continue
                # few off the tolerance: queue the contacts of their grains
                head = 0
                count = 0
                for i in range(n_off):
                    k = off[i]
                    for side in range(2):
                        g = ends[k, side]
                        for s in range(adj_start[g], adj_start[g + 1]):
                            j = adj[s]
                            if j != k and not inq[j]:
                                inq[j] = True
                                queue[count] = j
                                count += 1
                sweeping = False
                continue
            k = order[pos]
            pos += 1
        else:
            if count == 0 or count > limit:
                if count == 0 and not verify:
                    return solves, True, 0  # the queue emptied (the paper's stopping test)
                # the queue emptied (verify with a sweep) or filled up (sweep instead)
                for i in range(count):
                    j = head + i
                    if j >= m:
                        j -= m
                    inq[queue[j]] = False
                sweeping = True
                pos = 0
                n_off = 0
                continue
            k = queue[head]
            head += 1
            if head == m:
                head = 0
            count -= 1
            inq[k] = False
        if solves >= max_solves:
            return solves, False, last_off
        solves += 1
        iwn = C[k, o + 2]
        if iwn == 0.0:
            continue  # both of infinite mass
        a = ends[k, 0]
        b = ends[k, 1]
        mu = C[k, o + 1]
        p_old = C[k, o + 4]
        if dim == 2:
            nx = C[k, 0]
            ny = C[k, 1]
            w = G[a, 2] + G[b, 2]
            sx = G[a, 0] - G[b, 0] - w * ny
            sy = G[a, 1] - G[b, 1] + w * nx
            p_new = max((sx * nx + sy * ny - C[k, o]) * iwn + p_old, 0.0)
            t_old = C[k, o + 5]
            if p_new == 0.0 and p_old == 0.0 and t_old == 0.0:
                continue  # open and staying open: nothing changes (half the contacts of a flowing packing)
            dpn = p_new - p_old
            # tangential, branch-free (mu = 0: lim = 0, t_new = 0)
            lim = mu * p_new
            t_new = min(max((sy * nx - sx * ny) * C[k, o + 3] + t_old, -lim), lim)
            dt0 = t_new - t_old
            C[k, o + 5] = t_new
            C[k, o + 4] = p_new
            dtn = abs(dt0)
            # the change, to both grains (a boundary row adds zero): apply_one's
            # 2D body, written out here (a call costs reference counting, above)
            ima = G[a, 3]
            imb = G[b, 3]
            fa = G[a, 4]
            fb = G[b, 4]
            jx = dpn * nx - dt0 * ny
            jy = dpn * ny + dt0 * nx
            G[a, 0] -= ima * jx
            G[a, 1] -= ima * jy
            G[a, 2] -= fa * dt0
            G[b, 0] += imb * jx
            G[b, 1] += imb * jy
            G[b, 2] -= fb * dt0
        else:
            nx = C[k, 0]
            ny = C[k, 1]
            nz = C[k, 2]
            ox = G[a, 3] + G[b, 3]
            oy = G[a, 4] + G[b, 4]
            oz = G[a, 5] + G[b, 5]
            # relative velocity of the contact points: u_a - u_b + (w_a r_a + w_b r_b) x n
            sx = G[a, 0] - G[b, 0] + (oy * nz - oz * ny)
            sy = G[a, 1] - G[b, 1] + (oz * nx - ox * nz)
            sz = G[a, 2] - G[b, 2] + (ox * ny - oy * nx)
            un = sx * nx + sy * ny + sz * nz
            p_new = max((un - C[k, o]) * iwn + p_old, 0.0)
            if p_new == 0.0 and p_old == 0.0 and C[k, o + 5] == 0.0 and C[k, o + 6] == 0.0 and C[k, o + 7] == 0.0:
                continue  # open and staying open: nothing changes (half the contacts of a flowing packing)
            dpn = p_new - p_old
            dt0 = 0.0
            dt1 = 0.0
            dt2 = 0.0
            dtn = 0.0
            if mu > 0.0:
                t0 = C[k, o + 5]
                t1 = C[k, o + 6]
                t2 = C[k, o + 7]
                iwt = C[k, o + 3]
                tx = (sx - un * nx) * iwt + t0
                ty = (sy - un * ny) * iwt + t1
                tz = (sz - un * nz) * iwt + t2
                norm2 = tx * tx + ty * ty + tz * tz
                lim = mu * p_new
                # clip to the Coulomb cone (a select, not a branch)
                f = lim / np.sqrt(norm2) if norm2 > lim * lim else 1.0
                tx *= f
                ty *= f
                tz *= f
                dt0 = tx - t0
                dt1 = ty - t1
                dt2 = tz - t2
                C[k, o + 5] = tx
                C[k, o + 6] = ty
                C[k, o + 7] = tz
                dtn = dt0 * dt0 + dt1 * dt1 + dt2 * dt2  # squared: compared with the squared threshold
            C[k, o + 4] = p_new
            ima = G[a, 6]
            imb = G[b, 6]
            fa = G[a, 7]
            fb = G[b, 7]
            jx = dpn * nx + dt0
            jy = dpn * ny + dt1
            jz = dpn * nz + dt2
            cx = ny * dt2 - nz * dt1
            cy = nz * dt0 - nx * dt2
            cz = nx * dt1 - ny * dt0
            G[a, 0] -= ima * jx
            G[a, 1] -= ima * jy
            G[a, 2] -= ima * jz
            G[a, 3] -= fa * cx
            G[a, 4] -= fa * cy
            G[a, 5] -= fa * cz
            G[b, 0] += imb * jx
            G[b, 1] += imb * jy
            G[b, 2] += imb * jz
            G[b, 3] -= fb * cx
            G[b, 4] -= fb * cy
            G[b, 5] -= fb * cz
        # Eq. 15: |dP_N| W_NN h > zeta or |dP_T| W_TT h > zeta
        tt = zh * C[k, o + 3]
        if abs(dpn) > zh * iwn or dtn > (tt if dim == 2 else tt * tt):
            if sweeping:
                off[n_off] = k
                n_off += 1
            else:
                # queue again the contacts of both grains
                for side in range(2):
                    g = a if side == 0 else b
                    for s in range(adj_start[g], adj_start[g + 1]):
                        j = adj[s]
                        if j != k and not inq[j]:
                            inq[j] = True
                            tail = head + count
                            if tail >= m:
                                tail -= m
                            queue[tail] = j
                            count += 1


@nb.njit(cache=True, error_model="numpy")
def sweep_contacts(C, ends, G, zh, adj_start, adj, order, off):
    """One Gauss-Seidel sweep over the contacts ``order`` (the solve of
    :func:`solve_contacts`), given :func:`contact_adjacency` and the work
    array ``off`` (int32, ``len(C)``) of :func:`gauss_seidel`, both made once
    by the caller; ``zh = zeta / h``. Returns True when no contact changed by
    more than zeta (Eq. 15). The sub-domain sweep of the MPI solver
    (:mod:`gransuspension.grains.distributed`), which exchanges the interface
    velocities between two sweeps."""
    if order.shape[0] == 0:
        return True
    _, ok, _ = gauss_seidel(C, ends, G, zh, order.shape[0], True, 2.0, 0.0, adj_start, adj, order, off)
    return ok


def __getattr__(name):
    """The default solver lives in its own module (:mod:`~gransuspension.grains.anderson`,
    which builds on this one); it is found here too, where the solver kernels are looked for."""
    if name == "solve_contacts_anderson":
        from gransuspension.grains.anderson import solve_contacts_anderson

        return solve_contacts_anderson
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
