"""The remote verbs of the `mofql` command end to end, and the quickstart example."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from mofql.policy import Policy
from tests.service import MOFQL, TINY

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def cli(service, tmp_path):
    env = {**os.environ, "MOFQL_URL": service.url}

    def run(*args: str, ok: bool = True) -> subprocess.CompletedProcess:
        done = subprocess.run(
            [MOFQL, *args], env=env, cwd=tmp_path, capture_output=True, text=True, timeout=120
        )
        if ok:
            assert done.returncode == 0, done.stderr
        return done

    return run


def test_status_shows_the_neu_only_when_the_evaluation_has_it(trained, capsys):
    from client.cli import _show_job

    _show_job(trained, as_json=False)
    neu = trained.quality.normalised_expected_utility
    assert f", NEU {neu:.2f} of the planner" in capsys.readouterr().out
    # a job evaluated before the service measured against the planner
    older = trained.quality.model_copy(update={"normalised_expected_utility": None})
    _show_job(trained.model_copy(update={"quality": older}), as_json=False)
    shown = capsys.readouterr().out
    assert "held-out return hypervolume" in shown and "NEU" not in shown


def test_submit_wait_status_list_and_the_policy_verbs(cli, tmp_path):
    (tmp_path / "tiny.toml").write_text(
        "\n".join(f"{k} = {v}" for k, v in TINY.items()) + '\nmembership = "triangular"\n'
    )
    submitted = json.loads(
        cli("submit", "--config", "tiny.toml", "--seed", "9", "--name", "cli-job", "--json").stdout
    )
    assert submitted["status"] == "queued" and submitted["config"]["seed"] == 9
    job = submitted["id"]
    waited = cli("wait", job, "--timeout", "120")
    assert (
        "succeeded" in waited.stdout and f"{TINY['episodes']}/{TINY['episodes']}" in waited.stdout
    )
    # not a terminal: the progress is lines on stderr, the last at the end
    episodes = f"{TINY['episodes']}/{TINY['episodes']}"
    last = waited.stderr.splitlines()[-1]
    assert last.startswith(f"cli-job: {episodes} ep [") and "\r" not in waited.stderr
    status = cli("status", job).stdout
    read = json.loads(cli("status", job, "--json").stdout)
    quality = read["quality"]
    assert job in status
    for label, key in (
        ("target-only target rate", "target_only_target_rate"),
        ("obstacle-only collision rate", "obstacle_only_collision_rate"),
        ("evade-only capture rate", "evade_only_capture_rate"),
        ("held-out return hypervolume", "return_hypervolume"),
    ):
        assert f"{label} {quality[key]:.3f}" in status
    header, row = status.splitlines()[:2]
    assert "wall (s)" in header and f"  {read['wall_time']:.1f}  " in row
    # the NEU against the planner (TINY's game is planned: not null)
    assert f"NEU {quality['normalised_expected_utility']:.2f} of the planner" in status
    listed = cli("list", "--status", "succeeded", "--limit", "200").stdout
    assert job in listed and listed.splitlines()[0].split()[:3] == ["id", "name", "status"]

    act = cli(
        "act", "--job", job, "--state", "1", "5", "0", "3", "1", "--theta", "0.7", "--phi", "0.3"
    )
    assert act.stdout.startswith("steering ") and "rule" in act.stdout
    act_json = json.loads(
        cli(
            "act",
            "--job",
            job,
            "--observation",
            "6",
            "3",
            "2.5",
            "0.2",
            "-1.0",
            "--theta",
            "0",
            "--phi",
            "0",
            "--json",
        ).stdout
    )
    cli("download", job, "--out", "p.npz")
    policy = Policy.load(tmp_path / "p.npz")
    import numpy as np

    # the default inputs: d_ET, d_EP, d_EO, beta_T, beta_P
    x = np.array([6, 3, 2.5, 0.2, -1.0])
    assert act_json["steering"] == pytest.approx(policy.act(x, 0, 0))
    # the same verb on the downloaded file answers locally, the same steering
    local = json.loads(
        cli(
            "act",
            "p.npz",
            "--observation",
            "6",
            "3",
            "2.5",
            "0.2",
            "-1.0",
            "--theta",
            "0",
            "--phi",
            "0",
            "--json",
        ).stdout
    )
    assert local["steering"] == pytest.approx(act_json["steering"])

    rollout = cli(
        "rollout",
        "--job",
        job,
        "--state",
        "1",
        "5",
        "0",
        "3",
        "1",
        "--theta",
        "0.7",
        "--phi",
        "0.7",
        "--plot",
        "trajectory.png",
    )
    assert " after " in rollout.stdout and "steps" in rollout.stdout
    assert (tmp_path / "trajectory.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    front = cli("front", job).stdout
    assert "non-dominated" in front and len(front.splitlines()) == 2 + TINY["n_rays"]


def test_cancel_and_sweeps(cli):
    job = json.loads(
        cli(
            "submit",
            "--set",
            "episodes=100000",
            "--set",
            "n_rays=3",
            "--set",
            "eval_starts=2",
            "--json",
        ).stdout
    )["id"]
    cancelled = json.loads(cli("cancel", job, "--json").stdout)
    assert cancelled["cancel_requested"] is True
    again = cli("wait", job, "--timeout", "30", ok=False)
    assert again.returncode == 2 and "was cancelled after" in again.stderr

    made = cli(
        "sweep",
        "create",
        "--set",
        "episodes=3",
        "--set",
        "n_rays=3",
        "--set",
        "eval_starts=2",
        "--grid",
        "tau=1,5",
        "--grid",
        "seed=[1]",
        "--wait",
        "--timeout",
        "120",
    )
    lines = made.stdout.splitlines()
    assert lines[0].startswith("sweep sweep_") and "2 succeeded" in lines[0]
    assert lines[1].split()[:4] == ["tau", "seed", "status", "episodes"]
    assert len(lines) == 4
    sweep_id = lines[0].split()[1].rstrip(":")
    status = json.loads(cli("sweep", "status", sweep_id, "--json").stdout)
    assert status["done"] and [c["values"] for c in status["cells"]] == [
        {"tau": 1, "seed": 1},
        {"tau": 5, "seed": 1},
    ]
    # each succeeded cell's evaluation beside it, as the dashboard's table shows it
    assert "NEU" in lines[1] and "target only: target" in lines[1]
    for line, cell in zip(lines[2:], status["cells"], strict=True):
        quality = cell["quality"]
        neu, rate = quality["normalised_expected_utility"], quality["target_only_target_rate"]
        assert line.split()[4:6] == [f"{neu:.3f}", f"{rate:.3f}"], line


NOPE_ACT = ["--observation", "1", "1", "1", "0", "--theta", "0", "--phi", "0"]


@pytest.mark.parametrize(
    "args, expected",
    [
        (["submit", "--set", "tau=-1"], "422 Unprocessable Content"),
        (["submit", "--set", "tau=-1"], "config.tau: Input should be greater than or equal to 0"),
        (["status", "job_nope"], "404 Not Found: no job with id 'job_nope'"),
        (["delete", "job_nope"], "404 Not Found: no job with id 'job_nope'"),
        (["resume", "job_nope"], "404 Not Found: no job with id 'job_nope'"),
        (["download", "job_nope", "--checkpoint"], "no job with id 'job_nope'"),
        (["submit", "--from", "job_nope"], "no job with id 'job_nope'"),
        (["sweep", "cancel", "sweep_nope"], "404 Not Found: no sweep with id 'sweep_nope'"),
        (["sweep", "delete", "sweep_nope"], "no sweep with id 'sweep_nope'"),
        (["sweep", "create", "--grid", "nope=1"], "grid.nope: not a training config field"),
        (["sweep", "create"], "give at least one --grid"),
        (
            ["act", "--job", "job_nope", *NOPE_ACT],
            "no job with id 'job_nope'",
        ),
        (  # the positional form only names a file: a job id is told the new form
            ["act", "job_nope", *NOPE_ACT],
            "no policy file job_nope: give --policy FILE for a file, or --job job_nope",
        ),
        (
            ["rollout", "--state", "1", "5", "0", "3", "1", "--theta", "0", "--phi", "0"],
            "rollout: give one of --policy FILE (a policy file) and --job ID",
        ),
    ],
)
def test_errors_are_one_readable_line(cli, args, expected):
    done = cli(*args, ok=False)
    assert done.returncode == 2
    assert expected in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1


def test_the_remote_verbs_find_the_service_by_mofql_host_and_port(service, tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "MOFQL_URL"}
    env |= {"MOFQL_HOST": "127.0.0.1", "MOFQL_PORT": str(service.port)}
    listed = subprocess.run(
        [MOFQL, "list", "--json"], env=env, cwd=tmp_path, capture_output=True, text=True, timeout=60
    )
    assert listed.returncode == 0, listed.stderr
    assert isinstance(json.loads(listed.stdout), list)


def test_an_unreachable_service_is_one_line(cli, tmp_path):
    done = subprocess.run(
        [MOFQL, "list", "--url", "http://127.0.0.1:9"], capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 2 and "cannot reach the service" in done.stderr


def test_the_quickstart_example_runs(service, tmp_path):
    done = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "quickstart.py")],
        env={**os.environ, "MOFQL_URL": service.url},
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=180,
    )
    assert done.returncode == 0, done.stderr
    assert "succeeded" in done.stdout and "rays on the front" in done.stdout
    assert Policy.load(tmp_path / "quickstart-policy.npz").config.n_rays == 5


def test_metrics_as_a_summary_json_and_csv(cli, mofql):
    job = mofql.jobs.submit({**TINY, "probe_every": 5}, name="cli-metrics")
    job = mofql.jobs.wait(job.id, timeout=120, progress=False)
    metrics = mofql.jobs.metrics(job.id)
    summary = cli("metrics", job.id).stdout
    assert f"job {job.id}: 20 episodes, {job.steps} steps" in summary
    assert f"global hypervolume {metrics[-1].global_hypervolume:.4f} after the last" in summary
    assert "the last 4 of 4 probes:" in summary
    probe = metrics[19].probe or {}
    assert f"{probe['return_hypervolume']:.3f}" in summary.splitlines()[-1]
    as_json = json.loads(cli("metrics", job.id, "--json").stdout)
    assert [m["episode"] for m in as_json] == list(range(20))
    assert as_json[4]["probe"] == metrics[4].probe
    as_csv = cli("metrics", job.id, "--csv").stdout
    assert as_csv == mofql.jobs.metrics_csv(job.id)
    lines = as_csv.splitlines()
    assert lines[0].startswith("episode,steps,global_hypervolume,outcome,") and len(lines) == 21
    missing = cli("metrics", "job_nope", "--csv", ok=False)
    _one_line_error(missing, "no job with id 'job_nope'")


def test_act_and_rollout_print_the_same_json_locally_and_from_the_service(cli, trained):
    cli("download", trained.id, "--out", "same.npz")
    state = ["--state", "1", "5", "0.3", "3", "1"]
    for preference in (["--theta", "0", "--phi", "0"], ["--theta", "1.2", "--phi", "0.4"]):
        for given in (state, ["--observation", "6", "3", "2.5", "0.2", "-1.0"]):
            args = ["act", *given, *preference, "--json"]
            remote = json.loads(cli(*args, "--job", trained.id).stdout)
            local = json.loads(cli(*args, "--policy", "same.npz").stdout)
            assert set(remote) == {"steering", "observation", "rules"}
            assert local == remote
        args = ["rollout", *state, *preference, "--json"]
        remote = json.loads(cli(*args, "--job", trained.id).stdout)
        local = json.loads(cli(*args, "--policy", "same.npz").stdout)
        assert set(remote["trajectory"][0]) == {"evader", "pursuer"}
        assert len(remote["trajectory"]) == remote["steps"] + 1
        assert local == remote
    positional = json.loads(
        cli("act", "same.npz", *state, "--theta", "0", "--phi", "0", "--json").stdout
    )
    assert positional == json.loads(
        cli("act", "--policy", "same.npz", *state, "--theta", "0", "--phi", "0", "--json").stdout
    )


def test_figures_are_written_as_png(cli, tmp_path, trained):
    for kind in ("trajectories", "front", "curve"):
        done = cli("figure", kind, trained.id, "--out", f"{kind}.png")
        assert f"{kind} figure of {trained.id} written" in done.stdout
        assert (tmp_path / f"{kind}.png").read_bytes()[:4] == b"\x89PNG"
    at = cli("figure", "front", trained.id, "--out", "at.png", "--state", "1", "5", "0", "3", "1")
    assert at.returncode == 0 and (tmp_path / "at.png").stat().st_size > 0
    missing = cli("figure", "sweep", "sweep_nope", "--out", "s.png", ok=False)
    assert missing.returncode == 2 and "no sweep with id 'sweep_nope'" in missing.stderr


LONG = ["--set", "episodes=100000", "--set", "n_rays=3", "--set", "eval_starts=2"]


def _one_line_error(done: subprocess.CompletedProcess, expected: str) -> None:
    assert done.returncode == 2 and expected in done.stderr, done.stderr
    assert len(done.stderr.strip().splitlines()) == 1


def test_the_verbs_that_manage_jobs(cli, mofql, tmp_path):
    source = json.loads(cli("submit", *LONG, "--seed", "72", "--name", "source", "--json").stdout)
    job = source["id"]
    while mofql.jobs.get(job).progress.episode < 12:
        time.sleep(0.05)
    _one_line_error(cli("delete", job, ok=False), "is running: only a finished job can be deleted")
    _one_line_error(
        cli("download", job, "--out", "policy.npz", ok=False),
        f"(mofql download {job} --checkpoint writes the policy of its checkpoint)",
    )
    written = cli("download", job, "--checkpoint", "--out", "checkpoint.npz").stdout
    assert f"policy of {job} at its checkpoint after " in written
    assert written.strip().endswith("episodes written to checkpoint.npz")
    acted = cli(
        "act", "checkpoint.npz", "--observation", "6", "3", "2.5", "0.2", "-1.0",
        "--theta", "0", "--phi", "0",
    )  # fmt: skip
    assert acted.stdout.startswith("steering ")

    derived = json.loads(
        cli("submit", "--from", job, "--set", "episodes=5", "--tau", "3.5", "--json").stdout
    )
    assert derived["id"] != job
    assert derived["config"] == {**source["config"], "episodes": 5, "tau": 3.5}
    assert "succeeded" in cli("wait", derived["id"], "--timeout", "60").stdout

    cli("cancel", job)
    assert "was cancelled after" in cli("wait", job, "--timeout", "30", ok=False).stderr
    resumed = json.loads(cli("resume", job, "--json").stdout)
    assert resumed["status"] == "queued" and resumed["cancel_requested"] is False
    cli("cancel", job)
    cli("wait", job, "--timeout", "30", ok=False)
    _one_line_error(
        cli("resume", derived["id"], ok=False), "only a cancelled or failed job can be resumed"
    )
    assert cli("delete", job).stdout.strip() == f"job {job} deleted"
    assert json.loads(cli("delete", derived["id"], "--json").stdout) == {
        "id": derived["id"],
        "deleted": True,
    }
    _one_line_error(cli("status", job, ok=False), f"no job with id '{job}'")


def test_the_verbs_that_manage_sweeps(cli):
    made = json.loads(cli("sweep", "create", *LONG, "--grid", "seed=1,2,3", "--json").stdout)
    sweep = made["id"]
    listed = cli("sweep", "list", "--limit", "200").stdout.splitlines()
    assert listed[0].split() == ["id", "name", "cells", "status", "done", "created", "(UTC)"]
    (row,) = [line for line in listed if line.startswith(sweep)]
    assert row.split()[1] == "3"  # no name: the cells come next
    assert json.loads(cli("sweep", "list", "--limit", "1", "--json").stdout)[0]["id"] == sweep
    _one_line_error(cli("sweep", "delete", sweep, ok=False), "queued or running: cancel it first")
    cancelled = cli("sweep", "cancel", sweep).stdout.splitlines()
    assert cancelled[0].startswith(f"sweep {sweep}: ") and "cancelled" in cancelled[0]
    assert "queued" not in cancelled[0]
    cli("sweep", "wait", sweep, "--timeout", "30")
    _one_line_error(cli("sweep", "cancel", sweep, ok=False), "nothing to cancel")
    assert cli("sweep", "delete", sweep).stdout.strip() == f"sweep {sweep} and its jobs deleted"
    _one_line_error(cli("sweep", "status", sweep, ok=False), f"no sweep with id '{sweep}'")
    assert sweep not in cli("sweep", "list", "--limit", "200").stdout


def test_cancel_of_a_running_job_says_the_cancel_was_taken(cli):
    long = ["--set", "episodes=100000", "--set", "n_rays=3", "--set", "eval_starts=2"]
    job = json.loads(cli("submit", *long, "--json").stdout)["id"]
    deadline = time.monotonic() + 60
    while json.loads(cli("status", job, "--json").stdout)["status"] != "running":
        assert time.monotonic() < deadline, "the job never started"
        time.sleep(0.2)
    printed = cli("cancel", job).stdout
    assert " running " in printed  # it runs on until the end of its episode
    assert "cancel requested: the job stops after its current episode" in printed
    assert "was cancelled after" in cli("wait", job, "--timeout", "30", ok=False).stderr


def test_compare_jobs_names_the_differing_fields_and_overlays_their_curves(cli, tmp_path):
    base = ["--set", "episodes=20", "--set", "n_rays=3", "--set", "eval_starts=2"]
    probed = [*base, "--set", "probe_every=5", "--set", "probe_starts=2"]
    a = json.loads(cli("submit", *probed, "--tau", "1.5", "--name", "a", "--json").stdout)["id"]
    # a name that is not math text: drawn as it is
    b = json.loads(cli("submit", *probed, "--tau", "4.0", "--name", "$\\foo$", "--json").stdout)
    b = b["id"]
    for job in (a, b):
        cli("wait", job, "--timeout", "120")
    out = tmp_path / "compare.png"
    printed = cli("compare-jobs", a, b, "--out", str(out)).stdout.splitlines()
    header, *rows = printed[: len(printed) - 1]
    assert header.split()[:3] == ["field", a, "(a)"]
    assert [row.split() for row in rows] == [["tau", "1.5", "4.0"]]  # the only difference
    assert printed[-1] == f"learning curves of 2 jobs written to {out}"
    assert out.read_bytes().startswith(b"\x89PNG")
    same = json.loads(cli("compare-jobs", a, a, "--json").stdout)
    assert same["differences"] == {} and same["figure"] is None


def test_names_are_printed_with_their_control_characters_escaped(cli, mofql):
    """A name with terminal sequences (a colour, a window title, a carriage return that
    overwrites the line, a right-to-left override) prints as visible escapes, never as
    instructions to the terminal."""
    name = "\x1b[31mred\x1b]0;owned\x07\rover\u202eevil"
    job = mofql.jobs.submit({**TINY, "episodes": 2}, name=name).id
    sweep = mofql.sweeps.create({**TINY, "episodes": 2}, {"seed": [1]}, name=name).id
    for printed in (
        cli("list", "--limit", "200").stdout,
        cli("status", job).stdout,
        cli("sweep", "list", "--limit", "200").stdout,
        cli("sweep", "status", sweep).stdout,
    ):
        assert not any(ch in printed for ch in "\x1b\x07\r\u202e")
        assert "\\x1b[31mred\\x1b]0;owned\\x07\\rover\\u202eevil" in printed
    assert json.loads(cli("status", job, "--json").stdout)["name"] == name  # JSON: as it is
