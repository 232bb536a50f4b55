"""Policy queries. A policy is loaded from the database once (`policy_file`) and kept in
memory (`server.policy_cache`), so act, rollout and front do no database work once it is
warm."""

from __future__ import annotations

import numpy as np
from pydantic_core import to_json

from mofql.fuzzy import input_kind
from mofql.pareto import non_dominated
from mofql.policy import Policy, game_state, state_dict
from server.auth import TokenIdentity
from server.db import Database
from server.jobs.service import job_or_404
from server.policies import repository
from server.policies.schemas import (
    ActBatchRequest,
    ActRequest,
    FrontResponse,
    GameState,
    GameStateRead,
    QSet,
    QSetsResponse,
    RayQ,
    RolloutRequest,
    RolloutResponse,
)
from server.policy_cache import Held, PolicyCache, PolicyFile
from server.problems import Problem, conflict, field_error, invalid, not_found
from server.states import JobStatus


def _no_policy(job_id: str, status: str) -> Problem:
    """The 409 of a job without a policy, saying where the policy of its last checkpoint
    is (a running, cancelled or failed job's; a queued one has one if it was resumed)."""
    detail = f"job {job_id} is {status}: only a succeeded job has a policy"
    if status != JobStatus.succeeded:
        detail += (
            f"; the policy of its last checkpoint, once it has one: GET "
            f"/v1/jobs/{job_id}/checkpoint/policy"
        )
    return conflict(detail)


def policy_file(db: Database, job_id: str, token: TokenIdentity) -> PolicyFile:
    """The policy file of a succeeded job and its owner, from the database; 404 for an
    unknown job or one `token` may not see, 409 for one without a policy. The API's and the
    figure processes' `PolicyCache` load with `ANONYMOUS` (which sees every job): the cache
    is shared by every token, so its callers check the token (`owned_policy`)."""
    with db.read() as session:
        job = job_or_404(session, job_id, token)
        data = repository.policy_data(session, job.pk)
        if job.status != JobStatus.succeeded or data is None:
            raise _no_policy(job_id, job.status)
    return PolicyFile(data, job.token_pk)


def load_cold(db: Database, policies: PolicyCache, job_id: str, token: TokenIdentity) -> Held:
    """A policy not in memory, read into the cache `policies`; the job is found for `token`
    first (`job_or_404`), so that the 409 of a job without a policy says nothing of another
    token's job."""
    with db.read() as session:
        job_or_404(session, job_id, token)
    return policies.get(job_id)


def owned_policy(held: Held, job_id: str, token: TokenIdentity) -> Policy:
    """The policy, if its job is `token`'s to see (`TokenIdentity.owns`, from the owner kept
    with it: no database work); else the 404 of a job that does not exist."""
    if not token.owns(held.owner):
        raise not_found("job", job_id)
    return held.policy


def _state(state: GameState) -> np.ndarray:
    e, p = state.evader, state.pursuer
    pursuer = (p.x, p.y) if p.heading is None else (p.x, p.y, p.heading)
    return game_state((e.x, e.y, e.heading), pursuer)


def _observe(policy: Policy, state: np.ndarray) -> np.ndarray:
    """The fuzzy input of a game state; 422 when the core refuses the state (coordinates
    so large that a distance overflows)."""
    try:
        return policy.observe(state)
    except ValueError as error:
        raise invalid([field_error(["state"], str(error), "range")]) from None


def _observation(policy: Policy, values: list[float]) -> np.ndarray:
    """The `observation` of an act request as the policy's fuzzy input; 422 naming the
    policy's inputs when it has another number of values, or naming a negative distance."""
    names = policy.input_names
    if len(values) != len(names):
        message = (
            f"this policy's inputs ({policy.config.inputs}) are {len(names)} values "
            f"[{', '.join(names)}], got {len(values)}"
        )
        raise invalid([field_error(["observation"], message, "length")])
    errors = [
        field_error(["observation", i], f"{name} is a distance: at least 0", "greater_than_equal")
        for i, (name, value) in enumerate(zip(names, values, strict=True))
        if input_kind(name) == "distance" and value < 0
    ]
    if errors:
        raise invalid(errors)
    return np.array(values, dtype=np.float64)


def _state_read(state: np.ndarray) -> GameStateRead:
    return GameStateRead.model_validate(state_dict(state))


def act(policy: Policy, body: ActRequest) -> bytes:
    """The `ActResponse` as JSON, built from plain values: the hottest route skips
    constructing and re-validating the response models (about 40 us a request)."""
    if body.state is not None:
        observation = _observe(policy, _state(body.state))
    else:
        assert body.observation is not None  # the request model checks one is given
        observation = _observation(policy, body.observation)
    # `Explanation.to_dict` is the answer's shape, which `mofql act --policy` prints too
    angles = body.angles
    assert angles is not None  # the request model checks one preference is given
    return to_json(policy.explain(observation, *angles).to_dict())


