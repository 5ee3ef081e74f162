"""Reports of a grid: ``results.csv``, ``results.md`` and matplotlib PNGs, from the run folders.

Statistics:

- per task and algorithm, over seeds: the final score (last evaluation, at the budget) with
  a Student-t 95% confidence interval of the mean; the first evaluation step at which the mean
  success over seeds reaches 80%; wall-clock per run and per 1,000 env steps;
- across tasks, per algorithm: the interquartile mean (IQM) and the mean of the final success
  rates over all runs and tasks, with 95% stratified-bootstrap confidence intervals (rliable;
  Agarwal et al., "Deep RL at the Edge of the Statistical Precipice", NeurIPS 2021).

The score is the success rate, or for a task scored by return (a locomotion dataset's run, whose ``run.json``
has ``score_refs``) D4RL's normalised score (Fu et al. 2020; shown as 100 x, 100 = the expert reference). One
report holds runs of one kind.

Only finished runs enter the statistics; ``results.csv`` also lists the evaluations of runs in progress.
"""

from __future__ import annotations

import csv
import io
import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sb3_c2f.benchmark.evaluation import EVAL_SEED_OFFSET, load_evaluations
from sb3_c2f.benchmark.runner import RunSpec, read_json, write_bytes
from sb3_c2f.common.utils import atomic_write

SUCCESS_THRESHOLD = 0.8
#: The two metrics a report may show.
SUCCESS, NORMALISED = "success", "normalised score"


@dataclass
class RunData:
    """The evaluations of one run folder."""

    task: str
    algo: str
    seed: int
    steps: int
    finished: bool
    timesteps: np.ndarray
    success: np.ndarray
    return_mean: np.ndarray
    return_std: np.ndarray
    length_mean: np.ndarray
    train_seconds: np.ndarray
    elapsed_seconds: np.ndarray
    eval_episodes: int
    run_dir: Path
    #: The observation mode: ``"state"``, or the pixel mode with its cameras, image size and frame stack.
    observations: str = "state"
    #: ``(ref_min_score, ref_max_score)`` of a run scored by return (see :attr:`score`), else ``None``.
    score_refs: tuple[float, float] | None = None

    @property
    def metric(self) -> str:
        return SUCCESS if self.score_refs is None else NORMALISED

    @property
    def score(self) -> np.ndarray:
        """What the statistics use, per evaluation point: the success rate, or the normalised score of the
        mean return as a fraction (1.0: the expert reference)."""
        if self.score_refs is None:
            return self.success
        from c2f_envs.datasets.locomotion import normalized_score

        return normalized_score(self.return_mean, *self.score_refs) / 100.0

    @property
    def final_score(self) -> float:
        return float(self.score[-1])

    @property
    def final_success(self) -> float:
        """The success rate of the last evaluation (whatever the metric)."""
        return float(self.success[-1])


def _read_run(run_dir: Path) -> RunData | None:
    info = read_json(run_dir / "run.json")
    path = run_dir / "evaluations.npz"
    if info is None or not path.exists():
        return None
    settings = info["settings"]
    ev = load_evaluations(path)
    if len(ev["timesteps"]) == 0:
        return None
    return RunData(
        task=settings["task"],
        algo=settings["algo"],
        seed=int(settings["seed"]),
        steps=int(settings["steps"]),
        finished=info.get("status") == "finished",
        timesteps=ev["timesteps"],
        success=ev["successes"].mean(axis=1),
        return_mean=ev["results"].mean(axis=1),
        return_std=ev["results"].std(axis=1),
        length_mean=ev["ep_lengths"].mean(axis=1),
        train_seconds=ev["train_seconds"],
        elapsed_seconds=ev["elapsed_seconds"],
        eval_episodes=int(ev["successes"].shape[1]),
        run_dir=run_dir,
        observations=describe_observations(settings.get("env") or {}),
        score_refs=None if settings.get("score_refs") is None else tuple(settings["score_refs"]),
    )


def describe_observations(env: dict[str, Any]) -> str:
    """``"state"``, or e.g. ``"pixels+state (corner, 64x64, frame stack 4)"``, from a run's ``env`` settings."""
    parts = []
    if env.get("cameras"):
        parts.append(", ".join(env["cameras"]))
    if env.get("image_size"):
        parts.append(f"{env['image_size']}x{env['image_size']}")
    if env.get("frame_stack", 1) != 1:
        parts.append(f"frame stack {env['frame_stack']}")
    mode = env.get("obs", "state")
    return f"{mode} ({', '.join(parts)})" if parts else mode


