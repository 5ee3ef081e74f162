"""Graded offline datasets from the scripted experts, written as local Minari datasets.

Four qualities, in the spirit of D4RL's expert / medium / medium-expert / medium-replay datasets:

- ``expert``: the scripted expert, successful episodes only (:func:`c2f_envs.generate_demos`);
- ``noisy``: the expert with Gaussian action noise and random pauses, every episode kept;
- ``mixed`` (medium-expert): :data:`MIXED_EXPERT_FRACTION` expert episodes, the rest noisy;
- ``replay`` (medium-replay): graded from uniform random actions to noisy, as the replay of a training
  run would hold: in episode ``i`` of ``n`` each step is a uniform random action with probability
  ``1 - i / (n - 1)``, otherwise the noisy expert's action.

The perturbations act on the env's actions (every action space of the suite is ``[-1, 1]``), clipped to
the action space, and the expert acts closed loop on what they did (see the planners' ``rollout``).
Reset seeds are ``seed``, ``seed + 1``, ... and every episode keeps its own; the noise of an episode is
drawn from a generator seeded with its reset seed, so a dataset is the same for the same arguments and
a noisy episode is the same in every dataset that holds it. Measured success rates and returns:
``benchmarks/dataset_quality.py`` and docs/datasets.md.

Usage::

    ds = c2f_envs.make_dataset("C2F/MW-drawer-open-v3", "noisy", 100)   # c2f/mw-drawer-open/noisy-v0
    model = sb3_c2f.CQN("MlpPolicy", env, demonstrations=f"minari:{ds.dataset_id}")
    python -m c2f_envs.datasets --env C2F/MW-drawer-open-v3 --quality noisy --episodes 100
"""

from __future__ import annotations

import json
import shutil
import warnings
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from c2f_envs.demos import hold_action, record_episode
from c2f_envs.tasks import FINE_REACH_ID
from c2f_episodes import Episode, is_successful

#: The graded qualities of a dataset, best first.
QUALITIES = ("expert", "noisy", "mixed", "replay")
#: The simulator-free toy task also has datasets (cheap tests, quick starts).
TOY_TASK = FINE_REACH_ID
#: Share of expert episodes in a ``mixed`` dataset (the rest are noisy), rounded half up.
MIXED_EXPERT_FRACTION = 0.2
#: Success-rate band that ``noisy`` datasets are tuned into (per task, see :data:`NOISE_SCALE`).
NOISY_BAND = (0.3, 0.6)
#: The documented success-rate band of each quality: ``expert`` keeps successes only, ``mixed`` follows
#: from its share of experts and :data:`NOISY_BAND`, ``replay`` is what the tuned tasks measured.
SUCCESS_BANDS: dict[str, tuple[float, float]] = {
    "expert": (1.0, 1.0),
    "noisy": NOISY_BAND,
    "mixed": (
        MIXED_EXPERT_FRACTION + (1 - MIXED_EXPERT_FRACTION) * NOISY_BAND[0],
        MIXED_EXPERT_FRACTION + (1 - MIXED_EXPERT_FRACTION) * NOISY_BAND[1],
    ),
    "replay": (0.05, 0.4),
}
#: Separate streams of an episode's generator: the noise and pauses, and the random actions of ``replay``.
_NOISE_STREAM, _RANDOM_STREAM = 0, 1


@dataclass(frozen=True)
class NoiseSettings:
    """How the ``noisy`` expert perturbs its actions.

    :param sigma: standard deviation of the Gaussian noise added to every action dimension, in env units
        (a fraction of the half-width of the action space, which is 1 throughout the suite)
    :param pause_prob: probability per step (while not paused) that a pause starts
    :param pause_steps: shortest and longest pause (steps, drawn uniformly): the arm holds still (zero
        deltas) with the expert's gripper command, as :func:`c2f_envs.demos.hold_action` makes it
    """

    sigma: float = 1.0
    pause_prob: float = 0.03
    pause_steps: tuple[int, int] = (3, 10)


#: The ``noisy`` settings of every task, unless :data:`NOISE_SCALE` scales them.
NOISE = NoiseSettings()
#: Per-task factor on ``sigma`` of :class:`NoiseSettings`: no single sigma puts every task into :data:`NOISY_BAND` (at
#: sigma 1 drawer-open still succeeds 70% of the time, pick-place 5%: its grasp does not survive the noise).
#: Tuned on reset seeds 1000-1039 for the default env options (joint-delta control, state observations) and
#: measured on seeds 0-49 by ``benchmarks/dataset_quality.py`` (docs/datasets.md); other tasks use 1, untuned.
NOISE_SCALE: dict[str, float] = {
    "C2F/MW-drawer-open-v3": 1.35,
    "C2F/MW-button-press-v3": 1.25,
    "C2F/MW-door-open-v3": 0.7,
    "C2F/MW-pick-place-v3": 0.3,
    "C2F/RS-Lift-v0": 0.27,
    "C2F/FineReach-v0": 0.6,
}


