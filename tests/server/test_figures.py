"""Figures over HTTP: PNGs equal to the core's own rendering of the same policy, drawn by
figure processes of their own behind a bounded queue."""

from __future__ import annotations

import contextlib
import math
import os
import signal
import time
from concurrent.futures import ThreadPoolExecutor

import httpx
import pytest

from mofql import plots
from mofql.policy import Policy, game_state
from tests.service import TINY, Service, submit, wait_for

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def policy(service, finished_job) -> Policy:
    with service.client() as c:
        return Policy.from_bytes(c.get(f"/v1/policies/{finished_job['id']}/download").content)


def _png(answer) -> bytes:
    assert answer.status_code == 200, answer.text
    assert answer.headers["content-type"] == "image/png"
    assert answer.content.startswith(PNG_SIGNATURE)
    return answer.content


def test_trajectories_png_is_the_paper_grid_of_the_policy(client, finished_job, policy):
    served = _png(client.get(f"/v1/policies/{finished_job['id']}/trajectories.png"))
    start = policy.default_start()
    assert served == plots.png(plots.trajectories_figure(policy, start))
    params = {"evader_x": 1, "evader_y": 5, "evader_heading": 0, "pursuer_x": 3, "pursuer_y": 1}
    at_state = _png(
        client.get(f"/v1/policies/{finished_job['id']}/trajectories.png", params=params)
    )
    expected = plots.png(plots.trajectories_figure(policy, game_state((1, 5, 0), (3, 1))))
    assert at_state == expected and at_state != served


def test_front_png_marks_the_queried_preference(client, finished_job, policy):
    url = f"/v1/policies/{finished_job['id']}/front.png"
    served = _png(client.get(url))
    start = policy.default_start()
    assert served == plots.png(plots.front_figure(policy, start))  # theta = phi = pi/4
    target_only = _png(client.get(url, params={"theta": math.pi / 2, "phi": math.pi / 2}))
    assert target_only == plots.png(plots.front_figure(policy, start, math.pi / 2, math.pi / 2))
    assert target_only != served
    assert client.get(url, params={"evader_x": 1}).status_code == 422
    assert client.get(url, params={"theta": 2}).status_code == 422  # above pi/2


def _curve(client, job: dict, name: str) -> tuple[bytes, bytes]:
    """The served curve of `job` and the core's own drawing of its metrics."""
    metrics = client.get(f"/v1/jobs/{job['id']}/metrics").json()["items"]
    served = _png(client.get(f"/v1/jobs/{job['id']}/curve.png"))
    values = [m["global_hypervolume"] for m in metrics]
    probes = [(m["episode"], m["probe"]) for m in metrics if m["probe"] is not None]
    every, starts = job["config"]["probe_every"], job["config"]["probe_starts"]
    title = f"Learning curve of {name}"
    return served, plots.png(plots.curve_figure(values, title, probes, every, starts))


def test_curve_png_of_a_job_and_of_one_without_episodes(client, finished_job):
    served, drawn = _curve(client, finished_job, "shared")  # 20 episodes: no probe
    assert served == drawn
    assert client.get("/v1/jobs/job_nope/curve.png").status_code == 404


def test_curve_png_of_a_probed_job_draws_its_probes(client, finished_job):
    job = wait_for(client, submit(client, {**TINY, "probe_every": 5}, name="probed-curve")["id"])
    served, drawn = _curve(client, job, "probed-curve")
    assert served == drawn
    assert served != _curve(client, finished_job, "shared")[0]


def test_names_are_drawn_as_text_in_the_curve_and_the_sweep_figure(client, finished_job):
    """A name that math text cannot parse (an unknown command, a nesting too deep for it)
    is drawn as it is: 200, the core's drawing of the same title."""
    nested = "$" + "x^{" * 45 + "x" + "}" * 45 + "$"  # 183 characters
    for name in ("$\\foo$", nested):
        job = wait_for(client, submit(client, {**TINY, "episodes": 3}, name=name)["id"])
        served, drawn = _curve(client, job, name)
        assert served == drawn
    body = {"base": {**TINY, "episodes": 3}, "grid": {"tau": [1.0, 5.0]}, "name": "$\\foo$"}
    sweep = client.post("/v1/sweeps", json=body).json()
    deadline = time.monotonic() + 60
    while not sweep["done"]:
        assert time.monotonic() < deadline
        time.sleep(0.2)
        sweep = client.get(f"/v1/sweeps/{sweep['id']}").json()
    _png(client.get(f"/v1/sweeps/{sweep['id']}/figure.png"))


