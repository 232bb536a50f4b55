"""Fuzzy inference of the state (docs/algorithm.md, "Fuzzy inference": eqs. 3-5).

The input `x` is one of the input sets of `INPUT_NAMES` (`TrainConfig.inputs`): the paper's
`[d_ET, d_EP, d_EO, b_E]`, or the three distances with the bearings of the target and the
pursuer (`bearings`), and of the obstacle too (`bearings_obstacle`). `mofql.game.observe`
computes it, given the set's code (`INPUT_SETS`). Each input is clipped to its interval and
fuzzified by membership functions with evenly spaced peaks: distances over
`[0, distance_max]`, the heading over `[-angle_max, angle_max]`, a bearing over `[-pi, pi]`.
A rule is one membership function per input; rule `l` of the grid is the mixed-radix number
of its membership indices (`l = ((i0 * n1 + i1) * n2 + i2) * n3 + i3` for four inputs). The
firing strength of a rule is the product of its memberships, normalised over the fired
rules.

Triangular sets (the default) have their outer two as shoulders, so the memberships of one
input sum to 1 and at most two are non-zero: at most `2^n` rules fire for `n` inputs (16
for the paper's four). Gaussian sets (an option) have `sigma` = half the spacing of the
peaks; memberships below `GAUSSIAN_CUTOFF` are treated as zero so that at most four sets
per input fire.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

TRIANGULAR = 0
GAUSSIAN = 1
MEMBERSHIP_KINDS = {"triangular": TRIANGULAR, "gaussian": GAUSSIAN}
GAUSSIAN_CUTOFF = 1e-3

# the input sets: what the evader observes (`TrainConfig.inputs`), as the codes the kernels
# read (`mofql.game.observe`), and the names of each set's inputs in order
INPUTS_PAPER = 0
INPUTS_BEARINGS = 1
INPUTS_BEARINGS_OBSTACLE = 2
INPUT_SETS = {
    "paper": INPUTS_PAPER,
    "bearings": INPUTS_BEARINGS,
    "bearings_obstacle": INPUTS_BEARINGS_OBSTACLE,
}
INPUT_NAMES = {
    "paper": ("d_ET", "d_EP", "d_EO", "b_E"),
    "bearings": ("d_ET", "d_EP", "d_EO", "beta_T", "beta_P"),
    "bearings_obstacle": ("d_ET", "d_EP", "d_EO", "beta_T", "beta_P", "beta_O"),
}
_SET_OF_CODE = {code: name for name, code in INPUT_SETS.items()}


def input_kind(name: str) -> str:
    """`distance`, `heading` or `bearing`: which interval and set count an input has."""
    if name.startswith("d_"):
        return "distance"
    return "heading" if name == "b_E" else "bearing"


def input_sets_per_input(
    inputs: str, distance_sets: int, angle_sets: int, bearing_sets: int
) -> list[int]:
    """The number of membership functions of each input of the input set `inputs`."""
    count = {"distance": distance_sets, "heading": angle_sets, "bearing": bearing_sets}
    return [count[input_kind(name)] for name in INPUT_NAMES[inputs]]


class RuleGrid(NamedTuple):
    """The rule grid: per input its interval and number of membership functions."""

    lows: np.ndarray  # (n_inputs,)
    highs: np.ndarray  # (n_inputs,)
    n_sets: np.ndarray  # (n_inputs,) int64
    kind: int  # TRIANGULAR or GAUSSIAN
    inputs: int = INPUTS_PAPER  # the input set's code (INPUT_SETS)

    @property
    def n_rules(self) -> int:
        return int(np.prod(self.n_sets))

    @property
    def input_set(self) -> str:
        """The name of the input set (a key of `INPUT_SETS`)."""
        return _SET_OF_CODE[self.inputs]

    @property
    def input_names(self) -> tuple[str, ...]:
        """The names of the inputs, in the order of `x`."""
        return INPUT_NAMES[self.input_set]

    @property
    def max_fired(self) -> int:
        per_input = 2 if self.kind == TRIANGULAR else 4
        return math.prod(min(n, per_input) for n in self.n_sets.tolist())

    def peaks(self, i: int) -> np.ndarray:
        """The peaks (centres) of input `i`'s membership functions."""
        return np.linspace(self.lows[i], self.highs[i], int(self.n_sets[i]))

    def rule_sets(self, rule: int) -> tuple[int, ...]:
        """The membership-function index per input of `rule`."""
        if not 0 <= rule < self.n_rules:
            raise ValueError(f"rule must be in [0, {self.n_rules}), got {rule}")
        indices = []
        for n in self.n_sets[::-1]:
            indices.append(rule % int(n))
            rule //= int(n)
        return tuple(reversed(indices))


