"""MORL-Baselines' Envelope Q-learning as a comparison method: a deep multi-objective agent on
the same game, actions, starts and budget as MO-FQL.

`train_and_play(config, prefs, starts, discount, total_steps, seed)` trains one Envelope
Q-learning agent (Yang, Sun and Narasimhan 2019; `morl_baselines.multi_policy.envelope`) for
exactly `total_steps` environment steps on `DiscreteSteering(PursuitEvasionEnv(config))`:
the discrete steering choices `config.actions` MO-FQL has, the game's 3-vector reward
`[evade, target, obstacle]` (terminal bonuses of `config` included), seeded random starts. One
network conditioned on the weight vector serves every preference, as one MO-FQL run does.
Then, for each preference `(theta, phi)`, the weight vector is its ray direction normalised
to sum 1 (`mofql.benchmark.scalarised.preference_weights`), and the agent plays its greedy
action `argmax_a w . Q(x, w, a)` from every start to the episode's end. It returns the
`Episodes` (as `mofql.rollouts.play_batch` measures them) and the training wall seconds.

The agent sees the env's fuzzy inputs (`config.inputs`: by default the 4 of the paper,
`[d_ET, d_EP, d_EO, b_E]`), each mapped linearly from the env's `observation_space` bounds
onto [-1, 1] (`_UnitObservations`): the raw distances reach 14 m beside angles within pi,
and MORL-Baselines feeds observations to its MLP as they come, so without this the distances
would dominate the first layer by their scale alone.
The rewards are left as they are: per step they are at most `(v_E + v_P) dt = 0.21`.

Envelope's hyper-parameters (`envelope_settings`), chosen for 50,000-200,000 steps on two CPU
cores, after MORL-Baselines' own Envelope example scaled to the budget:

- network `[256, 256]` (two hidden layers: about a third of the arithmetic per forward pass
  of the example's four, for a game of 4 inputs; 55,000 steps then took about 9 minutes on
  one CPU thread of a loaded 2-core machine, 10 ms a step), Adam, learning rate
  3e-4, gradient norm clipped at 1, one gradient update per step, batch 64, replay buffer of
  every step of the run, prioritised replay (alpha 0.6);
- `gamma = config.gamma` (0.9 by default): the discount MO-FQL learns with, so both
  methods optimise the same objective (the harness measures both at its own discount);
- epsilon-greedy from 1.0 to 0.05 linearly over the first half of the run, random actions for
  the first 1,000 steps (one tenth of a run shorter than 10,000) to seed the buffer;
- hard target-network update every 500 steps;
- envelope target with 4 sampled weights per update; homotopy lambda from 0 to 1 over the
  first fifth of the run (the paper's move from the vector loss to the scalarised one);
- a new training weight drawn from |N(0, I)| normalised to sum 1 each episode
  (MORL-Baselines' default, as the paper).

Training is seeded by `seed`: the env's starts (`reset(seed=seed)`), its action space's
random actions, the agent's generator (weights, epsilon), torch's initialisation and numpy's
global generator, which MORL-Baselines' replay buffers sample with. Torch's and numpy's
global states are restored afterwards. Nothing is logged (wandb off) and the device is
the CPU. MORL-Baselines and torch are imported only inside the functions, so this module
imports without them; install them with `pip install 'mofql[baselines]'`.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any, Protocol

import gymnasium as gym
import numpy as np

from mofql.benchmark.scalarised import preference_weights
from mofql.config import TrainConfig
from mofql.env import DiscreteSteering, PursuitEvasionEnv
from mofql.game import OUTCOMES
from mofql.rollouts import Episodes, new_episodes

INSTALL_HINT = "pip install 'mofql[baselines]'"


class _Preference(Protocol):
    @property
    def theta(self) -> float: ...

    @property
    def phi(self) -> float: ...


def _require() -> tuple[Any, Any]:
    """`(torch, Envelope)`, or an ImportError saying how to install them."""
    try:
        import torch
        from morl_baselines.multi_policy.envelope.envelope import Envelope
    except ImportError as error:
        raise ImportError(
            f"the MORL-Baselines comparison needs morl-baselines and torch ({error}); "
            f"install them with: {INSTALL_HINT}"
        ) from error
    return torch, Envelope


class _UnitObservations(gym.ObservationWrapper):
    """The observation mapped linearly from the env's `observation_space` box onto [-1, 1].
    `reward_space` and `reward_dim` are kept on the wrapper, as `DiscreteSteering` does,
    since Gymnasium wrappers no longer pass unknown attributes through."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        space = env.observation_space
        assert isinstance(space, gym.spaces.Box)
        self._centre = (space.high + space.low) / 2.0
        self._half = (space.high - space.low) / 2.0
        self.observation_space = gym.spaces.Box(-1.0, 1.0, shape=space.shape, dtype=np.float32)
        self.reward_space = env.get_wrapper_attr("reward_space")
        self.reward_dim = env.get_wrapper_attr("reward_dim")

    def observation(self, observation):
        return ((np.asarray(observation) - self._centre) / self._half).astype(np.float32)


def _agent_env(config: TrainConfig) -> _UnitObservations:
    return _UnitObservations(DiscreteSteering(PursuitEvasionEnv(config)))


