"""From a comparison's rows to what a MORL researcher reads: fronts, metrics with
intervals, the paper's trends, verdicts; written as `quality.md`, `quality.csv` and figures.

- **Return front** of a method and seed: the non-dominated mean discounted returns over
  its preferences (a controller has one point). Its hypervolume is taken from one fixed
  reference point for every method and job (`mofql.evaluation.QUALITY_REFERENCE`, near
  the returns), not from `-rmax / (1 - gamma)`, whose distance from the returns would
  swamp every difference; IGD+ against the
  non-dominated union of every method's points; sparsity and cardinality; expected
  utility over the 66 weights of the simplex lattice with step 0.1.
- **Across seeds**: the mean and a 95% percentile bootstrap interval over the seeds.
- **Outcome rates**: with 95% Wilson intervals, per row over its starts, and per method
  pooled over its seeds' episodes.
- **Trends** (the paper's trajectory claims): Spearman's rho over the 25 grid preferences
  and every seed, with a 95% bootstrap interval over those points.
"""

from __future__ import annotations

import csv
import io
import math
from collections import defaultdict
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mofql.config import TrainConfig
from mofql.evaluation import OBJECTIVES, QUALITY_REFERENCE, simplex_weights
from mofql.pareto import hypervolume, non_dominated
from mofql.quality.harness import (
    AXES,
    CLAIM_GRID,
    MAIN_SCENARIO,
    OUTCOME_NAMES,
    Comparison,
    Row,
    Settings,
    claim_label,
)
from mofql.quality.metrics import (
    Interval,
    bootstrap_interval,
    expected_utility,
    igd_plus,
    sparsity,
    spearman_interval,
    wilson_interval,
)

# the paper's trajectory claims: (name, metric of a row, angle, sign of rho the paper says)
TRENDS = (
    ("target rate against phi", "target", "phi", +1),
    ("capture rate against phi", "captured", "phi", +1),
    ("least obstacle distance against theta", "least_obstacle_distance", "theta", -1),
    ("collision rate against theta", "collision", "theta", +1),
)
FRONT_METRICS = ("hypervolume", "igd_plus", "expected_utility", "sparsity", "cardinality")


def _metric(row: Row, name: str) -> float:
    if name == "least_obstacle_distance":
        return row.mean_least_obstacle_distance
    return row.rate(name)


def _scenario(settings: Settings) -> str:
    game = settings.evaluation_config()
    edge = {
        "end": "leaving the arena ends the episode",
        "wall": "walls: the evader's position is clamped to the arena",
    }[game.arena_edge]
    return f"{game.pursuer.replace('_', '-')} pursuer, {edge}"


def _across(values: Sequence[float], seed: int = 0) -> Interval:
    low, high = bootstrap_interval(values, seed=seed)
    return Interval(float(np.mean(values)), low, high)


def _pooled_rate(rows: Sequence[Row], outcome: str) -> Interval:
    successes = sum(r.outcome_counts[outcome] for r in rows)
    trials = sum(r.starts for r in rows)
    low, high = wilson_interval(successes, trials)
    return Interval(successes / trials, low, high)


@dataclass
class Summary:
    """Everything the report says, computed once from the rows."""

    methods: list[str]  # in report order; controllers by their own names
    learning: list[str]  # the methods with preferences (and seeds)
    reference: np.ndarray  # the hypervolume reference point of every front
    below_reference: int  # mean returns that do not dominate it (they add no volume)
    union: np.ndarray  # non-dominated union of every method's points
    fronts: dict[tuple[str, int], np.ndarray]
    front_metrics: dict[tuple[str, int], dict[str, float]]
    front_intervals: dict[str, dict[str, Interval]]
    headline: dict[str, dict[str, Interval]]  # method -> name -> pooled rate
    trends: dict[str, list[tuple[str, float, float, float, int]]]
    budgets: dict[str, dict[str, float]]
    claims: dict[str, list[dict[str, Any]]]  # setting -> per value: the paper preset's cells


def _points(rows: Iterable[Row]) -> np.ndarray:
    return np.array([r.mean_discounted_return for r in rows], dtype=np.float64).reshape(-1, 3)


def _is_claim(row: Row) -> bool:
    return row.method.startswith("paper ")  # claim_label's cells: `paper gamma=0.5`


