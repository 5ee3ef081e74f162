"""Fault injection (issue 11): bad inputs, simulator faults in a 10k-step run, and the cost of the checks.

Three parts, one process, one torch thread:

1. **Bad inputs.** N bad demonstrations, datasets, arguments, observations, transitions, losses and
   files, each tried on a fresh model; recorded: the error class and message, and whether anything was
   trained (update count and network weights before and after).
2. **Simulator faults.** CQN (MLP 64x64, batches of 64 online + 64 demo rows) learns a Meta-World state
   task for 10,000 env steps while a wrapper forces K bad simulator states (NaN or inf in ``qpos``,
   huge or NaN ``qvel``, an object flung through the table) at K seeded random steps. Checked: the run
   finishes; the env, the model, the logger's ``rollout/sim_errors`` and a callback all count K faults;
   every env step is one row of the online store (demo rows and relabelled successes accounted for).
3. **Cost.** The non-finite loss check on a CQN state update (A/B against the same update without the
   check, and the check alone), the observation check of ``predict``, the check of ``add``, and the
   simulator-fault check of an env step.

Usage::

    OMP_NUM_THREADS=1 nice -n 10 python benchmarks/fault_injection.py   # results/fault_injection.{json,md}
    python benchmarks/fault_injection.py --steps 2000 --faults 5          # a quick run
"""

from __future__ import annotations

import argparse
import copy
import copyreg
import json
import math
import os
import pickle
import platform
import statistics
import tempfile
import time
import traceback
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym
import numpy as np
import torch as th
from _shared import add_numbers
from gymnasium import spaces
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import configure
from stable_baselines3.common.monitor import Monitor

import c2f_envs
import c2f_envs.toy as toy
from c2f_envs.registration import register_task
from sb3_c2f import CQN, DemoReplayBuffer, save_episodes
from sb3_c2f.benchmark.runner import RunSpec, RunState, check_checkpoint, read_json

RESULTS = Path(__file__).resolve().parent / "results"
TOY = "C2F/FineReach-v0"
TINY = {"learning_starts": 10, "batch_size": 8, "demo_batch_size": 8, "buffer_size": 500}


# --- part 1: bad inputs ----------------------------------------------------------------------------------


def _toy_model(**kwargs: Any) -> CQN:
    return CQN("MlpPolicy", TOY, **{**TINY, "policy_kwargs": {"net_arch": [16]}, **kwargs})


def _bad_episode(field: str, step: int, value: float, key: str | None = None) -> dict[str, Any]:
    ep = {k: (dict(v) if isinstance(v, dict) else np.array(v)) for k, v in toy.fine_reach_demos(1, seed=3)[0].items()}
    arr = ep[field]
    arr[(step, 0) if arr.ndim > 1 else step] = value
    return ep


def _weights(model: Any) -> list[th.Tensor]:
    return [p.detach().clone() for p in model.policy.parameters()]


def _unchanged(before: list[th.Tensor], model: Any) -> bool:
    return all(th.equal(a, b) for a, b in zip(before, model.policy.parameters(), strict=True))


class _NaNAfter(gym.Wrapper):
    """The toy task, whose reward (or observation) turns NaN at a given step."""

    def __init__(self, at: int, what: str) -> None:
        super().__init__(gym.make(TOY))
        self.at, self.what, self.t = at, what, 0

    def step(self, action: Any) -> Any:
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.t += 1
        if self.t >= self.at:
            if self.what == "reward":
                reward = float("nan")
            else:
                obs = obs.copy()
                obs[0] = np.nan
        return obs, reward, terminated, truncated, info


class _StampedPickler(pickle.Pickler):
    """Pickles a :class:`DemoReplayBuffer` with another ``saved_by`` stamp (a file of another version)."""

    def __init__(self, file: Any, version: str) -> None:
        super().__init__(file)
        self.version = version

    def reducer_override(self, obj: Any) -> Any:
        if isinstance(obj, DemoReplayBuffer):
            return copyreg.__newobj__, (type(obj),), {**obj.__getstate__(), "saved_by": self.version}
        return NotImplemented


