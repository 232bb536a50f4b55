"""The `mofql` command line: train, evaluate, act, rollout, and companion packages' verbs.

Installed companion packages add their verbs (the service: serve, worker, db, token).

Bad arguments end with one readable line on stderr and exit status 2, never a traceback.

Building the parser loads no learner (numba) and no service (FastAPI): a verb imports what it
needs when it runs, and `compare`, whose defaults and help come from the learner, adds its
arguments only when it is the verb parsed (`_Parser.defer`). So `mofql --help` and the
service's clients start in a fraction of a second (docs/performance.md).
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import signal
import sys
import tomllib
from collections.abc import Callable
from importlib.metadata import entry_points
from pathlib import Path
from typing import TYPE_CHECKING, Any, NoReturn

from mofql.preference import ANGLE_TOLERANCE, AXES, angle
from mofql.presets import PRESETS

if TYPE_CHECKING:
    import numpy as np

    from mofql.config import TrainConfig
    from mofql.policy import Policy
    from mofql.tracking import Tracking
    from mofql.train import TrainResult


class UsageError(Exception):
    """A mistake of the user's, reported as one line."""


class _ArgumentError(UsageError):
    """A malformed command line, already phrased with the command's name."""


class _Parser(argparse.ArgumentParser):
    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._deferred: list[Callable[[argparse.ArgumentParser], None]] = []

    def defer(self, add_arguments: Callable[[argparse.ArgumentParser], None]) -> None:
        """Add these arguments only once this parser parses or shows its help: they need
        modules that building every verb's parser must not import."""
        self._deferred.append(add_arguments)

    def _complete(self) -> None:
        while self._deferred:
            self._deferred.pop(0)(self)

    def parse_known_args(self, args=None, namespace=None):  # type: ignore[override]
        self._complete()
        return super().parse_known_args(args, namespace)

    def format_usage(self) -> str:
        self._complete()
        return super().format_usage()

    def format_help(self) -> str:
        self._complete()
        return super().format_help()

    def error(self, message: str) -> NoReturn:
        raise _ArgumentError(f"{self.prog}: error: {message} (see {self.prog} --help)")


def _parse_value(text: str) -> Any:
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def _read_config_file(path: Path) -> dict[str, Any]:
    """Settings from a JSON file, or a TOML file (`.toml`)."""
    try:
        text = path.read_text()
    except OSError as error:
        raise UsageError(f"cannot read config file {path}: {error.strerror}") from None
    try:
        loaded = tomllib.loads(text) if path.suffix == ".toml" else json.loads(text)
    except (json.JSONDecodeError, tomllib.TOMLDecodeError) as error:
        kind = "TOML" if path.suffix == ".toml" else "JSON"
        raise UsageError(f"config file {path} is not valid {kind}: {error}") from None
    if not isinstance(loaded, dict):
        raise UsageError(f"config file {path} must hold an object (a table) of settings")
    return loaded


def add_config_arguments(parser: argparse.ArgumentParser) -> None:
    """The flags that make a training config (`config_values` reads them)."""
    parser.add_argument("--preset", choices=PRESETS, default="default")
    parser.add_argument("--config", help="JSON or TOML (.toml) file of TrainConfig settings")
    parser.add_argument(
        "--set", action="append", metavar="KEY=VALUE", help="one setting (value as JSON)"
    )
    parser.add_argument("--episodes", type=int)
    parser.add_argument(
        "--n-rays",
        "--rays",  # its first name, kept
        dest="n_rays",
        type=int,
        help="n_rays, H: the number of rays (the ray list itself: --set 'rays=[[t, p], ...]')",
    )
    parser.add_argument("--tau", type=float)
    parser.add_argument("--gamma", type=float)
    parser.add_argument("--alpha", type=float)
    parser.add_argument("--seed", type=int)


def set_values(items: list[str] | None) -> dict[str, Any]:
    """The settings of repeated `--set KEY=VALUE` (each value read as JSON)."""
    values: dict[str, Any] = {}
    for item in items or []:
        key, sep, text = item.partition("=")
        if not sep or not key:
            raise UsageError(f"--set takes KEY=VALUE, got {item!r}")
        values[key] = _parse_value(text)
    return values


