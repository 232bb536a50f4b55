from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mofql.fuzzy import fire, make_rule_grid, memberships

GRID = make_rule_grid()
inputs = st.tuples(
    st.floats(-2, 12), st.floats(-2, 12), st.floats(-2, 12), st.floats(-math.pi, math.pi)
)


def test_the_paper_grid_has_1080_rules():
    assert GRID.n_rules == 6 * 6 * 6 * 5
    np.testing.assert_allclose(GRID.peaks(0), [0, 2, 4, 6, 8, 10])
    np.testing.assert_allclose(GRID.peaks(3), np.linspace(-math.pi / 4, math.pi / 4, 5))


@settings(max_examples=300, deadline=None)
@given(st.integers(0, 3), st.floats(-20, 20))
def test_triangular_memberships_of_one_input_sum_to_one(i, x):
    mu = memberships(GRID, i, x)
    assert mu.sum() == pytest.approx(1.0)
    assert np.count_nonzero(mu) <= 2
    assert np.all(mu >= 0)


def test_memberships_are_one_at_a_peak_and_shoulders_hold_beyond_the_interval():
    np.testing.assert_allclose(memberships(GRID, 0, 4.0), [0, 0, 1, 0, 0, 0])
    np.testing.assert_allclose(memberships(GRID, 0, 5.0), [0, 0, 0.5, 0.5, 0, 0])
    np.testing.assert_allclose(memberships(GRID, 0, -3.0), [1, 0, 0, 0, 0, 0])
    np.testing.assert_allclose(memberships(GRID, 3, 2.0), [0, 0, 0, 0, 1])


@settings(max_examples=300, deadline=None)
@given(inputs)
def test_at_most_16_rules_fire_and_strengths_sum_to_one(x):
    rules, strengths = fire(GRID, np.array(x))
    assert 1 <= len(rules) <= 16
    assert len(set(rules.tolist())) == len(rules)
    assert strengths.sum() == pytest.approx(1.0)
    assert np.all((rules >= 0) & (rules < GRID.n_rules))


@settings(max_examples=100, deadline=None)
@given(inputs)
def test_firing_strength_is_the_product_of_memberships(x):
    rules, strengths = fire(GRID, np.array(x))
    for rule, strength in zip(rules, strengths, strict=True):
        sets = GRID.rule_sets(int(rule))
        product = np.prod([memberships(GRID, i, x[i])[s] for i, s in enumerate(sets)])
        assert strength == pytest.approx(product)


@settings(max_examples=100, deadline=None)
@given(inputs)
def test_gaussian_rules_fire_with_strengths_summing_to_one(x):
    grid = make_rule_grid(membership="gaussian")
    rules, strengths = fire(grid, np.array(x))
    assert 1 <= len(rules) <= grid.max_fired
    assert strengths.sum() == pytest.approx(1.0)


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="4 values"):
        fire(GRID, [1.0, 2.0])
    with pytest.raises(ValueError, match="finite"):
        fire(GRID, [1.0, np.nan, 2.0, 0.0])
    with pytest.raises(ValueError, match="membership"):
        make_rule_grid(membership="trapezoid")
    with pytest.raises(ValueError, match="rule must be"):
        GRID.rule_sets(1080)


def test_the_bearings_grids_follow_the_input_set_and_bearing_sets():
    from mofql.config import TrainConfig

    bearings = make_rule_grid(inputs="bearings")
    assert bearings.input_names == ("d_ET", "d_EP", "d_EO", "beta_T", "beta_P")
    assert bearings.n_rules == 6**3 * 6**2 and bearings.max_fired == 2**5
    np.testing.assert_allclose(bearings.peaks(3), np.linspace(-math.pi, math.pi, 6))
    np.testing.assert_allclose(bearings.peaks(4), np.arange(-5, 6, 2) * math.pi / 5)
    assert make_rule_grid(inputs="bearings", bearing_sets=5).n_rules == 6**3 * 5**2
    obstacle = TrainConfig(inputs="bearings_obstacle", bearing_sets=4).rule_grid()
    assert obstacle.n_rules == 6**3 * 4**3 and obstacle.max_fired == 2**6
    np.testing.assert_allclose(obstacle.peaks(5), np.linspace(-math.pi, math.pi, 4))
    # the shoulders hold beyond +-pi; straight ahead lies halfway between two sets
    np.testing.assert_allclose(memberships(bearings, 3, -4.0), [1, 0, 0, 0, 0, 0])
    np.testing.assert_allclose(memberships(bearings, 4, 0.0), [0, 0, 0.5, 0.5, 0, 0])
    np.testing.assert_allclose(memberships(bearings, 4, 4 * math.pi / 5), [0, 0, 0, 0, 0.5, 0.5])
    # the default is the bearings grid; the paper preset keeps the paper's
    assert TrainConfig().rule_grid().n_rules == 7776
    assert TrainConfig.preset("paper").rule_grid().n_rules == 1080
    with pytest.raises(ValueError, match=r"inputs 'bearings_obstacle'.*bearing_sets\^3.*74088"):
        TrainConfig(inputs="bearings_obstacle", bearing_sets=7)
    with pytest.raises(ValueError, match="bearing_sets must be at most 20"):
        TrainConfig(inputs="bearings", bearing_sets=21)


@settings(max_examples=100, deadline=None)
@given(st.tuples(*(st.floats(-2, 12) for _ in range(3)), *(st.floats(-4, 4) for _ in range(3))))
def test_bearings_rules_fire_up_to_2_to_the_inputs_summing_to_one(x):
    grid = make_rule_grid(inputs="bearings_obstacle")
    rules, strengths = fire(grid, np.array(x))
    assert 1 <= len(rules) <= 64 and len(set(rules.tolist())) == len(rules)
    assert strengths.sum() == pytest.approx(1.0)
    for rule, strength in zip(rules, strengths, strict=True):
        sets = grid.rule_sets(int(rule))
        product = np.prod([memberships(grid, i, x[i])[s] for i, s in enumerate(sets)])
        assert strength == pytest.approx(product)


def test_an_input_of_another_length_names_the_inputs():
    with pytest.raises(ValueError, match=r"5 values \[d_ET, d_EP, d_EO, beta_T, beta_P\]"):
        fire(make_rule_grid(inputs="bearings"), [1.0, 2.0, 3.0, 0.0])
