"""Tune the gains of the `evade_to_target` controller (`mofql.controllers`) on the
`selection` start stream only (the `test` stream is for the final report, never for
choosing).

    .venv/bin/python experiments/tune_controller.py                # random search + refinement
    .venv/bin/python experiments/tune_controller.py --settings 16 --refine 0 --starts 100

Each setting of the gains (`Gains`: the number of candidate headings, the lookahead's hold
and continuation, the score's weights and caps) plays the controller from `--starts`
selection starts (`held_out_starts(..., stream="selection", scenario=...)`) of each game of
`--scenarios`: by default every scenario of `mofql.scenarios.SCENARIOS` applied to the
default game `measurement_config(TrainConfig())` (`standard` is that game itself; the others
change its pursuer, its speed or the starts, `straight` and `close_starts` among them). Its
score is the mean target rate over those games (ties: the lower mean
capture rate). The settings are: the module's present constants, `--settings` random draws
from `GRID` (seeded by `--seed`), then `--refine` passes of one-gain-at-a-time changes
around the best so far. Settings whose controller call could cost more than
`MAX_STEPS_PER_CALL` physics steps are skipped. Prints a table of every setting, best first,
with go_to_target's row for reference, then replays the module's constants through
`mofql.rollouts.play_batch` (the kernel every evaluation uses) to check they score as their
row says. The constants chosen are copied into `mofql/controllers.py` by hand.
"""

from __future__ import annotations

import argparse
import sys
import time
from typing import NamedTuple

import numpy as np
from numba import njit, prange

from mofql import controllers
from mofql.config import TrainConfig
from mofql.controllers import CONTROLLERS, evade_direction, steer_toward
from mofql.evaluation import DISCOUNT, held_out_starts, measurement_config
from mofql.game import (
    CAPTURED,
    COLLISION,
    OUTCOMES,
    RUNNING,
    TARGET,
    GameParams,
    outcome_of,
    steer_pursuer,
    step_players,
)
from mofql.rollouts import play_batch
from mofql.scenarios import SCENARIOS

DEFAULT_SCENARIOS = tuple(SCENARIOS)
MAX_STEPS_PER_CALL = 3000  # physics steps of lookahead per controller call, at most


class Gains(NamedTuple):
    headings: int
    lookahead: float
    continuation: float
    w_progress: float
    w_pursuer: float
    pursuer_cap: float
    w_obstacle: float
    obstacle_cap: float

    def steps_per_call(self, dt: float) -> int:
        """The most physics steps one controller call simulates."""
        hold = max(1, round(self.lookahead / dt))
        return self.headings * (hold + max(0, round(self.continuation / dt)))


# the values each gain is drawn from
GRID: dict[str, tuple[float, ...]] = {
    "headings": (8, 12, 16, 24),
    "lookahead": (0.5, 1.0, 1.5, 2.0, 3.0, 4.0),
    "continuation": (0.0, 1.0, 2.0, 4.0, 6.0, 8.0, 10.0),
    "w_progress": (0.5, 1.0, 2.0),
    "w_pursuer": (0.0, 0.5, 1.0, 2.0),
    "pursuer_cap": (1.5, 3.0, 5.0),
    "w_obstacle": (0.0, 0.25, 0.5, 1.0),
    "obstacle_cap": (0.5, 1.0, 2.0),
}


def module_gains() -> Gains:
    """The gains `mofql.controllers` compiles in now."""
    return Gains(
        controllers.HEADINGS,
        controllers.LOOKAHEAD,
        controllers.CONTINUATION,
        controllers.W_PROGRESS,
        controllers.W_PURSUER,
        controllers.PURSUER_CAP,
        controllers.W_OBSTACLE,
        controllers.OBSTACLE_CAP,
    )


