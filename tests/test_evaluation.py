"""The evaluation of a policy (mofql/evaluation.py; docs/algorithm.md, "Evaluation")."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mofql.evaluation import evaluate, held_out_starts
from mofql.starts import evaluation_starts, training_episode

PREFERENCES = [(math.pi / 2, math.pi / 2), (0.0, 0.0)]  # target only, obstacle only


def test_evaluate_reports_the_rollouts_of_each_preference(small_result):
    policy = small_result.policy
    starts = held_out_starts(policy.config, 8)
    result = evaluate(policy, PREFERENCES, starts)
    for evaluation, (theta, phi) in zip(result.preferences, PREFERENCES, strict=True):
        rollouts = [policy.rollout(s, theta, phi) for s in starts]
        assert evaluation.outcome_rates["target"] == pytest.approx(
            np.mean([r.outcome == "target" for r in rollouts])
        )
        assert evaluation.mean_steps == pytest.approx(np.mean([r.steps for r in rollouts]))
        np.testing.assert_allclose(
            evaluation.mean_return, np.mean([r.episode_return for r in rollouts], axis=0)
        )


def test_a_preference_rounded_past_pi_over_2_is_evaluated_as_pi_over_2(small_result):
    policy = small_result.policy
    starts = held_out_starts(policy.config, 4)
    rounded = evaluate(policy, [(0.785, 1.571)], starts)  # the README's command
    exact = evaluate(policy, [(0.785, math.pi / 2)], starts)
    assert rounded.preferences == exact.preferences
    assert rounded.preferences[0].phi == math.pi / 2
    with pytest.raises(ValueError, match="must be an angle in"):
        evaluate(policy, [(0.785, 1.58)], starts)


def test_held_out_starts_are_none_of_the_training_or_metric_starts(small_config):
    held_out = held_out_starts(small_config, 50)
    assert held_out.shape == (50, 6)
    np.testing.assert_array_equal(held_out, held_out_starts(small_config, 50))
    assert not np.array_equal(held_out, held_out_starts(small_config, 50, seed=1))
    seen = {tuple(evaluation_starts(small_config.replace(eval_starts=50))[i]) for i in range(50)}
    seen |= {tuple(training_episode(small_config, e, 16)[0]) for e in range(200)}
    assert not seen & {tuple(s) for s in held_out}
    with pytest.raises(ValueError, match="positive integer"):
        held_out_starts(small_config, 0)
