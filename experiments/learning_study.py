"""Does the policy differ by preference? Train with several learning rates and compare
greedy rollouts of preference rays on the fixed evaluation starts.

    .venv/bin/python experiments/learning_study.py --alphas 0.01 0.2 --episodes 1000

Prints one JSON line per learning rate (and writes them to --out when given)."""

from __future__ import annotations

import argparse
import json
import math
import time

from mofql.config import TrainConfig
from mofql.evaluation import evaluate
from mofql.starts import evaluation_starts
from mofql.train import run

# (name, theta, phi): the objective a ray leans toward
PREFERENCES = (
    ("evade", math.pi / 2, 0.0),
    ("target", math.pi / 2, math.pi / 2),
    ("obstacle", 0.0, 0.0),
    ("balanced", math.acos(1 / math.sqrt(3)), math.pi / 4),
)


def study(alpha: float, episodes: int, n_rays: int, seed: int, starts: int) -> dict:
    config = TrainConfig(alpha=alpha, episodes=episodes, n_rays=n_rays, seed=seed)
    began = time.perf_counter()
    result = run(config)
    wall = time.perf_counter() - began
    evaluation = evaluate(
        result.policy,
        [(t, p) for _, t, p in PREFERENCES],
        evaluation_starts(config.replace(eval_starts=starts, eval_seed=777)),
    )
    return {
        "alpha": alpha,
        "episodes": episodes,
        "n_rays": n_rays,
        "seed": seed,
        "train_seconds": round(wall, 1),
        "final_global_hypervolume": result.metrics[-1].global_hypervolume,
        "preferences": {
            name: {
                "target": e.outcome_rates["target"],
                "captured": e.outcome_rates["captured"],
                "collision": e.outcome_rates["collision"],
                "out_of_bounds": e.outcome_rates["out_of_bounds"],
                "mean_min_obstacle_distance": round(e.mean_min_obstacle_distance, 3),
                "mean_return": [round(v, 3) for v in e.mean_return],
            }
            for (name, _, _), e in zip(PREFERENCES, evaluation.preferences, strict=True)
        },
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--alphas", type=float, nargs="+", default=[0.01, 0.2])
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument("--rays", type=int, default=10)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0])
    parser.add_argument("--starts", type=int, default=50)
    parser.add_argument("--out")
    args = parser.parse_args()
    lines = []
    for alpha in args.alphas:
        for seed in args.seeds:
            line = json.dumps(study(alpha, args.episodes, args.rays, seed, args.starts))
            print(line, flush=True)
            lines.append(line)
    if args.out:
        with open(args.out, "a") as f:
            f.write("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
