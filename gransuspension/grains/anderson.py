"""The default contact solver: Gauss-Seidel sweeps combined by Anderson's method.

In a flowing packing the queue Gauss-Seidel of :mod:`~gransuspension.grains.nscd`
needs 150-700 sweeps per step (measured on states captured in the flowing
channel, ``benchmarks/flow_states.py``): a correction spreads like a diffusion
through the hyperstatic network, and every sweep changes the status of a few
contacts. :func:`solve_contacts_anderson` runs plain sweeps (the same
single-contact solve, in contact order) and every ``every`` sweeps combines the
last ``depth + 1`` sweep images by Anderson's method (type II; Walker & Ni
2011), projects the combination onto the Coulomb cones and applies its change
to the velocities. The sweeps and combinations go over a working set: the
contacts that carry an impulse or may close within the step (an open contact
further from closing is left unchanged by a sweep), checked at the end by a
sweep over every contact. As an option (off by default: it changes a settling
column's stress), once few contacts are off the tolerance the sweeps and
their combinations go over the region around them only, each region's
convergence verified by a sweep over every contact. It stops on the queue's
own test: a whole plain sweep with no contact changed by more than zeta
(Eq. 15), so zeta keeps its meaning. What was tried and left is in
:mod:`~gransuspension.grains.nscd`'s docstring.

Same contact and grain rows as :mod:`~gransuspension.grains.nscd` (its layout).
"""

from __future__ import annotations

import numba as nb
import numpy as np

from gransuspension.grains.nscd import SWEEP_ABOVE, apply_one, gauss_seidel, contact_adjacency

__all__ = [
    "ANDERSON_DEPTH",
    "ANDERSON_EVERY",
    "ANDERSON_RESTART",
    "ANDERSON_STALL",
    "REGION_ABOVE",
    "REGION_BELOW",
    "REGION_HOPS",
    "solve_contacts_anderson",
    "working_margin",
    "working_set",
    "new_history",
    "start_history",
    "residual_products",
    "history_step",
    "combine",
]


#: differences kept by the Anderson solver (its depth): on flowing 2D channel states 3 to 30 gave the same
#: sweep counts within 10 %, and each one kept costs a pass over the impulses per combination
ANDERSON_DEPTH = 3
#: plain sweeps between two Anderson combinations: on flowing 3D channel states (30-34k contacts) 2 took
#: 12-25 % more sweeps than 1 but 20-35 % less time (a combination costs about a sweep there)
ANDERSON_EVERY = 2
#: the Anderson history restarts when the fixed-point residual grows by more than this factor in one sweep
ANDERSON_RESTART = 2.0
#: combinations without a 1 % fall of the smallest residual after which the solve goes on as the queue
#: Gauss-Seidel (near round-off, at zeta = 1e-8 m, the combinations stop helping)
ANDERSON_STALL = 10


@nb.njit(cache=True, error_model="numpy")
def _solve_small(A, b):
    """Solve the small symmetric positive system ``A y = b`` by Gaussian
    elimination with partial pivoting (overwrites both; no LAPACK needed)."""
    n = b.shape[0]
    for c in range(n):
        p = c
        for r in range(c + 1, n):
            if abs(A[r, c]) > abs(A[p, c]):
                p = r
        if p != c:
            for j in range(n):
                A[c, j], A[p, j] = A[p, j], A[c, j]
            b[c], b[p] = b[p], b[c]
        piv = A[c, c]
        if piv == 0.0:
            piv = 1e-300
        for r in range(c + 1, n):
            f = A[r, c] / piv
            for j in range(c, n):
                A[r, j] -= f * A[c, j]
            b[r] -= f * b[c]
    y = np.zeros(n)
    for c in range(n - 1, -1, -1):
        r = b[c]
        for j in range(c + 1, n):
            r -= A[c, j] * y[j]
        y[c] = r / (A[c, c] if A[c, c] != 0.0 else 1e-300)
    return y


