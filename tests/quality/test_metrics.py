"""mofql.quality.metrics against closed formulas, hand cases, brute force, scipy and
moocore."""

from __future__ import annotations

import math
import statistics

import numpy as np
import pytest
import scipy.stats
from hypothesis import given, settings
from hypothesis import strategies as st

from mofql.pareto import hypervolume
from mofql.quality.metrics import (
    McNemar,
    PairedDifference,
    _average_ranks,
    _resampled_means,
    bootstrap_interval,
    cardinality,
    expected_utility,
    igd_plus,
    mcnemar,
    paired_difference,
    paired_verdict,
    seed_interval,
    sparsity,
    spearman,
    spearman_interval,
    wilson_interval,
)

# ---------------------------------------------------------------------------------------
# Wilson interval
# ---------------------------------------------------------------------------------------

CASES = [(0, 1), (1, 1), (0, 10), (3, 10), (10, 10), (0, 50), (17, 50), (49, 50), (500, 1000)]


def _wilson_as_roots(k: int, n: int, confidence: float) -> tuple[float, float]:
    """The Wilson bounds as the two roots in p of (p_hat - p)^2 = z^2 p (1 - p) / n, i.e.
    (1 + z^2/n) p^2 - (2 p_hat + z^2/n) p + p_hat^2 = 0: a derivation independent of the
    centre/half-width form the module uses."""
    z = statistics.NormalDist().inv_cdf(0.5 + confidence / 2)
    p_hat = k / n
    a = 1 + z * z / n
    b = -(2 * p_hat + z * z / n)
    c = p_hat * p_hat
    root = math.sqrt(b * b - 4 * a * c)
    return (-b - root) / (2 * a), (-b + root) / (2 * a)


@pytest.mark.parametrize("confidence", [0.8, 0.95, 0.99])
@pytest.mark.parametrize(("k", "n"), CASES)
def test_wilson_matches_closed_formula(k, n, confidence):
    low, high = wilson_interval(k, n, confidence)
    expected_low, expected_high = _wilson_as_roots(k, n, confidence)
    assert low == pytest.approx(expected_low, abs=1e-12)
    assert high == pytest.approx(expected_high, abs=1e-12)


@pytest.mark.parametrize(
    ("k", "n", "low", "high"),
    # Newcombe (1998), Statistics in Medicine 17:857, Table I, method 3 (score interval)
    [
        (81, 263, 0.2553, 0.3662),
        (15, 148, 0.0624, 0.1605),
        (0, 20, 0.0, 0.1611),
        (1, 29, 0.0061, 0.1718),
        (29, 29, 0.8830, 1.0),
    ],
)
def test_wilson_matches_published_values(k, n, low, high):
    got = wilson_interval(k, n)
    assert got == pytest.approx((low, high), abs=5e-5)


def test_wilson_bounds_are_exact_at_the_extremes():
    assert wilson_interval(0, 7)[0] == 0.0
    assert wilson_interval(7, 7)[1] == 1.0
    assert wilson_interval(0, 7)[1] > 0.0
    assert wilson_interval(7, 7)[0] < 1.0


@settings(max_examples=200, deadline=None)
@given(
    n=st.integers(1, 10_000),
    fraction=st.floats(0, 1),
    confidence=st.floats(0.5, 0.999),
)
def test_wilson_contains_the_proportion_and_stays_in_unit_interval(n, fraction, confidence):
    k = round(fraction * n)
    low, high = wilson_interval(k, n, confidence)
    assert 0.0 <= low <= k / n <= high <= 1.0
    assert low < high
    # a higher confidence gives an interval containing this one
    wider = wilson_interval(k, n, (1 + confidence) / 2)
    assert wider[0] <= low and high <= wider[1]


@pytest.mark.parametrize(("p", "n"), [(0.3, 50), (0.5, 200), (0.1, 100)])
def test_wilson_coverage_is_near_nominal(p, n):
    # exact coverage: the binomial probability of the k whose interval holds p
    coverage = sum(
        math.comb(n, k) * p**k * (1 - p) ** (n - k)
        for k in range(n + 1)
        if wilson_interval(k, n)[0] <= p <= wilson_interval(k, n)[1]
    )
    assert 0.92 <= coverage <= 0.98


@pytest.mark.parametrize(
    ("successes", "trials", "confidence"),
    [(0, 0, 0.95), (3, 2, 0.95), (-1, 5, 0.95), (1, 5, 1.0), (1, 5, 0.0), (1.5, 5, 0.95)],
)
def test_wilson_rejects_bad_input(successes, trials, confidence):
    with pytest.raises(ValueError):
        wilson_interval(successes, trials, confidence)


