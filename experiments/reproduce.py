"""Reproduce the paper's experiments through the service (issue: reproduction).

Against a running service (`make run`; MOFQL_URL, MOFQL_TOKEN), this submits the paper's
protocol as one sweep — H x tau x gamma (the paper's 125 cells) x seeds, 1000 episodes
each, the paper preset — waits with a progress bar, and writes into `--out`:

- `sweep.png`: final global hypervolume against H for each tau and for each gamma (mean and
  min-max spread over the seeds) and the wall-time table (GET /v1/sweeps/{id}/figure.png);
- `trajectories.png`, `front.png`, `curve.png`: the paper's grid of preferences, the
  learned front and the learning curve of the representative cell (`--show`), from
  GET /v1/policies/{id}/trajectories.png, /front.png and /v1/jobs/{id}/curve.png;
- `trajectories_obstacle.png`: the same grid from `OBSTACLE_START`, where the obstacle
  lies between the evader and the target (the theta trend needs the obstacle in the way);
- `synthetic.png`: the convex / plane / concave fronts (mofql.plots.synthetic_figure);
- `cells.csv`: every cell's H, tau, gamma, seed, final global hypervolume, wall time, steps;
- `time_table.md`: mean wall time per (H, tau, gamma) beside the paper's, with the ratio;
- `trends.md`: the paper's trends as paired comparisons (same other settings, same seed):
  global hypervolume, training steps and wall time at each tau against tau = 2, at each H
  against the H before, at each gamma against the gamma before;
- `selection.md`: how far the Boltzmann action selection of the representative cell's
  policy is from uniform (its actions' hypervolume spreads, the top probability per tau);
- `summary.json`: the sweep id, the settings of this run, and the per-cell numbers.

    .venv/bin/python experiments/reproduce.py                  # the full protocol, 3 seeds
    .venv/bin/python experiments/reproduce.py --quick          # a few minutes: a smoke run
The sweep is resumable: `--sweep ID` waits for (and reports) an existing sweep;
`--sweep ID --no-wait` reports the cells finished so far. `--redraw` draws the figures again
from the `summary.json` in `--out` (after the figures changed) in minutes: `sweep.png` from
its cells, and the representative cell's figures from one job of the same config, which
trains the same policy (training is deterministic; the final global hypervolume is checked
against the cell's)."""

from __future__ import annotations

import argparse
import csv
import json
import statistics
import sys
import tempfile
from collections import defaultdict
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from client import Client  # noqa: E402
from mofql import Policy, plots  # noqa: E402
from mofql.agent import QTables, agent_params, refresh_all  # noqa: E402
from mofql.paper import GAMMA_VALUES, H_VALUES, PAPER_SECONDS, TAU_VALUES  # noqa: E402
from mofql.selection import action_probabilities  # noqa: E402

