from __future__ import annotations

import io
import json
import math
import zipfile

import numpy as np
import pytest

from mofql.agent import stored_tables
from mofql.config import BEFORE_SETTING, TrainConfig
from mofql.policy import Policy, game_state
from mofql.train import Checkpoint, run


def test_act_for_any_preference_is_a_steering_angle_in_range(small_result):
    policy = small_result.policy
    x = policy.observe(game_state((1.0, 5.0, 0.0), (3.0, 1.0)))
    for theta in np.linspace(0, math.pi / 2, 7):
        for phi in np.linspace(0, math.pi / 2, 7):
            steering = policy.act(x, theta, phi)
            assert abs(steering) <= policy.config.max_steering + 1e-12


# pi/2 and 0 as a user types them: rounded to 3 or 4 decimals, a rounding error below zero
ROUNDED = [(1.571, math.pi / 2), (1.5708, math.pi / 2), (1.5707, 1.5707), (-1e-4, 0.0)]


@pytest.mark.parametrize("typed, meant", ROUNDED)
def test_an_angle_rounded_past_a_bound_is_served_as_the_bound(small_result, typed, meant):
    policy = small_result.policy
    x = policy.observe(game_state((1.0, 5.0, 0.0), (3.0, 1.0)))
    for theta, phi in ((typed, 0.3), (0.3, typed), (typed, typed)):
        exact = (meant if theta == typed else theta, meant if phi == typed else phi)
        assert policy.act(x, theta, phi) == policy.act(x, *exact)
        chosen = policy.explain(x, theta, phi).actions
        assert np.array_equal(chosen, policy.explain(x, *exact).actions)
        assert policy.act_batch([x], [theta], [phi]).tolist() == [policy.act(x, *exact)]
        assert np.array_equal(policy.rule_actions(theta, phi), policy.rule_actions(*exact))


@pytest.mark.parametrize("far", [1.5718, 1.6, -0.0011, 3.0])
def test_an_angle_beyond_the_tolerance_is_refused_saying_what_is_taken(small_result, far):
    policy = small_result.policy
    x = policy.observe(game_state((1.0, 5.0, 0.0), (3.0, 1.0)))
    said = r"phi must be an angle in \[0, pi/2\] .*up to 0.001 rad outside it is taken as"
    with pytest.raises(ValueError, match=said):
        policy.act(x, 0.3, far)
    with pytest.raises(ValueError, match="phi 0 must be an angle in"):
        policy.act_batch([x], [0.3], [far])


def test_explanation_adds_up_to_the_steering(small_paper_result):
    e = small_paper_result.policy.explain([6.0, 4.0, 3.0, 0.1], 0.6, 0.9)
    assert e.strengths.sum() == pytest.approx(1.0)
    assert e.steering == pytest.approx(float(e.strengths @ e.action_values))


def test_act_follows_the_front_point_closest_to_the_preference(small_paper_result):
    """The paper's measure: the front point closest to the preference's ray."""
    from mofql.fuzzy import fire
    from mofql.pareto import closest_to_ray

    policy = small_paper_result.policy
    assert policy.config.preference_measure == "ray"
    x = np.array([7.0, 3.0, 2.5, 0.0])
    rules, strengths = fire(policy.grid, x)
    expected = 0.0
    for rule, strength in zip(rules, strengths, strict=True):
        front, actions = policy.front(int(rule))
        j = closest_to_ray(front, policy.reference, 1.2, 0.3)
        expected += strength * policy.config.actions[actions[j]]
    assert policy.act(x, 1.2, 0.3) == pytest.approx(expected)


def test_rollout_ends_with_an_outcome_and_its_return(small_result):
    policy = small_result.policy
    start = game_state((1.0, 5.0, 0.0), (3.0, 1.0))
    r = policy.rollout(start, math.pi / 4, math.pi / 4)
    assert r.outcome in {"target", "captured", "collision", "out_of_bounds", "timeout"}
    assert r.trajectory.shape == (r.steps + 1, 6)
    np.testing.assert_array_equal(r.trajectory[0], start)
    short = policy.rollout(start, math.pi / 4, math.pi / 4, max_steps=3)
    assert short.steps <= 3