def collect(out: str | Path, specs: Sequence[RunSpec] | None = None) -> list[RunData]:
    """Evaluations of the runs of ``specs`` (default: every run folder under ``out``)."""
    out = Path(out)
    dirs = [s.run_dir for s in specs] if specs is not None else sorted(p.parent for p in out.glob("*/*/run.json"))
    runs = [r for r in (_read_run(d) for d in dirs) if r is not None]
    return sorted(runs, key=lambda r: (r.task, r.algo, r.seed))


# --- statistics ---------------------------------------------------------------------------------


def mean_ci(values: Sequence[float] | np.ndarray, confidence: float = 0.95) -> tuple[float, float, float]:
    """Mean and Student-t confidence interval of the mean (``nan`` bounds for fewer than 2 values)."""
    from scipy import stats

    x = np.asarray(values, dtype=np.float64)
    mean = float(x.mean())
    if len(x) < 2:
        return mean, math.nan, math.nan
    half = float(stats.t.ppf(0.5 + confidence / 2, len(x) - 1) * x.std(ddof=1) / math.sqrt(len(x)))
    return mean, mean - half, mean + half


def _rliable() -> tuple[Any, Any]:
    try:
        from rliable import library, metrics
    except ImportError as exc:  # pragma: no cover - optional extra
        raise ImportError(
            "The benchmark's reports need rliable and matplotlib: pip install 'sb3-c2f[benchmark]'"
        ) from exc
    return library, metrics


def _estimates(library: Any, scores: Mapping[str, Any], func: Any, reps: int, seed: int) -> tuple[Any, Any]:
    """rliable's point estimates and bootstrap intervals of each entry of ``scores``, each from its own stream
    seeded with ``seed``: the same scores give the same interval whatever else the report holds or ran before.

    rliable's stratified bootstraps (1.2) draw their resamples from NumPy's global generator and ignore the
    ``random_state`` they are given, so the global generator is seeded here for each entry and restored after.
    """
    points, intervals = {}, {}
    state = np.random.get_state()
    try:
        with warnings.catch_warnings():
            # rliable hands arch a RandomState, which arch deprecates.
            warnings.simplefilter("ignore", FutureWarning)
            for key, value in scores.items():
                np.random.seed(seed)
                point, interval = library.get_interval_estimates(
                    {key: value}, func, reps=reps, random_state=np.random.RandomState(seed)
                )
                points[key], intervals[key] = point[key], interval[key]
    finally:
        np.random.set_state(state)
    return points, intervals


def aggregate_scores(
    score_dict: dict[str, np.ndarray], reps: int = 2000, seed: int = 0
) -> dict[str, dict[str, tuple[float, float, float]]]:
    """IQM and mean with 95% stratified-bootstrap confidence intervals (rliable).

    :param score_dict: per algorithm, a ``(runs, tasks)`` matrix of scores
    :return: per algorithm, ``{"iqm": (point, low, high), "mean": (point, low, high)}``
    """
    library, metrics = _rliable()

    def both(scores: np.ndarray) -> np.ndarray:
        return np.array([metrics.aggregate_iqm(scores), metrics.aggregate_mean(scores)])

    points, intervals = _estimates(library, score_dict, both, reps, seed)
    return {
        algo: {
            name: (float(points[algo][i]), float(intervals[algo][0, i]), float(intervals[algo][1, i]))
            for i, name in enumerate(("iqm", "mean"))
        }
        for algo in score_dict
    }


