"""Scenarios (mofql/scenarios.py): named, validated, JSON-able games to measure a policy in,
and the starts each draws."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from mofql.config import TrainConfig
from mofql.scenarios import SCENARIOS, Scenario, scenario, training_start


def test_the_named_scenarios_in_order():
    assert list(SCENARIOS) == [
        "standard",
        "straight",
        "lead",
        "proportional_navigation",
        "slow_pursuer",
        "fast_pursuer",
        "close_starts",
    ]
    assert all(s.name == name for name, s in SCENARIOS.items())
    assert SCENARIOS["close_starts"].starts == "close"
    assert {s.pursuer_speed for s in SCENARIOS.values()} == {0.9, 1.1, 1.3}


def test_standard_is_what_the_defaults_train_on():
    assert SCENARIOS["standard"].apply(TrainConfig()) == TrainConfig()
    assert SCENARIOS["standard"].starts == "training"


@pytest.mark.parametrize("name", SCENARIOS)
def test_every_named_scenario_validates_and_round_trips_through_json(name):
    s = SCENARIOS[name]
    assert Scenario(**s.to_dict()) == s
    back = Scenario.from_dict(json.loads(json.dumps(s.to_dict())))
    assert back == s
    assert scenario(name) is s
    assert scenario(json.loads(json.dumps(s.to_dict()))) == s


def test_a_scenario_from_a_mapping_takes_the_defaults_it_omits():
    s = scenario({"name": "mine", "pursuer": "lead", "pursuer_speed": 2})
    assert s == Scenario("mine", "lead", 2.0, "training", 1.5, 3.0)
    assert isinstance(s.pursuer_speed, float)


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("name", ""),
        ("name", 3),
        ("pursuer", "missile"),
        ("pursuer", ["lead"]),
        ("pursuer_speed", 0.0),
        ("pursuer_speed", -1.0),
        ("pursuer_speed", 10.5),
        ("pursuer_speed", math.nan),
        ("pursuer_speed", math.inf),
        ("pursuer_speed", True),
        ("pursuer_speed", "fast"),
        ("starts", "far"),
        ("close_min_distance", 0.0),
        ("close_min_distance", -1.0),
        ("close_max_distance", math.inf),
        ("close_max_distance", None),
    ],
)
def test_a_bad_value_is_refused_naming_the_field_and_the_value(field, value):
    values = {**SCENARIOS["close_starts"].to_dict(), field: value}
    with pytest.raises(ValueError, match="invalid scenario") as error:
        Scenario.from_dict(values)
    assert field in str(error.value) and repr(value) in str(error.value)


def test_the_close_distances_must_be_in_order():
    with pytest.raises(ValueError, match=r"close_min_distance .* must not exceed"):
        Scenario("near", "lead", 1.1, "close", 3.0, 2.0)


def test_unknown_missing_and_unnamed_scenarios_are_refused():
    with pytest.raises(ValueError, match=r"unknown field.*speed.*the fields are name, pursuer"):
        Scenario.from_dict({**SCENARIOS["lead"].to_dict(), "speed": 1.0})
    with pytest.raises(ValueError, match=r"missing field.*pursuer_speed"):
        Scenario.from_dict({"name": "x", "pursuer": "lead"})
    with pytest.raises(ValueError, match="must be a mapping"):
        Scenario.from_dict(["lead"])  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"unknown scenario 'missile'.*standard, straight"):
        scenario("missile")
    with pytest.raises(ValueError, match="a name or a mapping"):
        scenario(3)  # type: ignore[arg-type]


@pytest.mark.parametrize("name", SCENARIOS)
def test_apply_changes_only_the_pursuer_and_its_speed(name):
    s = SCENARIOS[name]
    config = TrainConfig(pursuer="straight", pursuer_speed=2.0, episodes=7, seed=4)
    applied = s.apply(config)
    assert (applied.pursuer, applied.pursuer_speed) == (s.pursuer, s.pursuer_speed)
    before, after = config.to_dict(), applied.to_dict()
    assert {k for k in before if before[k] != after[k]} <= {"pursuer", "pursuer_speed"}


def test_training_starts_are_the_configs_own():
    config = TrainConfig(start_evader_x=2.0, start_min_distance=2.0)
    for name in ("standard", "lead", "fast_pursuer"):
        ours, theirs = np.random.default_rng(7), np.random.default_rng(7)
        for _ in range(20):
            np.testing.assert_array_equal(
                SCENARIOS[name].draw_start(config, ours), training_start(config, theirs)
            )


def test_close_starts_lie_where_the_scenario_says():
    config = TrainConfig()
    close = SCENARIOS["close_starts"]
    rng = np.random.default_rng(0)
    starts = np.array([close.draw_start(config, rng) for _ in range(500)])
    assert starts.shape == (500, 6)
    ex, ey, eh, px, py, ph = starts.T
    # the evader 0.5 m clear of each wall and of the obstacle's boundary, outside the target
    assert np.all((ex >= 0.5) & (ex <= 9.5) & (ey >= 0.5) & (ey <= 9.5))
    assert np.all(np.hypot(ex - 5.0, ey - 5.0) - 1.0 >= 0.5)
    assert np.all(np.hypot(ex - 10.0, ey - 5.0) > 2.0)
    # its heading spread over the circle: every eighth of it holds some
    assert np.all((eh >= -math.pi) & (eh < math.pi))
    counts, _ = np.histogram(eh, bins=8, range=(-math.pi, math.pi))
    assert counts.min() > 500 / 8 / 2
    # the pursuer 1.5-3 m away in the arena, facing the evader
    distance = np.hypot(ex - px, ey - py)
    assert np.all((distance >= 1.5) & (distance <= 3.0))
    assert distance.min() < 1.6 and distance.max() > 2.9
    assert np.all((px >= 0.0) & (px <= 10.0) & (py >= 0.0) & (py <= 10.0))
    np.testing.assert_allclose(ph, np.arctan2(ey - py, ex - px))
    # the evader anywhere: in each quarter of the arena
    quarters = (ex > 5.0).astype(int) * 2 + (ey > 5.0).astype(int)
    assert set(quarters) == {0, 1, 2, 3}


def test_close_starts_follow_the_configs_arena_and_the_scenarios_distances():
    config = TrainConfig(
        arena_width=20.0, obstacle_x=15.0, obstacle_radius=2.0, target_x=2.0, target_y=8.0
    )
    near = Scenario("near", "lead", 1.1, "close", 0.8, 1.0)
    rng = np.random.default_rng(1)
    starts = np.array([near.draw_start(config, rng) for _ in range(200)])
    ex, ey, _, px, py, _ = starts.T
    assert ex.max() > 10.0  # the 20 m arena
    assert np.all(np.hypot(ex - 15.0, ey - 5.0) - 2.0 >= 0.5)
    assert np.all(np.hypot(ex - 2.0, ey - 8.0) > 2.0)
    assert np.all((np.hypot(ex - px, ey - py) >= 0.8) & (np.hypot(ex - px, ey - py) <= 1.0))


@pytest.mark.parametrize("name", SCENARIOS)
def test_a_seeded_generator_gives_the_same_starts(name):
    s, config = SCENARIOS[name], TrainConfig()
    rng, same = np.random.default_rng([5, 1]), np.random.default_rng([5, 1])
    np.testing.assert_array_equal(
        [s.draw_start(config, rng) for _ in range(50)],
        [s.draw_start(config, same) for _ in range(50)],
    )


@pytest.mark.parametrize(
    ("config", "close", "message"),
    [
        # the obstacle covers the whole arena: no evader position is clear of it
        (TrainConfig(obstacle_radius=20.0), {}, "no close start of scenario"),
        # no pursuer can be this far from the evader inside the arena
        (TrainConfig(), {"close_min_distance": 15.0, "close_max_distance": 16.0}, "diagonal"),
        (TrainConfig(arena_width=1.0, start_evader_x=0.5), {}, "no room"),
    ],
)
def test_an_impossible_close_start_is_refused(config, close, message):
    s = Scenario("impossible", "pure_pursuit", 1.1, "close", **close)
    with pytest.raises(ValueError, match=message):
        s.draw_start(config, np.random.default_rng(0))