# ---------------------------------------------------------------------------------------
# bootstrap interval
# ---------------------------------------------------------------------------------------


def test_bootstrap_contains_the_mean_and_shrinks_with_n():
    rng = np.random.default_rng(5)
    widths = []
    for n in (20, 200, 2000):
        values = rng.normal(3.0, 2.0, size=n)
        low, high = bootstrap_interval(values, resamples=4000)
        assert low < values.mean() < high
        widths.append(high - low)
    assert widths[0] > widths[1] > widths[2]


def test_bootstrap_of_mean_matches_normal_theory():
    # for a large normal sample the 95% interval of the mean is about mean +- 1.96 s/sqrt(n)
    values = np.random.default_rng(6).normal(0.0, 1.0, size=400)
    low, high = bootstrap_interval(values, resamples=20_000)
    half = 1.96 * values.std(ddof=1) / math.sqrt(values.size)
    assert (high - low) / 2 == pytest.approx(half, rel=0.08)
    assert (low + high) / 2 == pytest.approx(values.mean(), abs=0.1 * half)


def test_bootstrap_vectorised_and_per_resample_paths_agree():
    values = np.random.default_rng(7).exponential(size=60)
    # a lambda takes no `axis`, so it is called once per resample on the same resamples
    assert bootstrap_interval(values, lambda v: float(np.mean(v)), resamples=500) == (
        pytest.approx(bootstrap_interval(values, np.mean, resamples=500), rel=1e-12)
    )
    assert bootstrap_interval(values, lambda v: float(np.median(v)), resamples=500) == (
        pytest.approx(bootstrap_interval(values, np.median, resamples=500), rel=1e-12)
    )


def test_bootstrap_is_reproducible_and_seeded():
    values = np.random.default_rng(8).normal(size=50)
    assert bootstrap_interval(values, seed=1) == bootstrap_interval(values, seed=1)
    assert bootstrap_interval(values, seed=1) != bootstrap_interval(values, seed=2)


def test_bootstrap_of_one_value():
    assert bootstrap_interval([2.5]) == (2.5, 2.5)
    assert bootstrap_interval([4.0], np.median) == (4.0, 4.0)


@pytest.mark.parametrize("values", [[], [[1.0, 2.0]], [1.0, math.nan], [1.0, math.inf], ["a", "b"]])
def test_bootstrap_rejects_bad_values(values):
    with pytest.raises(ValueError):
        bootstrap_interval(values)


def test_bootstrap_rejects_bad_parameters():
    with pytest.raises(ValueError):
        bootstrap_interval([1.0, 2.0], confidence=1.5)
    with pytest.raises(ValueError):
        bootstrap_interval([1.0, 2.0], resamples=0)
    with pytest.raises(ValueError, match="one number"):
        bootstrap_interval([1.0, 2.0], lambda v: v)
    with pytest.raises(ValueError, match="NaN"):
        bootstrap_interval([1.0, 2.0], lambda v: math.nan)


# ---------------------------------------------------------------------------------------
# seed interval
# ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("confidence", [0.8, 0.95, 0.99])
@pytest.mark.parametrize("n", [2, 3, 5, 10, 30])
def test_seed_interval_matches_scipy(n, confidence):
    rng = np.random.default_rng(300 + n)
    for _ in range(5):
        values = rng.normal(rng.uniform(-5, 5), rng.uniform(0.1, 3), size=n)
        mean, low, high = seed_interval(values, confidence)
        expected_low, expected_high = scipy.stats.t.interval(
            confidence, n - 1, loc=values.mean(), scale=scipy.stats.sem(values)
        )
        assert mean == pytest.approx(values.mean(), abs=1e-12)
        assert low == pytest.approx(expected_low, abs=1e-12)
        assert high == pytest.approx(expected_high, abs=1e-12)


def test_seed_interval_hand_case():
    # mean 1, s = sqrt 2, s / sqrt 2 = 1; t at 0.975 with 1 degree of freedom is
    # tan(0.475 pi) = 12.7062 (the tables' value)
    mean, low, high = seed_interval([0.0, 2.0])
    assert mean == 1.0
    assert low == pytest.approx(1 - math.tan(0.475 * math.pi), abs=1e-12)
    assert high == pytest.approx(1 + 12.7062, abs=1e-4)