#: with the region on, the solve goes over to the region of the contacts off the tolerance once a whole sweep
#: finds at most this fraction of them off (on flowing 3D channel states, 6.6k spheres: 0.02 took 15-45 % fewer
#: solves than sweeping every contact to the end; 0.05 and 0.005 a few % more than 0.02). Off by default
#: (``region_below=0``): it changes the physics of a settling column (see solve_contacts_anderson)
REGION_BELOW = 0.02
#: grain hops around the contacts off the tolerance that make up the region (1: too small, the verifying
#: sweep finds the neighbours off; 3: larger for no fewer verifying sweeps)
REGION_HOPS = 2
#: a region holding more than this fraction of the contacts is not worth its bookkeeping: every contact
REGION_ABOVE = 0.6

#: the working set is left aside (every contact swept) when it holds more than this fraction of the contacts
WORKING_ABOVE = 0.9
#: the factor the working set's margin grows by when the verifying sweep finds a contact left out closing
WORKING_WIDEN = 4.0
#: the working set's margin over the step's velocity scale h a (a the larger of |g| and the grains' rms
#: acceleration, m/s^2; :class:`~gransuspension.grains.solver.GrainSolver`). On the flowing 3D channel state
#: of tests/data (33k contacts, 52 % open, h |g| = 9.8 mm/s): the open contacts that closed during the step
#: had started at most 28 mm/s from closing; margins of 0, 0.3, 1, 3 and 10 h |g| took 3, 3, 2, 1 and 1
#: verifying sweeps and 1.0, 1.0, 0.72-0.83, 0.64-0.71 and 0.73-0.75 of the time of sweeping every contact
WORKING_MARGIN = 3.0


def working_margin(h: float, acceleration: float) -> float:
    """The working set's margin [m/s] for a step of ``h`` [s] whose velocity
    scale is ``acceleration`` [m/s^2]: ``WORKING_MARGIN h acceleration``."""
    return WORKING_MARGIN * h * acceleration


# how an Anderson pass ended
_CONVERGED, _FEW_OFF, _STALLED, _SPENT = 0, 1, 2, 3


@nb.njit(cache=True, error_model="numpy")
def _region(off, n_off, ends, adj_start, adj, hops, mark):
    """The contacts within ``hops`` grain hops of the contacts ``off[:n_off]``
    (sorted: the sweep keeps the contacts' own order), as int32 indices;
    ``mark`` is a scratch flag per contact (left cleared)."""
    front = off[:n_off].copy()
    n_in = 0
    for k in front:
        if not mark[k]:
            mark[k] = True
            n_in += 1
    for _ in range(hops):
        grown = np.empty(0, dtype=np.int32)
        cap = 0
        count = 0
        for k in front:
            for side in range(2):
                g = ends[k, side]
                for t in range(adj_start[g], adj_start[g + 1]):
                    j = adj[t]
                    if not mark[j]:
                        mark[j] = True
                        if count == cap:
                            cap = max(16, 2 * cap)
                            bigger = np.empty(cap, dtype=np.int32)
                            bigger[:count] = grown[:count]
                            grown = bigger
                        grown[count] = j
                        count += 1
        n_in += count
        front = grown[:count]
    region = np.empty(n_in, dtype=np.int32)
    r = 0
    for k in range(mark.shape[0]):
        if mark[k]:
            region[r] = k
            r += 1
            mark[k] = False
    return region