def act_batch(policy: Policy, body: ActBatchRequest, max_states: int) -> bytes:
    """The `ActBatchResponse` as JSON: each state's steering, equal to `act`'s; 422 naming
    the field and row that is wrong, or the count over `MOFQL_MAX_BATCH_STATES`."""
    field = "states" if body.states is not None else "observations"
    rows = body.states if body.states is not None else body.observations
    assert rows is not None  # the request model checks one is given
    if len(rows) > max_states:
        message = f"{len(rows)} {field}; at most {max_states} per request on this server"
        raise invalid([field_error([field], message, "limit")])
    if body.preferences is not None and len(body.preferences) != len(rows):
        message = f"{len(body.preferences)} preferences for {len(rows)} {field}: one each"
        raise invalid([field_error(["preferences"], message, "length")])
    if not rows:
        return to_json({"steering": []})
    try:
        if len({len(row) for row in rows}) > 1:
            raise ValueError(f"all {field} must have the same number of values")
        array = np.asarray(rows, dtype=np.float64)
        if body.states is not None:
            observations = policy.observe_batch(array)
        else:  # as `act` checks a given observation: its distances at least 0
            observations = array
            names = policy.input_names
            distances = [i for i, name in enumerate(names) if input_kind(name) == "distance"]
            if array.shape[1] == len(names) and (array[:, distances] < 0).any():
                row = int(np.argmax((array[:, distances] < 0).any(axis=1)))
                raise ValueError(f"observation {row} has a distance below 0 ({', '.join(names)})")
        if body.angles is not None:
            steering = policy.act_batch(observations, *body.angles)
        else:  # one each (the request model checks one way is given)
            angles = np.asarray(body.preferences, dtype=np.float64)
            steering = policy.act_batch(observations, angles[:, 0], angles[:, 1])
    except ValueError as error:
        raise invalid([field_error([field], str(error), "value_error")]) from None
    return to_json({"steering": steering.tolist()})


def rollout(policy: Policy, body: RolloutRequest, max_rollout_steps: int) -> RolloutResponse:
    if body.max_steps is not None and body.max_steps > max_rollout_steps:
        raise invalid(
            [field_error(["max_steps"], f"at most {max_rollout_steps} on this server", "limit")]
        )
    steps = body.max_steps
    if steps is None and policy.config.max_steps > max_rollout_steps:
        steps = max_rollout_steps
    start = _state(body.state)
    _observe(policy, start)
    angles = body.angles
    assert angles is not None  # the request model checks one preference is given
    result = policy.rollout(start, *angles, max_steps=steps)
    # `Rollout.to_dict` is the answer's shape, which `mofql rollout --policy` prints too
    return RolloutResponse.model_validate(result.to_dict())


def _front(policy: Policy, state: np.ndarray, q: np.ndarray) -> FrontResponse:
    kept = np.zeros(len(q), dtype=bool)
    front = non_dominated(q)
    for i, point in enumerate(q):
        kept[i] = bool(np.any(np.all(front == point, axis=1)))
    return FrontResponse(
        state=_state_read(state),
        reference=tuple(policy.reference.tolist()),
        rays=[
            RayQ(ray=i, theta=float(t), phi=float(p), q=tuple(v), non_dominated=bool(k))
            for i, ((t, p), v, k) in enumerate(
                zip(policy.ray_angles, q.tolist(), kept.tolist(), strict=True)
            )
        ],
    )


def start_of(policy: Policy, state: GameState | None) -> np.ndarray:
    """The game state given (a 422 when the core refuses it, as every policy route
    answers), or the policy's default start state."""
    if state is None:
        return policy.default_start()
    start = _state(state)
    _observe(policy, start)
    return start


def front(
    db: Database, policy: Policy, job_id: str, token: TokenIdentity, state: GameState | None
) -> FrontResponse:
    """The global Q of every training ray at `state`, or at the default start state as the
    worker stored it."""
    start = start_of(policy, state)
    if state is not None:
        rows = policy.front_at(start)
    else:
        with db.read() as session:
            job = job_or_404(session, job_id, token)
            stored = repository.front_points(session, job.pk)
        rows = [{"q_ep": r.q_ep, "q_et": r.q_et, "q_eo": r.q_eo} for r in stored]
    q = np.array([[r["q_ep"], r["q_et"], r["q_eo"]] for r in rows], dtype=np.float64)
    return _front(policy, start, q.reshape(-1, 3))


def q_sets(
    db: Database,
    policy: Policy,
    job_id: str,
    token: TokenIdentity,
    rule: int,
    action: int | None,
) -> QSetsResponse:
    errors = []
    if not 0 <= rule < policy.n_rules:
        errors.append(
            field_error(["query", "rule"], f"must be in [0, {policy.n_rules - 1}]", "range")
        )
    n_actions = policy.config.n_actions
    if action is not None and not 0 <= action < n_actions:
        errors.append(field_error(["query", "action"], f"must be in [0, {n_actions - 1}]", "range"))
    if errors:
        raise invalid(errors)
    with db.read() as session:
        job = job_or_404(session, job_id, token)
        rows = repository.q_set_points(session, job.pk, rule, action)
    steering = policy.config.actions
    actions = range(n_actions) if action is None else [action]
    points: dict[int, list[tuple[float, float, float]]] = {a: [] for a in actions}
    for row in rows:
        points[row.action].append((row.q_ep, row.q_et, row.q_eo))
    return QSetsResponse(
        rule=rule,
        sets=[QSet(action=a, steering=float(steering[a]), points=points[a]) for a in actions],
    )
