"""The paper's full protocol: 125 training runs (H x tau x gamma, 1000 episodes each),
run by parallel worker processes; one JSON line per finished cell, appended to --out, so
that an interrupted run resumes where it stopped. The report puts each measured cell beside
the paper's table, and estimates the cells not yet run from the training throughput.

    .venv/bin/python benchmarks/protocol.py --workers 2
    .venv/bin/python -m benchmarks.run --only report
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import time
from pathlib import Path

from mofql.paper import GAMMA_VALUES, H_VALUES, PAPER_SECONDS, PAPER_TOTAL_SECONDS, TAU_VALUES

DEFAULT_OUT = Path(__file__).parent / "results" / "protocol.jsonl"


def run_cell(cell: tuple[int, float, float, int, int]) -> dict:
    from mofql.config import TrainConfig
    from mofql.train import run

    h, tau, gamma, episodes, seed = cell
    config = TrainConfig.preset(
        "paper", n_rays=h, tau=tau, gamma=gamma, episodes=episodes, seed=seed
    )
    began = time.perf_counter()
    result = run(config)
    seconds = time.perf_counter() - began
    curve = [m.global_hypervolume for m in result.metrics]
    return {
        "H": h,
        "tau": tau,
        "gamma": gamma,
        "episodes": episodes,
        "seed": seed,
        "seconds": round(seconds, 3),
        "steps": result.steps,
        "final_global_hypervolume": curve[-1],
        "global_hypervolume_every_10": curve[::10],
        "outcomes": result.outcome_counts,
    }


def finished_cells(path: Path = DEFAULT_OUT) -> dict[tuple[int, float, float], dict]:
    """The cells of `path` trained for the protocol's 1000 episodes, by (H, tau, gamma)."""
    cells = {}
    if path.exists():
        for line in path.read_text().splitlines():
            r = json.loads(line)
            if r["episodes"] == 1000:
                cells[(r["H"], r["tau"], r["gamma"])] = r
    return cells


def _tables(cells: dict, training: list[dict] | None) -> tuple[str, dict]:
    """The per-cell table beside the paper's, and the totals (measured + estimated)."""
    per_step = {r["H"]: r["us_per_step"] * 1e-6 for r in training or []}
    steps_guess = {r["H"]: r["steps_per_episode"] for r in training or []}
    lines = []
    measured = estimated = 0.0
    n_measured = 0
    for h in H_VALUES:
        lines += [
            f"\n**H = {h}** (ours s / paper s, ratio paper/ours; `~` marks an estimate)\n",
            "| gamma | " + " | ".join(f"tau = {t:g}" for t in TAU_VALUES) + " |",
            "|---|" + "---|" * len(TAU_VALUES),
        ]
        for gamma in GAMMA_VALUES:
            cells_text = []
            for tau in TAU_VALUES:
                paper = PAPER_SECONDS[(h, tau, gamma)]
                cell = cells.get((h, tau, gamma))
                if cell is not None:
                    ours = cell["seconds"]
                    measured += ours
                    n_measured += 1
                    cells_text.append(f"{ours:.0f} / {paper:.0f} ({paper / ours:.0f}x)")
                elif h in per_step:
                    ours = per_step[h] * steps_guess[h] * 1000
                    estimated += ours
                    cells_text.append(f"~{ours:.0f} / {paper:.0f} (~{paper / ours:.0f}x)")
                else:
                    cells_text.append(f"- / {paper:.0f}")
            lines.append(f"| {gamma:g} | " + " | ".join(cells_text) + " |")
    totals = {
        "measured_cells": n_measured,
        "measured_cpu_seconds": measured,
        "estimated_cpu_seconds": estimated,
    }
    return "\n".join(lines), totals