def config_values(args: argparse.Namespace) -> dict[str, Any]:
    """The settings the flags of `add_config_arguments` give (the rest stay defaults)."""
    values: dict[str, Any] = {}
    if args.config:
        values.update(_read_config_file(Path(args.config)))
    values.update(set_values(args.set))
    for name in ("episodes", "n_rays", "tau", "gamma", "alpha", "seed"):
        value = getattr(args, name)
        if value is not None:
            values[name] = value
    return values


def _config_from_args(args: argparse.Namespace) -> TrainConfig:
    from mofql.config import TrainConfig

    return TrainConfig.preset(args.preset, **config_values(args))


def _train(args: argparse.Namespace) -> int:
    from mofql._progress_bar import ProgressReporter
    from mofql.train import Reporters, run

    config = _config_from_args(args)
    tracking = _tracking(args, config)  # None: not tracked
    progress = ProgressReporter(config.episodes, enabled=not args.quiet)
    try:
        result = run(
            config,
            progress if tracking is None else Reporters(progress, tracking),
            threads=args.threads,
        )
    except BaseException as error:
        if tracking is not None:
            tracking.end("KILLED" if isinstance(error, KeyboardInterrupt) else "FAILED")
        raise
    finally:
        progress.close()
    result.policy.save(args.out)
    if tracking is not None:
        tracking.finish(Path(args.out).read_bytes(), lambda: _curve(result, tracking.run.name))
    if args.metrics:
        Path(args.metrics).write_text(
            "".join(json.dumps(m.to_dict()) + "\n" for m in result.metrics)
        )
    summary = {
        "episodes": result.episodes_done,
        "steps": result.steps,
        "wall_time_s": round(result.wall_time, 3),
        "microseconds_per_step": round(1e6 / result.steps_per_second, 1),
        "outcomes": result.outcome_counts,
        "final_global_hypervolume": result.metrics[-1].global_hypervolume,
        "policy": str(args.out),
    }
    if args.json:
        print(json.dumps(summary))
    else:
        print(
            f"trained {summary['episodes']} episodes, {summary['steps']} steps in "
            f"{summary['wall_time_s']:.1f} s ({summary['microseconds_per_step']:.0f} us/step)"
        )
        print("outcomes: " + ", ".join(f"{k} {v}" for k, v in result.outcome_counts.items()))
        print(f"final global hypervolume: {summary['final_global_hypervolume']:.4f}")
        print(f"policy written to {args.out}")
    return 0


def _curve(result: TrainResult, name: str) -> tuple:
    """The arguments of `mofql.plots.curve_figure` that draw `result`'s learning curve."""
    config = result.policy.config
    hypervolumes = [m.global_hypervolume for m in result.metrics]
    probes = [(m.episode, m.probe) for m in result.metrics if m.probe is not None]
    title = f"Learning curve of {name}"
    return hypervolumes, title, probes, config.probe_every, config.probe_starts


def _tracking(args: argparse.Namespace, config: TrainConfig) -> Tracking | None:
    """The run's tracking (docs/tracking.md) on the `--track` targets, by default those of
    `MOFQL_TRACKING`; None without any."""
    from mofql.tracking import EXPERIMENT, TrackedRun, Tracking, parse_targets

    spec = ",".join(args.track) if args.track else os.environ.get("MOFQL_TRACKING", "")
    targets = parse_targets(spec)
    if not targets:
        return None
    run = TrackedRun(args.run_name or Path(args.out).stem, args.experiment or EXPERIMENT)
    return Tracking(targets, config, run)


def given_preference(args: argparse.Namespace) -> tuple[float, float] | None:
    """The preference of the flags `add_preference_arguments` adds: `--preference NAME` (an
    axis, `mofql.preference.AXES`) or `--theta` and `--phi` (each as `mofql.preference.angle`
    takes it); None when none of them is given."""
    given = (args.theta is not None, args.phi is not None)
    if args.preference is not None:
        if any(given):
            raise UsageError("give --preference or --theta and --phi, not both")
        return AXES[args.preference]
    if not any(given):
        return None
    if not all(given):
        raise UsageError("give both --theta and --phi (or --preference NAME instead)")
    return angle(args.theta, "--theta"), angle(args.phi, "--phi")


def preference_of(args: argparse.Namespace) -> tuple[float, float]:
    """`given_preference`, which must be given."""
    chosen = given_preference(args)
    if chosen is None:
        raise UsageError(f"give --theta and --phi, or --preference ({', '.join(AXES)})")
    return chosen


