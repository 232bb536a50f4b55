"""Where episodes start, and the randomness of each training episode.

Every training episode draws from its own generator, seeded by `(seed, episode)`: its start
and the uniform numbers that sample the fired rules' actions. So a run resumed at any
episode continues exactly as an uninterrupted one, with no generator state to save.
"""

from __future__ import annotations

import numpy as np

from mofql.agent import grid_params
from mofql.config import TrainConfig
from mofql.fuzzy import fire_rules
from mofql.game import GameParams, observe
from mofql.scenarios import SCENARIOS, training_start


def training_episode(config: TrainConfig, episode: int, max_fired: int, draw_start=None):
    """`(start state, uniforms[max_steps, max_fired])` of training episode `episode`; the
    start from `draw_start(config, rng)` (a scenario's starts), by default the config's."""
    rng = np.random.default_rng([config.seed, episode])
    start = (draw_start or training_start)(config, rng)
    return start, rng.random((config.max_steps, max_fired))


def episode_preference(config: TrainConfig, episode: int) -> np.ndarray:
    """The preference direction that training episode `episode` explores toward under
    epsilon exploration: uniform on the positive octant of the unit sphere, from a generator
    of its own (so the starts and uniforms of every other exploration stay as they were)."""
    rng = np.random.default_rng([config.seed, episode, 1])
    direction = np.abs(rng.standard_normal(3))
    return direction / np.linalg.norm(direction)


def evaluation_starts(config: TrainConfig) -> np.ndarray:
    """The fixed, seeded evaluation starts, `(eval_starts, 6)` game states."""
    rng = np.random.default_rng([config.eval_seed])
    return np.array([training_start(config, rng) for _ in range(config.eval_starts)])


def evaluation_firing(config: TrainConfig):
    """The fired rules and strengths of every evaluation start, padded into arrays."""
    grid = grid_params(config)
    starts = evaluation_starts(config)
    rules = np.zeros((len(starts), grid.max_fired), dtype=np.int64)
    strengths = np.zeros((len(starts), grid.max_fired))
    counts = np.zeros(len(starts), dtype=np.int64)
    game = config.game_params()
    x = np.empty(grid.lows.shape[0])
    for s, start in enumerate(starts):
        observe(start, game, grid.inputs, x)
        counts[s] = fire_rules(
            x, grid.lows, grid.highs, grid.n_sets, grid.kind, rules[s], strengths[s]
        )
    return rules, strengths, counts


class TrainingGames:
    """The game and start of every training episode of `config` (its `train_scenarios`).

    Without scenarios, every episode is the config's own game from its own starts
    (`mofql.starts.training_episode`). With them, episode `e` plays the scenario drawn
    uniformly from a generator of its own, seeded `(seed, e, 2)` (so the starts' and
    uniforms' generator stays the one `training_episode` seeds), from that scenario's
    starts: the config with the scenario's pursuer strategy and speed."""

    def __init__(self, config: TrainConfig) -> None:
        self.config = config
        self.scenarios = tuple(SCENARIOS[name] for name in config.train_scenarios)
        self.games = tuple(s.apply(config).game_params() for s in self.scenarios)
        self.game = config.game_params()

    def scenario_of(self, episode: int) -> int:
        """The index in `scenarios` of the scenario episode `episode` plays (mixtures only)."""
        rng = np.random.default_rng([self.config.seed, episode, 2])
        return int(rng.integers(len(self.scenarios)))

    def episode(self, episode: int, max_fired: int) -> tuple[GameParams, np.ndarray, np.ndarray]:
        """`(game, start state, uniforms[max_steps, max_fired])` of training episode
        `episode`."""
        if not self.scenarios:
            start, uniforms = training_episode(self.config, episode, max_fired)
            return self.game, start, uniforms
        pick = self.scenario_of(episode)
        start, uniforms = training_episode(
            self.config, episode, max_fired, self.scenarios[pick].draw_start
        )
        return self.games[pick], start, uniforms
