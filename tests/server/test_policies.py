"""The learned policy over HTTP equals the same policy used locally from its file."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mofql.agent import stored_tables
from mofql.policy import Policy, game_state
from mofql.preference import AXES
from tests.service import TINY, submit, wait_episode

STATE = {"evader": {"x": 1.0, "y": 5.0, "heading": 0.0}, "pursuer": {"x": 3.0, "y": 1.0}}


@pytest.fixture(scope="module")
def policy(service, finished_job) -> Policy:
    with service.client() as c:
        answer = c.get(f"/v1/policies/{finished_job['id']}/download")
    assert answer.status_code == 200
    assert answer.headers["content-type"] == "application/octet-stream"
    return Policy.from_bytes(answer.content)


def test_the_downloaded_policy_is_the_one_the_config_trains(policy, finished_job):
    import mofql

    local = mofql.run(mofql.TrainConfig.from_dict(finished_job["config"])).policy
    np.testing.assert_array_equal(policy.tables.counts, local.tables.counts)
    np.testing.assert_array_equal(policy.tables.points, stored_tables(local.tables).points)


@pytest.mark.parametrize("theta, phi", [(0.0, 0.0), (math.pi / 2, math.pi / 2), (0.7, 0.3)])
def test_act_on_a_state_answers_the_policys_steering_and_rules(
    client, finished_job, policy, theta, phi
):
    answer = client.post(
        f"/v1/policies/{finished_job['id']}/act", json={"state": STATE, "theta": theta, "phi": phi}
    )
    assert answer.status_code == 200, answer.text
    body = answer.json()
    x = policy.observe(game_state((1.0, 5.0, 0.0), (3.0, 1.0)))
    expected = policy.explain(x, theta, phi)
    assert body["steering"] == pytest.approx(expected.steering, abs=1e-12)
    assert body["observation"] == pytest.approx(x.tolist())
    assert [r["rule"] for r in body["rules"]] == expected.rules.tolist()
    assert [r["action"] for r in body["rules"]] == expected.actions.tolist()
    assert sum(r["strength"] for r in body["rules"]) == pytest.approx(1.0)


@pytest.mark.parametrize("name", list(AXES))
def test_a_named_preference_steers_exactly_as_its_axis_angles(client, finished_job, name):
    url = f"/v1/policies/{finished_job['id']}"
    theta, phi = AXES[name]
    angles, named = {"theta": theta, "phi": phi}, {"preference": name}
    act = [client.post(f"{url}/act", json={"state": STATE, **p}) for p in (angles, named)]
    assert act[0].status_code == act[1].status_code == 200, act[1].text
    assert act[1].json() == act[0].json()
    states = {"states": [[1.0, 5.0, 0.0, 3.0, 1.0], [4.0, 2.0, 1.0, 8.0, 8.0]]}
    batch = [client.post(f"{url}/act-batch", json={**states, **p}).json() for p in (angles, named)]
    assert batch[1] == batch[0]
    assert batch[0]["steering"][0] == act[0].json()["steering"]
    rollout = [client.post(f"{url}/rollout", json={"state": STATE, **p}) for p in (angles, named)]
    assert rollout[1].status_code == 200, rollout[1].text
    assert rollout[1].json() == rollout[0].json()


@pytest.mark.parametrize("route", ["act", "rollout", "act-batch"])
def test_pi_over_2_rounded_is_served_as_pi_over_2_and_beyond_the_tolerance_refused(
    client, finished_job, route
):
    url = f"/v1/policies/{finished_job['id']}/{route}"
    where = {"states": [[1.0, 5.0, 0.0, 3.0, 1.0]]} if route == "act-batch" else {"state": STATE}
    exact = client.post(url, json={**where, "theta": 0.3, "phi": math.pi / 2}).json()
    for typed in (1.571, 1.5708):
        rounded = client.post(url, json={**where, "theta": 0.3, "phi": typed})
        assert rounded.status_code == 200, rounded.text
        assert rounded.json() == exact
    far = client.post(url, json={**where, "theta": 0.3, "phi": 1.58})
    assert far.status_code == 422
    (error,) = far.json()["errors"]
    assert error["field"] == "phi"
    assert "phi must be an angle in [0, pi/2]" in error["message"]
    assert "up to 0.001 rad outside it is taken as the bound" in error["message"]
    assert error["message"].endswith("got 1.58")


@pytest.mark.parametrize(
    "preference, field, says",
    [
        ({"theta": 0.3, "phi": 0.2, "preference": "target"}, "preference", "not more than one"),
        ({"phi": 0.2, "preference": "evade"}, "preference", "not more than one"),
        ({}, "preference", "give theta and phi, or preference (preference: evade, target, "),
        ({"phi": 0.2}, "theta", "give theta with phi"),
        ({"preference": "north"}, "preference", "'evade', 'target' or 'obstacle'"),
    ],
)
@pytest.mark.parametrize("route", ["act", "rollout"])
def test_a_preference_is_theta_and_phi_or_a_name_not_both_nor_neither(
    client, finished_job, route, preference, field, says
):
    url = f"/v1/policies/{finished_job['id']}/{route}"
    answer = client.post(url, json={"state": STATE, **preference})
    assert answer.status_code == 422, answer.text
    (error,) = answer.json()["errors"]
    assert error["field"] == field and says in error["message"], error


def test_act_on_an_observation(client, finished_job, policy):
    # the default inputs: d_ET, d_EP, d_EO, beta_T, beta_P
    body = {"observation": [6.0, 3.0, 2.5, 0.2, -1.0], "theta": 0.4, "phi": 1.2}
    answer = client.post(f"/v1/policies/{finished_job['id']}/act", json=body).json()
    assert answer["steering"] == pytest.approx(policy.act(np.array(body["observation"]), 0.4, 1.2))


def test_a_policy_served_by_its_nearest_ray_answers_each_preference_as_that_ray(client):
    """`ray_layout = "vertices"` trains the axis preferences; `serving = "nearest_ray"`
    answers a preference with its nearest training ray's policy, over HTTP as locally."""
    from tests.service import wait_for

    config = {**TINY, "n_rays": 4, "ray_layout": "vertices", "serving": "nearest_ray"}
    job = wait_for(client, submit(client, config)["id"])
    assert job["status"] == "succeeded", job
    assert (job["config"]["ray_layout"], job["config"]["serving"]) == ("vertices", "nearest_ray")
    policy = Policy.from_bytes(client.get(f"/v1/policies/{job['id']}/download").content)
    np.testing.assert_allclose(policy.config.ray_directions[:3], np.eye(3), atol=1e-12)
    url = f"/v1/policies/{job['id']}/act"
    # near the target-only vertex: served as target only itself
    near = client.post(url, json={"state": STATE, "theta": 1.5, "phi": 1.5}).json()
    axis = client.post(url, json={"state": STATE, "theta": math.pi / 2, "phi": math.pi / 2})
    assert near["steering"] == axis.json()["steering"]
    x = policy.observe(game_state((1.0, 5.0, 0.0), (3.0, 1.0)))
    assert near["steering"] == pytest.approx(policy.act(x, math.pi / 2, math.pi / 2), abs=1e-12)


