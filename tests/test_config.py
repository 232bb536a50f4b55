from __future__ import annotations

import json
import math

import numpy as np
import pytest

from mofql.config import BEFORE_SETTING, TrainConfig, fields_documentation
from mofql.scenarios import SCENARIOS


def test_defaults_are_the_spec_scenario_with_the_projects_agent_settings():
    c = TrainConfig()
    assert (c.arena_width, c.arena_height, c.dt, c.wheelbase) == (10, 10, 0.1, 0.5)
    assert (c.evader_speed, c.pursuer_speed, c.max_steering) == (1.0, 1.1, math.pi / 3)
    assert (c.target_x, c.target_y, c.target_radius) == (10, 5, 2)
    assert (c.obstacle_x, c.obstacle_y, c.obstacle_radius, c.capture_radius) == (5, 5, 1, 0.5)
    assert (c.max_steps, c.pursuer, c.n_actions, c.n_rays) == (400, "pure_pursuit", 7, 10)
    assert (c.tau, c.alpha) == (2.0, 0.2)
    assert (c.distance_sets, c.angle_sets, c.membership) == (6, 5, "triangular")
    assert c.bearing_sets == 6
    # the project's defaults where they differ from the paper's game
    assert (c.decision_interval, c.arena_edge, c.inputs) == (5, "wall", "bearings")
    assert (c.preference_measure, c.exploration) == ("linear", "minmax")
    assert (c.gamma, c.episodes) == (0.97, 5000)
    # the learner's (docs/algorithm.md, "The learner's settings"): every scenario's pursuer
    # met in training; the spread of rays and a constant step (on the selection stream the
    # vertices cost target only under the mixture, a falling step collapsed the fronts)
    assert (c.ray_layout, c.serving, c.alpha_decay) == ("spread", "preference", 0.0)
    assert c.train_scenarios == tuple(SCENARIOS)
    # a decision sums 5 steps' rewards: R = -5 rmax / (1 - gamma), rmax of the fastest
    # pursuer training meets (1.3 m/s: the evade reward is at most 0.1 (1 + 1.3) a step)
    np.testing.assert_allclose(c.reference_point, [-115 / 3, -50 / 3, -50 / 3])
    np.testing.assert_allclose(c.actions, np.linspace(-math.pi / 3, math.pi / 3, 7))
    assert c.rule_count() == 6**5


def test_the_paper_preset_keeps_the_papers_values():
    p = TrainConfig.preset("paper")
    assert (p.alpha, p.tau, p.gamma, p.n_rays, p.episodes) == (0.01, 2.0, 0.9, 10, 1000)
    assert (p.decision_interval, p.arena_edge, p.inputs) == (1, "end", "paper")
    assert (p.preference_measure, p.exploration) == ("ray", "boltzmann")
    # a constant alpha, one game, the even spread of rays
    assert (p.alpha_decay, p.train_scenarios, p.ray_layout) == (0.0, (), "spread")
    np.testing.assert_allclose(p.reference_point, [-2.1, -1.0, -1.0])
    assert p.rule_count() == 6**3 * 5
    # otherwise the project's defaults: the same scenario
    default = TrainConfig()
    differ = {k for k, v in p.to_dict().items() if default.to_dict()[k] != v}
    assert differ == {"alpha", "gamma", "episodes", *BEFORE_SETTING}
    assert TrainConfig.preset("default") == default


def test_paper_preset_uses_the_papers_learning_rate():
    assert TrainConfig.preset("paper").alpha == 0.01
    assert TrainConfig.preset("paper", n_rays=5).n_rays == 5
    with pytest.raises(ValueError, match="unknown preset"):
        TrainConfig.preset("fast")


def test_paper_preset_sets_the_papers_game_explicitly(monkeypatch):
    paper = TrainConfig.preset("paper")
    assert (paper.decision_interval, paper.arena_edge) == (1, "end")
    # given explicitly, not left to the defaults, so a change of the defaults keeps it
    given: dict = {}
    build = TrainConfig.from_dict
    monkeypatch.setattr(
        TrainConfig, "from_dict", lambda values: given.update(values) or build(values)
    )
    TrainConfig.preset("paper")
    assert (given["decision_interval"], given["arena_edge"]) == (1, "end")