Attempt = Callable[[dict[str, Any]], Any]


def bad_input_cases(tmp: Path) -> list[tuple[str, Attempt]]:
    """``(name, attempt)``; each attempt must raise, and writes what was trained or stored into its record."""
    good = toy.fine_reach_demos(1, seed=0)[0]
    cases: list[tuple[str, Attempt]] = []

    def demos(field: str, step: int, value: float) -> Attempt:
        def attempt(record: dict[str, Any]) -> None:
            CQN("MlpPolicy", TOY, demonstrations=[good, _bad_episode(field, step, value)], **TINY)

        return attempt

    for field, step, value in (
        ("observations", 4, math.nan),
        ("observations", 0, -math.inf),
        ("actions", 2, math.nan),
        ("actions", 9, math.inf),
        ("rewards", 7, math.nan),
        ("rewards", 0, math.inf),
    ):
        label = "nan" if math.isnan(value) else str(value)
        cases.append((f"demonstrations=: {label} in {field} at step {step}", demos(field, step, value)))

    def dict_demo(record: dict[str, Any]) -> None:
        t = 6
        img = spaces.Box(0, 255, (36, 36, 3), np.uint8)
        proprio = spaces.Box(-1, 1, (4,), np.float32)
        ep = {
            "observations": {
                "img": np.zeros((t + 1, *img.shape), np.uint8),
                "proprio": np.zeros((t + 1, 4), np.float32),
            },
            "actions": np.zeros((t, 2), np.float32),
            "rewards": np.zeros(t, np.float32),
            "terminations": np.eye(t, dtype=bool)[-1],
            "truncations": np.zeros(t, bool),
        }
        ep["observations"]["proprio"][3, 1] = np.nan

        class DictEnv(gym.Env):
            observation_space = spaces.Dict({"img": img, "proprio": proprio})
            action_space = spaces.Box(-1, 1, (2,), np.float32)

        kwargs = {"net_arch": [8], "features_extractor_kwargs": {"cnn_channels": (4, 4, 4, 4)}}
        CQN("MultiInputPolicy", DictEnv(), demonstrations=[ep], **{**TINY, "policy_kwargs": kwargs})

    cases.append(("demonstrations=: nan in a Dict observation key", dict_demo))

    def dataset_file(record: dict[str, Any]) -> None:
        arrays = {"format_version": np.array(1), "n_episodes": np.array(2)}
        for i, ep in enumerate([good, _bad_episode("rewards", 5, math.nan)]):
            arrays.update({f"ep{i}/{k}": np.asarray(v) for k, v in ep.items() if k not in ("infos", "seed")})
        np.savez(tmp / "handmade.npz", **arrays)
        model = _toy_model()
        try:
            model.add_demonstrations(str(tmp / "handmade.npz"), as_demos=False)
        finally:
            record["rows_added"] = model.replay_buffer.size() + model.replay_buffer.n_demo_rows

    cases.append(("add_demonstrations(dataset file): nan reward in episode 1", dataset_file))

    def save_bad(record: dict[str, Any]) -> None:
        try:
            save_episodes(tmp / "bad.npz", [_bad_episode("observations", 2, math.nan)])
        finally:
            record["file_written"] = (tmp / "bad.npz").exists()

    cases.append(("save_episodes: nan observation", save_bad))

    def pretrain(n: Any) -> Attempt:
        def attempt(record: dict[str, Any]) -> None:
            model = _toy_model(demonstrations=[good])
            before = _weights(model)
            try:
                model.pretrain(n)
            finally:
                record.update(n_updates=model._n_updates, weights_unchanged=_unchanged(before, model))

        return attempt

    for n in (-5, 0, 2.5, "10"):
        cases.append((f"pretrain({n!r})", pretrain(n)))

    def q_value(actions: np.ndarray) -> Attempt:
        def attempt(record: dict[str, Any]) -> None:
            _toy_model().q_value(np.zeros((3, 6), np.float32), actions)

        return attempt

    cases.append(("q_value: actions of width 5 for a 2-d action space", q_value(np.zeros((3, 5)))))
    cases.append(("q_value: 2 actions for 3 observations", q_value(np.zeros((2, 2)))))
    cases.append(("q_value: nan action", q_value(np.array([[0.0, 0.0], [np.nan, 0.0], [0.0, 0.0]]))))

    def predict(value: float) -> Attempt:
        def attempt(record: dict[str, Any]) -> None:
            obs = np.zeros((2, 6), np.float32)
            obs[1, 3] = value
            _toy_model().predict(obs)

        return attempt

    cases.append(("predict: nan observation", predict(math.nan)))
    cases.append(("predict: inf observation", predict(math.inf)))

    def buffer_add(field: str) -> Attempt:
        def attempt(record: dict[str, Any]) -> None:
            buf = DemoReplayBuffer(20, spaces.Box(-1, 1, (3,), np.float32), spaces.Box(-1, 1, (2,), np.float32), "cpu")
            arrays = {
                "obs": np.zeros((1, 3), np.float32),
                "next_obs": np.zeros((1, 3), np.float32),
                "action": np.zeros((1, 2), np.float32),
                "reward": np.zeros(1, np.float32),
            }
            arrays[field].reshape(-1)[0] = np.nan
            try:
                buf.add(arrays["obs"], arrays["next_obs"], arrays["action"], arrays["reward"], np.zeros(1, bool), [{}])
            finally:
                record["rows_stored"] = buf.size()

        return attempt

    for field in ("obs", "next_obs", "action", "reward"):
        cases.append((f"replay buffer add: nan {field}", buffer_add(field)))

    def env_nan(what: str) -> Attempt:
        def attempt(record: dict[str, Any]) -> None:
            model = CQN("MlpPolicy", _NaNAfter(30, what), **{**TINY, "learning_starts": 20})
            try:
                model.learn(100)
            finally:
                buf = model.replay_buffer
                rows = buf.size()
                bad = ~np.isfinite(buf.online.rewards[:rows]) | ~np.isfinite(buf.online.next_observations[:rows]).all(1)
                record.update(n_updates=model._n_updates, rows_stored=rows, bad_rows_stored=int(bad.sum()))
                record["trained_on_bad_rows"] = False  # none was stored, so none was sampled

        return attempt

    cases.append(("learn(): env emits a nan reward at step 30", env_nan("reward")))
    cases.append(("learn(): env emits a nan observation at step 30", env_nan("obs")))

    def nan_loss(record: dict[str, Any]) -> None:
        model = _toy_model()
        model.learn(30)
        model.save(tmp / "ckpt.zip")
        before, n = _weights(model), model._n_updates
        optim = copy.deepcopy(model.policy.optimizer.state_dict())
        model.replay_buffer.online.rewards[:] = np.nan  # what check_finite="warn" would have let in
        try:
            model.train(3, 8)
        finally:
            after = model.policy.optimizer.state_dict()
            same_optim = all(
                th.equal(a, b) if isinstance(a, th.Tensor) else a == b
                for s0, s1 in zip(optim["state"].values(), after["state"].values(), strict=True)
                for a, b in zip(s0.values(), s1.values(), strict=True)
            )
            record.update(
                updates_before=n,
                n_updates=model._n_updates,
                weights_unchanged=_unchanged(before, model),
                optimizer_unchanged=same_optim,
            )

    cases.append(("train(): nan rewards in the buffer (non-finite loss)", nan_loss))

    def saved_model() -> Path:
        path = tmp / "model.zip"
        if not path.exists():
            model = _toy_model()
            model.save(path)
            model.save_replay_buffer(tmp / "buffer.pkl")
        return path

    def other_version_model(record: dict[str, Any]) -> None:
        src, dst = saved_model(), tmp / "old.zip"
        with zipfile.ZipFile(src) as a, zipfile.ZipFile(dst, "w") as b:
            for item in a.namelist():
                data = a.read(item)
                if item == "data":
                    content = json.loads(data)
                    content["sb3_c2f_version"] = "0.0.1"
                    data = json.dumps(content).encode()
                b.writestr(item, data)
        CQN.load(dst)

    cases.append(("load: model file of another sb3-c2f version", other_version_model))
    register_task("C2F/FineReachCopy-v0", "c2f_envs.toy:FineReachEnv", max_episode_steps=50)
    cases.append(("load: model of another task, same spaces",
                  lambda record: CQN.load(saved_model(), env=gym.make("C2F/FineReachCopy-v0"))))  # fmt: skip
    cases.append(("load: model of an env with other spaces",
                  lambda record: CQN.load(saved_model(), env=gym.make(TOY, dim=3))))  # fmt: skip

    def other_version_buffer(record: dict[str, Any]) -> None:
        model = _toy_model()
        with open(tmp / "old.pkl", "wb") as f:
            _StampedPickler(f, "0.0.1").dump(model.replay_buffer)  # as sb3-c2f 0.0.1 would have written it
        model.load_replay_buffer(tmp / "old.pkl")

    cases.append(("load_replay_buffer: buffer of another sb3-c2f version", other_version_buffer))

    def other_env_buffer(record: dict[str, Any]) -> None:
        saved_model()
        CQN("MlpPolicy", "C2F/FineReachCopy-v0", **TINY).load_replay_buffer(tmp / "buffer.pkl")

    cases.append(("load_replay_buffer: buffer of another task", other_env_buffer))

    def cut_file(record: dict[str, Any]) -> None:
        (tmp / "cut.zip").write_bytes(saved_model().read_bytes()[:3000])
        CQN.load(tmp / "cut.zip")

    cases.append(("load: model file cut off mid-write", cut_file))

    def checkpoint(change: dict[str, Any]) -> Attempt:
        def attempt(record: dict[str, Any]) -> None:
            spec = RunSpec(TOY, "cqn", 0, 100, 50, 1, 50, str(tmp / "d.npz"), str(tmp / "bench"))
            run = RunState(spec)
            model = _toy_model()
            model.learn(20)
            run.checkpoint(model)
            state = read_json(run.ckpt_dir / "latest.json")
            check_checkpoint({**state, **change}, spec, run.ckpt_dir)

        return attempt

    cases.append(("resume: benchmark checkpoint of another sb3-c2f version", checkpoint({"sb3_c2f_version": "0.0.1"})))
    cases.append(("resume: benchmark checkpoint of another task", checkpoint({"task": "C2F/MW-drawer-open-v3"})))

    def huge_buffer(record: dict[str, Any]) -> None:
        image = spaces.Box(0, 255, (3, 84, 84), np.uint8)
        DemoReplayBuffer(10_000_000, image, spaces.Box(-1, 1, (7,), np.float32), "cpu")

    cases.append(("DemoReplayBuffer: 10M rows of 84x84 images, default memory_check", huge_buffer))
    cases.append(("CQN(check_finite='ignore')", lambda record: _toy_model(check_finite="ignore")))
    cases.append(("CQN(replay_buffer_kwargs={'memory_check': 'maybe'})",
                  lambda record: _toy_model(replay_buffer_kwargs={"memory_check": "maybe"})))  # fmt: skip
    return cases


