from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from mofql.pareto import (
    SMALL_HV,
    SMALL_ND,
    _closest_per_ray,
    _closest_to_ray,
    _radix_order_desc,
    closest_to_ray,
    directions_of,
    hypervolume,
    hypervolume_rows,
    layout_angles,
    non_dominated,
    ominus,
    oplus,
    ray_angles,
    ray_direction,
    ray_directions,
    served_directions,
)
from mofql.synthetic import KINDS, synthetic_points

# --- brute-force definitions ---


def brute_non_dominated(points: np.ndarray) -> np.ndarray:
    keep = []
    for i, p in enumerate(points):
        dominated = any(np.all(q >= p) and np.any(q > p) for q in points)
        duplicate = any(np.array_equal(points[j], p) for j in range(i))
        if not dominated and not duplicate:
            keep.append(i)
    return points[keep]


def brute_hypervolume(points: np.ndarray, reference: np.ndarray) -> float:
    """Exact volume of the union of boxes, cell by cell of the grid of all coordinates."""
    pts = [p for p in points if np.all(p > reference)]
    if not pts:
        return 0.0
    pts = np.array(pts)
    axes = [np.unique(np.concatenate([[reference[d]], pts[:, d]])) for d in range(3)]
    volume = 0.0
    for i, j, k in itertools.product(*(range(len(a) - 1) for a in axes)):
        upper = np.array([axes[0][i + 1], axes[1][j + 1], axes[2][k + 1]])
        if np.any(np.all(pts >= upper, axis=1)):
            volume += np.prod(upper - np.array([axes[0][i], axes[1][j], axes[2][k]]))
    return volume


small_int_points = arrays(
    np.float64, st.tuples(st.integers(1, 12), st.just(3)), elements=st.integers(-3, 3)
)
float_points = arrays(
    np.float64,
    st.tuples(st.integers(1, 10), st.just(3)),
    elements=st.floats(-5, 5, allow_nan=False, width=32),
)
points_strategy = st.one_of(small_int_points, float_points)
large_points = st.one_of(
    arrays(
        np.float64,
        st.tuples(st.integers(min(SMALL_ND, SMALL_HV), SMALL_HV + 100), st.just(3)),
        elements=st.integers(-4, 4),
    ),
    arrays(
        np.float64,
        st.tuples(st.integers(min(SMALL_ND, SMALL_HV), SMALL_HV + 100), st.just(3)),
        elements=st.floats(-5, 5, allow_nan=False, width=16),
    ),
)


def vectorised_non_dominated(points: np.ndarray) -> np.ndarray:
    """The definition, O(n^2) in numpy: dominated by another row, or a later duplicate."""
    ge = np.all(points[None, :, :] >= points[:, None, :], axis=2)  # [i, j]: j >= i
    gt = np.any(points[None, :, :] > points[:, None, :], axis=2)
    earlier = np.tri(len(points), k=-1, dtype=bool)  # [i, j]: j < i
    drop = np.any(ge & (gt | earlier), axis=1)
    return points[~drop]


# --- the paper's worked examples ---


def test_example_2_value_of_s1_keeps_the_two_non_dominated_returns():
    candidates = np.array([[4.8, 3.6, 2.6], [5.4, 3.8, 5.8], [7.2, 3.4, 6.0]])
    np.testing.assert_array_equal(non_dominated(candidates), [[5.4, 3.8, 5.8], [7.2, 3.4, 6.0]])


def test_vector_oplus_set_example():
    np.testing.assert_array_equal(
        oplus([1, 2, 4], [[2, 3, 1], [3, 5, 2], [2, 2, 1]]),
        [[3, 5, 5], [4, 7, 6], [3, 4, 5]],
    )


