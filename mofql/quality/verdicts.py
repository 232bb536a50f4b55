"""The seed-level and paired readings of a comparison, as the report's sections print them.

- **Seed-level rates**: a learning method's rate is the mean over its seeds of each seed's
  rate on the held-out starts, with a 95% Student-t interval over the seeds
  (`metrics.seed_interval`); the rate pooled over seeds and starts with its Wilson interval
  stands beside it (it treats the same starts of every seed as independent trials, so its
  interval is too narrow for a claim about the method).
- **Paired verdicts**: a difference between two methods is measured on the same starts and
  seeds: the difference of their rates (or of a per-seed metric) with a 95% two-level paired
  bootstrap interval over seeds and starts and its p-value (`metrics.paired_difference`);
  "above" or "below" only when the interval excludes 0. Against a controller (one behaviour,
  no seeds) each seed's exact McNemar p-value on the discordant starts is given too.
- **Against the planner** (`mofql.quality.yardstick`): normalised expected utility on the
  simplex and on the served preferences, the mean regret, the target rate on winnable starts
  and the capture rate on evadable ones, over seeds.
- **Robustness**: the same headline in every scenario of the comparison, the controllers'
  and the planner's rows beside the learners'.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Sequence

import numpy as np

from mofql.game import OUTCOMES
from mofql.quality.harness import CONVERGENCE_STARTS, MAIN_SCENARIO, Comparison, Row
from mofql.quality.metrics import (
    Interval,
    PairedDifference,
    mcnemar,
    paired_difference,
    seed_interval,
    wilson_interval,
)
from mofql.quality.yardstick import seed_scores
from mofql.scenarios import SCENARIOS

# the axis preferences' headline: (column, preference, outcome)
AXIS_RATES = (
    ("target only: target", "target only", "target"),
    ("obstacle only: collision", "obstacle only", "collision"),
    ("evade only: captured", "evade only", "captured"),
)
PLANNER = "planner"
# the controllers a learner's rates are held against, in this order (the ones present)
RIVALS = ("go_to_target", "evade_to_target")


def over_seeds(values: Sequence[float], rate: bool = False) -> Interval:
    """The mean of per-seed values and its 95% Student-t interval over the seeds; a `rate`'s
    interval clipped to [0, 1] (with few seeds the t interval can pass either end)."""
    mean, low, high = seed_interval([v for v in values if math.isfinite(v)])
    if rate:
        low, high = max(low, 0.0), min(high, 1.0)
    return Interval(mean, low, high)


class Table:
    """One scenario's rows by method and seed, with each row's per-start outcomes."""

    def __init__(self, comparison: Comparison, scenario: str) -> None:
        self.scenario = scenario
        self.rows: dict[str, dict[int, list[Row]]] = defaultdict(lambda: defaultdict(list))
        for r in comparison.rows:
            if r.scenario == scenario and not r.method.startswith("paper "):
                self.rows[r.method][r.seed].append(r)

    @property
    def methods(self) -> list[str]:
        return list(self.rows)

    def is_learner(self, method: str) -> bool:
        return method != PLANNER and any(math.isfinite(r.theta) for r in self._first(method))

    def _first(self, method: str) -> list[Row]:
        return next(iter(self.rows[method].values()))

    def has_preferences(self, method: str) -> bool:
        return any(math.isfinite(r.theta) for r in self._first(method))

    def indicators(self, method: str, preference: str, outcome: str) -> np.ndarray:
        """`(seeds, S)`: whether each seed's episode from each start ends in `outcome`, at
        `preference` (a controller: its one behaviour)."""
        code = OUTCOMES.index(outcome)
        out = []
        for members in self.rows[method].values():
            (row,) = (
                [r for r in members if r.preference == preference]
                if self.has_preferences(method)
                else members
            )
            out.append(row.start_outcomes == code)
        return np.array(out)

    def rate(self, method: str, preference: str, outcome: str) -> tuple[Interval, Interval]:
        """`(seed-level mean and t interval, pooled rate and Wilson interval)`."""
        hits = self.indicators(method, preference, outcome)
        low, high = wilson_interval(int(hits.sum()), hits.size)
        seed_level = over_seeds(list(hits.mean(axis=1)), rate=True)
        return seed_level, Interval(float(hits.mean()), low, high)


def _points(value: float) -> str:
    return f"{100 * value:+.1f}"


def _difference_text(d: PairedDifference, unit: str = "points") -> str:
    if unit == "points":
        body = f"{_points(d.difference)} points [{_points(d.low)}, {_points(d.high)}]"
    else:
        body = f"{d.difference:+.3f} [{d.low:+.3f}, {d.high:+.3f}]"
    word = {"above": "above", "below": "below", "level": "no difference shown"}[d.verdict]
    seeds = "1 seed" if d.seeds == 1 else f"{d.seeds} seeds"
    test = (
        f"paired bootstrap over {seeds} and {d.units} starts"
        if d.units > 1
        else f"paired bootstrap over {seeds}"
    )
    return f"{body} ({test}, p = {d.p_value:.3f}): {word}"


def _pair(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Both `(seeds, S)`: a controller's single row repeated for every seed of the other."""
    if b.shape[0] == 1 and a.shape[0] > 1:
        b = np.repeat(b, a.shape[0], axis=0)
    if a.shape[0] == 1 and b.shape[0] > 1:
        a = np.repeat(a, b.shape[0], axis=0)
    return a, b


