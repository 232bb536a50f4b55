from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import mofql  # noqa: F401  (registers the environment)
from mofql.config import TrainConfig
from mofql.env import DiscreteSteering, PursuitEvasionEnv
from tests.configs import paper_game


def test_registered_with_a_vector_reward_space():
    env = gym.make("mofql/PursuitEvasion-v0")
    obs, _ = env.reset(seed=0)
    assert obs.shape == (5,)  # the default inputs [d_ET, d_EP, d_EO, beta_T, beta_P]
    assert env.unwrapped.reward_space.shape == (3,)
    _, reward, *_ = env.step(env.action_space.sample())
    assert reward.shape == (3,)
    assert env.unwrapped.reward_space.contains(reward)


def test_seeded_reset_is_reproducible_and_follows_the_start_rules():
    env = PursuitEvasionEnv()
    for seed in range(30):
        _, a = env.reset(seed=seed)
        _, b = env.reset(seed=seed)
        np.testing.assert_array_equal(a["state"], b["state"])
        ex, ey, eh, px, py, ph = a["state"]
        assert ex == 1.0 and 1.0 <= ey <= 9.0 and eh == 0.0
        assert 0 <= px <= 5 and 0 <= py <= 10
        assert math.hypot(px - ex, py - ey) >= 3.0
        assert ph == pytest.approx(math.atan2(ey - py, ex - px))


def test_a_callable_pursuer_strategy_steers_the_pursuer():
    env = PursuitEvasionEnv(paper_game(), pursuer=lambda state, params: params.max_steering)
    env.reset(options={"state": [1.0, 8.0, 0.0, 1.0, 1.0, 0.0]})
    env.step(0.0)
    assert env.state[5] == pytest.approx(0.1 * 1.1 * (math.pi / 3) / 0.5)


def test_state_given_as_evader_and_pursuer_faces_the_evader():
    env = PursuitEvasionEnv()
    _, info = env.reset(options={"state": {"evader": (1.0, 5.0, 0.0), "pursuer": (4.0, 1.0)}})
    assert info["state"][5] == pytest.approx(math.atan2(4.0, -3.0))


def test_a_bad_start_state_is_refused():
    env = PursuitEvasionEnv()
    with pytest.raises(ValueError, match="6 finite numbers"):
        env.reset(options={"state": [1.0, 2.0]})
    with pytest.raises(ValueError, match="6 finite numbers"):
        env.reset(options={"state": [1.0, 2.0, 0.0, 3.0, np.nan, 0.0]})


def test_discrete_steering_passes_the_gymnasium_checker():
    env = DiscreteSteering(PursuitEvasionEnv(render_mode="rgb_array"))
    with warnings.catch_warnings():
        # any other complaint of the checker fails the test; these three are by design: the
        # reward is a vector, the checker is handed the wrapper on purpose, and so without
        # the spec a gymnasium.make would give it (its render check is of this env's mode)
        warnings.filterwarnings("error", module="gymnasium")
        warnings.filterwarnings("ignore", message=r".*reward returned by `step\(\)` must be")
        warnings.filterwarnings("ignore", message=r".*is different from the unwrapped version")
        warnings.filterwarnings("ignore", message=r".*due to the environment not having a spec")
        check_env(env)
    assert env.action_space == gym.spaces.Discrete(7)
    assert env.reward_space is env.unwrapped.reward_space and env.reward_dim == 3


@pytest.mark.parametrize("seed", range(3))
def test_a_discrete_action_steers_as_its_angle_does_in_the_continuous_env(seed):
    config = TrainConfig()
    continuous = PursuitEvasionEnv(config)
    discrete = DiscreteSteering(PursuitEvasionEnv(config))
    np.testing.assert_array_equal(continuous.reset(seed=seed)[0], discrete.reset(seed=seed)[0])
    rng = np.random.default_rng(seed)
    while True:
        k = int(rng.integers(config.n_actions))
        expected = continuous.step(np.array([config.actions[k]]))
        got = discrete.step(k)
        np.testing.assert_array_equal(got[0], expected[0])  # observation
        np.testing.assert_array_equal(got[1], expected[1])  # vector reward
        assert got[2:4] == expected[2:4]
        np.testing.assert_array_equal(got[4]["state"], expected[4]["state"])
        assert got[4]["outcome"] == expected[4]["outcome"]
        if got[2] or got[3]:
            break


