"""Experiment tracking against the real things: a real MLflow store (SQLite) read back with
MLflow's client, and TensorBoard event files read back with TensorBoard's reader."""

from __future__ import annotations

import json
import logging
import socket
from pathlib import Path

import numpy as np
import pytest
from mlflow import MlflowClient
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from mofql.cli import main
from mofql.config import TrainConfig
from mofql.policy import Policy
from mofql.tracking import (
    COUNTED,
    JOB_TAG,
    TrackedRun,
    Tracking,
    config_params,
    parse_targets,
)
from mofql.train import Checkpoint, Reporter, Reporters, TrainResult, run

pytestmark = pytest.mark.slow  # each trains (a second or two) and starts MLflow's store

CONFIG = TrainConfig(episodes=30, n_rays=4, eval_starts=4, seed=3, probe_every=10, probe_starts=2)
PER_EPISODE = ("steps", "global_hypervolume", "return_ep", "return_et", "return_eo")
PNG = b"\x89PNG\r\n\x1a\n"


def _targets(folder) -> str:
    return f"mlflow:sqlite:///{folder / 'runs.db'},tensorboard:{folder / 'tb'}"


def _curve(result: TrainResult):
    return lambda: ([m.global_hypervolume for m in result.metrics], "a tracked run")


def _mlflow_run(folder, experiment: str = "mofql"):
    """The client of the store in `folder`, and the one run of `experiment` there."""
    client = MlflowClient(f"sqlite:///{folder / 'runs.db'}")
    (found,) = client.search_runs([client.get_experiment_by_name(experiment).experiment_id])
    return client, found


def _as_set_takes(text: str):
    """A parameter read back as `mofql train --set` reads a value."""
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def _number(metrics, key: str) -> float:
    """What `key` of PER_EPISODE is of an episode."""
    evade, target, obstacle = metrics.episode_return
    returns = {"return_ep": evade, "return_et": target, "return_eo": obstacle}
    return float(metrics.steps) if key == "steps" else returns.get(key, metrics.global_hypervolume)


def _history(client, run_id: str, key: str) -> list[tuple[int, float]]:
    return [(m.step, m.value) for m in client.get_metric_history(run_id, key)]


def _tensorboard(folder) -> EventAccumulator:
    events = EventAccumulator(str(folder), size_guidance={"scalars": 0, "images": 0, "tensors": 0})
    events.Reload()
    return events


def _assert_counts(series: dict[str, list[tuple[int, float]]], result: TrainResult) -> None:
    """`series` (outcome: (step, value) pairs, as read back) counts each outcome of the
    episodes up to each step, and ends at the last episode with the run's counts."""
    for name in COUNTED:
        points = series[name]
        assert points and points[-1] == (result.metrics[-1].episode, result.outcome_counts[name])
        for step, value in points:
            assert value == sum(m.outcome == name for m in result.metrics[: step + 1]), name


def _mlflow_counts(client, run_id: str) -> dict[str, list[tuple[int, float]]]:
    return {name: _history(client, run_id, f"outcomes/{name}") for name in COUNTED}


def _tensorboard_counts(events) -> dict[str, list[tuple[int, float]]]:
    return {
        name: [(e.step, e.value) for e in events.Scalars(f"outcomes/{name}")] for name in COUNTED
    }


@pytest.fixture(scope="module")
def tracked(tmp_path_factory):
    """A small run tracked on MLflow (SQLite) and TensorBoard, finished with its artifacts."""
    folder = tmp_path_factory.mktemp("tracked")
    with pytest.MonkeyPatch.context() as here:
        here.chdir(folder)  # MLflow's artifacts: ./mlruns, where MLflow puts them
        tracking = Tracking(parse_targets(_targets(folder)), CONFIG, TrackedRun("tiny"))
        result = run(CONFIG, tracking)
        policy_file = result.policy.to_bytes()
        tracking.finish(policy_file, _curve(result))
    return folder, result, policy_file


def test_mlflow_holds_the_config_as_its_parameters(tracked):
    folder, _, _ = tracked
    _, found = _mlflow_run(folder)
    assert found.info.run_name == "tiny" and found.info.status == "FINISHED"
    assert found.data.params == config_params(CONFIG)
    read_back = {name: _as_set_takes(value) for name, value in found.data.params.items()}
    assert TrainConfig.from_dict(read_back) == CONFIG


