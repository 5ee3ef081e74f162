"""Command line of the head-to-head benchmark (``python -m sb3_c2f.benchmark``, ``sb3-c2f-benchmark``).

With no arguments it runs the default head-to-head, a fair one: CQN against DrQ-v2+ (the CQN paper's
strong baseline, with its BC term) and plain BC, on two state-based Meta-World tasks where BC with
10 demos stays below 50% success (``benchmarks/results/bc_ceiling.md``), the same 10 scripted demos
for all, one seed (about 15 minutes on 2 CPU cores). Examples::

    python -m sb3_c2f.benchmark
    python -m sb3_c2f.benchmark --tasks C2F/MW-drawer-open-v3 C2F/MW-button-press-v3 \\
        --algos cqn arsq sac td3 --seeds 0 1 --steps 20000 --demos 10 --out runs/bench
    python -m sb3_c2f.benchmark --out runs/bench --report-only          # rewrite the reports
    python -m sb3_c2f.benchmark --tasks C2F/MW-drawer-open-v3 --algos cqn arsq sac \
        --dataset noisy --demos 100 --pretrain 5000 --out runs/noisy   # offline-to-online on a dataset
    python -m sb3_c2f.benchmark ... --backend ray --ray-address auto    # on a Ray cluster

Running the same command again resumes unfinished runs from their last checkpoint and skips
finished ones. See docs/benchmark.md.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

#: The default head-to-head (sized for about 15 minutes on 2 cores; see docs/benchmark.md): two of the fair
#: grid's open Meta-World tasks (benchmarks/h2h_fair.py; BC 46% and 38% in bc_ceiling.md) with the shortest episodes.
DEFAULT_TASKS = ("C2F/MW-sweep-into-v3", "C2F/MW-pick-place-v3")
DEFAULT_ALGOS = ("cqn", "drqv2plus", "bc")
DEFAULT_SEEDS = (0,)
DEFAULT_STEPS = 3000
DEFAULT_DEMOS = 10
DEFAULT_OUT = "runs/bench"


def available_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def parser() -> argparse.ArgumentParser:
    from sb3_c2f.benchmark.algos import ALGOS
    from sb3_c2f.common.buffers import DEMO_MODES

    p = argparse.ArgumentParser(
        prog="sb3-c2f-benchmark", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument(
        "--tasks",
        nargs="+",
        default=list(DEFAULT_TASKS),
        help="C2F/* env ids (tasks with scripted demos), or Hopper-v5, HalfCheetah-v5, Walker2d-v5 with "
        "--dataset minari:<id> (scored by D4RL's normalised score)",
    )
    p.add_argument("--algos", nargs="+", default=list(DEFAULT_ALGOS), help=f"any of {', '.join(ALGOS)}")
    p.add_argument("--seeds", nargs="+", type=int, default=list(DEFAULT_SEEDS))
    p.add_argument("--steps", type=int, default=DEFAULT_STEPS, help="env-step budget of every run")
    p.add_argument(
        "--demos",
        type=int,
        default=DEFAULT_DEMOS,
        help="scripted demos (or --dataset episodes) per task, the same for all",
    )
    p.add_argument(
        "--dataset",
        default=None,
        help="train on a graded dataset instead of the demos: a quality (expert, noisy, mixed, replay: "
        "c2f_envs.make_dataset of each task, --demos episodes) or minari:<id> (one task); either may end with "
        "?select=top30|middle30|bottom30 (the share by return)",
    )
    p.add_argument(
        "--pretrain", type=int, default=0, help="updates on the demos/dataset before the first env step (default 0)"
    )
    p.add_argument(
        "--bc-data",
        choices=DEMO_MODES,
        default=None,
        help="which episodes of the demos/dataset are BC data (demo store, BC loss) for every algorithm: the "
        "successful ones or all (the ARSQ paper's D4RL protocol); default: each algorithm's own",
    )
    p.add_argument(
        "--obs",
        choices=("state", "pixels", "pixels+state"),
        default="state",
        help="observations of every algorithm's env; the pixel modes use each algorithm's 'pixels' config entry "
        "('pixels-gpu' with --device cuda) and its MultiInputPolicy, and record the demos with images",
    )
    p.add_argument("--cameras", nargs="+", default=None, help="cameras of a pixel mode (default: the task's)")
    p.add_argument("--image-size", type=int, default=None, help="image size of a pixel mode (default: the config's)")
    p.add_argument("--frame-stack", type=int, default=1, help="observations stacked by the env (default 1)")
    p.add_argument(
        "--reward",
        choices=("sparse", "dense"),
        default="sparse",
        help="the tasks' reward for every algorithm and in the demos/dataset: sparse (1 on success, the default) or "
        "dense (the simulator's shaped reward: Meta-World's, robosuite's reward_shaping; the ARSQ paper's D4RL "
        "protocol)",
    )
    p.add_argument("--out", default=DEFAULT_OUT, help="output folder (rl-zoo3 layout plus the reports)")
    p.add_argument("--eval-every", type=int, default=None, help="env steps between evaluations (default: steps // 6)")
    p.add_argument("--eval-episodes", type=int, default=25, help="held-out episodes per evaluation")
    p.add_argument(
        "--checkpoint-every",
        type=int,
        default=None,
        help="env steps between checkpoints, independent of the evaluations (default: --eval-every)",
    )
    p.add_argument("--workers", type=int, default=None, help="runs in parallel (default: min(runs, cores))")
    p.add_argument("--threads", type=int, default=None, help="torch threads per run (default: cores // workers)")
    p.add_argument("--backend", choices=("local", "ray"), default="local")
    p.add_argument("--ray-address", default=None, help="address of a Ray cluster (default: start a local one)")
    p.add_argument("--device", default="auto", help="torch device of the models")
    p.add_argument("--conf-dir", default=None, help="folder of <algo>.yml files (default: the packaged zoo_configs)")
    p.add_argument("--bootstrap-reps", type=int, default=2000, help="bootstrap resamples of the aggregate CIs")
    p.add_argument("--report-only", action="store_true", help="only rewrite the reports from the runs in --out")
    p.add_argument("--no-progress", action="store_true", help="plain log lines instead of the live table")
    return p


def _fail(message: str) -> SystemExit:
    return SystemExit(f"sb3-c2f-benchmark: error: {message}")


def check_tasks(tasks: Sequence[str], dataset: str | None = None) -> None:
    """Refuse tasks without scripted demos, unless they are Gymnasium locomotion tasks given a Minari dataset
    (``--dataset minari:<id>``: the D4RL-style datasets of :func:`c2f_envs.make_dataset`)."""
    import c2f_envs
    from c2f_envs.datasets import default_dataset_id
    from c2f_envs.datasets.locomotion import LOCOMOTION_TASKS
    from c2f_envs.registration import planner_entry_point, toy_tasks_with_demos

    locomotion = [t for t in tasks if t in LOCOMOTION_TASKS]
    if locomotion and not (dataset or "").startswith("minari:"):
        raise _fail(
            f"{locomotion[0]} has no scripted demos: give it a dataset, e.g. --dataset "
            f"minari:{default_dataset_id(locomotion[0], 'medium')} (c2f_envs.make_dataset)"
        )
    unknown = [t for t in tasks if planner_entry_point(t) is None and t not in LOCOMOTION_TASKS]
    if unknown:
        raise _fail(
            f"unknown task(s) {unknown}: the benchmark needs tasks with scripted demos, i.e. "
            f"{', '.join(toy_tasks_with_demos())} or one of c2f_envs.list_tasks(), e.g. C2F/MW-drawer-open-v3"
        )
    if any(t.startswith(c2f_envs.ID_PREFIX) for t in tasks) and importlib.util.find_spec("metaworld") is None:
        raise _fail("Meta-World tasks need the envs extra: pip install 'sb3-c2f[envs]'")


def check_extras(backend: str) -> None:
    missing = [m for m in ("rliable", "matplotlib") if importlib.util.find_spec(m) is None]
    if missing:
        raise _fail(f"the reports need {', '.join(missing)}: pip install 'sb3-c2f[benchmark]'")
    if backend == "ray" and importlib.util.find_spec("ray") is None:
        raise _fail("--backend ray needs Ray: pip install 'sb3-c2f[distributed]'")


def make_demos(env_id: str, n: int, **make_kwargs: Any) -> list[Any]:
    """The task's scripted demos, reset seeds 0, 1, ... (the same for every algorithm and seed), recorded in the
    observation mode of ``make_kwargs`` (single frames: the buffers stack them)."""
    import c2f_envs

    return c2f_envs.generate_demos(env_id, n, seed=0, **make_kwargs)


def demo_file(out: Path, env_id: str, n: int, view: dict[str, Any] | None = None) -> Path:
    """Generate the demos once per task and observation mode and keep them in ``<out>/demos/`` (reused on resume).

    :param view: ``obs``, ``cameras`` and ``image_size`` of a pixel mode and ``reward="dense"`` (each named in
        the file), or None for state observations and sparse rewards
    """
    from sb3_c2f.benchmark.runner import env_dir_name
    from sb3_c2f.common.demos import save_episodes

    tag = ""
    if view and view.get("obs", "state") != "state":
        cams = "-".join(view.get("cameras") or ["default"])
        tag = f"_{view['obs'].replace('+', '-')}_{cams}_{view.get('image_size') or 'default'}"
    tag += _reward_tag(view)
    path = out / "demos" / f"{env_dir_name(env_id)}_{n}{tag}.npz"
    if not path.exists():
        save_episodes(path, make_demos(env_id, n, **(view or {})))
    return path


def _reward_tag(make_kwargs: dict[str, Any] | None) -> str:
    """``"_dense"`` in a demo or dataset file's name when its rewards are dense (the name is a run setting)."""
    return "_dense" if (make_kwargs or {}).get("reward", "sparse") != "sparse" else ""


