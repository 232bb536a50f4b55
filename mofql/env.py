"""The pursuit-evasion game as a Gymnasium environment with a vector reward.

`PursuitEvasionEnv` (registered as `mofql/PursuitEvasion-v0`) follows the Gymnasium API the
way MO-Gymnasium environments do: `step` returns the 3-vector reward
`[r_EP, r_ET, r_EO]`, and `reward_space` bounds it. The observation is the fuzzy input of
`config.inputs` (`config.input_names`: by default the paper's `[d_ET, d_EP, d_EO, b_E]`; with
`bearings`, `[d_ET, d_EP, d_EO, beta_T, beta_P]`), computed by the kernel training and the
policies use; the action is the evader's steering angle. `info` carries the
three distances, the game state and `outcome` (`None` while the game goes on, else one of
target, captured, collision, out_of_bounds, timeout; timeout is a truncation).

With `config.decision_interval = k` one `step` is one decision: the steering is held for k
physics steps of `dt`, the reward is the sum of their rewards, and the step stops early at
the physics step where an outcome occurs (`info["physics_steps"]` says how many it ran;
`info["steps"]` and the time limit `max_steps` count physics steps). With
`config.arena_edge = "wall"` the evader is held inside the arena and out_of_bounds never
happens.

`render_mode="rgb_array"` makes `render()` return a picture of the game so far (an
`(480, 480, 3)` uint8 array): the arena as the rollout figures draw it, both players' paths
from the start through every physics step, a dot where each is now, and in the title the
time played and, at the end, the outcome (`mofql.plots.ArenaFrames`; it needs the `plot`
extra, matplotlib). `metadata["render_fps"]` is the decision rate in game time,
`1 / (dt * decision_interval)` steps a second (2 by default), so that a video of a frame
per step (Gymnasium's `RecordVideo`) plays at the game's own pace. There is no "human" mode
of the env's own: `gymnasium.make("mofql/PursuitEvasion-v0", render_mode="human")` shows
the rgb_array frames in a window through Gymnasium's `HumanRendering` wrapper (it needs
pygame), where a matplotlib window would need an interactive backend, which `mofql.plots`
(Agg: files only) does not choose, and would be a second way of showing the same drawing.

The registrations' `max_episode_steps` is the default config's `max_decisions` (80:
`max_steps` 400 at 5 physics steps a decision), so that `gymnasium.make`'s `TimeLimit` ends
an episode at the very step the env's own timeout does: truncated, `info["outcome"]`
timeout, once (an outcome at that same step is terminated, and the `TimeLimit` marks it
truncated too, as it does any env's). A config with a longer time limit needs its own:
`gymnasium.make(id, config=config, max_episode_steps=config.max_decisions)`; without it the
`TimeLimit` cuts its episodes at 80 decisions, with `info["outcome"]` None. The env cannot
tell: `gymnasium.make` wraps it after making it.

`DiscreteSteering` (registered, around the same environment, as
`mofql/PursuitEvasionDiscrete-v0`) turns the action into an index into `config.actions`: the
form discrete-action multi-objective agents (MORL-Baselines' Envelope Q-learning, GPI-LS)
take, with the same steering choices the MO-FQL agent has.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

from mofql.config import TrainConfig
from mofql.fuzzy import INPUT_SETS, input_kind
from mofql.game import (
    OUTCOMES,
    PURSUERS,
    RUNNING,
    TIMEOUT,
    GameParams,
    distances,
    game_state,
    max_step_reward,
    observe,
    outcome_of,
    reward_of,
    steer_pursuer,
    step_players,
)
from mofql.plots import ArenaFrames
from mofql.scenarios import training_start

PursuerStrategy = Callable[[np.ndarray, GameParams], float]
RENDER_MODES = ("rgb_array",)


def decisions_per_second(config: TrainConfig) -> float:
    """Steps of the env (decisions) in a second of game time."""
    return 1.0 / (config.dt * config.decision_interval)


class PursuitEvasionEnv(gym.Env):
    """The game of docs/algorithm.md, "The game". Every constant comes from `config` (a
    `TrainConfig`, default its defaults). `pursuer` is a strategy name (`pure_pursuit`,
    `straight`) or a callable `(state, params) -> steering` deciding the pursuer's steering
    each step. `render_mode` is None or "rgb_array" (the module's docstring)."""

    # what gymnasium.make reads, at the default config's fps; an env's own has its config's
    metadata = {  # noqa: RUF012
        "render_modes": list(RENDER_MODES),
        "render_fps": decisions_per_second(TrainConfig()),
    }

    def __init__(
        self,
        config: TrainConfig | None = None,
        pursuer: str | PursuerStrategy | None = None,
        render_mode: str | None = None,
    ) -> None:
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(
                f"render_mode must be one of {', '.join(RENDER_MODES)} or None, got "
                f"{render_mode!r} (a window: gymnasium.wrappers.HumanRendering around an "
                "rgb_array env)"
            )
        self.config = config or TrainConfig()
        self._custom_pursuer: PursuerStrategy | None = None
        params = self.config.game_params()
        if callable(pursuer):
            self._custom_pursuer = pursuer
        elif pursuer is not None:
            if pursuer not in PURSUERS:
                raise ValueError(f"pursuer must be one of {', '.join(PURSUERS)} or a callable")
            params = params._replace(pursuer=PURSUERS[pursuer])
        self.params = params
        c = self.config
        self.action_space = gym.spaces.Box(
            low=-c.max_steering, high=c.max_steering, shape=(1,), dtype=np.float64
        )
        self.inputs = INPUT_SETS[c.inputs]
        self._n_inputs = len(c.input_names)
        low, high = observation_bounds(c)
        self.observation_space = gym.spaces.Box(low=low, high=high, dtype=np.float64)
        self.decision_interval = self.config.decision_interval
        # a step sums up to decision_interval physics steps' rewards
        rmax = self.decision_interval * max_step_reward(params)
        bonus = params.terminal_bonus
        self.reward_space = gym.spaces.Box(
            low=-rmax + np.minimum(bonus.min(axis=0), 0.0),
            high=rmax + np.maximum(bonus.max(axis=0), 0.0),
            dtype=np.float64,
        )
        self.reward_dim = 3
        self.state = np.zeros(6)
        self.steps = 0
        self._next = np.empty(6)
        self.metadata = {**self.metadata, "render_fps": decisions_per_second(c)}
        self.render_mode = render_mode
        # what a frame draws: every physics step's state since the start, and how it ended
        self._frames: ArenaFrames | None = ArenaFrames(c) if render_mode is not None else None
        self._trajectory: list[np.ndarray] = []
        self._outcome: str | None = None

    def _info(self, outcome: int, physics_steps: int = 0) -> dict[str, Any]:
        d_et, d_ep, d_eo = distances(self.state, self.params)
        return {
            "d_ET": d_et,
            "d_EP": d_ep,
            "d_EO": d_eo,
            "state": self.state.copy(),
            "steps": self.steps,
            "physics_steps": physics_steps,
            "outcome": None if outcome == RUNNING else OUTCOMES[outcome],
        }

    def _observe(self) -> np.ndarray:
        x = np.empty(self._n_inputs)
        observe(self.state, self.params, self.inputs, x)
        return x

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """A seeded random start (docs/algorithm.md, "The game": starts), or
        `options["state"]`: a game state of 6 numbers, or
        `{"evader": (x, y, heading), "pursuer": (x, y[, heading])}`."""
        super().reset(seed=seed)
        state = (options or {}).get("state")
        if state is None:
            self.state = training_start(self.config, self.np_random)
        elif isinstance(state, dict):
            self.state = game_state(state["evader"], state["pursuer"])
        else:
            self.state = np.array(state, dtype=np.float64)
            if self.state.shape != (6,) or not np.all(np.isfinite(self.state)):
                raise ValueError(
                    "options['state'] must be 6 finite numbers (evader x y heading, pursuer "
                    "x y heading) or {'evader': (x, y, heading), 'pursuer': (x, y[, heading])}"
                )
        self.steps = 0
        self._trajectory = [self.state.copy()]
        self._outcome = None
        return self._observe(), self._info(RUNNING)

    def step(self, action):
        """One decision: the steering `action` held for `decision_interval` physics steps
        (the pursuer steering anew at each), or fewer when an outcome ends the episode at
        one of them. The reward is the sum of those steps' vector rewards (the terminal
        bonus included when the episode ends); `info["physics_steps"]` is how many ran."""
        steering = float(np.asarray(action, dtype=np.float64).reshape(-1)[0])
        if not math.isfinite(steering):
            raise ValueError(f"the steering action must be finite, got {steering!r}")
        reward = np.empty(3)
        step_reward = np.empty(3)
        outcome = RUNNING
        done = 0
        while done < self.decision_interval:
            if self._custom_pursuer is not None:
                pursuer_steering = float(self._custom_pursuer(self.state.copy(), self.params))
            else:
                pursuer_steering = steer_pursuer(self.state, self.params)
            step_players(self.state, steering, pursuer_steering, self.params, self._next)
            self.steps += 1
            outcome = outcome_of(self._next, self.steps, self.params)
            reward_of(self.state, self._next, outcome, self.params, step_reward)
            if done == 0:
                reward[:] = step_reward
            else:
                reward += step_reward
            done += 1
            self.state, self._next = self._next, self.state
            if self._frames is not None:
                self._trajectory.append(self.state.copy())
            if outcome != RUNNING:
                break
        self._outcome = None if outcome == RUNNING else OUTCOMES[outcome]
        terminated = outcome not in (RUNNING, TIMEOUT)
        truncated = outcome == TIMEOUT
        return self._observe(), reward, terminated, truncated, self._info(outcome, done)

    def render(self) -> np.ndarray | None:
        """The game so far as an RGB array (`render_mode="rgb_array"`); without a render
        mode, None and Gymnasium's warning, as its own environments do."""
        if self._frames is None:
            gym.logger.warn(
                "render() was called on an env made without a render_mode; "
                "make it with render_mode='rgb_array'"
            )
            return None
        return self._frames.frame(np.array(self._trajectory), self._outcome)

    def close(self) -> None:
        """Let the frames' figure go."""
        if self._frames is not None:
            self._frames.close()


def observation_bounds(config: TrainConfig) -> tuple[np.ndarray, np.ndarray]:
    """`(low, high)` of each fuzzy input of `config.inputs` in the arena: the distances in
    `[0, diagonal]` (`d_EO` from `-obstacle_radius`, inside the obstacle), the heading and
    the bearings in `[-pi, pi]`."""
    diagonal = math.hypot(config.arena_width, config.arena_height)
    low, high = [], []
    for name in config.input_names:
        if input_kind(name) == "distance":
            low.append(-config.obstacle_radius if name == "d_EO" else 0.0)
            high.append(diagonal)
        else:
            low.append(-math.pi)
            high.append(math.pi)
    return np.array(low), np.array(high)


class DiscreteSteering(gym.ActionWrapper, gym.utils.RecordConstructorArgs):
    """A `PursuitEvasionEnv` whose action is an index `k` into the steering angles
    `actions`: `n_actions` (default the env's `config.n_actions`) evenly spaced in
    `[-max_steering, max_steering]`, so by default `actions` is `config.actions`. The vector
    reward passes through unchanged; `reward_space` and `reward_dim` are kept on the wrapper
    because MO-Gymnasium agents read them from the outermost env."""

    def __init__(self, env: gym.Env, n_actions: int | None = None) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, n_actions=n_actions)
        super().__init__(env)
        config: TrainConfig = env.get_wrapper_attr("config")
        if n_actions is None:
            self.actions = config.actions
        elif isinstance(n_actions, bool) or not isinstance(n_actions, int | np.integer):
            raise ValueError(f"n_actions must be an integer, got {n_actions!r}")
        elif n_actions < 2:
            # one action would be a single full turn, not a choice of steering
            raise ValueError(f"n_actions must be at least 2, got {n_actions!r}")
        else:
            self.actions = np.linspace(-config.max_steering, config.max_steering, int(n_actions))
        self.action_space = gym.spaces.Discrete(len(self.actions))
        self.reward_space = env.get_wrapper_attr("reward_space")
        self.reward_dim = env.get_wrapper_attr("reward_dim")

    def action(self, action) -> np.ndarray:
        # bool is an int to Discrete.contains, but True as "action 1" is surely a mistake
        if isinstance(action, bool | np.bool_) or not self.action_space.contains(action):
            raise ValueError(
                f"the action must be an integer in [0, {len(self.actions)}), got {action!r}"
            )
        return np.array([self.actions[int(action)]])


def discrete_pursuit_evasion(
    config: TrainConfig | None = None,
    pursuer: str | PursuerStrategy | None = None,
    n_actions: int | None = None,
    render_mode: str | None = None,
) -> DiscreteSteering:
    """The entry point of `mofql/PursuitEvasionDiscrete-v0`: `PursuitEvasionEnv(config,
    pursuer, render_mode)` wrapped in `DiscreteSteering(n_actions)`."""
    return DiscreteSteering(PursuitEvasionEnv(config, pursuer, render_mode), n_actions)
