"""A plain-numpy MO-FQL, written from SPEC sections 2-6 with the public functions of the
paper's operators, one Python statement per equation: the reference that the compiled
training episode must reproduce exactly."""

from __future__ import annotations

import numpy as np

from mofql.agent import centre_out_order
from mofql.config import TrainConfig
from mofql.env import PursuitEvasionEnv
from mofql.fuzzy import fire
from mofql.pareto import closest_to_ray, hypervolume, non_dominated
from mofql.selection import action_probabilities


class ReferenceAgent:
    def __init__(self, config: TrainConfig) -> None:
        self.config = config
        self.grid = config.rule_grid()
        self.reference = config.reference_point
        self.angles = config.ray_angles
        self.actions = config.actions
        self.order = centre_out_order(config.n_actions)
        # q(l, a) = {(0, 0, 0)} (eq. QQ)
        self.q = {
            (rule, a): np.zeros((1, 3))
            for rule in range(self.grid.n_rules)
            for a in range(config.n_actions)
        }

    def front(self, rule: int) -> tuple[np.ndarray, np.ndarray]:
        """Q*_l = ND(union_a q(l, a)) (eq. globle-Q), with the action of each point."""
        union = np.vstack([self.q[rule, a] for a in self.order])
        union_actions = np.concatenate([[a] * len(self.q[rule, a]) for a in self.order])
        front = non_dominated(union)
        actions = [union_actions[np.flatnonzero((union == p).all(axis=1))[0]] for p in front]
        return front, np.array(actions)

    def best(self, rule: int, i: int) -> np.ndarray:
        """G*_l(i): the point of Q*_l closest to ray i."""
        front, _ = self.front(rule)
        theta, phi = self.angles[i]
        return front[closest_to_ray(front, self.reference, theta, phi)]

    def global_q(self, rules, strengths) -> np.ndarray:
        """Q*_i(x) = sum_l Phi^l G*_l(i) (eq. quanju-Q)."""
        out = np.zeros((len(self.angles), 3))
        for rule, strength in zip(rules, strengths, strict=True):
            for i in range(len(self.angles)):
                out[i] += strength * self.best(rule, i)
        return out

    def select(self, rule: int, uniform: float) -> int:
        hv = [hypervolume(self.q[rule, a], self.reference) for a in range(len(self.actions))]
        probabilities = action_probabilities(hv, self.config.tau)
        return int(np.searchsorted(np.cumsum(probabilities), uniform, side="right"))

    def update(self, rule, action, strength, reward, q_next, terminated) -> None:
        """Eqs. (wu-cha, update-q): C = union_i {q_j + alpha Phi (T_i - q_j)}, ND, prune."""
        c = self.config
        q = self.q[rule, action]
        candidates = []
        for i in range(len(self.angles)):
            target = reward if terminated else reward + c.gamma * q_next[i]
            candidates.append(q + (c.alpha * strength) * (target - q))
        front = non_dominated(np.vstack(candidates))
        if len(front) > len(self.angles):
            keep = {closest_to_ray(front, self.reference, t, p) for t, p in self.angles}
            front = front[sorted(keep)]
        self.q[rule, action] = front

    def episode(self, start: np.ndarray, uniforms: np.ndarray) -> int:
        env = PursuitEvasionEnv(self.config)
        x, _ = env.reset(options={"state": start})
        rules, strengths = fire(self.grid, x)
        t = 0
        while True:
            chosen = [self.select(rule, uniforms[t, c]) for c, rule in enumerate(rules)]
            steering = sum(s * self.actions[a] for s, a in zip(strengths, chosen, strict=True))
            x, reward, terminated, truncated, _ = env.step(steering)
            t += 1
            next_rules, next_strengths = fire(self.grid, x)
            q_next = self.global_q(next_rules, next_strengths)
            for rule, action, strength in zip(rules, chosen, strengths, strict=True):
                self.update(rule, action, strength, reward, q_next, terminated)
            if terminated or truncated:
                return t
            rules, strengths = next_rules, next_strengths
