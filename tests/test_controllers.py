from __future__ import annotations

import math
from collections import Counter

import numpy as np
import pytest

from mofql.controllers import CONTROLLERS, OBSTACLE_MARGIN, controller_steering
from mofql.env import PursuitEvasionEnv
from mofql.starts import evaluation_starts
from tests.configs import paper_game

# the paper's game: one env step is one physics step (the controllers steer anew every dt),
# and leaving the arena ends the episode
GAME = paper_game()


def rollout(name, start, config=GAME, pursuer=None, steps=None):
    """The infos of an episode of controller `name` from `start`: the reset's, then one per
    step until the episode ends (or after `steps` steps)."""
    env = PursuitEvasionEnv(config, pursuer=pursuer)
    _, info = env.reset(options={"state": start})
    infos = [info]
    while steps is None or len(infos) <= steps:
        steering = controller_steering(name, info["state"], config)
        _, _, terminated, truncated, info = env.step(np.array([steering]))
        infos.append(info)
        if terminated or truncated:
            break
    return infos


def test_straight_never_steers_and_runs_into_the_obstacle():
    # the pursuer starts far off and drives away, so only the obstacle can end the run
    infos = rollout("straight", [1.0, 5.0, 0.0, 0.5, 0.5, -math.pi / 2], pursuer="straight")
    assert infos[-1]["outcome"] == "collision"
    assert all(info["state"][2] == 0.0 for info in infos)
    assert infos[-1]["state"][0] == pytest.approx(4.0, abs=0.11)  # the obstacle's near edge


def test_go_to_target_on_a_clear_path_reaches_the_target():
    # the line from (1, 8.5) to the target centre passes 1.8 m from the obstacle centre
    infos = rollout("go_to_target", [1.0, 8.5, 0.0, 0.5, 0.5, 0.0])
    assert infos[-1]["outcome"] == "target"
    assert min(info["d_EO"] for info in infos) > OBSTACLE_MARGIN
    # it turns toward the target at once: straight on it would leave the arena at y = 8.5
    assert infos[10]["state"][2] < -0.3


def test_go_to_target_goes_around_an_obstacle_in_the_way():
    infos = rollout("go_to_target", [1.0, 5.0, 0.0, 0.5, 0.5, -math.pi / 2], pursuer="straight")
    assert infos[-1]["outcome"] == "target"
    d_eo = [info["d_EO"] for info in infos]
    assert min(d_eo) >= OBSTACLE_MARGIN - 0.05
    # it passes the obstacle beside it, not through it
    beside = [info["state"][1] for info in infos if abs(info["state"][0] - 5.0) < 0.1]
    assert beside and all(abs(y - 5.0) >= 1.0 + OBSTACLE_MARGIN - 0.05 for y in beside)


def test_flee_turns_away_from_the_pursuer_and_gains_distance():
    # a pursuer slower than the evader, so fleeing straight away gains (1 - 0.5) dt a step
    config = paper_game(pursuer_speed=0.5)
    infos = rollout("flee", [3.0, 8.0, math.pi / 4, 1.0, 8.0, 0.0], config, steps=20)
    d_ep = np.array([info["d_EP"] for info in infos])
    assert len(d_ep) == 21 and np.all(np.diff(d_ep) > 0.0)
    ex, ey, heading, px, py, _ = infos[-1]["state"]
    assert abs(heading - math.atan2(ey - py, ex - px)) < 0.05
    assert np.diff(d_ep)[-1] == pytest.approx(0.05, abs=0.005)


def test_go_to_target_from_the_standard_starts_never_collides_nor_leaves_the_arena():
    config = paper_game(eval_starts=200, eval_seed=4242)
    outcomes = Counter(
        rollout("go_to_target", start, config)[-1]["outcome"] for start in evaluation_starts(config)
    )
    assert outcomes["collision"] == 0 and outcomes["out_of_bounds"] == 0
    # measured: 117 target, 83 captured (the faster pursuer catches it on the rest)
    assert 0.35 <= outcomes["target"] / 200 <= 0.75
    assert outcomes["target"] + outcomes["captured"] == 200


def test_the_controllers_are_checked_by_name_and_state():
    state = [1.0, 5.0, 0.0, 0.5, 0.5, 0.0]
    assert set(CONTROLLERS) == {"straight", "go_to_target", "flee", "evade_to_target"}
    with pytest.raises(ValueError, match="unknown controller"):
        controller_steering("chase", state, GAME)
    for bad in ([1.0, 2.0], [1.0, 5.0, 0.0, 0.5, np.nan, 0.0]):
        with pytest.raises(ValueError, match="6 finite numbers"):
            controller_steering("flee", bad, GAME)
    # steering stays within the limit even for a target right behind
    behind = controller_steering("go_to_target", [8.0, 5.0, math.pi, 0.5, 0.5, 0.0], GAME)
    assert abs(behind) == pytest.approx(GAME.max_steering)


def test_evade_to_target_swerves_round_a_pursuer_that_catches_go_to_target():
    # the pursuer 3 m below the evader, heading up at it: go_to_target's turn toward the
    # target lets the faster pursuer close in; evade_to_target's lookahead sees the capture
    start = [1.0, 8.0, 0.0, 1.0, 5.0, math.pi / 2]
    assert rollout("go_to_target", start)[-1]["outcome"] == "captured"
    infos = rollout("evade_to_target", start)
    assert infos[-1]["outcome"] == "target"
    assert min(info["d_EP"] for info in infos) > GAME.capture_radius
    assert min(info["d_EO"] for info in infos) > 0.0


def test_evade_to_target_on_a_clear_path_goes_as_go_to_target_does():
    # nothing threatens it: the first candidate direction, go_to_target's own, wins every step
    start = [3.0, 8.5, 0.0, 1.0, 7.0, 0.0]
    ahead, plain = rollout("evade_to_target", start), rollout("go_to_target", start)
    assert ahead[-1]["outcome"] == plain[-1]["outcome"] == "target"
    assert len(ahead) == len(plain)


def test_evade_to_target_from_the_standard_starts_is_captured_less_than_go_to_target():
    config = paper_game(eval_starts=100, eval_seed=4242)
    starts = evaluation_starts(config)
    plain = Counter(rollout("go_to_target", s, config)[-1]["outcome"] for s in starts)
    ahead = Counter(rollout("evade_to_target", s, config)[-1]["outcome"] for s in starts)
    assert ahead["captured"] < plain["captured"] / 2
    assert ahead["target"] > plain["target"]
    assert ahead["collision"] == 0 and ahead["out_of_bounds"] == 0