def dataset_path(out: Path, env_id: str, source: str, n: int, reward: str = "sparse") -> Path:
    """Where :func:`dataset_file` keeps the ``--dataset`` episodes of a task (the file name is a run setting)."""
    from sb3_c2f.benchmark.runner import env_dir_name
    from sb3_c2f.common.demos import split_source

    base, select = split_source(source)
    tag = (f"_{select}" if select else "") + _reward_tag({"reward": reward})
    if base.startswith("minari:"):
        return out / "demos" / f"{env_dir_name(env_id)}_minari-{base[len('minari:') :].replace('/', '-')}{tag}.npz"
    return out / "demos" / f"{env_dir_name(env_id)}_{base}{tag}_{n}.npz"


def dataset_file(out: Path, env_id: str, source: str, n: int, reward: str = "sparse") -> Path:
    """The ``--dataset`` episodes of a task, once, in ``<out>/demos/`` (reused on resume; its name is a setting).

    :param source: a quality of :func:`c2f_envs.make_dataset` (``n`` episodes, reset seeds from 0) or
        ``minari:<id>`` (the dataset's own episodes), optionally with ``?select=...``
    :param reward: the reward the quality's episodes are recorded with (a Minari dataset keeps its own)
    """
    from c2f_envs.datasets import dataset_episodes
    from sb3_c2f.common.demos import resolve_demonstrations, save_episodes, select_episodes, split_source

    path = dataset_path(out, env_id, source, n, reward)
    if path.exists():
        return path
    base, select = split_source(source)
    if base.startswith("minari:"):
        save_episodes(path, resolve_demonstrations(source))
    else:
        episodes = dataset_episodes(env_id, base, n, seed=0, **({"reward": reward} if reward != "sparse" else {}))
        save_episodes(path, episodes if select is None else select_episodes(episodes, select))
    return path


