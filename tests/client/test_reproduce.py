"""experiments/reproduce.py end to end on a tiny grid against the real service."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow  # runs the reproduction scripts

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "experiments" / "reproduce.py"


def _reproduce():
    """experiments/reproduce.py as a module (it is a script, not a package)."""
    sys.path.insert(0, str(ROOT / "experiments"))
    try:
        import reproduce
    finally:
        sys.path.remove(str(ROOT / "experiments"))
    return reproduce


def _script(service, out, *args: str) -> subprocess.CompletedProcess:
    """experiments/reproduce.py `args` against the service, writing into `out`."""
    return subprocess.run(
        [sys.executable, str(SCRIPT), *args, "--out", str(out), "--url", service.url],
        env=os.environ,
        capture_output=True,
        text=True,
        timeout=300,
    )


def test_the_reproduction_script_writes_every_figure_and_table(service, tmp_path):
    out = tmp_path / "reproduction"
    done = _script(service, out, "--quick")
    assert done.returncode == 0, done.stderr
    for name in ("sweep", "trajectories", "trajectories_obstacle", "front", "curve", "synthetic"):
        assert (out / f"{name}.png").read_bytes()[:4] == b"\x89PNG", name
    with (out / "cells.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 8 and {r["status"] for r in rows} == {"succeeded"}
    assert {(r["H"], r["tau"], r["seed"]) for r in rows} == {
        (h, t, s) for h in ("3", "5") for t in ("1.0", "2.0") for s in ("0", "1")
    }
    table = (out / "time_table.md").read_text().splitlines()
    paper_row = next(line for line in table if line.startswith("| 5 | 1 | 0.9 |"))
    assert paper_row.split("|")[5].strip() == "1702.0"  # the paper's seconds for that cell
    assert paper_row.rstrip(" |").endswith("x")
    trends = (out / "trends.md").read_text()
    assert "| tau = 1 vs 2 | 4 |" in trends and "| H = 5 vs 3 | 4 |" in trends
    assert "gamma =" not in trends  # one gamma: nothing to compare
    selection = (out / "selection.md").read_text()
    assert "| tau = 1 | tau = 2 |" in selection and selection.count("\n| -") == 4
    summary = json.loads((out / "summary.json").read_text())
    assert summary["sweep"].startswith("sweep_") and len(summary["cells"]) == 8

    # --redraw: the sweep's figure from summary.json, the policy's from one new job of the
    # representative cell's config: the same policy, so the same figures and table
    drawn = {
        name: (out / name).read_bytes()
        for name in ("sweep.png", "trajectories.png", "trajectories_obstacle.png", "front.png")
    }
    selection_before = (out / "selection.md").read_text()
    for name in drawn:
        (out / name).unlink()
    redone = _script(service, out, "--redraw")
    assert redone.returncode == 0, redone.stderr
    assert "the representative cell's policy again as job_" in redone.stdout
    # (the figures' bytes compared as a flag: pytest's diff of two PNGs' bytes takes hours)
    redrawn = [name for name, before in drawn.items() if (out / name).read_bytes() != before]
    assert not redrawn, f"drawn differently by --redraw: {redrawn}"
    assert (out / "selection.md").read_text() == selection_before


def test_trends_pair_cells_that_differ_in_one_setting_only():
    reproduce = _reproduce()

    def hv(h, tau, gamma, seed):  # grows with H, peaks at tau = 2, seed noise
        return (1 + 0.01 * h) * (2 - abs(tau - 2) / 10) * gamma + 0.001 * seed

    rows = [
        {
            "H": h,
            "tau": t,
            "gamma": g,
            "seed": s,
            "status": "succeeded",
            "final_global_hypervolume": hv(h, t, g, s),
            "steps": 50_000 + 1000 * h,  # grows with H only
        }
        for h in (5, 10)
        for t in (1.0, 2.0, 5.0)
        for g in (0.5, 0.9)
        for s in (0, 1)
    ]
    rows.append({**rows[0], "seed": 7, "status": "running", "final_global_hypervolume": None})
    by_tau = {value: d for value, base, d in reproduce.paired(rows, "tau", 2.0)}
    assert sorted(by_tau) == [1.0, 5.0] and all(len(d) == 8 for d in by_tau.values())
    assert all(x < 0 for d in by_tau.values() for x in d)  # tau = 2 is the best everywhere
    ((value, base, d),) = reproduce.paired(rows, "H", "previous")
    assert (value, base) == (10, 5) and len(d) == 12 and all(x > 0 for x in d)
    table = reproduce.trends(rows)
    assert "Wall time" not in table  # no row has one
    hv_part, steps_part = table.split("Training steps")
    assert "| tau = 1 vs 2 | 8 |" in hv_part and "| 0 of 8 |" in hv_part
    assert "| H = 10 vs 5 | 12 |" in hv_part and "| 12 of 12 |" in hv_part
    assert "| tau = 1 vs 2 | 8 | +0.000% |" in steps_part and "| 0 of 8 |" in steps_part
    assert "| H = 10 vs 5 | 12 | +9.091% |" in steps_part  # 60000 / 55000 - 1


def test_time_table_gives_each_cells_mean_over_seeds_and_the_totals_beside_the_paper():
    reproduce = _reproduce()
    from mofql.paper import PAPER_SECONDS

    def row(h, tau, seed, wall, status="succeeded"):
        return {
            "H": h,
            "tau": tau,
            "gamma": 0.9,
            "seed": seed,
            "status": status,
            "wall_time_s": wall,
        }

    rows = [row(5, 1.0, 0, 10.0), row(5, 1.0, 1, 20.0), row(10, 2.0, 0, 30.0)]
    rows.append(row(10, 2.0, 1, 999.0, status="failed"))  # not counted
    lines = reproduce.time_table(rows).splitlines()
    paper5, paper10 = PAPER_SECONDS[(5, 1.0, 0.9)], PAPER_SECONDS[(10, 2.0, 0.9)]
    assert f"| 5 | 1 | 15 | {paper5:,.0f} | {paper5 / 15:.0f}x |" in lines
    assert f"| 10 | 1 | 30 | {paper10:,.0f} | {paper10 / 30:.0f}x |" in lines
    total = paper5 + paper10
    assert f"| all | 2 | 45 | {total:,.0f} | {total / 45:.0f}x |" in lines
    assert f"| 5 | 1 | 0.9 | 15.0 | {paper5} | {paper5 / 15:.0f}x |" in lines
    assert f"| 10 | 2 | 0.9 | 30.0 | {paper10} | {paper10 / 30:.0f}x |" in lines


def test_selection_table_reports_how_far_the_action_choice_is_from_uniform():
    from mofql import Policy, TrainConfig
    from mofql.agent import initial_tables
    from mofql.selection import action_probabilities

    reproduce = _reproduce()
    config = TrainConfig(n_rays=3)
    tables = initial_tables(config)  # every Q-set the one point (0, 0, 0)
    table_1 = [72.0, 315.0, 78.0, 432.0, 160.0, 14.0, 100.0]  # the paper's Table 1, and one
    tables.hypervolumes[5] = table_1
    policy = Policy(config, tables)
    text = reproduce.selection_table(policy, "job_x", [1.0, 20.0])
    assert "uniform: 1/7 = 0.14286" in text
    rows = [line for line in text.splitlines() if line.startswith("| -")]
    assert len(rows) == 1 + len(reproduce.NEARER)
    own = rows[0].split(" | ")
    top1, top20 = (action_probabilities(table_1, tau).max() for tau in (1.0, 20.0))
    assert own[1] == "1" and top20 > 0.8  # only rule 5 differs, and tau = 20 is near greedy
    assert own[-2:] == [f"{top1:.5f} ({top1:.5f})", f"{top20:.5f} ({top20:.5f}) |"]
    # recomputed from nearer points, the Q-sets (all equal) give equal hypervolumes
    assert all(row.split(" | ")[1] == "0" for row in rows[1:])
