"""Every call of the API, built once for both clients."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import httpx

from client import _models as m
from client._base import Call, game_state, idempotency_key, model


def _config(config: Any) -> dict[str, Any]:
    """A config as a mapping: a dict, or anything with `to_dict()` (a `mofql.TrainConfig`)."""
    if isinstance(config, Mapping):
        return dict(config)
    if hasattr(config, "to_dict"):
        return dict(config.to_dict())
    raise ValueError(f"a config is a mapping of TrainConfig fields, got {type(config).__name__}")


def _preference(
    theta: float | None, phi: float | None, preference: m.AxisName | None
) -> dict[str, Any]:
    """The preference of a body: `theta` and `phi`, or an axis by name (`preference`)."""
    if preference is None:
        if theta is None or phi is None:
            raise ValueError("give theta and phi, or preference")
        return {"theta": float(theta), "phi": float(phi)}
    if theta is not None or phi is not None:
        raise ValueError("give theta and phi, or preference, not both")
    return {"preference": preference}


# --- jobs ---
def submit(config: Any, name: str | None, preset: str, key: str | None) -> Call[m.Job]:
    body = m.JobCreate(config=_config(config), name=name, preset=preset)  # type: ignore[arg-type]
    return Call(
        "POST",
        "/v1/jobs",
        model(m.Job),
        json=body.model_dump(exclude_none=True),
        headers={"Idempotency-Key": idempotency_key(key)},
    )


def get_job(job_id: str) -> Call[m.Job]:
    return Call("GET", f"/v1/jobs/{job_id}", model(m.Job))


def list_jobs(status: str | None, cursor: str | None, limit: int) -> Call[m.JobList]:
    params: dict[str, Any] = {"limit": limit}
    if status is not None:
        params["status"] = status
    if cursor is not None:
        params["cursor"] = cursor
    return Call("GET", "/v1/jobs", model(m.JobList), params=params)


def cancel(job_id: str) -> Call[m.Job]:
    return Call("POST", f"/v1/jobs/{job_id}/cancel", model(m.Job), retryable=False)


def delete_job(job_id: str) -> Call[None]:
    # not retried: a repeat after an answer lost on the way back would be a 404
    return Call("DELETE", f"/v1/jobs/{job_id}", _nothing, retryable=False)


def resume(job_id: str) -> Call[m.Job]:
    return Call("POST", f"/v1/jobs/{job_id}/resume", model(m.Job), retryable=False)


def checkpoint_policy(job_id: str) -> Call[tuple[bytes, int]]:
    """The policy file of the job's last checkpoint, and the episodes it had done."""
    return Call("GET", f"/v1/jobs/{job_id}/checkpoint/policy", _checkpoint)


def _checkpoint(response: httpx.Response) -> tuple[bytes, int]:
    return response.content, int(response.headers["checkpoint-episodes"])


def metrics(job_id: str, cursor: str | None) -> Call[m.MetricList]:
    params = {} if cursor is None else {"cursor": cursor}
    return Call("GET", f"/v1/jobs/{job_id}/metrics", model(m.MetricList), params=params)


def metrics_csv(job_id: str) -> Call[str]:
    return Call("GET", f"/v1/jobs/{job_id}/metrics.csv", _text)


def _text(response: httpx.Response) -> str:
    return response.text


def curve(job_id: str, points: int | None) -> Call[m.Curve]:
    params = {} if points is None else {"points": points}
    return Call("GET", f"/v1/jobs/{job_id}/curve", model(m.Curve), params=params)


def attempts(job_id: str) -> Call[list[m.Attempt]]:
    return Call(
        "GET",
        f"/v1/jobs/{job_id}/attempts",
        lambda response: m.AttemptList.model_validate(response.json()).items,
    )


def evaluation(job_id: str) -> Call[m.Evaluation]:
    return Call("GET", f"/v1/jobs/{job_id}/evaluation", model(m.Evaluation))


# --- policies ---
def act(
    job_id: str,
    state: Any,
    theta: float | None,
    phi: float | None,
    observation: Any = None,
    preference: m.AxisName | None = None,
) -> Call[m.Action]:
    if (state is None) == (observation is None):
        raise ValueError("give exactly one of state and observation")
    if preference is None:  # an angle not given is 0
        theta, phi = 0.0 if theta is None else theta, 0.0 if phi is None else phi
    body: dict[str, Any] = _preference(theta, phi, preference)
    if state is not None:
        body["state"] = game_state(state)
    else:
        body["observation"] = [float(v) for v in observation]
    return Call("POST", f"/v1/policies/{job_id}/act", model(m.Action), json=body)