def test_scenario_settings_default_to_the_projects_game_and_scale_the_reference():
    c = TrainConfig()
    assert (c.decision_interval, c.arena_edge) == (5, "wall")
    paper = TrainConfig.preset("paper")
    assert (paper.decision_interval, paper.arena_edge) == (1, "end")
    # a decision's reward sums k steps' rewards: R moves out k times as far
    one = TrainConfig(decision_interval=1, gamma=0.9, train_scenarios=())
    five = TrainConfig(gamma=0.9, train_scenarios=())
    np.testing.assert_allclose(one.reference_point, [-2.1, -1.0, -1.0])
    np.testing.assert_allclose(five.reference_point, [-10.5, -5.0, -5.0])
    again = TrainConfig(decision_interval=4, arena_edge="end")
    assert TrainConfig.from_json(again.to_json()) == again
    assert json.loads(again.to_json())["arena_edge"] == "end"


def test_json_round_trip():
    c = TrainConfig(n_rays=2, rays=((0.1, 0.2), (1.0, 0.5)), bonus_target=(1, 2, 3), seed=7)
    again = TrainConfig.from_json(c.to_json())
    assert again == c
    assert json.loads(c.to_json())["rays"] == [[0.1, 0.2], [1.0, 0.5]]


def test_explicit_rays_define_the_directions():
    c = TrainConfig(n_rays=1, rays=[[0.0, 0.0]])
    np.testing.assert_allclose(c.ray_directions, [[0, 0, 1]])


def test_every_setting_is_documented():
    docs = fields_documentation()
    assert len(docs) == len(TrainConfig().to_dict())
    assert all(description for _, _, description in docs)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"episodes": "10"}, "episodes must be an integer"),
        ({"episodes": 10.5}, "episodes must be an integer"),
        ({"episodes": True}, "episodes must be an integer"),
        ({"episodes": 0}, "episodes must be at least 1"),
        ({"gamma": 1.0}, "gamma must be less than 1"),
        ({"alpha": 0.0}, "alpha must be greater than 0"),
        ({"tau": float("nan")}, "tau must be finite"),
        ({"tau": "hot"}, "tau must be a number"),
        ({"n_rays": 3, "rays": [[0.1, 0.1]]}, "n_rays \\(3\\) must equal"),
        ({"n_rays": 1, "rays": [[2.0, 0.1]]}, "theta must be an angle in"),
        ({"n_rays": 1, "rays": [[0.1]]}, "rays\\[0\\] must be a list of 2"),
        ({"pursuer": "smart"}, "pursuer must be one of"),
        ({"decision_interval": 0}, "decision_interval must be at least 1"),
        ({"decision_interval": 101}, "decision_interval must be at most 100"),
        ({"decision_interval": 2.0}, "decision_interval must be an integer"),
        ({"arena_edge": "bounce"}, "arena_edge must be one of end, wall"),
        ({"bonus_target": [1, 2]}, "bonus_target must be a list of 3"),
        ({"reference": [0, 0, float("inf")]}, "reference\\[2\\] must be finite"),
        ({"start_evader_y_min": 8.0, "start_evader_y_max": 2.0}, "must not exceed"),
        (
            {"inputs": "paper", "distance_sets": 20, "angle_sets": 20},
            "distance_sets\\^3 \\* angle_sets = 20\\^3 \\* 20 = 160000 rules; at most 50000",
        ),
        (
            {"distance_sets": 20},
            "distance_sets\\^3 \\* bearing_sets\\^2 = 20\\^3 \\* 6\\^2 = 288000 rules",
        ),
        ({"n_rays": 201}, "n_rays must be at most 200"),
        ({"alpha_decay": 1.5}, "alpha_decay must be at most 1"),
        ({"alpha_decay": -0.1}, "alpha_decay must be at least 0"),
        ({"train_scenarios": ["standard", "moon"]}, "unknown scenario 'moon'; choose from"),
        ({"train_scenarios": "standard"}, "train_scenarios must be a list of scenario names"),
        ({"train_scenarios": ["lead", "lead"]}, "names a scenario twice"),
        ({"ray_layout": "corners"}, "ray_layout must be one of spread, vertices"),
        ({"serving": "nearest"}, "serving must be one of preference, nearest_ray"),
        (
            {"n_rays": 2, "ray_layout": "vertices"},
            "ray_layout 'vertices' needs n_rays >= 3, got 2 \\(ray_layout 'spread'",
        ),
        ({"start_min_distance": 50.0}, "farthest a pursuer can start from the evader"),
    ],
)
def test_bad_settings_are_refused_naming_the_field(changes, message):
    with pytest.raises(ValueError, match=message):
        TrainConfig.from_dict(changes)


def test_every_bad_field_is_named_at_once():
    with pytest.raises(ValueError) as error:
        TrainConfig.from_dict({"episodes": -1, "gamma": 2})
    assert "episodes" in str(error.value) and "gamma" in str(error.value)