def noise_settings(env_id: str) -> NoiseSettings:
    """The ``noisy`` settings of ``env_id``: :data:`NOISE` with its sigma scaled by :data:`NOISE_SCALE`."""
    return replace(NOISE, sigma=NOISE.sigma * NOISE_SCALE.get(env_id, 1.0))


class ActionPerturbation:
    """Perturbs one episode's expert actions: pauses, Gaussian noise and (``replay``) uniform random actions.

    :param space: the env's action space (results are clipped to it)
    :param settings: noise and pause settings
    :param episode_seed: the episode's reset seed, which seeds the generators
    :param random_prob: probability per step of a uniform random action instead
    :param gripper: whether the last action dimension is a gripper (kept during pauses)
    """

    def __init__(
        self,
        space: spaces.Box,
        settings: NoiseSettings,
        episode_seed: int,
        random_prob: float = 0.0,
        gripper: bool = True,
    ) -> None:
        self.low, self.high = space.low.astype(np.float64), space.high.astype(np.float64)
        self.settings, self.random_prob, self.gripper = settings, float(random_prob), gripper
        self._noise_rng = np.random.default_rng([episode_seed, _NOISE_STREAM])
        self._random_rng = np.random.default_rng([episode_seed, _RANDOM_STREAM])
        self._pause_left = 0

    def __call__(self, action: np.ndarray) -> np.ndarray:
        s, rng = self.settings, self._noise_rng
        if self._pause_left == 0 and rng.random() < s.pause_prob:
            self._pause_left = int(rng.integers(s.pause_steps[0], s.pause_steps[1] + 1))
        noise = rng.normal(0.0, s.sigma, size=action.shape) * (self.high - self.low) / 2
        if self._pause_left > 0:
            self._pause_left -= 1
            out = hold_action(action, self.gripper).astype(np.float64)
        else:
            out = action + noise
        # Drawn every step, so that the random actions of one episode do not shift its noise.
        if self._random_rng.random() < self.random_prob:
            out = self._random_rng.uniform(self.low, self.high)
        return np.clip(out, self.low, self.high).astype(np.float32)


def check_task(env_id: str) -> None:
    """Raise a ``ValueError`` unless ``env_id`` has a scripted expert (a suite task or the toy task)."""
    from c2f_envs.registration import planner_entry_point

    if planner_entry_point(env_id) is None:
        raise ValueError(
            f"Unknown env id {env_id!r}: datasets exist for the suite's tasks (c2f_envs.list_tasks(), e.g. "
            f"'C2F/MW-drawer-open-v3') and {TOY_TASK!r}"
        )


def check_quality(quality: str) -> None:
    if quality not in QUALITIES:
        raise ValueError(f"Unknown dataset quality {quality!r}; choose one of {', '.join(QUALITIES)}")


def _expert_episodes(env_id: str, n_episodes: int, seed: int, make_kwargs: dict[str, Any]) -> list[Episode]:
    from c2f_envs.demos import generate_demos

    return generate_demos(env_id, n_episodes, seed=seed, **make_kwargs)


def _perturbed_episodes(
    env_id: str, seeds: list[int], random_probs: list[float], make_kwargs: dict[str, Any]
) -> list[Episode]:
    """One episode per reset seed: the expert's closed-loop rollout through an :class:`ActionPerturbation`."""
    from c2f_envs.demos import _planner, _time_limit
    from c2f_envs.registration import suite_of

    env = gym.make(env_id, **make_kwargs)
    base: Any = env.unwrapped
    assert isinstance(env.action_space, spaces.Box)
    planner = _planner(env_id, base, _time_limit(env))
    settings = noise_settings(env_id)
    gripper = suite_of(env_id) != "toy"  # the toy tasks have no gripper dimension
    try:
        episodes = []
        for episode_seed, prob in zip(seeds, random_probs, strict=True):
            perturb = ActionPerturbation(env.action_space, settings, episode_seed, prob, gripper)
            # Planned on a state-only copy, recorded in the requested env (MuJoCo is deterministic).
            episodes.append(record_episode(env, episode_seed, planner.rollout(episode_seed, perturb)))
        return episodes
    finally:
        planner.close()
        env.close()


