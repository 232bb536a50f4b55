"""The remedies of the issue "Policies that do what the preference asks", each alone and
together, measured on the quality harness (docs/quality.md): MO-FQL trained with each
variant's settings for several seeds, every policy measured at the harness's 28
preferences from its 200 held-out starts, in the game where leaving the arena ends the
episode and in the walled one; beside them the go-to-target controller in each game.

    .venv/bin/python experiments/ablation.py --episodes 3000 --seeds 5 --out docs/quality
    .venv/bin/python experiments/ablation.py --variants defaults decision_interval=5 --seeds 2
    .venv/bin/python experiments/ablation.py --variants --variant 'mine={"gamma": 0.9}' \
        --base defaults --episodes 1000 2000 5000 --stem curves   # a learning curve

A variant's settings change its base (`--base`): by default the paper preset with alpha 0.2,
which were the project's defaults when the study began (the variant named `defaults` is
that base unchanged); `--base defaults` starts from today's defaults. Writes OUT/STEM.md
(one table per measurement game: target-only target rate, obstacle-only collisions, the
grid's target rate, return-front hypervolume, the theta and phi trends, training time),
OUT/STEM.csv (the harness's rows) and, given several episode counts, OUT/STEM.png (the
learning curves)."""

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

from mofql.config import TrainConfig
from mofql.controllers import CONTROLLERS
from mofql.evaluation import DISCOUNT, START_STREAMS, held_out_starts, measurement_config
from mofql.policy import Policy
from mofql.quality.harness import (
    Comparison,
    Preference,
    Row,
    Settings,
    check_stream,
    method_rows,
    preferences,
)
from mofql.quality.report import Summary, csv_text, summarise, verdict
from mofql.rollouts import play_batch
from mofql.train import Checkpoint, Reporter, run

