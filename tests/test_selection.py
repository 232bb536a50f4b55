from __future__ import annotations

import numpy as np
import pytest

from mofql.pareto import hypervolume
from mofql.selection import action_probabilities

# the paper's Table 1: six single-point Q-sets, reference (0, 0, 0), tau = 1
TABLE_1_SETS = [[12, 3, 2], [9, 7, 5], [3, 13, 2], [6, 9, 8], [4, 4, 10], [1, 1, 14]]
TABLE_1_HYPERVOLUMES = [72, 315, 78, 432, 160, 14]
TABLE_1_NORMALISED = [0.0672, 0.2941, 0.0728, 0.4034, 0.1494, 0.0131]
TABLE_1_PROBABILITIES = [0.1494, 0.1875, 0.1503, 0.2091, 0.1622, 0.1415]


def test_table_1_hypervolumes_normalised_values_and_probabilities():
    hv = np.array([hypervolume([q], [0, 0, 0]) for q in TABLE_1_SETS])
    np.testing.assert_allclose(hv, TABLE_1_HYPERVOLUMES)
    np.testing.assert_allclose(np.round(hv / hv.sum(), 4), TABLE_1_NORMALISED)
    np.testing.assert_allclose(np.round(action_probabilities(hv, 1.0), 4), TABLE_1_PROBABILITIES)
    assert int(np.argmax(action_probabilities(hv, 1.0))) == 3  # a_4 is the most probable


def test_higher_temperature_concentrates_on_the_largest_hypervolume():
    hv = np.array(TABLE_1_HYPERVOLUMES, dtype=float)
    assert action_probabilities(hv, 20.0)[3] > action_probabilities(hv, 2.0)[3]
    np.testing.assert_allclose(action_probabilities(hv, 0.0), 1 / 6)


def test_all_zero_hypervolumes_give_uniform_probabilities():
    np.testing.assert_allclose(action_probabilities(np.zeros(7), 2.0), 1 / 7)


@pytest.mark.parametrize(
    ("hv", "tau", "message"),
    [
        ([], 1.0, "non-empty"),
        ([[1.0, 2.0]], 1.0, "1-D"),
        ([1.0, np.nan], 1.0, "finite"),
        ([1.0, -2.0], 1.0, "negative"),
        ([1.0, 2.0], -1.0, "tau"),
        ([1.0, 2.0], float("inf"), "tau"),
    ],
)
def test_bad_input_raises_value_error(hv, tau, message):
    with pytest.raises(ValueError, match=message):
        action_probabilities(hv, tau)


def test_minmax_stretches_each_rules_hypervolumes_so_that_tau_acts():
    import math

    from mofql.selection import action_probabilities

    # hypervolumes that differ by 0.07%, as a trained rule's do: the paper's sum
    # normalisation is uniform to three decimals at every tau, min-max is not
    hv = np.array([100.0, 100.02, 100.05, 100.07, 100.01, 100.03, 100.06])
    assert action_probabilities(hv, 20.0).max() < 1 / 7 + 1e-3
    for tau in (1.0, 2.0, 5.0, 20.0):
        p = action_probabilities(hv, tau, "minmax")
        x = (hv - hv.min()) / (hv.max() - hv.min())
        np.testing.assert_allclose(p, np.exp(tau * x) / np.exp(tau * x).sum())
    tops = [action_probabilities(hv, tau, "minmax").max() for tau in (0.0, 1.0, 5.0, 20.0)]
    assert tops == sorted(tops) and math.isclose(tops[0], 1 / 7) and tops[-1] > 0.5
    np.testing.assert_allclose(action_probabilities(np.full(7, 3.0), 5.0, "minmax"), 1 / 7)
    with pytest.raises(ValueError, match="normalisation"):
        action_probabilities(hv, 1.0, "softer")
