"""Contact detection (narrow phase) and the warm start of contact impulses.

A *contact* is a pair (grain ``a``, partner) whose gap is below the alert
distance at the start of a step; it stays a potential contact for the whole
step (NSCD solves ``d + dt U_N >= 0`` with the gap ``d``, so pairs still apart
get no impulse). The partner is encoded in one integer ``code``:

* ``code < N``: another grain ``b = code`` (always ``b > a``);
* ``N <= code < N + E``: boundary entity ``code - N`` (vertex, segment, triangle);
* ``code >= N + E``: analytic plane ``code - N - E``.

Contacts come out sorted by ``(a, code)``, so the key ``a * (N + E + Q) + code``
is sorted: matching the previous step's contacts (the warm start) is a linear
merge, no hashing. The normal ``n`` of a contact is the unit vector from the
centre of ``a`` towards its partner; ``d`` is the gap [m] (negative: overlap).
"""

from __future__ import annotations

import numba as nb
import numpy as np

from gransuspension.grains.boundaries import (
    entity_boxes,
    KIND_GRAIN,
    KIND_PLANE,
    KIND_SEGMENT,
    KIND_TRIANGLE,
    KIND_VERTEX,
)
from gransuspension.grains.neighbours import cell_list

__all__ = ["detect_contacts", "warm_start", "contact_gaps"]

_BUFFER = 512  # partners of one grain within the alert distance, at first (grown when more are found)


@nb.njit(cache=True, inline="always", error_model="numpy")
def _entity_gap(p, r, kind, e, nodes, points, n_out):
    """Gap [m] between a grain (centre p, radius r) and entity e; writes the
    unit normal from the centre to the entity into n_out. Returns +inf when
    the closest point is not interior to a segment or triangle (a vertex or
    edge then takes that contact)."""
    dim = p.shape[0]
    if kind == KIND_VERTEX:
        q = nodes[e, 0]
        dist2 = 0.0
        for k in range(dim):
            n_out[k] = points[q, k] - p[k]
            dist2 += n_out[k] * n_out[k]
    elif kind == KIND_SEGMENT:
        q0 = nodes[e, 0]
        q1 = nodes[e, 1]
        t = _segment_parameter(p, points, q0, q1)
        if t <= 0.0 or t >= 1.0:
            return np.inf
        dist2 = 0.0
        for k in range(dim):
            n_out[k] = points[q0, k] + t * (points[q1, k] - points[q0, k]) - p[k]
            dist2 += n_out[k] * n_out[k]
    else:  # triangle (3D)
        a0 = nodes[e, 0]
        a1 = nodes[e, 1]
        a2 = nodes[e, 2]
        e1x = points[a1, 0] - points[a0, 0]
        e1y = points[a1, 1] - points[a0, 1]
        e1z = points[a1, 2] - points[a0, 2]
        e2x = points[a2, 0] - points[a0, 0]
        e2y = points[a2, 1] - points[a0, 1]
        e2z = points[a2, 2] - points[a0, 2]
        nx = e1y * e2z - e1z * e2y
        ny = e1z * e2x - e1x * e2z
        nz = e1x * e2y - e1y * e2x
        nn = np.sqrt(nx * nx + ny * ny + nz * nz)
        nx /= nn
        ny /= nn
        nz /= nn
        s = (p[0] - points[a0, 0]) * nx + (p[1] - points[a0, 1]) * ny + (p[2] - points[a0, 2]) * nz
        cx = p[0] - s * nx
        cy = p[1] - s * ny
        cz = p[2] - s * nz
        # strict barycentric inside test: each edge sees c on its inner side
        for j in range(3):
            i0 = nodes[e, j]
            i1 = nodes[e, (j + 1) % 3]
            ux = points[i1, 0] - points[i0, 0]
            uy = points[i1, 1] - points[i0, 1]
            uz = points[i1, 2] - points[i0, 2]
            wx = cx - points[i0, 0]
            wy = cy - points[i0, 1]
            wz = cz - points[i0, 2]
            if (uy * wz - uz * wy) * nx + (uz * wx - ux * wz) * ny + (ux * wy - uy * wx) * nz <= 0.0:
                return np.inf
        n_out[0] = cx - p[0]
        n_out[1] = cy - p[1]
        n_out[2] = cz - p[2]
        dist2 = s * s
    dist = np.sqrt(dist2)
    if dist == 0.0:
        return np.inf
    for k in range(dim):
        n_out[k] /= dist
    return dist - r