def test_unknown_fields_and_bad_json_are_refused():
    with pytest.raises(ValueError, match=r"unknown field\(s\) colour$"):
        TrainConfig.from_dict({"colour": "red"})
    # a typo is answered with the field it is close to
    with pytest.raises(
        ValueError, match=r"n_ray \(did you mean n_rays\?\), tua \(did you mean tau\?\)"
    ):
        TrainConfig.from_dict({"n_ray": 3, "tua": 1.0})
    with pytest.raises(ValueError, match="not valid JSON"):
        TrainConfig.from_json("{episodes: 3")
    with pytest.raises(ValueError, match="must be a mapping"):
        TrainConfig.from_json("[1, 2]")


def test_the_start_distance_limit_is_the_farthest_reachable_start():
    # evader at (1, 5): the left half's farthest corners (5, 0) and (5, 10) are sqrt(41) away
    assert TrainConfig(start_min_distance=6.4).start_min_distance == 6.4
    with pytest.raises(ValueError, match=r"less than 6\.403 m"):
        TrainConfig(start_min_distance=6.41)


def test_config_is_frozen():
    with pytest.raises(AttributeError):
        TrainConfig().alpha = 0.5  # type: ignore[misc]


def test_training_scenarios_round_trip_and_a_faster_pursuer_lowers_the_reference():
    config = TrainConfig(train_scenarios=["straight", "fast_pursuer"], alpha_decay=0.5)
    assert config.train_scenarios == ("straight", "fast_pursuer")
    assert TrainConfig.from_json(config.to_json()) == config
    plain = TrainConfig(train_scenarios=())
    # the evade reward of a 1.3 m/s pursuer reaches (1 + 1.3) dt a step, not (1 + 1.1) dt
    assert config.reference_point[0] < plain.reference_point[0]
    np.testing.assert_array_equal(config.reference_point[1:], plain.reference_point[1:])
    slower = TrainConfig(train_scenarios=["slow_pursuer"])
    np.testing.assert_array_equal(slower.reference_point, plain.reference_point)


def test_the_vertices_layout_trains_the_three_axis_preferences_first():
    config = TrainConfig(ray_layout="vertices", n_rays=10)
    np.testing.assert_allclose(
        config.ray_directions[:3], np.eye(3), atol=1e-12
    )  # evade only, target only, obstacle only
    spread_of = TrainConfig(n_rays=7, ray_layout="spread")
    np.testing.assert_array_equal(config.ray_angles[3:], spread_of.ray_angles)
    # the spread of 10 has no ray near an axis: its largest target weight is 0.81
    spread = TrainConfig(ray_layout="spread").ray_directions
    assert (spread[:, 1] / spread.sum(axis=1)).max() < 0.82
    assert TrainConfig.from_json(config.to_json()) == config
    assert TrainConfig(ray_layout="vertices", n_rays=3).ray_angles.shape == (3, 2)


@pytest.mark.parametrize(
    ("values", "message"),
    [
        ({"arena_width": 1e308}, "arena_width must be at most 10000.0"),
        ({"pursuer_speed": 1e308}, "pursuer_speed must be at most 1000.0"),
        ({"target_x": -1e308}, "target_x must be at least -10000.0"),
        ({"bonus_target": [0, 1e308, 0]}, "bonus_target\\[1\\] must be at most 1000000.0"),
        ({"reference": [-1e308, 0, 0]}, "reference\\[0\\] must be at least -1000000000.0"),
    ],
)
def test_finite_but_unphysical_numbers_are_refused(values, message):
    with pytest.raises(ValueError, match=message):
        TrainConfig(**values)


def test_a_game_at_the_bounds_trains_and_measures_in_finite_numbers():
    """The largest admissible game (10 km arena, 1 km/s, the largest bonuses) keeps every
    number the stored evaluation holds finite."""
    from mofql.quality.stored import evaluate_policy
    from mofql.train import run

    config = TrainConfig(
        arena_width=10_000.0,
        arena_height=10_000.0,
        evader_speed=1000.0,
        pursuer_speed=1000.0,
        target_x=10_000.0,
        start_evader_y_max=9_999.0,
        bonus_target=(1e6, 1e6, 1e6),
        bonus_captured=(-1e6, -1e6, -1e6),
        episodes=2,
        max_steps=20,
        eval_starts=1,
        probe_every=0,
        train_scenarios=(),
    )
    evaluation = evaluate_policy(run(config).policy, starts=4)
    numbers = []

    def collect(value):
        if isinstance(value, dict):
            for item in value.values():
                collect(item)
        elif isinstance(value, list | tuple):
            for item in value:
                collect(item)
        elif isinstance(value, float):
            numbers.append(value)

    collect(evaluation)
    assert numbers and all(math.isfinite(n) for n in numbers)