def summarise(comparison: Comparison, reference: Sequence[float] | None = None) -> Summary:
    """The standard scenario's fronts, pooled rates, trends and budgets, and the claims."""
    rows = summary_rows(comparison)
    by_method: dict[str, list[Row]] = defaultdict(list)
    for r in rows:
        by_method[r.method].append(r)
    methods = list(by_method)
    learning = [m for m in methods if any(math.isfinite(r.theta) for r in by_method[m])]
    by_seed: dict[tuple[str, int], list[Row]] = defaultdict(list)
    for r in rows:
        by_seed[r.method, r.seed].append(r)

    everything = _points(rows)
    reference_point = np.asarray(
        QUALITY_REFERENCE if reference is None else reference, dtype=np.float64
    )
    union = non_dominated(everything)
    weights = simplex_weights()
    fronts, front_metrics = {}, {}
    for key, members in by_seed.items():
        front = non_dominated(_points(members))
        fronts[key] = front
        front_metrics[key] = {
            "hypervolume": hypervolume(front, reference_point),
            "igd_plus": igd_plus(front, union),
            "expected_utility": expected_utility(front, weights),
            "sparsity": sparsity(front),
            "cardinality": float(front.shape[0]),
        }
    front_intervals = {}
    for method in methods:
        keys = [k for k in front_metrics if k[0] == method]
        front_intervals[method] = {
            name: _across([front_metrics[k][name] for k in keys]) for name in FRONT_METRICS
        }

    headline: dict[str, dict[str, Interval]] = {}
    for method in methods:
        members = by_method[method]
        if method in learning:
            axis = {label: [r for r in members if r.preference == label] for label in AXES}
            grid = [r for r in members if not r.preference.endswith(" only")]
            headline[method] = {
                "target only: target": _pooled_rate(axis["target only"], "target"),
                "obstacle only: collision": _pooled_rate(axis["obstacle only"], "collision"),
                "evade only: captured": _pooled_rate(axis["evade only"], "captured"),
                "grid: target": _pooled_rate(grid, "target"),
                "grid: collision": _pooled_rate(grid, "collision"),
                "grid: out of bounds": _pooled_rate(grid, "out_of_bounds"),
            }
        else:
            headline[method] = {
                name: _pooled_rate(members, outcome)
                for name, outcome in (
                    ("all: target", "target"),
                    ("all: captured", "captured"),
                    ("all: collision", "collision"),
                    ("all: out of bounds", "out_of_bounds"),
                )
            }

    trends = {}
    for method in learning:
        grid = [r for r in by_method[method] if not r.preference.endswith(" only")]
        results = []
        for name, metric, angle, sign in TRENDS:
            x = [getattr(r, angle) for r in grid]
            y = [_metric(r, metric) for r in grid]
            rho, low, high = spearman_interval(x, y)
            results.append((name, rho, low, high, sign))
        trends[method] = results

    budgets = {}
    for method in methods:
        members = by_method[method]
        per_seed: dict[int, set[tuple[int, int, float]]] = defaultdict(set)
        for r in members:
            # rows of one run repeat its budget; distinct runs of a seed add up
            per_seed[r.seed].add((r.train_steps, r.episodes, r.train_seconds))
        steps = [sum(s for s, _, _ in group) for group in per_seed.values()]
        seconds = [sum(t for _, _, t in group) for group in per_seed.values()]
        runs = [len(group) for group in per_seed.values()]
        budgets[method] = {
            "steps": float(np.mean(steps)),
            "seconds": float(np.mean(seconds)),
            "runs": float(np.mean(runs)),
        }
    claims = _claims(comparison, by_seed, reference_point) if comparison.settings.claims else {}
    return Summary(
        methods,
        learning,
        reference_point,
        int(np.sum(~np.all(everything > reference_point, axis=1))),
        union,
        fronts,
        front_metrics,
        front_intervals,
        headline,
        trends,
        budgets,
        claims,
    )