def test_act_on_an_observation_of_a_paper_inputs_policy_takes_its_four_inputs(client):
    """The inputs other than the default's (the bearings, 5 values): the paper's 4, with the
    heading."""
    from tests.service import wait_for

    job = wait_for(client, submit(client, {**TINY, "inputs": "paper"})["id"])
    assert job["status"] == "succeeded", job
    download = client.get(f"/v1/policies/{job['id']}/download")
    policy = Policy.from_bytes(download.content)
    assert policy.config.inputs == "paper"
    url = f"/v1/policies/{job['id']}/act"
    x = [6.0, 3.0, 2.5, 0.2]
    answer = client.post(url, json={"observation": x, "theta": 0.4, "phi": 1.2})
    assert answer.status_code == 200, answer.text
    assert answer.json()["steering"] == pytest.approx(policy.act(x, 0.4, 1.2), abs=1e-12)
    assert answer.json()["observation"] == x
    by_state = client.post(url, json={"state": STATE, "theta": 0.4, "phi": 1.2}).json()
    observed = policy.observe(game_state((1.0, 5.0, 0.0), (3.0, 1.0)))
    assert by_state["observation"] == pytest.approx(observed.tolist()) and len(observed) == 4
    wrong = client.post(url, json={"observation": [*x, -2.0], "theta": 0.4, "phi": 1.2})
    assert wrong.status_code == 422
    (error,) = wrong.json()["errors"]
    assert error["field"] == "observation"
    assert "(paper) are 4 values [d_ET, d_EP, d_EO, b_E], got 5" in error["message"]
    negative_distance = {"observation": [6.0, 3.0, -1.0, 0.0], "theta": 0.0, "phi": 0.0}
    negative = client.post(url, json=negative_distance)
    assert negative.status_code == 422
    assert [e["field"] for e in negative.json()["errors"]] == ["observation.2"]


