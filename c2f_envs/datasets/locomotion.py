"""D4RL-style locomotion datasets made locally: Gymnasium's MuJoCo ``Hopper-v5``, ``HalfCheetah-v5``, ``Walker2d-v5``.

D4RL's MuJoCo datasets (Fu et al., 2020) cannot be downloaded here, so they are made by D4RL's recipe from a
SAC run of SB3 (Haarnoja et al., 2018) trained once per task (:func:`train_reference`, resumable):

- ``random``: uniform random actions;
- ``medium``: the policy of the first checkpoint of the run whose evaluation return reaches a third of the way
  from the random return to the expert's (:data:`MEDIUM_FRACTION`), "a policy stopped at about a third of the
  expert's return";
- ``medium-replay``: the run's replay buffer up to that checkpoint (every transition SAC had seen by then);
- ``expert``: the policy of the run's best checkpoint (its evaluation return is the expert reference);
- ``medium-expert``: ``medium`` and ``expert`` episodes, half of the steps each.

The policies act stochastically (sampled from SAC's squashed Gaussian), as D4RL's data-collection policies
did. The normalised score is D4RL's, ``100 * (return - random) / (expert - random)``, with the two references
measured on the run (:data:`RANDOM_EPISODES` random episodes, the best checkpoint's evaluation) and stored in
the dataset's metadata as Minari's ``ref_min_score`` and ``ref_max_score`` (:func:`normalized_score`).

Usage::

    python -m c2f_envs.datasets.locomotion --env Hopper-v5 --steps 300000        # the SAC run (resumes)
    ds = c2f_envs.make_dataset("Hopper-v5", "medium", n_steps=100_000)           # c2f/hopper/medium-v0
    model = sb3_c2f.ARSQ("MlpPolicy", "Hopper-v5", demonstrations=f"minari:{ds.dataset_id}", bc_data="all")

SB3 and torch are imported by the functions that train or roll out a policy, so ``import c2f_envs`` stays free
of them.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np

from c2f_episodes import Episode, EpisodeRecorder
from c2f_episodes.storage import atomic_write

if TYPE_CHECKING:
    from c2f_envs.datasets import GradedDataset

#: The Gymnasium ids with locomotion datasets.
LOCOMOTION_TASKS = ("Hopper-v5", "HalfCheetah-v5", "Walker2d-v5")
#: D4RL's qualities of the locomotion datasets.
LOCOMOTION_QUALITIES = ("random", "medium", "medium-replay", "expert", "medium-expert")
#: ``medium`` stops where the evaluation return first covers this share of the way from random to expert.
MEDIUM_FRACTION = 1 / 3
#: Episodes of uniform random actions that measure the random reference return.
RANDOM_EPISODES = 10
#: Where :func:`train_reference` keeps a task's SAC run unless told otherwise (relative to the working folder).
DEFAULT_REFERENCE_ROOT = Path("runs") / "locomotion"
#: SB3's SAC with the rl-zoo3 MuJoCo setting of ``learning_starts`` (the rest are SB3's defaults).
SAC_KWARGS: dict[str, Any] = {"learning_starts": 10_000}


def check_locomotion_task(env_id: str) -> None:
    if env_id not in LOCOMOTION_TASKS:
        raise ValueError(f"No locomotion datasets for {env_id!r}; choose from {', '.join(LOCOMOTION_TASKS)}")


@dataclass(frozen=True)
class ReferenceRun:
    """A task's SAC run as :func:`train_reference` leaves it in ``folder``.

    :param folder: ``checkpoints/<step>.zip``, ``replay_buffer.pkl`` and ``progress.json``
    :param steps: env steps trained
    :param evaluations: ``(step, mean evaluation return)`` of each checkpoint, in order
    :param random_return: mean return of :data:`RANDOM_EPISODES` episodes of uniform random actions
    """

    folder: Path
    steps: int
    evaluations: list[tuple[int, float]]
    random_return: float

    @property
    def expert_step(self) -> int:
        """The checkpoint with the best evaluation return (the first of equals)."""
        return max(self.evaluations, key=lambda e: (e[1], -e[0]))[0]

    @property
    def expert_return(self) -> float:
        return dict(self.evaluations)[self.expert_step]

    @property
    def medium_step(self) -> int:
        """The first checkpoint whose return covers :data:`MEDIUM_FRACTION` of the way from random to expert."""
        if self.expert_return <= self.random_return:
            raise ValueError(
                f"The SAC run in {self.folder} has not beaten random actions yet (best evaluation "
                f"{self.expert_return:.1f}, random {self.random_return:.1f}): train it longer"
            )
        bar = self.random_return + MEDIUM_FRACTION * (self.expert_return - self.random_return)
        return next(step for step, ret in self.evaluations if ret >= bar)

    def checkpoint(self, step: int) -> Path:
        return self.folder / "checkpoints" / f"{step}.zip"

    @classmethod
    def read(cls, folder: str | Path) -> ReferenceRun:
        folder = Path(folder)
        path = folder / "progress.json"
        if not path.exists():
            raise FileNotFoundError(
                f"No SAC run in {folder}: train one first with c2f_envs.datasets.locomotion.train_reference "
                "(python -m c2f_envs.datasets.locomotion --env <id> --steps <n>)"
            )
        data = json.loads(path.read_text())
        evaluations = [(int(s), float(r)) for s, r in data["evaluations"]]
        return cls(folder, int(data["steps"]), evaluations, float(data["random_return"]))


def random_return(env_id: str, n_episodes: int = RANDOM_EPISODES, seed: int = 0) -> float:
    """Mean return of uniform random actions over ``n_episodes`` (reset seeds ``seed, seed + 1, ...``)."""
    env = gym.make(env_id)
    env.action_space.seed(seed)
    returns = []
    for i in range(n_episodes):
        env.reset(seed=seed + i)
        total, done = 0.0, False
        while not done:
            _, reward, terminated, truncated, _ = env.step(env.action_space.sample())
            total += float(reward)
            done = terminated or truncated
        returns.append(total)
    env.close()
    return float(np.mean(returns))


def train_reference(
    env_id: str,
    steps: int,
    folder: str | Path | None = None,
    *,
    eval_every: int = 10_000,
    eval_episodes: int = 10,
    seed: int = 0,
    sac_kwargs: dict[str, Any] | None = None,
    verbose: bool = False,
) -> ReferenceRun:
    """Train (or go on training) SB3's SAC on ``env_id`` up to ``steps`` env steps, saving a checkpoint and the
    replay buffer every ``eval_every`` steps; each checkpoint is evaluated deterministically on ``eval_episodes``
    episodes. A run stopped at any point resumes from its last checkpoint (files are written atomically).

    :param folder: the run's folder (default ``runs/locomotion/<env_id>``)
    :param sac_kwargs: arguments of SAC on top of :data:`SAC_KWARGS` (``buffer_size`` is set to ``steps``: the
        buffer keeps every transition, which ``medium-replay`` needs)
    """
    check_locomotion_task(env_id)
    if steps < eval_every or steps % eval_every:
        raise ValueError(f"steps ({steps}) must be a positive multiple of eval_every ({eval_every})")
    from stable_baselines3 import SAC
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor

    folder = Path(folder) if folder is not None else DEFAULT_REFERENCE_ROOT / env_id
    (folder / "checkpoints").mkdir(parents=True, exist_ok=True)
    progress_path = folder / "progress.json"
    env, eval_env = gym.make(env_id), Monitor(gym.make(env_id))
    kwargs = {**SAC_KWARGS, **(sac_kwargs or {}), "buffer_size": steps}
    if progress_path.exists():
        run = ReferenceRun.read(folder)
        model = SAC.load(run.checkpoint(run.steps), env=env)
        model.load_replay_buffer(folder / "replay_buffer.pkl")
        buffer = model.replay_buffer
        assert buffer is not None
        if not buffer.full and buffer.pos > run.steps:
            buffer.pos = run.steps  # a stop between the buffer and the record: drop the chunk no checkpoint has
        evaluations, rand = list(run.evaluations), run.random_return
        _grow_buffer(model, steps)  # a run trained further than first planned keeps every transition
    else:
        model = SAC("MlpPolicy", env, seed=seed, verbose=0, **kwargs)
        evaluations, rand = [], random_return(env_id, seed=seed)
    eval_env.reset(seed=seed + 10_000)
    while model.num_timesteps < steps:
        model.learn(eval_every, reset_num_timesteps=False)
        step = int(model.num_timesteps)
        returns, _ = evaluate_policy(
            model, eval_env, n_eval_episodes=eval_episodes, deterministic=True, return_episode_rewards=True
        )
        mean = float(np.mean(returns))
        evaluations.append((step, mean))
        # The model and the buffer first, then the record that points at them: a stop anywhere resumes.
        atomic_write(folder / "checkpoints" / f"{step}.zip", ".zip", model.save)
        atomic_write(folder / "replay_buffer.pkl", ".pkl", model.save_replay_buffer)
        record = {"env_id": env_id, "steps": step, "random_return": rand, "evaluations": evaluations, "sac": kwargs}
        atomic_write(progress_path, ".json", _json_writer(record))
        if verbose:
            print(f"{env_id}: {step} steps, evaluation return {mean:.1f}", flush=True)
    env.close()
    eval_env.close()
    return ReferenceRun.read(folder)


def _grow_buffer(model: Any, steps: int) -> None:
    """Give ``model`` a replay buffer of ``steps`` rows holding what its buffer holds, in order."""
    old = model.replay_buffer
    if old.buffer_size >= steps:
        return
    n = old.buffer_size if old.full else old.pos  # a full buffer of a run's own length never wrapped
    new = type(old)(steps, old.observation_space, old.action_space, device=old.device, n_envs=old.n_envs)
    for name in ("observations", "next_observations", "actions", "rewards", "dones", "timeouts"):
        getattr(new, name)[:n] = getattr(old, name)[:n]
    new.pos, new.full = n, False
    model.replay_buffer, model.buffer_size = new, steps


def _json_writer(record: dict[str, Any]) -> Any:
    text = json.dumps(record, indent=1).encode()

    def write(f: Any) -> None:
        f.write(text)

    return write


def _policy_episodes(env_id: str, act: Any, n_steps: int, seed: int) -> list[Episode]:
    """Whole episodes of ``act(obs)`` until ``n_steps`` steps (the last one truncated there), reset seeds
    ``seed, seed + 1, ...``."""
    episodes: list[Episode] = []
    total = 0
    env = gym.make(env_id)
    while total < n_steps:
        obs, _ = env.reset(seed=seed + len(episodes))
        recorder = EpisodeRecorder(obs, seed + len(episodes))
        done = False
        while not done:
            action = np.asarray(act(obs), dtype=np.float32)
            obs, reward, terminated, truncated, info = env.step(action)
            total += 1
            truncated = truncated or total >= n_steps
            recorder.add(obs, action, float(reward), terminated, truncated, info)
            done = terminated or truncated
        episodes.append(recorder.episode())
    env.close()
    return episodes


def _sac_actor(checkpoint: Path, seed: int) -> Any:
    """The stochastic policy of a SAC checkpoint, one observation at a time (seeded)."""
    import torch as th
    from stable_baselines3 import SAC

    model = SAC.load(checkpoint, device="cpu")
    th.manual_seed(seed)
    return lambda obs: model.predict(obs, deterministic=False)[0]


def replay_episodes(run: ReferenceRun, up_to: int) -> list[Episode]:
    """The first ``up_to`` transitions of the run's replay buffer as episodes (the last one truncated there)."""
    import pickle

    with open(run.folder / "replay_buffer.pkl", "rb") as f:
        buffer = pickle.load(f)
    obs, next_obs = buffer.observations[:up_to, 0], buffer.next_observations[:up_to, 0]
    actions, rewards = buffer.actions[:up_to, 0], buffer.rewards[:up_to, 0]
    dones, timeouts = buffer.dones[:up_to, 0].astype(bool), buffer.timeouts[:up_to, 0].astype(bool)
    ends = np.flatnonzero(dones)
    bounds = [0, *(ends + 1).tolist()]
    if bounds[-1] < up_to:
        bounds.append(up_to)
    episodes: list[Episode] = []
    for start, stop in zip(bounds[:-1], bounds[1:], strict=True):
        terminations = dones[start:stop] & ~timeouts[start:stop]
        truncations = timeouts[start:stop].copy()
        if not (terminations[-1] or truncations[-1]):
            truncations[-1] = True  # cut at ``up_to``
        episodes.append(
            {
                "observations": np.concatenate([obs[start:stop], next_obs[stop - 1 : stop]]),  # the space dtype
                "actions": actions[start:stop].astype(np.float32),
                "rewards": rewards[start:stop].astype(np.float32),
                "terminations": terminations,
                "truncations": truncations,
            }
        )
    return episodes