def act_batch(
    job_id: str,
    states: Any,
    observations: Any,
    theta: float | None,
    phi: float | None,
    preferences: Any,
    preference: m.AxisName | None = None,
) -> Call[list[float]]:
    if (states is None) == (observations is None):
        raise ValueError("give exactly one of states and observations")
    if preferences is not None and (theta, phi, preference) != (None, None, None):
        raise ValueError("give theta and phi or preference (one for all), or preferences")
    one = {} if preferences is not None else _preference(theta, phi, preference)
    body = m.ActBatchRequest(
        states=None if states is None else _rows(states),
        observations=None if observations is None else _rows(observations),
        preferences=None if preferences is None else _rows(preferences),
        **one,
    )
    payload = body.model_dump(exclude_none=True)
    return Call("POST", f"/v1/policies/{job_id}/act-batch", _steering, json=payload)


def _rows(rows: Any) -> list[list[float]]:
    """Rows of numbers (lists, tuples or an array's rows) as JSON lists of floats."""
    rows = rows.tolist() if hasattr(rows, "tolist") else rows
    return [[float(v) for v in row] for row in rows]


def _steering(response: httpx.Response) -> list[float]:
    return m.ActBatch.model_validate_json(response.content).steering


def rollout(
    job_id: str,
    state: Any,
    theta: float | None,
    phi: float | None,
    max_steps: int | None,
    preference: m.AxisName | None = None,
) -> Call[m.Rollout]:
    body: dict[str, Any] = {"state": game_state(state), **_preference(theta, phi, preference)}
    if max_steps is not None:
        body["max_steps"] = max_steps
    return Call("POST", f"/v1/policies/{job_id}/rollout", model(m.Rollout), json=body)


def front(job_id: str, state: Any) -> Call[m.Front]:
    return Call("GET", f"/v1/policies/{job_id}/front", model(m.Front), params=_state_params(state))


def q_sets(job_id: str, rule: int, action: int | None) -> Call[m.QSets]:
    params: dict[str, Any] = {"rule": rule}
    if action is not None:
        params["action"] = action
    return Call("GET", f"/v1/policies/{job_id}/q-sets", model(m.QSets), params=params)


def _content(response: httpx.Response) -> bytes:
    return response.content


def _nothing(response: httpx.Response) -> None:
    return None


def _state_params(state: Any) -> dict[str, Any]:
    if state is None:
        return {}
    s = game_state(state)
    params = {f"evader_{k}": v for k, v in s["evader"].items()}
    return params | {f"pursuer_{k}": v for k, v in s["pursuer"].items()}


FIGURES = {  # kind -> route template; {id} is a job id, or a sweep id for "sweep"
    "trajectories": "/v1/policies/{id}/trajectories.png",
    "front": "/v1/policies/{id}/front.png",
    "curve": "/v1/jobs/{id}/curve.png",
    "sweep": "/v1/sweeps/{id}/figure.png",
}


def figure(kind: str, identifier: str, state: Any = None) -> Call[bytes]:
    """A figure as PNG bytes (`state` only for trajectories and front)."""
    if kind not in FIGURES:
        raise ValueError(f"a figure is one of {', '.join(FIGURES)}, got {kind!r}")
    return Call("GET", FIGURES[kind].format(id=identifier), _content, params=_state_params(state))


def download(job_id: str) -> Call[bytes]:
    return Call("GET", f"/v1/policies/{job_id}/download", _content)


# --- sweeps ---
def create_sweep(
    base: Any, grid: Mapping[str, list[Any]], name: str | None, preset: str
) -> Call[m.Sweep]:
    body = m.SweepCreate(
        base=_config(base or {}),
        grid=dict(grid),
        name=name,
        preset=preset,  # type: ignore[arg-type]
    )
    # not retried: the service has no idempotency key for sweeps, a repeat would make two
    return Call(
        "POST",
        "/v1/sweeps",
        model(m.Sweep),
        json=body.model_dump(exclude_none=True),
        retryable=False,
    )


def get_sweep(sweep_id: str) -> Call[m.Sweep]:
    return Call("GET", f"/v1/sweeps/{sweep_id}", model(m.Sweep))


def list_sweeps(cursor: str | None, limit: int) -> Call[m.SweepList]:
    params: dict[str, Any] = {"limit": limit}
    if cursor is not None:
        params["cursor"] = cursor
    return Call("GET", "/v1/sweeps", model(m.SweepList), params=params)


def cancel_sweep(sweep_id: str) -> Call[m.Sweep]:
    return Call("POST", f"/v1/sweeps/{sweep_id}/cancel", model(m.Sweep), retryable=False)


def delete_sweep(sweep_id: str) -> Call[None]:
    # the service deletes job after job: a sweep of large jobs takes minutes
    return Call("DELETE", f"/v1/sweeps/{sweep_id}", _nothing, retryable=False, unhurried=True)


def version() -> Call[m.Version]:
    return Call("GET", "/v1/version", model(m.Version))


def health() -> Call[dict[str, Any]]:
    return Call("GET", "/readyz", lambda r: r.json())
