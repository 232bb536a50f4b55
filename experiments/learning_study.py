"""Do the learned policies differ by preference as the paper claims? Train with several
learning rates and seeds, roll out every training ray greedily from fixed evaluation
starts, and compare the rays grouped by the objective they lean to (the largest component
of the ray's direction): evade, target, obstacle.

    .venv/bin/python experiments/learning_study.py --alphas 0.01 0.2 --seeds 0 1 2

Prints the markdown table of docs/algorithm.md and, with --json, one JSON line per run."""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from mofql.config import TrainConfig
from mofql.evaluation import OBJECTIVES, evaluate, leaning_groups
from mofql.starts import evaluation_starts
from mofql.train import run

STUDY_EVAL_SEED = 777  # starts other than those of training's global-hypervolume metric


def study(config: TrainConfig, starts: int) -> dict:
    began = time.perf_counter()
    result = run(config)
    wall = time.perf_counter() - began
    evaluation = evaluate(
        result.policy,
        None,
        evaluation_starts(config.replace(eval_starts=starts, eval_seed=STUDY_EVAL_SEED)),
    )
    distinct = len({tuple(np.round(p.mean_return, 9)) for p in evaluation.preferences})
    return {
        "alpha": config.alpha,
        "seed": config.seed,
        "episodes": config.episodes,
        "n_rays": config.n_rays,
        "train_seconds": round(wall, 1),
        "final_global_hypervolume": result.metrics[-1].global_hypervolume,
        "distinct_ray_policies": distinct,
        "groups": leaning_groups(evaluation),
    }


def markdown(rows: list[dict]) -> str:
    lines = [
        "| alpha | seed | distinct ray policies | target rate: evade / target / obstacle rays "
        "| mean least d_EO (m) | collision rate |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        g = r["groups"]

        def triple(key, fmt, g=g):
            return " / ".join(format(g[name][key], fmt) for name in OBJECTIVES)

        lines.append(
            f"| {r['alpha']} | {r['seed']} | {r['distinct_ray_policies']} of {r['n_rays']} | "
            f"{triple('target_rate', '.3f')} | {triple('mean_min_obstacle_distance', '.2f')} | "
            f"{triple('collision_rate', '.3f')} |"
        )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--alphas", type=float, nargs="+", default=[0.01, 0.2])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument("--starts", type=int, default=100)
    parser.add_argument("--json", action="store_true", help="also print one JSON line per run")
    args = parser.parse_args()
    rows = []
    for alpha in args.alphas:
        for seed in args.seeds:
            # the paper preset at each alpha: the defaults when the study was made
            config = TrainConfig.preset("paper", alpha=alpha, seed=seed, episodes=args.episodes)
            row = study(config, args.starts)
            rows.append(row)
            if args.json:
                print(json.dumps(row), flush=True)
    print(markdown(rows))


if __name__ == "__main__":
    main()
