"""A learned MO-FQL policy: steering for any preference (docs/algorithm.md eq. 17),
rollouts, and the policy file.

For a preference `(theta, phi)` and an input `x`, each fired rule takes the action of the
point of its front `Q*_l` that the preference picks under the config's
`preference_measure` (under "ray", the paper's, the point closest to the ray
`(theta, phi)`), and the steering is `psi = sum_l Phi^l(x) a^l`.

Policy file (format version 1): a NumPy `.npz` archive (no pickles) holding
- `header`: UTF-8 JSON `{"format": "mofql-policy", "version": 1, "config": {...}}` where
  `config` is the `TrainConfig` (which fixes the rule grid, actions, rays and reference);
- `grid_lows`, `grid_highs`, `grid_n_sets`: the rule grid, per input (`config.inputs` fixes
  which inputs; a file from before that setting has none in its config and loads as
  "paper", the inputs it was trained on);
- `ray_angles` `(H, 2)`, `reference` `(3,)`, `actions` `(m,)`;
- the Q-sets `points` `(rules, m, H, 3)` with `counts` `(rules, m)`;
- the fronts `front_points` `(rules, m*H, 3)`, `front_actions`, `front_counts`.
The visit counts of the step sizes (`QTables.visits`) are training state, not the policy's:
a checkpoint holds them, a policy file does not (a loaded policy's are zero).
"""

from __future__ import annotations

import io
import json
import os
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numba import njit

from mofql.agent import (
    AgentParams,
    QTables,
    agent_params,
    global_q_into,
    grid_params,
    new_tables,
    refresh_all,
    rule_action_for_ray,
    stored_tables,
)
from mofql.config import TrainConfig
from mofql.fuzzy import fire, fire_rules
from mofql.game import OUTCOMES, observe
from mofql.game import game_state as game_state  # its home is mofql.game; README imports it here
from mofql.npz import npz_bytes
from mofql.pareto import ray_direction, served_directions
from mofql.preference import angles
from mofql.rollouts import RULE_TABLE, play_greedy
from mofql.starts import evaluation_starts

FORMAT = "mofql-policy"
FORMAT_VERSION = 1
_ARRAYS = ("points", "counts", "front_points", "front_actions", "front_counts")


@njit(cache=True)
def _preferred_actions(q: QTables, agent: AgentParams, direction, rules, strengths, n, chosen):
    """Each fired rule's action for the ray `direction`, into `chosen`; returns psi."""
    bounds = np.empty((2, 3))
    steering = 0.0
    for c in range(n):
        chosen[c] = rule_action_for_ray(q, agent, rules[c], direction, bounds)
        steering += strengths[c] * agent.action_values[chosen[c]]
    return steering


@njit(cache=True, nogil=True)  # a service answers other requests meanwhile
def _steer_batch(q: QTables, agent: AgentParams, grid, inputs, directions, out) -> None:
    """The steering for each row of `inputs` (fuzzy inputs) and its row of `directions`
    (or the one row, for all), into `out`: `_preferred_actions` per input."""
    rules = np.empty(grid.max_fired, dtype=np.int64)
    strengths = np.empty(grid.max_fired)
    bounds = np.empty((2, 3))
    one = directions.shape[0] == 1
    for i in range(inputs.shape[0]):
        n = fire_rules(inputs[i], grid.lows, grid.highs, grid.n_sets, grid.kind, rules, strengths)
        direction = directions[0] if one else directions[i]
        steering = 0.0
        for c in range(n):
            action = rule_action_for_ray(q, agent, rules[c], direction, bounds)
            steering += strengths[c] * agent.action_values[action]
        out[i] = steering


@njit(cache=True, nogil=True)
def _observe_batch(states, game, inputs: int, out) -> None:
    for i in range(states.shape[0]):
        observe(states[i], game, inputs, out[i])


