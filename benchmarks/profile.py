"""Where the time of a training step goes: the parts of one rule update, timed alone on a
Q-set grown by a short paper-preset run, at H = 5 and H = 50.

    .venv/bin/python -m benchmarks.run --only profile report
"""

from __future__ import annotations

import numpy as np
from numba import njit

from benchmarks.timing import median_seconds
from mofql.agent import (
    agent_params,
    new_scratch,
    preferred_kept_per_ray,
    refresh_front,
    select_action,
    update_rule,
)
from mofql.config import TrainConfig
from mofql.pareto import non_dominated_columns
from mofql.train import run


@njit(cache=False)
def _updates(q, agent, rule, action, reward, q_next, work, points, count, reps):
    for _ in range(reps):
        q.points[rule, action] = points
        q.counts[rule, action] = count
        update_rule(q, agent, rule, action, 0.3, reward, q_next, True, work)


@njit(cache=False)
def _refreshes(q, agent, rule, work, reps):
    for _ in range(reps):
        refresh_front(q, agent, rule, work)


@njit(cache=False)
def _filters(work, xs, ys, zs, n, reps):
    for _ in range(reps):
        work.xs[:n] = xs
        work.ys[:n] = ys
        work.zs[:n] = zs
        non_dominated_columns(work, n)


@njit(cache=False)
def _closest(work, agent, m, reps):
    for _ in range(reps):
        preferred_kept_per_ray(work, agent, m)


@njit(cache=False)
def _selects(q, agent, rule, probs, direction, bounds, reps):
    total = 0
    for _ in range(reps):
        total += select_action(q, agent, rule, 0.5, probs, direction, bounds)
    return total


def profile(h: int, episodes: int = 30) -> dict:
    config = TrainConfig.preset("paper", n_rays=h, episodes=episodes, seed=0)
    q = run(config).policy.tables
    agent = agent_params(config)
    rule, action = np.unravel_index(np.argmax(q.counts), q.counts.shape)
    work = new_scratch(config.n_actions, h)
    reward = np.array([-0.05, 0.08, -0.02])
    q_next = q.best_points[rule].copy()
    points = q.points[rule, action].copy()
    count = int(q.counts[rule, action])
    n = count * h

    def reps(call):
        return median_seconds(lambda: call(8)) / 8 * 1e6

    update = reps(
        lambda r: _updates(q, agent, rule, action, reward, q_next, work, points, count, r)
    )
    # the candidates of that update, for the parts alone
    _updates(q, agent, rule, action, reward, q_next, work, points, count, 1)
    xs, ys, zs = work.xs[:n].copy(), work.ys[:n].copy(), work.zs[:n].copy()
    nd = reps(lambda r: _filters(work, xs, ys, zs, n, r))
    m = non_dominated_columns(work, n)
    closest = reps(lambda r: _closest(work, agent, m, r))
    refresh = reps(lambda r: _refreshes(q, agent, rule, work, r))
    probs = np.empty(config.n_actions)
    direction = np.full(3, 1 / np.sqrt(3))  # the episode's preference (epsilon exploration)
    bounds = np.empty((2, 3))
    select = reps(lambda r: _selects(q, agent, rule, probs, direction, bounds, r))
    return {
        "H": h,
        "q_set_size": count,
        "candidates": n,
        "non_dominated": m,
        "front_size": int(q.front_counts[rule]),
        "update_us": update,
        "non_dominated_us": nd,
        "closest_per_ray_us": closest,
        "refresh_front_us": refresh,
        "select_action_us": select,
    }


def bench_profile() -> list[dict]:
    rows = []
    for h in (5, 50):
        row = profile(h)
        rows.append(row)
        print(
            f"H={h}: one rule update {row['update_us']:.1f} us; alone: non-dominated filter "
            f"{row['non_dominated_us']:.1f}, closest per ray {row['closest_per_ray_us']:.1f}, "
            f"front refresh {row['refresh_front_us']:.1f}",
            flush=True,
        )
    return rows


def profile_section(rows: list[dict]) -> list[str]:
    lines = [
        "## Where the time of a step goes",
        "",
        "One rule update (a step updates every fired rule, 16 of them when no input sits "
        "on a membership peak), timed part by part on the largest Q-set of a 30-episode "
        "paper-preset run (`benchmarks/profile.py`), in microseconds; each part is timed "
        "alone (with its own copying), so the parts can add up to more than the update:",
        "",
        "| H | Q-set | candidates | non-dominated | front | update | ND filter | "
        "closest per ray | front refresh | action selection |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['H']} | {r['q_set_size']} | {r['candidates']} | {r['non_dominated']} | "
            f"{r['front_size']} | {r['update_us']:.1f} | {r['non_dominated_us']:.1f} | "
            f"{r['closest_per_ray_us']:.1f} | {r['refresh_front_us']:.1f} | "
            f"{r['select_action_us']:.2f} |"
        )
    lines.append("")
    return lines