def dataset_episodes(env_id: str, quality: str, n_episodes: int, seed: int = 0, **make_kwargs: Any) -> list[Episode]:
    """The episodes of a graded dataset (Minari layout, each with its reset ``seed``), without writing it.

    :param env_id: a task with a scripted expert (:func:`c2f_envs.list_tasks` or ``"C2F/FineReach-v0"``)
    :param quality: one of :data:`QUALITIES` (see the module docstring)
    :param n_episodes: number of episodes
    :param seed: first reset seed
    :param make_kwargs: options of the env (``control``, ``obs``, ...; ``frame_stack`` is ignored: episodes
        keep single frames)
    :raises c2f_envs.DemoGenerationError: when the expert succeeds too rarely for ``expert`` or ``mixed``
    """
    check_task(env_id)
    check_quality(quality)
    if isinstance(n_episodes, bool) or not isinstance(n_episodes, int | np.integer) or n_episodes < 1:
        raise ValueError(f"n_episodes must be a positive int, got {n_episodes!r}")
    make_kwargs.pop("frame_stack", None)
    n = int(n_episodes)
    if quality == "expert":
        return _expert_episodes(env_id, n, seed, make_kwargs)
    if quality == "noisy":
        return _perturbed_episodes(env_id, list(range(seed, seed + n)), [0.0] * n, make_kwargs)
    if quality == "replay":
        probs = np.linspace(1.0, 0.0, n).tolist() if n > 1 else [1.0]
        return _perturbed_episodes(env_id, list(range(seed, seed + n)), probs, make_kwargs)
    n_expert = int(MIXED_EXPERT_FRACTION * n + 0.5)
    experts = _expert_episodes(env_id, n_expert, seed, make_kwargs) if n_expert else []
    # The noisy episodes start after the seeds the expert part tried (it skips the seeds it fails on).
    start = max((int(ep["seed"] or 0) for ep in experts), default=seed - 1) + 1
    return experts + _perturbed_episodes(
        env_id, list(range(start, start + n - n_expert)), [0.0] * (n - n_expert), make_kwargs
    )


def default_dataset_id(env_id: str, quality: str, **make_kwargs: Any) -> str:
    """``c2f/<task>/<quality>-v0``, e.g. ``c2f/mw-drawer-open/noisy-v0``; a ``control``, ``obs`` or ``reward``
    other than the default (``joint_delta``, ``state``, ``sparse``) joins the task name:
    ``c2f/mw-drawer-open-ee_delta/noisy-v0``, ``c2f/mw-drawer-open-dense/noisy-v0`` (the env spec stored in
    the dataset holds the options too)."""
    task = env_id.split("/")[-1].rsplit("-v", 1)[0].lower()
    extra = [
        str(make_kwargs[key]).replace("+", "-")
        for key, default in (("control", "joint_delta"), ("obs", "state"), ("reward", "sparse"))
        if make_kwargs.get(key, default) != default
    ]
    return f"c2f/{'-'.join([task, *extra])}/{quality}-v0"


def episode_return(episode: Episode) -> float:
    return float(np.sum(episode["rewards"]))


def episode_success(episode: Episode) -> bool:
    """Whether the episode's success flag is set at any step (:func:`c2f_episodes.is_successful`)."""
    return is_successful(episode)


@dataclass(frozen=True)
class GradedDataset:
    """A dataset made by :func:`make_dataset`: its Minari id and folder, and its episodes (Minari layout).

    :param dataset_id: the Minari id (``demonstrations=f"minari:{dataset_id}"`` loads it)
    :param path: the dataset's folder (``None`` if it was not written)
    :param env_id: the task
    :param quality: one of :data:`QUALITIES`
    :param episodes: the episodes, each with its reset ``seed``
    """

    dataset_id: str
    path: Path | None
    env_id: str
    quality: str
    episodes: list[Episode] = field(repr=False)
    #: ``(ref_min_score, ref_max_score)`` of a locomotion dataset (D4RL's normalised score), else None.
    references: tuple[float, float] | None = None

    @property
    def success_rate(self) -> float:
        return float(np.mean([episode_success(ep) for ep in self.episodes]))

    @property
    def mean_return(self) -> float:
        return float(np.mean([episode_return(ep) for ep in self.episodes]))

    @property
    def normalized_score(self) -> float:
        """Mean D4RL normalised score of the episodes (locomotion datasets only)."""
        if self.references is None:
            raise ValueError(f"{self.dataset_id} has no reference returns (only the locomotion datasets have them)")
        from c2f_envs.datasets.locomotion import normalized_score

        return float(np.mean(normalized_score([episode_return(ep) for ep in self.episodes], *self.references)))