def make_rule_grid(
    distance_range: tuple[float, float] = (0.0, 10.0),
    distance_sets: int = 6,
    angle_range: tuple[float, float] = (-math.pi / 4, math.pi / 4),
    angle_sets: int = 5,
    membership: str = "triangular",
    inputs: str = "paper",
    bearing_sets: int = 6,
) -> RuleGrid:
    """The rule grid (docs/algorithm.md, "Fuzzy inference") of the input set `inputs`: the
    distance inputs over `distance_range`, the heading over `angle_range`, each bearing
    over `[-pi, pi]`."""
    if membership not in MEMBERSHIP_KINDS:
        raise ValueError(
            f"membership must be one of {sorted(MEMBERSHIP_KINDS)}, got {membership!r}"
        )
    if inputs not in INPUT_SETS:
        raise ValueError(f"inputs must be one of {', '.join(INPUT_SETS)}, got {inputs!r}")
    for name, (low, high) in (("distance_range", distance_range), ("angle_range", angle_range)):
        if not (math.isfinite(low) and math.isfinite(high) and low < high):
            raise ValueError(f"{name} must be a finite interval (low < high), got {(low, high)}")
    for name, n in (
        ("distance_sets", distance_sets),
        ("angle_sets", angle_sets),
        ("bearing_sets", bearing_sets),
    ):
        if n < 2:
            raise ValueError(f"{name} must be at least 2, got {n}")
    interval = {"distance": distance_range, "heading": angle_range, "bearing": (-math.pi, math.pi)}
    kinds = [input_kind(name) for name in INPUT_NAMES[inputs]]
    lows = np.array([interval[k][0] for k in kinds], dtype=np.float64)
    highs = np.array([interval[k][1] for k in kinds], dtype=np.float64)
    n_sets = np.array(
        input_sets_per_input(inputs, distance_sets, angle_sets, bearing_sets), dtype=np.int64
    )
    return RuleGrid(lows, highs, n_sets, MEMBERSHIP_KINDS[membership], INPUT_SETS[inputs])


@njit(cache=True)
def _memberships(x, low, high, n, kind, out_index, out_value) -> int:
    """The non-zero memberships of the (clipped) input `x`; returns how many."""
    if x < low:
        x = low
    elif x > high:
        x = high
    spacing = (high - low) / (n - 1)
    if kind == TRIANGULAR:
        u = (x - low) / spacing
        k = math.floor(u)
        if k >= n - 1:
            k = n - 2
        frac = u - k
        count = 0
        if frac < 1.0:
            out_index[count] = k
            out_value[count] = 1.0 - frac
            count += 1
        if frac > 0.0:
            out_index[count] = k + 1
            out_value[count] = frac
            count += 1
        return count
    sigma = spacing / 2.0
    count = 0
    for j in range(n):
        distance = x - (low + j * spacing)
        value = math.exp(-(distance * distance) / (2.0 * sigma * sigma))
        if value >= GAUSSIAN_CUTOFF and count < 4:
            out_index[count] = j
            out_value[count] = value
            count += 1
    return count


@njit(cache=True)
def fire_rules(x, lows, highs, n_sets, kind, out_rules, out_strengths) -> int:
    """Fired rules of input `x` and their normalised firing strengths; returns how many."""
    n_inputs = x.shape[0]
    index = np.zeros((n_inputs, 4), dtype=np.int64)
    value = np.zeros((n_inputs, 4))
    counts = np.zeros(n_inputs, dtype=np.int64)
    total = 1
    for i in range(n_inputs):
        counts[i] = _memberships(x[i], lows[i], highs[i], n_sets[i], kind, index[i], value[i])
        total *= counts[i]
    digit = np.zeros(n_inputs, dtype=np.int64)
    strength_sum = 0.0
    for c in range(total):
        rule = 0
        strength = 1.0
        for i in range(n_inputs):
            rule = rule * n_sets[i] + index[i, digit[i]]
            strength *= value[i, digit[i]]
        out_rules[c] = rule
        out_strengths[c] = strength
        strength_sum += strength
        for i in range(n_inputs - 1, -1, -1):
            digit[i] += 1
            if digit[i] < counts[i]:
                break
            digit[i] = 0
    for c in range(total):
        out_strengths[c] /= strength_sum
    return total


def memberships(grid: RuleGrid, i: int, x: float) -> np.ndarray:
    """All membership degrees of input `i` at value `x` (one per membership function)."""
    out_index = np.zeros(4, dtype=np.int64)
    out_value = np.zeros(4)
    full = np.zeros(int(grid.n_sets[i]))
    count = _memberships(
        float(x), grid.lows[i], grid.highs[i], int(grid.n_sets[i]), grid.kind, out_index, out_value
    )
    full[out_index[:count]] = out_value[:count]
    return full


def fire(grid: RuleGrid, x) -> tuple[np.ndarray, np.ndarray]:
    """The rules that input `x` (one value per input of the grid's input set) fires, and
    their firing strengths (sum 1)."""
    array = np.asarray(x, dtype=np.float64)
    if array.shape != (grid.lows.shape[0],):
        raise ValueError(
            f"the input must hold {grid.lows.shape[0]} values "
            f"[{', '.join(grid.input_names)}] (inputs {grid.input_set!r}), "
            f"got shape {array.shape}"
        )
    if not np.all(np.isfinite(array)):
        raise ValueError("the input must be finite: found NaN or infinite values")
    max_fired = grid.max_fired
    rules = np.empty(max_fired, dtype=np.int64)
    strengths = np.empty(max_fired)
    count = fire_rules(array, grid.lows, grid.highs, grid.n_sets, grid.kind, rules, strengths)
    return rules[:count], strengths[:count]
