"""The measurement of one policy that a finished job stores and `mofql compare --policy`
prints (`evaluate_policy`): the harness's preferences from its held-out starts, the return
front's metrics and the yardstick, in plain JSON types."""

from __future__ import annotations

from typing import Any

import numpy as np

from mofql.evaluation import (
    DISCOUNT,
    QUALITY_REFERENCE,
    held_out_starts,
    measurement_config,
    play_preferences,
    simplex_weights,
)
from mofql.pareto import hypervolume, non_dominated
from mofql.quality.harness import OUTCOME_NAMES, method_rows, preference_angles, preferences
from mofql.quality.metrics import expected_utility, sparsity, wilson_interval
from mofql.quality.yardstick import evaluation_yardstick

EVALUATION_STARTS = 200  # the held-out starts of a stored evaluation (evaluate_policy)


def evaluate_policy(
    policy, starts: int = EVALUATION_STARTS, start_seed: int = 0, discount: float = DISCOUNT
) -> dict[str, Any]:
    """The harness's measurement of one MO-FQL policy (what `mofql compare --policy FILE`
    reports and a finished job stores), in the policy's own game without its bonuses:
    every preference of `preferences()` from the held-out starts, the return front's
    metrics from `QUALITY_REFERENCE`, and the headline figures. Plain JSON types."""
    game = measurement_config(policy.config)
    held_out = held_out_starts(game, starts, start_seed)
    prefs = preferences()
    episodes = play_preferences(
        policy, preference_angles(prefs), held_out, discount, game.game_params()
    )
    rows = method_rows("policy", policy.config.seed, prefs, episodes, [(0, 0, 0.0)] * len(prefs))
    points = np.array([r.mean_discounted_return for r in rows])
    front = non_dominated(points)
    front_hypervolume = hypervolume(front, QUALITY_REFERENCE)
    table = []
    for r in rows:
        intervals = {o: wilson_interval(r.outcome_counts[o], r.starts) for o in OUTCOME_NAMES}
        table.append(
            {
                "preference": r.preference,
                "theta": r.theta,
                "phi": r.phi,
                "outcome_counts": r.outcome_counts,
                "outcome_rates": {o: r.rate(o) for o in OUTCOME_NAMES},
                "outcome_intervals": {o: list(v) for o, v in intervals.items()},
                "mean_least_obstacle_distance": r.mean_least_obstacle_distance,
                "mean_steps": r.mean_steps,
                "mean_return": list(r.mean_return),
                "mean_discounted_return": list(r.mean_discounted_return),
            }
        )
    by_label = {r.preference: r for r in rows}
    yardstick = evaluation_yardstick(game, held_out, rows, discount)
    return {
        "starts": starts,
        "start_seed": start_seed,
        "discount": discount,
        "preferences": table,
        "front": {
            "points": front.tolist(),
            "reference": list(QUALITY_REFERENCE),
            "hypervolume": front_hypervolume,
            "expected_utility": expected_utility(front, simplex_weights()),
            "sparsity": sparsity(front),
            "cardinality": int(front.shape[0]),
        },
        "headline": {
            "target_only_target_rate": by_label["target only"].rate("target"),
            "obstacle_only_collision_rate": by_label["obstacle only"].rate("collision"),
            "evade_only_capture_rate": by_label["evade only"].rate("captured"),
            "return_hypervolume": front_hypervolume,
            "normalised_expected_utility": (
                None if yardstick is None else yardstick["normalised_expected_utility"]
            ),
        },
        "yardstick": yardstick,
    }
