"""Pareto operators of the paper, for three maximised objectives.

The public functions validate their input and call compiled kernels (the `_`-prefixed
functions below); the training loop calls the same kernels directly, without the checks.

- `non_dominated(points)`: the ND operator (duplicates collapse to one row).
- `hypervolume(points, reference)`: the exact 3-D hypervolume (volume of the union of the
  boxes `[reference, q]`).
- `ray_direction(theta, phi)`, `ray_directions(H)`: the sampling rays of section 3.3.
- `closest_to_ray(points, reference, theta, phi)`: the point a ray selects.
- `oplus(U, V)`, `ominus(U, V)`: the set operators of eqs. (suanzi) and (oplus2).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

N_OBJECTIVES = 3
GOLDEN_FRACTION = (math.sqrt(5.0) - 1.0) / 2.0


# ---------------------------------------------------------------------------------------
# compiled kernels (no validation; rows [0, n) of a buffer are the set)
# ---------------------------------------------------------------------------------------


@njit(cache=True)
def _dominates_or_equals(a, b) -> bool:
    """True when `a >= b` in every objective (so `a` dominates `b` or equals it)."""
    return a[0] >= b[0] and a[1] >= b[1] and a[2] >= b[2]


@njit(cache=True)
def _non_dominated_mask(points, n):
    """Mask of the rows of `points[:n]` that no other row dominates; of exact duplicates
    only the first is kept. Online insertion into the running ND set: O(n * |ND|)."""
    keep = np.zeros(n, dtype=np.bool_)
    kept = np.empty(n, dtype=np.int64)
    m = 0
    for i in range(n):
        p = points[i]
        covered = False
        for s in range(m):
            if _dominates_or_equals(points[kept[s]], p):
                covered = True
                break
        if covered:
            continue
        s = 0
        while s < m:
            if _dominates_or_equals(p, points[kept[s]]):
                keep[kept[s]] = False
                m -= 1
                kept[s] = kept[m]
            else:
                s += 1
        kept[m] = i
        m += 1
        keep[i] = True
    return keep


@njit(cache=True)
def _hypervolume(points, n, reference) -> float:
    """Exact hypervolume of `points[:n]` w.r.t. `reference`: a sweep over the third
    objective (descending) keeping the 2-D staircase of the first two objectives."""
    if n == 0:
        return 0.0
    z = np.empty(n)
    for i in range(n):
        z[i] = points[i, 2]
    order = np.argsort(-z)
    # staircase of (x, y) relative to the reference, sorted by x descending / y ascending
    sx = np.empty(n)
    sy = np.empty(n)
    m = 0
    volume = 0.0
    r0 = reference[0]
    r1 = reference[1]
    r2 = reference[2]
    area = 0.0
    for idx in range(n):
        p = points[order[idx]]
        x = p[0] - r0
        y = p[1] - r1
        if x > 0.0 and y > 0.0 and p[2] > r2:
            dominated = False
            for s in range(m):
                if sx[s] >= x and sy[s] >= y:
                    dominated = True
                    break
            if not dominated:
                # drop the steps that (x, y) covers, then insert it keeping x descending
                w = 0
                for s in range(m):
                    if not (x >= sx[s] and y >= sy[s]):
                        sx[w] = sx[s]
                        sy[w] = sy[s]
                        w += 1
                m = w
                pos = 0
                while pos < m and sx[pos] > x:
                    pos += 1
                for s in range(m, pos, -1):
                    sx[s] = sx[s - 1]
                    sy[s] = sy[s - 1]
                sx[pos] = x
                sy[pos] = y
                m += 1
                area = 0.0
                previous_y = 0.0
                for s in range(m):
                    area += sx[s] * (sy[s] - previous_y)
                    previous_y = sy[s]
        z_next = points[order[idx + 1], 2] if idx + 1 < n else r2
        if z_next < r2:
            z_next = r2
        height = p[2] - z_next
        if height > 0.0:
            volume += area * height
    return volume


@njit(cache=True)
def _closest_to_ray(points, n, reference, direction) -> int:
    """Index of the row of `points[:n]` nearest the ray from `reference` along the unit
    `direction`; ties go to the larger projection `v.d`, then to the lower index."""
    best = -1
    best_distance = np.inf
    best_projection = -np.inf
    for j in range(n):
        v0 = points[j, 0] - reference[0]
        v1 = points[j, 1] - reference[1]
        v2 = points[j, 2] - reference[2]
        projection = v0 * direction[0] + v1 * direction[1] + v2 * direction[2]
        # squared norm of the component of v across the ray (|v|^2 sin^2 eta), computed
        # from the component itself: |v|^2 - (v.d)^2 cancels badly far along the ray
        w0 = v0 - projection * direction[0]
        w1 = v1 - projection * direction[1]
        w2 = v2 - projection * direction[2]
        distance = w0 * w0 + w1 * w1 + w2 * w2
        if distance < best_distance or (distance == best_distance and projection > best_projection):
            best = j
            best_distance = distance
            best_projection = projection
    return best


@njit(cache=True)
def _prune_to_rays(points, n, reference, directions, out) -> int:
    """The paper's uniform sampling: of `points[:n]`, keep for each ray the point closest
    to it (a point chosen by several rays once), in their original order, into `out`.
    Returns the number of rows written."""
    chosen = np.zeros(n, dtype=np.bool_)
    for i in range(directions.shape[0]):
        chosen[_closest_to_ray(points, n, reference, directions[i])] = True
    k = 0
    for j in range(n):
        if chosen[j]:
            out[k, 0] = points[j, 0]
            out[k, 1] = points[j, 1]
            out[k, 2] = points[j, 2]
            k += 1
    return k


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
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be finite: found NaN or infinite values")
    return np.ascontiguousarray(array)


def _as_vector(vector, name: str) -> np.ndarray:
    array = np.asarray(vector, dtype=np.float64)
    if array.shape != (N_OBJECTIVES,):
        raise ValueError(f"{name} must be a vector of 3 values, got shape {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be finite: found NaN or infinite values")
    return array


def _check_angle(value: float, name: str) -> float:
    value = float(value)
    if not math.isfinite(value) or not 0.0 <= value <= math.pi / 2:
        raise ValueError(f"{name} must be an angle in [0, pi/2], got {value!r}")
    return value


def non_dominated(points) -> np.ndarray:
    """The rows of `points` (an `(n, 3)` array) that no other row dominates, maximising
    every objective, in their input order; exact duplicates appear once."""
    array = _as_points(points)
    return array[_non_dominated_mask(array, array.shape[0])]


def hypervolume(points, reference) -> float:
    """Exact hypervolume of `points` with respect to `reference`: the volume of the union
    of the boxes `[reference, q]`. Points that do not dominate `reference` add nothing."""
    array = _as_points(points)
    return float(_hypervolume(array, array.shape[0], _as_vector(reference, "reference")))


def ray_direction(theta: float, phi: float) -> np.ndarray:
    """Unit direction `(sin t cos p, sin t sin p, cos t)` of the ray with spherical angles
    `theta`, `phi` in [0, pi/2]: `theta = pi/2, phi = 0` is objective 1 alone,
    `theta = pi/2, phi = pi/2` objective 2 alone, `theta = 0` objective 3 alone."""
    theta = _check_angle(theta, "theta")
    phi = _check_angle(phi, "phi")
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