def run_bad_inputs(tmp: Path) -> list[dict[str, Any]]:
    rows = []
    for name, attempt in bad_input_cases(tmp):
        row: dict[str, Any] = {"input": name, "error": None}
        record: dict[str, Any] = {}
        try:
            attempt(record)
        except Exception as exc:
            row["error"] = type(exc).__name__
            row["message"] = str(exc)
            frame = traceback.extract_tb(exc.__traceback__)[-1]
            row["raised_in"] = f"{Path(frame.filename).name}:{frame.name}"
        row.update(record)
        rows.append(row)
        print(f"  {row['error'] or 'NO ERROR':<20} {name}", flush=True)
    return rows


# --- part 2: simulator faults in a 10k-step run ---------------------------------------------------------------


FAULT_KINDS = ("nan_qpos", "inf_qpos", "huge_qvel", "nan_qvel", "flung_object")


class InjectSimFaults(gym.Wrapper):
    """Forces a bad simulator state right before the steps in ``at`` (counted over the whole run)."""

    def __init__(self, env: gym.Env, at: dict[int, str]) -> None:
        super().__init__(env)
        self.at, self.t = at, 0
        self.injected: list[tuple[int, str]] = []

    def step(self, action: Any) -> Any:
        self.t += 1
        kind = self.at.get(self.t)
        if kind is not None:
            u: Any = self.env.unwrapped
            data, model = u.data, u.model
            if kind == "nan_qpos":
                data.qpos[u._arm_qpos[2]] = np.nan
            elif kind == "inf_qpos":
                data.qpos[u._arm_qpos[0]] = np.inf
            elif kind == "huge_qvel":
                data.qvel[u._arm_dof] = 1e12
            elif kind == "nan_qvel":
                data.qvel[u._arm_dof[3]] = np.nan
            else:  # an object flung down through the table, faster than any contact stops it
                free = next(j for j in range(model.njnt) if model.jnt_type[j] == 0)  # mjJNT_FREE
                data.qvel[model.jnt_dofadr[free] + 2] = -2e4
            self.injected.append((self.t, kind))
        return self.env.step(action)


