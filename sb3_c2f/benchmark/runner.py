"""One run of the grid (build or resume, learn, evaluate, checkpoint) and the backends that run many.

A run lives in ``<out>/<algo>/<EnvName>_<seed + 1>/`` (rl-zoo3's layout; zoo run ids start at 1)::

    run.json                 spec, status ("running", "finished", "failed") and timings
    evaluations.npz          rl-zoo3's evaluation file (plus wall-clock keys)
    0.monitor.csv            training episodes (resumed segments add resume<k>.0.monitor.csv)
    <EnvName>.zip            the final model
    <EnvName>/config.yml     the hyperparameters used; args.yml: the run's settings
    progress.json            steps, latest success and speed, for the progress display
    log.txt                  what the run printed; error.txt: the traceback of a failed run
    checkpoint/latest.json   the last complete checkpoint (removed when the run finishes), pointing at
    checkpoint/<steps>/      model.zip and replay_buffer.pkl (demo store included)

Evaluations happen at the first rollout boundary at or after every ``eval_every`` env steps
(after that step's update) and at the end. With ``pretrain`` (``--pretrain N``) a fresh run first
makes ``N`` updates on the demo file's data (the offline phase of an offline-to-online run), is
evaluated at step 0 (its offline success) and checkpointed, then learns online. Checkpoints are
taken at the first rollout boundary at or after each multiple of ``checkpoint_every`` (after that
step's update and its evaluation, if one is due), whatever the evaluation schedule, and hold the
evaluation history up to that point. Each file is written
atomically and ``latest.json`` is written last, so a kill at any moment leaves the previous
checkpoint usable. A resumed run restarts from it, drops what was
recorded after it (evaluations, monitor rows) and redoes those steps on the same schedule.
``latest.json`` names the sb3-c2f version and the task that wrote it: another version, or a
checkpoint of another task, is refused with a clear error instead of being misread.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import sys
import time
import traceback
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager, redirect_stderr, redirect_stdout
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import yaml

from sb3_c2f.common.utils import atomic_write, check_saved_version, package_version


def env_dir_name(env_id: str) -> str:
    """rl-zoo3's folder name of an env id (``C2F/MW-drawer-open-v3`` -> ``C2F-MW-drawer-open-v3``)."""
    return env_id.replace("/", "-")


