"""The preference measures (`TrainConfig.preference_measure`): each against its definition,
the axis preferences, and the one rule they share in pruning, fronts per ray and serving."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from mofql import preference
from mofql.config import TrainConfig
from mofql.evaluation import OBJECTIVES
from mofql.fuzzy import fire
from mofql.pareto import (
    PREFERENCE_MEASURES,
    _closest_per_ray,
    closest_to_ray,
    directions_of,
    non_dominated,
    preferred_per_ray,
    preferred_point,
    ray_angles,
    ray_direction,
)
from mofql.policy import Policy
from mofql.train import run
from tests.configs import paper_game

MEASURES = PREFERENCE_MEASURES
NON_RAY = ("linear", "chebyshev", "box")
REFERENCE = np.array([-2.1, -1.0, -1.0])  # R of the paper's game (a decision every step)
AXES = {0: (math.pi / 2, 0.0), 1: (math.pi / 2, math.pi / 2), 2: (0.0, 0.0)}


def brute_preferred(points, reference, theta, phi, measure) -> int:
    """The definitions, point by point in plain Python: the least key, ties to the lower
    index."""
    d = [float(v) for v in ray_direction(theta, phi)]
    total = d[0] + d[1] + d[2]
    w = [d[0] / total, d[1] / total, d[2] / total]
    q = [[float(v) for v in row] for row in points]
    n = len(q)

    def dot(a, b):
        return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]

    def ray(j):
        v = [q[j][i] - reference[i] for i in range(3)]
        p = dot(v, d)
        across = [v[i] - p * d[i] for i in range(3)]
        return (dot(across, across), -p, j)

    ideal = [max(q[j][i] for j in range(n)) for i in range(3)]
    nadir = [min(q[j][i] for j in range(n)) for i in range(3)]

    def chebyshev(j):
        gap = max(w[i] * (ideal[i] - q[j][i]) for i in range(3))
        return (gap, -dot(w, q[j]), j)

    def box(j):
        u = [
            (q[j][i] - nadir[i]) / (ideal[i] - nadir[i]) if ideal[i] > nadir[i] else 0.0
            for i in range(3)
        ]
        d1 = dot(u, d)
        e = [u[i] - d1 * d[i] for i in range(3)]
        return (-(d1 - 5.0 * math.sqrt(dot(e, e))), j)

    keys = {
        "ray": ray,
        "linear": lambda j: (-dot(w, q[j]), j),
        "chebyshev": chebyshev,
        "box": box,
    }
    return min(range(n), key=keys[measure])


int_points = arrays(
    np.float64, st.tuples(st.integers(1, 12), st.just(3)), elements=st.integers(-3, 3)
)
float_points = arrays(
    np.float64,
    st.tuples(st.integers(1, 12), st.just(3)),
    elements=st.floats(-5, 5, allow_nan=False, width=32),
)
point_sets = st.one_of(int_points, float_points, float_points.map(non_dominated))
angles = st.one_of(st.sampled_from([0.0, math.pi / 2, math.pi / 4]), st.floats(0, math.pi / 2))


@settings(max_examples=400, deadline=None)
@given(point_sets, angles, angles, st.sampled_from(MEASURES))
def test_each_measure_picks_the_point_its_definition_picks(points, theta, phi, measure):
    expected = brute_preferred(points, REFERENCE, theta, phi, measure)
    assert preferred_point(points, REFERENCE, theta, phi, measure) == expected


@settings(max_examples=100, deadline=None)
@given(point_sets, angles, angles)
def test_the_ray_measure_is_closest_to_ray(points, theta, phi):
    assert preferred_point(points, REFERENCE, theta, phi, "ray") == closest_to_ray(
        points, REFERENCE, theta, phi
    )


@settings(max_examples=150, deadline=None)
@given(point_sets, st.sampled_from(MEASURES))
def test_the_per_ray_loop_picks_what_the_one_ray_kernel_picks(points, measure):
    """What pruning and the fronts per ray use (`preferred_per_ray`) is the query's choice
    (`preferred_point`) for every ray; under "ray" it is the vectorised loop."""
    angles_ = np.vstack([ray_angles(7), list(AXES.values())])
    directions_t = np.ascontiguousarray(directions_of(angles_).T)
    h, n = len(angles_), len(points)
    columns = [np.ascontiguousarray(points[:, k]) for k in range(3)]
    out = np.empty(h, dtype=np.int64)
    code = MEASURES.index(measure)
    scratch = (np.empty(h), np.empty(h), np.empty((2, 3)))
    preferred_per_ray(*columns, n, code, REFERENCE, directions_t, *scratch, out)
    expected = [preferred_point(points, REFERENCE, t, p, measure) for t, p in angles_]
    assert out.tolist() == expected
    if measure == "ray":
        vectorised = np.empty(h, dtype=np.int64)
        _closest_per_ray(*columns, n, REFERENCE, directions_t, *scratch[:2], vectorised)
        assert vectorised.tolist() == expected


# --- the axis preferences ---


@settings(max_examples=200, deadline=None)
@given(
    st.one_of(int_points, float_points.map(lambda p: np.round(p, 2))),
    st.sampled_from(["linear", "chebyshev"]),
    st.sampled_from([0, 1, 2]),
)
def test_an_axis_preference_picks_a_point_best_at_its_objective(points, measure, axis):
    """Exactly on the obstacle axis (theta = 0: d = (0, 0, 1)); on the other two the
    direction's cos(pi/2) = 6e-17 leaves a trace of the third objective, negligible on
    these sets (values 0.01 apart at least)."""
    theta, phi = AXES[axis]
    j = preferred_point(points, REFERENCE, theta, phi, measure)
    assert points[j, axis] == points[:, axis].max()


@pytest.mark.parametrize("measure", NON_RAY)
@pytest.mark.parametrize("axis", [0, 1, 2])
def test_the_point_best_at_the_axis_and_worst_at_the_others_is_picked(measure, axis):
    points = np.array([[1.0, 1.0, 1.0], [2.0, 0.5, 0.8], [0.7, 2.0, 0.5]])
    points = np.vstack([points, np.zeros(3)])
    points[3, axis] = 3.0  # best at the axis, worst (0) at the other two
    theta, phi = AXES[axis]
    assert preferred_point(points, REFERENCE, theta, phi, measure) == 3


def test_the_obstacle_preference_under_ray_ignores_the_obstacle():
    """The current behaviour of "ray", the paper's: on the obstacle axis (theta = 0) the
    distance to the ray is sqrt(v1^2 + v2^2), blind to the obstacle value, so of this front
    it picks the point poorest in the other two objectives, not the one best at avoiding
    the obstacle, which every other measure picks."""
    front = np.array(
        [
            [0.0, 0.15, 1.0],  # the best at the obstacle
            [0.06, 0.0, 0.5],  # nearest the obstacle axis seen from R
            [1.0, 1.0, 0.0],
        ]
    )
    assert len(non_dominated(front)) == 3
    assert preferred_point(front, REFERENCE, 0.0, 0.0, "ray") == 1
    for measure in NON_RAY:
        assert preferred_point(front, REFERENCE, 0.0, 0.0, measure) == 0


def test_box_measure_ignores_the_objectives_scale_and_the_reference():
    rng = np.random.default_rng(0)
    points = rng.normal(size=(20, 3))
    scaled = points * np.array([100.0, 0.01, 3.0]) + np.array([5.0, -2.0, 7.0])
    for theta, phi in [(0.3, 1.2), (1.0, 0.4), (0.8, 0.8)]:
        j = preferred_point(points, REFERENCE, theta, phi, "box")
        assert preferred_point(scaled, REFERENCE + 50.0, theta, phi, "box") == j


def test_a_bad_measure_is_refused():
    with pytest.raises(ValueError, match="measure must be one of ray, linear, chebyshev, box"):
        preferred_point(np.zeros((2, 3)), REFERENCE, 0.1, 0.1, "cosine")


# --- the setting ---


def test_the_setting_is_a_choice_defaulting_to_linear_with_the_papers_ray_in_its_preset():
    assert TrainConfig().preference_measure == "linear"
    assert TrainConfig.preset("paper").preference_measure == "ray"
    assert TrainConfig(preference_measure="box").preference_measure == "box"
    with pytest.raises(
        ValueError, match="preference_measure must be one of ray, linear, chebyshev, box"
    ):
        TrainConfig.from_dict({"preference_measure": "cosine"})


def test_the_paper_preset_sets_the_ray_measure_explicitly(monkeypatch):
    given_values = []
    original = TrainConfig.from_dict.__func__  # type: ignore[attr-defined]

    def spy(cls, values):
        given_values.append(dict(values))
        return original(cls, values)

    monkeypatch.setattr(TrainConfig, "from_dict", classmethod(spy))
    assert TrainConfig.preset("paper").preference_measure == "ray"
    assert given_values[-1]["preference_measure"] == "ray"
    assert TrainConfig.preset("paper", preference_measure="box").preference_measure == "box"


# --- serving follows the measure ---


@pytest.fixture(scope="module", params=MEASURES)
def trained(request) -> Policy:
    # the paper's game: the 4 inputs [d_ET, d_EP, d_EO, b_E] of the observations below
    config = paper_game(episodes=15, n_rays=4, seed=3, eval_starts=4, probe_every=0)
    return run(config.replace(preference_measure=request.param)).policy


def test_act_follows_the_front_point_the_measure_picks(trained):
    measure = trained.config.preference_measure
    x = np.array([7.0, 3.0, 2.5, 0.0])
    rules, strengths = fire(trained.grid, x)
    for theta, phi in [(1.2, 0.3), (0.0, 0.0), (math.pi / 2, 0.0), (0.4, 1.5)]:
        expected = 0.0
        for rule, strength in zip(rules, strengths, strict=True):
            front, actions = trained.front(int(rule))
            j = preferred_point(front, trained.reference, theta, phi, measure)
            expected += strength * trained.config.actions[actions[j]]
        assert trained.act(x, theta, phi) == pytest.approx(expected, abs=1e-12)


def test_training_rays_serve_the_actions_training_bootstraps_from(trained):
    """One rule in all places: a rule's action for training ray i (`rule_actions`) is
    `A*_l(i)` of `_refresh_front`, and its point `G*_l(i)` the one the measure picks."""
    tables = trained.tables
    assert (tables.front_counts > 1).sum() > 10  # real fronts to choose from
    for i, (theta, phi) in enumerate(trained.ray_angles):
        np.testing.assert_array_equal(trained.rule_actions(theta, phi), tables.best_actions[:, i])
    for rule in range(0, trained.n_rules, 37):
        front, _ = trained.front(rule)
        for i, (theta, phi) in enumerate(trained.ray_angles):
            j = preferred_point(
                front, trained.reference, theta, phi, trained.config.preference_measure
            )
            np.testing.assert_array_equal(tables.best_points[rule, i], front[j])


def test_a_policy_file_keeps_its_measure(trained, tmp_path):
    path = tmp_path / "p.npz"
    trained.save(path)
    loaded = Policy.load(path)
    assert loaded.config.preference_measure == trained.config.preference_measure
    x = [5.0, 4.0, 2.0, -0.3]
    assert loaded.act(x, 0.0, 0.0) == trained.act(x, 0.0, 0.0)


def test_each_named_preference_is_its_objective_alone():
    """`mofql.preference.AXES`, the names of the command line and the API: evade, target
    and obstacle are the directions of objectives 1, 2 and 3 (r_EP, r_ET, r_EO)."""
    for k, name in enumerate(OBJECTIVES):
        direction = ray_direction(*preference.AXES[name])
        assert direction[k] == 1.0 and np.abs(np.delete(direction, k)).max() < 1e-16, name