def test_seed_interval_coverage_is_near_nominal_for_few_seeds():
    # with 5 seeds the normal quantile (1.96 for t's 2.78) would cover only about 88%
    rng = np.random.default_rng(16)
    covered = sum(
        low <= 2.0 <= high
        for _, low, high in (seed_interval(rng.normal(2.0, 1.5, size=5)) for _ in range(2000))
    )
    assert 0.93 <= covered / 2000 <= 0.97


def test_seed_interval_of_one_value_and_of_equal_values():
    assert seed_interval([2.5]) == (2.5, 2.5, 2.5)
    # the mean of three 0.1s rounds to 0.10000000000000002, and their s to 1.7e-17
    assert seed_interval([0.1] * 3) == (0.1, 0.1, 0.1)
    assert seed_interval([0.7] * 6) == (0.7, 0.7, 0.7)
    assert seed_interval(np.full(3, -4.0), confidence=0.5) == (-4.0, -4.0, -4.0)


@pytest.mark.parametrize(
    ("values", "confidence"),
    [
        ([], 0.95),
        ([[1.0, 2.0], [3.0, 4.0]], 0.95),
        ([1.0, math.nan], 0.95),
        ([1.0, math.inf], 0.95),
        (["a", "b"], 0.95),
        ([1.0, 2.0], 0.0),
        ([1.0, 2.0], 1.0),
        ([1.0, 2.0], 1.5),
        ([1.0, 2.0], True),
        ([1.0, 2.0], "0.95"),
    ],
)
def test_seed_interval_rejects_bad_input(values, confidence):
    with pytest.raises(ValueError):
        seed_interval(values, confidence)


# ---------------------------------------------------------------------------------------
# McNemar
# ---------------------------------------------------------------------------------------


def _outcomes(a_only, b_only, both, neither):
    a = [1] * a_only + [0] * b_only + [1] * both + [0] * neither
    b = [0] * a_only + [1] * b_only + [1] * both + [0] * neither
    order = np.random.default_rng(a_only + 7 * b_only).permutation(len(a))
    return np.array(a)[order], np.array(b)[order]


@settings(max_examples=300, deadline=None)
@given(st.integers(0, 400), st.integers(0, 400), st.integers(0, 50), st.integers(0, 50))
def test_mcnemar_matches_scipy_binomtest(a_only, b_only, both, neither):
    if a_only + b_only + both + neither == 0:
        return
    a, b = _outcomes(a_only, b_only, both, neither)
    result = mcnemar(a, b)
    assert (result.a_only, result.b_only) == (a_only, b_only)
    if a_only + b_only == 0:
        assert result.p_value == 1.0
    else:
        expected = scipy.stats.binomtest(a_only, a_only + b_only, 0.5).pvalue
        assert result.p_value == pytest.approx(expected, rel=1e-9, abs=1e-300)


def test_mcnemar_hand_cases():
    # a alone succeeds on 10 starts, b never alone: P(X <= 0) = 0.5^10, twice
    assert mcnemar([1] * 10, [0] * 10) == McNemar(a_only=10, b_only=0, p_value=2 * 0.5**10)
    # starts where both succeed or both fail change nothing
    a, b = _outcomes(10, 0, 30, 25)
    assert mcnemar(a, b) == McNemar(a_only=10, b_only=0, p_value=2 * 0.5**10)
    # 1 against 5: 2 (1 + 6) / 64
    a, b = _outcomes(1, 5, 3, 0)
    assert mcnemar(a, b).p_value == 14 / 64
    # equal discordant counts, or none, are no evidence
    assert mcnemar(*_outcomes(7, 7, 2, 2)).p_value == 1.0
    assert mcnemar([True, False], [True, False]) == McNemar(0, 0, 1.0)


@settings(max_examples=100, deadline=None)
@given(st.lists(st.tuples(st.booleans(), st.booleans()), min_size=1, max_size=60))
def test_mcnemar_is_symmetric_and_counts_by_hand(pairs):
    a = np.array([p[0] for p in pairs])
    b = np.array([p[1] for p in pairs])
    forward = mcnemar(a, b)
    backward = mcnemar(b, a)
    assert forward.a_only == sum(1 for x, y in pairs if x and not y)
    assert forward.b_only == sum(1 for x, y in pairs if y and not x)
    assert (backward.a_only, backward.b_only) == (forward.b_only, forward.a_only)
    assert backward.p_value == forward.p_value
    # booleans and 0/1 are the same outcomes
    assert mcnemar(a.astype(int), b.astype(float)) == forward


