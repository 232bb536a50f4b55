"""MORL-Baselines' Envelope Q-learning and GPI-LS as comparison methods: deep
multi-objective agents on the same game, actions, starts and budget as MO-FQL.

`train_and_play(config, prefs, starts, discount, total_steps, seed, method=...)` trains one
agent of `method` (`METHODS`) for exactly `total_steps` environment steps on
`DiscreteSteering(PursuitEvasionEnv(config))`: the discrete steering choices `config.actions`
MO-FQL has, one decision every `config.decision_interval` physics steps, the game's 3-vector
reward `[evade, target, obstacle]` (terminal bonuses of `config` included), seeded random
starts. One agent serves every preference, as one MO-FQL run does:

- `envelope`: Envelope Q-learning (Yang, Sun and Narasimhan 2019;
  `morl_baselines.multi_policy.envelope`), one network conditioned on the weight vector;
  greedy action `argmax_a w . Q(x, w, a)`.
- `gpi-ls`: GPI-LS (Alegre, Bazzan, Roijers, Nowé and da Silva 2023;
  `morl_baselines.multi_policy.gpi_pd.gpi_pd.GPILS`, GPI-PD without its model), a network
  conditioned on the weight vector trained on a growing set of weights that GPI linear
  support picks: each iteration takes the corner weight of the current CCS approximation
  where generalised policy improvement over the trained weights gains the most; greedy
  action by GPI over the trained weights `w_i`, `argmax_a max_i w . Q(x, w_i, a)`.

Then, for each preference `(theta, phi)`, the weight vector `w` is its ray direction
normalised to sum 1 (`mofql.quality.scalarised.preference_weights`), and the agent plays
greedily from every start to the episode's end, measured as `mofql.rollouts.play_batch`
measures a rule table: it decides at physics steps 0, k, 2k, ... (k the trained config's
decision interval) and holds the action in between, while outcomes, returns, discounted
returns (per physics step) and the least obstacle distance are taken at every physics step.
It returns the `Episodes` and what the training cost (`Result`): wall seconds, episodes and
physics steps. A budget counts decisions, the agents' environment steps, which their
hyper-parameters scale with; MO-FQL's run counts physics steps, k to a decision.

The agents see the env's fuzzy inputs (`config.input_names`: by default the 5 of the
`bearings` set, `[d_ET, d_EP, d_EO, beta_T, beta_P]`), each mapped linearly from the env's
`observation_space` bounds onto [-1, 1] (`_UnitObservations`): the raw distances reach 14 m
beside angles within pi, and MORL-Baselines feeds observations to its MLP as they come, so
without this the distances would dominate the first layer by their scale alone.
The rewards are left as they are: per decision they are at most `k (v_E + v_P) dt`, 1.05
with the default decision every 5 steps.

Both methods' hyper-parameters were chosen for 50,000-200,000 steps on two CPU cores, after
MORL-Baselines' own examples scaled to the budget; in both, `gamma = config.gamma` (0.97
per decision by default: the discount MO-FQL learns with, so the methods optimise the same
objective; the harness measures all at its own discount), Adam with learning rate 3e-4,
gradient norm clipped at 1, one gradient update per step, a replay buffer of every step of
the run, epsilon-greedy from 1.0 to 0.05 linearly over the first half of the run, and
random actions for the first 1,000 steps (one tenth of a run shorter than 10,000) to seed
the buffer.

Envelope's (`envelope_settings`), after MORL-Baselines' Envelope example on minecart:

- network `[256, 256]` (two hidden layers: about a third of the arithmetic per forward pass
  of the example's four, for a game of 5 inputs; 50,000 steps took 10 minutes on one CPU
  thread beside GPI-LS on the other core of a 2-core machine, 12 ms a step), batch 64,
  prioritised replay (alpha 0.6);
- hard target-network update every 500 steps;
- envelope target with 4 sampled weights per update; homotopy lambda from 0 to 1 over the
  first fifth of the run (the paper's move from the vector loss to the scalarised one);
- a new training weight drawn from |N(0, I)| normalised to sum 1 each episode
  (MORL-Baselines' default, as the paper).

GPI-LS's (`gpi_ls_settings`), after MORL-Baselines' GPI-LS runs on minecart and the water
reservoir (`examples/gpi_pd_minecart.py` without the model, `examples/gpi_ls_dam.py`):

- network `[256, 256]` as Envelope's (the example's four layers cost too much here; 50,000
  steps with the weight selection took 10 minutes beside Envelope, as long), with the
  library's layer normalisation and dropout 0.01; two networks, the target taking the
  smaller of their values (the library's default); batch 64, doubled as the library does
  once there are two trained weights (half the given weight, half drawn from the support);
- hard target-network update every 200 steps (the example's);
- 10 iterations of linear support, each a tenth of the run (the water reservoir's 50,000
  steps in 10 iterations of 5,000); the first trains on the simplex's three corners. In an
  iteration the agent trains on the chosen weight, the support and the 4 best other corner
  weights, a new one drawn among them each episode (the library's `GPIPD.train` with
  `weight_selection_algo="gpi-ls"`, written out in `train_gpi_ls` so that the iterations
  add up to exactly `total_steps`, and with each corner's GPI value evaluated once,
  `_next_weight`);
- prioritised replay (alpha 0.6, the class's default: the examples' uniform replay fails
  in MORL-Baselines 1.3.0, whose uniform buffer's samples carry their indices too);
- weight selection plays greedy evaluation episodes in an env of its own, 5 per weight
  (the library's default) at each corner weight and at each trained weight per iteration:
  episodes of the training game from seeded random starts that train nothing and are not
  counted in `total_steps` (a 300-step run played about 900 of them).

Training is seeded by `seed`: the env's starts (`reset(seed=seed)`), its action space's
random actions, GPI-LS's evaluation env (a seed drawn from `(seed, 1)`), the agent's
generator (weights, epsilon), torch's initialisation and numpy's and Python's global
generators, which MORL-Baselines' replay buffers and GPI-LS's weight draws sample from
(`_seeded`). Torch's, numpy's and Python's global states are restored afterwards. Nothing is
logged (wandb off, GPI-LS's prints swallowed, no checkpoint written) and the device is the
CPU, one thread of it (`_one_thread`). MORL-Baselines and torch are imported only inside the
functions, so this module imports without them; install them with
`pip install 'mofql[baselines]'`.
"""