def locomotion_episodes(
    env_id: str, quality: str, n_steps: int, seed: int = 0, *, reference: ReferenceRun
) -> list[Episode]:
    """The episodes of a locomotion dataset (see the module docstring); ``medium-replay`` holds every transition of
    the run up to the medium checkpoint, whatever ``n_steps`` says."""
    check_locomotion_task(env_id)
    if quality not in LOCOMOTION_QUALITIES:
        raise ValueError(f"quality must be one of {LOCOMOTION_QUALITIES} for {env_id}, got {quality!r}")
    if quality == "random":
        env = gym.make(env_id)
        space = env.action_space
        env.close()
        space.seed(seed)
        return _policy_episodes(env_id, lambda _: space.sample(), n_steps, seed)
    if quality == "medium-replay":
        return replay_episodes(reference, reference.medium_step)
    if quality == "medium-expert":
        half = n_steps // 2
        medium = _policy_episodes(env_id, _sac_actor(reference.checkpoint(reference.medium_step), seed), half, seed)
        expert_seed = seed + len(medium)
        expert = _sac_actor(reference.checkpoint(reference.expert_step), expert_seed)
        return medium + _policy_episodes(env_id, expert, n_steps - half, expert_seed)
    step = reference.medium_step if quality == "medium" else reference.expert_step
    return _policy_episodes(env_id, _sac_actor(reference.checkpoint(step), seed), n_steps, seed)


