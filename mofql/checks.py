"""Checks of single values shared by the validated records of the core (`TrainConfig`,
`Scenario`): each returns the value in canonical form or raises a `ValueError` naming it."""

from __future__ import annotations

import math
from typing import Any

import numpy as np


def finite_number(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise ValueError(f"{name} must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return value