@dataclass(frozen=True)
class RunSpec:
    """One cell of the grid.

    :param task: env id
    :param algo: algorithm name (see :data:`sb3_c2f.benchmark.algos.ALGOS`)
    :param seed: run seed
    :param steps: env-step budget
    :param eval_every: env steps between evaluations
    :param eval_episodes: episodes per evaluation
    :param checkpoint_every: env steps between checkpoints (independent of ``eval_every``)
    :param demos_path: demo file (:func:`sb3_c2f.save_episodes`), the same for every algorithm and seed: the
        scripted demos, or a dataset (``--dataset``)
    :param out: output folder of the grid
    :param conf_dir: folder of the ``<algo>.yml`` files (default: the packaged ``zoo_configs``)
    :param threads: torch threads of the process running it
    :param device: torch device
    :param pretrain: updates on the demo file's data before the first env step (the offline phase), followed
        by the evaluation at step 0; 0: none
    :param bc_data: which episodes of the demo file are BC data for every algorithm (``"successes"``,
        ``"all"``); ``None``: each algorithm's default
    :param obs: the observation mode of every algorithm's env (``"state"``, ``"pixels"``, ``"pixels+state"``)
    :param cameras: the cameras of a pixel mode (empty: the task's default camera)
    :param image_size: the image size of a pixel mode (0: the config's ``env_kwargs``, else the task's default)
    :param frame_stack: observations stacked by the env (1: none)
    :param reward: ``"sparse"`` (the tasks' default) or ``"dense"`` (the simulator's shaped reward, ``gym.make(id,
        reward="dense")``) for every algorithm's env and the demos / dataset it learns from
    :param score_refs: ``(ref_min_score, ref_max_score)`` of a task scored by return (a locomotion dataset's
        references): the report's metric is then D4RL's normalised score instead of the success rate
    """

    task: str
    algo: str
    seed: int
    steps: int
    eval_every: int
    eval_episodes: int
    checkpoint_every: int
    demos_path: str
    out: str
    conf_dir: str | None = None
    threads: int = 1
    device: str = "auto"
    pretrain: int = 0
    bc_data: str | None = None
    obs: str = "state"
    cameras: tuple[str, ...] = ()
    image_size: int = 0
    frame_stack: int = 1
    score_refs: tuple[float, float] | None = None
    reward: str = "sparse"

    def env_overrides(self) -> dict[str, Any]:
        """The options of ``gym.make`` this grid sets for every algorithm (empty: the task's defaults)."""
        overrides: dict[str, Any] = {}
        if self.obs != "state":
            overrides["obs"] = self.obs
        if self.cameras:
            overrides["cameras"] = list(self.cameras)
        if self.image_size:
            overrides["image_size"] = self.image_size
        if self.frame_stack != 1:
            overrides["frame_stack"] = self.frame_stack
        if self.reward != "sparse":
            overrides["reward"] = self.reward
        return overrides

    @property
    def name(self) -> str:
        return f"{self.algo}/{env_dir_name(self.task)}_{self.seed + 1}"

    @property
    def run_dir(self) -> Path:
        return Path(self.out) / self.algo / f"{env_dir_name(self.task)}_{self.seed + 1}"

    def settings(self) -> dict[str, Any]:
        """What must match for an existing run folder to be resumed or reused (the demo file's name names
        the dataset: ``<Env>_<n>.npz`` for demos, ``<Env>_<quality>_<n>.npz`` for datasets)."""
        settings: dict[str, Any] = {
            "task": self.task,
            "algo": self.algo,
            "seed": self.seed,
            "steps": self.steps,
            "eval_every": self.eval_every,
            "eval_episodes": self.eval_episodes,
            "demos": Path(self.demos_path).name,
        }
        if self.pretrain:  # only when set: run folders of earlier versions (no pretraining) stay compatible
            settings["pretrain"] = self.pretrain
        if self.bc_data is not None:
            settings["bc_data"] = self.bc_data
        if self.env_overrides():  # only when set, as above
            settings["env"] = self.env_overrides()
        if self.score_refs is not None:
            settings["score_refs"] = list(self.score_refs)
        return settings

    @property
    def success_keywords(self) -> tuple[str, ...]:
        """The ``info`` keys the training Monitor records: a task scored by return (Gymnasium's locomotion) has
        no success signal."""
        return () if self.score_refs is not None else ("is_success",)


# --- small file helpers ------------------------------------------------------------------------


def write_json(path: Path, data: Any) -> None:
    write_bytes(path, json.dumps(data, indent=1).encode())


def read_json(path: Path) -> Any:
    return json.loads(path.read_text()) if path.exists() else None


def run_status(spec: RunSpec) -> str | None:
    """``"finished"``, ``"running"``, ``"failed"`` or ``None`` (never started)."""
    info = read_json(spec.run_dir / "run.json")
    return None if info is None else str(info.get("status"))


def check_compatible(spec: RunSpec) -> None:
    """Refuse to resume or skip a run folder made with other settings."""
    info = read_json(spec.run_dir / "run.json")
    if info is None:
        return
    old = info.get("settings", {})
    diff = {k: (old.get(k), v) for k, v in spec.settings().items() if old.get(k) != v}
    if diff:
        changes = ", ".join(f"{k}: {a!r} there, {b!r} now" for k, (a, b) in diff.items())
        raise ValueError(
            f"{spec.run_dir} was made with other settings ({changes}). "
            "Use another --out, or delete that folder to start the run again."
        )


def check_checkpoint(state: dict[str, Any], spec: RunSpec, ckpt_dir: Path) -> None:
    """Refuse a checkpoint written by another sb3-c2f version or for another task or algorithm."""
    where = f"The checkpoint {ckpt_dir / 'latest.json'}"
    try:
        check_saved_version(state.get("sb3_c2f_version"), where)
    except ValueError as exc:
        raise ValueError(f"{exc} To restart the run from scratch instead, delete {ckpt_dir}.") from exc
    for key, own in (("task", spec.task), ("algo", spec.algo)):
        if state.get(key, own) != own:
            raise ValueError(
                f"{where} belongs to {key} {state[key]!r}, this run is {own!r}: the run folder holds another run's "
                f"checkpoint. Delete {ckpt_dir} (or use another --out)."
            )


