"""Hypervolume action selection (docs/algorithm.md, "Action selection": eqs. 10 and 11):
each action's hypervolume is normalised over the rule's actions and passed
through a softmax with temperature `tau`.

The exploration settings (`TrainConfig.exploration`, docs/algorithm.md "Exploration"):
`boltzmann` samples the paper's probabilities, `greedy` takes the most probable action,
`minmax` samples a softmax of the hypervolumes stretched per rule to [0, 1] (under the
paper's sum normalisation they differ by about 1e-3, so every tau gives a uniform choice),
and `epsilon` steers toward a preference drawn per episode, a random action with
probability epsilon."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

EXPLORATIONS = ("boltzmann", "greedy", "minmax", "epsilon")
BOLTZMANN, GREEDY, MINMAX, EPSILON = range(4)


@njit(cache=True)
def _softmax(out) -> None:
    """`out <- softmax(out)`, shifted by its largest value so that exp never overflows."""
    largest = -np.inf
    for a in range(out.shape[0]):
        largest = max(largest, out[a])
    norm = 0.0
    for a in range(out.shape[0]):
        out[a] = np.exp(out[a] - largest)
        norm += out[a]
    for a in range(out.shape[0]):
        out[a] /= norm


@njit(cache=True)
def minmax_probabilities(hypervolumes, tau: float, out) -> None:
    """`softmax(tau * (HV(l, a) - min_b HV(l, b)) / (max_b HV(l, b) - min_b HV(l, b)))`;
    uniform when the rule's hypervolumes are all equal."""
    low = np.inf
    high = -np.inf
    for a in range(hypervolumes.shape[0]):
        low = min(low, hypervolumes[a])
        high = max(high, hypervolumes[a])
    spread = high - low
    for a in range(hypervolumes.shape[0]):
        out[a] = tau * (hypervolumes[a] - low) / spread if spread > 0.0 else 0.0
    _softmax(out)


@njit(cache=True)
def softmax_probabilities(hypervolumes, tau: float, out) -> None:
    """`Pr(a | l) = softmax(tau * HV(l, a) / sum_b HV(l, b))` (docs/algorithm.md eq. 11);
    uniform when every hypervolume is zero."""
    total = 0.0
    for a in range(hypervolumes.shape[0]):
        total += hypervolumes[a]
    for a in range(hypervolumes.shape[0]):
        out[a] = tau * hypervolumes[a] / total if total > 0.0 else 0.0
    _softmax(out)


def action_probabilities(hypervolumes, tau: float, normalisation: str = "sum") -> np.ndarray:
    """`Pr(a | l)` for a rule whose actions have the given hypervolumes (each >= 0):
    normalised by their sum (`"sum"`, the paper's) or stretched to [0, 1] (`"minmax"`)."""
    array = np.asarray(hypervolumes, dtype=np.float64)
    if array.ndim != 1 or array.shape[0] == 0:
        raise ValueError(
            f"hypervolumes must be a non-empty 1-D array (one per action), got shape {array.shape}"
        )
    if not np.all(np.isfinite(array)):
        raise ValueError("hypervolumes must be finite: found NaN or infinite values")
    if np.any(array < 0):
        raise ValueError("hypervolumes must not be negative")
    tau = float(tau)
    if not math.isfinite(tau) or tau < 0:
        raise ValueError(f"tau must be a finite number >= 0, got {tau!r}")
    if normalisation not in ("sum", "minmax"):
        raise ValueError(f"normalisation must be sum or minmax, got {normalisation!r}")
    out = np.empty_like(array)
    if normalisation == "minmax":
        minmax_probabilities(array, tau, out)
    else:
        softmax_probabilities(array, tau, out)
    return out
