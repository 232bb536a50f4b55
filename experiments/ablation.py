"""The remedies of the issue "Policies that do what the preference asks", each alone and
together, measured on the quality harness (docs/quality.md): MO-FQL trained with each
variant's settings for several seeds, every policy measured at the harness's 28
preferences from its 200 held-out starts, in the game where leaving the arena ends the
episode and in the walled one; beside them the go-to-target controller in each game.

    .venv/bin/python experiments/ablation.py --episodes 3000 --seeds 5 --out docs/quality
    .venv/bin/python experiments/ablation.py --variants defaults decision_interval=5 --seeds 2

Writes OUT/ablation.md (one table per measurement game: target-only target rate,
obstacle-only collisions, the grid's target rate, return-front hypervolume, the theta and
phi trends, training time) and OUT/ablation.csv (the harness's rows)."""

from __future__ import annotations

import argparse
import json
import math
import shlex
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np

from mofql.benchmark.harness import Comparison, Preference, Row, Settings, _rows, preferences
from mofql.benchmark.report import csv_text, summarise, verdict
from mofql.config import TrainConfig
from mofql.controllers import CONTROLLERS
from mofql.evaluation import DISCOUNT, held_out_starts, measurement_config
from mofql.rollouts import play_batch
from mofql.train import run

# each remedy alone, then together (docs/algorithm.md names each setting)
VARIANTS: dict[str, dict[str, Any]] = {
    "defaults": {},
    "decision_interval=5": {"decision_interval": 5},
    "arena_edge=wall": {"arena_edge": "wall"},
    "preference_measure=linear": {"preference_measure": "linear"},
    "preference_measure=chebyshev": {"preference_measure": "chebyshev"},
    "preference_measure=box": {"preference_measure": "box"},
    "exploration=minmax": {"exploration": "minmax"},
    "exploration=epsilon": {"exploration": "epsilon"},
    "inputs=bearings": {"inputs": "bearings"},
    "gamma=0.97": {"gamma": 0.97},
}
GAMES = {"edge ends": {"arena_edge": "end"}, "walled": {"arena_edge": "wall"}}


def _train(name: str, overrides: dict[str, Any], seed: int, episodes: int, starts: int):
    """One variant and seed: train, then measure the policy in every game of GAMES."""
    config = TrainConfig.from_dict({"episodes": episodes, "probe_every": 0, **overrides})
    config = config.replace(seed=seed)
    result = run(config)
    prefs = preferences()
    tables = np.array([result.policy.rule_actions(p.theta, p.phi) for p in prefs])
    out = {}
    for game_name, game_overrides in GAMES.items():
        game = measurement_config(TrainConfig.from_dict(game_overrides))
        held_out = held_out_starts(game, starts, 0)
        episodes_played = play_batch(config, held_out, DISCOUNT, tables, game=game.game_params())
        budget = [(result.episodes_done, result.steps, result.wall_time)] * len(prefs)
        out[game_name] = _rows(name, seed, prefs, episodes_played, budget)
    return out


def _controller_rows(starts: int) -> dict[str, list[Row]]:
    out = {}
    for game_name, game_overrides in GAMES.items():
        game = measurement_config(TrainConfig.from_dict(game_overrides))
        held_out = held_out_starts(game, starts, 0)
        episodes = play_batch(game, held_out, DISCOUNT, controller=CONTROLLERS["go_to_target"])
        pref = Preference("full state", math.nan, math.nan)
        out[game_name] = _rows("go_to_target", 0, [pref], episodes, [(0, 0, 0.0)])
    return out