def add_preference_arguments(parser: argparse.ArgumentParser) -> None:
    """`--theta`, `--phi` and `--preference` (`given_preference` reads them)."""
    angle_help = f"an angle in [0, pi/2] (rad; up to {ANGLE_TOLERANCE:g} outside is the bound)"
    parser.add_argument("--theta", type=float, help=angle_help)
    parser.add_argument("--phi", type=float, help=angle_help)
    parser.add_argument(
        "--preference",
        choices=tuple(AXES),
        help="an axis preference instead of --theta and --phi: evade (theta pi/2, phi 0), "
        "target (pi/2, pi/2) or obstacle (0, 0)",
    )


def _evaluate(args: argparse.Namespace) -> int:
    from mofql.evaluation import evaluate
    from mofql.policy import Policy
    from mofql.starts import evaluation_starts

    policy = Policy.load(args.policy)
    starts = None
    if args.starts is not None:
        starts = evaluation_starts(policy.config.replace(eval_starts=args.starts))
    chosen = given_preference(args)  # none: every training ray
    result = evaluate(policy, None if chosen is None else [chosen], starts)
    if args.json:
        print(json.dumps(result.to_dict()))
        return 0
    print(f"global hypervolume {result.global_hypervolume:.4f}")
    header = (
        f"{'theta':>6} {'phi':>6}  {'return (EP, ET, EO)':>24}  {'target':>6} {'capt':>5} "
        f"{'coll':>5} {'out':>5} {'time':>5}  {'min d_EO':>8}"
    )
    print(header)
    for p in result.preferences:
        rates = p.outcome_rates
        ret = ", ".join(f"{v:6.2f}" for v in p.mean_return)
        print(
            f"{p.theta:6.3f} {p.phi:6.3f}  {ret:>24}  {rates['target']:6.2f} "
            f"{rates['captured']:5.2f} {rates['collision']:5.2f} {rates['out_of_bounds']:5.2f} "
            f"{rates['timeout']:5.2f}  {p.mean_min_obstacle_distance:8.2f}"
        )
    # the return front of these preferences in the policy's own game, undiscounted, from a
    # reference of that game: not the service's held-out return hypervolume (`compare`)
    print(
        f"return front (undiscounted): {result.cardinality} points, undiscounted return "
        f"hypervolume {result.front_hypervolume:.2f} from {result.front_reference[0]:.2f} per "
        f"objective, expected utility {result.expected_utility:.3f}"
    )
    print(
        "(the service's held-out return hypervolume is another measure, discounted, from "
        "200 held-out starts: mofql compare --policy FILE)"
    )
    return 0


def parse_state(values: list[float] | None) -> np.ndarray:
    """The game state of `--state EX EY EHEADING PX PY [PHEADING]`."""
    from mofql.game import game_state

    if values is None or len(values) not in (5, 6):
        raise UsageError("--state takes EX EY EHEADING PX PY [PHEADING]")
    return game_state(tuple(values[:3]), tuple(values[3:]))  # type: ignore[arg-type]


def _state_or_observation(args: argparse.Namespace, policy: Policy):
    if (args.state is None) == (args.observation is None):
        raise UsageError("give either --state or --observation")
    if args.observation is not None:
        return None, args.observation
    state = parse_state(args.state)
    return state, policy.observe(state)


def resolve_policy(args: argparse.Namespace) -> None:
    """Which policy `act` / `rollout` ask: `--policy FILE` (a policy file) or `--job ID` (a
    job on the service, with the service's verbs installed). The positional form is taken
    only when it names an existing file, so no argument is ever guessed to be a job id."""
    positional = args.positional
    args.positional = None
    job = getattr(args, "job", None)
    given = sum(value is not None for value in (args.policy, job, positional))
    if given != 1:
        raise UsageError(
            f"{args.command}: give one of --policy FILE (a policy file) and --job ID (a job's "
            "policy on the service)"
        )
    if positional is not None:
        if not Path(positional).is_file():
            raise UsageError(
                f"{args.command}: no policy file {positional}: give --policy FILE for a file, "
                f"or --job {positional} for a job on the service"
            )
        args.policy = positional