def _claims(
    comparison: Comparison, main: dict[tuple[str, int], list[Row]], reference: np.ndarray
) -> dict[str, list[dict[str, Any]]]:
    """Per setting of CLAIM_GRID and value: the hypervolume of the evaluated return fronts
    over the seeds, and the axis preferences' headline rates; the paper preset's own value
    is the `paper` method."""
    by_seed: dict[tuple[str, int], list[Row]] = defaultdict(list)
    for r in comparison.rows:
        if _is_claim(r):
            by_seed[r.method, r.seed].append(r)
    by_seed.update({k: v for k, v in main.items() if k[0] == "paper"})
    base = TrainConfig.preset("paper")
    out: dict[str, list[dict[str, Any]]] = {}
    for name, values in CLAIM_GRID.items():
        cells = []
        for value in values:
            label = "paper" if value == getattr(base, name) else claim_label(name, value)
            keys = sorted(k for k in by_seed if k[0] == label)
            if not keys:
                continue
            volumes = [hypervolume(non_dominated(_points(by_seed[k])), reference) for k in keys]
            members = [r for k in keys for r in by_seed[k]]
            axis = {label: [r for r in members if r.preference == label] for label in AXES}
            cells.append(
                {
                    "value": value,
                    "label": label,
                    "hypervolumes": volumes,
                    "hypervolume": _across(volumes),
                    "target only: target": _pooled_rate(axis["target only"], "target"),
                    "obstacle only: collision": _pooled_rate(axis["obstacle only"], "collision"),
                    "steps": float(np.mean([by_seed[k][0].train_steps for k in keys])),
                    "seconds": float(np.mean([by_seed[k][0].train_seconds for k in keys])),
                }
            )
        out[name] = cells
    return out


def verdict(rho: float, low: float, high: float, sign: int) -> str:
    if not (math.isfinite(low) and math.isfinite(high)):
        return "undefined (a constant side)"
    if low > 0 or high < 0:
        return "the paper's direction" if (low > 0) == (sign > 0) else "against the paper"
    return "no trend shown (interval contains 0)"


# ---------------------------------------------------------------------------------------
# the CSV
# ---------------------------------------------------------------------------------------

CSV_COLUMNS = (
    ["method", "seed", "preference", "theta", "phi", "episodes", "train_steps"]
    + ["train_seconds", "starts"]
    + [f"{o}_{part}" for o in OUTCOME_NAMES for part in ("rate", "low", "high")]
    + ["mean_least_obstacle_distance", "mean_steps"]
    + [f"return_{o}" for o in OBJECTIVES]
    + [f"discounted_return_{o}" for o in OBJECTIVES]
    + ["scenario"]
)


def csv_text(rows: Sequence[Row]) -> str:
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(CSV_COLUMNS)
    for r in rows:
        rates = []
        for outcome in OUTCOME_NAMES:
            low, high = wilson_interval(r.outcome_counts[outcome], r.starts)
            rates += [f"{r.rate(outcome):.4f}", f"{low:.4f}", f"{high:.4f}"]
        writer.writerow(
            [r.method, r.seed, r.preference, _number(r.theta), _number(r.phi), r.episodes]
            + [r.train_steps, f"{r.train_seconds:.2f}", r.starts]
            + rates
            + [f"{r.mean_least_obstacle_distance:.4f}", f"{r.mean_steps:.1f}"]
            + [f"{v:.5f}" for v in r.mean_return]
            + [f"{v:.5f}" for v in r.mean_discounted_return]
            + [r.scenario]
        )
    return out.getvalue()


def _number(value: float) -> str:
    return "" if not math.isfinite(value) else f"{value:.6f}"


# ---------------------------------------------------------------------------------------
# figures
# ---------------------------------------------------------------------------------------

OUTCOME_COLOURS = {
    "target": "#2e7d32",
    "captured": "#c62828",
    "collision": "#616161",
    "out_of_bounds": "#ef6c00",
    "timeout": "#1565c0",
}