@nb.njit(cache=True, error_model="numpy")
def working_set(C, ends, G, margin):
    """The contacts a sweep may change (sorted int32 indices): those that carry
    an impulse and those within ``margin`` [m/s] of closing, ``d/h - U_N <
    margin`` (``U_N`` their approach velocity now). An open contact further
    from closing is left unchanged by a sweep as long as it stays so: leaving
    it out changes neither the sweeps nor their combinations."""
    m = C.shape[0]
    dim = 2 if C.shape[1] == 8 else 3
    o = dim  # C[k, o + 2] = 0: both of infinite mass, never changed
    keep = np.zeros(m, dtype=np.bool_)
    n_in = 0
    for k in range(m):
        a = ends[k, 0]
        b = ends[k, 1]
        carries = C[k, o + 4] != 0.0 or C[k, o + 5] != 0.0
        # the approach velocity: the spins' part, (w x n) . n, vanishes
        un = (G[a, 0] - G[b, 0]) * C[k, 0] + (G[a, 1] - G[b, 1]) * C[k, 1]
        if dim == 3:
            carries = carries or C[k, o + 6] != 0.0 or C[k, o + 7] != 0.0
            un += (G[a, 2] - G[b, 2]) * C[k, 2]
        if C[k, o + 2] != 0.0 and (carries or C[k, o] - un < margin):
            keep[k] = True
            n_in += 1
    work = np.empty(n_in, dtype=np.int32)
    r = 0
    for k in range(m):
        if keep[k]:
            work[r] = k
            r += 1
    return work


# the history of an Anderson solve, as one float array (numba-friendly): its fields
_COUNT, _SLOT, _HAVE_PREV, _LAST_NORM, _BEST_NORM, _STALLED = range(6)
# what the history says after a residual: combine, start afresh (x = g), or give up (stalled)
_COMBINE, _AFRESH, _GIVE_UP = 0, 1, 2


def new_history(depth: int = ANDERSON_DEPTH):
    """The state of an Anderson solve between its sweeps: ``(hist, A, products)``
    (the counters, the Gram matrix of the residual differences, and the work
    array of a residual's products: norm, then ``depth`` Gram entries, then
    ``depth`` right-hand sides)."""
    hist = np.array([0.0, 0.0, 0.0, np.inf, np.inf, 0.0])
    return hist, np.zeros((depth, depth)), np.zeros(1 + 2 * depth)


@nb.njit(cache=True, error_model="numpy")
def start_history(C, order, x, hist):
    """Start an Anderson history afresh: the iterate ``x`` from the impulses of
    the contacts ``order``, the counters reset."""
    dim = 2 if C.shape[1] == 8 else 3
    nr = 2 if dim == 2 else 4
    for q in range(order.shape[0]):
        k = order[q]
        for j in range(nr):
            x[q * nr + j] = C[k, dim + 4 + j]
    hist[_COUNT] = 0.0
    hist[_SLOT] = 0.0
    hist[_HAVE_PREV] = 0.0
    hist[_LAST_NORM] = np.inf
    hist[_BEST_NORM] = np.inf
    hist[_STALLED] = 0.0


@nb.njit(cache=True, inline="always", error_model="numpy")
def _layout(C, order, dX, hist):
    """(contacts ordered, dim, impulse columns per contact, iterate length,
    depth, ring slot) of an Anderson solve over the contacts ``order``."""
    ms = order.shape[0]
    dim = 2 if C.shape[1] == 8 else 3
    nr = 2 if dim == 2 else 4
    return ms, dim, nr, ms * nr, dX.shape[0], int(hist[_SLOT])


@nb.njit(cache=True, error_model="numpy")
def residual_products(C, order, x, g, f, dX, dF, hist, products):
    """After the sweeps, the new residual ``GS(P) - P`` of the contacts
    ``order`` and its differences with the last (into the ring slot of
    ``hist``), and their products with the differences kept: ``products``
    gets the squared residual norm, the new row of the Gram matrix and the
    right-hand side. Sums over this rank's contacts only: over MPI ranks,
    add them up before :func:`history_step`."""
    ms, dim, nr, L, depth, slot = _layout(C, order, dX, hist)
    q = min(int(hist[_COUNT]), depth - 1)  # older differences kept beside the new one
    dXn = dX[slot]
    dFn = dF[slot]
    if hist[_HAVE_PREV] == 0.0:
        for i in range(L):
            g[i] = 0.0
            f[i] = 0.0
    norm = 0.0
    for p in range(ms):
        k = order[p]
        for j in range(nr):
            i = p * nr + j
            gi = C[k, dim + 4 + j]
            fi = gi - x[i]
            norm += fi * fi
            dXn[i] = gi - g[i]
            dFn[i] = fi - f[i]
            g[i] = gi
            f[i] = fi
    products[:] = 0.0
    products[0] = norm
    # the products, one contiguous loop each
    for b in range(q + 1):
        row = dF[(slot - b) % depth]
        r_a = 0.0
        r_f = 0.0
        for i in range(L):
            r_a += dFn[i] * row[i]
            r_f += row[i] * f[i]
        products[1 + b] = r_a
        products[1 + depth + b] = r_f