class RunBusy(RuntimeError):
    """The run folder is locked by another process training the same run (its files are left alone)."""


@contextmanager
def _run_lock(run_dir: Path) -> Iterator[None]:
    """An exclusive lock on the run folder, so that two processes never train the same run."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        yield
        return
    run_dir.mkdir(parents=True, exist_ok=True)
    with open(run_dir / ".lock", "w") as f:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError as exc:
            raise RunBusy(f"{run_dir} is being trained by another process (its .lock is held)") from exc
        yield


# --- one run -----------------------------------------------------------------------------------


class RunState:
    """State of a run while it learns: evaluation schedule, checkpoints, progress file.

    ``run_one`` drives it; ``checkpoint(model)`` writes a checkpoint as a resumed run reads it (the fault
    tests build checkpoints with it).
    """

    def __init__(self, spec: RunSpec) -> None:
        from sb3_c2f.benchmark.evaluation import EvalHistory, Stopwatch

        self.spec = spec
        self.dir = spec.run_dir
        self.ckpt_dir = self.dir / "checkpoint"
        self.history = EvalHistory()
        self.clock = Stopwatch()
        self.monitor_rows: dict[str, int] = {}
        self.monitors: list[Any] = []
        self.segment = 0
        self.last_ckpt = 0
        self.resumed: list[dict[str, Any]] = []
        self._last_progress = 0.0
        self._segment_start = (0, time.perf_counter())
        self.eval_env: Any = None

    # schedule
    def next_eval(self) -> int:
        k = self.spec.eval_every
        return min(self.spec.steps, (self.history.last_timesteps // k + 1) * k)

    def at_boundary(self, model: Any, final: bool = False) -> None:
        """Evaluate, checkpoint, or both, when their schedules say so; called after a step's update.

        The two schedules are independent: a checkpoint between evaluations holds the history up to the last
        one, and the resumed run takes the next evaluation where the schedule puts it.
        """
        t = int(model.num_timesteps)
        due_eval = t > self.history.last_timesteps and (final or t >= self.next_eval())
        c = self.spec.checkpoint_every
        due_ckpt = t < self.spec.steps and t // c > self.last_ckpt // c
        if not (due_eval or due_ckpt):
            return
        self.clock.lap_train()
        if due_eval:
            self.evaluate(model)
        if due_ckpt:
            self.checkpoint(model)
        self.clock.lap_other()

    def evaluate(self, model: Any) -> None:
        """Evaluate the model now and record the point (the time since the last lap counts as evaluation)."""
        from sb3_c2f.benchmark.evaluation import EvalResult, evaluate_policy

        t = int(model.num_timesteps)
        returns, lengths, successes = evaluate_policy(model, self.eval_env, self.spec.eval_episodes)
        self.clock.lap_eval()
        self.history.add(
            EvalResult(
                t,
                returns,
                lengths,
                successes,
                self.clock.train_seconds,
                self.clock.eval_seconds,
                self.clock.elapsed,
            )
        )
        self.history.save_npz(self.dir / "evaluations.npz")
        self.write_progress(t, force=True)

    def pretrain(self, model: Any, n_updates: int) -> None:
        """The offline phase: ``n_updates`` updates, the step-0 evaluation (offline success), a checkpoint.

        The checkpoint lets a resumed run skip the pretraining; the schedule is unchanged (the next
        evaluation is at ``eval_every``).
        """
        from sb3_c2f.benchmark import algos

        algos.pretrain(model, n_updates)
        self.clock.lap_train()
        self.evaluate(model)
        self.checkpoint(model)
        self.clock.lap_other()

    def checkpoint(self, model: Any) -> None:
        from stable_baselines3.common.save_util import save_to_pkl

        t = int(model.num_timesteps)
        target = self.ckpt_dir / str(t)
        atomic_write(target / "model.zip", "zip", lambda f: model.save(f))
        if hasattr(model.replay_buffer, "env_id"):  # demo buffers of every algorithm: stamped with the task
            model.replay_buffer.env_id = self.spec.task
        atomic_write(target / "replay_buffer.pkl", "pkl", lambda f: save_to_pkl(f, model.replay_buffer, 0))
        rows = dict(self.monitor_rows)
        for monitor in self.monitors:
            rows[Path(monitor.results_writer.file_handler.name).name] = len(monitor.get_episode_rewards())
        state = {
            "sb3_c2f_version": package_version(),
            "task": self.spec.task,
            "algo": self.spec.algo,
            "timesteps": t,
            "dir": target.name,
            "history": self.history.to_state(),
            "clock": [self.clock.train_seconds, self.clock.eval_seconds, self.clock.other_seconds],
            "monitor_rows": rows,
            "segment": self.segment,
            "resumed": self.resumed,
            "n_demo_rows": _demo_rows(model),
        }
        write_json(self.ckpt_dir / "latest.json", state)
        self.last_ckpt = t
        # Named by the error of a non-finite loss, should one stop the run.
        if hasattr(model, "last_checkpoint"):
            model.last_checkpoint = str(target / "model.zip")
        for old in self.ckpt_dir.iterdir():
            if old.is_dir() and old.name != target.name:
                shutil.rmtree(old, ignore_errors=True)

    def write_progress(self, t: int, status: str = "running", force: bool = False) -> None:
        now = time.perf_counter()
        if not force and now - self._last_progress < 1.0:
            return
        self._last_progress = now
        t0, start = self._segment_start
        last = self.history.points[-1] if self.history.points else None
        write_json(
            self.dir / "progress.json",
            {
                "status": status,
                "timesteps": t,
                "steps": self.spec.steps,
                "success": None if last is None else last.success_rate,
                "success_at": None if last is None else last.timesteps,
                **({} if last is None or self.spec.score_refs is None else {"score": self.score(last.returns)}),
                "steps_per_second": (t - t0) / max(now - start, 1e-9),
                "elapsed_seconds": self.clock.elapsed,
                "resumed": bool(self.resumed),
                "pid": os.getpid(),
            },
        )

    def score(self, returns: Any) -> float:
        """D4RL's normalised score of an evaluation's mean return (a run scored by return)."""
        from c2f_envs.datasets.locomotion import normalized_score

        assert self.spec.score_refs is not None
        return float(normalized_score(float(returns.mean()), *self.spec.score_refs))

    def start_segment(self, t: int) -> None:
        self._segment_start = (t, time.perf_counter())


def _monitor_path(run_dir: Path, segment: int, rank: int) -> str:
    prefix = str(rank) if segment == 0 else f"resume{segment}.{rank}"
    return str(run_dir / prefix)


def _restore_monitor_files(run_dir: Path, rows: dict[str, int]) -> None:
    """Keep the monitor rows recorded up to the checkpoint; drop those written after it."""
    for path in run_dir.glob("*monitor.csv"):
        if path.name not in rows:
            path.unlink()
            continue
        lines = path.read_text().splitlines(keepends=True)
        # Two header lines: the JSON one (t_start) and the CSV columns.
        path.write_text("".join(lines[: 2 + rows[path.name]]))


def run_one(spec: RunSpec) -> dict[str, Any]:
    """Train, evaluate and checkpoint one run, resuming it from its last checkpoint if it has one.

    :return: the final ``run.json`` content
    """
    import torch as th
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    from sb3_c2f.benchmark import algos
    from sb3_c2f.benchmark.evaluation import RunCallback
    from sb3_c2f.common.demos import load_episodes
    from sb3_c2f.common.precision import hardware_info
    from sb3_c2f.common.utils import source_commit

    th.set_num_threads(spec.threads)
    run_dir = spec.run_dir
    check_compatible(spec)
    if run_status(spec) == "finished":
        return read_json(run_dir / "run.json")
    with _run_lock(run_dir):
        run = RunState(spec)
        demos = load_episodes(spec.demos_path)
        _register_envs()
        hyperparams, factory, demos = algos.prepare(
            spec.algo, spec.task, demos, spec.conf_dir, env_overrides=spec.env_overrides(), device=spec.device
        )
        n_envs = int(hyperparams.get("n_envs", 1))
        state = read_json(run.ckpt_dir / "latest.json")
        if state is not None:
            check_checkpoint(state, spec, run.ckpt_dir)
            run.segment = int(state["segment"]) + 1
            _restore_monitor_files(run_dir, state["monitor_rows"])
            run.monitor_rows = dict(state["monitor_rows"])
        else:
            for path in run_dir.glob("*monitor.csv"):
                path.unlink()
            for name in ("evaluations.npz", "progress.json"):
                (run_dir / name).unlink(missing_ok=True)

        def monitored(rank: int) -> Callable[[], Any]:
            def make() -> Any:
                path = _monitor_path(run_dir, run.segment, rank)
                monitor = Monitor(factory(), path, info_keywords=spec.success_keywords)
                run.monitors.append(monitor)
                return monitor

            return make

        env = DummyVecEnv([monitored(rank) for rank in range(n_envs)])
        run.eval_env = factory()
        if state is not None:
            model = _resume(run, spec, env, state)
        else:
            model = algos.build_model(
                spec.algo, env, hyperparams, demos, spec.seed, spec.steps, device=spec.device, bc_data=spec.bc_data
            )
            _write_zoo_config(spec, hyperparams, factory)
        # Where the numbers come from: the code's commit and the CPU (bf16 speed depends on it).
        provenance = {"commit": source_commit(), "hardware": hardware_info(), "worker": _worker_info()}
        write_json(
            run_dir / "run.json",
            {
                "status": "running",
                "settings": spec.settings(),
                "spec": asdict(spec),
                "resumed": run.resumed,
                **provenance,
            },
        )

        run.clock.mark()
        n_offline = algos.offline_updates(model, spec.pretrain)
        if state is None and n_offline:
            run.pretrain(model, n_offline)
        elif state is None:
            # Step 0: what the policy does before any env step (with demos, BC's share of the curve).
            run.evaluate(model)
            run.clock.lap_other()
        start_t = int(model.num_timesteps)
        run.start_segment(start_t)
        run.write_progress(start_t, force=True)
        if start_t < spec.steps:
            model.learn(
                spec.steps - start_t,
                callback=RunCallback(run),
                reset_num_timesteps=state is None,
                log_interval=10**9,
            )
        run.at_boundary(model, final=True)
        model_path = run_dir / f"{env_dir_name(spec.task)}.zip"
        atomic_write(model_path, "zip", lambda f: model.save(f))
        run.clock.lap_other()
        last = run.history.points[-1]
        result = {
            "status": "finished",
            "settings": spec.settings(),
            "spec": asdict(spec),
            "timesteps": int(model.num_timesteps),
            "final_success": last.success_rate,
            "final_return": float(last.returns.mean()),
            "train_seconds": run.clock.train_seconds,
            "eval_seconds": run.clock.eval_seconds,
            "other_seconds": run.clock.other_seconds,
            "elapsed_seconds": run.clock.elapsed,
            "n_demo_rows": _demo_rows(model),
            "n_relabelled": int(getattr(model.replay_buffer, "n_relabelled", 0)),
            "n_demo_episodes": len(demos),
            "resumed": run.resumed,
            **provenance,
        }
        if spec.score_refs is not None:  # D4RL's normalised score (100: the expert reference)
            result["final_score"] = run.score(last.returns)
        if n_offline:
            result["pretrain_updates"] = n_offline
            result["offline_success"] = run.history.points[0].success_rate
        write_json(run_dir / "run.json", result)
        run.write_progress(int(model.num_timesteps), status="finished", force=True)
        shutil.rmtree(run.ckpt_dir, ignore_errors=True)
        env.close()
        run.eval_env.close()
        return result


def _resume(run: RunState, spec: RunSpec, env: Any, state: dict[str, Any]) -> Any:
    """The model, replay buffer, evaluation history and clock of the checkpoint ``state`` points at."""
    from sb3_c2f.benchmark import algos
    from sb3_c2f.benchmark.evaluation import EvalHistory, Stopwatch

    ckpt = run.ckpt_dir / state["dir"]
    model = algos.load_model(spec.algo, ckpt / "model.zip", env, device=spec.device)
    model.load_replay_buffer(ckpt / "replay_buffer.pkl")
    # The envs restart from a reset: the episode in progress at the checkpoint is not continued.
    getattr(model.replay_buffer, "end_episodes", lambda: None)()
    # A new, deterministic random stream for this segment (the previous one is not restorable).
    model.set_random_seed(spec.seed + 10_000 * run.segment)
    run.history = EvalHistory.from_state(state["history"])
    run.clock = Stopwatch(*state["clock"])
    run.last_ckpt = int(state["timesteps"])
    run.resumed = [*state.get("resumed", []), {"timesteps": int(state["timesteps"]), "n_demo_rows": _demo_rows(model)}]
    if int(model.num_timesteps) != int(state["timesteps"]):
        raise RuntimeError(f"Checkpoint {ckpt} holds a model at {model.num_timesteps} steps, expected {state}")
    run.history.save_npz(spec.run_dir / "evaluations.npz")
    return model


def _write_zoo_config(spec: RunSpec, hyperparams: dict[str, Any], factory: Any) -> None:
    """``<EnvName>/config.yml`` and ``args.yml`` as rl-zoo3 writes them (``rl_zoo3 enjoy`` reads them)."""
    config = {**hyperparams, "n_timesteps": spec.steps}
    if factory.scaling is not None:
        low, high = factory.scaling
        # rl-zoo3 rebuilds the same action scaling from this when it loads the model.
        config["env_wrapper"] = [
            {"sb3_c2f.common.wrappers.DemoActionScaling": {"low": low.tolist(), "high": high.tolist()}}
        ]
    folder = spec.run_dir / env_dir_name(spec.task)
    args = {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(spec).items()}
    for name, data in (("config.yml", config), ("args.yml", args)):
        write_bytes(folder / name, yaml.safe_dump(dict(sorted(data.items())), sort_keys=False).encode())


def write_bytes(path: Path, data: bytes) -> None:
    def write(f: Any) -> None:
        f.write(data)

    atomic_write(path, path.suffix.lstrip("."), write)


def _demo_rows(model: Any) -> int:
    """Rows in the model's demo store: its replay buffer's, or BC's own demo data (BC keeps no replay)."""
    rows = getattr(model.replay_buffer, "n_demo_rows", None)
    return int(model.n_demo_rows if rows is None else rows)