@njit(cache=True)
def _ray_actions(q: QTables, agent: AgentParams, direction, out) -> None:
    """Every rule's action for the ray `direction`, into `out` (the rule table)."""
    bounds = np.empty((2, 3))
    for rule in range(out.shape[0]):
        out[rule] = rule_action_for_ray(q, agent, rule, direction, bounds)


@dataclass(frozen=True)
class Rollout:
    """One greedy episode of a preference."""

    trajectory: np.ndarray  # (steps + 1, 6) game states
    outcome: str
    steps: int
    episode_return: np.ndarray  # (3,) sum of the vector rewards
    min_obstacle_distance: float

    def to_dict(self) -> dict:
        """As JSON values, in the shape of the service's rollout answer (docs/api.md)."""
        return {
            "outcome": self.outcome,
            "steps": self.steps,
            "return": self.episode_return.tolist(),
            "min_obstacle_distance": self.min_obstacle_distance,
            "trajectory": [state_dict(state) for state in self.trajectory],
        }


@dataclass(frozen=True)
class Explanation:
    """The steering for one input and preference, with the rules behind it."""

    steering: float
    observation: np.ndarray  # the fuzzy input the steering is for
    rules: np.ndarray
    strengths: np.ndarray
    actions: np.ndarray  # action index per fired rule
    action_values: np.ndarray  # steering angle per fired rule

    def to_dict(self) -> dict:
        """As JSON values, in the shape of the service's act answer (docs/api.md)."""
        rules = [
            {"rule": r, "strength": s, "action": a, "action_steering": v}
            for r, s, a, v in zip(
                self.rules.tolist(),
                self.strengths.tolist(),
                self.actions.tolist(),
                self.action_values.tolist(),
                strict=True,
            )
        ]
        return {"steering": self.steering, "observation": self.observation.tolist(), "rules": rules}


def state_dict(state) -> dict:
    """A game state `(ex, ey, eh, px, py, ph)` as `{"evader": {x, y, heading}, "pursuer":
    {x, y, heading}}`, the service's shape."""
    ex, ey, eh, px, py, ph = (float(v) for v in state)
    return {
        "evader": {"x": ex, "y": ey, "heading": eh},
        "pursuer": {"x": px, "y": py, "heading": ph},
    }


def _directions(thetas: np.ndarray, phis: np.ndarray) -> np.ndarray:
    """`ray_direction` of each `(theta, phi)`, as rows (each angle checked as
    `ray_direction` checks it)."""
    thetas, phis = angles(thetas, "theta"), angles(phis, "phi")
    return np.column_stack(
        [np.sin(thetas) * np.cos(phis), np.sin(thetas) * np.sin(phis), np.cos(thetas)]
    )


def _first_bad(good: Any, what: str, why: str) -> None:
    """A `ValueError` naming the first row that is not `good`."""
    if not good.all():
        index = int(np.argmin(good))
        raise ValueError(f"{what} {index} is {why}")


