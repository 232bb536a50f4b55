"""The paper's full protocol: 125 training runs (H x tau x gamma, 1000 episodes each),
run by parallel worker processes; one JSON line per finished cell, appended to --out, so
that an interrupted run resumes where it stopped.

    .venv/bin/python benchmarks/protocol.py --workers 2
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import time
from pathlib import Path

from mofql.paper import GAMMA_VALUES, H_VALUES, PAPER_SECONDS, TAU_VALUES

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