@nb.njit(cache=True, error_model="numpy")
def history_step(hist, A, products, restart, stall):
    """The decision on a residual whose ``products`` (summed over every rank)
    :func:`residual_products` made: ``(what, gamma)``, what is ``_COMBINE``
    (``gamma`` the coefficients of the differences, newest first),
    ``_AFRESH`` (the history restarts: the residual grew by more than
    ``restart`` times, a contact changed status; the iterate is the image)
    or ``_GIVE_UP`` (``stall`` combinations without a 1 % fall of the
    smallest residual). The same on every rank, given the same products."""
    depth = A.shape[0]
    slot = int(hist[_SLOT])
    q = min(int(hist[_COUNT]), depth - 1)
    norm = products[0]
    for b in range(q + 1):
        A[slot, (slot - b) % depth] = products[1 + b]
    if norm < 0.98 * hist[_BEST_NORM]:
        hist[_BEST_NORM] = norm
        hist[_STALLED] = 0.0
    else:
        hist[_STALLED] += 1.0
    none = np.zeros(0)
    if hist[_STALLED] >= stall:
        return _GIVE_UP, none
    restarted = norm > restart * restart * hist[_LAST_NORM]
    hist[_LAST_NORM] = norm
    if hist[_HAVE_PREV] == 0.0 or restarted:
        hist[_HAVE_PREV] = 1.0
        hist[_COUNT] = 0.0
        return _AFRESH, none
    for b in range(1, q + 1):
        jb = (slot - b) % depth
        A[jb, slot] = A[slot, jb]
    n_c = q + 1
    hist[_COUNT] = n_c
    Aq = np.empty((n_c, n_c))
    tr = 0.0
    for a in range(n_c):
        ja = (slot - a) % depth
        for b in range(n_c):
            Aq[a, b] = A[ja, (slot - b) % depth]
        tr += Aq[a, a]
    for a in range(n_c):
        Aq[a, a] += 1e-12 * tr + 1e-300  # regularised: nearly parallel residuals
    rhs = np.empty(n_c)
    for b in range(n_c):
        rhs[b] = products[1 + depth + b]
    return _COMBINE, _solve_small(Aq, rhs)


@nb.njit(cache=True, error_model="numpy")
def combine(C, ends, G, order, x, g, dX, hist, what, gamma):
    """Act on :func:`history_step`'s decision: the combination of the images
    (``_COMBINE``) or the image itself (``_AFRESH``) as the new iterate ``x``,
    projected on the Coulomb cones, its change written into the impulses of
    the contacts ``order`` and added to the velocities ``G``; the history's
    ring moves on."""
    ms, dim, nr, L, depth, slot = _layout(C, order, dX, hist)
    if what == _AFRESH:
        for i in range(L):
            x[i] = g[i]
        return
    for i in range(L):
        x[i] = g[i]
    for b in range(gamma.shape[0]):
        row = dX[(slot - b) % depth]
        gb = gamma[b]
        for i in range(L):
            x[i] -= gb * row[i]
    for p in range(ms):
        k = order[p]
        i = p * nr
        if C[k, dim + 2] == 0.0:
            for j in range(nr):
                x[i + j] = g[i + j]
            continue
        pn = max(x[i], 0.0)
        lim = C[k, dim + 1] * pn
        x[i] = pn
        dpn = pn - C[k, dim + 4]
        C[k, dim + 4] = pn
        if dim == 2:
            t = min(max(x[i + 1], -lim), lim)
            x[i + 1] = t
            d0 = t - C[k, 7]
            C[k, 7] = t
            if dpn != 0.0 or d0 != 0.0:
                apply_one(C, G, k, ends[k, 0], ends[k, 1], dpn, d0, 0.0, 0.0, 2)
        else:
            t2 = x[i + 1] * x[i + 1] + x[i + 2] * x[i + 2] + x[i + 3] * x[i + 3]
            sc = lim / np.sqrt(t2) if t2 > lim * lim else 1.0
            for j in range(1, 4):
                x[i + j] *= sc
            d0 = x[i + 1] - C[k, 8]
            d1 = x[i + 2] - C[k, 9]
            d2 = x[i + 3] - C[k, 10]
            C[k, 8] = x[i + 1]
            C[k, 9] = x[i + 2]
            C[k, 10] = x[i + 3]
            if dpn != 0.0 or d0 != 0.0 or d1 != 0.0 or d2 != 0.0:
                apply_one(C, G, k, ends[k, 0], ends[k, 1], dpn, d0, d1, d2, 3)
    hist[_SLOT] = (slot + 1) % depth


