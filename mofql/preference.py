"""The preference angles `(theta, phi)`, checked in one place for the core, the service and
the command line, and the three axis preferences by name.

A preference is two angles in [0, pi/2] whose ray has the direction `(sin theta cos phi,
sin theta sin phi, cos theta)` over the objectives (evade, target, obstacle)
(docs/algorithm.md eq. 12). An angle at most `ANGLE_TOLERANCE` outside that range is taken
as the bound it is near, so that pi/2 typed as 1.571 or 1.5708 means pi/2; one further out
is refused, saying so.

Plain math and numpy: the command line checks its flags without loading the learner."""

from __future__ import annotations

import math
import numbers
from typing import Any

import numpy as np

HALF_PI = math.pi / 2
# how far outside [0, pi/2] an angle is still taken as the bound (rad; 0.057 degrees):
# pi/2 rounded to 3 decimals, 1.571, is 2.0e-4 above it
ANGLE_TOLERANCE = 1e-3
LOWEST, HIGHEST = -ANGLE_TOLERANCE, HALF_PI + ANGLE_TOLERANCE  # what is accepted
ANGLE_RULE = (
    f"an angle in [0, pi/2] (pi/2 = {HALF_PI:.7f}; up to {ANGLE_TOLERANCE:g} rad outside "
    "it is taken as the bound)"
)
# the axis preferences, the simplex's vertices, as (theta, phi): each asks for one
# objective alone
AXES: dict[str, tuple[float, float]] = {
    "evade": (HALF_PI, 0.0),
    "target": (HALF_PI, HALF_PI),
    "obstacle": (0.0, 0.0),
}


def angle(value: Any, name: str) -> float:
    """`value` as a preference angle: a real number in [0, pi/2], one within
    `ANGLE_TOLERANCE` outside it snapped to the bound; else a `ValueError` naming `name`."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name} must be {ANGLE_RULE}, got {value!r}")
    number = float(value)
    if not LOWEST <= number <= HIGHEST:  # NaN fails both comparisons
        raise ValueError(f"{name} must be {ANGLE_RULE}, got {value!r}")
    return min(max(number, 0.0), HALF_PI)


def angles(values: Any, name: str) -> np.ndarray:
    """`angle` of every element of the 1-D array `values`; the `ValueError` names the first
    bad one by its index (`theta 3 must be ...`)."""
    array = np.asarray(values, dtype=np.float64)
    good = (array >= LOWEST) & (array <= HIGHEST)
    if not good.all():
        index = int(np.argmin(good))
        raise ValueError(f"{name} {index} must be {ANGLE_RULE}, got {float(array[index])!r}")
    return np.clip(array, 0.0, HALF_PI)


def axis(name: str) -> tuple[float, float]:
    """The `(theta, phi)` of the axis preference `name` (evade, target or obstacle)."""
    if name not in AXES:
        raise ValueError(f"a named preference is one of {', '.join(AXES)}, got {name!r}")
    return AXES[name]
