"""The ``underactuated2r`` command line.

Subcommands (``underactuated2r <command> --help`` for each):

* ``demo``: the package's main job, the reference expert on the paper's three cases,
  printing convergence time and final error.
* ``rollout``: one episode of a policy (``expert``, ``paper`` or an SB3 agent) on one
  task; prints the shared metrics and optionally writes the trajectory CSV
  (``underactuated2r.data.trajectory``).
* ``plot``: the paper's Figs. 2–5 layout (errors, speeds, accelerations, torque) from a
  trajectory CSV.
* ``video``: an MP4 or GIF of one episode from the ``rgb_array`` renderer.
* ``dataset create`` / ``dataset verify``: Minari datasets of policy rollouts.
* ``benchmark``: runs one of the repository's ``benchmarks/*.py`` scripts.
* ``analyze``: the characteristics analysis of the seed paper at one equilibrium.

Bad arguments (including invalid env kwargs, an unknown policy or task) print one line
and exit with status 2; a missing optional dependency prints one line and exits with 1.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym

from underactuated2r import _progress
from underactuated2r._validate import finite, integer

__all__ = [
    "build_parser",
    "main",
]


class _ArgumentParser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message}\n")


def _env_kwargs(text: str) -> dict[str, Any]:
    try:
        value = json.loads(text)
    except json.JSONDecodeError as exc:
        raise argparse.ArgumentTypeError(f"--env-kwargs must be a JSON object: {exc.msg}") from exc
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError("--env-kwargs must be a JSON object, e.g. '{\"torque_limit\": 3.0}'")
    return value


def _format_table(rows: Sequence[dict[str, Any]], columns: Sequence[tuple[str, str, str]]) -> str:
    def cell(value: Any, fmt: str) -> str:
        if isinstance(value, float) and math.isnan(value):
            return "—"
        return format(value, fmt)

    header = [title for title, _, _ in columns]
    body = [[cell(row[key], fmt) for _, key, fmt in columns] for row in rows]
    widths = [max(len(h), *(len(r[i]) for r in body)) for i, h in enumerate(header)]
    lines = ["  ".join(h.ljust(w) for h, w in zip(header, widths, strict=True))]
    lines.append("  ".join("-" * w for w in widths))
    lines += ["  ".join(c.rjust(w) for c, w in zip(r, widths, strict=True)) for r in body]
    return "\n".join(lines)


def run_demo(args: argparse.Namespace) -> int:
    from underactuated2r import SteeringExpert
    from underactuated2r.evaluation import evaluate_policy, paper_cases

    env_kwargs = args.env_kwargs or {}
    print("Reference expert (iterative steering, exact-model shooting) on the paper's three cases")
    print(f"env kwargs: {env_kwargs or 'defaults'}; tolerance |e| <= 0.01 rad, |dq| <= 0.05 rad/s\n")
    result = evaluate_policy(SteeringExpert.from_env, paper_cases(), env_kwargs=env_kwargs, progress=args.progress)
    rows = []
    for record in result.records:
        e0 = record.task.initial_error
        rows.append(
            {
                "task": record.task.name,
                "e0": f"({e0[0]:+.2f}, {e0[1]:+.2f})",
                **record.metrics.as_dict(),
            }
        )
    columns = [
        ("task", "task", "s"),
        ("initial error (rad)", "e0", "s"),
        ("success", "success", ""),
        ("convergence time (s)", "convergence_time", ".2f"),
        ("final error (rad)", "final_error", ".2e"),
        ("final speed (rad/s)", "final_speed", ".2e"),
        ("peak |tau| (N m)", "peak_torque", ".2f"),
    ]
    print(_format_table(rows, columns))
    return 0 if all(r.metrics.success for r in result.records) else 1


def _vector2(text: str) -> tuple[float, float]:
    try:
        values = tuple(float(v) for v in text.replace(" ", "").split(","))
    except ValueError:
        values = ()
    if len(values) != 2 or not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"expected two finite numbers 'a,b' (rad), got {text!r}")
    return values  # type: ignore[return-value]


def _integer_at_least(low: int) -> Callable[[str], int]:
    """An argparse ``type``: an integer ``>= low``, checked by ``underactuated2r._validate.integer``."""

    def parse(text: str) -> int:
        try:
            return integer("value", int(text), low=low)
        except ValueError:
            # argparse names the option; the message says what it allows.
            raise argparse.ArgumentTypeError(f"value must be an integer >= {low}, got {text!r}") from None

    return parse


def _number_above(low: float, *, low_open: bool) -> Callable[[str], float]:
    """An argparse ``type``: a finite number ``> low`` (``low_open``) or ``>= low``, via ``_validate.finite``."""

    def parse(text: str) -> float:
        try:
            return finite("value", float(text), low=low, low_open=low_open)
        except ValueError:
            bound = f"{'>' if low_open else '>='} {low:g}"
            raise argparse.ArgumentTypeError(f"value must be a finite number {bound}, got {text!r}") from None

    return parse


_positive_int = _integer_at_least(1)
_nonnegative_int = _integer_at_least(0)
_nonnegative_float = _number_above(0.0, low_open=False)
_positive_float = _number_above(0.0, low_open=True)


def _output_path(*suffixes: str) -> Any:
    """An output file whose folder exists and whose suffix is one of ``suffixes``."""

    def parse(text: str) -> Path:
        path = Path(text)
        if suffixes and path.suffix.lower() not in suffixes:
            raise argparse.ArgumentTypeError(f"{text!r}: the file name must end in {' or '.join(suffixes)}")
        if not path.parent.is_dir():
            raise argparse.ArgumentTypeError(f"{text!r}: folder {str(path.parent)!r} does not exist")
        return path

    return parse


def _existing_file(text: str) -> Path:
    path = Path(text)
    if not path.is_file():
        raise argparse.ArgumentTypeError(f"no such file: {text!r}")
    return path


_TASK_ALIASES = {"case1": 0, "case2": 1, "case3": 2}


def _resolve_task(args: argparse.Namespace, env: Any) -> Any:
    """``case1..3`` (or a paper case's full name), or ``random``: drawn by the env's reset with ``--seed``."""
    from underactuated2r.tasks import Task, paper_cases

    cases = paper_cases()
    names = {c.name: i for i, c in enumerate(cases)}
    if args.task in _TASK_ALIASES or args.task in names:
        task = cases[_TASK_ALIASES.get(args.task, names.get(args.task, 0))]
    elif args.task == "random":
        # The env's own seeded draw: the same task as dataset episodes and training resets with this seed.
        _, info = env.reset(seed=args.seed)
        task = Task(tuple(info["state"]), tuple(info["target"]), name=f"random_seed{args.seed}")
    else:
        choices = ", ".join([*_TASK_ALIASES, *names, "random"])
        raise ValueError(f"--task must be one of {choices}; got {args.task!r}")
    if args.initial_state is not None or args.target is not None:
        initial = args.initial_state if args.initial_state is not None else task.initial_state
        target = args.target if args.target is not None else task.target
        task = Task(tuple(initial), tuple(target), name="custom")
        env.unwrapped.task_from_options(task.options(), env.unwrapped.np_random)  # ValueError on a singular target
    return task


def _make_env_and_policy(args: argparse.Namespace, render_mode: str | None = None) -> tuple[Any, Any, Any]:
    from underactuated2r.evaluation.policies import resolve_policy

    source = resolve_policy(args.policy, args.coefficients)
    kwargs = {**source.env_kwargs, **(args.env_kwargs or {})}
    if render_mode is not None:
        kwargs["render_mode"] = render_mode
    try:
        env = gym.make(source.env_id, **kwargs)
    except TypeError as exc:  # e.g. a kwarg the env does not take
        raise ValueError(f"--env-kwargs: {exc}") from exc
    return source, env, source.build(env)


class _StepHook(gym.Wrapper):
    """Calls ``hook(env, reset=...)`` after every reset and step: progress bars and frame capture.

    The episode itself still runs through the harness's ``rollout``, the one episode loop.
    """

    def __init__(self, env: gym.Env, hook: Callable[..., None]) -> None:
        super().__init__(env)
        self._hook = hook

    def reset(self, **kwargs: Any) -> Any:
        out = self.env.reset(**kwargs)
        self._hook(self.env, reset=True)
        return out

    def step(self, action: Any) -> Any:
        out = self.env.step(action)
        self._hook(self.env, reset=False)
        return out


def _episode_steps(env: Any, max_steps: int | None) -> int | None:
    limit = getattr(getattr(env, "spec", None), "max_episode_steps", None)
    if max_steps is None:
        return limit
    return max_steps if limit is None else min(limit, max_steps)


def run_rollout(args: argparse.Namespace) -> int:
    from underactuated2r.data.trajectory import write_trajectory_csv
    from underactuated2r.evaluation import rollout
    from underactuated2r.metrics import episode_metrics

    source, env, policy = _make_env_and_policy(args)
    try:
        task = _resolve_task(args, env)
        bar = _progress.progress_bar(
            enabled=args.progress, total=_episode_steps(env, args.max_steps), desc=f"{source.name} on {task.name}",
            unit="step",
        )  # fmt: skip

        def tick(_: Any, reset: bool) -> None:
            if not reset:
                bar.update(1)

        try:
            times, states, torques, _ = rollout(
                policy, _StepHook(env, tick), task, seed=args.seed, max_steps=args.max_steps
            )
        finally:
            bar.close()
        base = env.unwrapped
        metrics = episode_metrics(times, states, task.target, torques, base.dt, base.pos_tol, base.vel_tol)
    finally:
        env.close()
    result = {
        "policy": source.name,
        "task": task.name,
        "initial_state": list(task.initial_state),
        "target": list(task.target),
        "seed": args.seed,
        "env_kwargs": args.env_kwargs or {},
        **metrics.as_dict(),
    }
    if args.csv is not None:
        write_trajectory_csv(args.csv, times, states, torques, task.target)
        result["csv"] = str(args.csv)
    if args.json:
        # Strict JSON has no NaN: a convergence time that does not exist is null.
        print(json.dumps({k: None if isinstance(v, float) and math.isnan(v) else v for k, v in result.items()}))
        return 0
    x0, tgt = task.initial_state, task.target
    print(
        f"policy {source.name} on task {task.name}: from ({x0[0]:+.4f}, {x0[1]:+.4f}) to ({tgt[0]:+.4f}, {tgt[1]:+.4f}) rad"
    )
    print(f"seed {args.seed}; env kwargs: {args.env_kwargs or 'defaults'}; {len(torques)} steps")
    rows = [
        ("success", str(metrics.success)),
        ("convergence time (s)", "—" if math.isnan(metrics.convergence_time) else f"{metrics.convergence_time:.2f}"),
        ("final error (rad)", f"{metrics.final_error:.3e}"),
        ("final speed (rad/s)", f"{metrics.final_speed:.3e}"),
        ("peak |tau| (N m)", f"{metrics.peak_torque:.3f}"),
        ("effort (N^2 m^2 s)", f"{metrics.effort:.3f}"),
    ]
    width = max(len(k) for k, _ in rows)
    print("\n".join(f"  {k.ljust(width)}  {v}" for k, v in rows))
    if args.csv is not None:
        print(f"trajectory: {args.csv}")
    return 0


def run_plot(args: argparse.Namespace) -> int:
    from underactuated2r.data.trajectory import read_trajectory_csv
    from underactuated2r.plotting import plot_trajectory

    trajectory = read_trajectory_csv(args.trajectory)
    out = args.out if args.out is not None else args.trajectory.with_suffix(".png")
    panels = tuple(p.strip() for p in args.panels.split(",")) if args.panels else None
    plot_trajectory(
        trajectory.times,
        trajectory.states,
        trajectory.torques,
        trajectory.targets,
        out,
        title=args.title if args.title is not None else args.trajectory.stem,
        window=args.window,
        **({"panels": panels} if panels else {}),
    )
    print(f"figure: {out}")
    return 0


def run_video(args: argparse.Namespace) -> int:
    try:
        import imageio.v2 as imageio
    except ImportError as exc:
        raise ImportError(
            "video needs imageio (and imageio-ffmpeg for .mp4): pip install 'underactuated2r[video]'"
        ) from exc
    from underactuated2r.evaluation import rollout

    source, env, policy = _make_env_and_policy(args, render_mode="rgb_array")
    fps = args.fps or int(env.metadata.get("render_fps", 50))
    base = env.unwrapped
    # One frame every `skip` control steps plays the episode in real time at `fps`.
    skip = args.frame_skip or max(1, round(1.0 / (fps * base.dt)))
    suffix = args.out.suffix.lower()
    writer_kwargs: dict[str, Any] = (
        {"mode": "I", "duration": 1000.0 / fps, "loop": 0} if suffix == ".gif" else {"fps": fps, "macro_block_size": 1}
    )
    try:
        writer = imageio.get_writer(args.out, **writer_kwargs)
    except (ImportError, RuntimeError) as exc:  # no ffmpeg backend for .mp4
        env.close()
        raise ImportError(f"cannot write {suffix} ({exc}); pip install 'underactuated2r[video]'") from exc
    frames = 0
    try:
        task = _resolve_task(args, env)
        bar = _progress.progress_bar(
            enabled=args.progress, total=_episode_steps(env, args.max_steps), desc=f"video {args.out.name}", unit="step"
        )
        steps = 0

        def capture(inner: Any, reset: bool) -> None:
            nonlocal steps, frames
            if not reset:
                steps += 1
                bar.update(1)
            if reset or steps % skip == 0:
                writer.append_data(inner.render())
                frames += 1

        try:
            rollout(policy, _StepHook(env, capture), task, seed=args.seed, max_steps=args.max_steps)
        finally:
            bar.close()
    finally:
        writer.close()
        env.close()
    print(f"video: {args.out} ({frames} frames at {fps} fps, policy {source.name}, task {task.name})")
    return 0


def run_dataset_create(args: argparse.Namespace) -> int:
    try:
        import minari  # noqa: F401
    except ImportError as exc:
        raise ImportError("datasets need minari: pip install 'underactuated2r[data]'") from exc
    from underactuated2r.data.datasets import create_dataset

    dataset = create_dataset(
        args.policy,
        episodes=args.episodes,
        seed=args.seed,
        env_kwargs=args.env_kwargs,
        dataset_id=args.id,
        observation_noise=args.observation_noise,
        max_episode_steps=args.max_episode_steps,
        coefficients=args.coefficients,
        noise_seed=args.noise_seed,
        author=args.author,
        author_email=args.author_email,
        code_permalink=args.code_permalink,
        progress=args.progress,
        overwrite=args.overwrite,
    )
    meta = dataset.storage.metadata
    print(
        f"dataset {dataset.id}: {dataset.total_episodes} episodes, {dataset.total_steps} steps, "
        f"success rate {meta.get('success_rate', math.nan):.2f}"
    )
    print(f"stored at {Path(dataset.storage.data_path).parent}; load with minari.load_dataset({dataset.id!r})")
    return 0


def run_dataset_verify(args: argparse.Namespace) -> int:
    try:
        import minari
    except ImportError as exc:
        raise ImportError("datasets need minari: pip install 'underactuated2r[data]'") from exc
    from underactuated2r.data.datasets import replay_episode

    try:
        dataset = minari.load_dataset(args.id)
    except (FileNotFoundError, ValueError) as exc:
        raise ValueError(f"--id {args.id!r}: {exc}") from exc
    bad = 0
    episodes = _progress.progress(
        range(dataset.total_episodes), enabled=args.progress, total=dataset.total_episodes,
        desc=f"replaying {args.id}", unit="episode",
    )  # fmt: skip
    for i in episodes:
        diff = replay_episode(dataset, i)
        ok = diff["observation_max_abs_diff"] == 0 and diff["reward_max_abs_diff"] == 0
        ok = ok and diff["terminations_equal"] == 1 and diff["truncations_equal"] == 1
        bad += not ok
    print(f"dataset {args.id}: {dataset.total_episodes - bad}/{dataset.total_episodes} episodes replay exactly")
    return 0 if bad == 0 else 1


BENCHMARKS_DIR = Path(__file__).resolve().parents[1] / "benchmarks"


def benchmark_scripts() -> list[str]:
    """The benchmark scripts of a source checkout (none in an installed wheel)."""
    if not BENCHMARKS_DIR.is_dir():
        return []
    return sorted(p.stem for p in BENCHMARKS_DIR.glob("*.py") if p.stem != "common" and not p.stem.startswith("_"))


def run_benchmark(argv: Sequence[str]) -> int:
    """``benchmark NAME [ARGS...]`` runs ``benchmarks/NAME.py ARGS...``; ``benchmark --list`` lists them."""
    scripts = benchmark_scripts()
    if not argv or argv[0] in ("-h", "--help", "--list"):
        if not scripts:
            print(
                "underactuated2r: error: benchmarks/ is not here; the benchmarks run from a source checkout",
                file=sys.stderr,
            )
            return 2
        print("usage: underactuated2r benchmark NAME [ARGS...]  (ARGS go to the script; NAME --help for its options)")
        print("benchmarks: " + ", ".join(scripts))
        return 0
    name = argv[0].removesuffix(".py").replace("-", "_")
    if name not in scripts:
        available = ", ".join(scripts) if scripts else "none (benchmarks/ is only in a source checkout)"
        print(
            f"underactuated2r benchmark: error: unknown benchmark {argv[0]!r}; available: {available}", file=sys.stderr
        )
        return 2
    # A child process: the scripts are written as programs (their own argv, sys.path and exit codes).
    return subprocess.call([sys.executable, str(BENCHMARKS_DIR / f"{name}.py"), *argv[1:]], cwd=BENCHMARKS_DIR.parent)


def _add_policy_arguments(parser: argparse.ArgumentParser, tasks: bool = True) -> None:
    parser.add_argument(
        "--policy",
        default="expert",
        help="'expert' (SteeringExpert), 'paper' (the paper's scheme) or a path to an SB3 agent folder or model .zip",
    )
    parser.add_argument(
        "--coefficients",
        choices=("printed", "derived"),
        default="printed",
        help="coefficients of the paper's scheme (--policy paper)",
    )
    parser.add_argument("--env-kwargs", type=_env_kwargs, default=None, help="JSON object of gym.make kwargs")
    if tasks:
        parser.add_argument(
            "--task",
            default="case1",
            help="case1, case2, case3 (the paper's cases) or random (drawn by the env's reset with --seed)",
        )
        parser.add_argument("--seed", type=_nonnegative_int, default=10_000, help="reset seed (default 10000)")
        parser.add_argument("--initial-state", type=_vector2, default=None, help="override: 'theta1,theta2' (rad)")
        parser.add_argument("--target", type=_vector2, default=None, help="override: 'theta1d,theta2d' (rad)")
        parser.add_argument("--max-steps", type=_positive_int, default=None, help="stop after this many steps")
    _add_progress_argument(parser)


def _add_progress_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--no-progress", dest="progress", action="store_false", help="no progress bar on stderr")


def build_parser() -> argparse.ArgumentParser:
    parser = _ArgumentParser(prog="underactuated2r", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_ArgumentParser)
    demo = sub.add_parser("demo", help="the expert on the paper's three cases (the main job)")
    demo.add_argument("--env-kwargs", type=_env_kwargs, default=None, help="JSON object of gym.make kwargs")
    _add_progress_argument(demo)
    # The bar is on by default; the flag stays accepted so that existing scripts keep working.
    demo.add_argument("--progress", dest="progress", action="store_true", default=True, help=argparse.SUPPRESS)
    demo.set_defaults(func=run_demo)

    roll = sub.add_parser("rollout", help="one episode of a policy on one task: metrics and an optional CSV")
    _add_policy_arguments(roll)
    roll.add_argument("--csv", type=_output_path(".csv"), default=None, help="write the trajectory CSV here")
    roll.add_argument("--json", action="store_true", help="print the metrics as one JSON object")
    roll.set_defaults(func=run_rollout)

    plot = sub.add_parser("plot", help="the paper's Figs. 2-5 layout from a trajectory CSV")
    plot.add_argument("trajectory", type=_existing_file, help="a CSV written by 'underactuated2r rollout --csv'")
    plot.add_argument("--out", type=_output_path(".png", ".pdf", ".svg"), default=None, help="default: <csv>.png")
    plot.add_argument("--title", default=None, help="default: the CSV's name")
    plot.add_argument("--window", type=_positive_float, default=None, help="only the first WINDOW seconds (Fig. 5)")
    plot.add_argument("--panels", default=None, help="comma list of error,speed,acceleration,torque (default: all)")
    plot.set_defaults(func=run_plot)

    video = sub.add_parser("video", help="an MP4 or GIF of one episode from the rgb_array renderer")
    _add_policy_arguments(video)
    video.add_argument("--out", type=_output_path(".mp4", ".gif"), required=True, help="run.mp4 or run.gif")
    video.add_argument("--fps", type=_positive_int, default=None, help="frames per second (default: the env's 50)")
    video.add_argument("--frame-skip", type=_positive_int, default=None, help="steps per frame (default: real time)")
    video.set_defaults(func=run_video)

    dataset = sub.add_parser("dataset", help="Minari datasets of policy rollouts")
    dsub = dataset.add_subparsers(dest="dataset_command", required=True, parser_class=_ArgumentParser)
    create = dsub.add_parser("create", help="record episodes of a policy as a Minari dataset")
    _add_policy_arguments(create, tasks=False)
    create.add_argument("--episodes", type=_positive_int, default=10, help="number of episodes (default 10)")
    create.add_argument("--seed", type=_nonnegative_int, default=0, help="episode i is reset with SEED + i")
    create.add_argument("--max-episode-steps", type=_positive_int, default=None, help="time limit (default 1000)")
    create.add_argument("--observation-noise", type=_nonnegative_float, default=0.0, help="noise std the policy sees")
    create.add_argument("--noise-seed", type=_nonnegative_int, default=None, help="default: --seed")
    create.add_argument(
        "--id", default=None, help="Minari id, e.g. underactuated2r/expert-v0 (default from the policy)"
    )
    create.add_argument("--author", default="underactuated2r developers")
    create.add_argument("--author-email", default=None)
    create.add_argument("--code-permalink", default=None, help="default: the git commit of this checkout")
    create.add_argument("--overwrite", action="store_true", help="replace a local dataset with the same id")
    create.set_defaults(func=run_dataset_create)
    verify = dsub.add_parser("verify", help="replay every episode's actions and compare with the record")
    verify.add_argument("id", help="Minari dataset id")
    _add_progress_argument(verify)
    verify.set_defaults(func=run_dataset_verify)

    # `benchmark` and `analyze` hand their arguments on (see main); listed here for --help.
    sub.add_parser("benchmark", help="run benchmarks/NAME.py of a source checkout (--list)")
    sub.add_parser("analyze", help="the paper's characteristics analysis at one equilibrium (--theta2, --H)")
    return parser


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["analyze"]:
        try:
            from underactuated2r.analysis.report import main as analyze_main
        except ImportError as exc:
            print(f"underactuated2r: error: analyze needs sympy ({_one_line(exc)}); "
                  "pip install 'underactuated2r[analysis]'", file=sys.stderr)  # fmt: skip
            return 1
        try:
            return int(analyze_main(argv[1:]) or 0)
        except SystemExit as exc:  # its own argparse: --help (0) or a bad argument (2)
            return int(exc.code or 0) if not isinstance(exc.code, str) else 2
    if argv[:1] == ["benchmark"]:
        return run_benchmark(argv[1:])
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # bad arguments (status 2) or --help (0): return the status, for callers and tests
        return int(exc.code or 0) if not isinstance(exc.code, str) else 2
    try:
        return int(args.func(args))
    except ValueError as exc:  # invalid env kwargs, policy, task and the like: one line, no traceback
        print(f"underactuated2r: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except ImportError as exc:  # an optional dependency is missing
        print(f"underactuated2r: error: {_one_line(exc)}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