def rate_verdict(table: Table, method: str, other: str, preference: str, outcome: str) -> str:
    """`method`'s rate of `outcome` at `preference` against `other`'s on the same starts."""
    a = table.indicators(method, preference, outcome)
    other_preference = preference if table.has_preferences(other) else "full state"
    b = table.indicators(other, other_preference, outcome)
    seed_level, _ = table.rate(method, preference, outcome)
    other_level, _ = table.rate(other, other_preference, outcome)
    a, b = _pair(a, b)
    d = paired_difference(a.astype(float), b.astype(float))
    what = {"target": "reaches the target", "captured": "is captured", "collision": "collides"}
    line = (
        f"- {method}, {preference}, {what.get(outcome, outcome)} in "
        f"{seed_level.text(percent=True)} of episodes (over seeds); {other}"
        f"{'' if other_preference == preference else ' (full state)'} "
        f"{other_level.text(percent=True)}: {_difference_text(d)}"
    )
    if not table.has_preferences(other):
        p_values = [mcnemar(a[s], b[s]).p_value for s in range(a.shape[0])]
        line += "; McNemar per seed p = " + ", ".join(f"{p:.3g}" for p in p_values)
    return line + "."


def metric_verdict(name: str, method: str, other: str, a: list[float], b: list[float]) -> str:
    """A per-seed metric of two learners, seeds paired by their index."""
    n = min(len(a), len(b))
    d = paired_difference(np.reshape(a[:n], (n, 1)), np.reshape(b[:n], (n, 1)))
    return (
        f"- {method}'s {name} {over_seeds(a).text(3)} against {other}'s "
        f"{over_seeds(b).text(3)}: {_difference_text(d, unit='value')}."
    )


def verdict_lines(
    comparison: Comparison, front_values: dict[str, dict[str, list[float]]]
) -> list[str]:
    """Every verdict of the standard scenario, each with its paired test. `front_values`:
    per method and front metric, the value of each seed (the report's fronts)."""
    table = Table(comparison, MAIN_SCENARIO)
    learners = [m for m in table.methods if table.is_learner(m)]
    rivals = [m for m in RIVALS if m in table.rows]
    scores = seed_scores(comparison, MAIN_SCENARIO)
    lines = []
    for method in learners:
        for rival in rivals:
            lines.append(rate_verdict(table, method, rival, "target only", "target"))
        for rival in rivals[-1:]:
            lines.append(rate_verdict(table, method, rival, "evade only", "captured"))
            lines.append(rate_verdict(table, method, rival, "obstacle only", "collision"))
    for method in learners:
        if method.startswith("scalarised") or "scalarised" not in learners:
            continue
        for metric, label in (("hypervolume", "return-front hypervolume"), ("igd_plus", "IGD+")):
            lines.append(
                metric_verdict(
                    label,
                    method,
                    "scalarised",
                    front_values[method][metric],
                    front_values["scalarised"][metric],
                )
            )
        if scores:
            lines.append(
                metric_verdict(
                    "normalised expected utility (served preferences)",
                    method,
                    "scalarised",
                    scores[method]["neu_served"],
                    scores["scalarised"]["neu_served"],
                )
            )
    return lines


YARDSTICK_COLUMNS = (
    ("neu_simplex", "NEU, 66 simplex weights", False),
    ("neu_served", "NEU, 28 served preferences", False),
    ("regret", "mean regret (m, discounted)", False),
    ("target_on_winnable", "target only: target, on winnable starts", True),
    ("capture_on_evadable", "evade only: captured, on evadable starts", True),
)