from __future__ import annotations

import contextlib
import io
import random
import time
from collections.abc import Callable, Iterator, Sequence
from typing import Any, NamedTuple, Protocol

import gymnasium as gym
import numpy as np

from mofql.config import TrainConfig
from mofql.env import DiscreteSteering, PursuitEvasionEnv
from mofql.game import OUTCOMES
from mofql.quality.scalarised import preference_weights
from mofql.rollouts import Episodes, new_episodes

INSTALL_HINT = "pip install 'mofql[baselines]'"
METHODS = ("envelope", "gpi-ls")  # the rows' method names
GPI_LS_ITERATIONS = 10  # of linear support, each a tenth of the run
GPI_LS_TOP_CORNERS = 4  # corner weights trained on beside the support (the library's)
GPI_LS_EVALUATION_EPISODES = 5  # per weight whose value linear support needs


class _Preference(Protocol):
    @property
    def theta(self) -> float: ...

    @property
    def phi(self) -> float: ...


class _Library(NamedTuple):
    torch: Any
    Envelope: Any
    GPILS: Any
    LinearSupport: Any
    policy_evaluation_mo: Any


def require_baselines() -> _Library:
    """Torch and the MORL-Baselines pieces used here, or an ImportError saying how to
    install them."""
    try:
        import torch
        from morl_baselines.common.evaluation import policy_evaluation_mo
        from morl_baselines.multi_policy.envelope.envelope import Envelope
        from morl_baselines.multi_policy.gpi_pd.gpi_pd import GPILS
        from morl_baselines.multi_policy.linear_support.linear_support import LinearSupport
    except ImportError as error:
        raise ImportError(
            f"the MORL-Baselines comparison needs morl-baselines and torch ({error}); "
            f"install them with: {INSTALL_HINT}"
        ) from error
    return _Library(torch, Envelope, GPILS, LinearSupport, policy_evaluation_mo)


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