def normalized_score(returns: Any, ref_min_score: float, ref_max_score: float) -> np.ndarray:
    """D4RL's normalised score, ``100 * (return - ref_min_score) / (ref_max_score - ref_min_score)``."""
    return 100.0 * (np.asarray(returns, dtype=np.float64) - ref_min_score) / (ref_max_score - ref_min_score)


def dataset_references(dataset_id: str) -> tuple[float, float]:
    """``(ref_min_score, ref_max_score)`` stored in a locomotion dataset's metadata."""
    import minari

    metadata = minari.load_dataset(dataset_id).storage.metadata
    return float(metadata["ref_min_score"]), float(metadata["ref_max_score"])


#: Version tag of the files written by :func:`save_actions`.
ACTIONS_FORMAT = "c2f-locomotion-actions-v1"


def episodes_digest(episodes: list[Episode]) -> str:
    """SHA-256 of what a learner sees of ``episodes``: observations, actions, rewards, terminations, truncations
    and reset seeds, episode by episode, in order."""
    import hashlib

    h = hashlib.sha256()
    for ep in episodes:
        for key in ("observations", "actions", "rewards", "terminations", "truncations"):
            a = np.ascontiguousarray(ep[key])
            h.update(f"{key}:{a.dtype.str}:{a.shape}".encode())
            h.update(a.tobytes())
        h.update(f"seed:{ep.get('seed')}".encode())
    return h.hexdigest()