def write_minari(
    dataset_id: str,
    env_id: str,
    episodes: list[Episode],
    make_kwargs: dict[str, Any],
    algorithm_name: str,
    description: str,
    metadata: dict[str, Any] | None = None,
    overwrite: bool = False,
) -> Path:
    """Write ``episodes`` as the local Minari dataset ``dataset_id`` (under ``MINARI_DATASETS_PATH``, by default
    ``~/.minari/datasets``), with each episode's reset seed.

    :param metadata: extra entries of the dataset's metadata (JSON-serialisable)
    :param overwrite: replace an existing dataset of that id (else a ``FileExistsError``)
    :return: the dataset's folder
    """
    try:
        import minari
        from minari.data_collector import EpisodeBuffer
        from minari.storage import get_dataset_path
    except ImportError as exc:  # pragma: no cover - optional extra
        raise ImportError("Writing a Minari dataset needs minari: pip install 'sb3-c2f[datasets]'") from exc
    path = Path(get_dataset_path(dataset_id))
    if path.exists():
        if not overwrite:
            raise FileExistsError(
                f"A Minari dataset {dataset_id!r} exists already at {path}: pass overwrite=True (--overwrite), "
                "another dataset id, or delete it with minari.delete_dataset"
            )
        shutil.rmtree(path)
    buffer = [
        EpisodeBuffer(
            id=i,
            seed=ep.get("seed"),
            observations=ep["observations"],
            actions=ep["actions"],
            rewards=list(ep["rewards"]),
            terminations=list(ep["terminations"]),
            truncations=list(ep["truncations"]),
            infos=ep.get("infos"),
        )
        for i, ep in enumerate(episodes)
    ]
    env = gym.make(env_id, **make_kwargs)
    try:
        with warnings.catch_warnings():
            # Minari asks for an author, a code link and an eval env: a local dataset has none to give.
            warnings.filterwarnings("ignore", message="`(code_permalink|author|author_email|eval_env)` is set to None")
            dataset = minari.create_dataset_from_buffers(
                dataset_id=dataset_id, buffer=buffer, env=env, algorithm_name=algorithm_name, description=description
            )
        if metadata:
            dataset.storage.update_metadata(metadata)
    except BaseException:
        shutil.rmtree(path, ignore_errors=True)  # no half-written dataset left behind
        raise
    finally:
        env.close()
    return path


def _describe(quality: str, env_id: str) -> tuple[str, dict[str, Any]]:
    """The algorithm name of a quality and the settings that made it."""
    noise = asdict(noise_settings(env_id))
    text = (
        f"sigma={noise['sigma']:g}, pauses p={noise['pause_prob']:g} for "
        f"{noise['pause_steps'][0]}-{noise['pause_steps'][1]} steps"
    )
    names = {
        "expert": "scripted expert, successful episodes only",
        "noisy": f"scripted expert with Gaussian action noise and pauses ({text})",
        "mixed": f"{MIXED_EXPERT_FRACTION:.0%} scripted expert, the rest noisy expert ({text})",
        "replay": f"uniform random actions with probability 1 -> 0 over the episodes, else noisy expert ({text})",
    }
    settings: dict[str, Any] = {} if quality == "expert" else {"noise": noise}
    if quality == "mixed":
        settings["expert_fraction"] = MIXED_EXPERT_FRACTION
    return f"c2f_envs.make_dataset {quality}: {names[quality]}", settings