def protocol_section(cells: dict, meta: dict | None, training: list[dict] | None) -> list[str]:
    """The report's section: the measured `cells`, the rest estimated from `training` (the
    throughput rows), and the wall time of a whole run (`meta`, once one has finished)."""
    table, totals = _tables(cells, training)
    lines = [
        "## The paper's 125-cell protocol",
        "",
        'The paper\'s table "Simulation time of PEGs": 1000 training episodes for each of '
        "H in {5, 10, 20, 30, 50} x tau in {1, 2, 5, 10, 20} x gamma in "
        "{0.1, 0.3, 0.5, 0.7, 0.9}, summing to 1,069,255 s (12.4 days). Here each cell is "
        "one `mofql.train.run` of the paper preset with that H, tau, gamma "
        "(`benchmarks/protocol.py`, 2 worker processes on the 2 cores).",
        "",
    ]
    if totals["measured_cells"]:
        cpu = totals["measured_cpu_seconds"] + totals["estimated_cpu_seconds"]
        lines.append(
            f"- cells measured: {totals['measured_cells']} of 125, "
            f"{totals['measured_cpu_seconds']:.0f} s of process time"
        )
        if totals["estimated_cpu_seconds"]:
            lines.append(
                f"- cells estimated from the training throughput above (us/step x "
                f"steps/episode x 1000): {125 - totals['measured_cells']}, "
                f"{totals['estimated_cpu_seconds']:.0f} s"
            )
        lines.append(
            f"- all 125 cells: {cpu:.0f} s of process time, {PAPER_TOTAL_SECONDS / cpu:.0f}x "
            f"less than the paper's {PAPER_TOTAL_SECONDS:,.0f} s"
        )
        if meta and meta.get("wall_seconds"):
            lines.append(
                f"- wall time of the measured run with {meta['workers']} workers: "
                f"{meta['wall_seconds']:.0f} s "
                f"({meta['wall_seconds'] / 3600:.2f} h), "
                f"{PAPER_TOTAL_SECONDS / meta['wall_seconds']:.0f}x less than the paper"
            )
        lines.append("")
    elif training:
        cpu = totals["estimated_cpu_seconds"]
        lines.append(
            f"- not run yet; estimated from the training throughput: {cpu:.0f} s of process "
            f"time, about {cpu / 2:.0f} s of wall time on 2 processes, "
            f"{PAPER_TOTAL_SECONDS / cpu:.0f}x less than the paper"
        )
        lines.append("")
    lines.append(table)
    lines.append("")
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = parser.parse_args()
    done = set()
    if args.out.exists():
        for line in args.out.read_text().splitlines():
            r = json.loads(line)
            done.add((r["H"], r["tau"], r["gamma"], r["episodes"], r["seed"]))
    cells = [
        (h, tau, gamma, args.episodes, args.seed)
        for h in H_VALUES
        for tau in TAU_VALUES
        for gamma in GAMMA_VALUES
        if (h, tau, gamma, args.episodes, args.seed) not in done
    ]
    # the longest first (the paper's times as the guess), so the workers finish together
    cells.sort(key=lambda c: -PAPER_SECONDS[c[:3]])
    args.out.parent.mkdir(parents=True, exist_ok=True)
    began = time.perf_counter()
    with multiprocessing.get_context("spawn").Pool(args.workers) as pool, args.out.open("a") as out:
        for i, record in enumerate(pool.imap_unordered(run_cell, cells), 1):
            out.write(json.dumps(record) + "\n")
            out.flush()
            print(
                f"[{i}/{len(cells)}] H={record['H']} tau={record['tau']} "
                f"gamma={record['gamma']}: {record['seconds']:.1f} s "
                f"(wall so far {time.perf_counter() - began:.0f} s)",
                flush=True,
            )
    if not done:  # a whole run from scratch: its wall time is the protocol's
        meta = {"workers": args.workers, "wall_seconds": time.perf_counter() - began}
        (args.out.parent / "protocol_meta.json").write_text(json.dumps(meta))


if __name__ == "__main__":
    main()