def _sb3_unscale(actions: np.ndarray, space: gym.spaces.Box) -> np.ndarray:
    """The action SB3's off-policy loop sent to the env for a replay-buffer action: its ``unscale_action``, the
    same float32 operations (an identity on [-1, 1] only up to rounding, which a chaotic rollout amplifies)."""
    low, high = space.low, space.high
    return low + (0.5 * (actions + 1.0) * (high - low))


def _replay(data: dict[str, np.ndarray]) -> list[Episode]:
    """The episodes that the arrays of an action file give when stepped through the simulator (the keys of
    :func:`save_actions`: per episode ``lengths``, ``resets`` (-1: unseeded), ``seeds`` (-1: none) and ``ends``
    (terminated, truncated at its last step); ``actions`` of every step; ``transform``; ``with_infos``)."""
    env_id, actions, transform = data["env_id"].item(), data["actions"], data["transform"].item()
    lengths, resets, seeds, ends = data["lengths"], data["resets"], data["seeds"], data["ends"]
    env = gym.make(env_id)
    assert isinstance(env.action_space, gym.spaces.Box)
    executed = _sb3_unscale(actions, env.action_space) if transform == "sb3_unscale" else actions
    episodes: list[Episode] = []
    start = 0
    try:
        for i, (length, reset, seed, end) in enumerate(zip(lengths, resets, seeds, ends, strict=True)):
            term_last, trunc_last = bool(end[0]), bool(end[1])
            obs, _ = env.reset(seed=None if reset < 0 else int(reset))  # < 0: the env's generator goes on
            recorder = EpisodeRecorder(obs, None if seed < 0 else int(seed))
            for t in range(int(length)):
                obs, reward, terminated, truncated, info = env.step(executed[start + t])
                last = t == length - 1
                if (terminated or truncated) and not last or last and bool(terminated) != bool(term_last):
                    raise ValueError(
                        f"{env_id}: episode {i} of the action file ends at step {t + 1} of {length} in this "
                        "simulator (terminated or truncated where the dataset's did not): MuJoCo or Gymnasium here "
                        "is not the one that made it; make the dataset again from its SAC run instead"
                    )
                truncated = truncated or (last and trunc_last)  # the dataset's cut at its size
                recorder.add(obs, actions[start + t], float(reward), terminated, truncated, info)
            episode = recorder.episode()
            if not data["with_infos"]:
                del episode["infos"]
            episodes.append(episode)
            start += int(length)
    finally:
        env.close()
    return episodes