def _worker_info() -> dict[str, Any]:
    """Where a run ran: the host, the process's niceness (Ray's workers start at 15) and, under Ray, the node."""
    info: dict[str, Any] = {"host": socket.gethostname(), "niceness": os.nice(0)}
    ray = sys.modules.get("ray")
    if ray is not None and ray.is_initialized():
        info["ray_node"] = str(ray.get_runtime_context().get_node_id())
    return info


def _register_envs() -> None:
    import c2f_envs  # noqa: F401  (registers the C2F/* tasks, the toy ones included)


def execute(spec: RunSpec) -> dict[str, Any]:
    """:func:`run_one` with its output in ``log.txt`` of the run folder (it would garble the progress
    display) and a failure recorded there instead of raised."""
    try:
        spec.run_dir.mkdir(parents=True, exist_ok=True)
        with open(spec.run_dir / "log.txt", "a") as log, redirect_stdout(log), redirect_stderr(log):
            return run_one(spec)
    except RunBusy as exc:  # the other process owns run.json: recording a failure there would overwrite its status
        return {"status": "failed", "error": f"{type(exc).__name__}: {exc}", "traceback": traceback.format_exc()}
    except Exception as exc:
        spec.run_dir.mkdir(parents=True, exist_ok=True)
        text = traceback.format_exc()
        (spec.run_dir / "error.txt").write_text(text)
        info = read_json(spec.run_dir / "run.json") or {"settings": spec.settings(), "spec": asdict(spec)}
        write_json(spec.run_dir / "run.json", {**info, "status": "failed", "error": f"{type(exc).__name__}: {exc}"})
        return {"status": "failed", "error": f"{type(exc).__name__}: {exc}", "traceback": text}