def test_mlflow_holds_every_episode_once_with_its_numbers(tracked):
    folder, result, _ = tracked
    client, found = _mlflow_run(folder)
    run_id = found.info.run_id
    for key in PER_EPISODE:
        expected = [(m.episode, _number(m, key)) for m in result.metrics]
        assert _history(client, run_id, key) == expected, key
    _assert_counts(_mlflow_counts(client, run_id), result)
    probed = [m for m in result.metrics if m.probe is not None]
    assert [m.episode for m in probed] == [9, 19, 29]
    for key in probed[0].probe:
        expected = [(m.episode, m.probe[key]) for m in probed]
        assert _history(client, run_id, f"probe/{key}") == expected, key


def test_mlflow_holds_the_policy_config_and_curve_as_artifacts(tracked, tmp_path):
    folder, result, policy_file = tracked
    client, found = _mlflow_run(folder)
    names = sorted(a.path for a in client.list_artifacts(found.info.run_id))
    assert names == ["config.json", "curve.png", "policy.npz"]
    downloaded = client.download_artifacts(found.info.run_id, "", str(tmp_path))
    policy = Policy.load(f"{downloaded}/policy.npz")
    assert policy.to_bytes() == policy_file
    np.testing.assert_array_equal(policy.tables.counts, result.policy.tables.counts)
    assert TrainConfig.from_json((Path(downloaded) / "config.json").read_text()) == CONFIG
    assert (Path(downloaded) / "curve.png").read_bytes().startswith(PNG)


def test_tensorboard_holds_every_episode_the_config_and_the_curve(tracked):
    folder, result, _ = tracked
    (run_folder,) = (folder / "tb").iterdir()
    assert run_folder.name == "tiny"
    events = _tensorboard(run_folder)
    hypervolumes = [(e.step, e.value) for e in events.Scalars("global_hypervolume")]
    assert hypervolumes == [
        (m.episode, float(np.float32(m.global_hypervolume))) for m in result.metrics
    ]
    _assert_counts(_tensorboard_counts(events), result)
    probes = [(e.step, e.value) for e in events.Scalars("probe/return_hypervolume")]
    assert probes == [
        (m.episode, float(np.float32(m.probe["return_hypervolume"])))
        for m in result.metrics
        if m.probe is not None
    ]
    (curve,) = events.Images("curve")
    assert curve.encoded_image_string.startswith(PNG) and curve.step == CONFIG.episodes - 1
    (config,) = events.Tensors("config")
    text = config.tensor_proto.string_val[0].decode()
    assert TrainConfig.from_json("\n".join(line[4:] for line in text.splitlines())) == CONFIG


class _CrashAfter(Reporter):
    """Checkpoints every 10 episodes, and stops the run after `episodes` (a worker dying
    there, its last checkpoint some episodes back)."""

    checkpoint_every = 10

    def __init__(self, episodes: int) -> None:
        self.episodes, self.done, self.last = episodes, 0, None

    def episode(self, metrics) -> None:
        self.done += 1

    def checkpoint(self, checkpoint: Checkpoint) -> None:
        self.last = checkpoint.to_bytes()

    def should_stop(self) -> bool:
        return self.done >= self.episodes


def test_a_resumed_job_continues_its_run_and_logs_no_episode_twice(tracked, tmp_path, monkeypatch):
    """An attempt that wrote 15 episodes and stopped there, its last checkpoint at 10 (a
    worker killed then); the next resumes from 10 into the same run and the same folder,
    and skips 10 to 14."""
    monkeypatch.chdir(tmp_path)
    targets = parse_targets(_targets(tmp_path))
    job = TrackedRun("resumed", job_id="job_0123")
    crash = _CrashAfter(15)
    first = Tracking(targets, CONFIG, job)
    run(CONFIG, Reporters(crash, first))
    first.end(None)  # all 15 written, the run left open (as a killed worker leaves it)
    checkpoint = Checkpoint.from_bytes(crash.last)
    assert checkpoint.episodes_done == 10

    second = Tracking(targets, CONFIG, job)
    resumed = run(CONFIG, second, resume=checkpoint)
    second.finish(resumed.policy.to_bytes(), _curve(resumed))

    _, whole, _ = tracked  # the same config, uninterrupted
    client, found = _mlflow_run(tmp_path)
    assert found.data.tags[JOB_TAG] == "job_0123" and found.info.status == "FINISHED"
    expected = [(m.episode, m.global_hypervolume) for m in whole.metrics]
    assert _history(client, found.info.run_id, "global_hypervolume") == expected
    _assert_counts(_mlflow_counts(client, found.info.run_id), whole)
    events = _tensorboard(tmp_path / "tb" / "job_0123")
    assert [e.step for e in events.Scalars("global_hypervolume")] == list(range(30))
    _assert_counts(_tensorboard_counts(events), whole)