def check_dataset(source: str, tasks: Sequence[str], reward: str = "sparse") -> tuple[float, float] | None:
    """Refuse a ``--dataset`` that is neither a quality nor ``minari:<id>``, or a Minari dataset of another task
    or of another reward than ``reward``.

    :return: the dataset's score references (``ref_min_score``, ``ref_max_score`` in its metadata) when it has
        them and its task has no success signal (a locomotion task): its runs are then scored by return
    """
    from c2f_envs.datasets import QUALITIES
    from sb3_c2f.common.demos import parse_select, split_source

    try:
        base, select = split_source(source)
        if select is not None:
            parse_select(select)
    except ValueError as exc:
        raise _fail(f"--dataset {source}: {exc}") from exc
    if not base.startswith("minari:"):
        if base not in QUALITIES:
            raise _fail(f"--dataset {source}: give a quality ({', '.join(QUALITIES)}) or minari:<dataset id>")
        return None
    if len(tasks) != 1:
        raise _fail(f"--dataset {source} holds one task's data: run it with one task, or give a quality")
    try:
        import minari

        dataset = minari.load_dataset(base[len("minari:") :])
    except (ImportError, FileNotFoundError, ValueError) as exc:
        raise _fail(f"--dataset {source}: {exc}") from exc
    env_spec = dataset.env_spec
    if env_spec is not None and env_spec.id != tasks[0]:
        raise _fail(f"--dataset {source} was recorded on {env_spec.id}, not on {tasks[0]}")
    from c2f_envs.datasets.locomotion import LOCOMOTION_TASKS

    recorded = (env_spec.kwargs or {}).get("reward", "sparse") if env_spec is not None else "sparse"
    if tasks[0] not in LOCOMOTION_TASKS and recorded != reward:
        raise _fail(f"--dataset {source} has {recorded} rewards: run it with --reward {recorded}")

    if tasks[0] not in LOCOMOTION_TASKS:
        return None
    metadata = dataset.storage.metadata
    if "ref_min_score" not in metadata or "ref_max_score" not in metadata:
        raise _fail(f"--dataset {source} has no ref_min_score/ref_max_score: make it with c2f_envs.make_dataset")
    return float(metadata["ref_min_score"]), float(metadata["ref_max_score"])