def save_actions(dataset_id: str, path: str | Path, *, first_seed: int = 0) -> Path:
    """Write a locomotion dataset as the actions that make it, checked to make it again here bit for bit.

    A dataset made from a SAC run is only reproducible on one kind of CPU (the run's matrix products round
    differently elsewhere, docs/datasets.md), but MuJoCo's rollouts are the same everywhere: so a dataset is kept
    portably, and small, as its episodes' actions, reset seeds and end flags, and
    :func:`dataset_from_actions` steps them through the simulator again. Episodes without a reset seed (the
    ``medium-replay`` buffer: SB3 seeds the first reset with the run's seed, ``first_seed``, and later resets go on
    with the env's generator) are replayed the same way, through SB3's action unscaling. The file (``.npz``)
    holds the dataset's metadata and :func:`episodes_digest`; this function replays the actions once and raises
    unless they give the dataset's episodes exactly.

    :param dataset_id: a local Minari dataset made by :func:`c2f_envs.make_dataset` for a locomotion task
    :param path: the file to write (atomically)
    :param first_seed: the reset seed of the first unseeded episode (SAC's ``seed`` of the run)
    :return: ``path``
    """
    import minari

    from sb3_c2f.common.demos import load_minari

    dataset = minari.load_dataset(dataset_id)
    metadata = dataset.storage.metadata
    env_id = dataset.env_spec.id if dataset.env_spec is not None else None
    if env_id not in LOCOMOTION_TASKS or "ref_max_score" not in metadata:
        raise ValueError(f"{dataset_id} is not a locomotion dataset of c2f_envs.make_dataset (env {env_id})")
    info = json.loads(metadata["c2f_dataset"])
    episodes = load_minari(dataset_id)
    seeds = np.array([-1 if ep["seed"] is None else ep["seed"] for ep in episodes], dtype=np.int64)
    if info["quality"] == "medium-replay":  # SB3's resets: the first with the run's seed, then unseeded
        resets, transform = np.full(len(episodes), -1, dtype=np.int64), "sb3_unscale"
        resets[0] = first_seed
    elif (seeds >= 0).all():
        resets, transform = seeds.copy(), "none"
    else:
        raise ValueError(f"{dataset_id}: episodes without a reset seed in a {info['quality']!r} dataset")
    arrays: dict[str, np.ndarray] = {
        "format": np.array(ACTIONS_FORMAT),
        "env_id": np.array(env_id),
        "dataset_id": np.array(dataset_id),
        "metadata": np.array(
            json.dumps(
                {
                    "algorithm_name": metadata.get("algorithm_name"),
                    "description": metadata.get("description"),
                    **{k: metadata[k] for k in ("c2f_dataset", "ref_min_score", "ref_max_score")},
                }
            )
        ),
        "actions": np.concatenate([ep["actions"] for ep in episodes]).astype(np.float32),
        "lengths": np.array([len(ep["actions"]) for ep in episodes], dtype=np.int64),
        "resets": resets,
        "seeds": seeds,
        "ends": np.array([[ep["terminations"][-1], ep["truncations"][-1]] for ep in episodes], dtype=bool),
        "transform": np.array(transform),
        "with_infos": np.array(bool(episodes[0].get("infos"))),
        "digest": np.array(episodes_digest(episodes)),
    }
    if episodes_digest(_replay(arrays)) != arrays["digest"].item():
        raise ValueError(
            f"{dataset_id}: its actions do not give its episodes again on this machine (resets other than the "
            "recorded ones: for medium-replay, a SAC run resumed from a checkpoint before its medium step started "
            "its env again, which no reset seed records; train the run again in one go)"
        )
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, ".npz", lambda f: np.savez_compressed(f, **arrays))
    return path


