"""The planner that knows the model (mofql.planner): hand-built starts with known answers,
and plans that really attain what they report."""

import math

import numpy as np
import pytest

from mofql.config import TrainConfig
from mofql.controllers import CONTROLLERS
from mofql.env import PursuitEvasionEnv
from mofql.evaluation import DISCOUNT, held_out_starts, measurement_config
from mofql.game import CAPTURED, OUTCOMES, TARGET
from mofql.planner import BEAM_PLAN, DECISION_BONUS, PlannerSettings, decide, plan
from mofql.rollouts import play_batch

CONFIG = measurement_config(TrainConfig())
SMALL = PlannerSettings(beam=64, controllers=False)  # the beam search alone
TARGET_ONLY = [0.0, 1.0, 0.0]
EVADE_ONLY = [1.0, 0.0, 0.0]


def _replay(config: TrainConfig, start, actions, discount: float):
    """The plan's decisions played in the Gymnasium environment, one physics step at a time:
    `(outcome, physics steps, discounted return, return, least d_EO)`."""
    env = PursuitEvasionEnv(config.replace(decision_interval=1))
    _, info = env.reset(options={"state": start})
    total = np.zeros(3)
    plain = np.zeros(3)
    least = info["d_EO"]
    factor = 1.0
    steps = 0
    for action in actions:
        for _ in range(config.decision_interval):
            _, reward, terminated, truncated, info = env.step(np.array([config.actions[action]]))
            total += factor * reward
            plain += reward
            least = min(least, info["d_EO"])
            factor *= discount
            steps += 1
            if terminated or truncated:
                return info["outcome"], steps, total, plain, least
    raise AssertionError("the plan ended before its episode did")


def test_a_free_straight_line_to_the_target_is_won_in_the_obvious_number_of_steps():
    # heading straight at the target 3.45 m away (radius 2), the pursuer far behind: 1.45 m
    # at 0.1 m a step is 15 steps, and nothing is faster than driving straight (the decision's
    # search: its discounted bonus makes the soonest arrival best)
    start = np.array([6.55, 5.0, 0.0, 0.2, 9.8, 0.0])
    plans = decide(CONFIG, start, DISCOUNT, settings=SMALL).target_plans
    assert OUTCOMES[plans.outcomes[0, 0]] == "target"
    assert plans.steps[0, 0] == 15
    assert plans.decisions[0, 0] == 3
    straight = CONFIG.n_actions // 2  # the middle action steers 0
    assert CONFIG.actions[straight] == 0.0
    assert plans.actions[0, 0, :3].tolist() == [straight] * 3
    assert (plans.actions[0, 0, 3:] == -1).all()
    # with the game's rewards alone, weaving costs progress but lengthens the episode: the
    # discounted target return of a 16-step arrival beats the straight line's 15 steps
    straight_return = sum(DISCOUNT**t * 0.1 for t in range(15))
    assert plans.discounted_returns[0, 0, 1] == pytest.approx(
        straight_return + DECISION_BONUS * DISCOUNT**14, abs=1e-6
    )
    unshaped = plan(CONFIG, start, TARGET_ONLY, DISCOUNT, settings=SMALL)
    assert unshaped.outcomes[0, 0] == TARGET
    assert unshaped.discounted_returns[0, 0, 1] > straight_return


def test_a_start_where_capture_is_unavoidable_is_reported_so():
    # the pursuer 0.7 m ahead, head on: the first step moves both before any steering acts
    # (2.1 m/s closing for 0.1 s), leaving 0.49 m, inside the capture radius of 0.5 m
    start = np.array([3.0, 5.0, 0.0, 3.7, 5.0, math.pi])
    decisions = decide(CONFIG, start, DISCOUNT, settings=SMALL)
    assert not decisions.evadable[0]
    assert not decisions.winnable[0]
    assert decisions.evade_plans.outcomes[0, 0] == CAPTURED
    assert decisions.evade_plans.steps[0, 0] == 1


def test_every_plan_attains_the_outcome_and_return_it_reports():
    starts = held_out_starts(CONFIG, 6)
    weights = [TARGET_ONLY, EVADE_ONLY, [0.0, 0.0, 1.0], [0.3, 0.4, 0.3]]
    plans = plan(CONFIG, starts, weights, DISCOUNT, settings=SMALL)
    for w in range(len(weights)):
        for s, start in enumerate(starts):
            decisions = plans.decisions[w, s]
            outcome, steps, total, plain, least = _replay(
                CONFIG, start, plans.actions[w, s, :decisions], DISCOUNT
            )
            assert outcome == OUTCOMES[plans.outcomes[w, s]]
            assert steps == plans.steps[w, s]
            np.testing.assert_allclose(total, plans.discounted_returns[w, s], atol=1e-9)
            np.testing.assert_allclose(plain, plans.returns[w, s], atol=1e-9)
            assert least == pytest.approx(plans.least_obstacle_distance[w, s], abs=1e-9)


def test_the_plan_is_at_least_as_good_as_holding_any_one_steering():
    starts = held_out_starts(CONFIG, 12)
    weights = np.array([TARGET_ONLY, EVADE_ONLY, [0.2, 0.6, 0.2]])
    planned = plan(CONFIG, starts, weights, DISCOUNT, settings=SMALL).scalarised(weights)
    for action in range(CONFIG.n_actions):
        constant = []
        for start in starts:
            total = _replay(CONFIG, start, [action] * 80, DISCOUNT)[2]
            constant.append(weights @ total)
        assert np.all(planned >= np.array(constant).T - 1e-9)


