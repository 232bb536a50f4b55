"""Pareto operators of the paper, for three maximised objectives (the equations cited are
docs/algorithm.md's).

The public functions validate their input and call compiled kernels (the `_`-prefixed
functions below); the training loop calls the same kernels directly, without the checks.

- `non_dominated(points)`: the ND operator, eq. 8 (duplicates collapse to one row).
- `hypervolume(points, reference)`: the exact 3-D hypervolume, eq. 10 (volume of the union of the
  boxes `[reference, q]`).
- `ray_direction(theta, phi)`, `ray_directions(H)`: the sampling rays (docs/algorithm.md eq. 12);
  `layout_angles(H, layout)` each of `RAY_LAYOUTS`; `served_directions(directions, rays,
  serving)` the direction each of `SERVING_RULES` serves a preference by.
- `closest_to_ray(points, reference, theta, phi)`: the point a ray selects.
- `preferred_point(points, reference, theta, phi, measure)`: the point a preference picks
  under each of `PREFERENCE_MEASURES` ("ray" is `closest_to_ray`).
- `oplus(U, V)`, `ominus(U, V)`: the set operators (docs/algorithm.md eq. 7).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from mofql.preference import AXES, angle

N_OBJECTIVES = 3
GOLDEN_FRACTION = (math.sqrt(5.0) - 1.0) / 2.0

# how a preference (a unit direction d, weights w = d / sum(d)) picks a point of a set:
# `preferred_point_of`; the codes are the indices into PREFERENCE_MEASURES
PREFERENCE_MEASURES = ("ray", "linear", "chebyshev", "box")
RAY, LINEAR, CHEBYSHEV, BOX = range(len(PREFERENCE_MEASURES))
PBI_PENALTY = 5.0  # the penalty of the distance from the direction under "box" (MOEA/D's)
# where the training rays lie: `layout_angles`
RAY_LAYOUTS = ("spread", "vertices")
# the three axis preferences, the simplex's vertices, as (theta, phi): evade only, target
# only, obstacle only (`mofql.preference.AXES`)
AXIS_ANGLES = tuple(AXES.values())
# how a served preference reads the tables: `served_directions`
SERVING_RULES = ("preference", "nearest_ray")


# ---------------------------------------------------------------------------------------
# compiled kernels (no validation; rows [0, n) of a buffer are the set)
#
# Sets of points are read either as an (n, 3) array or as three columns xs, ys, zs (the
# layout the training loop keeps its candidates in, so that distance loops vectorise).
# Small sets use the simplest fast thing (online insertion, O(n * |ND|)); large ones the
# O(n log n) sweeps: non-dominated filtering in x-descending order against a Fenwick tree
# of the largest z per y-rank, hypervolume in z-descending order against a 2-D staircase
# kept in a Fenwick tree of x-ranks (a balanced structure: no front makes it quadratic).
# ---------------------------------------------------------------------------------------

# below these many points the quadratic kernels are faster (measured: benchmarks/)
SMALL_ND = 64
SMALL_HV = 160


@njit(cache=True)
def _nd_online(xs, ys, zs, n, keep, kept, kept_x, kept_y, kept_z) -> None:
    """`keep[:n]`: the points that no other dominates, of exact duplicates the first.
    Online insertion into the running ND set, whose indices and coordinates are kept
    contiguous in the scratch `kept*` (n entries each), in one pass over it: a new point
    that dominates some kept points cannot itself be covered by another kept point (the
    kept points are mutually non-dominated)."""
    m = 0
    for i in range(n):
        x = xs[i]
        y = ys[i]
        z = zs[i]
        keep[i] = True
        s = 0
        while s < m:
            if kept_x[s] >= x and kept_y[s] >= y and kept_z[s] >= z:
                keep[i] = False
                break
            if x >= kept_x[s] and y >= kept_y[s] and z >= kept_z[s]:
                keep[kept[s]] = False
                m -= 1
                kept[s] = kept[m]
                kept_x[s] = kept_x[m]
                kept_y[s] = kept_y[m]
                kept_z[s] = kept_z[m]
            else:
                s += 1
        if keep[i]:
            kept[m] = i
            kept_x[m] = x
            kept_y[m] = y
            kept_z[m] = z
            m += 1


@njit(cache=True)
def _fenwick_max_update(tree, r, value) -> None:
    i = r + 1
    while i < tree.shape[0]:
        if tree[i] < value:
            tree[i] = value
        i += i & -i


@njit(cache=True)
def _fenwick_max_query(tree, r) -> float:
    """The largest value stored at ranks 0..r."""
    best = -np.inf
    i = r + 1
    while i > 0:
        if tree[i] > best:
            best = tree[i]
        i -= i & -i
    return best


@njit(cache=True)
def _nd_sweep(work, n) -> None:
    """`work.keep[:n]` of the set `work.xs, ys, zs[:n]` as `_nd_online`, in O(n log n).
    `order_x` lists the points by x descending, `order_y` by y descending, ties by index
    ascending (radix-sorted); `rank` (n ints) and `tree` (n + 1 floats) are scratch. A
    point is dominated when a point of larger x has y and z at least its own: the tree
    answers "largest z among processed points with y >= y0". Points of equal x are settled
    among themselves as a 2-D problem: by y, then z, descending, each against the largest
    z before it."""
    xs, ys, zs, keep, rank = work.xs, work.ys, work.zs, work.keep, work.rank
    order_x, order_y = work.order_x, work.order_y
    keys, work_order, work_keys, histogram = (
        work.keys,
        work.work_order,
        work.work_keys,
        work.histogram,
    )
    _radix_order_desc(xs, n, order_x, keys, work_order, work_keys, histogram)
    _radix_order_desc(ys, n, order_y, keys, work_order, work_keys, histogram)
    r = -1
    previous = np.nan
    for t in range(n):
        i = order_y[t]
        if t == 0 or ys[i] != previous:
            r += 1
            previous = ys[i]
        rank[i] = r
    tree = work.tree[: r + 2]
    tree[:] = -np.inf
    t = 0
    while t < n:
        x = xs[order_x[t]]
        end = t + 1
        while end < n and xs[order_x[end]] == x:
            end += 1
        for u in range(t, end):
            i = order_x[u]
            keep[i] = _fenwick_max_query(tree, rank[i]) < zs[i]
        if 1 < end - t <= 16:
            for u in range(t, end):  # a few: pair by pair
                i = order_x[u]
                for w in range(t, end):
                    k = order_x[w]
                    if k == i or ys[k] < ys[i] or zs[k] < zs[i]:
                        continue
                    if ys[k] > ys[i] or zs[k] > zs[i] or k < i:
                        keep[i] = False
                        break
        elif end - t > 16:
            # the group, in index order, reordered by (y, z) descending, ties by index
            group = order_x[t:end]
            _radix_sort(zs, end - t, group, True, keys, work_order, work_keys, histogram)
            _radix_sort(ys, end - t, group, True, keys, work_order, work_keys, histogram)
            highest_z = -np.inf
            for u in range(end - t):
                i = group[u]
                if zs[i] <= highest_z:
                    keep[i] = False
                highest_z = max(highest_z, zs[i])
        for u in range(t, end):
            i = order_x[u]
            if keep[i]:
                _fenwick_max_update(tree, rank[i], zs[i])
        t = end


@njit(cache=True)
def _radix_sort(values, n, order, descending, keys, work_order, work_keys, histogram) -> None:
    """Sort the permutation `order[:n]` stably by `values[order]` (descending or
    ascending): an LSD radix sort on 8-bit digits of the order-preserving integer image of
    each float (O(n), no data-dependent branches); digits all keys share are skipped."""
    histogram[:, :] = 0
    bits = values.view(np.uint64)
    sign = np.uint64(0x8000000000000000)
    for t in range(n):
        b = bits[order[t]]
        if b == sign:  # -0.0 sorts as the +0.0 it equals
            b = np.uint64(0)
        # ascending image: negative floats flip every bit, positive ones set the sign bit
        key = ~b if b & sign else b | sign
        if descending:
            key = ~key
        keys[t] = key
        for digit in range(8):
            histogram[digit, (key >> np.uint64(8 * digit)) & np.uint64(0xFF)] += 1
    source_order, target_order = order, work_order
    source_keys, target_keys = keys, work_keys
    for digit in range(8):
        counts = histogram[digit]
        first = (source_keys[0] >> np.uint64(8 * digit)) & np.uint64(0xFF)
        if counts[first] == n:
            continue  # every key has this digit: the pass would not move anything
        total = 0
        for b in range(256):
            c = counts[b]
            counts[b] = total
            total += c
        shift = np.uint64(8 * digit)
        for t in range(n):
            key = source_keys[t]
            b = (key >> shift) & np.uint64(0xFF)
            position = counts[b]
            counts[b] = position + 1
            target_keys[position] = key
            target_order[position] = source_order[t]
        source_order, target_order = target_order, source_order
        source_keys, target_keys = target_keys, source_keys
    if source_order is not order:
        order[:n] = source_order[:n]


@njit(cache=True)
def _radix_order_desc(values, n, order, keys, work_order, work_keys, histogram) -> None:
    """`order[:n]`: indices of `values[:n]` by value descending, ties by index ascending."""
    for i in range(n):
        order[i] = i
    _radix_sort(values, n, order, True, keys, work_order, work_keys, histogram)


class SetScratch(NamedTuple):
    """Work buffers of the set kernels, allocated once (`new_set_scratch`) and reused, so
    that a training step allocates nothing. A set of up to `size` points is held as three
    columns (`xs, ys, zs`, so that distance loops vectorise) with an integer label per
    point (the action of each point of a rule's union); `non_dominated_columns` marks its
    ND points in `keep` and compacts them, labels along, into `kept_*`. The rest is what
    the ND filter, the choice of every ray (`preferred_per_ray`) and the hypervolume of a
    set of up to `n_rays` points (`hypervolume_sorted_rows`) need."""

    xs: np.ndarray  # (size,) the set
    ys: np.ndarray
    zs: np.ndarray
    labels: np.ndarray  # (size,) int64, carried along by the compaction
    keep: np.ndarray  # (size,) bool: the points that stay
    kept_x: np.ndarray  # (size,) the points that stay, compacted in order
    kept_y: np.ndarray
    kept_z: np.ndarray
    kept_labels: np.ndarray
    order_x: np.ndarray  # (size,) int64: sort orders and the radix sort's scratch
    order_y: np.ndarray
    work_order: np.ndarray
    keys: np.ndarray  # (size,) uint64
    work_keys: np.ndarray
    histogram: np.ndarray  # (8, 256) int64
    rank: np.ndarray  # (size,) int64, and the Fenwick tree (size + 1,) of the ND sweep
    tree: np.ndarray
    distance: np.ndarray  # per ray: the running best of `_closest_per_ray`
    projection: np.ndarray
    bounds: np.ndarray  # (2, 3): a set's ideal and nadir
    chosen: np.ndarray  # (n_rays,) int64: the point each ray picks
    hv_order: np.ndarray  # (n_rays,) int64 and two (n_rays,): `hypervolume_sorted_rows`'s
    hv_x: np.ndarray
    hv_y: np.ndarray


@njit(cache=True)
def new_set_scratch(size: int, n_rays: int) -> SetScratch:
    """Buffers for sets of up to `size` points and for `n_rays` rays (`size >= n_rays`)."""
    return SetScratch(
        xs=np.empty(size),
        ys=np.empty(size),
        zs=np.empty(size),
        labels=np.empty(size, dtype=np.int64),
        keep=np.empty(size, dtype=np.bool_),
        kept_x=np.empty(size),
        kept_y=np.empty(size),
        kept_z=np.empty(size),
        kept_labels=np.empty(size, dtype=np.int64),
        order_x=np.empty(size, dtype=np.int64),
        order_y=np.empty(size, dtype=np.int64),
        work_order=np.empty(size, dtype=np.int64),
        keys=np.empty(size, dtype=np.uint64),
        work_keys=np.empty(size, dtype=np.uint64),
        histogram=np.empty((8, 256), dtype=np.int64),
        rank=np.empty(size, dtype=np.int64),
        tree=np.empty(size + 1),
        distance=np.empty(size),
        projection=np.empty(size),
        bounds=np.empty((2, 3)),
        chosen=np.empty(n_rays, dtype=np.int64),
        hv_order=np.empty(n_rays, dtype=np.int64),
        hv_x=np.empty(n_rays),
        hv_y=np.empty(n_rays),
    )


@njit(cache=True, inline="always")
def _nd_columns(work: SetScratch, n: int) -> None:
    """`work.keep[:n]` of the set `work.xs, ys, zs[:n]`: online below `SMALL_ND` points,
    else the sweep."""
    xs, ys, zs = work.xs, work.ys, work.zs
    if n < SMALL_ND:
        _nd_online(xs, ys, zs, n, work.keep, work.order_x, work.kept_x, work.kept_y, work.kept_z)
        return
    _nd_sweep(work, n)


@njit(cache=True, inline="always")
def keep_marked(work: SetScratch, n: int, xs, ys, zs, labels) -> int:
    """Compact the points `j < n` of the columns `xs, ys, zs` (and their `labels`) that
    `work.keep[j]` marks, in order, into `work.kept_*`; returns how many. The columns may
    be `work.kept_*` themselves: the copy runs forward."""
    m = 0
    for j in range(n):
        if work.keep[j]:
            work.kept_x[m] = xs[j]
            work.kept_y[m] = ys[j]
            work.kept_z[m] = zs[j]
            work.kept_labels[m] = labels[j]
            m += 1
    return m


@njit(cache=True, inline="always")
def non_dominated_columns(work: SetScratch, n: int) -> int:
    """ND of the set `work.xs, ys, zs[:n]` (the ND operator), compacted in order, labels
    along, into `work.kept_*`; returns its size (`work.keep[:n]` tells which points
    stayed)."""
    _nd_columns(work, n)
    return keep_marked(work, n, work.xs, work.ys, work.zs, work.labels)


@njit(cache=True, inline="always")
def kept_rows(work: SetScratch, m: int, out) -> None:
    """`out[:m]` (rows of 3) <- the compacted set `work.kept_*[:m]`."""
    for j in range(m):
        out[j, 0] = work.kept_x[j]
        out[j, 1] = work.kept_y[j]
        out[j, 2] = work.kept_z[j]


@njit(cache=True)
def order_desc_small(values, n, order) -> None:
    """`order[:n]`: indices by `values` descending, ties by index ascending (insertion
    sort: for the few points of one Q-set)."""
    for a in range(n):
        key = values[a]
        b = a - 1
        while b >= 0 and values[order[b]] < key:
            order[b + 1] = order[b]
            b -= 1
        order[b + 1] = a


@njit(cache=True)
def hypervolume_rows(points, n, reference) -> float:
    """Exact hypervolume of a small set `points[:n]` w.r.t. `reference` (allocating)."""
    order = np.argsort(-points[:n, 2], kind="mergesort")
    return hypervolume_sorted_rows(points, n, reference, order, np.empty(n), np.empty(n))


@njit(cache=True)
def hypervolume_sorted_rows(points, n, reference, order, sx, sy) -> float:
    """Exact hypervolume of a small set `points[:n]` w.r.t. `reference`, given its rows in
    z-descending `order`: a sweep over the third objective keeping the 2-D staircase of the
    first two in a flat array, x ascending and y descending (`sx`, `sy`: scratch of n
    entries). Its area `sum_i (x_i - x_{i-1}) y_i` changes by each insertion's and removal's
    share, as in `_hypervolume_sweep`."""
    m = 0
    volume = 0.0
    area = 0.0
    r2 = reference[2]
    for t in range(n):
        i = order[t]
        z = points[i, 2] - r2
        if z <= 0.0:
            break
        x = points[i, 0] - reference[0]
        y = points[i, 1] - reference[1]
        if x > 0.0 and y > 0.0:
            # the first step at or right of x (binary search)
            lo = 0
            hi = m
            while lo < hi:
                mid = (lo + hi) // 2
                if sx[mid] < x:
                    lo = mid + 1
                else:
                    hi = mid
            succ = lo
            y_right = sy[succ] if succ < m else 0.0
            if succ == m or y_right < y:
                first = succ  # the steps [first, succ) left of x that the point covers
                while first > 0 and sy[first - 1] <= y:
                    first -= 1
                    x_left = sx[first - 1] if first > 0 else 0.0
                    area -= (sx[first] - x_left) * (sy[first] - y_right)
                x_left = sx[first - 1] if first > 0 else 0.0
                area += (x - x_left) * (y - y_right)
                shift = 1 - (succ - first)  # net change of the array's length
                if shift > 0:
                    for k in range(m - 1, succ - 1, -1):
                        sx[k + 1] = sx[k]
                        sy[k + 1] = sy[k]
                elif shift < 0:
                    for k in range(succ, m):
                        sx[k + shift] = sx[k]
                        sy[k + shift] = sy[k]
                sx[first] = x
                sy[first] = y
                m += shift
        z_next = points[order[t + 1], 2] - r2 if t + 1 < n else 0.0
        volume += area * (z - max(z_next, 0.0))
    return volume


@njit(cache=True)
def _fenwick_add(tree, r, delta) -> None:
    i = r + 1
    while i < tree.shape[0]:
        tree[i] += delta
        i += i & -i


@njit(cache=True)
def _fenwick_first_at_least(tree, r, top) -> int:
    """The least present rank >= r, or -1: the (count below r + 1)-th present rank."""
    k = 1
    i = r
    while i > 0:
        k += tree[i]
        i -= i & -i
    position = 0
    step = top
    while step > 0:
        nxt = position + step
        if nxt < tree.shape[0] and tree[nxt] < k:
            position = nxt
            k -= tree[nxt]
        step //= 2
    return position if position < tree.shape[0] - 1 else -1


@njit(cache=True)
def _hypervolume_sweep(points, n, reference, order_z, rank_xy, x_by_rank, y_by_rank) -> float:
    """Exact hypervolume in O(n log n): points in z-descending order (`order_z`) enter the
    2-D staircase of (x, y), kept as the present ranks (by x, then y, ascending:
    `rank_xy`) in a Fenwick tree of counts, which finds where a point lands, with links to
    each present rank's neighbours, which give each insertion's and removal's change of
    area. The area of the staircase is `sum_i (x_i - x_{i-1}) y_i` over it, x ascending."""
    tree = np.zeros(n + 1, dtype=np.int64)
    before = np.full(n, -1, dtype=np.int64)  # neighbour ranks of each present rank
    after = np.full(n, -1, dtype=np.int64)
    top = 1
    while top * 2 <= n:
        top *= 2
    last = -1  # the present rank of largest x
    area = 0.0
    volume = 0.0
    r2 = reference[2]
    for t in range(n):
        i = order_z[t]
        z = points[i, 2] - r2
        if z <= 0.0:
            break
        x = points[i, 0] - reference[0]
        y = points[i, 1] - reference[1]
        if x > 0.0 and y > 0.0:
            r = rank_xy[i]
            succ = _fenwick_first_at_least(tree, r, top)
            y_right = y_by_rank[succ] if succ >= 0 else 0.0
            if succ < 0 or y_right < y:
                pred = before[succ] if succ >= 0 else last
                while pred >= 0 and y_by_rank[pred] <= y:  # steps the new point covers
                    left = before[pred]
                    x_left = x_by_rank[left] if left >= 0 else 0.0
                    area -= (x_by_rank[pred] - x_left) * (y_by_rank[pred] - y_right)
                    _fenwick_add(tree, pred, -1)
                    pred = left
                x_left = x_by_rank[pred] if pred >= 0 else 0.0
                area += (x - x_left) * (y - y_right)
                _fenwick_add(tree, r, 1)
                before[r] = pred
                after[r] = succ
                if pred >= 0:
                    after[pred] = r
                if succ >= 0:
                    before[succ] = r
                else:
                    last = r
        z_next = points[order_z[t + 1], 2] - r2 if t + 1 < n else 0.0
        volume += area * (z - max(z_next, 0.0))
    return volume


@njit(cache=True)
def _all_finite(points, n) -> bool:
    for i in range(n):
        for d in range(points.shape[1]):
            if not math.isfinite(points[i, d]):
                return False
    return True


@njit(cache=True)
def _non_dominated_of(points, n):
    """The ND rows of `points[:n]` (an (n, 3) array), in order, by the kernel that suits n."""
    if n < SMALL_ND:
        keep = np.empty(n, dtype=np.bool_)
        order = np.empty(n, dtype=np.int64)
        kept_x = np.empty(n)
        kept_y = np.empty(n)
        kept_z = np.empty(n)
        _nd_online(points[:, 0], points[:, 1], points[:, 2], n, keep, order, kept_x, kept_y, kept_z)
    else:
        work = new_set_scratch(n, 0)
        work.xs[:] = points[:n, 0]
        work.ys[:] = points[:n, 1]
        work.zs[:] = points[:n, 2]
        _nd_columns(work, n)
        keep = work.keep
    out = np.empty((keep[:n].sum(), 3))
    m = 0
    for i in range(n):
        if keep[i]:
            out[m] = points[i]
            m += 1
    return out


@njit(cache=True)
def _hypervolume_of(points, n, reference) -> float:
    """The hypervolume of `points[:n]` by the kernel that suits n."""
    if n < SMALL_HV:
        return hypervolume_rows(points, n, reference)
    keys = np.empty(n, dtype=np.uint64)
    work_order = np.empty(n, dtype=np.int64)
    work_keys = np.empty(n, dtype=np.uint64)
    histogram = np.empty((8, 256), dtype=np.int64)
    zs = np.ascontiguousarray(points[:n, 2])
    order_z = np.empty(n, dtype=np.int64)
    _radix_order_desc(zs, n, order_z, keys, work_order, work_keys, histogram)
    # ranks by x, then y, ascending: sort by y, then stably by x
    by_xy = np.arange(n)
    _radix_sort(
        np.ascontiguousarray(points[:n, 1]), n, by_xy, False, keys, work_order, work_keys, histogram
    )
    _radix_sort(
        np.ascontiguousarray(points[:n, 0]), n, by_xy, False, keys, work_order, work_keys, histogram
    )
    rank_xy = np.empty(n, dtype=np.int64)
    x_by_rank = np.empty(n)
    y_by_rank = np.empty(n)
    for t in range(n):
        i = by_xy[t]
        rank_xy[i] = t
        x_by_rank[t] = points[i, 0] - reference[0]
        y_by_rank[t] = points[i, 1] - reference[1]
    return _hypervolume_sweep(points, n, reference, order_z, rank_xy, x_by_rank, y_by_rank)


@njit(cache=True)
def _ray_distance(v0, v1, v2, d0, d1, d2):
    """`(|v|^2 sin^2 eta, v.d)` of the vector `v` and the unit ray direction `d`; the squared
    distance is computed from the component of v across the ray (|v|^2 - (v.d)^2 would
    cancel badly far along the ray)."""
    projection = v0 * d0 + v1 * d1 + v2 * d2
    w0 = v0 - projection * d0
    w1 = v1 - projection * d1
    w2 = v2 - projection * d2
    return w0 * w0 + w1 * w1 + w2 * w2, projection


@njit(cache=True)
def _closest_to_ray(points, n, reference, direction) -> int:
    """Index of the row of `points[:n]` nearest the ray from `reference` along the unit
    `direction`; ties go to the larger projection `v.d`, then to the lower index (the
    measure "ray" of `preferred_point_of`)."""
    return preferred_point_of(
        points[:, 0],
        points[:, 1],
        points[:, 2],
        n,
        RAY,
        reference,
        direction[0],
        direction[1],
        direction[2],
        np.zeros((2, 3)),
    )


@njit(cache=True)
def _closest_per_ray(xs, ys, zs, n, reference, directions_t, distance, projection, out) -> None:
    """`out[i]`: `_closest_to_ray` of every ray `i` over the columns `xs, ys, zs`, with the
    directions given as columns `directions_t` (3, H). Points outside, rays inside: each
    ray's running best is a branch-free select, so the inner loop vectorises
    (`distance`, `projection`: scratch of H entries)."""
    n_rays = directions_t.shape[1]
    dx = directions_t[0]
    dy = directions_t[1]
    dz = directions_t[2]
    for i in range(n_rays):
        distance[i] = np.inf
        projection[i] = -np.inf
        out[i] = -1
    for j in range(n):
        v0 = xs[j] - reference[0]
        v1 = ys[j] - reference[1]
        v2 = zs[j] - reference[2]
        for i in range(n_rays):
            d, p = _ray_distance(v0, v1, v2, dx[i], dy[i], dz[i])
            better = d < distance[i] or (d == distance[i] and p > projection[i])
            distance[i] = d if better else distance[i]
            projection[i] = p if better else projection[i]
            out[i] = j if better else out[i]


@njit(cache=True)
def set_bounds(xs, ys, zs, n, bounds) -> None:
    """`bounds[0]`: the ideal point of the set `xs, ys, zs[:n]` (the largest value of each
    objective), `bounds[1]`: its nadir (the least)."""
    bounds[0, 0] = bounds[1, 0] = xs[0]
    bounds[0, 1] = bounds[1, 1] = ys[0]
    bounds[0, 2] = bounds[1, 2] = zs[0]
    for j in range(1, n):
        bounds[0, 0] = max(bounds[0, 0], xs[j])
        bounds[0, 1] = max(bounds[0, 1], ys[j])
        bounds[0, 2] = max(bounds[0, 2], zs[j])
        bounds[1, 0] = min(bounds[1, 0], xs[j])
        bounds[1, 1] = min(bounds[1, 1], ys[j])
        bounds[1, 2] = min(bounds[1, 2], zs[j])


@njit(cache=True)
def _box_share(value, nadir, span) -> float:
    """`value` in the box `[nadir, nadir + span]` of one objective, 0 where it is flat."""
    return (value - nadir) / span if span > 0.0 else 0.0


@njit(cache=True)
def preferred_point_of(xs, ys, zs, n, measure, reference, d0, d1, d2, bounds) -> int:
    """Index of the point of the set `xs, ys, zs[:n]` (n >= 1) that the preference of the
    unit direction `d` picks under `measure` (`PREFERENCE_MEASURES`), with
    `w = d / sum(d)`; `bounds` holds the set's ideal and nadir (`set_bounds`), which
    "chebyshev" and "box" read.

    - RAY: least distance `|q - R| sin eta` to the ray from `reference`, ties to the larger
      projection `(q - R).d`;
    - LINEAR: largest `w.q`;
    - CHEBYSHEV: least `max_i w_i (z*_i - q_i)` with `z*` the ideal, ties to the larger
      `w.q`;
    - BOX: with `u` the point in the set's nadir-ideal box, the largest PBI score
      `u.d - PBI_PENALTY |u - (u.d) d|`.

    Remaining ties go to the lower index."""
    best = 0
    if measure == RAY:
        best_distance = np.inf
        best_projection = -np.inf
        for j in range(n):
            distance, projection = _ray_distance(
                xs[j] - reference[0], ys[j] - reference[1], zs[j] - reference[2], d0, d1, d2
            )
            if distance < best_distance or (
                distance == best_distance and projection > best_projection
            ):
                best = j
                best_distance = distance
                best_projection = projection
        return best
    total = d0 + d1 + d2
    w0 = d0 / total
    w1 = d1 / total
    w2 = d2 / total
    if measure == LINEAR:
        best_score = -np.inf
        for j in range(n):
            score = w0 * xs[j] + w1 * ys[j] + w2 * zs[j]
            if score > best_score:
                best = j
                best_score = score
        return best
    ideal0 = bounds[0, 0]
    ideal1 = bounds[0, 1]
    ideal2 = bounds[0, 2]
    if measure == CHEBYSHEV:
        best_gap = np.inf
        best_score = -np.inf
        for j in range(n):
            gap = max(w0 * (ideal0 - xs[j]), max(w1 * (ideal1 - ys[j]), w2 * (ideal2 - zs[j])))
            score = w0 * xs[j] + w1 * ys[j] + w2 * zs[j]
            if gap < best_gap or (gap == best_gap and score > best_score):
                best = j
                best_gap = gap
                best_score = score
        return best
    nadir0 = bounds[1, 0]
    nadir1 = bounds[1, 1]
    nadir2 = bounds[1, 2]
    span0 = ideal0 - nadir0
    span1 = ideal1 - nadir1
    span2 = ideal2 - nadir2
    best_score = -np.inf
    for j in range(n):
        u0 = _box_share(xs[j], nadir0, span0)
        u1 = _box_share(ys[j], nadir1, span1)
        u2 = _box_share(zs[j], nadir2, span2)
        along = u0 * d0 + u1 * d1 + u2 * d2
        e0 = u0 - along * d0
        e1 = u1 - along * d1
        e2 = u2 - along * d2
        score = along - PBI_PENALTY * math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
        if score > best_score:
            best = j
            best_score = score
    return best


@njit(cache=True)
def preferred_per_ray(
    xs, ys, zs, n, measure, reference, directions_t, distance, projection, bounds, out
) -> None:
    """`out[i]`: `preferred_point_of` of every ray `i` (directions as columns
    `directions_t` (3, H)) over the set `xs, ys, zs[:n]`. "ray" takes the vectorised
    `_closest_per_ray` (same choices); the other measures read the set's bounds, found
    once into the scratch `bounds` (2, 3), and score the set per ray."""
    if measure == RAY:
        _closest_per_ray(xs, ys, zs, n, reference, directions_t, distance, projection, out)
        return
    set_bounds(xs, ys, zs, n, bounds)
    for i in range(directions_t.shape[1]):
        out[i] = preferred_point_of(
            xs,
            ys,
            zs,
            n,
            measure,
            reference,
            directions_t[0, i],
            directions_t[1, i],
            directions_t[2, i],
            bounds,
        )


# ---------------------------------------------------------------------------------------
# public, validated functions
# ---------------------------------------------------------------------------------------


def _as_points(points, name: str = "points") -> np.ndarray:
    array = np.asarray(points, dtype=np.float64)
    if array.ndim == 1 and array.shape[0] == N_OBJECTIVES:
        array = array.reshape(1, N_OBJECTIVES)
    if array.ndim != 2 or array.shape[1] != N_OBJECTIVES:
        raise ValueError(
            f"{name} must be an (n, 3) array of objective vectors, got shape {array.shape}"
        )
    array = np.ascontiguousarray(array)
    if not _all_finite(array, array.shape[0]):
        raise ValueError(f"{name} must be finite: found NaN or infinite values")
    return array


def _as_vector(vector, name: str) -> np.ndarray:
    array = np.asarray(vector, dtype=np.float64)
    if array.shape != (N_OBJECTIVES,):
        raise ValueError(f"{name} must be a vector of 3 values, got shape {array.shape}")
    if not (math.isfinite(array[0]) and math.isfinite(array[1]) and math.isfinite(array[2])):
        raise ValueError(f"{name} must be finite: found NaN or infinite values")
    return array


def non_dominated(points) -> np.ndarray:
    """The rows of `points` (an `(n, 3)` array) that no other row dominates, maximising
    every objective, in their input order; exact duplicates appear once."""
    array = _as_points(points)
    return _non_dominated_of(array, array.shape[0])


def hypervolume(points, reference) -> float:
    """Exact hypervolume of `points` with respect to `reference`: the volume of the union
    of the boxes `[reference, q]`. Points that do not dominate `reference` add nothing."""
    array = _as_points(points)
    return float(_hypervolume_of(array, array.shape[0], _as_vector(reference, "reference")))


def ray_direction(theta: float, phi: float) -> np.ndarray:
    """Unit direction `(sin t cos p, sin t sin p, cos t)` of the ray with spherical angles
    `theta`, `phi` in [0, pi/2] (`mofql.preference.angle`: within its tolerance of a bound
    is the bound): `theta = pi/2, phi = 0` is objective 1 alone, `theta = pi/2, phi = pi/2`
    objective 2 alone, `theta = 0` objective 3 alone."""
    theta = angle(theta, "theta")
    phi = angle(phi, "phi")
    return np.array(
        [math.sin(theta) * math.cos(phi), math.sin(theta) * math.sin(phi), math.cos(theta)]
    )


def ray_angles(n_rays: int) -> np.ndarray:
    """The default `(theta, phi)` of `n_rays` rays spread evenly over the positive octant:
    an equal-area spiral (Fibonacci) lattice. Ray `i` has `cos(theta_i) = 1 - (i + 1/2)/H`
    (equal steps in `cos(theta)` are equal areas on the sphere) and
    `phi_i = (pi/2) * frac(i * g)` with `g = (sqrt 5 - 1)/2`, the golden-ratio step."""
    if isinstance(n_rays, bool) or not isinstance(n_rays, int | np.integer) or n_rays < 1:
        raise ValueError(f"the number of rays must be a positive integer, got {n_rays!r}")
    i = np.arange(n_rays, dtype=np.float64)
    theta = np.arccos(1.0 - (i + 0.5) / n_rays)
    phi = (math.pi / 2) * np.mod(i * GOLDEN_FRACTION, 1.0)
    return np.column_stack([theta, phi])


def layout_angles(n_rays: int, layout: str = "spread") -> np.ndarray:
    """The `(theta, phi)` of `n_rays` training rays laid out by `layout`: "spread" is
    `ray_angles(n_rays)`; "vertices" the three axis preferences (`AXIS_ANGLES`: evade
    only, target only, obstacle only) first, then `ray_angles(n_rays - 3)`, so that every
    served axis preference is a trained ray (docs/algorithm.md, "Ray layout and serving")."""
    if layout not in RAY_LAYOUTS:
        raise ValueError(f"layout must be one of {', '.join(RAY_LAYOUTS)}, got {layout!r}")
    if layout == "spread":
        return ray_angles(n_rays)
    if isinstance(n_rays, bool) or not isinstance(n_rays, int | np.integer) or n_rays < 3:
        raise ValueError(f"the vertices layout needs at least 3 rays, got {n_rays!r}")
    vertices = np.array(AXIS_ANGLES)
    return vertices if n_rays == 3 else np.vstack([vertices, ray_angles(n_rays - 3)])


def served_directions(directions, rays, serving: str = "preference") -> np.ndarray:
    """The direction that serves each preference direction (rows of `directions`) under
    `serving`: "preference" the direction itself; "nearest_ray" the row of `rays` (the
    training rays' unit directions) at the least angle from it, ties to the first, so that
    a served policy is one that training bootstrapped its values under."""
    if serving not in SERVING_RULES:
        raise ValueError(f"serving must be one of {', '.join(SERVING_RULES)}, got {serving!r}")
    directions = np.asarray(directions, dtype=np.float64).reshape(-1, 3)
    if serving == "preference":
        return directions
    rays = np.asarray(rays, dtype=np.float64).reshape(-1, 3)
    return rays[np.argmax(directions @ rays.T, axis=1)]


def directions_of(angles) -> np.ndarray:
    """Unit directions, one row per `(theta, phi)` row of `angles`."""
    angles = np.asarray(angles, dtype=np.float64).reshape(-1, 2)
    return np.array([ray_direction(theta, phi) for theta, phi in angles]).reshape(-1, 3)


def ray_directions(n_rays: int) -> np.ndarray:
    """Unit directions `(H, 3)` of the default `H` rays (see `ray_angles`)."""
    return directions_of(ray_angles(n_rays))


def closest_to_ray(points, reference, theta: float, phi: float) -> int:
    """Index of the row of `points` closest to the ray `(theta, phi)` from `reference`:
    least distance `|v| sin(eta)` with `v = q - reference`; ties go to the larger `v.d`."""
    array = _as_points(points)
    if array.shape[0] == 0:
        raise ValueError("points must hold at least one row")
    direction = ray_direction(theta, phi)
    return int(
        _closest_to_ray(array, array.shape[0], _as_vector(reference, "reference"), direction)
    )


def preferred_point(points, reference, theta: float, phi: float, measure: str = "ray") -> int:
    """Index of the row of `points` that the preference `(theta, phi)` picks under
    `measure`, one of `PREFERENCE_MEASURES` (see `preferred_point_of`; `reference` is read by
    "ray" alone). `measure="ray"` is `closest_to_ray`."""
    array = _as_points(points)
    if array.shape[0] == 0:
        raise ValueError("points must hold at least one row")
    if measure not in PREFERENCE_MEASURES:
        raise ValueError(
            f"measure must be one of {', '.join(PREFERENCE_MEASURES)}, got {measure!r}"
        )
    d = ray_direction(theta, phi)
    xs, ys, zs = (np.ascontiguousarray(array[:, k]) for k in range(N_OBJECTIVES))
    n = array.shape[0]
    bounds = np.empty((2, N_OBJECTIVES))
    set_bounds(xs, ys, zs, n, bounds)
    code = PREFERENCE_MEASURES.index(measure)
    reference = _as_vector(reference, "reference")
    return int(preferred_point_of(xs, ys, zs, n, code, reference, d[0], d[1], d[2], bounds))


def oplus(U, V) -> np.ndarray:
    """`U (+) V`: every row of `U` added to every row of `V` (a vector is a one-row set),
    rows ordered by `U` first: `[U_0 + V_0, U_0 + V_1, ..., U_1 + V_0, ...]`."""
    u = _as_points(U, "U")
    v = _as_points(V, "V")
    return (u[:, None, :] + v[None, :, :]).reshape(-1, N_OBJECTIVES)


def ominus(U, V) -> np.ndarray:
    """`U (-) V`: every row of `V` subtracted from every row of `U`, ordered like `oplus`."""
    u = _as_points(U, "U")
    v = _as_points(V, "V")
    return (u[:, None, :] - v[None, :, :]).reshape(-1, N_OBJECTIVES)
