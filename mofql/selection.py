"""Hypervolume action selection (SPEC section 4; paper eqs. HV-computer, HV-normalize,
Pr-softmax): each action's hypervolume is normalised over the rule's actions and passed
through a softmax with temperature `tau`."""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def _action_probabilities(hypervolumes, tau: float, out) -> None:
    """`Pr(a | l) = softmax(tau * HV(l, a) / sum_b HV(l, b))` (paper eqs. HV-normalize,
    Pr-softmax); uniform when every hypervolume is zero."""
    total = 0.0
    for a in range(hypervolumes.shape[0]):
        total += hypervolumes[a]
    largest = -np.inf
    for a in range(hypervolumes.shape[0]):
        out[a] = tau * hypervolumes[a] / total if total > 0.0 else 0.0
        largest = max(largest, out[a])
    norm = 0.0
    for a in range(hypervolumes.shape[0]):
        out[a] = np.exp(out[a] - largest)
        norm += out[a]
    for a in range(hypervolumes.shape[0]):
        out[a] /= norm


def action_probabilities(hypervolumes, tau: float) -> np.ndarray:
    """`Pr(a | l)` for a rule whose actions have the given hypervolumes (each >= 0)."""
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
    out = np.empty_like(array)
    _action_probabilities(array, tau, out)
    return out