# each remedy alone, then together (docs/algorithm.md names each setting)
VARIANTS: dict[str, dict[str, Any]] = {
    "defaults": {},  # the base unchanged (with --base paper: the defaults before the study)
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


def _measure(
    name: str, config: TrainConfig, policy: Policy, seed: int, budget, starts: int, stream: str
):
    """One policy at the harness's preferences, in every game of GAMES: its rows per game."""
    prefs = preferences()
    tables = np.array([policy.rule_actions(p.theta, p.phi) for p in prefs])
    out = {}
    for game_name, game_overrides in GAMES.items():
        game = measurement_config(TrainConfig.from_dict(game_overrides))
        held_out = held_out_starts(game, starts, 0, stream)
        episodes_played = play_batch(config, held_out, DISCOUNT, tables, game=game.game_params())
        out[game_name] = method_rows(name, seed, prefs, episodes_played, [budget] * len(prefs))
    return out


class _Snapshots(Reporter):
    """Measures the policy after each episode count of `at` (a learning curve)."""

    def __init__(
        self, name: str, config: TrainConfig, at: list[int], starts: int, stream: str
    ) -> None:
        self.name, self.config, self.at, self.starts = name, config, at, starts
        self.stream = stream
        self.checkpoint_every = math.gcd(*at)
        self.began = time.perf_counter()
        self.rows: dict[str, list[Row]] = {game: [] for game in GAMES}

    def checkpoint(self, checkpoint: Checkpoint) -> None:
        if checkpoint.episodes_done not in self.at:
            return
        seconds = time.perf_counter() - self.began  # measurements included; see the tables
        budget = (checkpoint.episodes_done, checkpoint.total_steps, seconds)
        label = f"{self.name} @{checkpoint.episodes_done}"
        policy = Policy(self.config, checkpoint.tables)
        measured = _measure(
            label, self.config, policy, self.config.seed, budget, self.starts, self.stream
        )
        for game, rows in measured.items():
            self.rows[game] += rows


def base_config(base: str, overrides: dict[str, Any]) -> TrainConfig:
    """The variant's settings on its base: `paper`, the paper's choices with alpha 0.2 (the
    project's defaults before this study changed them), or `defaults`, today's."""
    if base == "paper":
        return TrainConfig.preset("paper", **{"alpha": 0.2, **overrides})
    return TrainConfig.from_dict(overrides)


def _train(
    name: str,
    overrides: dict[str, Any],
    base: str,
    seed: int,
    at: list[int],
    starts: int,
    stream: str,
):
    """One variant and seed: train to the last of `at` episodes, measuring the policy after
    each of them (the label `name @episodes`; only `name` when `at` has one entry)."""
    config = base_config(base, {**overrides, "episodes": at[-1], "probe_every": 0, "seed": seed})
    if len(at) == 1:
        result = run(config)
        budget = (result.episodes_done, result.steps, result.wall_time)
        return _measure(name, config, result.policy, seed, budget, starts, stream)
    snapshots = _Snapshots(name, config, at, starts, stream)
    run(config, snapshots)
    return snapshots.rows


def _controller_rows(starts: int, stream: str) -> dict[str, list[Row]]:
    out = {}
    for game_name, game_overrides in GAMES.items():
        game = measurement_config(TrainConfig.from_dict(game_overrides))
        held_out = held_out_starts(game, starts, 0, stream)
        episodes = play_batch(game, held_out, DISCOUNT, controller=CONTROLLERS["go_to_target"])
        pref = Preference("full state", math.nan, math.nan)
        out[game_name] = method_rows("go_to_target", 0, [pref], episodes, [(0, 0, 0.0)])
    return out


def summary_of(rows: list[Row], seeds: int) -> Summary:
    """The harness's summary of one measurement game's rows (intervals, trends, fronts)."""
    return summarise(Comparison(Settings(methods=("mofql",), seeds=seeds), rows, np.empty(0), 0.0))


def table(summary: Summary, rows: list[Row], variants: list[str]) -> list[str]:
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


def curves_figure(
    summaries: dict[str, Summary],
    variants: list[str],
    at: list[int],
    seeds: int,
    starts: int,
    path: Path,
) -> None:
    """Learning curves: per measurement game (a row of panels), the target-only target rate
    and the obstacle-only collision rate (pooled over seeds, 95% Wilson band) and the
    return-front hypervolume (mean over seeds, 95% bootstrap band) against training episodes,
    the go-to-target controller dashed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = [
        ("target only: target", "target-only preference:\nreaches the target (%)"),
        ("obstacle only: collision", "obstacle-only preference:\ncollides (%)"),
        ("hypervolume", "return-front hypervolume (m³)"),
    ]
    fig, axes = plt.subplots(len(summaries), 3, figsize=(13, 3.6 * len(summaries)), squeeze=False)
    for g, (game_name, summary) in enumerate(summaries.items()):
        controller = summary.headline["go_to_target"]
        for c, (key, ylabel) in enumerate(panels):
            ax = axes[g][c]
            for v, name in enumerate(variants):
                labels = [f"{name} @{n}" for n in at]
                if key == "hypervolume":
                    cells = [summary.front_intervals[label]["hypervolume"] for label in labels]
                    scale = 1.0
                else:
                    cells = [summary.headline[label][key] for label in labels]
                    scale = 100.0
                mean = [scale * cell.mean for cell in cells]
                ax.plot(at, mean, marker="o", color=f"C{v}", label=name)
                ax.fill_between(
                    at,
                    [scale * cell.low for cell in cells],
                    [scale * cell.high for cell in cells],
                    color=f"C{v}",
                    alpha=0.15,
                )
            if key != "hypervolume":
                base = controller["all: target" if "target" in key else "all: collision"]
                ax.axhline(
                    100 * base.mean, color="k", ls="--", lw=1, label="go_to_target (full state)"
                )
            ax.set_xscale("log")
            ax.set_xticks(at, [f"{n:,}" for n in at])
            ax.minorticks_off()
            ax.set_xlabel("training episodes")
            ax.set_ylabel(ylabel)
            ax.set_title(f"measured where {game_name}", fontsize=10)
            ax.grid(alpha=0.3)
    handles, names = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, names, loc="lower center", ncol=min(4, len(names)), frameon=False)
    fig.suptitle(
        f"MO-FQL learning curves: {seeds} seeds, {starts} held-out starts, greedy; rates pooled "
        "over seeds (95% Wilson band), hypervolume mean over seeds (95% bootstrap band)",
        fontsize=10,
    )
    fig.tight_layout(rect=(0, 0.08, 1, 0.96))
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _short(text: str) -> str:
    return {"the paper's direction": "paper's way", "against the paper": "against"}.get(
        text, "none"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--variants", nargs="*", default=list(VARIANTS), metavar="NAME")
    parser.add_argument(
        "--variant",
        action="append",
        default=[],
        metavar="NAME=JSON",
        help="another variant: a name and its settings, e.g. all='{\"decision_interval\": 5}'",
    )
    parser.add_argument(
        "--episodes",
        type=int,
        nargs="+",
        default=[3000],
        help="training episodes; several: one run to the largest, measured after each "
        "(a learning curve, drawn into OUT/STEM.png)",
    )
    parser.add_argument("--stem", default="ablation", help="the output files' name")
    parser.add_argument(
        "--base",
        choices=("paper", "defaults"),
        default="paper",
        help="what a variant's settings change: paper, the paper preset with alpha 0.2 (the "
        "project's defaults before this study; the tables of docs/quality/ablation.md), or "
        "defaults, today's project defaults",
    )
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--starts", type=int, default=200)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", default="docs/quality")
    parser.add_argument(
        "--stream",
        choices=tuple(START_STREAMS),
        default="selection",
        help="the held-out starts: selection (an ablation chooses: the default) or test "
        "(only with --final)",
    )
    parser.add_argument(
        "--final", action="store_true", help="a final report, which may read the test stream"
    )
    args = parser.parse_args()
    try:
        check_stream(args.stream, args.final)
    except ValueError as error:
        sys.exit(f"ablation: {error}")
    variants = {name: VARIANTS[name] for name in args.variants if name in VARIANTS}
    unknown = [name for name in args.variants if name not in VARIANTS]
    if unknown:
        sys.exit(f"ablation: unknown variant(s) {', '.join(unknown)}; known: {', '.join(VARIANTS)}")
    for item in args.variant:
        name, _, text = item.partition("=")
        if name.startswith("paper "):  # the report reads these as the paper preset's sweeps
            sys.exit(f"ablation: a variant's name may not begin with 'paper ', got {name!r}")
        variants[name] = json.loads(text)
    began = time.perf_counter()
    rows: dict[str, list[Row]] = _controller_rows(args.starts, args.stream)
    at = sorted(set(args.episodes))
    labels = (
        [name for name in variants]
        if len(at) == 1
        else [f"{name} @{n}" for name in variants for n in at]
    )
    tasks = [(name, o, seed) for name, o in variants.items() for seed in range(args.seeds)]
    with ProcessPoolExecutor(args.workers, mp_context=get_context("spawn")) as pool:
        futures = {
            pool.submit(_train, name, o, args.base, seed, at, args.starts, args.stream): (
                name,
                seed,
            )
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
        f"{args.workers} processes). MO-FQL with the variant's settings on "
        + (
            "the paper preset with alpha 0.2 (the project's defaults before this study)"
            if args.base == "paper"
            else "the project's defaults"
        )
        + f", {', '.join(map(str, at))} training episodes, seeds 0..{args.seeds - 1}; "
        f"every policy "
        f"measured at the 28 preferences from {args.starts} held-out starts of the "
        f"{args.stream} stream, greedy, in each "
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
    summaries = {game: summary_of(game_rows, args.seeds) for game, game_rows in rows.items()}
    for game_name, game_rows in rows.items():
        lines += [f"## Measured where {game_name}", ""]
        lines += table(summaries[game_name], game_rows, labels)
        lines.append("")
    if len(at) > 1:
        figure = out / f"{args.stem}.png"
        curves_figure(summaries, list(variants), at, args.seeds, args.starts, figure)
        lines += [f"![learning curves]({args.stem}.png)", ""]
    (out / f"{args.stem}.md").write_text("\n".join(lines))
    (out / f"{args.stem}.csv").write_text(
        "game,"
        + csv_text(rows["edge ends"]).splitlines()[0]
        + "\n"
        + "".join(
            f"{g}," + line + "\n"
            for g, game_rows in rows.items()
            for line in csv_text(game_rows).splitlines()[1:]
        )
    )
    print(f"wrote {out / args.stem}.md")


if __name__ == "__main__":
    main()
