"""A plain-numpy MO-FQL, written from docs/algorithm.md (eqs. 3-16) with the public functions of the
paper's operators, one Python statement per equation: the reference that the compiled
training episode must reproduce exactly. Each preference measure is written here again from
its definition (docs/algorithm.md), elementwise in the kernels' order of operations."""

from __future__ import annotations

import numpy as np

from mofql.agent import centre_out_order
from mofql.config import TrainConfig
from mofql.env import PursuitEvasionEnv
from mofql.fuzzy import fire
from mofql.pareto import hypervolume, non_dominated, ray_direction
from mofql.selection import action_probabilities


def _dot(a: np.ndarray, d: np.ndarray) -> np.ndarray:
    """`a.d` of every row of `a`, summed left to right."""
    return a[:, 0] * d[0] + a[:, 1] * d[1] + a[:, 2] * d[2]


def _first(*keys: np.ndarray) -> int:
    """The index of the least row by `keys` (the first most significant), ties to the
    lower index."""
    return int(np.lexsort((np.arange(len(keys[0])), *reversed(keys)))[0])


def preferred(points: np.ndarray, reference, theta: float, phi: float, measure: str) -> int:
    """The index of the point of `points` that the preference `(theta, phi)` picks."""
    return preferred_along(points, reference, ray_direction(theta, phi), measure)


def preferred_along(points: np.ndarray, reference, d: np.ndarray, measure: str) -> int:
    """The index of the point of `points` that the preference of unit direction `d` picks."""
    w = d / (d[0] + d[1] + d[2])
    if measure == "ray":  # least |v| sin(eta), v = q - R; ties to the larger v.d
        v = points - reference
        projection = _dot(v, d)
        across = v - projection[:, None] * d
        return _first(_dot(across * across, np.ones(3)), -projection)
    if measure == "linear":  # largest w.q
        return int(np.argmax(_dot(points, w)))
    if measure == "chebyshev":  # least max_i w_i (z*_i - q_i); ties to the larger w.q
        gap = (points.max(axis=0) - points) * w
        return _first(gap.max(axis=1), -_dot(points, w))
    if measure == "box":  # PBI in the set's nadir-ideal box: largest d1 - 5 d2
        nadir, ideal = points.min(axis=0), points.max(axis=0)
        span = ideal - nadir
        u = np.where(span > 0, (points - nadir) / np.where(span > 0, span, 1.0), 0.0)
        d1 = _dot(u, d)
        e = u - d1[:, None] * d
        return int(np.argmax(d1 - 5.0 * np.sqrt(_dot(e * e, np.ones(3)))))
    raise ValueError(measure)