@pytest.mark.parametrize(
    ("a", "b"),
    [
        ([1, 0, 1], [1, 0]),
        ([], []),
        ([1, 2], [1, 0]),
        ([1, 0.5], [1, 0]),
        ([1, math.nan], [1, 0]),
        ([[1, 0], [0, 1]], [[1, 0], [0, 1]]),
        (["yes", "no"], [1, 0]),
    ],
)
def test_mcnemar_rejects_bad_input(a, b):
    with pytest.raises(ValueError):
        mcnemar(a, b)
    with pytest.raises(ValueError):
        mcnemar(b, a)


# ---------------------------------------------------------------------------------------
# paired difference
# ---------------------------------------------------------------------------------------


def test_resampled_means_match_building_the_resamples():
    rng = np.random.default_rng(17)
    table = rng.normal(size=(4, 9))
    seed_draws = rng.integers(0, 4, size=(50, 4))
    unit_draws = rng.integers(0, 9, size=(50, 9))
    expected = [table[np.ix_(s, u)].mean() for s, u in zip(seed_draws, unit_draws, strict=True)]
    np.testing.assert_allclose(
        _resampled_means(table, seed_draws, unit_draws), expected, rtol=1e-12, atol=1e-15
    )


def test_paired_difference_of_a_constant_shift():
    a = np.random.default_rng(18).normal(size=(5, 200))
    result = paired_difference(a, a + 0.1)
    assert isinstance(result, PairedDifference)
    assert (result.seeds, result.units) == (5, 200)
    for value in (result.difference, result.low, result.high):
        assert value == pytest.approx(-0.1, abs=1e-12)
    assert result.p_value == 0.0
    assert result.verdict == "below" == paired_verdict(result)
    assert paired_difference(a + 0.1, a).verdict == "above"
    # no difference at all: every resample is 0, both shares are 1
    same = paired_difference(a, a)
    assert (same.difference, same.low, same.high, same.p_value) == (0.0, 0.0, 0.0, 1.0)
    assert same.verdict == "level"


def test_paired_difference_estimate_is_the_difference_of_the_means():
    rng = np.random.default_rng(19)
    a, b = rng.normal(size=(3, 40)), rng.normal(0.5, 2.0, size=(3, 40))
    result = paired_difference(a, b, resamples=500)
    assert result.difference == pytest.approx(a.mean() - b.mean(), abs=1e-12)
    assert result.low < result.difference < result.high
    assert 0.0 <= result.p_value <= 1.0


def test_paired_difference_of_one_seed():
    rng = np.random.default_rng(20)
    a, b = rng.normal(size=60), rng.normal(size=60)
    result = paired_difference(a, b, resamples=500)
    assert (result.seeds, result.units) == (1, 60)
    assert result == paired_difference(a[None, :], b[None, :], resamples=500)


def test_paired_difference_of_methods_alike_covers_zero():
    # 5 seeds x 200 starts, both methods succeeding at rate 0.5 independently: the 95%
    # interval should hold 0 in about 95 of 100 data sets (the two-level bootstrap errs wide)
    covered = 0
    for index in range(100):
        rng = np.random.default_rng(400 + index)
        a, b = rng.random((5, 200)) < 0.5, rng.random((5, 200)) < 0.5
        result = paired_difference(a, b, resamples=2000)
        covered += result.low <= 0.0 <= result.high
        assert (result.verdict == "level") == (result.low <= 0.0 <= result.high)
    assert covered >= 90


def test_paired_difference_sees_a_clear_shift_in_success_rates():
    rng = np.random.default_rng(21)
    better, worse = rng.random((5, 200)) < 0.8, rng.random((5, 200)) < 0.5
    up = paired_difference(better, worse)
    assert up.verdict == "above"
    assert up.low < 0.3 < up.high
    assert up.p_value < 0.01
    down = paired_difference(worse, better)
    assert down.verdict == "below"
    assert down.difference == pytest.approx(-up.difference, abs=1e-12)


def test_paired_difference_keeps_the_pairing():
    # a large effect of the start shared by both methods, a small constant gap between them
    rng = np.random.default_rng(22)
    start_effect = rng.uniform(0.0, 10.0, size=200)
    a = start_effect + rng.normal(0.0, 0.02, size=(5, 200))
    b = start_effect + 0.05 + rng.normal(0.0, 0.02, size=(5, 200))
    paired = paired_difference(a, b)
    assert paired.verdict == "below"
    assert paired.low < -0.05 < paired.high
    # each method's own interval (the same bootstrap against zeros) is far wider than the
    # gap, and the two overlap: unpaired, the methods could not be told apart
    _, a_low, a_high = _own_interval(a)
    _, b_low, b_high = _own_interval(b)
    assert a_low < b_high and b_low < a_high
    assert paired.high - paired.low < 0.05 * min(a_high - a_low, b_high - b_low)