def _act(args: argparse.Namespace) -> int:
    from mofql.policy import Policy

    resolve_policy(args)
    theta, phi = preference_of(args)
    policy = Policy.load(args.policy)
    _, observation = _state_or_observation(args, policy)
    explanation = policy.explain(observation, theta, phi)
    fired = [
        (int(r), float(s), int(a), float(v))
        for r, s, a, v in zip(
            explanation.rules,
            explanation.strengths,
            explanation.actions,
            explanation.action_values,
            strict=True,
        )
    ]
    if args.json:  # the service's answer, `mofql act --job` prints the same
        print(json.dumps(explanation.to_dict()))
        return 0
    print_action(explanation.steering, fired)
    return 0


def print_action(steering: float, rules: list[tuple[int, float, int, float]]) -> None:
    """The steering and each fired `(rule, strength, action, action steering)`, readably."""
    print(f"steering {steering:.6f} rad")
    for rule, strength, action, value in rules:
        print(f"  rule {rule:5d}  strength {strength:.4f}  action {action} ({value:+.4f} rad)")


def print_rollout(outcome: str, steps: int, episode_return, least_distance: float) -> None:
    """One rollout's outcome, length, vector return and least obstacle distance."""
    ret = ", ".join(f"{v:.3f}" for v in episode_return)
    print(
        f"{outcome} after {steps} steps; return (EP, ET, EO) = ({ret}); "
        f"least obstacle distance {least_distance:.3f} m"
    )


def _rollout(args: argparse.Namespace) -> int:
    from mofql.policy import Policy

    resolve_policy(args)
    theta, phi = preference_of(args)
    policy = Policy.load(args.policy)
    rollout = policy.rollout(parse_state(args.state), theta, phi)
    if args.plot:
        from mofql.plots import save_trajectory

        save_trajectory(args.plot, policy.config, rollout.trajectory, rollout.outcome, theta, phi)
    if args.json:  # the service's answer, `mofql rollout --job` prints the same
        print(json.dumps(rollout.to_dict()))
        return 0
    print_rollout(
        rollout.outcome, rollout.steps, rollout.episode_return, rollout.min_obstacle_distance
    )
    return 0


def _compare(args: argparse.Namespace) -> int:
    from mofql.planner import PlannerSettings
    from mofql.quality import harness, report

    if args.policy is not None:
        return _compare_policy(args)
    methods = tuple(m.strip() for m in args.methods.split(",") if m.strip())
    if "morl-baselines" in methods:
        from mofql.quality.morl_baselines import require_baselines

        try:
            require_baselines()  # missing MORL-Baselines fails here, before any training
        except ImportError as error:
            raise UsageError(str(error)) from None
    reference = None if args.reference is None else tuple(args.reference)
    settings = harness.Settings(
        methods=methods,
        seeds=args.seeds,
        episodes=args.episodes,
        starts=args.starts,
        start_seed=args.start_seed,
        discount=args.discount,
        mofql_overrides=set_values(args.set),
        evaluation_overrides=set_values(args.eval_set),
        workers=args.workers,
        claims=args.claims,
        scenarios=_scenario_names(args.scenarios),
        stream=args.stream,
        final=args.final,
        planner=PlannerSettings(beam=args.beam),
        baselines_steps=args.baselines_steps,
    )
    say = (lambda message: None) if args.quiet else (lambda m: print(m, file=sys.stderr))
    comparison = harness.compare(settings, say)
    command = "mofql " + shlex.join(args.argv)
    report.write(comparison, args.out, command, reference, figures=not args.no_figures)
    print(f"wrote {Path(args.out) / 'quality.md'} and quality.csv in {comparison.wall_time:.0f} s")
    return 0


def _scenario_names(text: str) -> tuple[str, ...]:
    """`--scenarios`: comma-separated names of mofql.scenarios.SCENARIOS, or `all`; the
    standard scenario is always measured, first."""
    from mofql.quality.harness import MAIN_SCENARIO
    from mofql.scenarios import SCENARIOS

    names = [n.strip() for n in text.split(",") if n.strip()]
    if names == ["all"]:
        names = list(SCENARIOS)
    return tuple(n for n in dict.fromkeys(names) if n != MAIN_SCENARIO)