def test_discrete_steering_with_fewer_actions_spreads_them_over_the_limit():
    env = DiscreteSteering(PursuitEvasionEnv(), n_actions=3)
    assert env.action_space == gym.spaces.Discrete(3)
    np.testing.assert_allclose(env.actions, [-math.pi / 3, 0.0, math.pi / 3])
    for bad in (1, 2.5, True):
        with pytest.raises(ValueError, match="n_actions"):
            DiscreteSteering(PursuitEvasionEnv(), n_actions=bad)


def test_the_discrete_env_is_registered():
    env = gym.make("mofql/PursuitEvasionDiscrete-v0", config=paper_game(n_actions=5))
    assert env.action_space == gym.spaces.Discrete(5)
    assert env.get_wrapper_attr("reward_dim") == 3
    reward_space = env.get_wrapper_attr("reward_space")
    env.reset(seed=0)
    _, reward, *_ = env.step(4)
    assert reward.shape == (3,) and reward_space.contains(reward)
    # 4: full left, for one physics step (a decision every step)
    assert env.unwrapped.state[2] == pytest.approx(0.1 * (math.pi / 3) / 0.5)


@pytest.mark.parametrize("action", [-1, 7, np.int64(7), 1.0, True, np.array([1, 2]), "1"])
def test_an_invalid_discrete_action_is_refused(action):
    env = DiscreteSteering(PursuitEvasionEnv())
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"integer in \[0, 7\)"):
        env.step(action)
    env.step(np.int64(6))  # numpy integers are actions too


@pytest.mark.parametrize("inputs", ["paper", "bearings", "bearings_obstacle"])
def test_the_env_observes_what_the_policy_observes(inputs):
    from mofql.train import run

    config = TrainConfig(
        inputs=inputs, bearing_sets=4, episodes=2, n_rays=3, eval_starts=1, probe_every=0
    )
    policy = run(config).policy
    env = PursuitEvasionEnv(config)
    assert env.observation_space.shape == (len(policy.input_names),)
    rng = np.random.default_rng(0)
    for seed in range(5):
        obs, info = env.reset(seed=seed)
        for _ in range(30):
            np.testing.assert_array_equal(obs, policy.observe(info["state"]))
            assert env.observation_space.contains(obs)
            obs, _, terminated, truncated, info = env.step(rng.uniform(-1, 1, 1))
            if terminated or truncated:
                break
    assert policy.observe(info["state"]).tolist() == obs.tolist()


def _drawn(frame, colour, alpha=1.0):
    """The pixels of `frame` that show `colour` drawn with `alpha` over the white figure."""
    from matplotlib.colors import to_rgb

    expected = 255 - alpha * (255 - 255 * np.array(to_rgb(colour)))
    return np.all(np.abs(frame.astype(float) - expected) <= 3, axis=-1)


# the evader at (1, 8) heading for +x, the pursuer 7 m below it: nothing ends for seconds
CLEAR_START = {"evader": (1.0, 8.0, 0.0), "pursuer": (1.0, 1.0)}