def test_a_wider_beam_finds_plans_as_good_on_these_starts():
    starts = held_out_starts(CONFIG, 8)
    beam_of_8 = PlannerSettings(beam=8, controllers=False)
    narrow = plan(CONFIG, starts, [0.2, 0.6, 0.2], DISCOUNT, settings=beam_of_8)
    wide = plan(CONFIG, starts, [0.2, 0.6, 0.2], DISCOUNT, settings=SMALL)
    w = [0.2, 0.6, 0.2]
    assert wide.scalarised(w).mean() >= narrow.scalarised(w).mean()


def test_with_the_controllers_each_plan_is_at_least_every_controllers_play_and_says_whose():
    # a beam of one (greedy) loses to a controller somewhere; the yardstick then takes the
    # controller's play of that start, exactly as the controller plays it
    starts = held_out_starts(CONFIG, 20)
    weights = np.array([TARGET_ONLY, EVADE_ONLY, [0.2, 0.6, 0.2]])
    greedy = PlannerSettings(beam=1)
    assert greedy.controllers, "the yardstick takes the controllers' plays by default"
    plans = plan(CONFIG, starts, weights, DISCOUNT, settings=greedy)
    beam_only = plan(
        CONFIG, starts, weights, DISCOUNT, settings=PlannerSettings(beam=1, controllers=False)
    )
    scores = plans.scalarised(weights)
    assert np.all(scores >= beam_only.scalarised(weights))
    assert (plans.played_by != BEAM_PLAN).any()
    for code in CONTROLLERS.values():
        played = play_batch(CONFIG, starts, DISCOUNT, controller=code)
        assert np.all(scores >= (played.discounted_returns[0] @ weights.T).T - 1e-12)
        taken = plans.played_by == code
        _, columns = np.nonzero(taken)
        np.testing.assert_array_equal(
            plans.discounted_returns[taken], played.discounted_returns[0][columns]
        )
        np.testing.assert_array_equal(plans.outcomes[taken], played.outcomes[0][columns])
        assert (plans.actions[taken] == -1).all() and (plans.decisions[taken] == 0).all()
    kept = plans.played_by == BEAM_PLAN
    np.testing.assert_array_equal(plans.actions[kept], beam_only.actions[kept])


@pytest.mark.slow
def test_a_slower_pursuer_can_be_evaded_from_every_start():
    starts = held_out_starts(CONFIG, 8)
    slow = CONFIG.replace(pursuer_speed=0.9)
    decisions = decide(slow, starts, DISCOUNT)  # the default beam: a narrow one misses some
    assert decisions.evadable.all()
    # the faster pursuer of the defaults is not evaded from every start (docs/quality.md)
    assert not decide(CONFIG, held_out_starts(CONFIG, 40), DISCOUNT, settings=SMALL).evadable.all()


def test_a_start_the_target_only_plan_wins_is_winnable():
    start = np.array([6.55, 5.0, 0.0, 0.2, 9.8, 0.0])
    decisions = decide(CONFIG, start, DISCOUNT, settings=SMALL)
    assert decisions.winnable[0]
    assert decisions.target_plans.outcomes[0, 0] == TARGET


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: plan(CONFIG, np.zeros(5), TARGET_ONLY, DISCOUNT), "starts must be"),
        (lambda: plan(CONFIG, [[np.nan] * 6], TARGET_ONLY, DISCOUNT), "finite"),
        (lambda: plan(CONFIG, np.zeros(6), [1.0, 0.0], DISCOUNT), "weights must be"),
        (lambda: plan(CONFIG, np.zeros(6), [-1.0, 1.0, 1.0], DISCOUNT), "non-negative"),
        (lambda: plan(CONFIG, np.zeros(6), TARGET_ONLY, 1.5), "discount"),
        (lambda: PlannerSettings(beam=0), "beam"),
        (lambda: PlannerSettings(beam=10**9), "beam"),
        (lambda: PlannerSettings(cell=-1.0), "cell"),
        (lambda: PlannerSettings(headings=True), "headings"),
        (lambda: PlannerSettings(controllers=1), "controllers"),  # type: ignore[arg-type]
    ],
)
def test_bad_input_is_refused_naming_what_was_wrong(call, message):
    with pytest.raises(ValueError, match=message):
        call()


def test_plans_are_cached_by_their_question_and_a_damaged_entry_is_planned_again(
    tmp_path, monkeypatch
):
    monkeypatch.setenv("MOFQL_PLAN_CACHE", str(tmp_path))
    starts = held_out_starts(CONFIG, 3)
    first = plan(CONFIG, starts, TARGET_ONLY, DISCOUNT, settings=SMALL, cache=True)
    (entry,) = tmp_path.glob("*.npz")
    again = plan(CONFIG, starts, TARGET_ONLY, DISCOUNT, settings=SMALL, cache=True)
    for a, b in zip(first, again, strict=True):
        np.testing.assert_array_equal(a, b)
    # another question is another entry
    plan(CONFIG, starts, EVADE_ONLY, DISCOUNT, settings=SMALL, cache=True)
    assert len(list(tmp_path.glob("*.npz"))) == 2
    entry.write_bytes(b"not an npz")
    replanned = plan(CONFIG, starts, TARGET_ONLY, DISCOUNT, settings=SMALL, cache=True)
    np.testing.assert_array_equal(replanned.discounted_returns, first.discounted_returns)
    monkeypatch.setenv("MOFQL_PLAN_CACHE", "")  # no cache
    plan(CONFIG, starts, [0.0, 0.0, 1.0], DISCOUNT, settings=SMALL, cache=True)
    assert len(list(tmp_path.glob("*.npz"))) == 2
