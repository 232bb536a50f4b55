"""Every verb of the library against the real service, sync and async."""

from __future__ import annotations

import asyncio
import io
import json
import math
import subprocess
import time

import numpy as np
import pytest

from client import (
    AsyncClient,
    Client,
    Conflict,
    ConnectionFailed,
    GameState,
    JobCancelled,
    JobFailed,
    NotFound,
    ValidationFailed,
    WaitTimedOut,
)
from mofql.policy import Policy, game_state
from mofql.preference import AXES
from tests.service import MOFQL, TINY

STATE = ((1.0, 5.0, 0.0), (3.0, 1.0))


def test_submit_wait_and_read_a_job(mofql, trained):
    assert trained.status == "succeeded" and trained.done
    assert trained.progress.episode == trained.progress.total == TINY["episodes"]
    again = mofql.jobs.get(trained.id)
    assert again.id == trained.id and again.config["n_rays"] == TINY["n_rays"]
    metrics = mofql.jobs.metrics(trained.id)
    assert [e.episode for e in metrics] == list(range(TINY["episodes"]))
    assert metrics[-1].global_hypervolume == trained.progress.global_hypervolume
    assert all(e.probe is None for e in metrics)  # 20 episodes, a probe every 50
    # the learning curve in at most 10 values: the means of each 2 episodes
    curve = mofql.jobs.curve(trained.id, points=10)
    assert (curve.episodes, curve.stride, curve.probes) == (20, 2, [])
    values = [e.global_hypervolume for e in metrics]
    means = [(a + b) / 2 for a, b in zip(values[::2], values[1::2], strict=True)]
    assert curve.global_hypervolume == pytest.approx(means)


def test_a_jobs_attempts_say_who_trained_it_and_how_it_ended(mofql, trained):
    (attempt,) = mofql.jobs.attempts(trained.id)
    assert (attempt.attempt, attempt.resumed_from, attempt.result) == (1, 0, "succeeded")
    assert attempt.error is None and attempt.started_at <= attempt.ended_at
    assert attempt.worker_id  # host-pid-random of the worker process