# --- backends ----------------------------------------------------------------------------------


def _init_worker(threads: int, parent: int) -> None:
    """Pool worker set-up: its thread budget, and death with the parent (a ``kill -9`` of the command
    must not leave workers training, or the resumed command would find the runs locked)."""
    os.environ["OMP_NUM_THREADS"] = str(threads)
    os.environ["MKL_NUM_THREADS"] = str(threads)
    try:
        import ctypes

        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):  # pragma: no cover - not Linux
        pass
    if os.getppid() != parent:  # the parent died before prctl
        os._exit(1)


OnDone = Callable[[RunSpec, dict[str, Any]], None]
#: The environment variable of Ray's ``worker_niceness`` setting (default 15), read when a node starts.
RAY_NICENESS_VARIABLE = "RAY_worker_niceness"
#: New attempts of a run whose worker process died (a run killed with its pool's other runs counts once each).
WORKER_RETRIES = 2


def schedule(
    specs: Sequence[RunSpec],
    workers: int,
    submit: Callable[[RunSpec], Any],
    wait_any: Callable[[list[Any]], list[Any]],
    result_of: Callable[[Any], dict[str, Any]],
    cancel: Callable[[Any], None],
    on_done: OnDone,
    on_tick: Callable[[], None],
    retries: int = WORKER_RETRIES,
) -> None:
    """The one scheduling loop of both backends: at most ``workers`` runs in flight, in the order of ``specs``.

    A run whose worker died (killed, out of memory, its node lost: ``result_of`` raises) is submitted again, up
    to ``retries`` times, and resumes from its last checkpoint; a run that fails by itself (an error inside it,
    recorded in its ``run.json``) is not retried, and the rest of the grid goes on either way.

    :param submit: start a run, returning its handle (a future, a Ray object ref)
    :param wait_any: the handles that have finished, after at most about a second
    :param result_of: a finished handle's ``run.json`` result (raises if its worker died)
    :param cancel: stop a handle still running (on an error or ``Ctrl-C``)
    :param on_done: called with each run's result as it finishes
    :param on_tick: called about once a second (progress display)
    :param retries: new attempts of a run whose worker died
    """
    queue = list(specs)
    running: dict[Any, RunSpec] = {}
    died: dict[Path, int] = {}  # by run folder: runs of several grids may share a name
    try:
        while queue or running:
            while queue and len(running) < workers:
                spec = queue.pop(0)
                running[submit(spec)] = spec
            for handle in wait_any(list(running)):
                spec = running.pop(handle)
                try:
                    result = result_of(handle)
                except Exception as exc:  # the worker died (out of memory, killed, its node lost)
                    died[spec.run_dir] = died.get(spec.run_dir, 0) + 1
                    if died[spec.run_dir] <= retries:
                        queue.insert(0, spec)  # again, first: it resumes from its checkpoint
                        continue
                    error = f"{type(exc).__name__}: {exc} (its worker died {died[spec.run_dir]} times)"
                    result = {"status": "failed", "error": error}
                on_done(spec, result)
            on_tick()
    finally:
        for handle in running:
            cancel(handle)


