from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from mofql.cli import main
from mofql.policy import Policy
from mofql.preference import AXES


@pytest.fixture(scope="module")
def policy_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("cli") / "policy.npz"
    code = main(
        [
            "train",
            "--episodes",
            "5",
            "--rays",
            "3",
            "--set",
            "eval_starts=2",
            "--quiet",
            "--out",
            str(path),
            "--metrics",
            str(path.with_suffix(".jsonl")),
        ]
    )
    assert code == 0
    return path


def test_train_writes_the_policy_and_metrics(policy_file, capsys):
    assert policy_file.exists()
    lines = policy_file.with_suffix(".jsonl").read_text().splitlines()
    assert [json.loads(line)["episode"] for line in lines] == list(range(5))


def test_train_prints_its_outcome_as_json(tmp_path, capsys):
    out = tmp_path / "p.npz"
    assert (
        main(
            [
                "train",
                "--preset",
                "paper",
                "--episodes",
                "2",
                "--rays",
                "2",
                "--quiet",
                "--json",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    summary = json.loads(capsys.readouterr().out)
    assert summary["episodes"] == 2 and summary["policy"] == str(out)
    assert sum(summary["outcomes"].values()) == 2


def test_evaluate_json_and_table(policy_file, capsys):
    assert main(["evaluate", str(policy_file), "--json", "--starts", "3"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert len(result["preferences"]) == 3  # one per training ray
    assert result["cardinality"] == len(result["front"]) >= 1
    assert main(["evaluate", str(policy_file), "--theta", "0.5", "--phi", "0.5"]) == 0
    table = capsys.readouterr().out
    assert "global hypervolume" in table and "0.500  0.500" in table
    # the return hypervolume here is not the one of a job's quality, and says so
    assert main(["evaluate", str(policy_file), "--starts", "3"]) == 0
    table = capsys.readouterr().out
    hypervolume = result["front_hypervolume"]
    assert f"undiscounted return hypervolume {hypervolume:.2f} from -14.14 per objective" in table
    assert "the service's held-out return hypervolume is another measure" in table


def test_act_from_a_state_and_from_an_observation(policy_file, capsys):
    assert (
        main(
            [
                "act",
                str(policy_file),
                "--state",
                "1",
                "5",
                "0",
                "3",
                "1",
                "--theta",
                "0.3",
                "--phi",
                "1.2",
                "--json",
            ]
        )
        == 0
    )
    answer = json.loads(capsys.readouterr().out)
    assert abs(answer["steering"]) <= 1.0472 and answer["rules"]
    assert (
        main(
            [
                "act",
                str(policy_file),
                "--observation",  # the default inputs: d_ET, d_EP, d_EO, beta_T, beta_P
                "9",
                "4",
                "3",
                "0",
                "1.5",
                "--theta",
                "0.3",
                "--phi",
                "1.2",
            ]
        )
        == 0
    )
    assert capsys.readouterr().out.startswith("steering ")


def test_the_readmes_evaluate_commands_run_pi_over_2_rounded_as_pi_over_2(policy_file, capsys):
    evaluate = ["evaluate", str(policy_file), "--starts", "2", "--json"]
    assert main([*evaluate, "--theta", "0.785", "--phi", "1.571"]) == 0
    (rounded,) = json.loads(capsys.readouterr().out)["preferences"]
    assert rounded["phi"] == math.pi / 2
    assert main([*evaluate, "--preference", "target"]) == 0
    (target,) = json.loads(capsys.readouterr().out)["preferences"]
    assert (target["theta"], target["phi"]) == (math.pi / 2, math.pi / 2)
    assert main([*evaluate, "--theta", str(math.pi / 2), "--phi", str(math.pi / 2)]) == 0
    assert json.loads(capsys.readouterr().out)["preferences"] == [target]


@pytest.mark.parametrize("verb", ["act", "rollout"])
def test_a_named_preference_steers_as_its_axis_angles(policy_file, capsys, verb):
    command = [verb, str(policy_file), "--state", "1", "5", "0", "3", "1", "--json"]
    for name, (theta, phi) in AXES.items():
        assert main([*command, "--preference", name]) == 0
        named = json.loads(capsys.readouterr().out)
        assert main([*command, "--theta", repr(theta), "--phi", repr(phi)]) == 0
        assert json.loads(capsys.readouterr().out) == named, name


def test_act_takes_as_many_observation_values_as_the_policys_inputs(tmp_path, capsys):
    # the inputs other than the default's (bearings, 5 values): the paper's 4, with the heading
    path = tmp_path / "paper.npz"
    train = ["train", "--episodes", "2", "--rays", "3", "--set", "inputs=paper", "--quiet"]
    assert main([*train, "--set", "eval_starts=1", "--out", str(path)]) == 0
    capsys.readouterr()
    act = ["act", str(path), "--theta", "0.3", "--phi", "1.2", "--json", "--observation"]
    assert main([*act, "9", "4", "3", "0"]) == 0
    answer = json.loads(capsys.readouterr().out)
    assert abs(answer["steering"]) <= 1.0472 and 1 <= len(answer["rules"]) <= 16
    assert main([*act, "9", "4", "3", "0", "1.5"]) == 2
    err = capsys.readouterr().err
    assert "holds 4 values [d_ET, d_EP, d_EO, b_E] (inputs 'paper'), got 5" in err


def test_rollout_prints_the_outcome(policy_file, capsys):
    assert (
        main(
            [
                "rollout",
                str(policy_file),
                "--state",
                "1",
                "5",
                "0",
                "3",
                "1",
                "--theta",
                "0.7",
                "--phi",
                "0.7",
            ]
        )
        == 0
    )
    assert " after " in capsys.readouterr().out


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["train", "--episodes", "many"], "invalid int value"),
        (["train", "--alpha", "2"], "alpha must be at most 1"),
        (["train", "--threads", "0"], "threads must be an integer from 1 to"),
        (["train", "--set", "colour=red"], "unknown field(s) colour"),
        (["train", "--set", "novalue"], "KEY=VALUE"),
        (["train", "--config", "/no/such.json"], "cannot read config file"),
        (["train", "--track", "wandb:x"], "tracking target 'wandb:x' is not one: give mlflow:"),
        (["evaluate", "/no/such.npz"], "cannot read policy file"),
        (["evaluate", "POLICY", "--theta", "0.3"], "both --theta and --phi"),
        (
            ["evaluate", "POLICY", "--theta", "0.3", "--phi", "1.58"],
            "--phi must be an angle in [0, pi/2] (pi/2 = 1.5707963; up to 0.001 rad outside it",
        ),
        (["evaluate", "POLICY", "--preference", "target", "--phi", "0"], "not both"),
        (["act", "POLICY", "--observation", "1", "2", "3", "0", "0"], "or --preference (evade"),
        (["rollout", "POLICY", "--state", "1", "5", "0", "3", "1"], "--theta and --phi, or"),
        (["act", "POLICY", "--preference", "north"], "invalid choice: 'north'"),
        (
            [
                *("act", "POLICY", "--theta", "3", "--phi", "0"),
                *("--observation", "1", "2", "3", "0", "0"),
            ],
            "theta must be an angle",
        ),
        (["act", "POLICY", "--theta", "0.1", "--phi", "0"], "either --state or --observation"),
        (
            ["act", "POLICY", "--theta", "0.1", "--phi", "0", "--observation", "1", "2", "3"],
            "holds 5 values [d_ET, d_EP, d_EO, beta_T, beta_P] (inputs 'bearings'), got 3",
        ),
        (["act", "POLICY", "--theta", "0.1", "--phi", "0", "--state", "1", "2"], "--state takes"),
        (["fly"], "invalid choice"),
        ([], "required"),
    ],
)
def test_bad_arguments_give_one_line_and_exit_2(argv, message, policy_file, capsys):
    argv = [str(policy_file) if a == "POLICY" else a for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err
    assert len(err.strip().splitlines()) == 1
    assert "Traceback" not in err


def test_console_script_runs_without_a_traceback(tmp_path):
    done = subprocess.run(
        [sys.executable, "-m", "mofql.cli", "evaluate", str(tmp_path / "none.npz")],
        capture_output=True,
        text=True,
    )
    assert done.returncode == 2
    assert done.stderr.strip().startswith("mofql: error: cannot read policy file")


def test_output_cut_short_by_a_pipe_ends_quietly(policy_file):
    # `mofql rollout ... --json | head`: here the reader is gone before the first write
    mofql = [sys.executable, "-m", "mofql.cli"]
    state = ["--state", "1", "5", "0", "8", "5"]
    command = [*mofql, "rollout", str(policy_file), *state, "--theta", "0.5", "--phi", "0.5"]
    with subprocess.Popen(
        [*command, "--json"], stdout=subprocess.PIPE, stderr=subprocess.PIPE
    ) as process:
        assert process.stdout is not None and process.stderr is not None
        process.stdout.close()
        errors = process.stderr.read().decode()
        code = process.wait(60)
    assert "Traceback" not in errors and "BrokenPipeError" not in errors, errors
    assert code == 141  # as a command killed by SIGPIPE


def test_the_readmes_settings_file_trains_with_its_values(tmp_path):
    example = Path(__file__).resolve().parent.parent / "examples" / "settings.toml"
    out = tmp_path / "policy.npz"
    args = ["train", "--config", str(example), "--episodes", "1", "--quiet", "--out", str(out)]
    assert main(args) == 0
    config = Policy.load(out).config
    assert (config.seed, config.n_rays, config.pursuer_speed) == (1, 10, 1.1)
    assert config.episodes == 1  # the flag beside --config overrides it


def test_the_ray_count_flag_is_named_after_its_field(tmp_path, capsys):
    out = tmp_path / "policy.npz"
    assert main(["train", "--episodes", "1", "--n-rays", "4", "--quiet", "--out", str(out)]) == 0
    assert Policy.load(out).config.n_rays == 4
    with pytest.raises(SystemExit):
        main(["train", "--help"])
    assert "the ray list itself: --set 'rays=" in " ".join(capsys.readouterr().out.split())


# what `mofql` prints its help or asks the service with must not load: the service's app and
# database layers, the compiled kernels, the plotting
_HEAVY = ("fastapi", "starlette", "sqlalchemy", "alembic", "uvicorn", "numba", "matplotlib")
_MODULES_AFTER_MAIN = """
import sys
from mofql.cli import main
try:
    main(sys.argv[1:])
except SystemExit:
    pass
print("\\n".join(sorted(sys.modules)), file=sys.stderr)
"""


@pytest.mark.parametrize(
    "args",
    [
        ["--help"],
        ["submit", "--help"],
        ["list", "--url", "http://127.0.0.1:1"],  # nothing listens there: fails fast
        ["status", "some-job", "--url", "http://127.0.0.1:1"],
    ],
)
def test_help_and_the_client_verbs_load_no_service_and_no_kernels(args):
    done = subprocess.run(
        [sys.executable, "-c", _MODULES_AFTER_MAIN, *args], capture_output=True, text=True
    )
    modules = set(done.stderr.splitlines())
    assert "mofql.cli" in modules, done.stderr
    heavy = sorted(m for m in modules if m.split(".")[0] in _HEAVY)
    # of the service, only its verbs' parser (server.cli) is read, for their names and help
    service = sorted(m for m in modules if m.split(".")[0] == "server")
    assert not heavy, heavy
    assert set(service) <= {"server", "server.cli"}, service