def _compare_policy(args: argparse.Namespace) -> int:
    """The harness's measurement of one policy file (what a finished job stores)."""
    from mofql.policy import Policy
    from mofql.quality.stored import evaluate_policy

    evaluation = evaluate_policy(
        Policy.load(args.policy), args.starts, args.start_seed, args.discount
    )
    if args.json:
        print(json.dumps(evaluation))
        return 0
    print(
        f"{evaluation['starts']} held-out starts (seed {evaluation['start_seed']}), "
        f"returns discounted by {evaluation['discount']}"
    )
    print(
        f"{'preference':<16} {'target':>6} {'capt':>5} {'coll':>5} {'out':>5} {'time':>5}  "
        f"{'least d_EO':>10}  {'discounted return (EP, ET, EO)':>30}"
    )
    for row in evaluation["preferences"]:
        rates = row["outcome_rates"]
        ret = ", ".join(f"{v:6.2f}" for v in row["mean_discounted_return"])
        print(
            f"{row['preference']:<16} {rates['target']:6.2f} {rates['captured']:5.2f} "
            f"{rates['collision']:5.2f} {rates['out_of_bounds']:5.2f} {rates['timeout']:5.2f}  "
            f"{row['mean_least_obstacle_distance']:10.2f}  {ret:>30}"
        )
    front = evaluation["front"]
    print(
        f"held-out return front: {front['cardinality']} points, held-out return hypervolume "
        f"{front['hypervolume']:.3f} m^3 from {tuple(front['reference'])} (discounted; a job's "
        f"quality), expected utility {front['expected_utility']:.3f}"
    )
    return 0


def _add_policy_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--policy", metavar="FILE", help="a policy file")
    parser.add_argument(
        "positional", nargs="?", metavar="FILE", help="a policy file (as --policy FILE)"
    )


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="mofql", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    train = sub.add_parser("train", help="train a policy and write the policy file")
    add_config_arguments(train)
    train.add_argument("--out", default="policy.npz", help="policy file (default policy.npz)")
    train.add_argument("--metrics", help="write per-episode metrics as JSON lines")
    train.add_argument("--quiet", action="store_true", help="no progress bar")
    train.add_argument(
        "--threads",
        type=int,
        default=1,
        help="threads for each step's rule updates (default 1; the same result, sooner at large H)",
    )
    train.add_argument("--json", action="store_true", help="print the summary as JSON")
    train.add_argument(
        "--track",
        action="append",
        metavar="TARGET",
        help="track the run (repeatable): mlflow:<tracking URI> (e.g. mlflow:sqlite:///runs.db) "
        "or tensorboard:<log dir>; default: those of MOFQL_TRACKING (docs/tracking.md)",
    )
    train.add_argument(
        "--experiment", help="the MLflow experiment of a tracked run (default mofql)"
    )
    train.add_argument(
        "--run-name", help="the tracked run's name (default: the --out file's name, policy)"
    )
    train.set_defaults(handler=_train)

    evaluate = sub.add_parser("evaluate", help="evaluate a policy on the fixed starts")
    evaluate.add_argument("policy")
    add_preference_arguments(evaluate)
    evaluate.add_argument("--starts", type=int, help="number of evaluation starts")
    evaluate.add_argument("--json", action="store_true")
    evaluate.set_defaults(handler=_evaluate)

    act = sub.add_parser("act", help="the steering angle for a state and a preference")
    _add_policy_arguments(act)
    act.add_argument("--state", type=float, nargs="+", metavar="V", help="EX EY EH PX PY [PH]")
    act.add_argument(
        "--observation",
        type=float,
        nargs="+",
        metavar="X",
        help="the fuzzy inputs instead of a state, as many as the policy's inputs: "
        "D_ET D_EP D_EO B_E (inputs paper), D_ET D_EP D_EO BETA_T BETA_P (bearings), ...",
    )
    add_preference_arguments(act)
    act.add_argument("--json", action="store_true")
    act.set_defaults(handler=_act)

    rollout = sub.add_parser("rollout", help="one greedy episode of a preference")
    _add_policy_arguments(rollout)
    rollout.add_argument(
        "--state", type=float, nargs="+", metavar="V", required=True, help="EX EY EH PX PY [PH]"
    )
    add_preference_arguments(rollout)
    rollout.add_argument("--plot", metavar="PNG", help="draw the trajectory into this file")
    rollout.add_argument("--json", action="store_true")
    rollout.set_defaults(handler=_rollout)
    compare = sub.add_parser(
        "compare",
        help="MO-FQL beside scalarised FQL and controllers on held-out starts (docs/quality.md)",
    )
    compare.defer(_add_compare_arguments)
    compare.set_defaults(handler=_compare)
    _add_companion_commands(sub)
    return parser


