"""experiments/reproduce.py end to end on a tiny grid against the real service."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_the_reproduction_script_writes_every_figure_and_table(service, tmp_path):
    out = tmp_path / "reproduction"
    done = subprocess.run(
        [
            sys.executable,
            str(ROOT / "experiments" / "reproduce.py"),
            "--quick",
            "--out",
            str(out),
            "--url",
            service.url,
        ],
        env=os.environ,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    for name in ("sweep", "trajectories", "front", "curve", "synthetic"):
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
    summary = json.loads((out / "summary.json").read_text())
    assert summary["sweep"].startswith("sweep_") and len(summary["cells"]) == 8