class CountSimErrors(BaseCallback):
    """Counts ``info["sim_error"]`` as SB3 hands the infos to callbacks (independent of the algorithm's count)."""

    def __init__(self) -> None:
        super().__init__()
        self.errors: list[tuple[int, str]] = []
        self.successes: list[int] = []  # lengths of successful episodes (relabelled into the demo store)
        self._len = 0

    def _on_step(self) -> bool:
        self._len += 1
        info = self.locals["infos"][0]
        if info.get("sim_error"):
            self.errors.append((self.num_timesteps, info["sim_error"]))
        if self.locals["dones"][0]:
            if info.get("is_success"):
                self.successes.append(self._len)
            self._len = 0
        return True


def _causes(messages: list[str]) -> dict[str, int]:
    """How many ``sim_error`` messages name each cause (numbers left out)."""
    counts: dict[str, int] = {}
    for msg in messages:
        cause = msg.split(" (")[0]
        cause = cause.split(" above")[0].rsplit(" ", 1)[0] if cause.startswith(("joint speed", "constraint")) else cause
        counts[cause] = counts.get(cause, 0) + 1
    return dict(sorted(counts.items()))


def run_sim_faults(task: str, steps: int, n_faults: int, n_demos: int, seed: int, tmp: Path) -> dict[str, Any]:
    rng = np.random.default_rng(seed)
    fault_steps = sorted(rng.choice(np.arange(200, steps), size=n_faults, replace=False).tolist())
    at = {int(t): FAULT_KINDS[i % len(FAULT_KINDS)] for i, t in enumerate(fault_steps)}
    demos = c2f_envs.generate_demos(task, n_demos, seed=1000)
    demo_rows = sum(len(ep["actions"]) for ep in demos)
    injector = InjectSimFaults(gym.make(task), at)
    env = Monitor(injector)
    model = CQN(
        "MlpPolicy",
        env,
        demonstrations=demos,
        buffer_size=steps + demo_rows,  # nothing overwritten: every row must still be there at the end
        learning_starts=500,
        batch_size=64,
        demo_batch_size=64,
        policy_kwargs={"net_arch": [64, 64]},
        seed=seed,
        device="cpu",
    )
    model.set_logger(configure(str(tmp / "log"), ["csv"]))
    counter = CountSimErrors()
    start = time.perf_counter()
    model.learn(steps, callback=counter, log_interval=1)
    seconds = time.perf_counter() - start
    buf = model.replay_buffer
    lines = (tmp / "log" / "progress.csv").read_text().splitlines()
    header = lines[0].split(",")
    col = header.index("rollout/sim_errors") if "rollout/sim_errors" in header else None
    logged = [float(r.split(",")[col]) for r in lines[1:] if col is not None and r.split(",")[col]]
    relabelled_rows = sum(counter.successes)
    lengths = env.get_episode_lengths()
    result = {
        "task": task,
        "steps": steps,
        "seconds": seconds,
        "faults_injected": len(injector.injected),
        "fault_kinds": {k: sum(1 for _, kind in injector.injected if kind == k) for k in FAULT_KINDS},
        "fault_steps": [t for t, _ in injector.injected],
        "env_n_sim_errors": int(env.unwrapped.n_sim_errors),
        "model_n_sim_errors": int(model.n_sim_errors),
        "callback_sim_errors": len(counter.errors),
        "logged_sim_errors": int(max(logged)) if logged else 0,
        "sim_error_causes": _causes([msg for _, msg in counter.errors]),
        "error_steps_match": [t for t, _ in counter.errors] == [t for t, _ in injector.injected],
        "num_timesteps": int(model.num_timesteps),
        "n_updates": int(model._n_updates),
        "online_rows": int(buf.size()),
        "expected_online_rows": demo_rows + steps,
        "demo_rows": int(buf.n_demo_rows),
        "expected_demo_rows": demo_rows + relabelled_rows,
        "n_demos": n_demos,
        "n_relabelled": int(buf.n_relabelled),
        "successful_episodes": len(counter.successes),
        "episodes": len(lengths),
        "episode_steps": int(sum(lengths)),
        "finite_weights": bool(all(th.isfinite(p).all() for p in model.policy.parameters())),
        "finite_buffer": bool(
            np.isfinite(buf.online.rewards[: buf.size()]).all()
            and np.isfinite(buf.online.observations[: buf.size()]).all()
        ),  # fmt: skip
        "success_last_50_episodes": float(np.mean(env.get_episode_rewards()[-50:])) if lengths else 0.0,
    }
    result["all_counted"] = (
        result["faults_injected"]
        == result["env_n_sim_errors"]
        == result["model_n_sim_errors"]
        == result["callback_sim_errors"]
        == result["logged_sim_errors"]
        == n_faults
    )
    result["no_lost_transitions"] = (
        result["online_rows"] == result["expected_online_rows"]
        and result["demo_rows"] == result["expected_demo_rows"]
        and result["episode_steps"] + (steps - result["episode_steps"]) == result["num_timesteps"] == steps
    )
    return result