def outcomes_figure(comparison: Comparison, summary: Summary) -> Any:
    """Per learning method, the outcome shares (mean over seeds) of every preference as
    stacked bars; beside them the controllers."""
    from mofql.plots import load_pyplot

    plt = load_pyplot()
    rows = summary_rows(comparison)
    panels = len(summary.learning) + 1
    figure, axes = plt.subplots(panels, 1, figsize=(12, 2.8 * panels + 0.6), squeeze=False)
    labels = None
    for ax, method in zip(axes[:, 0], [*summary.learning, None], strict=True):
        if method is None:
            members = [
                r for r in rows if r.method in summary.methods and r.method not in summary.learning
            ]
            names = [r.method for r in members]
            shares = {o: [r.rate(o) for r in members] for o in OUTCOME_NAMES}
            title = "full-state controllers (no preference)"
        else:
            labels = [r.preference for r in rows if r.method == method and r.seed == 0]
            names = labels
            shares = {
                o: [
                    float(
                        np.mean(
                            [r.rate(o) for r in rows if r.method == method and r.preference == p]
                        )
                    )
                    for p in labels
                ]
                for o in OUTCOME_NAMES
            }
            title = f"{method}: outcome shares per preference (mean over seeds)"
        bottom = np.zeros(len(names))
        for outcome in OUTCOME_NAMES:
            values = np.array(shares[outcome])
            ax.bar(
                range(len(names)),
                values,
                bottom=bottom,
                color=OUTCOME_COLOURS[outcome],
                label=outcome.replace("_", " "),
                width=0.8,
            )
            bottom += values
        ax.set_xticks(range(len(names)))
        ax.set_xticklabels(names, rotation=70, ha="right", fontsize=7)
        ax.set_xlim(-0.6, len(names) - 0.4)
        ax.set_ylim(0, 1)
        ax.set_ylabel("share of episodes")
        ax.set_title(title, fontsize=10, loc="left")
    handles, names = axes[0, 0].get_legend_handles_labels()
    figure.legend(handles, names, loc="upper right", ncol=len(OUTCOME_NAMES), fontsize=8)
    figure.tight_layout(rect=(0, 0, 1, 0.97))
    return figure


def fronts_figure(summary: Summary) -> Any:
    """The return fronts of every method (all seeds pooled, non-dominated per seed),
    projected on each pair of objectives, with the reference point."""
    from mofql.plots import load_pyplot

    plt = load_pyplot()
    figure, axes = plt.subplots(1, 3, figsize=(14, 4.8))
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    markers = "os^DvP*X"
    pairs = ((0, 1), (1, 2), (0, 2))
    for m, method in enumerate(summary.methods):
        points = np.vstack([f for (name, _), f in summary.fronts.items() if name == method])
        for ax, (i, j) in zip(axes, pairs, strict=True):
            ax.scatter(
                points[:, i],
                points[:, j],
                s=22,
                color=colours[m % len(colours)],
                marker=markers[m % len(markers)],
                alpha=0.75,
                label=method,
            )
    for ax, (i, j) in zip(axes, pairs, strict=True):
        ax.scatter(
            [summary.reference[i]],
            [summary.reference[j]],
            marker="x",
            color="black",
            label="HV reference",
        )
        ax.set_xlabel(f"{OBJECTIVES[i]} return (m, discounted)")
        ax.set_ylabel(f"{OBJECTIVES[j]} return (m, discounted)")
        ax.grid(alpha=0.3)
    handles, names = axes[0].get_legend_handles_labels()
    figure.legend(handles, names, loc="lower center", ncol=len(names), fontsize=8)
    figure.suptitle(
        "Evaluated return fronts (mean discounted return per preference, "
        "non-dominated per seed; every seed shown)",
        fontsize=10,
    )
    figure.tight_layout(rect=(0, 0.07, 1, 0.95))
    return figure