def test_rgb_array_frames_draw_the_arena_and_the_players_as_they_move():
    from mofql.plots import EVADER_COLOUR, OBSTACLE_COLOUR, PURSUER_COLOUR, TARGET_COLOUR

    env = PursuitEvasionEnv(render_mode="rgb_array")
    env.reset(options={"state": CLEAR_START})
    first = env.render()
    assert first.shape == (480, 480, 3) and first.dtype == np.uint8
    # the target and the obstacle as the rollout figures draw them, and both players
    assert _drawn(first, TARGET_COLOUR, alpha=0.35).sum() > 1000
    assert _drawn(first, OBSTACLE_COLOUR, alpha=0.8).sum() > 1000
    for _ in range(4):  # 2 s straight ahead
        env.step([0.0])
    later = env.render()
    evader_before, evader_after = (np.nonzero(_drawn(f, EVADER_COLOUR))[1] for f in (first, later))
    pursuer_before, pursuer_after = (
        np.nonzero(_drawn(f, PURSUER_COLOUR))[0] for f in (first, later)
    )
    assert evader_before.size and pursuer_before.size
    # the evader drove 2 m to the right (its path and dot reach further right), the pursuer
    # towards it (up the picture); 2 m is about 80 pixels
    assert evader_after.max() - evader_before.max() > 60
    assert pursuer_after.min() < pursuer_before.min() - 40
    env.close()


def test_a_frame_after_a_new_start_shows_that_start_alone():
    played = PursuitEvasionEnv(render_mode="rgb_array")
    played.reset(seed=0)
    for _ in range(3):
        played.step([0.5])
        played.render()
    fresh = PursuitEvasionEnv(render_mode="rgb_array")
    for env in (played, fresh):
        env.reset(options={"state": CLEAR_START})
    np.testing.assert_array_equal(played.render(), fresh.render())


def test_a_frame_draws_every_physics_step_and_at_the_end_the_outcome():
    from mofql.plots import ArenaFrames

    # straight ahead, the pursuer 1 m behind: captured within a few decisions of 5 steps
    start = {"evader": (5.0, 8.0, 0.0), "pursuer": (4.0, 8.0)}
    env = PursuitEvasionEnv(render_mode="rgb_array")
    _, info = env.reset(options={"state": start})
    while info["outcome"] is None:
        *_, info = env.step([0.0])
    assert info["outcome"] == "captured"
    # the same game a physics step at a time: the states the frame's paths go through
    fine = PursuitEvasionEnv(TrainConfig(decision_interval=1))
    _, info = fine.reset(options={"state": start})
    states = [info["state"]]
    while info["outcome"] is None:
        *_, info = fine.step([0.0])
        states.append(info["state"])
    frames = ArenaFrames(TrainConfig())
    np.testing.assert_array_equal(env.render(), frames.frame(states, "captured"))
    # the title says captured: a frame of the same states still running differs
    assert not np.array_equal(env.render(), frames.frame(states, None))


def test_an_unknown_render_mode_is_refused_naming_the_one_there_is():
    with pytest.raises(ValueError, match="must be one of rgb_array or None, got 'human'"):
        PursuitEvasionEnv(render_mode="human")
    with pytest.raises(ValueError, match="got 'rgb'"):
        gym.make("mofql/PursuitEvasionDiscrete-v0", render_mode="rgb")


def test_the_fps_is_the_decision_rate_in_game_time():
    assert PursuitEvasionEnv().metadata["render_fps"] == 2.0  # dt 0.1 s, 5 steps a decision
    assert PursuitEvasionEnv.metadata["render_fps"] == 2.0
    env = gym.make("mofql/PursuitEvasionDiscrete-v0", config=paper_game())  # every step
    assert env.metadata["render_fps"] == pytest.approx(10.0)


def test_render_without_a_render_mode_warns_and_draws_nothing():
    env = PursuitEvasionEnv()
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="without a render_mode"):
        assert env.render() is None


@pytest.mark.parametrize("env_id", ["mofql/PursuitEvasion-v0", "mofql/PursuitEvasionDiscrete-v0"])
def test_registered_with_the_envs_own_time_limit(env_id):
    assert gym.spec(env_id).max_episode_steps == TrainConfig().max_decisions == 80
    env = gym.make(env_id, render_mode="rgb_array")
    assert env.spec.max_episode_steps == 80 and env.render_mode == "rgb_array"


def _play_out(env, action):
    """Steps to the end of the episode: (decisions, terminated, truncated, info)."""
    decisions = 0
    while True:
        *_, terminated, truncated, info = env.step(action)
        decisions += 1
        if terminated or truncated:
            return decisions, terminated, truncated, info