class _LocalPool:
    """A process pool of ``workers`` spawned processes, made again after one of them died: a dead worker breaks a
    ``ProcessPoolExecutor`` (every run in it ends with ``BrokenProcessPool`` and it takes no new work), and the
    scheduler submits those runs again."""

    def __init__(self, workers: int, threads: int) -> None:
        self.workers, self.threads = workers, threads
        self.pool = self._new()

    def _new(self) -> ProcessPoolExecutor:
        import multiprocessing as mp

        # spawn: a fresh interpreter per worker (forking a process that has used torch threads is unsafe).
        context = mp.get_context("spawn")
        args = (self.threads, os.getpid())
        return ProcessPoolExecutor(self.workers, mp_context=context, initializer=_init_worker, initargs=args)

    def submit(self, spec: RunSpec) -> Future:
        try:
            return self.pool.submit(execute, spec)
        except BrokenProcessPool:
            self.pool.shutdown(wait=False, cancel_futures=True)
            self.pool = self._new()
            return self.pool.submit(execute, spec)

    def shutdown(self) -> None:
        self.pool.shutdown(wait=True, cancel_futures=True)


def run_local(
    specs: Sequence[RunSpec], workers: int, threads: int, on_done: OnDone, on_tick: Callable[[], None]
) -> None:
    """Run ``specs`` on a local process pool of ``workers`` processes with ``threads`` torch threads each."""
    pool = _LocalPool(workers, threads)

    def wait_any(handles: list[Future]) -> list[Future]:
        return list(wait(handles, timeout=1.0, return_when=FIRST_COMPLETED).done)

    try:
        schedule(
            specs,
            workers,
            pool.submit,
            wait_any,
            lambda future: future.result(),
            lambda future: future.cancel(),
            on_done,
            on_tick,
        )
    finally:
        pool.shutdown()


