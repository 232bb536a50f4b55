"""The metrics a multi-objective RL study reports, with their confidence intervals.

Pure numpy. Every objective is maximised. Each function validates its input and raises
`ValueError` on wrong shapes, non-finite values or empty input where it has no meaning.

- `wilson_interval(successes, trials)`: Wilson score interval of a binomial proportion
  (outcome rates: capture, reach, collision).
- `bootstrap_interval(values, statistic)`: percentile bootstrap of a statistic of a sample.
- `spearman(x, y)`, `spearman_interval(x, y)`: Spearman's rank correlation and its pairs
  bootstrap.
- `igd_plus(front, reference_set)`: IGD+ (Ishibuchi et al. 2015), for maximisation.
- `sparsity(front)`, `expected_utility(front, weights)`: as MORL-Baselines defines them
  (`morl_baselines/common/performance_indicators.py`), so numbers compare with papers that
  use it.
- `cardinality(front)`: the number of points.

Hypervolume and non-dominated filtering are `mofql.pareto.hypervolume` and
`mofql.pareto.non_dominated`.
"""

from __future__ import annotations

import math
import numbers
import statistics
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

# Bootstrap resamples and pairwise distances are built in blocks of about this many
# elements, so that memory stays bounded (tens of MB) whatever the sample size.
_BLOCK_ELEMENTS = 1 << 21


# ---------------------------------------------------------------------------------------
# validation
# ---------------------------------------------------------------------------------------


def _check_int(value: Any, name: str, minimum: int) -> int:
    # bool is an int subclass; True as a count is always a mistake
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ValueError(f"{name} must be an integer, got {value!r}")
    if value < minimum:
        raise ValueError(f"{name} must be at least {minimum}, got {value!r}")
    return int(value)


def _check_confidence(confidence: Any) -> float:
    if isinstance(confidence, bool) or not isinstance(confidence, numbers.Real):
        raise ValueError(f"confidence must be a number in (0, 1), got {confidence!r}")
    value = float(confidence)
    if not 0.0 < value < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")
    return value


def _as_sample(values: ArrayLike, name: str, minimum: int = 1) -> np.ndarray:
    try:
        array = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{name} must be a 1-D array of numbers: {error}") from None
    if array.ndim != 1:
        raise ValueError(f"{name} must be a 1-D array, got shape {array.shape}")
    if array.shape[0] < minimum:
        raise ValueError(f"{name} needs at least {minimum} value(s), got {array.shape[0]}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be finite: found NaN or infinite values")
    return array


def _as_set(points: ArrayLike, name: str, allow_empty: bool = False) -> np.ndarray:
    try:
        array = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{name} must be an (n, d) array of numbers: {error}") from None
    if array.size == 0 and allow_empty and array.ndim <= 2:
        # `[]` has shape (0,): an empty set whose dimension nothing fixes
        return array.reshape(0, array.shape[1] if array.ndim == 2 else 0)
    if array.ndim != 2 or array.shape[1] < 1:
        raise ValueError(f"{name} must be an (n, d) array of points, got shape {array.shape}")
    if array.shape[0] == 0:
        raise ValueError(f"{name} must hold at least one point")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be finite: found NaN or infinite values")
    return array


def _check_dimensions(a: np.ndarray, b: np.ndarray, name_a: str, name_b: str) -> None:
    if a.shape[1] != b.shape[1]:
        raise ValueError(
            f"{name_a} and {name_b} must have the same number of objectives, "
            f"got {a.shape[1]} and {b.shape[1]}"
        )


def _percentiles(estimates: np.ndarray, confidence: float) -> tuple[float, float]:
    tail = (1.0 - confidence) / 2.0
    low, high = np.quantile(estimates, [tail, 1.0 - tail])
    return float(low), float(high)


