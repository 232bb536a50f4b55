"""The MORL-Baselines comparison method: a tiny Envelope run end to end, and that the module
imports where morl-baselines and torch are not installed (the project's test install)."""

from __future__ import annotations

import math
import subprocess
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("morl_baselines")

from mofql.benchmark.harness import Preference
from mofql.benchmark.morl_baselines import train_and_play
from mofql.config import TrainConfig
from mofql.evaluation import held_out_starts
from mofql.game import OUTCOMES, RUNNING

ROOT = Path(__file__).resolve().parents[2]
PROJECT_PYTHON = ROOT / ".venv" / "bin" / "python"


def test_a_tiny_run_returns_well_formed_episodes():
    config = TrainConfig()
    prefs = [
        Preference("target only", math.pi / 2, math.pi / 2),
        Preference("obstacle only", 0.0, 0.0),
    ]
    starts = held_out_starts(config, 3, 0)
    episodes, seconds = train_and_play(config, prefs, starts, 0.99, 300, 0)
    assert seconds > 0
    assert episodes.outcomes.shape == episodes.steps.shape == (2, 3)
    assert episodes.returns.shape == episodes.discounted_returns.shape == (2, 3, 3)
    assert episodes.least_obstacle_distance.shape == (2, 3)
    assert np.all((episodes.outcomes > RUNNING) & (episodes.outcomes < len(OUTCOMES)))
    assert np.all((episodes.steps >= 1) & (episodes.steps <= config.max_steps))
    for array in episodes[2:]:
        assert np.all(np.isfinite(array))
    # the least distance includes the start's
    start_d_eo = np.hypot(starts[:, 0] - config.obstacle_x, starts[:, 1] - config.obstacle_y)
    assert np.all(episodes.least_obstacle_distance <= start_d_eo - config.obstacle_radius + 1e-9)


def test_a_seed_decides_the_run():
    config = TrainConfig()
    prefs = [Preference("evade only", math.pi / 2, 0.0)]
    starts = held_out_starts(config, 2, 0)
    first, _ = train_and_play(config, prefs, starts, 0.99, 200, 1)
    again, _ = train_and_play(config, prefs, starts, 0.99, 200, 1)
    for a, b in zip(first, again, strict=True):
        np.testing.assert_array_equal(a, b)


def test_the_module_imports_without_torch():
    if not PROJECT_PYTHON.exists():
        pytest.skip(f"no project virtualenv at {PROJECT_PYTHON}")
    script = (
        "import importlib.util, sys\n"
        "assert importlib.util.find_spec('torch') is None, 'torch is installed here'\n"
        "import mofql.benchmark.morl_baselines as m\n"
        "assert 'torch' not in sys.modules and 'morl_baselines' not in sys.modules\n"
        "from mofql.config import TrainConfig\n"
        "try:\n"
        "    m.train_envelope(TrainConfig(), 10, 0)\n"
        "except ImportError as error:\n"
        "    assert \"pip install 'mofql[baselines]'\" in str(error), error\n"
        "else:\n"
        "    raise AssertionError('trained without torch')\n"
    )
    done = subprocess.run(
        [str(PROJECT_PYTHON), "-c", script],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