@njit(cache=True, parallel=True)
def _play_gains(starts, game: GameParams, gains, outcomes, steps) -> None:
    """Episodes of evade_to_target with `gains` (a `Gains` as a tuple) from every start, as
    `mofql.rollouts.play_greedy` plays a controller: it steers anew at every physics step."""
    for s in prange(starts.shape[0]):
        state = starts[s].copy()
        next_state = np.empty(6)
        n = 0
        outcome = RUNNING
        while outcome == RUNNING:
            direction = evade_direction(state, game, gains)
            steering = steer_toward(direction, state, game)
            step_players(state, steering, steer_pursuer(state, game), game, next_state)
            n += 1
            outcome = outcome_of(next_state, n, game)
            state, next_state = next_state, state
        outcomes[s] = outcome
        steps[s] = n


class Game(NamedTuple):
    name: str
    config: TrainConfig
    starts: np.ndarray


def games(names, n_starts: int) -> list[Game]:
    """Each scenario applied to the default measurement game, with its selection starts."""
    base = measurement_config(TrainConfig())
    out = []
    for name in names:
        scenario = SCENARIOS[name]
        config = scenario.apply(base)
        starts = held_out_starts(config, n_starts, stream="selection", scenario=scenario)
        out.append(Game(name, config, starts))
    return out


class Measured(NamedTuple):
    gains: Gains | None  # None: go_to_target
    rates: dict[str, np.ndarray]  # per game: the rate of each outcome code
    ms_per_episode: float
    steps_per_episode: float

    @property
    def score(self) -> float:
        return float(np.mean([r[TARGET] for r in self.rates.values()]))

    def mean(self, outcome: int) -> float:
        return float(np.mean([r[outcome] for r in self.rates.values()]))


def _rates(outcomes) -> np.ndarray:
    return np.bincount(outcomes, minlength=len(OUTCOMES)) / len(outcomes)


def measure(gains: Gains, played: list[Game]) -> Measured:
    rates, seconds, steps = {}, 0.0, 0
    for game in played:
        outcomes = np.zeros(len(game.starts), dtype=np.int64)
        n = np.zeros(len(game.starts), dtype=np.int64)
        began = time.perf_counter()
        _play_gains(game.starts, game.config.game_params(), tuple(gains), outcomes, n)
        seconds += time.perf_counter() - began
        steps += int(n.sum())
        rates[game.name] = _rates(outcomes)
    episodes = sum(len(g.starts) for g in played)
    return Measured(gains, rates, 1000 * seconds / episodes, steps / episodes)


def measure_go_to_target(played: list[Game]) -> Measured:
    rates, seconds, steps = {}, 0.0, 0
    for game in played:
        began = time.perf_counter()
        episodes = play_batch(
            game.config, game.starts, DISCOUNT, controller=CONTROLLERS["go_to_target"]
        )
        seconds += time.perf_counter() - began
        steps += int(episodes.steps.sum())
        rates[game.name] = _rates(episodes.outcomes[0])
    n = sum(len(g.starts) for g in played)
    return Measured(None, rates, 1000 * seconds / n, steps / n)


def random_gains(rng: np.random.Generator, dt: float) -> Gains:
    while True:
        gains = Gains(*(v[rng.integers(len(v))] for v in GRID.values()))
        if gains.steps_per_call(dt) <= MAX_STEPS_PER_CALL:
            return gains


def neighbours(gains: Gains, dt: float) -> list[Gains]:
    """Every setting that changes one gain of `gains` to the next value of `GRID` up or
    down, within the cost limit."""
    out = []
    for k, values in enumerate(GRID.values()):
        present = gains[k]
        ordered = sorted(values)
        if present in ordered:
            i = ordered.index(present)
            candidates = ordered[max(0, i - 1) : i] + ordered[i + 1 : i + 2]
        else:  # off the grid: the nearest values on each side
            candidates = [max([v for v in ordered if v < present], default=present)]
            candidates += [min([v for v in ordered if v > present], default=present)]
        for value in candidates:
            if value != present:
                changed = gains._replace(**{Gains._fields[k]: value})
                if changed.steps_per_call(dt) <= MAX_STEPS_PER_CALL:
                    out.append(changed)
    return out