def _own_interval(values):
    result = paired_difference(values, np.zeros_like(values))
    return result.difference, result.low, result.high


def test_paired_difference_resamples_both_seeds_and_units():
    rng = np.random.default_rng(23)
    # differences varying by start only: seeds are copies, the spread is the starts'
    by_unit = rng.normal(size=100)
    result = paired_difference(np.tile(by_unit, (6, 1)), np.zeros((6, 100)), resamples=20_000)
    low, high = bootstrap_interval(by_unit, resamples=20_000)
    assert result.high - result.low == pytest.approx(high - low, rel=0.05)
    # varying by seed only: the spread is the seeds'
    by_seed = rng.normal(size=30)
    result = paired_difference(np.zeros((30, 50)), np.tile(by_seed, (50, 1)).T, resamples=20_000)
    low, high = bootstrap_interval(-by_seed, resamples=20_000)
    assert result.high - result.low == pytest.approx(high - low, rel=0.05)
    assert result.difference == pytest.approx(-by_seed.mean(), abs=1e-12)


def test_paired_difference_in_blocks(monkeypatch):
    import mofql.quality.metrics as metrics

    rng = np.random.default_rng(24)
    a, b = rng.normal(0.2, 1.0, size=(4, 30)), rng.normal(size=(4, 30))
    whole = paired_difference(a, b, resamples=5001)
    # blocks of 7 // 34 -> 1 resample: other draws, the same distribution
    monkeypatch.setattr(metrics, "_BLOCK_ELEMENTS", 7)
    blocked = paired_difference(a, b, resamples=5001)
    width = whole.high - whole.low
    assert blocked.low == pytest.approx(whole.low, abs=0.1 * width)
    assert blocked.high == pytest.approx(whole.high, abs=0.1 * width)
    assert blocked.difference == whole.difference


def test_paired_difference_is_reproducible_and_seeded():
    rng = np.random.default_rng(25)
    a, b = rng.normal(size=(3, 50)), rng.normal(size=(3, 50))
    assert paired_difference(a, b, resamples=500, seed=1) == paired_difference(
        a, b, resamples=500, seed=1
    )
    assert paired_difference(a, b, resamples=500, seed=1) != paired_difference(
        a, b, resamples=500, seed=2
    )


@pytest.mark.parametrize(
    ("a", "b"),
    [
        (np.zeros((5, 200)), np.zeros((5, 199))),
        (np.zeros((5, 200)), np.zeros((4, 200))),
        (np.zeros((2, 3)), np.zeros(3)),
        (np.zeros((2, 3, 4)), np.zeros((2, 3, 4))),
        (np.zeros((0, 3)), np.zeros((0, 3))),
        ([], []),
        ([[0.0, math.nan]], [[0.0, 1.0]]),
        ([[0.0, math.inf]], [[0.0, 1.0]]),
        (["a", "b"], [0.0, 1.0]),
    ],
)
def test_paired_difference_rejects_bad_input(a, b):
    with pytest.raises(ValueError):
        paired_difference(a, b)
    with pytest.raises(ValueError):
        paired_difference(b, a)


@pytest.mark.parametrize(
    "keywords",
    [{"confidence": 1.0}, {"confidence": 0.0}, {"resamples": 0}, {"seed": -1}, {"seed": 1.5}],
)
def test_paired_difference_rejects_bad_parameters(keywords):
    with pytest.raises(ValueError):
        paired_difference([0.0, 1.0], [1.0, 0.0], **keywords)


# ---------------------------------------------------------------------------------------
# Spearman
# ---------------------------------------------------------------------------------------


def test_spearman_hand_case_with_ties():
    # ranks x: 1, 2.5, 2.5, 4, 5; ranks y: 2, 1, 5, 3.5, 3.5 (means 3 and 3)
    # deviations: (-2, -.5, -.5, 1, 2), (-1, -2, 2, .5, .5): sum of products 3.5, each
    # sum of squares 9.5, so rho = 3.5 / 9.5 = 7/19
    assert spearman([1, 2, 2, 3, 4], [2, 1, 4, 3, 3]) == pytest.approx(7 / 19, abs=1e-15)