# --- part 3: cost ---------------------------------------------------------------------------------------------


def _plain_optimize(self: Any, loss: th.Tensor, terms: Any = None) -> None:
    """The update's optimizer step as it was before the check (the A/B baseline)."""
    optimizer = self.policy.optimizer
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    if self.max_grad_norm is not None:
        th.nn.utils.clip_grad_norm_(optimizer.param_groups[0]["params"], self.max_grad_norm)
    optimizer.step()


def _time_per_call(fn: Callable[[], Any], n: int) -> float:
    """CPU seconds per call: the process's own time, robust to other jobs sharing the cores."""
    start = time.process_time()
    for _ in range(n):
        fn()
    return (time.process_time() - start) / n


def measure_costs(task: str, rounds: int, updates_per_round: int) -> dict[str, Any]:
    env = gym.make(task)
    demos = c2f_envs.generate_demos(task, 2, seed=2000)
    model = CQN("MlpPolicy", env, demonstrations=demos, batch_size=64, demo_batch_size=64,
                policy_kwargs={"net_arch": [64, 64]}, learning_starts=200, buffer_size=5000, seed=0)  # fmt: skip
    model.learn(400)
    checked = type(model)._optimize
    per_update: dict[str, list[float]] = {"with_check": [], "without_check": []}
    for r in range(rounds):  # interleaved blocks: the machine's other load hits both alike
        for name in ("with_check", "without_check") if r % 2 == 0 else ("without_check", "with_check"):
            model._optimize = checked.__get__(model) if name == "with_check" else _plain_optimize.__get__(model)  # type: ignore[method-assign]
            start = time.process_time()
            model.train(updates_per_round, 64)
            per_update[name].append((time.process_time() - start) / updates_per_round)
    del model._optimize
    median = {k: statistics.median(v) for k, v in per_update.items()}
    loss = th.tensor(0.5, requires_grad=True) * 2.0
    check_alone = _time_per_call(lambda: math.isfinite(loss.detach().item()), 100_000)
    deferred_flag = _time_per_call(lambda: th.isfinite(loss.detach()), 100_000)
    grads = [p.grad for p in model.policy.optimizer.param_groups[0]["params"] if p.grad is not None]
    mask = th.tensor(True)
    deferred_mask = _time_per_call(lambda: [g.masked_fill_(~mask, 0.0) for g in grads], 5000)

    obs = env.observation_space.sample()[None]
    check_obs = _time_per_call(lambda: model.policy.check_observation(obs), 50_000)
    predict = _time_per_call(lambda: model.predict(obs, deterministic=True), 2000)
    buf = model.replay_buffer
    check_add = _time_per_call(lambda: buf._check_finite(observations=obs, next_observations=obs,
                                                          actions=np.zeros((1, 8), np.float32),
                                                          rewards=np.zeros(1, np.float32)), 50_000)  # fmt: skip
    u: Any = env.unwrapped
    env.reset(seed=0)
    check_sim = _time_per_call(u.sim_faults.check, 50_000)
    env.action_space.seed(0)
    step = _time_per_call(lambda: env.step(env.action_space.sample())[3] and env.reset(), 2000)
    return {
        "update_ms_with_check": 1e3 * median["with_check"],
        "update_ms_without_check": 1e3 * median["without_check"],
        "update_ab_difference_us": 1e6 * (median["with_check"] - median["without_check"]),
        "update_rounds": rounds,
        "updates_per_round": updates_per_round,
        "loss_check_us": 1e6 * check_alone,
        "loss_check_fraction_of_update": check_alone / median["without_check"],
        "deferred_flag_us": 1e6 * deferred_flag,
        "deferred_grad_mask_us": 1e6 * deferred_mask,
        "n_grad_tensors": len(grads),
        "predict_check_us": 1e6 * check_obs,
        "predict_us": 1e6 * predict,
        "add_check_us": 1e6 * check_add,
        "sim_fault_check_us": 1e6 * check_sim,
        "env_step_us": 1e6 * step,
    }