def test_the_front_at_a_state_is_the_global_q_of_every_ray_there(small_result):
    """What the service stores and answers as a policy's front: the default start is the
    first fixed evaluation start (where training measures the global hypervolume), and the
    front there, or at any state, holds each training ray's angles and `Q*_i(x)`."""
    from mofql.starts import evaluation_starts

    policy = small_result.policy
    start = policy.default_start()
    np.testing.assert_array_equal(start, evaluation_starts(policy.config)[0])
    other = game_state((1.0, 5.0, 0.0), (3.0, 1.0))
    for state, rows in ((start, policy.front_at()), (other, policy.front_at(other))):
        q = policy.global_q(policy.observe(state))
        assert [r["ray"] for r in rows] == list(range(policy.config.n_rays))
        assert [[r["theta"], r["phi"]] for r in rows] == policy.ray_angles.tolist()
        assert [[r["q_ep"], r["q_et"], r["q_eo"]] for r in rows] == q.tolist()
        assert json.loads(json.dumps(rows)) == rows  # plain numbers, as stored and served
    assert policy.front_at(start) == policy.front_at()
    with pytest.raises(ValueError, match="game state"):
        policy.front_at([1.0, 5.0, 0.0])


def test_save_and_load_round_trip(small_result, tmp_path):
    policy = small_result.policy
    path = tmp_path / "p.npz"
    policy.save(path)
    loaded = Policy.load(path)
    assert loaded.config == policy.config
    stored = stored_tables(policy.tables)  # what lies past a set's count is not kept
    for name in policy.tables._fields:
        if name == "visits":  # training state: a checkpoint's, not the policy file's
            assert not loaded.tables.visits.any() and policy.tables.visits.any()
            continue
        np.testing.assert_array_equal(getattr(loaded.tables, name), getattr(stored, name))
    x = [5.0, 4.0, 2.0, -0.3, 1.2]  # the default inputs [d_ET, d_EP, d_EO, beta_T, beta_P]
    assert loaded.act(x, 0.3, 1.1) == policy.act(x, 0.3, 1.1)


def _rewrite(data: bytes, **replace) -> bytes:
    archive = dict(np.load(io.BytesIO(data)))
    archive.update(replace)
    buffer = io.BytesIO()
    np.savez(buffer, **archive)
    return buffer.getvalue()


def _header(**fields) -> np.ndarray:
    return np.frombuffer(json.dumps(fields).encode(), dtype=np.uint8)