def test_spearman_without_ties_matches_the_d_squared_formula():
    rng = np.random.default_rng(9)
    for n in (3, 10, 57):
        x = rng.permutation(n).astype(float)
        y = rng.permutation(n).astype(float)
        d2 = np.sum((x - y) ** 2)
        assert spearman(x, y) == pytest.approx(1 - 6 * d2 / (n * (n * n - 1)), abs=1e-12)


# integers, so that the transforms below keep distinct values distinct in floating point
distinct = st.lists(st.integers(-(10**6), 10**6), min_size=2, max_size=40, unique=True)


@settings(max_examples=100, deadline=None)
@given(distinct)
def test_spearman_of_monotone_transforms(values):
    x = np.array(values, dtype=float)
    assert spearman(x, np.arctan(x / 100) + x**3) == pytest.approx(1.0, abs=1e-12)
    assert spearman(x, -np.exp(x / 1e6)) == pytest.approx(-1.0, abs=1e-12)
    assert spearman(-x, x) == pytest.approx(-1.0, abs=1e-12)
    assert spearman(x, np.argsort(np.argsort(x))) == pytest.approx(1.0, abs=1e-12)


def _ranks_by_loops(v):
    return [
        1 + sum(1 for u in v if u < value) + (sum(1 for u in v if u == value) - 1) / 2
        for value in v
    ]


@settings(max_examples=100, deadline=None)
@given(st.lists(st.integers(0, 4), min_size=1, max_size=12), st.integers(1, 5))
def test_average_ranks_match_counting(values, copies):
    rows = np.array([np.roll(values, shift) for shift in range(copies)], dtype=float)
    expected = np.array([_ranks_by_loops(list(row)) for row in rows])
    np.testing.assert_allclose(_average_ranks(rows), expected, atol=1e-12)


@settings(max_examples=100, deadline=None)
@given(
    st.lists(st.tuples(st.integers(0, 3), st.integers(0, 3)), min_size=2, max_size=20).filter(
        lambda pairs: len({p[0] for p in pairs}) > 1 and len({p[1] for p in pairs}) > 1
    )
)
def test_spearman_is_pearson_on_average_ranks(pairs):
    x = [float(p[0]) for p in pairs]
    y = [float(p[1]) for p in pairs]
    expected = np.corrcoef(_ranks_by_loops(x), _ranks_by_loops(y))[0, 1]
    assert spearman(x, y) == pytest.approx(expected, abs=1e-12)
    assert spearman(y, x) == pytest.approx(expected, abs=1e-12)


def test_spearman_of_a_constant_side_is_nan():
    assert math.isnan(spearman([1.0, 1.0, 1.0], [1.0, 2.0, 3.0]))
    assert math.isnan(spearman([1.0, 2.0, 3.0], [5.0, 5.0, 5.0]))


@pytest.mark.parametrize(
    ("x", "y"), [([1.0], [2.0]), ([1.0, 2.0], [1.0, 2.0, 3.0]), ([1.0, math.nan], [1.0, 2.0])]
)
def test_spearman_rejects_bad_input(x, y):
    with pytest.raises(ValueError):
        spearman(x, y)
    with pytest.raises(ValueError):
        spearman_interval(x, y)


def test_spearman_interval_brackets_the_population_value():
    # for a bivariate normal with correlation r, Spearman's rho is (6/pi) asin(r/2)
    rng = np.random.default_rng(10)
    r = 0.6
    x = rng.normal(size=300)
    y = r * x + math.sqrt(1 - r * r) * rng.normal(size=300)
    rho, low, high = spearman_interval(x, y, resamples=2000)
    assert rho == pytest.approx(spearman(x, y))
    assert low < rho < high
    # at 99.9% so that a sample drawn with another seed misses only rarely
    _, wide_low, wide_high = spearman_interval(x, y, confidence=0.999, resamples=2000)
    assert wide_low < low and high < wide_high
    assert wide_low < 6 / math.pi * math.asin(r / 2) < wide_high
    # standard error of rho about 1/sqrt(n) here: the 95% interval spans about 4 of them
    assert 0.5 * 4 / math.sqrt(300) < high - low < 1.5 * 4 / math.sqrt(300)