def main(argv: Sequence[str] | None = None) -> int:
    args = parser().parse_args(argv)
    out = Path(args.out)
    if args.report_only:
        from sb3_c2f.benchmark.report import write_reports

        _print_summary(write_reports(out, None, reps=args.bootstrap_reps))
        return 0
    return run_grid(build_specs(args), args, out)


def build_specs(args: argparse.Namespace) -> list[Any]:
    """Check the arguments, write each task's demos (or dataset) once, and return the grid
    ``tasks x algos x seeds`` in that order (the order the runs are submitted in)."""
    from sb3_c2f.benchmark.algos import check_algos
    from sb3_c2f.benchmark.runner import RunSpec

    for name in ("steps", "demos", "eval_episodes", "bootstrap_reps"):
        if getattr(args, name) < 1:
            raise _fail(f"--{name.replace('_', '-')} must be >= 1")
    if args.pretrain < 0:
        raise _fail("--pretrain must be >= 0")
    check_extras(args.backend)
    check_tasks(args.tasks, args.dataset)
    if args.reward != "sparse":
        import c2f_envs

        shaped = set(c2f_envs.list_tasks())  # Meta-World and robosuite: the simulators' shaped rewards
        other = [t for t in args.tasks if t not in shaped]
        if other:
            raise _fail(
                f"--reward {args.reward}: {other} have no shaped reward to switch to (the locomotion tasks' "
                "rewards are dense already, the toy tasks' sparse only); use it with Meta-World or robosuite tasks"
            )
    score_refs = None if args.dataset is None else check_dataset(args.dataset, args.tasks, args.reward)
    try:
        check_algos(args.algos)
    except (ValueError, ImportError) as exc:
        raise _fail(str(exc)) from exc
    eval_every = args.eval_every or max(1, args.steps // 6)
    checkpoint_every = args.checkpoint_every or eval_every
    if min(eval_every, checkpoint_every) < 1:
        raise _fail("--eval-every and --checkpoint-every must be >= 1")
    if args.frame_stack < 1 or (args.image_size is not None and args.image_size < 1):
        raise _fail("--frame-stack and --image-size must be >= 1")
    if args.obs == "state" and (args.cameras or args.image_size):
        raise _fail("--cameras and --image-size need a pixel mode: add --obs pixels or --obs pixels+state")
    if args.obs != "state" and args.dataset is not None:
        raise _fail("--dataset holds state observations: run it with --obs state")
    view: dict[str, Any] | None = None
    if args.obs != "state":
        view = {"obs": args.obs, "cameras": args.cameras, "image_size": args.image_size or _config_image_size(args)}
        view = {k: v for k, v in view.items() if v}
    if args.reward != "sparse":
        view = {**(view or {}), "reward": args.reward}
    out = Path(args.out)
    demos = {}
    for task in args.tasks:
        if args.dataset is None:
            mode = "".join(f", {v}" for v in (args.obs, args.reward) if v not in ("state", "sparse"))
            print(f"demos: {task} ({args.demos} scripted episodes{mode}) ...", flush=True)
            demos[task] = demo_file(out, task, args.demos, view)
        else:
            size = "" if args.dataset.startswith("minari:") else f", {args.demos} episodes"
            print(f"dataset: {task} ({args.dataset}{size}) ...", flush=True)
            demos[task] = dataset_file(out, task, args.dataset, args.demos, args.reward)
    return [
        RunSpec(
            task,
            algo,
            seed,
            args.steps,
            eval_every,
            args.eval_episodes,
            checkpoint_every,
            str(demos[task]),
            str(out),
            args.conf_dir,
            1,
            args.device,
            args.pretrain,
            args.bc_data,
            args.obs,
            tuple(args.cameras or ()),
            int(view.get("image_size", 0)) if view else 0,
            args.frame_stack,
            score_refs,
            args.reward,
        )  # fmt: skip
        for task in args.tasks
        for algo in args.algos
        for seed in args.seeds
    ]


def _config_image_size(args: argparse.Namespace) -> int | None:
    """The image size that the pixel entries of the grid's algorithms set (one for all, so that every algorithm
    sees the same images), or None for the task's default."""
    from sb3_c2f.benchmark.algos import pixel_entry

    sizes = set()
    for algo in args.algos:
        try:
            sizes.add((pixel_entry(algo, args.device, args.conf_dir).get("env_kwargs") or {}).get("image_size"))
        except ValueError as exc:
            raise _fail(str(exc)) from exc
    if len(sizes) > 1:
        found = ", ".join(sorted(map(str, sizes)))
        raise _fail(f"the pixel entries of {' '.join(args.algos)} set image sizes {found}: give --image-size")
    return sizes.pop() if sizes else None


def run_grid(specs: list[Any], args: argparse.Namespace, out: Path, reports: bool = True) -> int:
    """Run the unfinished runs of ``specs`` on ``args.workers`` lanes, then (``reports``) write the reports of
    ``specs`` to ``out``; ``reports=False`` for runs of several grids in one pool, each reported on its own."""
    from sb3_c2f.benchmark.progress import GridProgress
    from sb3_c2f.benchmark.report import write_reports
    from sb3_c2f.benchmark.runner import check_compatible, run_local, run_ray, run_status

    try:
        for spec in specs:
            check_compatible(spec)
    except ValueError as exc:
        raise _fail(str(exc)) from exc
    todo = [s for s in specs if run_status(s) != "finished"]
    cores = available_cores()
    workers = max(1, args.workers or min(len(todo), cores))
    threads = args.threads or max(1, cores // workers)
    todo = [dataclasses.replace(s, threads=threads) for s in todo]
    failed: list[str] = []
    print(
        f"{len(specs)} runs, {len(specs) - len(todo)} finished already, {len(todo)} to run "
        f"({workers} workers x {threads} torch threads, {args.backend} backend), output in {out}",
        flush=True,
    )
    with GridProgress(specs, live=False if args.no_progress else None) as progress:
        for spec in specs:
            if spec not in todo and run_status(spec) == "finished":
                progress.mark(spec, "skipped (finished)")
        for spec in todo:
            progress.mark(spec, "submitted")

        def on_done(spec: Any, result: dict[str, Any]) -> None:
            if result.get("status") == "finished":
                if "final_score" in result:
                    final = f"final normalised score {result['final_score']:.1f}"
                else:
                    final = f"final success {100 * result['final_success']:.0f}%"
                note = f"{final}, {result['elapsed_seconds'] / 60:.1f} min"
                progress.set_status(spec, "finished", note)
            else:
                failed.append(f"{spec.name}: {result.get('error')} (see {spec.run_dir / 'error.txt'})")
                progress.set_status(spec, "failed", str(result.get("error")))

        if todo:
            if args.backend == "ray":
                run_ray(todo, workers, threads, args.ray_address, on_done, progress.refresh)
            else:
                run_local(todo, workers, threads, on_done, progress.refresh)
    # The reports once per call (the bootstrap and the figures cost seconds); --report-only rewrites them at any time.
    if reports:
        _print_summary(write_reports(out, specs, reps=args.bootstrap_reps))
    for line in failed:
        print(f"FAILED {line}", file=sys.stderr)
    return 1 if failed else 0


def _print_summary(paths: Any) -> None:
    print()
    print(paths.markdown.read_text())
    print(f"table: {paths.markdown}")
    print(f"csv: {paths.csv}")
    for path in (paths.curves, paths.aggregate):
        if path is not None:
            print(f"figure: {path}")