class _PhysicsSteps(gym.Wrapper):
    """Counts the physics steps the env runs, `info["physics_steps"]` of each decision (`k`
    but at the decision an outcome cuts short): the unit MO-FQL's budget is counted in."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.count = 0
        self.reward_space = env.get_wrapper_attr("reward_space")
        self.reward_dim = env.get_wrapper_attr("reward_dim")

    def step(self, action):
        result = self.env.step(action)
        self.count += int(result[4]["physics_steps"])
        return result


def _seeded_env(config: TrainConfig, seed: int) -> _PhysicsSteps:
    """An agent env whose starts and random actions are seeded by `seed`, counting its
    physics steps."""
    env = _PhysicsSteps(_agent_env(config))
    # the first reset seeds the env's generator, which every later start then draws from
    env.reset(seed=seed)
    env.action_space.seed(seed)
    return env


@contextlib.contextmanager
def _one_thread(torch: Any) -> Iterator[None]:
    """Torch on one CPU thread, its thread count restored after: the harness runs a process
    per core, and the networks' small matrices gain little from a second thread, while two
    threads on a busy core made a tiny GPI-LS run 25 times slower."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(threads)


@contextlib.contextmanager
def _seeded(torch: Any, seed: int) -> Iterator[None]:
    """Torch's, numpy's and Python's global generators seeded by `seed` (MORL-Baselines'
    replay buffers sample from numpy's, GPI-LS draws weights from Python's), restored
    after."""
    numpy_state = np.random.get_state()
    python_state = random.getstate()
    try:
        np.random.seed(seed)
        random.seed(seed)
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            yield
    finally:
        np.random.set_state(numpy_state)
        random.setstate(python_state)