def test_spearman_interval_drops_constant_resamples():
    # the one 1 in x is missing from about (9/10)^10 = 35% of resamples, which are constant
    x = [0.0] * 9 + [1.0]
    rho, low, high = spearman_interval(x, list(range(10)), resamples=2000)
    assert math.isfinite(low) and math.isfinite(high)
    assert -1.0 <= low <= high <= 1.0
    rho, low, high = spearman_interval([2.0] * 6, list(range(6)), resamples=200)
    assert math.isnan(rho) and math.isnan(low) and math.isnan(high)


def test_spearman_interval_is_reproducible():
    x = np.random.default_rng(11).normal(size=40)
    y = x + np.random.default_rng(12).normal(size=40)
    assert spearman_interval(x, y, resamples=300, seed=3) == spearman_interval(
        x, y, resamples=300, seed=3
    )


# ---------------------------------------------------------------------------------------
# IGD+
# ---------------------------------------------------------------------------------------


def _igd_plus_by_loops(front, reference_set):
    total = 0.0
    for z in reference_set:
        best = math.inf
        for a in front:
            best = min(
                best, math.sqrt(sum(max(zi - ai, 0.0) ** 2 for zi, ai in zip(z, a, strict=True)))
            )
        total += best
    return total / len(reference_set)


@pytest.mark.parametrize("d", [1, 2, 3, 5])
def test_igd_plus_matches_brute_force(d):
    rng = np.random.default_rng(d)
    for _ in range(5):
        front = rng.normal(size=(rng.integers(1, 30), d))
        reference_set = rng.normal(size=(rng.integers(1, 30), d))
        assert igd_plus(front, reference_set) == pytest.approx(
            _igd_plus_by_loops(front, reference_set), rel=1e-12, abs=1e-15
        )


def test_igd_plus_in_blocks_matches_brute_force(monkeypatch):
    import mofql.quality.metrics as metrics

    # a tiny block size forces the reference set through in many pieces
    monkeypatch.setattr(metrics, "_BLOCK_ELEMENTS", 7)
    rng = np.random.default_rng(13)
    front, reference_set = rng.normal(size=(4, 3)), rng.normal(size=(23, 3))
    assert igd_plus(front, reference_set) == pytest.approx(
        _igd_plus_by_loops(front, reference_set), rel=1e-12
    )


@pytest.mark.parametrize("seed", range(6))
def test_igd_plus_matches_moocore(seed):
    moocore = pytest.importorskip("moocore")
    rng = np.random.default_rng(100 + seed)
    d = 2 + seed % 3
    front = rng.uniform(size=(rng.integers(1, 60), d))
    reference_set = rng.uniform(size=(rng.integers(1, 60), d))
    # moocore minimises: negating both sets turns our maximisation into its problem
    expected = moocore.igd_plus(-front, ref=-reference_set)
    assert igd_plus(front, reference_set) == pytest.approx(expected, rel=1e-10)


def test_igd_plus_of_the_reference_set_itself_is_zero():
    reference_set = np.random.default_rng(14).normal(size=(25, 3))
    assert igd_plus(reference_set, reference_set) == 0.0
    # a front dominating every reference point is as good
    assert igd_plus(reference_set + 0.1, reference_set) == 0.0
    # one short by 0.1 everywhere is not (points far apart, so each one's nearest is its own)
    spread = 3.0 * np.eye(3)
    assert igd_plus(spread - 0.1, spread) == pytest.approx(0.1 * math.sqrt(3), rel=1e-12)


def test_igd_plus_hand_case():
    # Ishibuchi et al. (2015) example 4, negated into maximisation: A is better than B
    reference_set = -np.array([10, 0, 6, 1, 2, 2, 1, 6, 0, 10], dtype=float).reshape(-1, 2)
    a = -np.array([4, 2, 3, 3, 2, 4], dtype=float).reshape(-1, 2)
    b = -np.array([8, 2, 4, 4, 2, 8], dtype=float).reshape(-1, 2)
    # (in the paper's minimisation) distance from each reference point to the nearest point
    # of A: (10,0)-(4,2): 2; (6,1)-(4,2): 1; (2,2)-(3,3): sqrt 2; (1,6)-(2,4): 1;
    # (0,10)-(2,4): 2. Of B: (10,0)-(8,2): 2; (6,1)-(8,2): sqrt 5; (2,2)-(4,4): sqrt 8;
    # (1,6)-(2,8): sqrt 5; (0,10)-(2,8): 2. (The paper gives 1.483 and 2.260.)
    assert igd_plus(a, reference_set) == pytest.approx((6 + math.sqrt(2)) / 5, rel=1e-12)
    expected_b = (4 + 2 * math.sqrt(5) + 2 * math.sqrt(2)) / 5
    assert igd_plus(b, reference_set) == pytest.approx(expected_b, rel=1e-12)