@nb.njit(cache=True, error_model="numpy")
def _anderson_pass(
    C, ends, G, zh, max_solves, order, off, adj_start, adj, few, depth, restart, every, stall, dX, dF, x, g, f
):
    """Sweeps over the contacts ``order`` combined by Anderson's method (see
    :func:`solve_contacts_anderson`), the history started afresh. Ends when a
    sweep over them finds none off the tolerance (``_CONVERGED``), when one
    finds at most ``few`` off (``_FEW_OFF``, their indices in ``off``), when
    ``stall`` combinations brought no 1 % fall of the residual (``_STALLED``)
    or after ``max_solves`` solves (``_SPENT``). ``dX``, ``dF``, ``x``, ``g``,
    ``f``: work arrays of at least ``len(order)`` impulse rows. Returns
    (solves, how it ended, contacts off in its last sweep)."""
    ms = order.shape[0]
    hist = np.array([0.0, 0.0, 0.0, np.inf, np.inf, 0.0])
    A = np.zeros((depth, depth))
    products = np.zeros(1 + 2 * depth)
    start_history(C, order, x, hist)
    solves = 0
    n_off = ms
    while solves < max_solves:
        s, ok, n_off = gauss_seidel(C, ends, G, zh, min(every * ms, max_solves - solves), True, 2.0, 0.0,
                                    adj_start, adj, order, off)  # fmt: skip
        solves += s
        if ok:
            return solves, _CONVERGED, 0
        if n_off <= few and s == every * ms:
            return solves, _FEW_OFF, n_off
        residual_products(C, order, x, g, f, dX, dF, hist, products)
        what, gamma = history_step(hist, A, products, restart, stall)
        if what == _GIVE_UP:
            return solves, _STALLED, n_off
        combine(C, ends, G, order, x, g, dX, hist, what, gamma)
    return solves, _SPENT, n_off