class ReferenceAgent:
    def __init__(self, config: TrainConfig) -> None:
        self.config = config
        self.grid = config.rule_grid()
        self.reference = config.reference_point
        self.angles = config.ray_angles
        self.actions = config.actions
        self.order = centre_out_order(config.n_actions)
        # q(l, a) = {(0, 0, 0)} (eq. 6)
        self.q = {
            (rule, a): np.zeros((1, 3))
            for rule in range(self.grid.n_rules)
            for a in range(config.n_actions)
        }
        # n(l, a): the summed firing strength of the pair's updates so far
        self.visits = dict.fromkeys(self.q, 0.0)

    def front(self, rule: int) -> tuple[np.ndarray, np.ndarray]:
        """Q*_l = ND(union_a q(l, a)) (eq. 13), with the action of each point."""
        union = np.vstack([self.q[rule, a] for a in self.order])
        union_actions = np.concatenate([[a] * len(self.q[rule, a]) for a in self.order])
        front = non_dominated(union)
        actions = [union_actions[np.flatnonzero((union == p).all(axis=1))[0]] for p in front]
        return front, np.array(actions)

    def pick(self, points: np.ndarray, theta: float, phi: float) -> int:
        return preferred(points, self.reference, theta, phi, self.config.preference_measure)

    def best(self, rule: int, i: int) -> np.ndarray:
        """G*_l(i): the point of Q*_l that ray i picks (under "ray": the closest)."""
        front, _ = self.front(rule)
        theta, phi = self.angles[i]
        return front[self.pick(front, theta, phi)]

    def global_q(self, rules, strengths) -> np.ndarray:
        """Q*_i(x) = sum_l Phi^l G*_l(i) (eq. 14)."""
        out = np.zeros((len(self.angles), 3))
        for rule, strength in zip(rules, strengths, strict=True):
            for i in range(len(self.angles)):
                out[i] += strength * self.best(rule, i)
        return out

    def select(self, rule: int, uniform: float, direction: np.ndarray) -> int:
        """Exploration (docs/algorithm.md): epsilon: a random action below epsilon, else
        the action the episode's preference `direction` picks; else sample (or, greedy, take
        the most probable of) the hypervolume softmax, sum- or min-max-normalised."""
        c = self.config
        n = len(self.actions)
        if c.exploration == "epsilon":
            if uniform < c.epsilon:
                return min(int(uniform / c.epsilon * n), n - 1)
            front, actions = self.front(rule)
            return int(
                actions[preferred_along(front, self.reference, direction, c.preference_measure)]
            )
        hv = [hypervolume(self.q[rule, a], self.reference) for a in range(n)]
        normalisation = "minmax" if c.exploration == "minmax" else "sum"
        probabilities = action_probabilities(hv, c.tau, normalisation)
        if c.exploration == "greedy":  # the most probable, ties to the straighter
            return int(
                max(self.order, key=lambda a: (probabilities[a], -list(self.order).index(a)))
            )
        return int(np.searchsorted(np.cumsum(probabilities), uniform, side="right"))

    def update(self, rule, action, strength, reward, q_next, terminated) -> None:
        """Eqs. 15, 16: C = union_i {q_j + alpha_n Phi (T_i - q_j)}, ND, prune; with
        alpha_n = alpha / (1 + n(l, a))^kappa (a constant alpha when kappa = 0)."""
        c = self.config
        q = self.q[rule, action]
        step = c.alpha * strength
        if c.alpha_decay > 0:
            step = step / (1.0 + self.visits[rule, action]) ** c.alpha_decay
        self.visits[rule, action] += strength
        candidates = []
        for i in range(len(self.angles)):
            target = reward if terminated else reward + c.gamma * q_next[i]
            candidates.append(q + step * (target - q))
        front = non_dominated(np.vstack(candidates))
        if len(front) > len(self.angles):
            keep = {self.pick(front, t, p) for t, p in self.angles}
            front = front[sorted(keep)]
        self.q[rule, action] = front

    def episode(
        self, start: np.ndarray, uniforms: np.ndarray, direction: np.ndarray, game=None
    ) -> int:
        """One training episode (`direction`: its preference, for epsilon exploration) in
        the game of the config `game` (by default the agent's); returns its physics steps.
        With `decision_interval` k an env step is one decision (k physics steps, summed
        reward, early stop at an outcome), and `uniforms` has a row per decision."""
        env = PursuitEvasionEnv(game or self.config)
        x, _ = env.reset(options={"state": start})
        rules, strengths = fire(self.grid, x)
        t = 0
        while True:
            chosen = [self.select(rule, uniforms[t, c], direction) for c, rule in enumerate(rules)]
            steering = sum(s * self.actions[a] for s, a in zip(strengths, chosen, strict=True))
            x, reward, terminated, truncated, info = env.step(steering)
            t += 1
            next_rules, next_strengths = fire(self.grid, x)
            q_next = self.global_q(next_rules, next_strengths)
            for rule, action, strength in zip(rules, chosen, strengths, strict=True):
                self.update(rule, action, strength, reward, q_next, terminated)
            if terminated or truncated:
                return info["steps"]
            rules, strengths = next_rules, next_strengths