def detect_contacts(
    x, r, fixed, alert, capacity,
    points, entity_kind, entity_nodes, entity_group,
    grid_origin, grid_h, grid_dims, grid_offsets, grid_start, grid_entity, displacement,
    plane_point, plane_normal, plane_group,
):  # fmt: skip
    """All (grain, partner) pairs with a gap below ``alert`` [m].

    Returns ``(a, code, kind, group, n, d, count)``; if more than ``capacity``
    contacts exist, ``count`` is -(needed) and nothing is valid: call again
    with a larger capacity. ``group`` is the boundary group (-1 for grains).
    A grain may have any number of partners: the per-grain buffer (first
    :data:`_BUFFER`) is grown and the detection run again when one has more
    (nothing is dropped). Two grain centres at the same point get the normal
    +x (such a pair is refused up front by :mod:`gransuspension.validation`;
    the kernel never makes a NaN normal).
    """
    buffer = _BUFFER
    while True:
        out = _detect(
            x, r, fixed, alert, capacity, buffer,
            points, entity_kind, entity_nodes, entity_group,
            grid_origin, grid_h, grid_dims, grid_offsets, grid_start, grid_entity, displacement,
            plane_point, plane_normal, plane_group,
        )  # fmt: skip
        most = out[-1]
        if most <= buffer:
            return out[:-1]
        buffer = 1 << int(most - 1).bit_length()  # the next power of two


