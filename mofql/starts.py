"""Where episodes start, and the randomness of each training episode.

Every training episode draws from its own generator, seeded by `(seed, episode)`: its start
and the uniform numbers that sample the fired rules' actions. So a run resumed at any
episode continues exactly as an uninterrupted one, with no generator state to save.
"""

from __future__ import annotations

import numpy as np

from mofql.agent import grid_params
from mofql.config import TrainConfig
from mofql.fuzzy import _fire
from mofql.game import _observation, random_start


def _start(config: TrainConfig, rng: np.random.Generator) -> np.ndarray:
    return random_start(
        rng,
        config.game_params(),
        config.start_evader_x,
        (config.start_evader_y_min, config.start_evader_y_max),
        config.start_min_distance,
    )


def training_episode(config: TrainConfig, episode: int, max_fired: int):
    """`(start state, uniforms[max_steps, max_fired])` of training episode `episode`."""
    rng = np.random.default_rng([config.seed, episode])
    start = _start(config, rng)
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
    return np.array([_start(config, rng) for _ in range(config.eval_starts)])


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
        _observation(start, game, grid.inputs, x)
        counts[s] = _fire(x, grid.lows, grid.highs, grid.n_sets, grid.kind, rules[s], strengths[s])
    return rules, strengths, counts