@pytest.mark.parametrize(
    ("front", "reference_set"),
    [
        (np.zeros((0, 3)), np.zeros((2, 3))),
        (np.zeros((2, 3)), np.zeros((0, 3))),
        (np.zeros((2, 3)), np.zeros((2, 2))),
        (np.zeros(3), np.zeros((2, 3))),
        (np.array([[0.0, math.nan, 0.0]]), np.zeros((2, 3))),
    ],
)
def test_igd_plus_rejects_bad_input(front, reference_set):
    with pytest.raises(ValueError):
        igd_plus(front, reference_set)


# ---------------------------------------------------------------------------------------
# sparsity, expected utility, cardinality
# ---------------------------------------------------------------------------------------


def _sparsity_as_morl_baselines(front):
    # a literal transcription of morl_baselines/common/performance_indicators.py
    if len(front) < 2:
        return 0.0
    value = 0.0
    front = np.array(front)
    for dim in range(len(front[0])):
        objs = np.sort(front.T[dim].copy())
        for i in range(1, len(objs)):
            value += np.square(objs[i] - objs[i - 1])
    return value / (len(front) - 1)


def test_sparsity_hand_case():
    # each objective sorted is 0, 1, 3: squared gaps 1 + 4 = 5, twice, over 3 - 1 points
    front = [[0.0, 0.0], [1.0, 3.0], [3.0, 1.0]]
    assert sparsity(front) == 5.0
    assert sparsity(front[::-1]) == 5.0
    assert sparsity([[1.0, 2.0, 3.0], [2.0, 4.0, 3.0]]) == pytest.approx(1 + 4 + 0)


def test_sparsity_matches_morl_baselines_on_random_fronts():
    rng = np.random.default_rng(15)
    for _ in range(10):
        front = rng.normal(size=(rng.integers(2, 20), rng.integers(1, 5)))
        assert sparsity(front) == pytest.approx(_sparsity_as_morl_baselines(front), rel=1e-12)


def test_sparsity_below_two_points_is_zero():
    assert sparsity([[1.0, 2.0, 3.0]]) == 0.0
    assert sparsity(np.zeros((0, 3))) == 0.0
    assert sparsity([]) == 0.0


def test_expected_utility_hand_case():
    front = [[1.0, 0.0], [0.0, 1.0], [0.6, 0.6]]
    weights = [[1.0, 0.0], [0.0, 1.0], [0.5, 0.5]]
    # best per weight: 1 (first point), 1 (second), 0.6 (third)
    assert expected_utility(front, weights) == pytest.approx((1 + 1 + 0.6) / 3)
    assert expected_utility(front, [0.5, 0.5]) == pytest.approx(0.6)
    assert expected_utility([[2.0, -1.0]], weights) == pytest.approx((2 - 1 + 0.5) / 3)


@pytest.mark.parametrize(
    ("front", "weights"),
    [
        (np.zeros((0, 2)), [[1.0, 0.0]]),
        ([[1.0, 2.0]], np.zeros((0, 2))),
        ([[1.0, 2.0]], [[1.0, 0.0, 0.0]]),
        ([[1.0, 2.0]], [[math.inf, 0.0]]),
    ],
)
def test_expected_utility_rejects_bad_input(front, weights):
    with pytest.raises(ValueError):
        expected_utility(front, weights)


def test_cardinality():
    assert cardinality(np.zeros((7, 3))) == 7
    assert cardinality([[1.0, 2.0]]) == 1
    assert cardinality([]) == 0
    with pytest.raises(ValueError):
        cardinality([1.0, 2.0, 3.0])
    with pytest.raises(ValueError):
        cardinality([[1.0, math.nan, 3.0]])


# ---------------------------------------------------------------------------------------
# mofql.pareto.hypervolume against moocore
# ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("n", [1, 5, 40, 159, 161, 500])
def test_pareto_hypervolume_matches_moocore(n):
    moocore = pytest.importorskip("moocore")
    rng = np.random.default_rng(200 + n)
    for _ in range(3):
        # some points do not dominate the reference: both sides must ignore them
        points = rng.uniform(-0.3, 1.0, size=(n, 3))
        reference = rng.uniform(-0.2, 0.2, size=3)
        expected = moocore.hypervolume(-points, ref=-reference)
        assert hypervolume(points, reference) == pytest.approx(expected, rel=1e-10, abs=1e-14)