def test_set_oplus_set_example():
    u = [[12, 2, 3], [9, 7, 5]]
    v = [[3, 13, 2], [6, 9, 8], [4, 4, 10]]
    np.testing.assert_array_equal(
        oplus(u, v),
        [[15, 15, 5], [18, 11, 11], [16, 6, 13], [12, 20, 7], [15, 16, 13], [13, 11, 15]],
    )


def test_ominus_is_rowwise_difference():
    np.testing.assert_array_equal(
        ominus([[5, 5, 5]], [[1, 2, 3], [0, 0, 1]]), [[4, 3, 2], [5, 5, 4]]
    )


def test_single_point_hypervolume_is_the_papers_product():
    for q in ([12, 3, 2], [9, 7, 5], [6, 9, 8], [1, 1, 14]):
        assert hypervolume([q], [0, 0, 0]) == pytest.approx(np.prod(q))


# --- properties against the definitions ---


@settings(max_examples=300, deadline=None)
@given(points_strategy)
def test_non_dominated_matches_brute_force(points):
    np.testing.assert_array_equal(non_dominated(points), brute_non_dominated(points))


@settings(max_examples=300, deadline=None)
@given(points_strategy)
def test_hypervolume_matches_union_of_boxes(points):
    reference = np.array([-4.0, -4.0, -4.0])
    assert hypervolume(points, reference) == pytest.approx(
        brute_hypervolume(points, reference), rel=1e-9, abs=1e-9
    )


@settings(max_examples=200, deadline=None)
@given(points_strategy, st.data())
def test_adding_a_dominated_point_leaves_hypervolume_unchanged(points, data):
    reference = np.array([-6.0, -6.0, -6.0])
    row = points[data.draw(st.integers(0, len(points) - 1))]
    shrink = data.draw(st.floats(0.0, 1.0))
    dominated = reference + (row - reference) * shrink
    assert hypervolume(np.vstack([points, dominated]), reference) == pytest.approx(
        hypervolume(points, reference), rel=1e-12, abs=1e-12
    )


@settings(max_examples=200, deadline=None)
@given(points_strategy, points_strategy)
def test_hypervolume_of_a_union_is_at_most_the_sum_and_at_least_each(a, b):
    reference = np.array([-6.0, -6.0, -6.0])
    ha, hb = hypervolume(a, reference), hypervolume(b, reference)
    hu = hypervolume(np.vstack([a, b]), reference)
    assert max(ha, hb) - 1e-9 <= hu <= ha + hb + 1e-9


@settings(max_examples=200, deadline=None)
@given(points_strategy)
def test_hypervolume_of_the_front_equals_hypervolume_of_the_set(points):
    reference = np.array([-6.0, -6.0, -6.0])
    assert hypervolume(non_dominated(points), reference) == pytest.approx(
        hypervolume(points, reference), rel=1e-12, abs=1e-12
    )


@settings(max_examples=200, deadline=None)
@given(points_strategy, st.floats(0, math.pi / 2), st.floats(0, math.pi / 2))
def test_closest_to_ray_has_the_least_distance(points, theta, phi):
    reference = np.array([-6.0, -6.0, -6.0])
    d = ray_direction(theta, phi)
    v = points - reference
    distance = np.sqrt(np.maximum((v * v).sum(axis=1) - (v @ d) ** 2, 0.0))
    index = closest_to_ray(points, reference, theta, phi)
    assert distance[index] <= distance.min() + 1e-9


@settings(max_examples=150, deadline=None)
@given(large_points)
def test_the_sweep_of_large_sets_matches_the_definition(points):
    np.testing.assert_array_equal(non_dominated(points), vectorised_non_dominated(points))


@settings(max_examples=150, deadline=None)
@given(large_points)
def test_the_hypervolume_sweep_of_large_sets_matches_the_small_set_kernel(points):
    reference = np.array([-6.0, -6.0, -6.0])
    assert hypervolume(points, reference) == pytest.approx(
        hypervolume_rows(points, len(points), reference), rel=1e-12, abs=1e-12
    )