def _shared_settings(config: TrainConfig, total_steps: int) -> dict[str, Any]:
    """The settings both methods share (see the module)."""
    return {
        "gamma": config.gamma,
        "learning_rate": 3e-4,
        "initial_epsilon": 1.0,
        "final_epsilon": 0.05,
        "epsilon_decay_steps": max(1, total_steps // 2),
        "tau": 1.0,
        "buffer_size": max(total_steps, 1),
        "net_arch": [256, 256],
        "batch_size": 64,
        "learning_starts": min(1000, max(1, total_steps // 10)),
        "gradient_updates": 1,
        "max_grad_norm": 1.0,
    }


def envelope_settings(config: TrainConfig, total_steps: int) -> dict[str, Any]:
    """The keyword arguments of `Envelope` for a run of `total_steps` (see the module)."""
    return {
        **_shared_settings(config, total_steps),
        "target_net_update_freq": 500,
        "envelope": True,
        "num_sample_w": 4,
        "per": True,
        "per_alpha": 0.6,
        "initial_homotopy_lambda": 0.0,
        "final_homotopy_lambda": 1.0,
        "homotopy_decay_steps": max(1, total_steps // 5),
    }


def gpi_ls_settings(config: TrainConfig, total_steps: int) -> dict[str, Any]:
    """The keyword arguments of `GPILS` for a run of `total_steps` (see the module)."""
    return {
        **_shared_settings(config, total_steps),
        "target_net_update_freq": 200,
        "num_nets": 2,
        "per": True,
        "alpha_per": 0.6,
        "use_gpi": True,
    }


def _positive_int(value: Any, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
        raise ValueError(f"{name} must be a positive integer, got {value!r}")
    return int(value)


def _seed(seed: Any) -> int:
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    return int(seed)


def _check_steps(agent: Any, total_steps: int, name: str) -> None:
    if agent.global_step != total_steps:
        raise RuntimeError(f"{name} took {agent.global_step} steps, not {total_steps}")


def train_envelope(config: TrainConfig, total_steps: int, seed: int) -> Any:
    """An Envelope agent trained for exactly `total_steps` environment steps (seeded by
    `seed`, on the CPU, logging nothing)."""
    library = require_baselines()
    total_steps = _positive_int(total_steps, "total_steps")
    seed = _seed(seed)
    env = _seeded_env(config, seed)
    with _one_thread(library.torch), _seeded(library.torch, seed):
        agent = library.Envelope(
            env, **envelope_settings(config, total_steps), log=False, seed=seed, device="cpu"
        )
        agent.train(total_timesteps=total_steps, eval_env=None)
    _check_steps(agent, total_steps, "Envelope")
    return agent


def _iteration_steps(total_steps: int) -> list[int]:
    """The steps of each linear-support iteration: `total_steps` split as evenly as can be
    over at most `GPI_LS_ITERATIONS` (the first ones take the remainder)."""
    iterations = min(GPI_LS_ITERATIONS, total_steps)
    share, extra = divmod(total_steps, iterations)
    return [share + (1 if k < extra else 0) for k in range(iterations)]


def _next_weight(support: Any, gpi_value: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
    """GPI linear support's next weight: the corner weight of the CCS approximation where
    the GPI policy's value `gpi_value(w)` gains most over it (`LinearSupport.next_weight`
    with `algo="gpi-ls"`, but the GPI policy evaluated once per corner weight, where the
    library evaluates every corner again for each). The queue it leaves holds the other
    corners, best first, for `get_corner_weights`."""
    if support.ccs:
        corners = support.compute_corner_weights()
        values = [gpi_value(corner) for corner in corners]
        priorities = [(support.gpi_ls_priority(corner, values), corner) for corner in corners]
        support.queue = sorted(priorities, key=lambda entry: entry[0], reverse=True)
        if support.queue[0][0] == 0.0:  # no corner gains: shuffled, not the same each time
            random.shuffle(support.queue)
    return support.queue.pop(0)[1]


def train_gpi_ls(config: TrainConfig, total_steps: int, seed: int) -> Any:
    """A GPI-LS agent trained for exactly `total_steps` environment steps (seeded by
    `seed`, on the CPU, logging nothing), its weights picked by GPI linear support."""
    library = require_baselines()
    total_steps = _positive_int(total_steps, "total_steps")
    seed = _seed(seed)
    env = _seeded_env(config, seed)
    evaluation_seed = int(np.random.SeedSequence([seed, 1]).generate_state(1)[0])
    evaluation_env = _seeded_env(config, evaluation_seed)
    episodes = GPI_LS_EVALUATION_EPISODES

    def value(agent: Any, w: np.ndarray) -> np.ndarray:
        # the mean discounted vector return of the GPI policy for w
        return library.policy_evaluation_mo(agent, evaluation_env, w, rep=episodes)[3]

    # LinearSupport prints the values it drops from the CCS, whatever its verbosity
    with (
        _one_thread(library.torch),
        _seeded(library.torch, seed),
        contextlib.redirect_stdout(io.StringIO()),
    ):
        agent = library.GPILS(
            env, **gpi_ls_settings(config, total_steps), log=False, seed=seed, device="cpu"
        )
        support = library.LinearSupport(num_objectives=3, epsilon=None, verbose=False)
        for steps in _iteration_steps(total_steps):
            agent.set_weight_support(support.get_weight_support())
            w = _next_weight(support, lambda corner: value(agent, corner))
            trained = (
                support.get_weight_support()
                + support.get_corner_weights(top_k=GPI_LS_TOP_CORNERS)
                + [w]
            )
            agent.train_iteration(
                total_timesteps=steps,
                weight=w,
                weight_support=trained,
                change_w_every_episode=True,
                reset_num_timesteps=False,
            )
            for weight in trained:
                support.add_solution(value(agent, weight), weight)
    _check_steps(agent, total_steps, "GPI-LS")
    return agent


def _envelope_values(agent: Any, torch: Any) -> Callable[[Any, Any], Any]:
    """`(observations (B, n), w (3,)) -> (B, actions)`: Envelope's `w . Q(x, w, a)`."""
    net = agent.q_net
    net.eval()

    def values(observations: Any, w: Any) -> Any:
        q = net(observations, w.expand(len(observations), 3))
        return torch.einsum("r,bar->ba", w, q)

    return values


def _gpi_values(agent: Any, torch: Any) -> Callable[[Any, Any], Any]:
    """`(observations (B, n), w (3,)) -> (B, actions)`: GPI's `max_i w . Q(x, w_i, a)` over
    the trained weights `w_i` (the library's `GPIPD.eval`, its first network, no dropout)."""
    net = agent.q_nets[0]
    net.eval()
    support = torch.stack(agent.weight_support)

    def values(observations: Any, w: Any) -> Any:
        n = len(support)
        q = net(observations.repeat_interleave(n, dim=0), support.repeat(len(observations), 1))
        return torch.einsum("r,bar->ba", w, q).view(len(observations), n, -1).amax(dim=1)

    return values


def play(
    agent: Any,
    method: str,
    config: TrainConfig,
    prefs: Sequence[_Preference],
    starts: Any,
    discount: float,
    decision_interval: int | None = None,
) -> Episodes:
    """The agent's (of `method`) greedy episodes in `config`'s game for the weight vector of
    every preference, from every start (`(S, 6)` game states), deciding every
    `decision_interval` physics steps (default `config`'s) and measured at every one. All
    starts of a preference run side by side, so that each decision is one batched forward
    pass of the network."""
    torch = require_baselines().torch
    values = _VALUES[_method(method)](agent, torch)
    interval = _positive_int(
        config.decision_interval if decision_interval is None else decision_interval,
        "decision_interval",
    )
    starts = np.ascontiguousarray(starts, dtype=np.float64).reshape(-1, 6)
    if not 0.0 <= discount <= 1.0:
        raise ValueError(f"discount must be in [0, 1], got {discount!r}")
    weights = np.array([preference_weights(p.theta, p.phi) for p in prefs]).reshape(-1, 3)
    n_prefs, n_starts = weights.shape[0], starts.shape[0]
    episodes = new_episodes(n_prefs, n_starts)
    # one physics step per env step: the decisions are held here, as play_batch holds them
    envs = [_agent_env(config.replace(decision_interval=1)) for _ in range(n_starts)]
    with _one_thread(torch), torch.no_grad():
        for p in range(n_prefs):
            w = torch.as_tensor(weights[p], dtype=torch.float32)
            observations = np.empty((n_starts, len(config.input_names)), dtype=np.float32)
            actions = np.zeros(n_starts, dtype=np.int64)
            for s, env in enumerate(envs):
                observations[s], info = env.reset(options={"state": starts[s]})
                episodes.least_obstacle_distance[p, s] = info["d_EO"]
            running = list(range(n_starts))
            factor = 1.0
            step = 0
            while running:
                if step % interval == 0:  # a decision; in between, its action is held
                    q = values(torch.as_tensor(observations[running]), w)
                    actions[running] = q.argmax(dim=1).numpy()
                still = []
                for s in running:
                    observations[s], vector, terminated, truncated, info = envs[s].step(
                        int(actions[s])
                    )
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
                # every running episode is at the same physics step: one factor serves all
                factor *= discount
                step += 1
    return episodes


_TRAIN: dict[str, Callable[[TrainConfig, int, int], Any]] = {
    "envelope": train_envelope,
    "gpi-ls": train_gpi_ls,
}
_VALUES = {"envelope": _envelope_values, "gpi-ls": _gpi_values}


def _method(method: str) -> str:
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; choose one of {', '.join(METHODS)}")
    return method


class Result(NamedTuple):
    """A trained agent's measure and what its training cost."""

    played: Episodes  # the greedy episodes of every preference from every start
    seconds: float  # training wall time
    physics_steps: int  # of training: `total_steps` decisions of k physics steps (fewer at ends)
    episodes: int  # training episodes finished


def train_and_play(
    config: TrainConfig,
    prefs: Sequence[_Preference],
    starts: Any,
    discount: float,
    total_steps: int,
    seed: int,
    play_config: TrainConfig | None = None,
    method: str = "envelope",
) -> Result:
    """Train `method` (of `METHODS`) for `total_steps` environment steps (decisions) of
    `config`'s game (seed `seed`), then play every preference of `prefs` (objects with
    `.theta`, `.phi`) greedily from every start, in `play_config`'s game (default
    `config`'s; the harness measures on the game without bonuses) with `config`'s decision
    interval."""
    _method(method)
    if not 0.0 <= discount <= 1.0:
        raise ValueError(f"discount must be in [0, 1], got {discount!r}")
    for pref in prefs:
        preference_weights(pref.theta, pref.phi)  # a bad angle fails before the training
    began = time.perf_counter()
    agent = _TRAIN[method](config, total_steps, seed)
    seconds = time.perf_counter() - began
    game = play_config or config
    played = play(agent, method, game, prefs, starts, discount, config.decision_interval)
    return Result(played, seconds, agent.env.count, int(agent.num_episodes))


__all__ = [
    "INSTALL_HINT",
    "METHODS",
    "Result",
    "envelope_settings",
    "gpi_ls_settings",
    "play",
    "train_and_play",
    "train_envelope",
    "train_gpi_ls",
]