def table(rows: list[Row], variants: list[str], seeds: int) -> list[str]:
    comparison = Comparison(Settings(methods=("mofql",), seeds=seeds), rows, np.empty(0), 0.0)
    summary = summarise(comparison)
    lines = [
        "| variant | target only: target | obstacle only: collision | grid: target | "
        "grid: out of bounds | return-front hypervolume | target rate vs phi | least d_EO vs "
        "theta | training time per run |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name in [*variants, "go_to_target"]:
        if name not in summary.headline:
            continue
        h = summary.headline[name]
        if name == "go_to_target":
            lines.append(
                f"| go_to_target (full state) | {h['all: target'].text(percent=True)} | "
                f"{h['all: collision'].text(percent=True)} | - | "
                f"{h['all: out of bounds'].text(percent=True)} | "
                f"{summary.front_intervals[name]['hypervolume'].mean:.2f} | - | - | - |"
            )
            continue
        trends = {t[0]: t for t in summary.trends[name]}
        phi = trends["target rate against phi"]
        theta = trends["least obstacle distance against theta"]
        seconds = np.mean([r.train_seconds for r in rows if r.method == name])
        lines.append(
            f"| {name} | {h['target only: target'].text(percent=True)} | "
            f"{h['obstacle only: collision'].text(percent=True)} | "
            f"{h['grid: target'].text(percent=True)} | "
            f"{h['grid: out of bounds'].text(percent=True)} | "
            f"{summary.front_intervals[name]['hypervolume'].text(2)} | "
            f"{phi[1]:.2f} [{phi[2]:.2f}, {phi[3]:.2f}] ({_short(verdict(*phi[1:]))}) | "
            f"{theta[1]:.2f} [{theta[2]:.2f}, {theta[3]:.2f}] ({_short(verdict(*theta[1:]))}) | "
            f"{seconds:.0f} s |"
        )
    return lines


def _short(text: str) -> str:
    return {"the paper's direction": "paper's way", "against the paper": "against"}.get(
        text, "none"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--variants", nargs="+", default=list(VARIANTS), metavar="NAME")
    parser.add_argument(
        "--variant",
        action="append",
        default=[],
        metavar="NAME=JSON",
        help="another variant: a name and its settings, e.g. all='{\"decision_interval\": 5}'",
    )
    parser.add_argument("--episodes", type=int, default=3000)
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--starts", type=int, default=200)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", default="docs/quality")
    args = parser.parse_args()
    variants = {name: VARIANTS[name] for name in args.variants if name in VARIANTS}
    unknown = [name for name in args.variants if name not in VARIANTS]
    if unknown:
        sys.exit(f"ablation: unknown variant(s) {', '.join(unknown)}; known: {', '.join(VARIANTS)}")
    for item in args.variant:
        name, _, text = item.partition("=")
        variants[name] = json.loads(text)
    began = time.perf_counter()
    rows: dict[str, list[Row]] = _controller_rows(args.starts)
    tasks = [(name, o, seed) for name, o in variants.items() for seed in range(args.seeds)]
    with ProcessPoolExecutor(args.workers, mp_context=get_context("spawn")) as pool:
        futures = {
            pool.submit(_train, name, o, seed, args.episodes, args.starts): (name, seed)
            for name, o, seed in tasks
        }
        for k, future in enumerate(as_completed(futures)):
            for game_name, game_rows in future.result().items():
                rows[game_name] += game_rows
            print(f"{futures[future]} done ({k + 1} of {len(tasks)})", file=sys.stderr, flush=True)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    command = "python experiments/ablation.py " + shlex.join(sys.argv[1:])
    lines = [
        "# Ablation: each remedy alone and together",
        "",
        f"Regenerate: `{command}` ({(time.perf_counter() - began) / 60:.0f} min here, "
        f"{args.workers} processes). MO-FQL with the project's defaults but the variant's "
        f"settings, {args.episodes} training episodes, seeds 0..{args.seeds - 1}; every policy "
        f"measured at the 28 preferences from {args.starts} held-out starts, greedy, in each "
        "measurement game (no terminal bonuses); outcome rates pooled over seeds with 95% "
        "Wilson intervals, hypervolume (reference (-4.5, -2, -3), returns discounted by 0.99 "
        "per step) mean over seeds with a 95% bootstrap interval, trends Spearman's rho over "
        "the grid's (preference, seed) points (the paper: the target rate rises with phi, the "
        "least obstacle distance falls with theta).",
        "",
        "Settings of each variant: "
        + "; ".join(f"`{n}` = `{json.dumps(o)}`" for n, o in variants.items()),
        "",
    ]
    for game_name, game_rows in rows.items():
        lines += [f"## Measured where {game_name}", ""]
        lines += table(game_rows, list(variants), args.seeds)
        lines.append("")
    (out / "ablation.md").write_text("\n".join(lines))
    (out / "ablation.csv").write_text(
        "game,"
        + csv_text(rows["edge ends"]).splitlines()[0]
        + "\n"
        + "".join(
            f"{g}," + line + "\n"
            for g, game_rows in rows.items()
            for line in csv_text(game_rows).splitlines()[1:]
        )
    )
    print(f"wrote {out / 'ablation.md'}")


if __name__ == "__main__":
    main()