def _block_rows(n: int, resamples: int) -> int:
    return max(1, min(resamples, _BLOCK_ELEMENTS // max(n, 1)))


# ---------------------------------------------------------------------------------------
# intervals
# ---------------------------------------------------------------------------------------


def wilson_interval(successes: int, trials: int, confidence: float = 0.95) -> tuple[float, float]:
    """The Wilson score interval `(low, high)` of a binomial proportion: the `p` with
    `|p_hat - p| <= z sqrt(p (1 - p) / n)`, `p_hat = successes / trials`, `z` the normal
    quantile at `1 - (1 - confidence) / 2`; in closed form

        (p_hat + z^2/(2n) -+ z sqrt(p_hat (1 - p_hat)/n + z^2/(4n^2))) / (1 + z^2/n).

    Unlike the normal (Wald) interval it is never empty at 0 or n successes and stays in
    [0, 1]."""
    trials = _check_int(trials, "trials", 1)
    successes = _check_int(successes, "successes", 0)
    if successes > trials:
        raise ValueError(f"successes ({successes}) cannot exceed trials ({trials})")
    confidence = _check_confidence(confidence)
    z = statistics.NormalDist().inv_cdf(1.0 - (1.0 - confidence) / 2.0)
    n = float(trials)
    p_hat = successes / n
    z2 = z * z
    denominator = 1.0 + z2 / n
    centre = (p_hat + z2 / (2.0 * n)) / denominator
    half_width = z * math.sqrt(p_hat * (1.0 - p_hat) / n + z2 / (4.0 * n * n)) / denominator
    # at 0 (n) successes the lower (upper) bound is exactly 0 (1), but rounding lands a hair
    # off it, and then the interval would not contain p_hat itself
    low = 0.0 if successes == 0 else max(0.0, centre - half_width)
    high = 1.0 if successes == trials else min(1.0, centre + half_width)
    return low, high


def bootstrap_interval(
    values: ArrayLike,
    statistic: Callable[..., Any] = np.mean,
    confidence: float = 0.95,
    resamples: int = 10_000,
    seed: int = 0,
) -> tuple[float, float]:
    """The percentile bootstrap interval `(low, high)` of `statistic` of the 1-D sample
    `values`: the `(1 - confidence)/2` and `1 - (1 - confidence)/2` quantiles of the
    statistic over `resamples` samples drawn with replacement (same size as `values`), from
    `numpy.random.default_rng(seed)`.

    `np.mean`, and any statistic that takes `axis=` as numpy's reductions do (returning one
    value per row), is evaluated on a block of resamples at once; any other is called once
    per resample with a 1-D array. A sample of one value gives `(v, v)`."""
    sample = _as_sample(values, "values")
    if not callable(statistic):
        raise ValueError(f"statistic must be callable, got {statistic!r}")
    confidence = _check_confidence(confidence)
    resamples = _check_int(resamples, "resamples", 1)
    seed = _check_int(seed, "seed", 0)
    n = sample.shape[0]
    if n == 1:
        # every resample is the sample itself; skip the statistic's rounding
        return float(sample[0]), float(sample[0])

    rng = np.random.default_rng(seed)
    estimates = np.empty(resamples)
    rows = _block_rows(n, resamples)
    vectorised: bool | None = None
    for start in range(0, resamples, rows):
        stop = min(start + rows, resamples)
        block = sample[rng.integers(0, n, size=(stop - start, n))]
        if statistic is np.mean:
            estimates[start:stop] = block.mean(axis=1)
            continue
        if vectorised is not False:
            # decided on the first block: a TypeError or a wrong shape means the statistic
            # does not reduce along `axis`, and it then gets one resample at a time
            try:
                result = np.asarray(statistic(block, axis=1), dtype=np.float64)
                vectorised = result.shape == (stop - start,)
            except TypeError:
                vectorised = False
            if vectorised:
                estimates[start:stop] = result
                continue
        for row in range(stop - start):
            estimates[start + row] = _scalar(statistic(block[row]))
    if not np.all(np.isfinite(estimates)):
        raise ValueError("statistic returned NaN or infinite values on some resamples")
    return _percentiles(estimates, confidence)


def _scalar(value: Any) -> float:
    array = np.asarray(value, dtype=np.float64)
    if array.size != 1:
        raise ValueError(f"statistic must return one number, got shape {array.shape}")
    return float(array.reshape(()))


# ---------------------------------------------------------------------------------------
# rank correlation
# ---------------------------------------------------------------------------------------


def _average_ranks(rows: np.ndarray) -> np.ndarray:
    """Ranks 1..n of each row of the (B, n) array `rows`, tied values sharing the mean of
    the ranks they span; vectorised over rows (the bootstrap ranks thousands at once)."""
    b, n = rows.shape
    order = np.argsort(rows, axis=1, kind="stable")
    ordered = np.take_along_axis(rows, order, axis=1)
    position = np.broadcast_to(np.arange(n), (b, n))
    changes = ordered[:, 1:] != ordered[:, :-1]
    opens = np.concatenate([np.ones((b, 1), dtype=bool), changes], axis=1)
    closes = np.concatenate([changes, np.ones((b, 1), dtype=bool)], axis=1)
    # each position's run of ties: its first position (running max of run openings from
    # the left) and its last (running min of run closings from the right)
    first = np.maximum.accumulate(np.where(opens, position, 0), axis=1)
    last = np.minimum.accumulate(np.where(closes, position, n)[:, ::-1], axis=1)[:, ::-1]
    ranks = np.empty((b, n))
    np.put_along_axis(ranks, order, (first + last) / 2.0 + 1.0, axis=1)
    return ranks


def _spearman_rows(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Spearman's rho of each row pair of the (B, n) arrays; NaN where a row is constant."""
    rx = _average_ranks(x)
    ry = _average_ranks(y)
    rx -= rx.mean(axis=1, keepdims=True)
    ry -= ry.mean(axis=1, keepdims=True)
    covariance = np.einsum("ij,ij->i", rx, ry)
    spread = np.sqrt(np.einsum("ij,ij->i", rx, rx) * np.einsum("ij,ij->i", ry, ry))
    # decided on the values, not on `spread`, so no rounding can make a constant side
    # look variable
    constant = (np.ptp(x, axis=1) == 0) | (np.ptp(y, axis=1) == 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        rho = np.clip(covariance / spread, -1.0, 1.0)
    rho[constant] = np.nan
    return rho


def _as_pairs(x: ArrayLike, y: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    # two pairs are the fewest a correlation is defined on; fewer is a caller's bug
    xs = _as_sample(x, "x", minimum=2)
    ys = _as_sample(y, "y", minimum=2)
    if xs.shape != ys.shape:
        raise ValueError(f"x and y must have the same length, got {xs.shape[0]} and {ys.shape[0]}")
    return xs, ys


def spearman(x: ArrayLike, y: ArrayLike) -> float:
    """Spearman's rank correlation of the paired samples `x`, `y` (1-D, same length, at
    least 2): the Pearson correlation of their ranks, tied values sharing the mean of their
    ranks. NaN when either side is constant (the correlation is undefined)."""
    xs, ys = _as_pairs(x, y)
    return float(_spearman_rows(xs[None, :], ys[None, :])[0])


def spearman_interval(
    x: ArrayLike,
    y: ArrayLike,
    confidence: float = 0.95,
    resamples: int = 10_000,
    seed: int = 0,
) -> tuple[float, float, float]:
    """`(rho, low, high)`: `spearman(x, y)` and its percentile bootstrap interval over
    `resamples` resamples of the `(x_i, y_i)` pairs (with replacement, from
    `numpy.random.default_rng(seed)`). Resamples in which a side is constant have no rho;
    they are dropped and the quantiles taken over the rest (all NaN if none is left)."""
    xs, ys = _as_pairs(x, y)
    confidence = _check_confidence(confidence)
    resamples = _check_int(resamples, "resamples", 1)
    seed = _check_int(seed, "seed", 0)
    rho = float(_spearman_rows(xs[None, :], ys[None, :])[0])
    n = xs.shape[0]
    rng = np.random.default_rng(seed)
    estimates = np.empty(resamples)
    rows = _block_rows(n, resamples)
    for start in range(0, resamples, rows):
        stop = min(start + rows, resamples)
        index = rng.integers(0, n, size=(stop - start, n))
        estimates[start:stop] = _spearman_rows(xs[index], ys[index])
    defined = estimates[~np.isnan(estimates)]
    if defined.size == 0:
        return rho, math.nan, math.nan
    low, high = _percentiles(defined, confidence)
    return rho, low, high


# ---------------------------------------------------------------------------------------
# front quality
# ---------------------------------------------------------------------------------------


def igd_plus(front: ArrayLike, reference_set: ArrayLike) -> float:
    """IGD+ of `front` with respect to `reference_set` (both (n, d), non-empty), every
    objective maximised (Ishibuchi et al. 2015): the mean over reference points `z` of the
    least, over front points `a`, of `sqrt(sum_i max(z_i - a_i, 0)^2)`, the distance from
    `a` to the region `z` dominates. 0 when every reference point is weakly dominated by
    the front; lower is better, and unlike IGD it is weakly Pareto compliant."""
    a = _as_set(front, "front")
    z = _as_set(reference_set, "reference_set")
    _check_dimensions(a, z, "front", "reference_set")
    nearest = np.empty(z.shape[0])
    rows = _block_rows(a.shape[0] * a.shape[1], z.shape[0])
    for start in range(0, z.shape[0], rows):
        shortfall = np.maximum(z[start : start + rows, None, :] - a[None, :, :], 0.0)
        nearest[start : start + rows] = np.sqrt(np.sum(shortfall**2, axis=2)).min(axis=1)
    return float(nearest.mean())


def sparsity(front: ArrayLike) -> float:
    """Sparsity of `front` ((n, d)) as MORL-Baselines (after PGMORL) defines it: for each
    objective, the front's values sorted, the sum of squared differences of consecutive
    values; the total over objectives divided by `n - 1`. 0.0 below two points. Lower means
    a denser front (smaller gaps between neighbours); it looks at the front alone, not at
    how much of the objective space it covers."""
    points = _as_set(front, "front", allow_empty=True)
    if points.shape[0] < 2:
        return 0.0
    gaps = np.diff(np.sort(points, axis=0), axis=0)
    return float(np.sum(gaps**2) / (points.shape[0] - 1))


def expected_utility(front: ArrayLike, weights: ArrayLike) -> float:
    """Expected utility of `front` ((n, d), non-empty) as MORL-Baselines defines it for the
    linear utility: the mean, over the weight vectors `w` (rows of `weights`, (k, d); one
    1-D vector of d weights is one row), of `max_v w . v` over the front points `v`. The
    weights are used as given (MORL-Baselines does not normalise them either)."""
    points = _as_set(front, "front")
    try:
        w = np.asarray(weights, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise ValueError(f"weights must be a (k, d) array of numbers: {error}") from None
    if w.ndim == 1 and w.size > 0:
        w = w.reshape(1, -1)
    w = _as_set(w, "weights")
    _check_dimensions(points, w, "front", "weights")
    return float(np.mean(np.max(w @ points.T, axis=1)))


def cardinality(front: ArrayLike) -> int:
    """The number of points of `front` ((n, d); may be empty). Count the non-dominated
    points by passing `mofql.pareto.non_dominated(front)`."""
    return int(_as_set(front, "front", allow_empty=True).shape[0])