def claims_figure(summary: Summary) -> Any:
    """The paper's sweeps on the harness: the return-front hypervolume against each setting
    (mean over seeds, 95% bootstrap interval, every seed as a dot)."""
    from mofql.plots import load_pyplot

    plt = load_pyplot()
    figure, axes = plt.subplots(1, len(summary.claims), figsize=(4.6 * len(summary.claims), 3.8))
    for ax, (name, cells) in zip(np.atleast_1d(axes), summary.claims.items(), strict=True):
        values = [c["value"] for c in cells]
        means = [c["hypervolume"].mean for c in cells]
        low = [c["hypervolume"].mean - c["hypervolume"].low for c in cells]
        high = [c["hypervolume"].high - c["hypervolume"].mean for c in cells]
        ax.errorbar(
            values, means, yerr=[low, high], marker="o", capsize=4, label="mean of the seeds, 95%"
        )
        for c in cells:
            ax.scatter(
                [c["value"]] * len(c["hypervolumes"]),
                c["hypervolumes"],
                s=10,
                color="grey",
                alpha=0.6,
                label="one seed" if c is cells[0] else None,
            )
        ax.set_xlabel({"n_rays": "H (rays)", "gamma": "gamma", "tau": "tau (log scale)"}[name])
        ax.set_ylabel("return-front hypervolume (m³)")
        if name == "tau":
            ax.set_xscale("log")
            ax.set_xticks(values, [f"{v:g}" for v in values])
            ax.minorticks_off()
        ax.grid(alpha=0.3)
        ax.set_title(f"{name} alone from the paper preset", fontsize=10)
    handles, names = np.atleast_1d(axes)[0].get_legend_handles_labels()
    figure.legend(handles, names, loc="lower center", ncol=2, fontsize=8)
    seeds = len(next(iter(summary.claims.values()))[0]["hypervolumes"])
    figure.suptitle(
        "The paper's sweeps measured by policy: hypervolume of the evaluated return front "
        f"({seeds} seeds, held-out starts, 28 preferences, reference (-4.5, -2, -3))",
        fontsize=10,
    )
    figure.tight_layout(rect=(0, 0.08, 1, 1))
    return figure


# ---------------------------------------------------------------------------------------
# the markdown report
# ---------------------------------------------------------------------------------------


def _stream(settings: Settings) -> str:
    if settings.stream == "test":
        return "the test stream, read by this final report alone"
    return "the selection stream, on which settings are chosen"


def _planner_note(settings: Settings) -> str:
    p = settings.planner
    config = settings.mofql_config(0)
    return (
        f"- The planner (`mofql.planner`): a beam search of {p.beam} nodes per decision (at "
        f"most one per pose cell of {p.cell:g} m and {p.headings} heading bins) over the "
        f"MO-FQL run's {config.n_actions} steering actions every {config.decision_interval} "
        "steps, from the exact state with the model in hand, maximising each preference's "
        "weighted discounted return start by start"
        + (
            ", then taking per start and preference the better of its plan and the "
            "full-state controllers' plays (so it sits at or above every controller)"
            if p.controllers
            else ""
        )
        + ": a play it reports is attained, so its value approximates the attainable from "
        "below (a yardstick, not a policy)."
    )


def _baselines_budget(settings: Settings, summary: Summary) -> list[str]:
    """The MORL-Baselines agents' training budget beside the MO-FQL run's (a line, if they
    ran): decisions, what the agents count, and physics steps, what MO-FQL counts."""
    from mofql.quality.morl_baselines import METHODS

    ran = [m for m in METHODS if m in summary.budgets]
    if not ran:
        return []
    k = settings.mofql_config(0).decision_interval
    if settings.baselines_steps is None:
        decisions = "as many decisions as make the MO-FQL run's physics steps"
    else:
        decisions = f"{settings.baselines_steps:,} decisions (set by `--baselines-steps`)"
    physics = {m: summary.budgets[m]["steps"] for m in ran}
    line = (
        f"- MORL-Baselines' agents ({', '.join(ran)}): {decisions} of training per seed "
        f"each, a decision holding its steering for {k} physics steps of 0.1 s (fewer where "
        "an episode ends): "
        + ", ".join(f"{m} {steps:,.0f}" for m, steps in physics.items())
        + " physics steps"
    )
    if "mofql" in summary.budgets:
        mofql = summary.budgets["mofql"]["steps"]
        most = max(physics.values())
        if most < mofql:
            size = "a smaller budget than MO-FQL's"
        elif min(physics.values()) > mofql:
            size = "a larger budget than MO-FQL's"
        else:
            size = "about MO-FQL's budget"
        line += (
            f"; the MO-FQL run took {mofql:,.0f} physics steps: theirs is at most "
            f"{most / mofql:.0%} of it, {size}"
        )
    return [line + "."]


def _front_values(summary: Summary) -> dict[str, dict[str, list[float]]]:
    out: dict[str, dict[str, list[float]]] = defaultdict(lambda: defaultdict(list))
    for (method, _seed), values in sorted(summary.front_metrics.items()):
        for name, value in values.items():
            out[method][name].append(value)
    return out