def test_rollout_returns_the_greedy_episode(client, finished_job, policy):
    body = {"state": STATE, "theta": 0.5, "phi": 1.0}
    answer = client.post(f"/v1/policies/{finished_job['id']}/rollout", json=body)
    assert answer.status_code == 200, answer.text
    got = answer.json()
    expected = policy.rollout(game_state((1.0, 5.0, 0.0), (3.0, 1.0)), 0.5, 1.0)
    assert got["outcome"] == expected.outcome
    assert got["steps"] == expected.steps == len(got["trajectory"]) - 1
    assert got["return"] == pytest.approx(expected.episode_return.tolist())
    last = got["trajectory"][-1]
    assert [last["evader"]["x"], last["evader"]["y"]] == pytest.approx(expected.trajectory[-1, :2])
    assert got["trajectory"][0]["evader"] == {"x": 1.0, "y": 5.0, "heading": 0.0}


def test_front_at_the_default_and_at_a_given_state(client, finished_job, policy):
    stored = client.get(f"/v1/policies/{finished_job['id']}/front").json()
    start = policy.default_start()
    assert [stored["state"]["evader"]["y"], stored["state"]["pursuer"]["x"]] == pytest.approx(
        [start[1], start[3]]
    )
    expected = policy.global_q(policy.observe(start))
    np.testing.assert_allclose([r["q"] for r in stored["rays"]], expected, rtol=1e-12)
    assert len(stored["rays"]) == TINY["n_rays"]
    assert any(r["non_dominated"] for r in stored["rays"])

    params = {"evader_x": 1, "evader_y": 5, "evader_heading": 0, "pursuer_x": 3, "pursuer_y": 1}
    given = client.get(f"/v1/policies/{finished_job['id']}/front", params=params).json()
    q = policy.global_q(policy.observe(game_state((1, 5, 0), (3, 1))))
    np.testing.assert_allclose([r["q"] for r in given["rays"]], q, rtol=1e-12)
    partial = client.get(f"/v1/policies/{finished_job['id']}/front", params={"evader_x": 1})
    assert partial.status_code == 422
    assert "pursuer_y" in {e["field"] for e in partial.json()["errors"]}


def test_q_sets_of_a_rule_come_back_per_action(client, finished_job, policy):
    rule = int(np.argmax(policy.tables.counts.sum(axis=1)))  # a rule that learned something
    answer = client.get(f"/v1/policies/{finished_job['id']}/q-sets", params={"rule": rule})
    assert answer.status_code == 200
    sets = answer.json()["sets"]
    assert [s["action"] for s in sets] == list(range(policy.config.n_actions))
    for s, expected in zip(sets, policy.q_sets(rule), strict=True):
        np.testing.assert_allclose(np.array(s["points"]).reshape(-1, 3), expected, rtol=1e-12)
    one = client.get(
        f"/v1/policies/{finished_job['id']}/q-sets", params={"rule": rule, "action": 2}
    )
    assert [s["action"] for s in one.json()["sets"]] == [2]
    bad = client.get(f"/v1/policies/{finished_job['id']}/q-sets", params={"rule": 10**6})
    assert bad.status_code == 422 and bad.json()["errors"][0]["field"] == "rule"


def test_a_job_without_a_policy_yet_is_a_conflict(client):
    job = submit(client, {**TINY, "episodes": 100_000})
    try:
        answer = client.post(
            f"/v1/policies/{job['id']}/act", json={"state": STATE, "theta": 0, "phi": 0}
        )
        assert answer.status_code == 409
        assert "only a succeeded job has a policy" in answer.json()["detail"]
        wait_episode(client, job["id"], 1)
        download = client.get(f"/v1/policies/{job['id']}/download")
        assert download.status_code == 409
        assert download.json()["detail"] == (
            f"job {job['id']} is running: only a succeeded job has a policy; the policy of its "
            f"last checkpoint, once it has one: GET /v1/jobs/{job['id']}/checkpoint/policy"
        )
    finally:
        client.post(f"/v1/jobs/{job['id']}/cancel")