def test_the_time_limit_and_the_envs_timeout_end_an_episode_at_the_same_step():
    # circling at full steering, the pursuer driving off straight down: nothing but time ends it
    start = [2.0, 8.0, 0.0, 1.0, 1.0, -math.pi / 2]
    ends = []
    for max_episode_steps in (None, -1):  # the registered TimeLimit, and none
        env = gym.make(
            "mofql/PursuitEvasion-v0", pursuer="straight", max_episode_steps=max_episode_steps
        )
        env.reset(options={"state": start})
        ends.append(_play_out(env, [math.pi / 3]))
    for decisions, terminated, truncated, info in ends:
        assert (decisions, terminated, truncated) == (80, False, True)
        assert info["outcome"] == "timeout" and info["steps"] == 400
    # another time limit: the recipe of mofql.env's docstring; 32 steps are 7 decisions, the
    # last of 2 steps
    config = TrainConfig(max_steps=32, pursuer="straight")
    env = gym.make("mofql/PursuitEvasion-v0", config=config, max_episode_steps=config.max_decisions)
    assert env.spec.max_episode_steps == 7
    env.reset(options={"state": start})
    decisions, terminated, truncated, info = _play_out(env, [math.pi / 3])
    assert (decisions, truncated, info["outcome"], info["physics_steps"]) == (7, True, "timeout", 2)


def test_record_video_writes_each_step_of_an_episode(tmp_path):
    pytest.importorskip("moviepy", reason="moviepy (the dev extra)")
    imageio = pytest.importorskip("imageio", reason="imageio (moviepy's)")
    env = gym.make("mofql/PursuitEvasion-v0", render_mode="rgb_array", max_episode_steps=6)
    env = gym.wrappers.RecordVideo(env, str(tmp_path / "videos"), disable_logger=True)
    env.reset(options={"state": CLEAR_START})
    decisions, _, truncated, _ = _play_out(env, [0.0])
    env.close()
    assert (decisions, truncated) == (6, True)
    (video,) = (tmp_path / "videos").glob("*.mp4")
    assert video.stat().st_size > 0
    with imageio.v2.get_reader(video, "ffmpeg") as reader:
        frames = [frame for frame in reader]
        assert reader.get_meta_data()["fps"] == 2.0
    assert len(frames) == 7  # the start and each of the 6 decisions
    assert frames[0].shape == (480, 480, 3)


def test_mo_gymnasium_makes_the_env_with_its_vector_reward():
    mo_gymnasium = pytest.importorskip("mo_gymnasium", reason="mo-gymnasium (the dev extra)")
    env = mo_gymnasium.make("mofql/PursuitEvasion-v0")
    env.reset(seed=0)
    _, reward, *_ = env.step([0.0])
    assert reward.shape == (3,) and env.unwrapped.reward_space.contains(reward)
    # and its wrappers take it: a linear scalarisation of that vector
    weights = np.array([0.2, 0.5, 0.3])
    scalar = mo_gymnasium.wrappers.LinearReward(
        mo_gymnasium.make("mofql/PursuitEvasion-v0"), weights
    )
    scalar.reset(seed=0)
    _, value, *_, info = scalar.step([0.0])
    np.testing.assert_array_equal(info["vector_reward"], reward)
    assert value == pytest.approx(weights @ reward)


def test_human_mode_is_gymnasiums_window_of_the_rgb_array_frames(monkeypatch):
    pytest.importorskip("pygame", reason="pygame-ce (mo-gymnasium's, the dev extra)")
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")  # no display needed
    with pytest.warns(UserWarning, match="HumanRendering wrapper is being applied"):
        env = gym.make("mofql/PursuitEvasion-v0", render_mode="human")
    env.reset(seed=0)
    assert env.unwrapped.render_mode == "rgb_array"
    assert env.window.get_size() == (480, 480)  # the window shows the frames
    env.close()