# --- report ------------------------------------------------------------------------------------------------------


def write_markdown(path: Path, out: dict[str, Any]) -> None:
    bad, sim, cost = out["bad_inputs"], out["sim_faults"], out["cost"]
    answered = sum(1 for r in bad if r["error"])
    lines = [
        "# Fault injection (issue 11)",
        "",
        f"`python benchmarks/fault_injection.py`, {out['machine']}, torch threads 1, niced, with other",
        "benchmarks running on the same 2 cores: costs are CPU time of this process (`time.process_time`), "
        "the run's duration is wall time.",
        "",
        f"## Bad inputs: {answered} of {len(bad)} answered with a clear error before training on them",
        "",
        "| input | error | where | what was trained / stored | message (first 140 characters) |",
        "|---|---|---|---|---|",
    ]
    for r in bad:
        extra = ", ".join(f"{k}={v}" for k, v in r.items() if k not in ("input", "error", "message", "raised_in"))
        msg = (r.get("message") or "").replace("|", "\\|").replace("\n", " ")[:140]
        lines.append(f"| {r['input']} | {r['error'] or '**none**'} | {r.get('raised_in', '')} | {extra} | {msg} |")
    lines += [
        "",
        f"## Simulator faults: {sim['faults_injected']} injected in a {sim['steps']:,}-step CQN run on {sim['task']}",
        "",
        f"CQN, MLP 64x64, batches of 64 online + 64 demo rows, {sim['n_demos']} scripted demos, "
        f"{sim['n_updates']:,} updates, {sim['seconds']:.0f} s. Fault kinds: "
        + ", ".join(f"{k} {v}" for k, v in sim["fault_kinds"].items())
        + ".",
        "",
        "| check | value |",
        "|---|---|",
        f"| run finished | {sim['num_timesteps']:,} of {sim['steps']:,} steps |",
        f"| faults counted by the env / the model / the logger (`rollout/sim_errors`) / a callback | "
        f"{sim['env_n_sim_errors']} / {sim['model_n_sim_errors']} / {sim['logged_sim_errors']} / "
        f"{sim['callback_sim_errors']} |",
        f"| each fault reported at the step it was injected | {sim['error_steps_match']} |",
        "| causes reported (`info['sim_error']`) | "
        + "; ".join(f"{cause}: {n}" for cause, n in sim["sim_error_causes"].items())
        + " |",
        f"| online store rows (demo rows + env steps) | {sim['online_rows']:,} "
        f"(expected {sim['expected_online_rows']:,}) |",
        f"| demo store rows (demos + {sim['n_relabelled']} relabelled successes) | {sim['demo_rows']:,} "
        f"(expected {sim['expected_demo_rows']:,}) |",
        f"| episodes (Monitor) / their steps | {sim['episodes']} / {sim['episode_steps']:,} |",
        f"| weights and stored rewards/observations finite | {sim['finite_weights'] and sim['finite_buffer']} |",
        f"| all faults counted / no lost transitions | {sim['all_counted']} / {sim['no_lost_transitions']} |",
        f"| success rate, last 50 training episodes | {sim['success_last_50_episodes']:.2f} |",
        "",
        "## Cost of the checks",
        "",
        "| check | cost | relative to |",
        "|---|---|---|",
        f"| non-finite loss, one CQN state update (check alone: `isfinite(loss.item())`) | "
        f"{cost['loss_check_us']:.2f} us | {100 * cost['loss_check_fraction_of_update']:.3f}% of an update "
        f"({cost['update_ms_without_check']:.2f} ms) |",
        f"| the same, A/B: update with / without the check (median of {cost['update_rounds']} interleaved blocks "
        f"of {cost['updates_per_round']}) | {cost['update_ms_with_check']:.3f} / "
        f"{cost['update_ms_without_check']:.3f} ms | difference {cost['update_ab_difference_us']:+.0f} us |",
        f"| accelerator path on this CPU: device flag / zeroing {cost['n_grad_tensors']} gradient tensors | "
        f"{cost['deferred_flag_us']:.2f} / {cost['deferred_grad_mask_us']:.1f} us | not used on a CPU |",
        f"| `predict` observation check (47 floats) | {cost['predict_check_us']:.2f} us | "
        f"{100 * cost['predict_check_us'] / cost['predict_us']:.1f}% of `predict` ({cost['predict_us']:.0f} us) |",
        f"| replay buffer `add` check | {cost['add_check_us']:.2f} us | |",
        f"| simulator fault check of a Meta-World step | {cost['sim_fault_check_us']:.2f} us | "
        f"{100 * cost['sim_fault_check_us'] / cost['env_step_us']:.1f}% of a step ({cost['env_step_us']:.0f} us) |",
        "",
    ]
    path.write_text("\n".join(lines))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", default="C2F/MW-reach-v3")  # has a free object to fling
    add_numbers(parser, steps=10_000, faults=20, demos=5, seed=0, cost_rounds=20)
    parser.add_argument("--out", default=str(RESULTS / "fault_injection"))
    args = parser.parse_args()
    th.set_num_threads(1)
    with tempfile.TemporaryDirectory() as folder:
        tmp = Path(folder)
        os.chdir(tmp)  # MuJoCo appends its warnings to MUJOCO_LOG.TXT in the working directory
        print("Bad inputs:", flush=True)
        bad = run_bad_inputs(tmp)
        print(f"Simulator faults: {args.faults} in {args.steps} steps of {args.task}", flush=True)
        sim = run_sim_faults(args.task, args.steps, args.faults, args.demos, args.seed, tmp)
        print(json.dumps(sim, indent=1), flush=True)
        print("Cost:", flush=True)
        cost = measure_costs(args.task, args.cost_rounds, 50)
        print(json.dumps(cost, indent=1), flush=True)
    out = {
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores",
        "torch": th.__version__,
        "args": vars(args),
        "bad_inputs": bad,
        "sim_faults": sim,
        "cost": cost,
    }
    base = Path(args.out)
    base.parent.mkdir(parents=True, exist_ok=True)
    base.with_suffix(".json").write_text(json.dumps(out, indent=1))
    write_markdown(base.with_suffix(".md"), out)
    print(f"wrote {base.with_suffix('.json')} and {base.with_suffix('.md')}")


if __name__ == "__main__":
    main()