def _ranked(rows: list[Measured], dt: float) -> list[Measured]:
    """Best first: the higher mean target rate, then the lower mean capture rate, then the
    cheaper controller call."""
    return sorted(rows, key=lambda m: (-m.score, m.mean(CAPTURED), _cost(m, dt)))


def _cost(m: Measured, dt: float) -> int:
    return 1 if m.gains is None else m.gains.steps_per_call(dt)


def table(rows: list[Measured], names, dt: float) -> str:
    heads = [*Gains._fields, *(f"{n} target" for n in names)]
    heads += ["mean target", "mean captured", "mean collision", "steps/call", "ms/episode"]
    lines = ["| " + " | ".join(heads) + " |", "|" + "---|" * len(heads)]
    for m in rows:
        if m.gains is None:
            cells = ["go_to_target", *([""] * (len(Gains._fields) - 1))]
            cost = "1"
        else:
            cells = [f"{v:g}" for v in m.gains]
            cost = str(m.gains.steps_per_call(dt))
        cells += [f"{m.rates[n][TARGET]:.3f}" for n in names]
        cells += [f"{m.score:.3f}", f"{m.mean(CAPTURED):.3f}", f"{m.mean(COLLISION):.3f}"]
        cells += [cost, f"{m.ms_per_episode:.2f}"]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--settings", type=int, default=48, help="random settings to draw")
    parser.add_argument("--refine", type=int, default=2, help="passes of one-gain changes")
    parser.add_argument("--starts", type=int, default=200, help="selection starts per game")
    parser.add_argument("--seed", type=int, default=0, help="seed of the random draws")
    parser.add_argument("--scenarios", nargs="+", default=list(DEFAULT_SCENARIOS))
    parser.add_argument("--top", type=int, default=20, help="rows of the table (0: all)")
    args = parser.parse_args(argv)
    unknown = [n for n in args.scenarios if n not in SCENARIOS]
    if unknown:
        parser.error(f"unknown scenario(s) {', '.join(unknown)}; choose from {list(SCENARIOS)}")
    played = games(args.scenarios, args.starts)
    dt = played[0].config.dt
    rng = np.random.default_rng(args.seed)
    # compile both kernels before anything is timed
    warm = [Game(g.name, g.config, g.starts[:1]) for g in played]
    measure(module_gains(), warm)
    measure_go_to_target(warm)
    began = time.perf_counter()
    seen: dict[Gains, Measured] = {}

    def run(gains: Gains) -> None:
        if gains not in seen:
            seen[gains] = measure(gains, played)

    run(module_gains())
    for _ in range(args.settings):
        run(random_gains(rng, dt))
    for _ in range(args.refine):
        best = _ranked(list(seen.values()), dt)[0].gains
        assert best is not None
        for gains in neighbours(best, dt):
            run(gains)
    ranked = _ranked(list(seen.values()), dt)
    shown = ranked[: args.top] if args.top else ranked
    print(
        f"{len(seen)} settings, {args.starts} selection starts of each of "
        f"{', '.join(args.scenarios)}; {time.perf_counter() - began:.0f} s\n"
    )
    print(table([*shown, measure_go_to_target(played)], args.scenarios, dt))

    # the module's constants through the kernel every evaluation uses
    present = module_gains()
    row = seen[present]
    print(f"\nthe module's constants {tuple(present)}:")
    agree = True
    for game in played:
        episodes = play_batch(
            game.config, game.starts, DISCOUNT, controller=CONTROLLERS["evade_to_target"]
        )
        rates = _rates(episodes.outcomes[0])
        agree &= bool(np.allclose(rates, row.rates[game.name]))
        print(
            f"  {game.name}: "
            + ", ".join(f"{OUTCOMES[k]} {rates[k]:.3f}" for k in range(1, len(OUTCOMES)))
            + f"; {episodes.steps.mean():.0f} steps per episode"
        )
    print("  play_batch agrees with the tuning kernel" if agree else "  MISMATCH with play_batch")
    rank = ranked.index(row) + 1
    print(f"  rank {rank} of {len(ranked)}, score {row.score:.3f}")
    return 0 if agree else 1


if __name__ == "__main__":
    sys.exit(main())