def _random_states(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    positions = rng.uniform(0.0, 10.0, (n, 4))
    headings = rng.uniform(-math.pi, math.pi, (n, 2))
    return np.column_stack([positions[:, :2], headings[:, 0], positions[:, 2:], headings[:, 1]])


def test_act_batch_answers_what_act_answers_for_each_state(client, finished_job, policy):
    url = f"/v1/policies/{finished_job['id']}"
    states = _random_states(300, seed=5)
    rng = np.random.default_rng(6)
    preferences = rng.uniform(0.0, math.pi / 2, (300, 2))

    one = client.post(
        f"{url}/act-batch", json={"states": states.tolist(), "theta": 0.4, "phi": 1.1}
    )
    assert one.status_code == 200, one.text
    each = client.post(
        f"{url}/act-batch", json={"states": states.tolist(), "preferences": preferences.tolist()}
    )
    assert each.status_code == 200, each.text
    # the policy file, one state at a time, as the local `act`
    for i, state in enumerate(states):
        x = policy.observe(state)
        assert one.json()["steering"][i] == policy.act(x, 0.4, 1.1)
        assert each.json()["steering"][i] == policy.act(x, *preferences[i])
    # and the single-state route, for some of them, pursuer heading given or not
    for i in range(0, 300, 30):
        ex, ey, eh, px, py, _ = states[i].tolist()
        single = {"evader": {"x": ex, "y": ey, "heading": eh}, "pursuer": {"x": px, "y": py}}
        act = client.post(f"{url}/act", json={"state": single, "theta": 0.4, "phi": 1.1}).json()
        five = client.post(
            f"{url}/act-batch", json={"states": [states[i, :5].tolist()], "theta": 0.4, "phi": 1.1}
        ).json()
        assert five["steering"] == [act["steering"]]
        observed = client.post(
            f"{url}/act-batch",
            json={"observations": [act["observation"]], "theta": 0.4, "phi": 1.1},
        ).json()
        assert observed["steering"] == [act["steering"]]


@pytest.mark.parametrize(
    "body, field, says",
    [
        ({"states": [[1, 5, 0, 3, 1]]}, "preference", "give theta and phi, preference, or"),
        (
            {"states": [[1, 5, 0, 3, 1]], "preference": "target", "preferences": [[0, 0]]},
            "preferences",
            "not more than one of them",
        ),
        (
            {"states": [[1, 5, 0, 3, 1]], "observations": [[1, 1]], "theta": 0, "phi": 0},
            "body",
            "exactly one",
        ),
        (
            {"states": [[1, 5, 0, 3, 1], [1, 5, 0, 3, 1, 0]], "theta": 0, "phi": 0},
            "states",
            "same number",
        ),
        ({"states": [[1, 5, 0, 3]], "theta": 0, "phi": 0}, "states.0", "at least 5"),
        (
            {"states": [[1, 5, 0, 3, 1]], "preferences": [[0, 0], [1, 1]]},
            "preferences",
            "2 preferences for 1 states",
        ),
        (
            {"states": [[1, 5, 0, 3, 1]], "preferences": [[0, 2]]},
            "preferences.0.1",
            "must be an angle in [0, pi/2]",
        ),
        ({"observations": [[1, 2, 3]], "theta": 0, "phi": 0}, "observations", "rows of 5 values"),
        (
            {"observations": [[1, -2, 3, 0, 0], [1, 2, 3, 0, 0]], "theta": 0, "phi": 0},
            "observations",
            "observation 0 has a distance below 0",
        ),
        (
            {"states": [[1e308, 5, 0, -1e308, 1]], "theta": 0, "phi": 0},
            "states",
            "game state 0 is too far out",
        ),
        (
            {"observations": [[1, 2, 3, 0, 0]] * 5001, "theta": 0, "phi": 0},
            "observations",
            "5001 observations; at most 5000",
        ),
    ],
)
def test_act_batch_names_what_is_wrong(client, finished_job, body, field, says):
    answer = client.post(f"/v1/policies/{finished_job['id']}/act-batch", json=body)
    assert answer.status_code == 422, answer.text
    assert answer.headers["content-type"] == "application/problem+json"
    errors = answer.json()["errors"]
    assert any(e["field"] == field and says in e["message"] for e in errors), errors