def run_ray(
    specs: Sequence[RunSpec],
    workers: int,
    threads: int,
    address: str | None,
    on_done: OnDone,
    on_tick: Callable[[], None],
) -> None:
    """Run ``specs`` as Ray tasks, at most ``workers`` at a time, each reserving ``threads`` CPUs.

    ``address`` is that of an existing cluster (``ray start --head`` prints it; ``"auto"`` finds a
    local one); ``None`` starts a local instance. On a cluster, ``--out`` must be on a filesystem
    that every node sees (the runs read and write their folders there).
    """
    try:
        import ray
    except ImportError as exc:
        raise ImportError("--backend ray needs Ray: pip install 'sb3-c2f[distributed]'") from exc
    started = not ray.is_initialized()
    if started:
        if address is None:
            # Ray starts its workers at niceness 15 (its `worker_niceness`), so other niceness-0 work (in the same
            # session, where Linux's autogroup scheduling is on) takes nearly all the CPU from them: 16-30x slower
            # runs beside a busy process (issue 28). The local instance's workers run at the driver's priority; a
            # user's own setting is kept.
            os.environ.setdefault(RAY_NICENESS_VARIABLE, "0")
            ray.init(num_cpus=max(os.cpu_count() or 1, threads), include_dashboard=False, log_to_driver=False)
        else:
            ray.init(address=address, log_to_driver=False)
    # The scheduler retries a run whose worker died (as with the local backend): Ray's own task retries are off.
    remote = ray.remote(num_cpus=threads, max_retries=0)(_ray_execute)
    warned: list[int] = []

    def result_of(ref: Any) -> dict[str, Any]:
        result = ray.get(ref)
        warn_niceness(result, warned)
        return result

    try:
        schedule(
            specs,
            workers,
            lambda spec: remote.remote(spec),
            lambda refs: ray.wait(refs, num_returns=1, timeout=1.0)[0] if refs else [],
            result_of,
            lambda ref: ray.cancel(ref, force=True),
            on_done,
            on_tick,
        )
    finally:
        if started:
            ray.shutdown()


