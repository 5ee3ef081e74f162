"""Evaluation of a run: deterministic policy, held-out reset seeds, and the zoo's ``evaluations.npz``.

Every evaluation of every run and algorithm uses the same reset seeds,
``EVAL_SEED_OFFSET + i`` for ``i < n_episodes``, so that the comparisons are paired. They are
far from the demo seeds (``generate_demos`` tries ``0, 1, ...``) and from the training resets
(seeded once with the run seed, then drawn from the env's own generator).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback

from sb3_c2f.common.demos import info_success
from sb3_c2f.common.utils import atomic_write

#: First reset seed of the evaluation episodes.
EVAL_SEED_OFFSET = 1_000_000


@dataclass
class EvalResult:
    """One evaluation point: per-episode returns, lengths and successes."""

    timesteps: int
    returns: np.ndarray
    lengths: np.ndarray
    successes: np.ndarray
    train_seconds: float
    eval_seconds: float
    elapsed_seconds: float

    @property
    def success_rate(self) -> float:
        return float(np.mean(self.successes))


def evaluate_policy(model: BaseAlgorithm, env: gym.Env, n_episodes: int) -> tuple[np.ndarray, ...]:
    """Run ``n_episodes`` deterministic episodes from the held-out reset seeds.

    :return: ``(returns, lengths, successes)``, one entry per episode; an episode succeeded if its success flag
        was set at any step (:func:`~c2f_episodes.info_success`), as Meta-World and robosuite count it
    """
    returns, lengths, successes = np.zeros(n_episodes), np.zeros(n_episodes, dtype=np.int64), np.zeros(n_episodes)
    for i in range(n_episodes):
        obs, info = env.reset(seed=EVAL_SEED_OFFSET + i)
        done, total, steps, succeeded = False, 0.0, 0, False
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, reward, terminated, truncated, info = env.step(action)
            total, steps, done = total + float(reward), steps + 1, bool(terminated or truncated)
            succeeded |= info_success(info)  # at any step: a dense-reward task runs on after its goal
        returns[i], lengths[i], successes[i] = total, steps, float(succeeded)
    return returns, lengths, successes


@dataclass
class EvalHistory:
    """All evaluations of a run, in the order of the schedule."""

    points: list[EvalResult] = field(default_factory=list)

    def add(self, result: EvalResult) -> None:
        if self.points and result.timesteps <= self.points[-1].timesteps:
            raise RuntimeError(f"Evaluation at {result.timesteps} after one at {self.points[-1].timesteps}")
        self.points.append(result)

    @property
    def last_timesteps(self) -> int:
        return self.points[-1].timesteps if self.points else 0

    def to_state(self) -> list[dict[str, Any]]:
        return [
            {
                "timesteps": p.timesteps,
                "returns": p.returns.tolist(),
                "lengths": p.lengths.tolist(),
                "successes": p.successes.tolist(),
                "train_seconds": p.train_seconds,
                "eval_seconds": p.eval_seconds,
                "elapsed_seconds": p.elapsed_seconds,
            }
            for p in self.points
        ]

    @classmethod
    def from_state(cls, rows: list[dict[str, Any]]) -> EvalHistory:
        return cls(
            [
                EvalResult(
                    timesteps=int(r["timesteps"]),
                    returns=np.asarray(r["returns"], dtype=np.float64),
                    lengths=np.asarray(r["lengths"], dtype=np.int64),
                    successes=np.asarray(r["successes"], dtype=np.float64),
                    train_seconds=float(r["train_seconds"]),
                    eval_seconds=float(r["eval_seconds"]),
                    elapsed_seconds=float(r["elapsed_seconds"]),
                )
                for r in rows
            ]
        )

    def save_npz(self, path: Path) -> None:
        """Write rl-zoo3's ``evaluations.npz`` (``timesteps``, ``results``, ``ep_lengths``, ``successes``).

        ``train_seconds``, ``eval_seconds`` and ``elapsed_seconds`` (wall-clock at each point) are extra keys.
        """
        arrays = {
            "timesteps": np.array([p.timesteps for p in self.points], dtype=np.int64),
            "results": np.array([p.returns for p in self.points], dtype=np.float64).reshape(len(self.points), -1),
            "ep_lengths": np.array([p.lengths for p in self.points], dtype=np.int64).reshape(len(self.points), -1),
            "successes": np.array([p.successes for p in self.points], dtype=np.float64).reshape(len(self.points), -1),
            "train_seconds": np.array([p.train_seconds for p in self.points], dtype=np.float64),
            "eval_seconds": np.array([p.eval_seconds for p in self.points], dtype=np.float64),
            "elapsed_seconds": np.array([p.elapsed_seconds for p in self.points], dtype=np.float64),
        }
        atomic_write(path, "npz", lambda f: np.savez(f, **arrays))  # type: ignore[arg-type]


def load_evaluations(path: Path) -> dict[str, np.ndarray]:
    """Read an ``evaluations.npz`` written by :meth:`EvalHistory.save_npz` (or by rl-zoo3's EvalCallback)."""
    with np.load(path) as data:
        return {key: data[key] for key in data.files}


class Stopwatch:
    """Wall-clock split into training, evaluation and other time (checkpoints), carried over across resumes."""

    def __init__(self, train_seconds: float = 0.0, eval_seconds: float = 0.0, other_seconds: float = 0.0) -> None:
        self.train_seconds, self.eval_seconds, self.other_seconds = train_seconds, eval_seconds, other_seconds
        self._mark = time.perf_counter()

    def mark(self) -> None:
        """Start counting from now (time before it is not counted)."""
        self._mark = time.perf_counter()

    def lap_train(self) -> None:
        """Count the time since the last mark as training."""
        now = time.perf_counter()
        self.train_seconds += now - self._mark
        self._mark = now

    def lap_eval(self) -> None:
        now = time.perf_counter()
        self.eval_seconds += now - self._mark
        self._mark = now

    def lap_other(self) -> None:
        now = time.perf_counter()
        self.other_seconds += now - self._mark
        self._mark = now

    @property
    def elapsed(self) -> float:
        return self.train_seconds + self.eval_seconds + self.other_seconds


class RunCallback(BaseCallback):
    """What a benchmark run does during ``learn``: progress after each step, evaluations and checkpoints at
    rollout boundaries (``run``: the runner's :class:`sb3_c2f.benchmark.runner.RunState`)."""

    def __init__(self, run: Any) -> None:
        super().__init__()
        self.run = run

    def _on_step(self) -> bool:
        self.run.write_progress(int(self.num_timesteps))
        return True

    def _on_rollout_start(self) -> None:
        self.run.at_boundary(self.model)
