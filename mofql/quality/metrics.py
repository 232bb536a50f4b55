"""The metrics a multi-objective RL study reports, with their confidence intervals.

Numpy, and scipy for the quantiles of Student's t. Every objective is maximised. Each
function validates its input and raises `ValueError` on wrong shapes, non-finite values or
empty input where it has no meaning.

- `wilson_interval(successes, trials)`: Wilson score interval of a binomial proportion
  (outcome rates: capture, reach, collision).
- `bootstrap_interval(values, statistic)`: percentile bootstrap of a statistic of a sample.
- `seed_interval(values)`: the mean of per-seed values and its Student-t interval over seeds.
- `mcnemar(a, b)`: the exact McNemar test of two methods' binary outcomes on the same units
  (starts).
- `paired_difference(a, b)`: the difference of two methods' means on the same seeds and
  units, with a paired two-level bootstrap interval and p-value; `paired_verdict` (or its
  `verdict`) says whether the interval lies above, below or around 0.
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
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.stats
from numpy.typing import ArrayLike

# Bootstrap resamples and pairwise distances are built in blocks of about this many
# elements, so that memory stays bounded (tens of MB) whatever the sample size.
_BLOCK_ELEMENTS = 1 << 21


@dataclass(frozen=True)
class Interval:
    """A mean (or an estimate) and its interval, as the reports print them."""

    mean: float
    low: float
    high: float

    def text(self, digits: int = 3, percent: bool = False) -> str:
        if percent:
            return f"{100 * self.mean:.0f}% [{100 * self.low:.0f}, {100 * self.high:.0f}]"
        return f"{self.mean:.{digits}f} [{self.low:.{digits}f}, {self.high:.{digits}f}]"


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


def _as_outcomes(values: ArrayLike, name: str) -> np.ndarray:
    sample = _as_sample(values, name)
    if not np.all((sample == 0.0) | (sample == 1.0)):
        raise ValueError(f"{name} must hold binary outcomes (booleans or 0/1), found other values")
    return sample.astype(bool)


def _as_table(values: ArrayLike, name: str) -> np.ndarray:
    try:
        array = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{name} must be a (seeds, units) array of numbers: {error}") from None
    if array.ndim == 1:
        array = array.reshape(1, -1)
    if array.ndim != 2:
        raise ValueError(
            f"{name} must be a (seeds, units) or a (units,) array, got shape {array.shape}"
        )
    if array.size == 0:
        raise ValueError(f"{name} needs at least one seed and one unit, got shape {array.shape}")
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


def seed_interval(values: ArrayLike, confidence: float = 0.95) -> tuple[float, float, float]:
    """`(mean, low, high)` of the 1-D sample `values`, one value per seed (a seed's success
    rate or mean return): the Student-t interval `mean -+ t s / sqrt(n)` over the `n` seeds,
    `s` the sample standard deviation (ddof=1) and `t` the quantile of Student's t with
    `n - 1` degrees of freedom at `(1 + confidence) / 2`. It takes the seeds' values as
    roughly normal; with few seeds it is wide, as it should be. One value, or values all
    equal, give `(v, v, v)`."""
    sample = _as_sample(values, "values")
    confidence = _check_confidence(confidence)
    n = sample.shape[0]
    if np.ptp(sample) == 0.0:
        # no spread to estimate (n = 1) or none there; and the mean of equal values can
        # round a hair off them
        value = float(sample[0])
        return value, value, value
    mean = float(sample.mean())
    t = float(scipy.stats.t.ppf((1.0 + confidence) / 2.0, n - 1))
    half_width = t * float(sample.std(ddof=1)) / math.sqrt(n)
    return mean, mean - half_width, mean + half_width


# ---------------------------------------------------------------------------------------
# paired comparison of two methods
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class McNemar:
    """`mcnemar`'s result: the discordant units, `a_only` where only `a` succeeded and
    `b_only` where only `b` did, and the exact two-sided p-value."""

    a_only: int
    b_only: int
    p_value: float


def mcnemar(a: ArrayLike, b: ArrayLike) -> McNemar:
    """The exact McNemar test of two methods' binary outcomes on the same units (say,
    capture or not from the same starts): `a`, `b` 1-D, of the same length, booleans or
    0/1. Only the discordant units tell the methods apart: under the hypothesis that both
    succeed equally often each is a fair coin's toss between `a_only` and `b_only`, so the
    two-sided p-value is `min(1, 2 P(X <= min(a_only, b_only)))` for
    X ~ Binomial(a_only + b_only, 1/2) (scipy's `binomtest(a_only, a_only + b_only)`),
    computed exactly in integers; 1.0 when no unit is discordant."""
    xs = _as_outcomes(a, "a")
    ys = _as_outcomes(b, "b")
    if xs.shape != ys.shape:
        raise ValueError(
            f"a and b must have the same length (one outcome per unit), "
            f"got {xs.shape[0]} and {ys.shape[0]}"
        )
    a_only = int(np.count_nonzero(xs & ~ys))
    b_only = int(np.count_nonzero(~xs & ys))
    return McNemar(a_only=a_only, b_only=b_only, p_value=_sign_test_p_value(a_only, b_only))


def _sign_test_p_value(a_only: int, b_only: int) -> float:
    """`min(1, 2 P(X <= min(a_only, b_only)))`, X ~ Binomial(a_only + b_only, 1/2)."""
    n = a_only + b_only
    k = min(a_only, b_only)
    if a_only == b_only:
        # P(X <= n/2) >= 1/2 (and no discordant unit at all is no evidence)
        return 1.0
    # the sum of comb(n, i) for i <= k, each term from the one before, as
    # comb(n, i) = comb(n, i - 1) (n - i + 1) / i; exact integers, so that one correctly
    # rounded division gives the p-value (math.comb per term costs n times more)
    term = total = 1
    for i in range(1, k + 1):
        term = term * (n - i + 1) // i
        total += term
    return min(1.0, 2 * total / 2**n)


@dataclass(frozen=True)
class PairedDifference:
    """`paired_difference`'s result: `difference`, mean(a) - mean(b), its bootstrap
    interval `(low, high)`, the bootstrap p-value of no difference, and the numbers of
    seeds and units it was computed on."""

    difference: float
    low: float
    high: float
    p_value: float
    seeds: int
    units: int

    @property
    def verdict(self) -> str:
        """Where the interval lies relative to 0: "above" when wholly above (a's mean is
        higher than b's), "below" when wholly below, "level" when it holds 0. Which side is
        better is the caller's to say."""
        if self.low > 0.0:
            return "above"
        if self.high < 0.0:
            return "below"
        return "level"


def paired_verdict(difference: PairedDifference) -> str:
    """`difference.verdict`: "above", "below" or "level", where the interval of
    mean(a) - mean(b) lies relative to 0."""
    return difference.verdict


def paired_difference(
    a: ArrayLike,
    b: ArrayLike,
    confidence: float = 0.95,
    resamples: int = 10_000,
    seed: int = 0,
) -> PairedDifference:
    """mean(a) - mean(b) of two methods' per-unit values (an outcome indicator, a return)
    on the same seeds and the same units (starts): `a`, `b` of the same shape
    `(seeds, units)`, or `(units,)` for one seed.

    The interval is a paired two-level percentile bootstrap (the "pigeonhole" bootstrap of
    a crossed design, Owen 2007): each of `resamples` resamples draws the seeds with
    replacement and, independently, the units with replacement, the same indices for `a`
    and `b` so that each unit stays paired with itself, and takes the difference of the
    means; `(low, high)` are its `(1 - confidence)/2` and `1 - (1 - confidence)/2`
    quantiles, from `numpy.random.default_rng(seed)`. Resampling both levels covers the
    spread between seeds and between units; it counts the cell-level noise twice and so
    errs on the wide side.

    The p-value is the bootstrap approximation `min(1, 2 min(P*(d <= 0), P*(d >= 0)))`, P*
    the share of the resampled differences d; it cannot resolve values below about
    `2 / resamples` and is 0 when no resample reaches 0."""
    xs = _as_table(a, "a")
    ys = _as_table(b, "b")
    if xs.shape != ys.shape:
        raise ValueError(
            f"a and b must have the same shape (the same seeds and units), "
            f"got {xs.shape} and {ys.shape}"
        )
    confidence = _check_confidence(confidence)
    resamples = _check_int(resamples, "resamples", 1)
    seed = _check_int(seed, "seed", 0)
    # the difference of the means of paired resamples is the mean of the resampled
    # differences
    differences = xs - ys
    n_seeds, n_units = differences.shape

    rng = np.random.default_rng(seed)
    estimates = np.empty(resamples)
    rows = _block_rows(n_seeds + n_units, resamples)
    for start in range(0, resamples, rows):
        stop = min(start + rows, resamples)
        seed_draws = rng.integers(0, n_seeds, size=(stop - start, n_seeds))
        unit_draws = rng.integers(0, n_units, size=(stop - start, n_units))
        estimates[start:stop] = _resampled_means(differences, seed_draws, unit_draws)
    low, high = _percentiles(estimates, confidence)
    share_below = float(np.mean(estimates <= 0.0))
    share_above = float(np.mean(estimates >= 0.0))
    return PairedDifference(
        difference=float(differences.mean()),
        low=low,
        high=high,
        p_value=min(1.0, 2.0 * min(share_below, share_above)),
        seeds=n_seeds,
        units=n_units,
    )


def _resampled_means(
    table: np.ndarray, seed_draws: np.ndarray, unit_draws: np.ndarray
) -> np.ndarray:
    """The mean of `table[np.ix_(s, u)]` for each row `s` of `seed_draws` ((B, seeds) row
    indices) with the same row `u` of `unit_draws` ((B, units) column indices), without
    building the B resampled tables: with `c` and `w` the number of times each row and
    each column is drawn, that mean is `c . table . w / (len(s) len(u))`."""
    seed_counts = _draw_counts(seed_draws, table.shape[0])
    unit_counts = _draw_counts(unit_draws, table.shape[1])
    totals = np.einsum("ij,ij->i", seed_counts @ table, unit_counts)
    return totals / (seed_draws.shape[1] * unit_draws.shape[1])


def _draw_counts(draws: np.ndarray, n: int) -> np.ndarray:
    """(B, n): how many times each of 0..n-1 occurs in each row of the (B, k) `draws`."""
    rows = draws.shape[0]
    flat = (draws + n * np.arange(rows)[:, None]).ravel()
    return np.bincount(flat, minlength=rows * n).reshape(rows, n).astype(np.float64)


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