def solve_contacts_anderson(
    C,
    ends,
    G,
    zh,
    max_solves,
    depth=ANDERSON_DEPTH,
    restart=ANDERSON_RESTART,
    every=ANDERSON_EVERY,
    stall=ANDERSON_STALL,
    queue_below=0.1,
    region_below=0.0,
    hops=REGION_HOPS,
    margin=np.inf,
):
    """Gauss-Seidel sweeps with Anderson acceleration, over every contact and
    then over the region still off the tolerance; ``zh = zeta / h``. Same
    arguments, updates and return as :func:`solve_contacts`.

    ``every`` sweeps make the map ``P -> GS(P)`` of the impulses (each contact
    solved as in :func:`solve_contacts`, in order). Its fixed point is the NSCD
    solution, and plain sweeps reach it slowly in a dense packing: a
    correction spreads like a diffusion through the hyperstatic network, and
    measured on flowing channel states the largest change of a sweep falls
    from 5 zeta to zeta over 150-700 sweeps. Anderson's method (type II, as
    Walker & Ni, SIAM J. Numer. Anal. 49, 2011) takes as the next iterate the
    combination of the last ``depth + 1`` sweep images whose residuals
    ``GS(P) - P`` combine to the least norm (a small least-squares problem),
    projected on the Coulomb cones, its change added to the velocities. The
    history restarts when the residual grows by more than
    ``restart`` times in one sweep (a contact changed status); after
    ``stall`` combinations without a fall of the smallest residual the solve
    goes on as :func:`solve_contacts` (``queue_below``).

    The region (off by default; ``region_below = REGION_BELOW`` turns it on):
    once a whole sweep finds at most ``region_below`` of the contacts off the
    tolerance, the sweeps and their combinations go over the contacts within
    ``hops`` grain hops of those off only (measured on the flowing 3D channel:
    after 15-20 sweeps 1.5k of 33k contacts are off, and the rest changes by
    less than zeta per sweep). When a sweep over the region finds none off, a
    sweep over every contact verifies it; the contacts that one finds off make
    the next region. It meets Eq. 15 as well, in 25-40 % fewer solves on the
    flowing 3D states (0.85 of the time per step of the flowing channel
    before the working set; over it, 1.11 and 0.80 of the default's time on
    the 6.6k and 25k channels, benchmarks/flow.py), but it is not the default: the contacts outside the region miss the
    sub-tolerance changes the plain sweeps keep making, and over the many
    steps of a settling column those are what mobilises the wall friction.
    Measured on the 2D column of ``tests/test_scenes.py`` (zeta = 1e-5 m):
    the Janssen fit's saturation length grew from inside the column to 0.96 m
    (a nearly hydrostatic stress, mu_w_eff 0.02), and the grains beside the
    channel's cylinder moved at 0.19 V instead of about V.

    Tried and left: handing a step whose first plain sweep finds at most
    ``queue_below`` of the contacts off to the queue (a packing near rest).
    The 3D channel's resting kinetic energy fell (5 s rest, median over the
    last second, no overlap limit: 1.3e-7 to 3.4e-10 J; the queue alone
    1.3e-17 J), but the 2D column of ``tests/test_scenes.py`` lost its Janssen
    saturation: deep sigma_yy 0.53 of hydrostatic (the test's bound: 0.5),
    y0 0.31 m.

    The working set (``margin`` [m/s]; ``np.inf``, the default here: every
    contact; :class:`~gransuspension.grains.solver.GrainSolver` passes
    ``WORKING_MARGIN`` h |g|): in a flowing packing half the contacts the
    detection finds are open and stay open, and a sweep still pays for each
    of them (their solve ends at the approach velocity, but costs 31 ns of a
    closed one's 39 on the 3D channel state). The sweeps and combinations go
    over :func:`working_set`, the contacts that carry an impulse or are within
    ``margin`` of closing. A contact left out changes nothing while it stays
    open, so over the working set the sweeps and their combinations are those
    over every contact. When a sweep over the working set finds none off, a
    sweep over every contact verifies it; if that one finds a contact off
    (one left out has closed), the working set is made again with a margin
    ``WORKING_WIDEN`` times wider and the solve goes on from there. Measured:
    0.64 of the time on the 3D channel state (69 against 122 sweeps-worth of
    solves), 0.69 on the 2D one; 0.64 of the time per step of the flowing
    6.6k channel (``benchmarks/flow.py``).

    Convergence is the test of :func:`solve_contacts`: a whole plain sweep
    over every contact that changes none by more than zeta (Eq. 15). The
    sweep that passes it is a plain one, not a combination, and it goes over
    every contact, so the meaning of zeta is kept.

    Measured on captured flowing states of the 3D channel (6.6k spheres,
    30-34k contacts, zeta = 1e-6 m), before the region: 3.2-3.7 times fewer
    sweeps than the queue with ``every = 1``, 2.8-3.0 times with 2 (the
    default: a combination costs about 1.3 sweeps). The history costs
    ``2 depth`` vectors of ``(1 + 1 or 3) M`` single-precision floats
    (differences only: the products are summed in double precision, and the
    answer is the plain sweep's; on the 3D states single precision took the
    same sweeps and cut the combination's cost by 15 %).
    """
    # the kernel takes every argument by position: numba's dispatcher types a
    # call with keywords or omitted defaults in Python (0.45 ms a call, 1 % of
    # the coupled drop's step), a positional one in C
    return _anderson_kernel(C, ends, G, float(zh), int(max_solves), int(depth), float(restart), int(every),
                            int(stall), float(queue_below), float(region_below), int(hops), float(margin))  # fmt: skip