def probability_of_improvement(
    matrices: dict[str, np.ndarray],
    task_lists: dict[str, list[str]],
    reference: str = "cqn",
    reps: int = 2000,
    seed: int = 0,
) -> dict[str, tuple[float, float, float]]:
    """``P(reference > algo)`` for every other algorithm run on the same tasks, with a 95% stratified-bootstrap
    interval (rliable: the Mann-Whitney probability that a run of one beats a run of the other on a task,
    averaged over tasks; Agarwal et al. 2021). 0.5 means no difference; above 0.5 the reference is better.

    :param matrices: per algorithm, the ``(runs, tasks)`` matrix of final success rates
    :param task_lists: the tasks of each matrix's columns
    :return: per other algorithm, ``(point, low, high)``
    """
    if reference not in matrices:
        return {}
    library, metrics = _rliable()
    pairs = {
        algo: [matrices[reference], matrices[algo]]
        for algo in matrices
        if algo != reference and task_lists[algo] == task_lists[reference]
    }
    if not pairs:
        return {}
    points, intervals = _estimates(library, pairs, metrics.probability_of_improvement, reps, seed)
    return {
        algo: (float(np.squeeze(points[algo])), float(intervals[algo][0].item()), float(intervals[algo][1].item()))
        for algo in pairs
    }


