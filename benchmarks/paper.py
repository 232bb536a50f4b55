"""The paper's protocol and its table "Simulation time of PEGs", for the benchmarks: they
are the core's reproduction data, kept in `mofql.paper` (with the paper's preference grid)
and read from there by the experiments too."""

from __future__ import annotations

from mofql.paper import (
    GAMMA_VALUES,
    H_VALUES,
    PAPER_SECONDS,
    PAPER_TOTAL_SECONDS,
    TAU_VALUES,
)

__all__ = ["GAMMA_VALUES", "H_VALUES", "PAPER_SECONDS", "PAPER_TOTAL_SECONDS", "TAU_VALUES"]
