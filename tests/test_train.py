from __future__ import annotations

import time

import numba
import numpy as np
import pytest

from mofql.agent import stored_tables
from mofql.config import TrainConfig
from mofql.policy import Policy
from mofql.train import Checkpoint, Reporter, Reporters, run


def assert_same_q_sets(a, b):
    """The same Q-sets: counts, and the points within them (past a set's count a table
    holds what no one reads: `stored_tables` zeroes it)."""
    np.testing.assert_array_equal(a.tables.counts, b.tables.counts)
    np.testing.assert_array_equal(stored_tables(a.tables).points, stored_tables(b.tables).points)


class Recorder(Reporter):
    def __init__(self, stop_after=None, checkpoint_every=0):
        self.seen = []
        self.checkpoints = []
        self.stop_after = stop_after
        self.checkpoint_every = checkpoint_every

    def episode(self, metrics):
        self.seen.append(metrics)

    def checkpoint(self, checkpoint):
        self.checkpoints.append(checkpoint.to_bytes())

    def should_stop(self):
        return self.stop_after is not None and len(self.seen) >= self.stop_after


def test_same_config_gives_identical_q_sets(small_config, small_result):
    assert_same_q_sets(run(small_config).policy, small_result.policy)


def test_another_seed_learns_other_q_sets(small_config, small_result):
    other = run(small_config.replace(seed=small_config.seed + 1))
    assert not np.array_equal(other.policy.tables.points, small_result.policy.tables.points)


def test_reporter_hears_every_episode_with_its_metrics(small_config):
    recorder = Recorder()
    result = run(small_config, recorder)
    assert [m.episode for m in recorder.seen] == list(range(small_config.episodes))
    assert recorder.seen == result.metrics
    assert sum(m.steps for m in result.metrics) == result.steps > 0
    assert all(m.global_hypervolume > 0 for m in result.metrics)
    assert {m.outcome for m in result.metrics} <= {
        "target",
        "captured",
        "collision",
        "out_of_bounds",
        "timeout",
    }
    assert sum(result.outcome_counts.values()) == small_config.episodes
    assert result.wall_time > 0 and not result.stopped


def test_reporter_can_stop_the_run(small_config):
    result = run(small_config, Recorder(stop_after=4))
    assert result.stopped and result.episodes_done == 4 and len(result.metrics) == 4


def test_reporters_tell_each_every_episode_its_own_checkpoints_and_stop_on_any(small_config):
    every_episode, every_4, every_6 = (
        Recorder(),
        Recorder(checkpoint_every=4),
        Recorder(stop_after=13, checkpoint_every=6),
    )
    result = run(small_config, Reporters(every_episode, every_4, every_6))
    assert result.stopped and result.episodes_done == 13
    assert every_episode.seen == every_4.seen == every_6.seen == result.metrics
    assert every_episode.checkpoints == []
    done = [
        [Checkpoint.from_bytes(c).episodes_done for c in r.checkpoints] for r in (every_4, every_6)
    ]
    assert done == [[4, 8, 12], [6, 12]]


def test_resumed_run_ends_with_the_q_sets_of_an_uninterrupted_one(small_config, small_result):
    first = Recorder(stop_after=6, checkpoint_every=3)
    run(small_config, first)
    checkpoint = Checkpoint.from_bytes(first.checkpoints[-1])
    assert checkpoint.episodes_done == 6
    rest = Recorder()
    resumed = run(small_config, rest, resume=checkpoint)
    assert [m.episode for m in rest.seen] == list(range(6, small_config.episodes))
    assert rest.seen == small_result.metrics[6:]
    assert_same_q_sets(resumed.policy, small_result.policy)
    # and its policy file is the uninterrupted run's, byte for byte (nothing stale past a
    # set's count, no time of writing in the archive)
    assert resumed.policy.to_bytes() == small_result.policy.to_bytes()


def test_a_policy_and_a_checkpoint_written_twice_are_the_same_bytes(small_result):
    policy = small_result.policy
    checkpoint = Checkpoint(policy.config, 3, 100, policy.tables)
    first = policy.to_bytes(), checkpoint.to_bytes()
    time.sleep(2.1)  # a zip member's time has a resolution of 2 s
    assert (policy.to_bytes(), checkpoint.to_bytes()) == first
    assert Policy.from_bytes(first[0]).to_bytes() == first[0]  # read back, written again