def envelope_settings(config: TrainConfig, total_steps: int) -> dict[str, Any]:
    """The keyword arguments of `Envelope` for a run of `total_steps` (see the module)."""
    learning_starts = min(1000, max(1, total_steps // 10))
    return {
        "learning_rate": 3e-4,
        "initial_epsilon": 1.0,
        "final_epsilon": 0.05,
        "epsilon_decay_steps": max(1, total_steps // 2),
        "tau": 1.0,
        "target_net_update_freq": 500,
        "buffer_size": max(total_steps, 1),
        "net_arch": [256, 256],
        "batch_size": 64,
        "learning_starts": learning_starts,
        "gradient_updates": 1,
        "gamma": config.gamma,
        "max_grad_norm": 1.0,
        "envelope": True,
        "num_sample_w": 4,
        "per": True,
        "per_alpha": 0.6,
        "initial_homotopy_lambda": 0.0,
        "final_homotopy_lambda": 1.0,
        "homotopy_decay_steps": max(1, total_steps // 5),
    }


def _positive_int(value: Any, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
        raise ValueError(f"{name} must be a positive integer, got {value!r}")
    return int(value)


def train_envelope(config: TrainConfig, total_steps: int, seed: int) -> Any:
    """An Envelope agent trained for exactly `total_steps` environment steps (seeded by
    `seed`, on the CPU, logging nothing)."""
    torch, Envelope = _require()
    total_steps = _positive_int(total_steps, "total_steps")
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    seed = int(seed)
    env = _agent_env(config)
    # the first reset seeds the env's generator, which every later start then draws from
    env.reset(seed=seed)
    env.action_space.seed(seed)
    numpy_state = np.random.get_state()
    try:
        np.random.seed(seed)  # the replay buffers sample from numpy's global generator
        with torch.random.fork_rng(devices=[]):  # torch's global state comes back after
            torch.manual_seed(seed)
            agent = Envelope(
                env, **envelope_settings(config, total_steps), log=False, seed=seed, device="cpu"
            )
            agent.train(total_timesteps=total_steps, eval_env=None)
    finally:
        np.random.set_state(numpy_state)
    if agent.global_step != total_steps:
        raise RuntimeError(f"Envelope took {agent.global_step} steps, not {total_steps}")
    return agent


def play_envelope(
    agent: Any,
    config: TrainConfig,
    prefs: Sequence[_Preference],
    starts: Any,
    discount: float,
) -> Episodes:
    """The agent's greedy episodes in `config`'s game for the weight vector of every
    preference, from every start (`(S, 6)` game states). All starts of a preference run side
    by side, so that each step is one batched forward pass of the network."""
    torch, _ = _require()
    starts = np.ascontiguousarray(starts, dtype=np.float64).reshape(-1, 6)
    if not 0.0 <= discount <= 1.0:
        raise ValueError(f"discount must be in [0, 1], got {discount!r}")
    weights = np.array([preference_weights(p.theta, p.phi) for p in prefs]).reshape(-1, 3)
    n_prefs, n_starts = weights.shape[0], starts.shape[0]
    episodes = new_episodes(n_prefs, n_starts)
    envs = [_agent_env(config) for _ in range(n_starts)]
    net = agent.q_net
    for p in range(n_prefs):
        w = torch.as_tensor(weights[p], dtype=torch.float32)
        observations = np.empty((n_starts, len(config.input_names)), dtype=np.float32)
        for s, env in enumerate(envs):
            observations[s], info = env.reset(options={"state": starts[s]})
            episodes.least_obstacle_distance[p, s] = info["d_EO"]
        running = list(range(n_starts))
        factor = 1.0
        while running:
            with torch.no_grad():
                q = net(torch.as_tensor(observations[running]), w.expand(len(running), 3))
                actions = torch.einsum("r,bar->ba", w, q).argmax(dim=1).tolist()
            still = []
            for s, action in zip(running, actions, strict=True):
                observations[s], vector, terminated, truncated, info = envs[s].step(int(action))
                reward = np.asarray(vector, dtype=np.float64)  # the env's 3-vector reward
                episodes.steps[p, s] += 1
                episodes.returns[p, s] += reward
                episodes.discounted_returns[p, s] += factor * reward
                least = episodes.least_obstacle_distance[p, s]
                episodes.least_obstacle_distance[p, s] = min(least, info["d_EO"])
                if terminated or truncated:
                    episodes.outcomes[p, s] = OUTCOMES.index(info["outcome"])
                else:
                    still.append(s)
            running = still
            # every running episode is at the same step, so one factor serves them all
            factor *= discount
    return episodes


def train_and_play(
    config: TrainConfig,
    prefs: Sequence[_Preference],
    starts: Any,
    discount: float,
    total_steps: int,
    seed: int,
    play_config: TrainConfig | None = None,
) -> tuple[Episodes, float]:
    """Train Envelope Q-learning for `total_steps` steps of `config`'s game (seed `seed`),
    then play every preference of `prefs` (objects with `.theta`, `.phi`) greedily from
    every start, in `play_config`'s game (default `config`'s; the harness measures on the
    game without bonuses). Returns `(episodes, training wall seconds)`."""
    if not 0.0 <= discount <= 1.0:
        raise ValueError(f"discount must be in [0, 1], got {discount!r}")
    for pref in prefs:
        preference_weights(pref.theta, pref.phi)  # a bad angle fails before the training
    began = time.perf_counter()
    agent = train_envelope(config, total_steps, seed)
    seconds = time.perf_counter() - began
    episodes = play_envelope(agent, play_config or config, prefs, starts, discount)
    return episodes, seconds


__all__ = ["INSTALL_HINT", "envelope_settings", "play_envelope", "train_and_play", "train_envelope"]