@nb.njit(cache=True, error_model="numpy")
def _detect(
    x, r, fixed, alert, capacity, buffer,
    points, entity_kind, entity_nodes, entity_group,
    grid_origin, grid_h, grid_dims, grid_offsets, grid_start, grid_entity, displacement,
    plane_point, plane_normal, plane_group,
):  # fmt: skip
    """The kernel of :func:`detect_contacts` with a per-grain buffer of
    ``buffer`` partners; returns its tuple and the most partners of one grain
    (above ``buffer``: nothing is valid, call again with a larger one)."""
    n_grains, dim = x.shape
    n_ent = entity_kind.shape[0]
    rmax = 0.0
    for i in range(n_grains):
        rmax = max(rmax, r[i])
    lo, h, dims, start, order, cell = cell_list(x, 2.0 * rmax + alert)
    elo, ehi = entity_boxes(points, entity_nodes)
    ca = np.empty(capacity, dtype=np.int64)
    cc = np.empty(capacity, dtype=np.int64)
    ck = np.empty(capacity, dtype=np.int64)
    cg = np.empty(capacity, dtype=np.int64)
    cn = np.empty((capacity, dim))
    cd = np.empty(capacity)
    bcode = np.empty(buffer, dtype=np.int64)
    bkind = np.empty(buffer, dtype=np.int64)
    bgroup = np.empty(buffer, dtype=np.int64)
    bn = np.empty((buffer, dim))
    bd = np.empty(buffer)
    most = 0  # the most partners of one grain (all counted, stored up to buffer)
    p = np.empty(dim)
    nrm = np.empty(dim)
    m = 0
    needed = 0
    n_groups = grid_h.shape[0]
    for a in range(n_grains):
        nb_ = 0
        ra = r[a]
        c = cell[a]
        iz0 = c % dims[2]
        iy0 = (c // dims[2]) % dims[1]
        ix0 = c // (dims[2] * dims[1])
        zlo = -1 if dim == 3 else 0
        zhi = 1 if dim == 3 else 0
        # grain-grain, partners b > a
        for dx in range(-1, 2):
            ix = ix0 + dx
            if ix < 0 or ix >= dims[0]:
                continue
            for dy in range(-1, 2):
                iy = iy0 + dy
                if iy < 0 or iy >= dims[1]:
                    continue
                for dz in range(zlo, zhi + 1):
                    iz = iz0 + dz
                    if iz < 0 or iz >= dims[2]:
                        continue
                    cc_ = (ix * dims[1] + iy) * dims[2] + iz
                    for s in range(start[cc_], start[cc_ + 1]):
                        b = order[s]
                        if b <= a or (fixed[a] and fixed[b]):
                            continue
                        reach = ra + r[b] + alert
                        dist2 = 0.0
                        for k in range(dim):
                            dk = x[b, k] - x[a, k]
                            dist2 += dk * dk
                        if dist2 >= reach * reach:
                            continue
                        if nb_ >= buffer:
                            nb_ += 1  # counted, not stored: the caller runs again with a larger buffer
                            continue
                        dist = np.sqrt(dist2)
                        if dist > 0.0:
                            for k in range(dim):
                                bn[nb_, k] = (x[b, k] - x[a, k]) / dist
                        else:  # coincident centres: any unit normal, never NaN
                            for k in range(dim):
                                bn[nb_, k] = 1.0 if k == 0 else 0.0
                        bd[nb_] = dist - ra - r[b]
                        bcode[nb_] = b
                        bkind[nb_] = KIND_GRAIN
                        bgroup[nb_] = -1
                        nb_ += 1
        if not fixed[a]:
            # boundary entities, each group's grid in its reference position
            for g in range(n_groups):
                inside = True
                cidx = 0
                for k in range(3):
                    if k < dim:
                        p[k] = x[a, k] - displacement[g, k]
                        ik = int(np.floor((p[k] - grid_origin[g, k]) / grid_h[g]))
                        if ik < 0 or ik >= grid_dims[g, k]:
                            inside = False
                            break
                    else:
                        ik = 0
                    cidx = cidx * grid_dims[g, k] + ik
                if not inside:
                    continue
                base = grid_offsets[g] + cidx
                reach = ra + alert
                for s in range(grid_start[base], grid_start[base + 1]):
                    e = grid_entity[s]
                    # the entity's box grown by r + alert: outside it the gap is above alert (exact rejection)
                    far = False
                    for k in range(dim):
                        if p[k] < elo[e, k] - reach or p[k] > ehi[e, k] + reach:
                            far = True
                            break
                    if far:
                        continue
                    gap = _entity_gap(p, ra, entity_kind[e], e, entity_nodes, points, nrm)
                    if gap < alert and nb_ >= buffer:
                        nb_ += 1
                    elif gap < alert:
                        for k in range(dim):
                            bn[nb_, k] = nrm[k]
                        bd[nb_] = gap
                        bcode[nb_] = n_grains + e
                        bkind[nb_] = entity_kind[e]
                        bgroup[nb_] = g
                        nb_ += 1
            for q in range(plane_point.shape[0]):
                g = plane_group[q]
                s_ = 0.0
                for k in range(dim):
                    s_ += (x[a, k] - plane_point[q, k] - displacement[g, k]) * plane_normal[q, k]
                gap = s_ - ra
                if gap < alert and nb_ >= buffer:
                    nb_ += 1
                elif gap < alert:
                    for k in range(dim):
                        bn[nb_, k] = -plane_normal[q, k]
                    bd[nb_] = gap
                    bcode[nb_] = n_grains + n_ent + q
                    bkind[nb_] = KIND_PLANE
                    bgroup[nb_] = g
                    nb_ += 1
        if nb_ > buffer:
            most = max(most, nb_)
        if most > buffer:
            continue  # the results will be discarded: count the rest only
        # sort this grain's partners by code (insertion sort: few entries)
        for i in range(1, nb_):
            j = i
            while j > 0 and bcode[j - 1] > bcode[j]:
                for arr in (bcode, bkind, bgroup):
                    t = arr[j - 1]
                    arr[j - 1] = arr[j]
                    arr[j] = t
                t = bd[j - 1]
                bd[j - 1] = bd[j]
                bd[j] = t
                for k in range(dim):
                    t = bn[j - 1, k]
                    bn[j - 1, k] = bn[j, k]
                    bn[j, k] = t
                j -= 1
        needed += nb_
        if needed > capacity:
            continue
        for i in range(nb_):
            ca[m] = a
            cc[m] = bcode[i]
            ck[m] = bkind[i]
            cg[m] = bgroup[i]
            cd[m] = bd[i]
            for k in range(dim):
                cn[m, k] = bn[i, k]
            m += 1
    if most > buffer:
        return ca[:0], cc[:0], ck[:0], cg[:0], cn[:0], cd[:0], 0, most
    if needed > capacity:
        return ca, cc, ck, cg, cn, cd, -needed, buffer
    return ca[:m], cc[:m], ck[:m], cg[:m], cn[:m], cd[:m], m, buffer


@nb.njit(cache=True, error_model="numpy")
def contact_gaps(
    x, r, ca, code, kind, points, entity_nodes, displacement, entity_group,
    plane_point, plane_normal, plane_group,
):  # fmt: skip
    """Gap [m] of each listed contact at positions ``x`` (the boundaries at
    ``displacement``): the same narrow phase as the detection, used to measure
    the residual overlap after a step."""
    n_grains, dim = x.shape
    n_ent = entity_nodes.shape[0]
    m = ca.shape[0]
    out = np.empty(m)
    p = np.empty(dim)
    nrm = np.empty(dim)
    for i in range(m):
        a = ca[i]
        c = code[i]
        if kind[i] == KIND_GRAIN:
            dist2 = 0.0
            for k in range(dim):
                dk = x[c, k] - x[a, k]
                dist2 += dk * dk
            out[i] = np.sqrt(dist2) - r[a] - r[c]
        elif kind[i] == KIND_PLANE:
            q = c - n_grains - n_ent
            g = plane_group[q]
            s_ = 0.0
            for k in range(dim):
                s_ += (x[a, k] - plane_point[q, k] - displacement[g, k]) * plane_normal[q, k]
            out[i] = s_ - r[a]
        else:
            e = c - n_grains
            g = entity_group[e]
            for k in range(dim):
                p[k] = x[a, k] - displacement[g, k]
            gap = _entity_gap(p, r[a], kind[i], e, entity_nodes, points, nrm)
            if kind[i] == KIND_SEGMENT or kind[i] == KIND_TRIANGLE:
                if gap == np.inf:  # slid off the face/edge interior: measure to its plane/line
                    gap = _clamped_gap(p, r[a], kind[i], e, entity_nodes, points)
            out[i] = gap
    return out


@nb.njit(cache=True, inline="always", error_model="numpy")
def _segment_parameter(p, points, q0, q1):
    """Parameter t of the projection of p on the line q0 + t (q1 - q0)."""
    ee = 0.0
    ep = 0.0
    for k in range(p.shape[0]):
        ek = points[q1, k] - points[q0, k]
        ee += ek * ek
        ep += ek * (p[k] - points[q0, k])
    return ep / ee


@nb.njit(cache=True, inline="always", error_model="numpy")
def _distance_to_segment(p, points, q0, q1):
    """Distance from p to the closest point of the segment [q0, q1]."""
    t = min(1.0, max(0.0, _segment_parameter(p, points, q0, q1)))
    d2 = 0.0
    for k in range(p.shape[0]):
        dk = points[q0, k] + t * (points[q1, k] - points[q0, k]) - p[k]
        d2 += dk * dk
    return np.sqrt(d2)


@nb.njit(cache=True, error_model="numpy")
def _clamped_gap(p, r, kind, e, nodes, points):
    """Distance from p to the closest point of a segment/triangle (clamped), minus r."""
    if kind == KIND_SEGMENT:
        return _distance_to_segment(p, points, nodes[e, 0], nodes[e, 1]) - r
    best = np.inf  # triangle: nearest of its three edges (the face test failed)
    for j in range(3):
        best = min(best, _distance_to_segment(p, points, nodes[e, j], nodes[e, (j + 1) % 3]))
    return best - r


@nb.njit(cache=True, error_model="numpy")
def warm_start(key, prev_key, prev_pn, prev_pt, cn, scale):
    """Impulses of the new contacts from the previous step's (both key lists
    sorted): matched contacts keep ``scale`` times their impulse (scale = new
    step / old step), the tangential part projected on the new tangent plane;
    new contacts start at zero."""
    m, dim = cn.shape
    pn = np.zeros(m)
    pt = np.zeros((m, dim))
    j = 0
    mp = prev_key.shape[0]
    for i in range(m):
        while j < mp and prev_key[j] < key[i]:
            j += 1
        if j < mp and prev_key[j] == key[i]:
            pn[i] = scale * prev_pn[j]
            tn = 0.0
            for k in range(dim):
                tn += prev_pt[j, k] * cn[i, k]
            for k in range(dim):
                pt[i, k] = scale * (prev_pt[j, k] - tn * cn[i, k])
    return pn, pt