def dataset_from_actions(path: str | Path, dataset_id: str | None = None, *, overwrite: bool = False) -> GradedDataset:
    """Make the local Minari dataset that a :func:`save_actions` file holds, by stepping its actions through the
    simulator; raises unless the episodes have the recorded digest (the dataset it was saved from, exactly).

    :param path: the ``.npz`` file
    :param dataset_id: the Minari id (default: the one it was saved from)
    :param overwrite: replace an existing dataset of that id
    """
    from c2f_envs.datasets import GradedDataset, write_minari

    with np.load(path, allow_pickle=False) as f:
        data = {k: f[k] for k in f.files}
    if data.get("format", np.array("")).item() != ACTIONS_FORMAT:
        raise ValueError(f"{path}: not an action file of c2f_envs.datasets.locomotion.save_actions")
    env_id, metadata = data["env_id"].item(), json.loads(data["metadata"].item())
    episodes = _replay(data)
    if episodes_digest(episodes) != data["digest"].item():
        raise ValueError(
            f"{path}: its actions give other episodes on this machine than the dataset they were saved from "
            "(another MuJoCo or Gymnasium version?); make the dataset from its SAC run instead"
        )
    dataset_id = dataset_id or data["dataset_id"].item()
    extra = {k: metadata[k] for k in ("c2f_dataset", "ref_min_score", "ref_max_score")}
    extra["c2f_made_from_actions"] = Path(path).name
    info = json.loads(metadata["c2f_dataset"])
    written = write_minari(
        dataset_id, env_id, episodes, {}, metadata["algorithm_name"], metadata["description"], extra, overwrite
    )
    references = (float(metadata["ref_min_score"]), float(metadata["ref_max_score"]))
    return GradedDataset(dataset_id, written, env_id, info["quality"], episodes, references)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m c2f_envs.datasets.locomotion", description="Train (or resume) a task's reference SAC run."
    )
    parser.add_argument("--env", required=True, choices=LOCOMOTION_TASKS)
    parser.add_argument("--steps", type=int, required=True, help="env steps of the SAC run")
    parser.add_argument("--folder", type=Path, default=None, help="default runs/locomotion/<env>")
    parser.add_argument("--eval-every", type=int, default=10_000)
    parser.add_argument("--eval-episodes", type=int, default=10)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=1, help="torch threads")
    args = parser.parse_args(argv)
    import torch as th

    th.set_num_threads(args.threads)
    run = train_reference(
        args.env,
        args.steps,
        args.folder,
        eval_every=args.eval_every,
        eval_episodes=args.eval_episodes,
        seed=args.seed,
        verbose=True,
    )
    print(
        f"{args.env}: random return {run.random_return:.1f}; expert {run.expert_return:.1f} at step "
        f"{run.expert_step}; medium at step {run.medium_step}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