# evader west of the obstacle, heading east at it and the target behind it; pursuer north
OBSTACLE_START = {"evader": {"x": 1.0, "y": 5.0, "heading": 0.0}, "pursuer": {"x": 1.0, "y": 9.0}}
QUICK = {"hs": [3, 5], "taus": [1.0, 2.0], "gammas": [0.9], "seeds": [0, 1], "episodes": 5}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "reproduction")
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--hs", type=int, nargs="+", default=list(H_VALUES))
    parser.add_argument("--taus", type=float, nargs="+", default=list(TAU_VALUES))
    parser.add_argument("--gammas", type=float, nargs="+", default=list(GAMMA_VALUES))
    parser.add_argument(
        "--show",
        type=float,
        nargs=3,
        default=[10, 2.0, 0.9],
        metavar=("H", "TAU", "GAMMA"),
        help="the cell whose policy is drawn",
    )
    parser.add_argument("--quick", action="store_true", help="a tiny grid, for a smoke run")
    parser.add_argument("--sweep", help="report an existing sweep instead of creating one")
    parser.add_argument(
        "--no-wait", action="store_true", help="with --sweep: report the cells finished so far"
    )
    parser.add_argument(
        "--redraw", action="store_true", help="draw the figures again from --out's summary.json"
    )
    parser.add_argument("--url")
    args = parser.parse_args(argv)
    if args.redraw:
        return redraw(args.out, args.url)
    if args.quick:
        args.hs, args.taus, args.gammas = QUICK["hs"], QUICK["taus"], QUICK["gammas"]
        args.seeds, args.episodes = QUICK["seeds"], QUICK["episodes"]
        args.show = [QUICK["hs"][-1], QUICK["taus"][-1], QUICK["gammas"][-1]]
    args.out.mkdir(parents=True, exist_ok=True)

    with Client(args.url, timeout=120) as mofql:
        if args.sweep is None:
            grid = {"n_rays": args.hs, "tau": args.taus, "gamma": args.gammas, "seed": args.seeds}
            sweep = mofql.sweeps.create(
                {"episodes": args.episodes}, grid, preset="paper", name="paper protocol"
            )
            print(f"sweep {sweep.id}: {len(sweep.cells)} jobs", flush=True)
        else:
            sweep = mofql.sweeps.get(args.sweep)
        if not args.no_wait:
            sweep = mofql.sweeps.wait(sweep.id)
        jobs = {cell.job_id: mofql.jobs.get(cell.job_id) for cell in sweep.cells}

        rows = []
        for cell in sweep.cells:
            config = jobs[cell.job_id].config
            rows.append(
                {
                    "job": cell.job_id,
                    "H": config["n_rays"],
                    "tau": config["tau"],
                    "gamma": config["gamma"],
                    "seed": config["seed"],
                    "status": cell.status,
                    "final_global_hypervolume": cell.final_global_hypervolume,
                    "normalised_expected_utility": (
                        cell.quality.normalised_expected_utility if cell.quality else None
                    ),
                    "wall_time_s": cell.wall_time,
                    "steps": jobs[cell.job_id].steps,
                }
            )
        with (args.out / "cells.csv").open("w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows(rows)
        (args.out / "time_table.md").write_text(time_table(rows))
        (args.out / "trends.md").write_text(trends(rows))

        mofql.figure("sweep", sweep.id, args.out / "sweep.png")
        shown = shown_cell(rows, args.show)
        if shown is not None:
            draw_policy(mofql, shown["job"], args.out, args.taus)
    (args.out / "synthetic.png").write_bytes(plots.png(plots.synthetic_figure()))
    summary = {
        "sweep": sweep.id,
        "episodes": args.episodes,
        "seeds": args.seeds,
        "hs": args.hs,
        "taus": args.taus,
        "gammas": args.gammas,
        "show": args.show,
        "cells": rows,
    }
    (args.out / "summary.json").write_text(json.dumps(summary, indent=1))
    print(f"wrote {args.out}")
    return 0


def shown_cell(rows: list[dict], show) -> dict | None:
    """The representative cell's row of the least seed, if it succeeded."""
    shown = [
        r
        for r in rows
        if (r["H"], r["tau"], r["gamma"]) == tuple(show) and r["status"] == "succeeded"
    ]
    return min(shown, key=lambda r: r["seed"]) if shown else None


def draw_policy(
    mofql: Client, job: str, out: Path, taus: list[float], cell: str | None = None
) -> None:
    """The figures and the selection table of the representative cell's policy (of job
    `job`, the sweep's job `cell` if another)."""
    for kind in ("trajectories", "front", "curve"):
        mofql.figure(kind, job, out / f"{kind}.png")
    mofql.figure("trajectories", job, out / "trajectories_obstacle.png", OBSTACLE_START)
    with tempfile.TemporaryDirectory() as tmp:
        policy = Policy.load(mofql.policies.download(job, Path(tmp) / "policy.npz"))
    (out / "selection.md").write_text(selection_table(policy, cell or job, taus))


def redraw(out: Path, url: str | None) -> int:
    """Every figure again from `out`'s summary.json: the sweep's from its cells, the
    representative cell's from one new job of its config (same policy: checked)."""
    summary = json.loads((out / "summary.json").read_text())
    rows = summary["cells"]
    cells = [
        {
            "values": {"n_rays": r["H"], "tau": r["tau"], "gamma": r["gamma"], "seed": r["seed"]},
            "hv": r["final_global_hypervolume"] if r["status"] == "succeeded" else None,
            "wall": r["wall_time_s"],
            "neu": r.get("normalised_expected_utility"),  # absent from an older summary
        }
        for r in rows
    ]
    title = f"Sweep paper protocol ({summary['sweep']})"
    figure = plots.sweep_figure(["n_rays", "tau", "gamma", "seed"], cells, title)
    (out / "sweep.png").write_bytes(plots.png(figure))
    (out / "synthetic.png").write_bytes(plots.png(plots.synthetic_figure()))
    shown = shown_cell(rows, summary["show"])
    if shown is None:
        print(f"wrote {out}/sweep.png; the representative cell did not succeed")
        return 0
    with Client(url, timeout=120) as mofql:
        config = {
            "episodes": summary["episodes"],
            "n_rays": shown["H"],
            "tau": shown["tau"],
            "gamma": shown["gamma"],
            "seed": shown["seed"],
        }
        name = (
            f"paper protocol, H = {shown['H']}, tau = {shown['tau']:g}, "
            f"gamma = {shown['gamma']:g}, seed {shown['seed']}"
        )
        job = mofql.jobs.wait(mofql.jobs.submit(config, preset="paper", name=name).id)
        hv = job.progress.global_hypervolume
        if job.status != "succeeded" or hv != shown["final_global_hypervolume"]:
            print(
                f"job {job.id} ({job.status}) is not the cell {shown['job']}: final global "
                f"hypervolume {hv} against {shown['final_global_hypervolume']}; not drawn",
                file=sys.stderr,
            )
            return 1
        draw_policy(mofql, job.id, out, summary["taus"], cell=shown["job"])
    print(f"wrote {out} (the representative cell's policy again as {job.id})")
    return 0


def time_table(rows: list[dict]) -> str:
    """Mean wall time per (H, tau, gamma) over the seeds, beside the paper's seconds; first
    the totals per H (and over all) of the cells the paper has a number for."""
    times: dict[tuple, list[float]] = defaultdict(list)
    for r in rows:
        if r["status"] == "succeeded":
            times[(r["H"], r["tau"], r["gamma"])].append(r["wall_time_s"])
    cells = [
        (h, tau, gamma, statistics.mean(values), PAPER_SECONDS.get((h, tau, gamma)))
        for (h, tau, gamma), values in sorted(times.items())
    ]

    def ratio(paper, ours):
        return f"{paper / ours:.0f}x" if paper and ours > 0 else ""

    priced = [(h, ours, paper) for h, _, _, ours, paper in cells if paper]
    groups = [(h, [c for c in priced if c[0] == h]) for h in sorted({c[0] for c in priced})]
    if len(groups) > 1:
        groups.append(("all", priced))
    lines = [
        "Totals over the cells, each cell the mean wall time of its seeds:",
        "",
        "| H | cells | ours (s) | paper (s) | paper / ours |",
        "|---|---|---|---|---|",
    ]
    for key, group in groups:
        ours, paper = sum(c[1] for c in group), sum(c[2] for c in group)
        lines.append(
            f"| {key} | {len(group)} | {ours:,.0f} | {paper:,.0f} | {ratio(paper, ours)} |"
        )
    lines += [
        "",
        "| H | tau | gamma | ours (s) | paper (s) | paper / ours |",
        "|---|---|---|---|---|---|",
    ]
    for h, tau, gamma, ours, paper in cells:
        lines.append(
            f"| {h} | {tau:g} | {gamma:g} | {ours:.1f} | {paper or ''} | {ratio(paper, ours)} |"
        )
    return "\n".join(lines) + "\n"


NEARER = (0.5, 0.2, 0.15)  # selection.md: reference points this fraction of the policy's


def selection_table(policy: Policy, job: str, taus: list[float]) -> str:
    """How far the Boltzmann selection `softmax(tau * HV / sum HV)` is from uniform in a
    trained policy: over the rules whose actions' hypervolumes differ, the spread of those
    hypervolumes and the most probable action's probability at each tau; from the policy's
    reference point R and, recomputed on the same Q-sets, from points nearer the values."""
    config = policy.config
    q = policy.tables
    n_rules, n_actions = q.hypervolumes.shape
    header = "| R | rules whose actions differ | spread / mean HV: median (max) | "
    lines = [
        f"Policy of {job} (H = {config.n_rays}, tau = {config.tau:g}, gamma = {config.gamma:g}, "
        f"seed {config.seed}, {config.episodes} episodes, {n_rules} rules). Per rule, the "
        "spread (max - min) of its actions' hypervolumes HV(l, a) relative to their mean, and "
        "the most probable action's probability, median (max) over the rules whose actions "
        f"differ (uniform: 1/{n_actions} = {1 / n_actions:.5f}). The first row is the "
        "policy's own R; the others recompute HV(l, a) of the same Q-sets from a point nearer "
        "them (points that do not dominate it add nothing).",
        "",
        header + " | ".join(f"tau = {tau:g}" for tau in taus) + " |",
        "|---" * (3 + len(taus)) + "|",
    ]
    agent = agent_params(config)
    for scale in (1.0, *NEARER):
        reference = scale * policy.reference
        if scale == 1.0:
            hv = q.hypervolumes
        else:  # the agent's own cache refresh, on a copy, from the nearer point
            nearer = QTables(*(array.copy() for array in q))
            refresh_all(nearer, agent._replace(reference=reference))
            hv = nearer.hypervolumes
        spread = hv.max(axis=1) - hv.min(axis=1)
        differ = np.nonzero(spread > 0)[0]
        cells = [", ".join(f"{x:.3g}" for x in reference), str(len(differ))]
        if len(differ) == 0:
            lines.append("| " + " | ".join(cells + [""] * (1 + len(taus))) + " |")
            continue
        relative = spread[differ] / hv[differ].mean(axis=1)
        cells.append(f"{np.median(relative):.3g} ({relative.max():.3g})")
        for tau in taus:
            best = np.array([action_probabilities(hv[rule], tau).max() for rule in differ])
            cells.append(f"{np.median(best):.5f} ({best.max():.5f})")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def paired(
    rows: list[dict], axis: str, baseline, field: str = "final_global_hypervolume"
) -> list[tuple]:
    """Per value of `axis` other than its baseline (a value, or "previous"), the relative
    differences `(v - v_base) / |v_base|` of `field` between the cells that agree on
    everything else (the other two settings and the seed); `[(value, base, differences)]`."""
    keys = ("H", "tau", "gamma", "seed")
    measured = {
        tuple(r[k] for k in keys): r[field]
        for r in rows
        if r["status"] == "succeeded" and r.get(field) is not None
    }
    values = sorted({r[axis] for r in rows})
    at = keys.index(axis)
    out = []
    for i, value in enumerate(values):
        base = values[i - 1] if baseline == "previous" else baseline
        if value == base or (baseline == "previous" and i == 0):
            continue
        differences = []
        for key, v in measured.items():
            if key[at] != value:
                continue
            other = (*key[:at], base, *key[at + 1 :])
            if other in measured and measured[other] != 0:
                differences.append((v - measured[other]) / abs(measured[other]))
        out.append((value, base, differences))
    return out


# what trends.md compares: the hypervolume (the paper's sweep figures) and the cost of a
# job (the paper's time table: its text says time is least at tau = 2 and grows with gamma)
TREND_FIELDS = (
    ("final_global_hypervolume", "Final global hypervolume"),
    ("steps", "Training steps of the job (the machine's load does not enter)"),
    ("wall_time_s", "Wall time of the job (also depends on what else the machine ran)"),
)


def trends(rows: list[dict]) -> str:
    """The paper's trends as paired comparisons: per measured field, each tau against
    tau = 2, each H and each gamma against the one before."""
    lines = [
        "Relative differences `(v - v_base) / |v_base|` over the pairs of cells that agree on "
        "the other two settings and the seed."
    ]
    for field, title in TREND_FIELDS:
        table = [
            "",
            f"{title}:",
            "",
            "| comparison | pairs | mean | min | max | larger in |",
            "|---|---|---|---|---|---|",
        ]
        for axis, baseline in (("tau", 2.0), ("H", "previous"), ("gamma", "previous")):
            for value, base, d in paired(rows, axis, baseline, field):
                if not d:
                    continue
                table.append(
                    f"| {axis} = {value:g} vs {base:g} | {len(d)} "
                    f"| {100 * statistics.mean(d):+.3f}% | {100 * min(d):+.3f}% "
                    f"| {100 * max(d):+.3f}% | {sum(x > 0 for x in d)} of {len(d)} |"
                )
        if len(table) > 5:
            lines += table
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    sys.exit(main())