def make_dataset(
    env_id: str,
    quality: str,
    n_episodes: int | None = None,
    seed: int = 0,
    *,
    n_steps: int | None = None,
    reference: str | Path | None = None,
    dataset_id: str | None = None,
    overwrite: bool = False,
    **make_kwargs: Any,
) -> GradedDataset:
    """Make a graded dataset of a task and write it as a local Minari dataset.

    :param env_id: a task with a scripted expert (:func:`c2f_envs.list_tasks` or ``"C2F/FineReach-v0"``), or a
        locomotion task (``"Hopper-v5"``, ``"HalfCheetah-v5"``, ``"Walker2d-v5"``: D4RL's recipe, see
        :mod:`c2f_envs.datasets.locomotion`)
    :param quality: ``"expert"``, ``"noisy"``, ``"mixed"`` or ``"replay"`` (see the module docstring); for the
        locomotion tasks ``"random"``, ``"medium"``, ``"medium-replay"``, ``"expert"`` or ``"medium-expert"``
    :param n_episodes: number of episodes (scripted tasks)
    :param seed: first reset seed; the same arguments give the same dataset
    :param n_steps: number of transitions (locomotion tasks, as D4RL counts them; ``medium-replay`` holds the
        transitions of the SAC run up to its medium checkpoint instead)
    :param reference: the folder of the task's SAC run (:func:`~c2f_envs.datasets.locomotion.train_reference`;
        default ``runs/locomotion/<env_id>``)
    :param dataset_id: the Minari id (default: :func:`default_dataset_id`, e.g. ``c2f/mw-drawer-open/noisy-v0``)
    :param overwrite: replace an existing dataset of that id
    :param make_kwargs: options of the env (``control``, ``obs``, ``cameras``, ``image_size``)
    :return: the id, folder and episodes; ``demonstrations=f"minari:{ds.dataset_id}"`` loads it
    """
    from c2f_envs.datasets import locomotion

    if env_id in locomotion.LOCOMOTION_TASKS:
        return _make_locomotion_dataset(env_id, quality, n_episodes, n_steps, seed, reference, dataset_id, overwrite)
    if n_episodes is None or n_steps is not None or reference is not None:
        raise ValueError(f"{env_id}: give n_episodes (n_steps and reference are for the locomotion tasks)")
    episodes = dataset_episodes(env_id, quality, n_episodes, seed, **make_kwargs)
    make_kwargs.pop("frame_stack", None)
    dataset_id = dataset_id or default_dataset_id(env_id, quality, **make_kwargs)
    algorithm, settings = _describe(quality, env_id)
    seeds = [ep.get("seed") for ep in episodes]
    info = {"quality": quality, "seed": seed, "n_episodes": n_episodes, "make_kwargs": make_kwargs, **settings}
    description = f"{len(episodes)} episodes of {env_id} ({quality}); reset seeds {seeds}; settings {info}"
    path = write_minari(
        dataset_id,
        env_id,
        episodes,
        make_kwargs,
        algorithm,
        description,
        metadata={"c2f_dataset": json.dumps(info, default=str)},
        overwrite=overwrite,
    )
    return GradedDataset(dataset_id, path, env_id, quality, episodes)


def _make_locomotion_dataset(
    env_id: str,
    quality: str,
    n_episodes: int | None,
    n_steps: int | None,
    seed: int,
    reference: str | Path | None,
    dataset_id: str | None,
    overwrite: bool,
) -> GradedDataset:
    from c2f_envs.datasets import locomotion

    if n_episodes is not None:
        raise ValueError(f"{env_id}: locomotion datasets count transitions, as D4RL's do: give n_steps, not n_episodes")
    if n_steps is None and quality != "medium-replay":
        raise ValueError(f"{env_id} {quality}: give n_steps (D4RL's datasets hold 1,000,000)")
    run = locomotion.ReferenceRun.read(reference or locomotion.DEFAULT_REFERENCE_ROOT / env_id)
    episodes = locomotion.locomotion_episodes(env_id, quality, n_steps or 0, seed, reference=run)
    dataset_id = dataset_id or default_dataset_id(env_id, quality)
    references = (run.random_return, run.expert_return)
    info = {
        "quality": quality,
        "seed": seed,
        "n_steps": sum(len(ep["actions"]) for ep in episodes),
        "sac_run": str(run.folder),
        "sac_steps": run.steps,
        "medium_step": run.medium_step,
        "expert_step": run.expert_step,
    }
    description = (
        f"{len(episodes)} episodes of {env_id} ({quality}, D4RL's recipe from a SAC run); settings {info}; "
        f"normalised score references: random {references[0]:.1f}, expert {references[1]:.1f}"
    )
    metadata = {"c2f_dataset": json.dumps(info), "ref_min_score": references[0], "ref_max_score": references[1]}
    algorithm = f"c2f_envs.make_dataset {quality}: D4RL's recipe, SB3 SAC"
    path = write_minari(dataset_id, env_id, episodes, {}, algorithm, description, metadata, overwrite)
    return GradedDataset(dataset_id, path, env_id, quality, episodes, references)


__all__ = [
    "MIXED_EXPERT_FRACTION",
    "NOISE",
    "NOISE_SCALE",
    "NOISY_BAND",
    "QUALITIES",
    "SUCCESS_BANDS",
    "ActionPerturbation",
    "GradedDataset",
    "NoiseSettings",
    "dataset_episodes",
    "default_dataset_id",
    "episode_return",
    "episode_success",
    "make_dataset",
    "noise_settings",
    "write_minari",
]