@settings(max_examples=100, deadline=None)
@given(large_points.map(lambda p: p[:, 0].copy()))
def test_radix_order_is_numpys_stable_descending_order(values):
    values = values + 0.0  # one zero: -0.0 and 0.0 compare equal but differ in bits
    n = len(values)
    order = np.empty(n, dtype=np.int64)
    _radix_order_desc(
        values,
        n,
        order,
        np.empty(n, np.uint64),
        np.empty(n, np.int64),
        np.empty(n, np.uint64),
        np.empty((8, 256), np.int64),
    )
    np.testing.assert_array_equal(order, np.argsort(-values, kind="stable"))


@settings(max_examples=100, deadline=None)
@given(points_strategy)
def test_closest_per_ray_agrees_with_closest_to_ray(points):
    reference = np.array([-6.0, -6.0, -6.0])
    directions = ray_directions(7)
    n = len(points)
    out = np.empty(7, dtype=np.int64)
    columns = [np.ascontiguousarray(points[:, d]) for d in range(3)]
    _closest_per_ray(
        *columns, n, reference, np.ascontiguousarray(directions.T), np.empty(7), np.empty(7), out
    )
    assert out.tolist() == [_closest_to_ray(points, n, reference, d) for d in directions]


def test_points_sharing_one_coordinate_are_settled_exactly():
    """All points with one x (the sweep's ties: a 2-D problem inside), with duplicates."""
    rng = np.random.default_rng(5)
    points = np.column_stack(
        [np.ones(900), rng.integers(0, 30, 900), rng.integers(0, 30, 900)]
    ).astype(float)
    np.testing.assert_array_equal(non_dominated(points), vectorised_non_dominated(points))
    pairs = np.repeat(rng.integers(0, 40, size=(300, 3)).astype(float), 2, axis=0)
    pairs[1::2, 1:] += rng.integers(-1, 2, size=(300, 2))  # x ties in pairs
    np.testing.assert_array_equal(non_dominated(pairs), vectorised_non_dominated(pairs))


def test_an_adversarial_staircase_front_stays_exact():
    """Points on a 2-D staircase repeated at rising z: every insertion into a flat staircase
    would shift the whole array; the balanced kernels must stay exact."""
    n = 600
    t = np.arange(n, dtype=float)
    points = np.column_stack([t, n - t, (t % 7) + t / n])
    np.testing.assert_array_equal(non_dominated(points), vectorised_non_dominated(points))
    assert hypervolume(points, [-1, -1, -1]) == pytest.approx(
        hypervolume_rows(points, n, np.array([-1.0, -1.0, -1.0])), rel=1e-12
    )


# --- synthetic fronts of the paper's figure "different data types" ---


@pytest.mark.parametrize("kind", KINDS)
def test_front_of_500_points_under_a_surface_is_the_surface_part(kind):
    points, surface = synthetic_points(kind)
    assert len(points) == 500 and len(surface) == 150
    front = non_dominated(points)
    assert len(front) == 150
    assert {tuple(p) for p in front} == {tuple(p) for p in surface}
    # the front's hypervolume is the whole set's, below the volume under the surface
    assert hypervolume(front, [0, 0, 0]) == pytest.approx(hypervolume(points, [0, 0, 0]))


# --- rays ---


def test_ray_directions_name_the_objectives():
    np.testing.assert_allclose(ray_direction(math.pi / 2, 0), [1, 0, 0], atol=1e-15)
    np.testing.assert_allclose(ray_direction(math.pi / 2, math.pi / 2), [0, 1, 0], atol=1e-15)
    np.testing.assert_allclose(ray_direction(0, 1.0), [0, 0, 1], atol=1e-15)