def test_a_sweep_over_alpha_and_seed_draws_alpha_on_an_axis(client):
    grid = {"alpha": [0.1, 0.5], "seed": [0, 1]}
    body = {"base": {**TINY, "episodes": 3}, "grid": grid, "name": "alpha-study"}
    sweep = client.post("/v1/sweeps", json=body).json()
    early = client.get(f"/v1/sweeps/{sweep['id']}/figure.png")
    assert early.status_code in (200, 409)  # 409 until a cell has succeeded
    deadline = time.monotonic() + 60
    while not sweep["done"]:
        assert time.monotonic() < deadline
        time.sleep(0.2)
        sweep = client.get(f"/v1/sweeps/{sweep['id']}").json()
    served = _png(client.get(f"/v1/sweeps/{sweep['id']}/figure.png"))
    # the figure of what GET /v1/sweeps/{id} says, drawn here: the same PNG
    cells = [
        {
            "values": c["values"],
            "hv": c["final_global_hypervolume"],
            "wall": c["wall_time"],
            "neu": c["quality"]["normalised_expected_utility"],
        }
        for c in sweep["cells"]
    ]
    title = f"Sweep alpha-study ({sweep['id']})"
    figure = plots.sweep_figure(sweep["fields"], cells, title)
    # one column: alpha, the seeds its spread; the cells' quality first
    neu_ax, hv_ax, wall_ax = figure.axes
    assert neu_ax.get_xlabel() == hv_ax.get_xlabel() == wall_ax.get_xlabel() == "alpha"
    assert neu_ax.get_ylabel().startswith("normalised expected utility")
    assert [t.get_text() for t in hv_ax.get_xticklabels()] == ["0.1", "0.5"]
    assert "seeds 0, 1" in figure._suptitle.get_text()
    assert served == plots.png(figure)
    assert client.get("/v1/sweeps/sweep_nope/figure.png").status_code == 404


def test_a_job_without_a_policy_has_no_figures(client):
    job = submit(client, {**TINY, "episodes": 100_000})
    try:
        answer = client.get(f"/v1/policies/{job['id']}/trajectories.png")
        assert answer.status_code == 409
        assert answer.headers["content-type"] == "application/problem+json"
    finally:
        client.post(f"/v1/jobs/{job['id']}/cancel")


@pytest.fixture(scope="module")
def small_queue(tmp_path_factory):
    """A service of its own with one figure process and room for one figure waiting, and
    a succeeded job on it."""
    service = Service(
        tmp_path_factory.mktemp("figures"),
        workers=1,
        MOFQL_FIGURE_PROCESSES="1",
        MOFQL_FIGURE_QUEUE="1",
    )
    service.start()
    try:
        with service.client() as c:
            job = wait_for(c, submit(c)["id"])
            policy = Policy.from_bytes(c.get(f"/v1/policies/{job['id']}/download").content)
        yield (
            service,
            job,
            plots.png(plots.trajectories_figure(policy, policy.default_start())),
        )
    finally:
        service.stop()


def test_a_full_figure_queue_is_503_with_retry_after_and_figures_go_on(small_queue):
    service, job, expected = small_queue
    url = f"{service.url}/v1/policies/{job['id']}/trajectories.png"
    with service.client() as c, ThreadPoolExecutor(8) as pool:
        answers = list(pool.map(lambda _: c.get(url), range(8)))  # one drawn, one waits
        statuses = sorted(a.status_code for a in answers)
        assert statuses.count(503) >= 5 and set(statuses) == {200, 503}, statuses
        for answer in answers:
            if answer.status_code == 200:
                assert answer.content == expected
                continue
            assert answer.headers["content-type"] == "application/problem+json"
            assert answer.json()["type"] == "urn:mofql:busy"
            assert int(answer.headers["retry-after"]) >= 1
        assert c.get(f"/v1/jobs/{job['id']}").status_code == 200
        assert _png(c.get(url)) == expected  # the queue drained: drawn, and right