def test_a_resume_keeps_the_visit_counts_of_falling_step_sizes_and_the_scenario_draws(
    small_config,
):
    config = small_config.replace(alpha_decay=0.5, train_scenarios=["straight", "close_starts"])
    whole = run(config)
    first = Recorder(stop_after=6, checkpoint_every=3)
    run(config, first)
    resumed = run(config, resume=Checkpoint.from_bytes(first.checkpoints[-1]))
    assert_same_q_sets(resumed.policy, whole.policy)
    np.testing.assert_array_equal(resumed.policy.tables.visits, whole.policy.tables.visits)
    # the counts are the summed firing strengths: each decision's fired rules sum to 1
    decisions = whole.policy.tables.visits.sum()
    assert decisions == pytest.approx(
        sum(-(-m.steps // config.decision_interval) for m in whole.metrics)
    )
    # and they matter: a constant alpha learns other Q-sets
    constant = run(config.replace(alpha_decay=0.0))
    assert not np.array_equal(constant.policy.tables.points, whole.policy.tables.points)


def test_a_checkpoint_of_another_config_is_refused(small_config):
    recorder = Recorder(stop_after=1, checkpoint_every=1)
    run(small_config, recorder)
    checkpoint = Checkpoint.from_bytes(recorder.checkpoints[0])
    with pytest.raises(ValueError, match="another training config"):
        run(small_config.replace(alpha=0.5), resume=checkpoint)
    with pytest.raises(ValueError, match="not a mofql checkpoint"):
        Checkpoint.from_bytes(b"garbage")


def test_paper_alpha_learns_more_slowly_than_the_default():
    """The learning smoke test: Q-sets move away from their initial zero, faster with the
    project's learning rate than with the paper's 0.01."""
    config = TrainConfig(episodes=10, n_rays=4, eval_starts=3, seed=5)
    moved = {}
    for alpha in (0.01, config.alpha):
        policy = run(config.replace(alpha=alpha)).policy
        moved[alpha] = np.abs(policy.tables.points).max()
    assert 0 < moved[0.01] < moved[config.alpha]


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="a machine of one core")
@pytest.mark.slow
def test_threads_give_exactly_the_serial_q_sets():
    # large enough that each step's updates build hundreds of candidates per rule
    config = TrainConfig(n_rays=20, alpha=0.3, episodes=4, seed=5)
    serial = run(config)
    threaded = run(config, threads=2)
    assert serial.policy.tables.counts.max() > 10
    for name in serial.policy.tables._fields:
        np.testing.assert_array_equal(
            getattr(threaded.policy.tables, name), getattr(serial.policy.tables, name), name
        )
    assert [m.global_hypervolume for m in threaded.metrics] == [
        m.global_hypervolume for m in serial.metrics
    ]


@pytest.mark.parametrize("threads", [0, -1, 2.0, True, 10_000])
def test_run_refuses_a_thread_count_it_cannot_use(small_config, threads):
    with pytest.raises(ValueError, match="threads must be an integer from 1 to"):
        run(small_config, threads=threads)


def test_run_refuses_what_is_not_a_config():
    with pytest.raises(ValueError, match="TrainConfig"):
        run({"episodes": 3})  # type: ignore[arg-type]


def test_probes_come_every_probe_every_episodes_and_change_nothing_learned(small_config):
    from mofql.evaluation import held_out_starts, probe

    probed = run(small_config.replace(episodes=10, probe_every=5, probe_starts=6))
    unprobed = run(small_config.replace(episodes=10, probe_every=0))
    assert [m.episode for m in probed.metrics if m.probe is not None] == [4, 9]
    assert all(m.probe is None for m in unprobed.metrics)
    assert_same_q_sets(probed.policy, unprobed.policy)
    last = probed.metrics[-1].probe
    config = probed.policy.config
    assert last == probe(probed.policy, held_out_starts(config, config.probe_starts, seed=1))
    for axis in ("evade_only", "target_only", "obstacle_only"):
        rates = [last[f"{axis}.{o}"] for o in ("target", "captured", "collision")]
        rates += [last[f"{axis}.out_of_bounds"], last[f"{axis}.timeout"]]
        assert sum(rates) == pytest.approx(1.0)
    assert last["return_hypervolume"] >= 0