def _closed_port() -> int:
    with socket.socket() as free:
        free.bind(("127.0.0.1", 0))
        return free.getsockname()[1]


def test_a_target_that_cannot_be_reached_warns_once_and_the_run_goes_on(
    tmp_path, monkeypatch, caplog
):
    monkeypatch.setenv("MLFLOW_HTTP_REQUEST_MAX_RETRIES", "0")  # refused at once, not retried
    (tmp_path / "taken").write_text("a file where the log dir would be")
    spec = f"mlflow:http://127.0.0.1:{_closed_port()},tensorboard:{tmp_path / 'taken'}"
    config = CONFIG.replace(episodes=3, probe_every=0)
    with caplog.at_level(logging.WARNING, logger="mofql.tracking"):
        tracking = Tracking(parse_targets(spec), config, TrackedRun("unreachable"))
        result = run(config, tracking)
        tracking.finish(result.policy.to_bytes(), _curve(result))
    assert result.episodes_done == 3
    warnings = [r.getMessage() for r in caplog.records if r.name == "mofql.tracking"]
    assert len(warnings) == 2, warnings
    assert warnings[0].startswith("tracking to mlflow:http://127.0.0.1:")
    assert warnings[1].startswith(f"tracking to tensorboard:{tmp_path / 'taken'} is off")


def test_mofql_train_tracks_on_the_flags_or_on_mofql_tracking(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    common = ["train", "--episodes", "4", "--rays", "3", "--set", "eval_starts=2", "--quiet"]
    mlflow_spec = f"mlflow:sqlite:///{tmp_path / 'runs.db'}"
    argv = [*common, "--track", mlflow_spec, "--track", "tensorboard:tb", "--run-name", "flags"]
    assert main(argv) == 0
    monkeypatch.setenv("MOFQL_TRACKING", mlflow_spec)
    assert main([*common, "--out", "second.npz", "--experiment", "elsewhere"]) == 0
    capsys.readouterr()

    client, by_flags = _mlflow_run(tmp_path)
    assert by_flags.info.run_name == "flags" and by_flags.info.status == "FINISHED"
    steps = [m.step for m in client.get_metric_history(by_flags.info.run_id, "steps")]
    assert steps == [0, 1, 2, 3]
    downloaded = client.download_artifacts(by_flags.info.run_id, "policy.npz", str(tmp_path))
    assert Path(downloaded).read_bytes() == (tmp_path / "policy.npz").read_bytes()
    assert [e.step for e in _tensorboard(tmp_path / "tb" / "flags").Scalars("steps")] == steps
    _, by_variable = _mlflow_run(tmp_path, "elsewhere")
    assert by_variable.info.run_name == "second"  # the --out file's name


@pytest.mark.parametrize(
    ("spec", "bad"),
    [
        ("wandb:project", "'wandb:project' is not one"),
        ("mlflow:sqlite:///runs.db,,tensorboard:tb", "'' is not one"),
        ("tensorboard", "'tensorboard' needs a log dir"),
        ("tensorboard: ", "'tensorboard:' needs a log dir"),
    ],
)
def test_a_bad_target_is_a_value_error_naming_it(spec, bad):
    with pytest.raises(ValueError, match=bad):
        parse_targets(spec)


def test_mofql_train_with_a_bad_target_says_so_in_one_line_and_trains_nothing(tmp_path, capsys):
    out = tmp_path / "policy.npz"
    assert main(["train", "--episodes", "1", "--out", str(out), "--track", "neptune:x"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("mofql: error: tracking target 'neptune:x' is not one: give")
    assert len(err.strip().splitlines()) == 1 and not out.exists()


def test_a_job_id_that_could_leave_its_folder_is_refused():
    with pytest.raises(ValueError, match="a tracked job id is"):
        TrackedRun("x", job_id="../elsewhere")