@pytest.mark.parametrize("h", [1, 5, 10, 20, 30, 50])
def test_default_rays_are_distinct_unit_directions_in_the_octant(h):
    directions = ray_directions(h)
    assert directions.shape == (h, 3)
    np.testing.assert_allclose(np.linalg.norm(directions, axis=1), 1.0)
    assert np.all(directions >= -1e-15)
    angles = ray_angles(h)
    assert np.all((angles >= 0) & (angles <= math.pi / 2))
    if h > 1:
        gaps = np.arccos(np.clip(directions @ directions.T, -1, 1))[~np.eye(h, dtype=bool)]
        assert gaps.min() > 0.05


def test_closest_to_ray_breaks_ties_toward_the_larger_projection():
    # both points lie on the ray theta = 0 (objective 3): distance 0; the farther one wins
    points = [[0, 0, 1], [0, 0, 2], [0.5, 0, 3]]
    assert closest_to_ray(points, [0, 0, 0], 0.0, 0.3) == 1


# --- validation ---


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: non_dominated([[1, 2]]), "(n, 3)"),
        (lambda: non_dominated([[1, 2, np.nan]]), "NaN"),
        (lambda: hypervolume([[1, 2, np.inf]], [0, 0, 0]), "NaN or infinite"),
        (lambda: hypervolume([[1, 2, 3]], [0, 0]), "reference"),
        (lambda: ray_direction(2.0, 0.0), "theta"),
        (lambda: ray_direction(0.5, -0.1), "phi"),
        (lambda: ray_direction(float("nan"), 0.1), "theta"),
        (lambda: closest_to_ray(np.zeros((0, 3)), [0, 0, 0], 0.1, 0.1), "at least one"),
        (lambda: ray_directions(0), "positive integer"),
        (lambda: oplus([[1, 2, 3]], [[1, 2]]), "V must be"),
    ],
)
def test_bad_input_raises_value_error_saying_what_is_wrong(call, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)")):
        call()


def test_non_dominated_of_an_empty_set_is_empty():
    assert non_dominated(np.zeros((0, 3))).shape == (0, 3)
    assert hypervolume(np.zeros((0, 3)), [0, 0, 0]) == 0.0


def test_negative_zero_is_zero_for_the_large_set_kernels():
    # found by hypothesis: -0.0 == 0.0, but the radix sort's bit image once told them apart
    rng = np.random.default_rng(0)
    n = rng.integers(SMALL_HV, SMALL_HV + 100)
    points = rng.integers(-4, 1, size=(n, 3)).astype(float)
    points[(points == 0) & (rng.random(points.shape) < 0.5)] = -0.0
    front = non_dominated(points)
    np.testing.assert_array_equal(front, vectorised_non_dominated(points))
    assert np.array_equal(np.signbit(front), np.signbit(vectorised_non_dominated(points)))


def test_a_served_direction_is_the_preference_or_its_nearest_ray():
    rays = ray_directions(10)
    rng = np.random.default_rng(2)
    directions = np.abs(rng.normal(size=(200, 3)))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    np.testing.assert_array_equal(served_directions(directions, rays), directions)
    nearest = served_directions(directions, rays, "nearest_ray")
    for d, served in zip(directions, nearest, strict=True):
        angles = np.arccos(np.clip(rays @ d, -1, 1))
        np.testing.assert_array_equal(served, rays[np.argmin(angles)])
    with pytest.raises(ValueError, match="serving must be one of preference, nearest_ray"):
        served_directions(directions, rays, "closest")


def test_the_vertices_layout_starts_with_the_axes_and_refuses_too_few_rays():
    angles = layout_angles(5, "vertices")
    np.testing.assert_allclose(directions_of(angles[:3]), np.eye(3), atol=1e-12)
    np.testing.assert_array_equal(angles[3:], ray_angles(2))
    np.testing.assert_array_equal(layout_angles(5), ray_angles(5))
    with pytest.raises(ValueError, match="needs at least 3 rays, got 2"):
        layout_angles(2, "vertices")
    with pytest.raises(ValueError, match="layout must be one of spread, vertices"):
        layout_angles(5, "corners")