def markdown(comparison: Comparison, summary: Summary, command: str) -> str:
    from mofql.quality.verdicts import (
        headline_lines,
        robustness_lines,
        verdict_lines,
        yardstick_lines,
    )

    s = comparison.settings
    lines = [
        "# Policy quality: MO-FQL beside what a user could use instead",
        "",
        f"Regenerate: `{command}` ({comparison.wall_time / 60:.1f} min on this machine).",
        "",
        "## What was fixed",
        "",
        f"- {s.starts} held-out starts (seed {s.start_seed}, {_stream(s)}; no training draws "
        f"from it), the same for every method; the scenario: {_scenario(s)}, no terminal "
        "bonuses in the measurement.",
        f"- {'1 seed (0)' if s.seeds == 1 else f'{s.seeds} seeds (0..{s.seeds - 1})'} per "
        "learning method; training episodes per "
        f"seed: MO-FQL {s.mofql_config(0).episodes}, the paper preset "
        f"{s.paper_config(0).episodes}.",
        *_baselines_budget(s, summary),
        "- 28 preferences: the paper's 5 x 5 grid (theta in {π/4, 3π/16, π/8, π/16, 0}, "
        "phi in {π/2, 3π/8, π/4, π/8, 0}) and evade only (π/2, 0), target only (π/2, π/2), "
        "obstacle only (0, 0).",
        f"- Every episode greedy; returns discounted by {s.discount} per 0.1 s step, for "
        "every method alike.",
        "- Hypervolume reference point (evade, target, obstacle): "
        f"({', '.join(f'{v:g}' for v in summary.reference)}), one for every front and job "
        f"({summary.below_reference} of {len(summary_rows(comparison))} mean returns do not "
        "dominate it); IGD+ "
        f"against the non-dominated union of all methods' points ({len(summary.union)} points);"
        " expected utility over the 66 weights of the simplex lattice with step 0.1.",
        f"- Training and wall times: {s.workers} processes side by side on this machine's "
        "cores, so they vary with what else runs.",
        "- Intervals: rates and per-seed metrics are means over the seeds with a 95% Student-t "
        "interval over the seeds; the rate pooled over seeds and starts (95% Wilson) stands "
        "beside it; verdicts are paired (the same starts and seeds; a two-level paired "
        "bootstrap over seeds and starts, with McNemar's exact test per seed against a "
        "controller); trends Spearman's rho over the grid's (preference, seed) points with a "
        "95% bootstrap interval.",
    ]
    if "planner" in s.methods:
        lines.append(_planner_note(s))
    if s.mofql_overrides:
        lines.append(f"- `mofql` settings changed from the defaults: `{s.mofql_overrides}`.")
    if s.evaluation_overrides:
        lines.append(
            f"- The measurement game changed from the default: `{s.evaluation_overrides}`."
        )
    lines += ["", "## Verdicts", ""]
    lines += verdict_lines(comparison, _front_values(summary))
    lines += ["", "## Methods", ""]
    lines += _methods_table(summary)
    if "morl-baselines" not in s.methods:
        lines += ["", MORL_BASELINES_NOTE]
    lines += ["", "## Outcome rates", ""]
    lines += headline_lines(comparison)
    lines += ["", "Pooled over seeds and starts (95% Wilson):", ""]
    lines += _headline_table(summary)
    yardstick = yardstick_lines(comparison)
    if yardstick:
        lines += ["", "## Against the planner", ""]
        lines += yardstick
    lines += ["", "## Return fronts", ""]
    lines += _front_table(summary)
    if s.scenarios:
        lines += ["", "## Robustness: scenarios the defaults were not tuned on", ""]
        lines += robustness_lines(comparison)
    lines += ["", "## The paper's trends", ""]
    lines += _trend_table(summary)
    if summary.claims:
        lines += ["", "## The paper's sweeps on this harness", ""]
        lines += _claims_section(summary)
    lines += [
        "",
        "## Figures",
        "",
        "![outcome shares per preference](quality/outcomes.png)",
        "",
        "![return fronts](quality/fronts.png)",
        "",
    ]
    if summary.claims:
        lines += ["![the paper's sweeps on this harness](quality/claims.png)", ""]
    return "\n".join(lines)