def _figure_processes(service: Service) -> list[int]:
    """The live children of `mofql serve` that run at the figure processes' nice value
    (the workers, its other children, run at its own)."""
    pids = []
    for entry in os.listdir("/proc"):
        try:
            with open(f"/proc/{entry}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
        except (OSError, IndexError):
            continue
        state, parent, nice = fields[0], int(fields[1]), int(fields[16])
        if parent == service.process.pid and nice >= 10 and state != "Z":
            pids.append(int(entry))
    return pids


@pytest.mark.skipif(not os.path.isdir("/proc"), reason="reads /proc")
def test_a_figure_process_that_dies_is_replaced(small_queue):
    service, job, expected = small_queue
    url = f"/v1/policies/{job['id']}/trajectories.png"
    with service.client() as c:
        assert _png(c.get(url)) == expected
        (killed,) = _figure_processes(service)
        os.kill(killed, signal.SIGKILL)
        assert _png(c.get(url)) == expected  # drawn by its replacement
        (replacement,) = _figure_processes(service)
        assert replacement != killed


@pytest.mark.skipif(not os.path.isdir("/proc"), reason="reads /proc")
def test_sigterm_stops_the_service_within_seconds_with_a_figure_in_flight(tmp_path):
    """A figure being drawn (its process held stopped here, as a long figure would hold it)
    does not keep a SIGTERM of the service from ending it: exit within 10 s."""
    service = Service(tmp_path, workers=1)
    service.start()
    try:
        with service.client() as c:
            job = wait_for(c, submit(c)["id"])
            url = f"/v1/policies/{job['id']}/trajectories.png"
            _png(c.get(url))  # the figure process exists
            (drawer,) = _figure_processes(service)
            os.kill(drawer, signal.SIGSTOP)
            with ThreadPoolExecutor(1) as pool:
                in_flight = pool.submit(lambda: httpx.get(f"{service.url}{url}", timeout=60))
                time.sleep(1)
                assert not in_flight.done()
                began = time.monotonic()
                service.process.send_signal(signal.SIGTERM)
                service.process.wait(30)
                took = time.monotonic() - began
                assert took < 10, f"exit took {took:.1f} s"
                # its request is not answered with a figure: the service went away
                with contextlib.suppress(httpx.TransportError):
                    assert in_flight.result().status_code >= 500
    finally:
        service.stop()


def test_a_long_curve_is_drawn_from_means_of_consecutive_episodes(tmp_path):
    """Past MOFQL_CURVE_POINTS episodes the curve is the mean of each run of consecutive
    episodes and every m-th probe, averaged in the database: the figure of a 10^6-episode
    job reads 10^4 values, not 10^6 rows (here 45 episodes in at most 10 values)."""
    service = Service(tmp_path, workers=1, MOFQL_CURVE_POINTS="10")
    service.start()
    try:
        with service.client() as c:
            config = {**TINY, "episodes": 45, "probe_every": 2, "probe_starts": 2}
            job = wait_for(c, submit(c, config, name="long")["id"])
            metrics = c.get(f"/v1/jobs/{job['id']}/metrics", params={"limit": 200}).json()
            values = [m["global_hypervolume"] for m in metrics["items"]]
            assert len(values) == 45
            served = _png(c.get(f"/v1/jobs/{job['id']}/curve.png"))
            numbers = c.get(f"/v1/jobs/{job['id']}/curve").json()  # what it draws, as JSON
            too_many = c.get(f"/v1/jobs/{job['id']}/curve", params={"points": 11})
        assert too_many.status_code == 422
        assert too_many.json()["errors"][0]["field"] == "points"
        assert "at most 10 (MOFQL_CURVE_POINTS)" in too_many.json()["errors"][0]["message"]
        stride = 5  # 45 episodes in at most 10 values
        means = [sum(values[i : i + stride]) / len(values[i : i + stride]) for i in range(0, 45, 5)]
        probes = [  # 22 probes thinned to every third: episodes 5, 11, ..., 41
            (m["episode"], m["probe"]) for m in metrics["items"] if (m["episode"] + 1) % 6 == 0
        ]
        assert len(probes) == 7
        assert (numbers["episodes"], numbers["stride"]) == (45, stride)
        assert numbers["global_hypervolume"] == pytest.approx(means)
        assert [(p["episode"], p["probe"]) for p in numbers["probes"]] == probes
        figure = plots.curve_figure(means, "Learning curve of long", probes, 2, 2, stride)
        (line,) = figure.axes[0].get_lines()  # 9 values: too few for a moving mean
        assert line.get_label() == "mean of each 5 episodes"
        titles = [axes.get_title() for axes in figure.axes]
        assert "Probe of the current policy every 2 episodes, drawn every 6, greedy" in titles
        assert list(line.get_xdata()) == list(range(0, 45, 5))
        assert served == plots.png(figure)
    finally:
        service.stop()
