"""The MORL-Baselines comparison methods: tiny Envelope and GPI-LS runs end to end, their
measurement against the compiled rollouts, the harness's budget option, and that the module
imports where morl-baselines and torch are not installed (the project's test install)."""

from __future__ import annotations

import math
import subprocess
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

pytest.importorskip("morl_baselines")

import torch

from mofql.config import TrainConfig
from mofql.controllers import CONTROLLERS
from mofql.evaluation import held_out_starts, measurement_config
from mofql.game import OUTCOMES, RUNNING
from mofql.quality import report
from mofql.quality.harness import Preference, Settings, compare
from mofql.quality.morl_baselines import METHODS, play, train_and_play
from mofql.rollouts import play_batch

ROOT = Path(__file__).resolve().parents[2]
PROJECT_PYTHON = ROOT / ".venv" / "bin" / "python"
TINY_STEPS = {"envelope": 300, "gpi-ls": 200}  # GPI-LS's weight selection costs the more


@pytest.mark.parametrize("method", METHODS)
def test_a_tiny_run_returns_well_formed_episodes(method):
    config = TrainConfig()
    prefs = [
        Preference("target only", math.pi / 2, math.pi / 2),
        Preference("obstacle only", 0.0, 0.0),
    ]
    starts = held_out_starts(config, 3, 0)
    steps = TINY_STEPS[method]
    result = train_and_play(config, prefs, starts, 0.99, steps, 0, method=method)
    assert result.seconds > 0
    # every decision holds its steering for k physics steps, but the one an outcome ends
    k = config.decision_interval
    assert steps * k - (result.episodes + 1) * (k - 1) <= result.physics_steps <= steps * k
    episodes = result.played
    assert episodes.outcomes.shape == episodes.steps.shape == (2, 3)
    assert episodes.returns.shape == episodes.discounted_returns.shape == (2, 3, 3)
    assert episodes.least_obstacle_distance.shape == (2, 3)
    assert np.all((episodes.outcomes > RUNNING) & (episodes.outcomes < len(OUTCOMES)))
    # steps are physics steps, the time limit's unit
    assert np.all((episodes.steps >= 1) & (episodes.steps <= config.max_steps))
    for array in episodes[2:]:
        assert np.all(np.isfinite(array))
    # the least distance includes the start's
    start_d_eo = np.hypot(starts[:, 0] - config.obstacle_x, starts[:, 1] - config.obstacle_y)
    assert np.all(episodes.least_obstacle_distance <= start_d_eo - config.obstacle_radius + 1e-9)


@pytest.mark.parametrize("method", METHODS)
def test_a_seed_decides_the_run(method):
    config = TrainConfig()
    prefs = [Preference("evade only", math.pi / 2, 0.0)]
    starts = held_out_starts(config, 2, 0)
    first = train_and_play(config, prefs, starts, 0.99, 60, 1, method=method)
    again = train_and_play(config, prefs, starts, 0.99, 60, 1, method=method)
    assert first.physics_steps == again.physics_steps
    for a, b in zip(first.played, again.played, strict=True):
        np.testing.assert_array_equal(a, b)


class _Straight:
    """A Q network that values steering 0 above every other action, for every weight."""

    def __init__(self, config: TrainConfig) -> None:
        self.n_actions = config.n_actions
        self.straight = int(np.flatnonzero(np.asarray(config.actions) == 0.0)[0])

    def eval(self) -> _Straight:
        return self

    def __call__(self, observations, weights):
        q = torch.zeros(len(observations), self.n_actions, 3)
        q[:, self.straight] = 1.0
        return q


def test_the_agents_are_measured_as_the_compiled_rollouts_measure():
    # an agent that always steers 0, deciding every 5 steps, is the straight controller
    config = TrainConfig()
    assert config.decision_interval == 5
    game = measurement_config(config)
    starts = held_out_starts(game, 20, 0)
    prefs = [Preference("target only", math.pi / 2, math.pi / 2)]
    agent = SimpleNamespace(q_net=_Straight(config))
    episodes = play(agent, "envelope", game, prefs, starts, 0.99)
    expected = play_batch(game, starts, 0.99, controller=CONTROLLERS["straight"])
    np.testing.assert_array_equal(episodes.outcomes, expected.outcomes)
    np.testing.assert_array_equal(episodes.steps, expected.steps)
    for name in ("returns", "discounted_returns", "least_obstacle_distance"):
        np.testing.assert_allclose(getattr(episodes, name), getattr(expected, name), atol=1e-9)


def test_the_baselines_train_for_their_own_budget_and_the_report_says_so(tmp_path):
    settings = Settings(
        methods=("mofql", "morl-baselines"),
        seeds=1,
        episodes=3,
        starts=3,
        workers=1,
        baselines_steps=40,
    )
    comparison = compare(settings)
    rows = [r for r in comparison.rows if r.method in METHODS]
    assert {r.method for r in rows} == set(METHODS)
    assert len(rows) == 2 * 28
    # 40 decisions; the rows count their physics steps, as MO-FQL's rows do
    k = settings.mofql_config(0).decision_interval
    physics = {r.method: r.train_steps for r in rows}
    assert len(physics) == 2 and all(40 < steps <= 40 * k for steps in physics.values())
    mofql_steps = next(r.train_steps for r in comparison.rows if r.method == "mofql")
    report.write(comparison, tmp_path, "mofql compare (test)", figures=False)
    text = (tmp_path / "quality.md").read_text()
    assert (
        "MORL-Baselines' agents (envelope, gpi-ls): 40 decisions (set by `--baselines-steps`) "
        f"of training per seed each, a decision holding its steering for {k} physics steps"
    ) in text
    assert f"envelope {physics['envelope']:,}, gpi-ls {physics['gpi-ls']:,} physics steps" in text
    assert f"the MO-FQL run took {mofql_steps:,} physics steps" in text
    assert "a smaller budget than MO-FQL's" in text


def test_the_module_imports_without_torch():
    if not PROJECT_PYTHON.exists():
        pytest.skip(f"no project virtualenv at {PROJECT_PYTHON}")
    script = (
        "import importlib.util, sys\n"
        "assert importlib.util.find_spec('torch') is None, 'torch is installed here'\n"
        "import mofql.quality.morl_baselines as m\n"
        "assert 'torch' not in sys.modules and 'morl_baselines' not in sys.modules\n"
        "from mofql.config import TrainConfig\n"
        "for train in (m.train_envelope, m.train_gpi_ls):\n"
        "    try:\n"
        "        train(TrainConfig(), 10, 0)\n"
        "    except ImportError as error:\n"
        "        assert \"pip install 'mofql[baselines]'\" in str(error), error\n"
        "    else:\n"
        "        raise AssertionError('trained without torch')\n"
    )
    done = subprocess.run(
        [str(PROJECT_PYTHON), "-c", script],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