def summary_rows(comparison: Comparison) -> list[Row]:
    """The rows the summary reads: the standard scenario's, no claim cell."""
    return [r for r in comparison.rows if not _is_claim(r) and r.scenario == MAIN_SCENARIO]


MORL_BASELINES_NOTE = (
    "MORL-Baselines' Envelope Q-learning and GPI-LS are measured apart (they need the "
    "`baselines` extra, torch included): "
    "[quality/morl-baselines/quality.md](quality/morl-baselines/quality.md), made on "
    "today's defaults by `mofql compare --methods mofql,morl-baselines,controllers --seeds 1 "
    "--baselines-steps 50000 --stream test --final --out docs/quality/morl-baselines`: one "
    "seed, and 50,000 decisions per agent, about half the MO-FQL run's physics steps, to "
    "keep the deep agents within the hour on two CPU cores (12 minutes)."
)

METHOD_NOTES = {
    "mofql": "MO-FQL, the project's defaults: one run per seed serves every preference",
    "paper": "MO-FQL, the paper's preset (alpha 0.01)",
    "scalarised": "scalarised FQL, one run per weight vector, the MO-FQL run's steps split "
    "over the runs",
    "scalarised-each": "scalarised FQL, one run per weight vector, each run the MO-FQL run's steps",
    "envelope": "MORL-Baselines' Envelope Q-learning (a neural network conditioned on the "
    "weights), for `--baselines-steps` decisions or as many as make the MO-FQL run's "
    "physics steps",
    "gpi-ls": "MORL-Baselines' GPI-LS (a neural network conditioned on the weights, trained "
    "on the weights GPI linear support picks, acting by GPI over them), for "
    "`--baselines-steps` decisions or as many as make the MO-FQL run's physics steps, plus "
    "greedy evaluation episodes that pick the weights",
    "planner": "the yardstick: a beam search with the model, per start and preference, or a "
    "controller's play where that scores higher (planning time in CPU seconds)",
    "evade_to_target": "full state: heads for the target around the obstacle, steering "
    "away from the pursuer by a short lookahead in the model",
    "straight": "full state: always steers 0",
    "go_to_target": "full state: heads for the target, around the obstacle",
    "flee": "full state: heads away from the pursuer",
}


def _methods_table(summary: Summary) -> list[str]:
    lines = [
        "| method | what | runs per seed | training steps per seed | training time per seed |",
        "|---|---|---|---|---|",
    ]
    for method in summary.methods:
        b = summary.budgets[method]
        lines.append(
            f"| {method} | {METHOD_NOTES.get(method, '')} | {b['runs']:.0f} | "
            f"{b['steps']:,.0f} | {b['seconds']:.1f} s |"
        )
    return lines


def _headline_table(summary: Summary) -> list[str]:
    learning_cols = list(next(iter(summary.headline[m] for m in summary.learning), {}))
    lines = []
    if summary.learning:
        lines += [
            "| method | " + " | ".join(learning_cols) + " |",
            "|---|" + "---|" * len(learning_cols),
        ]
        for method in summary.learning:
            h = summary.headline[method]
            lines.append(
                f"| {method} | " + " | ".join(h[c].text(percent=True) for c in learning_cols) + " |"
            )
        lines.append("")
    others = [m for m in summary.methods if m not in summary.learning]
    if others:
        cols = list(summary.headline[others[0]])
        lines += ["| controller | " + " | ".join(cols) + " |", "|---|" + "---|" * len(cols)]
        for method in others:
            h = summary.headline[method]
            lines.append(
                f"| {method} | " + " | ".join(h[c].text(percent=True) for c in cols) + " |"
            )
    return lines


def _front_table(summary: Summary) -> list[str]:
    lines = [
        "| method | hypervolume | IGD+ (lower is better) | expected utility | sparsity | "
        "cardinality |",
        "|---|---|---|---|---|---|",
    ]
    for method in summary.methods:
        f = summary.front_intervals[method]
        lines.append(
            f"| {method} | {f['hypervolume'].text(4)} | {f['igd_plus'].text(4)} | "
            f"{f['expected_utility'].text(4)} | {f['sparsity'].text(4)} | "
            f"{f['cardinality'].text(1)} |"
        )
    return lines