def yardstick_lines(comparison: Comparison) -> list[str]:
    """The standard scenario's table against the planner, one row per method."""
    scores = seed_scores(comparison, MAIN_SCENARIO)
    stick = comparison.yardsticks.get(MAIN_SCENARIO)
    if not scores or stick is None:
        return []
    starts = len(stick.winnable)
    lines = [
        f"The planner finds the target reachable from {int(stick.winnable.sum())} of the "
        f"{starts} starts (*winnable*) and escapes capture from {int(stick.evadable.sum())} "
        f"(*evadable*; an escape may be reaching the target, which ends the game). Planning "
        f"took {stick.seconds + _planner_seconds(comparison, MAIN_SCENARIO):.0f} CPU seconds "
        "for this scenario." + _convergence_text(stick.convergence),
        "",
        "| method | " + " | ".join(label for _, label, _ in YARDSTICK_COLUMNS) + " |",
        "|---|" + "---|" * len(YARDSTICK_COLUMNS),
    ]
    for method, values in scores.items():
        cells = []
        for key, _, percent in YARDSTICK_COLUMNS:
            finite = [v for v in values.get(key, []) if math.isfinite(v)]
            cells.append(
                over_seeds(finite, rate=percent).text(3, percent=percent) if finite else "—"
            )
        lines.append(f"| {method} | " + " | ".join(cells) + " |")
    return lines


def _convergence_text(convergence: dict[int, float]) -> str:
    if not convergence:
        return ""
    widths = sorted(convergence)
    scores = " / ".join(f"{convergence[w]:.4f}" for w in widths)
    return (
        f" How far from converged: on {CONVERGENCE_STARTS} of the starts, beams of "
        f"{' / '.join(str(w) for w in widths)} nodes plan mean scalarised returns (over the 28 "
        f"preferences) of {scores}."
    )


def _planner_seconds(comparison: Comparison, scenario: str) -> float:
    rows = [r for r in comparison.rows if r.method == PLANNER and r.scenario == scenario]
    return rows[0].train_seconds if rows else 0.0


def headline_lines(comparison: Comparison) -> list[str]:
    """The standard scenario's axis rates: over seeds, with the pooled figure beside."""
    table = Table(comparison, MAIN_SCENARIO)
    header = [label for label, _, _ in AXIS_RATES]
    lines = [
        "| method | " + " | ".join(f"{h} (over seeds) | pooled" for h in header) + " |",
        "|---|" + "---|---|" * len(header),
    ]
    for method in table.methods:
        cells = []
        for _, preference, outcome in AXIS_RATES:
            pref = preference if table.has_preferences(method) else "full state"
            seed_level, pooled = table.rate(method, pref, outcome)
            cells += [seed_level.text(percent=True), pooled.text(percent=True)]
        lines.append(f"| {method} | " + " | ".join(cells) + " |")
    return lines


PLANNER_ROWS_NOTE = (
    "The planner's rows are its return-maximising plays, one per preference: with returns "
    "discounted, the best target-only play may be captured just short of a target it could "
    "reach. What is attainable is in each scenario's line: *winnable*, the starts on which a "
    "search that rewards reaching the target reaches it, and *evadable*, those on which a "
    "search that penalises capture escapes it; both searches, like every row of the planner, "
    "keep a controller's play where it scores higher."
)


def robustness_lines(comparison: Comparison) -> list[str]:
    """One table per scenario: the axis rates over seeds and the NEU on the served
    preferences, every method, with the planner's decisions."""
    lines: list[str] = [PLANNER_ROWS_NOTE, ""] if PLANNER in comparison.settings.methods else []
    for scenario in comparison.settings.all_scenarios:
        table = Table(comparison, scenario)
        if not table.rows:
            continue
        described = SCENARIOS[scenario]
        stick = comparison.yardsticks.get(scenario)
        scores = seed_scores(comparison, scenario)
        lines += [
            f"**{scenario}**: {described.pursuer.replace('_', ' ')} pursuer at "
            f"{described.pursuer_speed:g} m/s, {described.starts} starts"
            + (
                f"; winnable {int(stick.winnable.sum())}, evadable {int(stick.evadable.sum())} "
                f"of {len(stick.winnable)} starts"
                if stick is not None
                else ""
            ),
            "",
            "| method | " + " | ".join(label for label, _, _ in AXIS_RATES) + " | NEU, served |",
            "|---|" + "---|" * (len(AXIS_RATES) + 1),
        ]
        for method in table.methods:
            cells = []
            for _, preference, outcome in AXIS_RATES:
                pref = preference if table.has_preferences(method) else "full state"
                cells.append(table.rate(method, pref, outcome)[0].text(percent=True))
            if method == PLANNER:
                cells.append("1 (by definition)")
            elif scores:
                cells.append(over_seeds(scores[method]["neu_served"]).text(3))
            else:
                cells.append("—")
            lines.append(f"| {method} | " + " | ".join(cells) + " |")
        lines.append("")
    return lines