def test_newer_broken_and_foreign_files_are_refused(small_result, tmp_path):
    data = small_result.policy.to_bytes()
    config = small_result.policy.config.to_dict()
    cases = {
        "newer": (
            _rewrite(data, header=_header(format="mofql-policy", version=2, config=config)),
            "version 2.*upgrade mofql",
        ),
        "foreign": (_rewrite(data, header=_header(format="other")), "not a mofql policy"),
        "truncated": (data[: len(data) // 2], "not a mofql policy|damaged"),
        "garbage": (b"hello", "not a mofql policy"),
        "wrong shape": (_rewrite(data, counts=np.ones((2, 2), dtype=np.int64)), "damaged"),
        "nan": (
            _rewrite(data, points=np.full_like(small_result.policy.tables.points, np.nan)),
            "NaN",
        ),
    }
    for name, (content, message) in cases.items():
        path = tmp_path / f"{name}.npz"
        path.write_bytes(content)
        with pytest.raises(ValueError, match=message):
            Policy.load(path)
    with pytest.raises(ValueError, match="cannot read"):
        Policy.load(tmp_path / "missing.npz")
    assert zipfile.is_zipfile(io.BytesIO(data))


def test_queries_validate_their_input(small_result):
    policy = small_result.policy
    with pytest.raises(ValueError, match="theta"):
        policy.act([1, 2, 3, 0, 0], 2.0, 0.1)
    with pytest.raises(ValueError, match="5 values"):  # the default inputs: 5
        policy.act([1, 2, 3], 0.1, 0.1)
    with pytest.raises(ValueError, match="rule must be"):
        policy.q_sets(99999)
    with pytest.raises(ValueError, match="game state"):
        policy.rollout([1, 2, 3], 0.1, 0.1)
    far = game_state((1e308, -1e308, 0.0), (-1e308, 1e308))  # finite, but distances overflow
    with pytest.raises(ValueError, match="too far out"):
        policy.observe(far)
    with pytest.raises(ValueError, match="too far out"):
        policy.rollout(far, 0.1, 0.1)


def test_a_bearings_policy_takes_its_five_inputs_and_names_them_otherwise():
    from mofql.config import TrainConfig
    from mofql.train import run

    policy = run(TrainConfig(inputs="bearings", episodes=3, n_rays=3, eval_starts=1)).policy
    assert policy.input_names == ("d_ET", "d_EP", "d_EO", "beta_T", "beta_P")
    x = policy.observe(game_state((1.0, 5.0, -math.pi / 2), (1.0, 8.0)))
    np.testing.assert_allclose(x[3:], [math.pi / 2, math.pi])  # target left, pursuer behind
    e = policy.explain(x, 0.4, 1.2)
    assert len(e.rules) <= 32 and e.strengths.sum() == pytest.approx(1.0)
    assert policy.act(x.tolist(), 0.4, 1.2) == e.steering
    assert policy.global_q(x).shape == (3, 3)
    named = r"holds 5 values \[d_ET, d_EP, d_EO, beta_T, beta_P\] \(inputs 'bearings'\), got 4"
    with pytest.raises(ValueError, match=named):
        policy.act([6.0, 3.0, 2.5, 0.2], 0.4, 1.2)
    with pytest.raises(ValueError, match=named.replace("got 4", "got 6")):
        policy.explain(np.zeros(6), 0.4, 1.2)
    with pytest.raises(ValueError, match="holds 5 values"):
        policy.global_q([1.0, 2.0])
    loaded = Policy.from_bytes(policy.to_bytes())
    assert loaded.config.inputs == "bearings" and loaded.act(x, 0.4, 1.2) == e.steering


def test_a_file_from_before_a_setting_loads_with_what_it_was_trained_with(tmp_path):
    """A policy file or checkpoint whose config lacks settings newer than it was trained
    with their values of then (the paper's), not with today's defaults."""
    assert all(getattr(TrainConfig(), k) != v for k, v in BEFORE_SETTING.items())
    result = run(TrainConfig.preset("paper", episodes=4, n_rays=3, seed=2, eval_starts=2))
    policy = result.policy
    config = policy.config.to_dict()
    for name in BEFORE_SETTING:
        del config[name]
    old = _rewrite(
        policy.to_bytes(), header=_header(format="mofql-policy", version=1, config=config)
    )
    path = tmp_path / "old.npz"
    path.write_bytes(old)
    loaded = Policy.load(path)
    assert loaded.config == policy.config
    assert loaded.input_names == ("d_ET", "d_EP", "d_EO", "b_E")
    x = [5.0, 4.0, 2.0, -0.3]
    assert loaded.act(x, 0.3, 1.1) == policy.act(x, 0.3, 1.1)
    checkpoint = Checkpoint(policy.config, 4, result.steps, policy.tables)
    archive = dict(np.load(io.BytesIO(checkpoint.to_bytes())))
    header = json.loads(bytes(archive["header"]).decode())
    header["config"] = config
    archive["header"] = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
    buffer = io.BytesIO()
    np.savez(buffer, **archive)
    assert Checkpoint.from_bytes(buffer.getvalue()).config == policy.config


@pytest.mark.parametrize("fixture", ["small_result", "small_paper_result"])
def test_batches_equal_one_state_at_a_time(fixture, request):
    policy = request.getfixturevalue(fixture).policy
    rng = np.random.default_rng(3)
    n = 400
    xy = rng.uniform(-2.0, 12.0, (n, 4))  # inside and outside the arena
    states = np.column_stack(
        [xy[:, :2], rng.uniform(-7, 7, n), xy[:, 2:], rng.uniform(-math.pi, math.pi, n)]
    )
    observations = policy.observe_batch(states)
    assert np.array_equal(observations, [policy.observe(s) for s in states])
    facing = policy.observe_batch(states[:, :5])  # the pursuer facing the evader
    expected = [policy.observe(game_state(tuple(s[:3]), tuple(s[3:5]))) for s in states]
    assert np.array_equal(facing, expected)
    thetas, phis = rng.uniform(0, math.pi / 2, n), rng.uniform(0, math.pi / 2, n)
    each = policy.act_batch(observations, thetas, phis)
    assert each.tolist() == [
        policy.act(x, t, p) for x, t, p in zip(observations, thetas, phis, strict=True)
    ]
    assert policy.act_batch(observations, 0.3, 1.2).tolist() == [
        policy.act(x, 0.3, 1.2) for x in observations
    ]


def test_nearest_ray_serving_answers_every_preference_as_its_nearest_training_ray(
    small_result,
):
    """`serving = "nearest_ray"`: the policy a preference gets is the one training
    bootstrapped under the training ray at the least angle from it."""
    from mofql.pareto import ray_direction

    own = small_result.policy
    nearest = Policy(own.config.replace(serving="nearest_ray"), own.tables)
    rng = np.random.default_rng(5)
    states = np.column_stack(
        [rng.uniform(0, 10, (50, 2)), rng.uniform(-3, 3, 50), rng.uniform(0, 10, (50, 2))]
    )
    observations = nearest.observe_batch(states)
    rays = own.config.ray_directions
    thetas, phis = rng.uniform(0, math.pi / 2, 50), rng.uniform(0, math.pi / 2, 50)
    changed = 0
    for x, state, theta, phi in zip(observations, states, thetas, phis, strict=True):
        k = int(np.argmax(rays @ ray_direction(theta, phi)))
        ray = tuple(own.ray_angles[k])
        assert nearest.act(x, theta, phi) == own.act(x, *ray)
        np.testing.assert_array_equal(nearest.rule_actions(theta, phi), own.rule_actions(*ray))
        start = np.append(state, 0.0)
        assert nearest.rollout(start, theta, phi).steps == own.rollout(start, *ray).steps
        changed += nearest.act(x, theta, phi) != own.act(x, theta, phi)
    assert changed > 0  # serving by the ray is not serving by the preference
    assert nearest.act_batch(observations, thetas, phis).tolist() == [
        nearest.act(x, t, p) for x, t, p in zip(observations, thetas, phis, strict=True)
    ]
    # a training ray is served as itself either way
    for theta, phi in own.ray_angles:
        np.testing.assert_array_equal(
            nearest.rule_actions(theta, phi), own.rule_actions(theta, phi)
        )


def test_batches_refuse_what_is_wrong_naming_the_row(small_result):
    policy = small_result.policy
    good = np.tile([1.0, 5.0, 0.0, 3.0, 1.0, 0.0], (3, 1))
    with pytest.raises(ValueError, match="rows of 5 or 6 numbers"):
        policy.observe_batch(good[:, :4])
    bad = good.copy()
    bad[2, 0] = np.nan
    with pytest.raises(ValueError, match="game state 2 is not finite"):
        policy.observe_batch(bad)
    x = policy.observe_batch(good)
    with pytest.raises(ValueError, match="rows of 5 values"):
        policy.act_batch(x[:, :4], 0.0, 0.0)
    with pytest.raises(ValueError, match="one preference for all 3 observations or one each"):
        policy.act_batch(x, [0.1, 0.2], [0.1, 0.2])
    with pytest.raises(ValueError, match="theta 1 must be an angle"):
        policy.act_batch(x, [0.1, 2.0, 0.1], [0.1, 0.2, 0.3])