@nb.njit(cache=True, error_model="numpy")
def _anderson_kernel(C, ends, G, zh, max_solves, depth, restart, every, stall, queue_below, region_below, hops, margin):
    """:func:`solve_contacts_anderson`'s solve, every argument given."""
    m = C.shape[0]
    if m == 0:
        return 0, True
    dim = 2 if C.shape[1] == 8 else 3
    adj_start, adj = contact_adjacency(ends, G, dim)
    nr = 2 if dim == 2 else 4
    L = m * nr
    dX = np.empty((depth, L), dtype=np.float32)  # differences of consecutive images GS(P), ring buffer
    dF = np.empty((depth, L), dtype=np.float32)  # differences of consecutive residuals GS(P) - P
    x = np.empty(L)  # the iterate P (as projected)
    g = np.empty(L)  # the newest image GS(P)
    f = np.empty(L)  # the newest residual
    every_contact = np.arange(m, dtype=np.int32)
    off = np.empty(m, dtype=np.int32)
    mark = np.zeros(m, dtype=np.bool_)
    few = int(region_below * m)
    solves = 0
    while True:
        # the working set: every contact that carries an impulse or may close within the margin
        work = working_set(C, ends, G, margin) if margin < np.inf else every_contact
        if work.shape[0] > WORKING_ABOVE * m:
            work = every_contact
        s, how, n_off = _anderson_pass(C, ends, G, zh, max_solves - solves, work, off, adj_start, adj, few, depth,
                                       restart, every, stall, dX, dF, x, g, f)  # fmt: skip
        solves += s
        if how != _CONVERGED or work.shape[0] == m:
            break
        # the verifying sweep, over every contact: a contact left out that closes restarts with a wider margin
        s, ok, n_off = gauss_seidel(C, ends, G, zh, min(m, max_solves - solves), True, 2.0, 0.0, adj_start, adj,
                                    every_contact, off)  # fmt: skip
        solves += s
        if ok:
            return solves, True
        if s < m:
            return solves, False
        margin = max(WORKING_WIDEN * margin, zh)  # (from 0: the tolerance's velocity)
    while how != _CONVERGED and how != _SPENT:
        if how == _STALLED:  # the combinations stopped helping: queue Gauss-Seidel from here
            s, ok, _ = gauss_seidel(C, ends, G, zh, max_solves - solves, True, SWEEP_ABOVE, queue_below,
                                    adj_start, adj, every_contact, off)  # fmt: skip
            return solves + s, ok
        # few off the tolerance: the region around them, until a sweep over it finds none off
        region = _region(off, n_off, ends, adj_start, adj, hops, mark)
        if region.shape[0] > REGION_ABOVE * m:
            region = every_contact
        s, how, _ = _anderson_pass(C, ends, G, zh, max_solves - solves, region, off, adj_start, adj, -1, depth,
                                   restart, every, stall, dX, dF, x, g, f)  # fmt: skip
        solves += s
        if how != _CONVERGED or solves >= max_solves:
            continue
        if region.shape[0] == m:
            return solves, True  # that sweep went over every contact
        # the verifying sweep, over every contact
        s, ok, n_off = gauss_seidel(C, ends, G, zh, min(m, max_solves - solves), True, 2.0, 0.0, adj_start, adj,
                                    every_contact, off)  # fmt: skip
        solves += s
        if ok:
            return solves, True
        how = _FEW_OFF if s == m else _SPENT
    return solves, how == _CONVERGED