def _trend_table(summary: Summary) -> list[str]:
    lines = [
        "| method | trend | paper says | Spearman rho [95%] | verdict |",
        "|---|---|---|---|---|",
    ]
    for method in summary.learning:
        for name, rho, low, high, sign in summary.trends[method]:
            lines.append(
                f"| {method} | {name} | {'rises' if sign > 0 else 'falls'} | "
                f"{rho:.2f} [{low:.2f}, {high:.2f}] | {verdict(rho, low, high, sign)} |"
            )
    return lines


# the paper's claims about its sweeps (docs/reproduction.md): the setting, what it says
CLAIMS = {
    "gamma": ("hypervolume grows with gamma", +1),
    "tau": ("hypervolume largest at tau = 2", 0),
    "n_rays": ("hypervolume grows with H", +1),
}


def _claims_section(summary: Summary) -> list[str]:
    lines = [
        "The paper's sweeps measure the *global hypervolume* of the learned Q-values, whose "
        "reference point moves with gamma; here each cell's policy is measured instead: the "
        "hypervolume of its evaluated return front (the fixed reference point above), mean "
        "and 95% bootstrap interval over the seeds, with the axis preferences' rates. Each "
        "setting varies alone from the paper preset (gamma 0.9, tau 2, H 10).",
        "",
    ]
    for name, cells in summary.claims.items():
        claim, sign = CLAIMS[name]
        lines += [
            f"**{name}** (the paper: {claim})",
            "",
            f"| {name} | return-front hypervolume | target only: target | "
            "obstacle only: collision | training steps | training time |",
            "|---|---|---|---|---|---|",
        ]
        for c in cells:
            lines.append(
                f"| {c['value']:g} | {c['hypervolume'].text(2)} | "
                f"{c['target only: target'].text(percent=True)} | "
                f"{c['obstacle only: collision'].text(percent=True)} | {c['steps']:,.0f} | "
                f"{c['seconds']:.1f} s |"
            )
        lines += ["", _claim_verdict(name, cells, sign), ""]
    return lines


def _claim_verdict(name: str, cells: list[dict[str, Any]], sign: int) -> str:
    if len(cells) < 2:
        return "Verdict: too few cells to tell."
    if sign != 0:
        x = [c["value"] for c in cells for _ in c["hypervolumes"]]
        y = [v for c in cells for v in c["hypervolumes"]]
        rho, low, high = spearman_interval(x, y)
        return (
            f"Verdict: Spearman's rho of the hypervolume against {name} over the "
            f"(value, seed) points is {rho:.2f} [{low:.2f}, {high:.2f}]: "
            f"{verdict(rho, low, high, sign)}."
        )
    means = [c["hypervolume"].mean for c in cells]
    if max(means) - min(means) <= 1e-9 * max(1.0, abs(max(means))):
        return f"Verdict: every {name} gives the same hypervolume: {name} changes nothing here."
    best = max(cells, key=lambda c: c["hypervolume"].mean)
    base = next((c for c in cells if c["label"] == "paper"), None)
    if base is None:
        return "Verdict: the paper preset's own cell is missing."
    others = [c for c in cells if c is not base]
    above = [c for c in others if base["hypervolume"].low > c["hypervolume"].high]
    return (
        f"Verdict: the largest mean is at {name} = {best['value']:g}; the paper's "
        f"{name} = {base['value']:g} lies above the interval of {len(above)} of the "
        f"{len(others)} other values."
    )


def write(
    comparison: Comparison,
    out: str | Path,
    command: str,
    reference: Sequence[float] | None = None,
    figures: bool = True,
) -> Summary:
    """Write `out/quality.md`, `out/quality.csv` and (with `figures`) `out/quality/*.png`."""
    from mofql.plots import png

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "quality.csv").write_text(csv_text(comparison.rows))  # first: the costly part
    summary = summarise(comparison, reference)
    (out / "quality.md").write_text(markdown(comparison, summary, command))
    if figures:
        (out / "quality").mkdir(exist_ok=True)
        (out / "quality" / "outcomes.png").write_bytes(png(outcomes_figure(comparison, summary)))
        (out / "quality" / "fronts.png").write_bytes(png(fronts_figure(summary)))
        if summary.claims:
            (out / "quality" / "claims.png").write_bytes(png(claims_figure(summary)))
    return summary