def test_the_evaluation_is_what_mofql_compare_measures_of_the_policy(mofql, trained, tmp_path):
    evaluation = mofql.jobs.evaluation(trained.id)
    assert trained.quality == evaluation.headline
    assert mofql.jobs.get(trained.id).quality == evaluation.headline
    assert evaluation.yardstick is not None  # TINY's game is planned within the budget
    neu = evaluation.headline.normalised_expected_utility
    assert neu is not None and math.isfinite(neu)
    assert neu == evaluation.yardstick.normalised_expected_utility
    assert len(evaluation.yardstick.regret) == len(evaluation.preferences) == 28
    assert 0 <= evaluation.yardstick.winnable_starts <= evaluation.starts
    assert 0 <= evaluation.yardstick.evadable_starts <= evaluation.starts
    path = mofql.policies.download(trained.id, tmp_path / "downloaded.npz")
    done = subprocess.run(
        [MOFQL, "compare", "--policy", str(path), "--json"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    assert evaluation.model_dump(mode="json") == json.loads(done.stdout)
    running = mofql.jobs.submit({**TINY, "episodes": 100_000})
    try:
        with pytest.raises(Conflict, match="only a succeeded job has an evaluation"):
            mofql.jobs.evaluation(running.id)
    finally:
        mofql.jobs.cancel(running.id)
    with pytest.raises(NotFound):
        mofql.jobs.evaluation("job_nope")


def test_list_iterates_every_page(mofql, trained):
    for _ in range(3):
        mofql.jobs.submit({**TINY, "episodes": 1})
    everything = list(mofql.jobs.list(page_size=2))
    assert len(everything) >= 4 and trained.id in [j.id for j in everything]
    assert len({j.id for j in everything}) == len(everything)
    succeeded = list(mofql.jobs.list(status="succeeded"))
    assert all(j.status == "succeeded" for j in succeeded)


def test_policy_queries_match_the_downloaded_policy(mofql, trained, tmp_path):
    path = mofql.policies.download(trained.id, tmp_path / "p.npz")
    policy = Policy.load(path)
    x = policy.observe(game_state(*STATE))
    for state in (STATE, GameState.of(*STATE)):
        action = mofql.policies.act(trained.id, state, theta=0.7, phi=0.3)
        assert action.steering == pytest.approx(policy.act(x, 0.7, 0.3), abs=1e-12)
    observation = [6, 3, 2.5, 0.2, -1.0]  # the default inputs: d_ET, d_EP, d_EO, beta_T, beta_P
    by_observation = mofql.policies.act(trained.id, theta=0, phi=0, observation=observation)
    assert by_observation.steering == pytest.approx(policy.act(np.array(observation), 0, 0))
    rollout = mofql.policies.rollout(trained.id, STATE, theta=math.pi / 4, phi=math.pi / 4)
    local = policy.rollout(game_state(*STATE), math.pi / 4, math.pi / 4)
    assert (rollout.outcome, rollout.steps) == (local.outcome, local.steps)
    assert rollout.episode_return == pytest.approx(tuple(local.episode_return))
    front = mofql.policies.front(trained.id, STATE)
    np.testing.assert_allclose([r.q for r in front.rays], policy.global_q(x), rtol=1e-12)
    assert len(mofql.policies.front(trained.id).rays) == TINY["n_rays"]
    rule = int(np.argmax(policy.tables.counts.sum(axis=1)))
    sets = mofql.policies.q_sets(trained.id, rule)
    assert len(sets.sets) == policy.config.n_actions
    assert mofql.version().api == "v1"
    # many states in one request: each as the local policy's act
    rng = np.random.default_rng(4)
    states = np.column_stack([rng.uniform(0, 10, (50, 2)), rng.uniform(-3, 3, 50)])
    states = np.column_stack([states, rng.uniform(0, 10, (50, 2))])  # the pursuer faces E
    local_x = policy.observe_batch(states)
    batch = mofql.policies.act_batch(trained.id, states, theta=0.7, phi=0.3)
    assert batch == [policy.act(row, 0.7, 0.3) for row in local_x]
    preferences = [(0.1 * i % 1.5, 0.05 * i % 1.5) for i in range(50)]
    each = mofql.policies.act_batch(trained.id, states, preferences=preferences)
    assert each == [policy.act(x, t, p) for x, (t, p) in zip(local_x, preferences, strict=True)]
    with pytest.raises(ValueError, match="give theta and phi"):
        mofql.policies.act_batch(trained.id, states)


def test_an_axis_preference_by_name_is_served_as_its_angles(mofql, trained):
    for name, (theta, phi) in AXES.items():
        named = mofql.policies.act(trained.id, STATE, preference=name)
        assert named == mofql.policies.act(trained.id, STATE, theta, phi)
        batch = mofql.policies.act_batch(trained.id, [[1.0, 5.0, 0.0, 3.0, 1.0]], preference=name)
        assert batch == [named.steering]
        rollout = mofql.policies.rollout(trained.id, STATE, preference=name)
        assert rollout == mofql.policies.rollout(trained.id, STATE, theta, phi)
    with pytest.raises(ValueError, match="not both"):
        mofql.policies.act(trained.id, STATE, 0.1, 0.2, preference="target")
    with pytest.raises(ValueError, match="give theta and phi, or preference"):
        mofql.policies.rollout(trained.id, STATE, theta=0.1)


def test_act_sends_an_observation_of_any_length(mofql, tmp_path):
    # the inputs other than the default's (the bearings, 5 values): the paper's 4
    job = mofql.jobs.submit({**TINY, "inputs": "paper"})
    job = mofql.jobs.wait(job.id, timeout=120, progress=False)
    policy = Policy.load(mofql.policies.download(job.id, tmp_path / "p.npz"))
    x = [6, 3, 2.5, 0.2]
    action = mofql.policies.act(job.id, theta=0.4, phi=1.2, observation=x)
    assert action.steering == pytest.approx(policy.act(x, 0.4, 1.2), abs=1e-12)
    assert action.observation == x
    by_state = mofql.policies.act(job.id, STATE, theta=0.4, phi=1.2)
    assert by_state.observation == pytest.approx(policy.observe(game_state(*STATE)).tolist())
    with pytest.raises(ValidationFailed, match=r"b_E\], got 5") as wrong:
        mofql.policies.act(job.id, theta=0.4, phi=1.2, observation=[*x, -2.0])
    assert [e.field for e in wrong.value.errors] == ["observation"]


def test_errors_are_the_client_hierarchy(mofql, service):
    with pytest.raises(NotFound, match="job_nope"):
        mofql.jobs.get("job_nope")
    with pytest.raises(ValidationFailed) as bad:
        mofql.jobs.submit({"tau": -1, "oops": 1})
    assert {e.field for e in bad.value.errors} == {"config.tau", "config.oops"}
    assert "config.tau" in str(bad.value) and bad.value.status == 422
    with pytest.raises(ValueError, match="exactly one of state and observation"):
        mofql.policies.act("job_x", theta=0, phi=0)
    with (
        Client("http://127.0.0.1:9", max_retries=1, backoff_base=0.01) as closed,
        pytest.raises(ConnectionFailed, match="cannot reach"),
    ):
        closed.jobs.get("job_x")


def test_wait_raises_on_cancel_and_on_timeout(mofql):
    job = mofql.jobs.submit({**TINY, "episodes": 100_000})
    with pytest.raises(WaitTimedOut) as late:
        mofql.jobs.wait(job.id, timeout=0.3, progress=False, poll=0.05)
    assert late.value.job.id == job.id
    assert str(late.value) == f"job {job.id} did not finish within 0.3 s"
    sweep = mofql.sweeps.create({**TINY, "episodes": 100_000}, {"seed": [1]})
    with pytest.raises(WaitTimedOut) as late_sweep:
        mofql.sweeps.wait(sweep.id, timeout=0.2, progress=False, poll=0.05)
    assert str(late_sweep.value) == f"sweep {sweep.id} did not finish within 0.2 s"
    mofql.sweeps.cancel(sweep.id)
    mofql.jobs.cancel(job.id)
    with pytest.raises(JobCancelled, match="cancelled after"):
        mofql.jobs.wait(job.id, timeout=30, progress=False, poll=0.05)


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_a_wait_shows_a_bar_on_a_terminal_and_lines_elsewhere(mofql):
    job = mofql.jobs.submit({**TINY, "episodes": 8}, name="bar")
    terminal, pipe = _Terminal(), io.StringIO()
    mofql.jobs.wait(job.id, timeout=60, file=terminal, poll=0.05)
    mofql.jobs.wait(job.id, timeout=60, file=pipe, poll=0.05)
    shown = terminal.getvalue()
    assert "8/8" in shown and "HV" in shown and "bar" in shown
    # off a terminal (`client._progress`): lines, here one, the job having finished
    (line,) = pipe.getvalue().splitlines()
    assert line.startswith("bar: 8/8 ep [") and "succeeded HV" in line


def test_sweeps_create_wait_and_tabulate(mofql):
    sweep = mofql.sweeps.create(
        {**TINY, "episodes": 3}, {"seed": [1, 2], "tau": [1.0]}, name="client-sweep"
    )
    assert len(sweep.cells) == 2
    done = mofql.sweeps.wait(sweep.id, timeout=60, progress=False, poll=0.1)
    assert done.done and done.counts["succeeded"] == 2
    assert [c.values for c in done.cells] == [{"seed": 1, "tau": 1.0}, {"seed": 2, "tau": 1.0}]


def test_the_async_client_has_every_verb(service, tmp_path):
    async def scenario() -> None:
        async with AsyncClient(service.url) as mofql:
            job = await mofql.jobs.submit({**TINY, "episodes": 4}, name="async")
            job = await mofql.jobs.wait(job.id, timeout=60, progress=False, poll=0.05)
            assert job.status == "succeeded"
            assert (await mofql.jobs.get(job.id)).id == job.id
            assert len(await mofql.jobs.metrics(job.id)) == 4
            csv_lines = (await mofql.jobs.metrics_csv(job.id)).splitlines()
            assert csv_lines[0].startswith("episode,") and len(csv_lines) == 1 + 4
            assert (await mofql.jobs.evaluation(job.id)).headline == job.quality
            (attempt,) = await mofql.jobs.attempts(job.id)
            assert (attempt.attempt, attempt.result, attempt.error) == (1, "succeeded", None)
            ids = [j.id async for j in mofql.jobs.list(page_size=3)]
            assert job.id in ids
            action = await mofql.policies.act(job.id, STATE, theta=0.2, phi=1.0)
            batch = await mofql.policies.act_batch(job.id, [[1.0, 5.0, 0.0, 3.0, 1.0]], 0.2, 1.0)
            rollout = await mofql.policies.rollout(job.id, STATE, theta=0.2, phi=1.0)
            front = await mofql.policies.front(job.id)
            sets = await mofql.policies.q_sets(job.id, 0)
            path = await mofql.policies.download(job.id, tmp_path / "a.npz")
            policy = Policy.load(path)
            x = policy.observe(game_state(*STATE))
            assert action.steering == pytest.approx(policy.act(x, 0.2, 1.0), abs=1e-12)
            assert batch == [action.steering]
            assert rollout.steps >= 1 and len(front.rays) == TINY["n_rays"]
            assert sets.rule == 0
            sweep = await mofql.sweeps.create({**TINY, "episodes": 2}, {"seed": [5]})
            sweep = await mofql.sweeps.wait(sweep.id, timeout=60, progress=False, poll=0.1)
            assert sweep.done and (await mofql.sweeps.get(sweep.id)).id == sweep.id
            long = await mofql.jobs.submit({**TINY, "episodes": 100_000})
            while (await mofql.jobs.get(long.id)).progress.episode < 12:
                await asyncio.sleep(0.05)
            written = await mofql.jobs.download_checkpoint(long.id, tmp_path / "c.npz")
            assert written.episodes_done >= 10
            assert Policy.load(written.path).config.episodes == 100_000
            await mofql.jobs.cancel(long.id)
            with pytest.raises(JobCancelled):
                await mofql.jobs.wait(long.id, timeout=30, progress=False, poll=0.05)
            assert (await mofql.jobs.resume(long.id)).status == "queued"
            await mofql.jobs.cancel(long.id)
            with pytest.raises(JobCancelled):
                await mofql.jobs.wait(long.id, timeout=30, progress=False, poll=0.05)
            await mofql.jobs.delete(long.id)
            with pytest.raises(NotFound):
                await mofql.jobs.get(long.id)
            assert sweep.id in [s.id async for s in mofql.sweeps.list(page_size=1)]
            with pytest.raises(Conflict, match="nothing to cancel"):
                await mofql.sweeps.cancel(sweep.id)
            await mofql.sweeps.delete(sweep.id)
            with pytest.raises(NotFound):
                await mofql.sweeps.get("sweep_nope")
            assert (await mofql.version()).api == "v1"
            curve = await mofql.figure("curve", job.id, tmp_path / "curve.png")
            assert curve.read_bytes()[:4] == b"\x89PNG"

    asyncio.run(scenario())


def test_url_and_token_come_from_the_environment(monkeypatch, service):
    monkeypatch.setenv("MOFQL_URL", service.url + "/")
    monkeypatch.setenv("MOFQL_TOKEN", "mofql_abc")
    with Client() as mofql:
        assert mofql.base_url == service.url
        assert mofql._http.headers["authorization"] == "Bearer mofql_abc"
        assert mofql.version().api == "v1"  # no token exists on the service: not needed


def test_without_a_url_the_client_finds_the_service_where_mofql_port_puts_it(monkeypatch, service):
    monkeypatch.delenv("MOFQL_URL", raising=False)
    monkeypatch.setenv("MOFQL_PORT", str(service.port))
    monkeypatch.setenv("MOFQL_HOST", "0.0.0.0")  # `mofql serve` on every address
    with Client() as mofql:
        assert mofql.base_url == f"http://127.0.0.1:{service.port}"
        assert mofql.version().api == "v1"
    monkeypatch.setenv("MOFQL_HOST", "::1")
    with Client() as mofql:
        assert mofql.base_url == f"http://[::1]:{service.port}"


def test_wait_raises_job_failed_with_the_jobs_error(mofql, service):
    import os
    import signal
    import time

    job = mofql.jobs.submit({**TINY, "episodes": 150, "n_rays": 5, "max_steps": 400})
    while mofql.jobs.get(job.id).progress.episode < 12:  # past its first checkpoint
        time.sleep(0.05)
    ((pid,),) = service.sql(
        "SELECT w.pid FROM jobs j JOIN workers w ON w.id = j.lease_owner WHERE j.id = :id",
        id=job.id,
    )
    os.kill(pid, signal.SIGKILL)
    service.sql(
        "UPDATE checkpoints SET data = X'00' WHERE job_pk = (SELECT pk FROM jobs WHERE id = :id)",
        id=job.id,
    )
    with pytest.raises(JobFailed, match="not a mofql checkpoint") as failed:
        mofql.jobs.wait(job.id, timeout=90, progress=False, poll=0.1)
    assert failed.value.job.status == "failed" and failed.value.job.attempts == 3


def test_a_job_is_downloaded_at_its_checkpoint_resumed_and_deleted(mofql, service, tmp_path):
    job = mofql.jobs.submit({**TINY, "episodes": 600, "seed": 71})
    while mofql.jobs.get(job.id).progress.episode < 12:
        time.sleep(0.05)
    written = mofql.jobs.download_checkpoint(job.id, tmp_path / "checkpoint.npz")
    assert written.path == tmp_path / "checkpoint.npz" and written.episodes_done >= 10
    policy = Policy.load(written.path)
    assert isinstance(policy.act(policy.observe(game_state(*STATE)), 0.5, 0.5), float)
    with pytest.raises(Conflict, match="cancel it first"):
        mofql.jobs.delete(job.id)
    mofql.jobs.cancel(job.id)
    with pytest.raises(JobCancelled):
        mofql.jobs.wait(job.id, timeout=30, progress=False, poll=0.05)
    resumed = mofql.jobs.resume(job.id)
    assert resumed.status == "queued" and resumed.finished_at is None
    done = mofql.jobs.wait(job.id, timeout=120, progress=False, poll=0.1)
    assert done.attempts == 2
    assert [e.episode for e in mofql.jobs.metrics(job.id)] == list(range(600))
    with pytest.raises(Conflict, match="only a cancelled or failed job can be resumed"):
        mofql.jobs.resume(job.id)
    with pytest.raises(Conflict, match="checkpoints are gone"):
        mofql.jobs.download_checkpoint(job.id, tmp_path / "none.npz")
    assert mofql.jobs.delete(job.id) is None
    with pytest.raises(NotFound):
        mofql.jobs.get(job.id)
    assert service.sql("SELECT count(*) FROM jobs WHERE id = :id", id=job.id) == [(0,)]
    with pytest.raises(NotFound):
        mofql.jobs.delete(job.id)


def test_sweeps_are_listed_cancelled_at_once_and_deleted(mofql, service):
    sweep = mofql.sweeps.create({**TINY, "episodes": 100_000}, {"seed": [1, 2, 3]})
    listed = list(mofql.sweeps.list(page_size=1))
    assert sweep.id in [s.id for s in listed]
    assert len({s.id for s in listed}) == len(listed) >= 1
    with pytest.raises(Conflict, match="cancel it first"):
        mofql.sweeps.delete(sweep.id)
    cancelled = mofql.sweeps.cancel(sweep.id)
    assert cancelled.id == sweep.id and cancelled.counts["queued"] == 0
    assert cancelled.counts["cancelled"] + cancelled.counts["running"] == 3
    done = mofql.sweeps.wait(sweep.id, timeout=30, progress=False, poll=0.1)
    assert done.counts["cancelled"] == 3
    mofql.sweeps.delete(sweep.id)
    with pytest.raises(NotFound):
        mofql.sweeps.get(sweep.id)
    assert sweep.id not in [s.id for s in mofql.sweeps.list()]
    cells = [c.job_id for c in sweep.cells]
    assert service.sql(
        "SELECT count(*) FROM jobs WHERE id IN (:a, :b, :c)", a=cells[0], b=cells[1], c=cells[2]
    ) == [(0,)]