def _add_compare_arguments(compare: argparse.ArgumentParser) -> None:
    from mofql.evaluation import START_STREAMS
    from mofql.planner import BEAM
    from mofql.quality.harness import DEFAULT_METHODS
    from mofql.scenarios import SCENARIOS

    compare.add_argument(
        "--policy", help="measure this policy file alone (what a finished job stores)"
    )
    compare.add_argument("--json", action="store_true", help="with --policy: print JSON")
    compare.add_argument(
        "--methods",
        default=",".join(DEFAULT_METHODS),
        help="comma-separated: mofql, paper, scalarised, scalarised-each, morl-baselines "
        "(the baselines extra), controllers, planner (the yardstick)",
    )
    compare.add_argument(
        "--scenarios",
        default="",
        metavar="NAMES",
        help="comma-separated scenarios measured beside the standard one (the robustness "
        "table), or all: " + ", ".join(SCENARIOS),
    )
    compare.add_argument(
        "--stream",
        choices=tuple(START_STREAMS),
        default="selection",
        help="the held-out starts: selection (for choosing settings; the default) or test "
        "(the final report alone: needs --final)",
    )
    compare.add_argument(
        "--final",
        action="store_true",
        help="this is the final report: it may read the test stream",
    )
    compare.add_argument(
        "--beam", type=int, default=BEAM, help=f"the planner's beam width (default {BEAM})"
    )
    compare.add_argument("--seeds", type=int, default=5, help="seeds per learning method")
    compare.add_argument(
        "--episodes",
        type=int,
        help="training episodes of MO-FQL and of the paper preset (default: each its own, "
        "5000 and the paper's 1000)",
    )
    compare.add_argument(
        "--baselines-steps",
        type=int,
        metavar="N",
        help="training steps (decisions) of each morl-baselines agent per seed (default: as "
        "many as make the MO-FQL run's physics steps)",
    )
    compare.add_argument("--starts", type=int, default=200, help="held-out evaluation starts")
    compare.add_argument("--start-seed", type=int, default=0, help="seed of the held-out starts")
    compare.add_argument(
        "--discount", type=float, default=0.99, help="discount of the evaluated returns per step"
    )
    compare.add_argument(
        "--set", action="append", metavar="KEY=VALUE", help="a setting of the mofql method"
    )
    compare.add_argument(
        "--eval-set",
        action="append",
        metavar="KEY=VALUE",
        help="a scenario setting of the game every method is measured in",
    )
    compare.add_argument(
        "--reference",
        type=float,
        nargs=3,
        metavar=("EVADE", "TARGET", "OBSTACLE"),
        help="hypervolume reference point (default mofql.evaluation.QUALITY_REFERENCE)",
    )
    compare.add_argument(
        "--claims",
        action="store_true",
        help="also the paper preset's sweeps of gamma, tau and H (docs/quality.md)",
    )
    compare.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    compare.add_argument("--out", default="quality", help="output folder (default quality)")
    compare.add_argument("--no-figures", action="store_true", help="tables only")
    compare.add_argument("--quiet", action="store_true", help="no progress lines")


def _add_companion_commands(sub: argparse._SubParsersAction) -> None:
    """Verbs of packages registered under the `mofql.commands` entry point (the core never
    imports them); one whose dependencies are missing says how to install them."""
    for entry in entry_points(group="mofql.commands"):
        try:
            register = entry.load()
        except ImportError as error:
            missing = getattr(error, "name", None) or str(error)
            sub.add_parser(entry.name, help=f"unavailable: needs {missing}").set_defaults(
                handler=_unavailable(entry.name, missing)
            )
            continue
        register(sub)


def _unavailable(name: str, missing: str):
    def handler(args: argparse.Namespace) -> int:
        raise UsageError(f"the {name} commands need {missing}: pip install 'mofql[{name}]'")

    return handler


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        args.argv = sys.argv[1:] if argv is None else list(argv)  # what the user typed
        code = args.handler(args)
        sys.stdout.flush()  # here, so that a closed pipe is a BrokenPipeError caught below
        return code
    except _ArgumentError as error:
        print(error, file=sys.stderr)
        return 2
    except (UsageError, ValueError) as error:
        print(f"mofql: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("mofql: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # the reader of the output stopped (`mofql list --json | head`): end quietly, as a
        # command killed by SIGPIPE does, with no traceback at exit's flush either
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 128 + signal.SIGPIPE


if __name__ == "__main__":
    sys.exit(main())