def aggregate_curves(
    curve_dict: dict[str, np.ndarray], reps: int = 500, seed: int = 0
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """IQM at every evaluation point with stratified-bootstrap 95% intervals.

    :param curve_dict: per algorithm, a ``(runs, tasks, points)`` array
    :return: per algorithm, ``(iqm [points], interval [2, points])``
    """
    library, metrics = _rliable()

    def iqm(scores: np.ndarray) -> np.ndarray:
        return np.array([metrics.aggregate_iqm(scores[..., j]) for j in range(scores.shape[-1])])

    points, intervals = _estimates(library, curve_dict, iqm, reps, seed)
    return {algo: (points[algo], intervals[algo]) for algo in curve_dict}


def _complete(runs: list[RunData], tasks: list[str]) -> tuple[list[int], dict[tuple[str, int], RunData]]:
    """Seeds finished on every task of ``tasks``, and the runs by (task, seed)."""
    by = {(r.task, r.seed): r for r in runs if r.finished}
    seeds = sorted({s for (_, s) in by})
    return [s for s in seeds if all((t, s) in by for t in tasks)], by


def score_matrices(runs: list[RunData]) -> tuple[dict[str, np.ndarray], dict[str, list[str]]]:
    """Per algorithm, the ``(seeds, tasks)`` matrix of final scores of its finished runs.

    Only seeds finished on every task of the algorithm count, as rliable's stratified bootstrap needs
    the same runs on each task.
    """
    matrices, task_lists = {}, {}
    for algo in sorted({r.algo for r in runs}):
        mine = [r for r in runs if r.algo == algo]
        tasks = sorted({r.task for r in mine})
        seeds, by = _complete(mine, tasks)
        if seeds:
            matrices[algo] = np.array([[by[(t, s)].final_score for t in tasks] for s in seeds])
            task_lists[algo] = tasks
    return matrices, task_lists


def curve_arrays(runs: list[RunData]) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Per algorithm, ``(seeds, tasks, points)`` scores on the evaluation points common to its runs."""
    curves, grids = {}, {}
    for algo in sorted({r.algo for r in runs}):
        mine = [r for r in runs if r.algo == algo]
        tasks = sorted({r.task for r in mine})
        seeds, by = _complete(mine, tasks)
        if not seeds:
            continue
        chosen = [by[(t, s)] for s in seeds for t in tasks]
        grid = chosen[0].timesteps
        for r in chosen[1:]:
            grid = np.intersect1d(grid, r.timesteps)
        if len(grid) == 0:
            continue
        arr = np.array([[_at(by[(t, s)], grid) for t in tasks] for s in seeds])
        curves[algo], grids[algo] = arr, grid
    return curves, grids


def _at(run: RunData, grid: np.ndarray) -> np.ndarray:
    return run.score[np.searchsorted(run.timesteps, grid)]


def steps_to_threshold(runs: list[RunData], threshold: float = SUCCESS_THRESHOLD) -> int | None:
    """First evaluation step at which the mean score over ``runs`` reaches ``threshold``."""
    grid = runs[0].timesteps
    for r in runs[1:]:
        grid = np.intersect1d(grid, r.timesteps)
    if len(grid) == 0:
        return None
    mean = np.mean([_at(r, grid) for r in runs], axis=0)
    hits = np.nonzero(mean >= threshold)[0]
    return int(grid[hits[0]]) if len(hits) else None


# --- writers ------------------------------------------------------------------------------------


def _write_text(path: Path, text: str) -> None:
    write_bytes(path, text.encode())


def write_csv(runs: list[RunData], path: Path) -> None:
    """One row per run and evaluation point."""
    buf = io.StringIO()
    writer = csv.writer(buf)
    writer.writerow(
        [
            "task", "algo", "seed", "timesteps", "success_rate", "return_mean", "return_std", "ep_length_mean",
            "eval_episodes", "train_seconds", "elapsed_seconds", "finished", "run_dir", "normalised_score",
        ]
    )  # fmt: skip
    for r in runs:
        for i, t in enumerate(r.timesteps):
            writer.writerow(
                [
                    r.task, r.algo, r.seed, int(t), f"{r.success[i]:.4f}", f"{r.return_mean[i]:.4f}",
                    f"{r.return_std[i]:.4f}", f"{r.length_mean[i]:.1f}", r.eval_episodes,
                    f"{r.train_seconds[i]:.1f}", f"{r.elapsed_seconds[i]:.1f}", r.finished, str(r.run_dir),
                    "" if r.score_refs is None else f"{100 * r.score[i]:.2f}",
                ]
            )  # fmt: skip
    _write_text(path, buf.getvalue())


def metric_of(runs: Sequence[RunData]) -> str:
    """The one metric of ``runs`` (:data:`SUCCESS` or :data:`NORMALISED`); a mix is refused."""
    metrics = {r.metric for r in runs}
    if len(metrics) > 1:
        raise ValueError(
            "A report mixes runs scored by success and runs scored by return (normalised score): "
            "give them separate --out folders"
        )
    return metrics.pop() if metrics else SUCCESS


def _pct(x: float, metric: str = SUCCESS) -> str:
    """A score as shown: a success rate in percent, a normalised score as D4RL's 100 x."""
    if math.isnan(x):
        return "n/a"
    return f"{100 * x:.0f}%" if metric == SUCCESS else f"{100 * x:.1f}"


def _ci(point: float, low: float, high: float, metric: str = SUCCESS) -> str:
    if math.isnan(low):
        return _pct(point, metric)
    if metric == SUCCESS:  # a rate's interval stays in [0, 1]
        low, high = max(low, 0.0), min(high, 1.0)
    return f"{_pct(point, metric)} [{_pct(low, metric)}, {_pct(high, metric)}]"


def per_task_rows(runs: list[RunData]) -> list[dict[str, Any]]:
    rows: list[dict[str, Any]] = []
    for task in sorted({r.task for r in runs}):
        for algo in sorted({r.algo for r in runs if r.task == task}):
            done = [r for r in runs if r.task == task and r.algo == algo and r.finished]
            total = [r for r in runs if r.task == task and r.algo == algo]
            if not done:
                rows.append({"task": task, "algo": algo, "seeds": f"0/{len(total)}"})
                continue
            mean, low, high = mean_ci([r.final_score for r in done])
            train = np.array([r.train_seconds[-1] for r in done])
            elapsed = np.array([r.elapsed_seconds[-1] for r in done])
            steps = np.array([r.timesteps[-1] for r in done], dtype=np.float64)
            rows.append(
                {
                    "task": task,
                    "algo": algo,
                    "seeds": f"{len(done)}/{len(total)}",
                    "final": (mean, low, high),
                    "to80": steps_to_threshold(done),
                    "run_min": float(elapsed.mean() / 60),
                    "train_per_1k": float((train / steps).mean() * 1000),
                    "all_per_1k": float((elapsed / steps).mean() * 1000),
                }
            )
    return rows


def markdown(runs: list[RunData], reps: int = 2000, title: str = "Head-to-head benchmark") -> str:
    lines = [f"# {title}", ""]
    if not runs:
        return "\n".join([*lines, "No evaluations yet."]) + "\n"
    metric = metric_of(runs)
    budget = sorted({r.steps for r in runs})
    episodes = sorted({r.eval_episodes for r in runs})
    measure = "success rate (an episode succeeds if its success flag is set at any step)" if metric == SUCCESS else (
        "D4RL's normalised score, 100 x (return - random) / (expert - random) with the dataset's references, of the "
        "mean return"
    )  # fmt: skip
    threshold = "80%" if metric == SUCCESS else "80"
    lines += [
        f"Observations: {'; '.join(sorted({r.observations for r in runs}))}. "
        f"Env-step budget {', '.join(f'{b:,}' for b in budget)}; {measure} of the deterministic policy over "
        f"{', '.join(map(str, episodes))} held-out episodes (reset seeds {EVAL_SEED_OFFSET:,} + i) per evaluation. "
        "CI: Student-t 95% interval of the mean over seeds. Wall-clock includes evaluations and checkpoints; "
        "'train' excludes them.",
        "",
        "## Per task",
        "",
        f"| task | algo | seeds done | final {metric} [95% CI] | steps to {threshold} | min per run "
        "| train s / 1k steps | total s / 1k steps |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for row in per_task_rows(runs):
        if "final" not in row:
            lines.append(f"| {row['task']} | {row['algo']} | {row['seeds']} | running | | | | |")
            continue
        to80 = "not reached" if row["to80"] is None else f"{row['to80']:,}"
        mean, low, high = row["final"]
        lines.append(
            f"| {row['task']} | {row['algo']} | {row['seeds']} | {_ci(mean, low, high, metric)} | {to80} | "
            f"{row['run_min']:.1f} | {row['train_per_1k']:.1f} | {row['all_per_1k']:.1f} |"
        )
    matrices, task_lists = score_matrices(runs)
    if matrices:
        stats = aggregate_scores(matrices, reps=reps)
        lines += [
            "",
            "## Across tasks",
            "",
            f"Final {metric} over runs x tasks; 95% stratified-bootstrap CIs ({reps:,} resamples, rliable).",
            "",
            "| algo | tasks | seeds | IQM [95% CI] | mean [95% CI] |",
            "|---|---|---|---|---|",
        ]
        for algo, s in stats.items():
            n_seeds, n_tasks = matrices[algo].shape
            lines.append(f"| {algo} | {n_tasks} | {n_seeds} | {_ci(*s['iqm'], metric)} | {_ci(*s['mean'], metric)} |")
        if len({tuple(t) for t in task_lists.values()}) > 1:
            lines += ["", "The algorithms ran on different task sets: compare their aggregates with care."]
        improvement = probability_of_improvement(matrices, task_lists, reps=reps)
        if improvement:
            lines += [
                "",
                "Probability of improvement of CQN over each algorithm run on the same tasks (rliable: the chance "
                "that a CQN run beats a run of the other on a task, averaged over tasks; 0.5 is a tie), 95% "
                "stratified-bootstrap CI.",
                "",
                "| algo | P(cqn > algo) [95% CI] |",
                "|---|---|",
            ]
            lines += [f"| {algo} | {p:.2f} [{low:.2f}, {high:.2f}] |" for algo, (p, low, high) in improvement.items()]
    return "\n".join(lines) + "\n"


def _figure(n_panels: int) -> tuple[Any, list[Any]]:
    from matplotlib.figure import Figure

    cols = min(3, n_panels)
    rows = math.ceil(n_panels / cols)
    fig = Figure(figsize=(4.5 * cols, 3.4 * rows), constrained_layout=True)
    axes = [fig.add_subplot(rows, cols, i + 1) for i in range(n_panels)]
    return fig, axes


def algo_colours(runs: list[RunData]) -> dict[str, str]:
    """One matplotlib colour per algorithm, the same in every panel and figure of a report."""
    return {algo: f"C{i % 10}" for i, algo in enumerate(sorted({r.algo for r in runs}))}


def curves_figure(runs: list[RunData]) -> Any:
    """Success rate against env steps per task: mean over seeds and its 95% t-interval band.

    Finished runs only, where a (task, algorithm) pair has any; otherwise its unfinished runs, dashed
    and labelled so: mixing the two would cut the curve at the shortest run.

    :return: a matplotlib ``Figure`` (no pyplot state; a notebook displays it with ``display(fig)``)
    """
    tasks = sorted({r.task for r in runs})
    metric = metric_of(runs)
    colours = algo_colours(runs)
    fig, axes = _figure(len(tasks))
    for ax, task in zip(axes, tasks, strict=True):
        for algo in sorted({r.algo for r in runs if r.task == task}):
            mine = [r for r in runs if r.task == task and r.algo == algo]
            finished = [r for r in mine if r.finished]
            mine = finished or mine
            grid = mine[0].timesteps
            for r in mine[1:]:
                grid = np.intersect1d(grid, r.timesteps)
            if len(grid) == 0:
                continue
            values = np.array([_at(r, grid) for r in mine])
            stats = np.array([mean_ci(values[:, j]) for j in range(len(grid))])
            label = f"{algo} ({len(mine)} seed{'s' if len(mine) > 1 else ''}{'' if finished else ', unfinished'})"
            style = "-" if finished else "--"
            ax.plot(grid, stats[:, 0], style, marker="o", markersize=3, color=colours[algo], label=label)
            if len(mine) > 1:
                low, high = stats[:, 1], stats[:, 2]
                if metric == SUCCESS:
                    low, high = np.clip(low, 0, 1), np.clip(high, 0, 1)
                ax.fill_between(grid, low, high, alpha=0.2, color=colours[algo])
        _style_axis(ax, task, "success rate" if metric == SUCCESS else "normalised score (1 = expert)", metric)
    return fig


def plot_curves(runs: list[RunData], path: Path) -> None:
    """Write :func:`curves_figure` to ``path`` (PNG)."""
    _save(curves_figure(runs), path)


def aggregate_figure(runs: list[RunData], reps: int = 500) -> Any | None:
    """IQM success over tasks and seeds against env steps, with a stratified-bootstrap 95% band.

    :return: a matplotlib ``Figure``, or ``None`` when no algorithm has a seed finished on all its tasks
    """
    curves, grids = curve_arrays(runs)
    if not curves:
        return None
    estimates = aggregate_curves(curves, reps=reps)
    colours = algo_colours(runs)
    fig, (ax,) = _figure(1)
    for algo, (iqm, interval) in estimates.items():
        n_seeds, n_tasks, _ = curves[algo].shape
        label = f"{algo} ({n_tasks} tasks x {n_seeds} seeds)"
        ax.plot(grids[algo], iqm, marker="o", markersize=3, color=colours[algo], label=label)
        ax.fill_between(grids[algo], interval[0], interval[1], alpha=0.2, color=colours[algo])
    name = "success rate" if metric_of(runs) == SUCCESS else "normalised score"
    _style_axis(ax, f"IQM {name} across tasks (finished runs)", f"IQM {name}", metric_of(runs))
    return fig


def _style_axis(ax: Any, title: str, ylabel: str, metric: str = SUCCESS) -> None:
    """Title, labels, the [0, 1] range of a success rate, grid and legend of one panel."""
    ax.set_title(title, fontsize=10)
    ax.set_xlabel("env steps")
    ax.set_ylabel(ylabel)
    if metric == SUCCESS:  # a normalised score may leave [0, 1] (below random, above the expert)
        ax.set_ylim(-0.02, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)


def plot_aggregate(runs: list[RunData], path: Path, reps: int = 500) -> bool:
    """Write :func:`aggregate_figure` to ``path`` (PNG); ``False`` (nothing written) when there is none."""
    fig = aggregate_figure(runs, reps)
    if fig is None:
        return False
    _save(fig, path)
    return True


def _save(fig: Any, path: Path) -> None:
    atomic_write(path, "png", lambda f: fig.savefig(f, format="png", dpi=110))


@dataclass
class ReportPaths:
    csv: Path
    markdown: Path
    curves: Path | None
    aggregate: Path | None


def write_reports(out: str | Path, specs: Sequence[RunSpec] | None = None, reps: int = 2000) -> ReportPaths:
    """Rewrite ``results.csv``, ``results.md``, ``learning_curves.png`` and ``aggregate.png`` in ``out``."""
    out = Path(out)
    runs = collect(out, specs)
    paths = ReportPaths(out / "results.csv", out / "results.md", None, None)
    write_csv(runs, paths.csv)
    text = markdown(runs, reps=reps)
    if runs:
        paths.curves = out / "learning_curves.png"
        plot_curves(runs, paths.curves)
        if plot_aggregate(runs, out / "aggregate.png", reps=max(100, reps // 4)):
            paths.aggregate = out / "aggregate.png"
        text += (
            "\n" + "\n".join(f"![{p.stem}]({p.name})" for p in (paths.curves, paths.aggregate) if p is not None) + "\n"
        )
    _write_text(paths.markdown, text)
    return paths