def warn_niceness(result: dict[str, Any], warned: list[int]) -> None:
    """Print one warning (the first time, ``warned`` remembers) when a run's ``run.json`` says it ran above
    niceness 0, naming the fix."""
    niceness = result.get("worker", {}).get("niceness", 0)
    if niceness > 0 and not warned:
        warned.append(niceness)
        print(
            f"warning: Ray ran a run at niceness {niceness} (Ray's default worker_niceness is 15) and could not "
            "lower it: other work on that node takes its CPU first. Start each node's Ray with "
            f"`{RAY_NICENESS_VARIABLE}=0 ray start ...`.",
            file=sys.stderr,
        )


def lower_niceness() -> int:
    """Bring this process to niceness 0 where it may (root or ``CAP_SYS_NICE``); returns the niceness it has."""
    if os.nice(0) > 0:
        try:
            os.setpriority(os.PRIO_PROCESS, 0, 0)
        except OSError:  # not permitted: the driver warns
            pass
    return os.nice(0)


def _ray_execute(spec: RunSpec) -> dict[str, Any]:
    """:func:`execute` in a Ray worker: its thread budget, at the priority of the machine's other work where the
    worker may lower it to 0 (Ray's workers start at niceness 15); ``run.json`` records the niceness it ran at."""
    os.environ["OMP_NUM_THREADS"] = str(spec.threads)
    lower_niceness()
    return execute(spec)