class Policy:
    """A trained MO-FQL policy for every preference `(theta, phi)` in `[0, pi/2]^2`."""

    def __init__(self, config: TrainConfig, tables: QTables) -> None:
        self.config = config
        self.tables = tables
        self.grid = config.rule_grid()
        self._agent = agent_params(config)
        self._grid = grid_params(config)
        self._game = config.game_params()

    # --- queries ---
    @property
    def n_rules(self) -> int:
        return self.grid.n_rules

    @property
    def reference(self) -> np.ndarray:
        return self._agent.reference

    @property
    def ray_angles(self) -> np.ndarray:
        return self.config.ray_angles

    @property
    def input_names(self) -> tuple[str, ...]:
        """The names of the fuzzy inputs an observation holds, in order (`config.inputs`)."""
        return self.config.input_names

    def observe(self, state) -> np.ndarray:
        """The fuzzy input of a game state: one value per input of `input_names` (the
        paper's `[d_ET, d_EP, d_EO, b_E]` by default)."""
        state = np.asarray(state, dtype=np.float64)
        if state.shape != (6,) or not np.all(np.isfinite(state)):
            raise ValueError(
                "a game state must be 6 finite numbers (evader x y heading, pursuer x y heading)"
            )
        x = np.empty(len(self.input_names))
        observe(state, self._game, self._grid.inputs, x)
        if not np.all(np.isfinite(x)):
            raise ValueError("the game state is too far out: a distance or an angle is not finite")
        return x

    def _input(self, observation) -> np.ndarray:
        """`observation` as an array of this policy's inputs; a `ValueError` naming them
        when it has another length."""
        try:
            x = np.asarray(observation, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"an observation must be numbers, got {observation!r}") from None
        names = self.input_names
        if x.shape != (len(names),):
            got = f"{x.shape[0]} values" if x.ndim == 1 else f"shape {x.shape}"
            raise ValueError(
                f"an observation of this policy holds {len(names)} values "
                f"[{', '.join(names)}] (inputs {self.config.inputs!r}), got {got}"
            )
        return x

    def served_direction(self, theta: float, phi: float) -> np.ndarray:
        """The unit direction by which the preference `(theta, phi)` reads the tables:
        its own, or under `config.serving = "nearest_ray"` the nearest training ray's
        (docs/algorithm.md, "Ray layout and serving")."""
        return self._served(ray_direction(theta, phi)[None])[0]

    def _served(self, directions: np.ndarray) -> np.ndarray:
        return served_directions(directions, self._agent.directions, self.config.serving)

    def explain(self, observation, theta: float, phi: float) -> Explanation:
        """The steering for `observation` (one value per input of `input_names`) and
        preference `(theta, phi)`, with the fired rules, their strengths and chosen
        actions."""
        direction = self.served_direction(theta, phi)
        x = self._input(observation)
        rules, strengths = fire(self.grid, x)
        chosen = np.empty(rules.shape[0], dtype=np.int64)
        steering = _preferred_actions(
            self.tables, self._agent, direction, rules, strengths, rules.shape[0], chosen
        )
        return Explanation(
            float(steering), x, rules, strengths, chosen, self._agent.action_values[chosen]
        )

    def act(self, observation, theta: float, phi: float) -> float:
        """The steering angle for `observation` (one value per input of `input_names`, by
        default `[d_ET, d_EP, d_EO, b_E]`) and the preference `(theta, phi)`, both angles in
        [0, pi/2] (`mofql.preference.angle`; `mofql.preference.AXES` names the axes)."""
        return self.explain(observation, theta, phi).steering

    def observe_batch(self, states) -> np.ndarray:
        """The fuzzy inputs `(n, inputs)` of `n` game states: rows of 6 numbers (evader x,
        y, heading, pursuer x, y, heading) or of 5 (the pursuer facing the evader)."""
        array = np.asarray(states, dtype=np.float64)
        if array.ndim != 2 or array.shape[1] not in (5, 6):
            raise ValueError(
                "game states must be rows of 5 or 6 numbers (evader x y heading, pursuer x y "
                f"[heading]), got shape {array.shape}"
            )
        if array.shape[1] == 5:
            toward = np.arctan2(array[:, 1] - array[:, 4], array[:, 0] - array[:, 3])
            array = np.column_stack([array, toward])
        _first_bad(np.isfinite(array).all(axis=1), "game state", "not finite")
        out = np.empty((array.shape[0], len(self.input_names)))
        _observe_batch(np.ascontiguousarray(array), self._game, self._grid.inputs, out)
        _first_bad(np.isfinite(out).all(axis=1), "game state", "too far out: a distance overflows")
        return out

    def act_batch(self, observations, theta, phi) -> np.ndarray:
        """The steering angles `(n,)` for `n` rows of fuzzy inputs (`observe_batch` of game
        states, or given) and one preference `(theta, phi)` for all, or one each (`theta`
        and `phi` arrays of `n`); each equals `act` of its row. Compiled: one call."""
        x = np.asarray(observations, dtype=np.float64)
        names = self.input_names
        if x.ndim != 2 or x.shape[1] != len(names):
            raise ValueError(
                f"observations of this policy are rows of {len(names)} values "
                f"[{', '.join(names)}] (inputs {self.config.inputs!r}), got shape {x.shape}"
            )
        _first_bad(np.isfinite(x).all(axis=1), "observation", "not finite")
        thetas, phis = np.broadcast_arrays(np.asarray(theta, float), np.asarray(phi, float))
        if thetas.ndim > 1 or thetas.size not in (1, x.shape[0]):
            raise ValueError(
                f"give one preference for all {x.shape[0]} observations or one each, got "
                f"{thetas.size}"
            )
        directions = self._served(_directions(thetas.reshape(-1), phis.reshape(-1)))
        out = np.empty(x.shape[0])
        _steer_batch(self.tables, self._agent, self._grid, np.ascontiguousarray(x), directions, out)
        return out

    def rule_actions(self, theta: float, phi: float) -> np.ndarray:
        """Every rule's action for the preference `(theta, phi)`: `(rules,)` action indices,
        the table that `mofql.rollouts.play_batch` rolls out."""
        return self._ray_table(self.served_direction(theta, phi))

    def _ray_table(self, direction) -> np.ndarray:
        table = np.empty(self.n_rules, dtype=np.int64)
        _ray_actions(self.tables, self._agent, direction, table)
        return table

    def global_q(self, observation) -> np.ndarray:
        """`Q*_i(x)` for every training ray: an `(H, 3)` array (docs/algorithm.md eq. 14)."""
        rules, strengths = fire(self.grid, self._input(observation))
        out = np.empty((self._agent.directions.shape[0], 3))
        global_q_into(self.tables, rules, strengths, rules.shape[0], out)
        return out

    def default_start(self) -> np.ndarray:
        """The policy's default start state: the first of its fixed evaluation starts
        (`mofql.starts.evaluation_starts`), where training measures the global
        hypervolume. A `(6,)` game state."""
        return evaluation_starts(self.config)[0]

    def front_at(self, state=None) -> list[dict[str, float]]:
        """The global Q of every training ray at the game state `state` (by default
        `default_start()`): one `{"ray", "theta", "phi", "q_ep", "q_et", "q_eo"}` per ray,
        in ray order, `q_*` the components of `Q*_i(x)` (`global_q` of the state's
        input). A state the policy cannot observe is a `ValueError` (`observe`)."""
        start = self.default_start() if state is None else state
        q = self.global_q(self.observe(start))
        return [
            {"ray": i, "theta": float(t), "phi": float(p), "q_ep": a, "q_et": b, "q_eo": c}
            for i, ((t, p), (a, b, c)) in enumerate(zip(self.ray_angles, q.tolist(), strict=True))
        ]

    def q_sets(self, rule: int) -> list[np.ndarray]:
        """The Q-set of each action of `rule`."""
        self.grid.rule_sets(rule)
        return [
            self.tables.points[rule, a, : self.tables.counts[rule, a]].copy()
            for a in range(self.config.n_actions)
        ]

    def front(self, rule: int) -> tuple[np.ndarray, np.ndarray]:
        """The front `Q*_l` of `rule` and the action of each of its points."""
        self.grid.rule_sets(rule)
        n = self.tables.front_counts[rule]
        return self.tables.front_points[rule, :n].copy(), self.tables.front_actions[rule, :n].copy()

    def rollout(self, start, theta: float, phi: float, max_steps: int | None = None) -> Rollout:
        """A greedy episode of the preference `(theta, phi)` from the game state `start`,
        deciding every `config.decision_interval` physics steps; `max_steps` and the
        trajectory count physics steps."""
        direction = self.served_direction(theta, phi)
        start = np.asarray(start, dtype=np.float64)
        self.observe(start)
        game = self._game
        if max_steps is not None:
            if isinstance(max_steps, bool) or not isinstance(max_steps, int) or max_steps < 1:
                raise ValueError(f"max_steps must be a positive integer, got {max_steps!r}")
            game = game._replace(max_steps=max_steps)
        trajectory = np.empty((game.max_steps + 1, 6))
        steps, outcome, episode_return, _, least = play_greedy(
            self._ray_table(direction),
            RULE_TABLE,
            self._agent.action_values,
            game,
            self._grid,
            self.config.decision_interval,
            start,
            1.0,
            trajectory,
            True,
        )
        return Rollout(
            trajectory[: steps + 1].copy(),
            OUTCOMES[outcome],
            int(steps),
            episode_return,
            float(least),
        )

    # --- the policy file ---
    def save(self, path: str | os.PathLike) -> None:
        """Write the policy file (format version 1, see the module docstring)."""
        Path(path).write_bytes(self.to_bytes())

    def to_bytes(self) -> bytes:
        """The policy file's content."""
        header = {"format": FORMAT, "version": FORMAT_VERSION, "config": self.config.to_dict()}
        stored = stored_tables(self.tables)
        arrays = {name: getattr(stored, name) for name in _ARRAYS}
        return npz_bytes(
            header=np.frombuffer(json.dumps(header).encode(), dtype=np.uint8),
            grid_lows=self.grid.lows,
            grid_highs=self.grid.highs,
            grid_n_sets=self.grid.n_sets,
            ray_angles=self.ray_angles,
            reference=self.reference,
            actions=self._agent.action_values,
            **arrays,
        )

    @classmethod
    def load(cls, path: str | os.PathLike) -> Policy:
        """Read a policy file; a file of another or newer format, or a damaged one, is
        refused with a `ValueError` that says why."""
        path = Path(path)
        try:
            data = path.read_bytes()
        except OSError as error:
            raise ValueError(f"cannot read policy file {path}: {error.strerror}") from None
        return cls.from_bytes(data, source=str(path))

    @classmethod
    def from_bytes(cls, data: bytes, source: str = "policy") -> Policy:
        try:
            archive = np.load(io.BytesIO(data), allow_pickle=False)
            header = json.loads(bytes(archive["header"]).decode())
        except (OSError, ValueError, KeyError, zipfile.BadZipFile, UnicodeDecodeError) as error:
            raise ValueError(f"{source} is not a mofql policy file ({error})") from None
        if not isinstance(header, dict) or header.get("format") != FORMAT:
            raise ValueError(f"{source} is not a mofql policy file (no mofql-policy header)")
        version = header.get("version")
        if not isinstance(version, int) or version > FORMAT_VERSION or version < 1:
            raise ValueError(
                f"{source} has policy format version {version!r}; this mofql reads version "
                f"{FORMAT_VERSION} and older: upgrade mofql to read it"
            )
        try:
            config = TrainConfig.from_stored(header["config"])
        except (KeyError, ValueError) as error:
            raise ValueError(f"{source} holds an invalid training config: {error}") from None
        n_rules = config.rule_grid().n_rules
        expected = new_tables(n_rules, config.n_actions, config.n_rays)
        arrays = {}
        for name in _ARRAYS:
            try:
                array = archive[name]
            except (KeyError, ValueError, zipfile.BadZipFile, OSError) as error:
                raise ValueError(f"{source} is damaged: array {name} ({error})") from None
            reference = getattr(expected, name)
            if array.shape != reference.shape or array.dtype != reference.dtype:
                raise ValueError(
                    f"{source} is damaged: {name} has shape {array.shape} {array.dtype}, "
                    f"expected {reference.shape} {reference.dtype}"
                )
            arrays[name] = np.ascontiguousarray(array)
        counts, front_counts = arrays["counts"], arrays["front_counts"]
        if counts.min() < 1 or counts.max() > config.n_rays or front_counts.min() < 1:
            raise ValueError(f"{source} is damaged: Q-set sizes out of range")
        if not np.all(np.isfinite(arrays["points"])):
            raise ValueError(f"{source} is damaged: Q-sets hold NaN or infinite values")
        tables = expected._replace(**arrays)
        refresh_all(tables, agent_params(config))
        return cls(config, tables)
