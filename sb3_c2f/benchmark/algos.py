"""The algorithms of the benchmark: their classes, their zoo configs, and how each one gets the demos.

Every algorithm sees the same scripted episodes:

- ``cqn`` and ``arsq`` take them as ``demonstrations=`` (their own demo-augmented buffer, BC loss);
  ``bc`` (:class:`sb3_c2f.baselines.BC`) and ``cbc`` (:class:`sb3_c2f.baselines.CBC`, CQN's BC loss
  alone) too, and learn from them offline only (``offline_updates``).
- ``sac``, ``td3`` (stable-baselines3), ``tqc`` and ``crossq`` (sb3-contrib) get
  :class:`~sb3_c2f.common.buffers.DemoReplayBuffer` (``DemoDictReplayBuffer`` for Dict observations)
  as their ``replay_buffer_class``, unmodified; its demo store is filled with the episodes before
  training (observations through :func:`~sb3_c2f.common.demos.match_observations`, actions scaled to
  ``[-1, 1]`` with ``policy.scale_action``). A batch of the algorithm's ``batch_size`` rows holds
  ``round(batch_size * demo_fraction)`` demo rows (the buffer's default 0.5: the 50/50 batches of
  RLPD) and online rows for the rest. The baselines' losses are unchanged: they read ``rewards``,
  ``dones`` and ``discounts`` (n-step returns when ``n_steps > 1``) and ignore ``is_demo``; ``td3bc`` and ``drqv2plus``
  (:class:`sb3_c2f.baselines.TD3BC`, :class:`sb3_c2f.baselines.DrQV2Plus`) read it for their BC terms.

Hyperparameters come from ``zoo_configs/<algo>.yml`` (rl-zoo3 format). Keys that are not
arguments of the algorithm:

- zoo keys ``n_timesteps`` (ignored: the benchmark's ``--steps`` is the budget for all), ``policy``,
  ``n_envs``, ``env_kwargs``, ``policy_kwargs`` (a string evaluated with ``th`` and ``nn`` in scope),
  ``noise_type``/``noise_std`` (TD3), schedules such as ``lin_3e-4``;
- ``demo_action_scaling: true``: wrap the env with ``DemoActionScaling.from_demos(env, demos,
  keep_dims=(-1,))`` and pass the demos in its units (CQN paper, appendix B);
- for the baselines, ``demo_fraction``, ``demo_buffer_size``, ``n_steps`` and ``relabel_successes``
  go to the demo buffer (its defaults where a config leaves them out).
"""

from __future__ import annotations

import importlib
import re
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import gymnasium as gym
import numpy as np
import torch as th
import yaml
from gymnasium import spaces
from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.utils import LinearSchedule, configure_logger
from stable_baselines3.common.vec_env import VecEnv

from sb3_c2f.common.buffers import DemoDictReplayBuffer, DemoReplayBuffer, env_frame_stack
from sb3_c2f.common.demos import Episode, check_actions, episode_length, match_observations
from sb3_c2f.common.wrappers import DemoActionScaling
from sb3_c2f.zoo import config_dir, read_entry


@dataclass(frozen=True)
class AlgoInfo:
    """Where an algorithm lives and how it takes demonstrations.

    :param module: module that defines the class
    :param cls: class name
    :param takes_demos: ``True`` for the coarse-to-fine algorithms (``demonstrations=``);
        ``False`` for SB3-style baselines, which get a demo replay buffer
    :param extra: what to install when the module is missing
    """

    module: str
    cls: str
    takes_demos: bool
    extra: str

    def load(self) -> Any:
        """The algorithm class (typed ``Any``: each has its own constructor arguments)."""
        try:
            module = importlib.import_module(self.module)
        except ImportError as exc:
            raise ImportError(f"{self.cls} needs {self.extra.split()[-1]}: {self.extra}") from exc
        return getattr(module, self.cls)


#: The algorithms of the runner's ``--algos``, by name.
ALGOS: dict[str, AlgoInfo] = {
    "cqn": AlgoInfo("sb3_c2f", "CQN", True, "pip install sb3-c2f"),
    "arsq": AlgoInfo("sb3_c2f", "ARSQ", True, "pip install sb3-c2f"),
    "bc": AlgoInfo("sb3_c2f.baselines", "BC", True, "pip install sb3-c2f"),
    "cbc": AlgoInfo("sb3_c2f.baselines", "CBC", True, "pip install sb3-c2f"),
    "sac": AlgoInfo("stable_baselines3", "SAC", False, "pip install stable-baselines3==2.9.2"),
    "td3": AlgoInfo("stable_baselines3", "TD3", False, "pip install stable-baselines3==2.9.2"),
    "td3bc": AlgoInfo("sb3_c2f.baselines", "TD3BC", False, "pip install sb3-c2f"),
    "drqv2plus": AlgoInfo("sb3_c2f.baselines", "DrQV2Plus", False, "pip install sb3-c2f"),
    "rlpd": AlgoInfo("sb3_c2f.baselines", "RLPD", False, "pip install sb3-c2f"),
    "tqc": AlgoInfo("sb3_contrib", "TQC", False, "pip install sb3-contrib==2.9.2"),
    "crossq": AlgoInfo("sb3_contrib", "CrossQ", False, "pip install sb3-contrib==2.9.2"),
}

#: rl-zoo3 keys that are not algorithm arguments; the supported ones are handled here.
_ZOO_KEYS = {"n_timesteps", "policy", "n_envs", "env_kwargs", "noise_type", "noise_std", "demo_action_scaling"}
_UNSUPPORTED_ZOO_KEYS = {"normalize", "frame_stack", "env_wrapper", "vec_env_wrapper", "callback", "monitor_kwargs"}
#: Demo-buffer settings that the baselines' configs may set (CQN/ARSQ take them as arguments).
_BUFFER_KEYS = ("demo_fraction", "demo_buffer_size", "n_steps", "relabel_successes")


def check_algos(names: Sequence[str]) -> None:
    """Raise a ``ValueError`` naming unknown algorithms, an ``ImportError`` naming a missing package."""
    unknown = [n for n in names if n not in ALGOS]
    if unknown:
        raise ValueError(f"Unknown algorithm(s) {unknown}; choose from {', '.join(ALGOS)}")
    for name in names:
        ALGOS[name].load()


def load_hyperparams(algo: str, env_id: str, conf_dir: str | Path | None = None) -> dict[str, Any]:
    """The entry of ``env_id`` in ``<conf_dir>/<algo>.yml`` (``default`` when it has none, as rl-zoo3 does)."""
    path = Path(conf_dir or config_dir()) / f"{algo}.yml"
    if not path.exists():
        raise FileNotFoundError(f"No hyperparameter file {path}: write one in rl-zoo3's format (see zoo_configs/)")
    found = read_entry(path, env_id)
    if found is None:
        raise KeyError(f"{path} has no entry for {env_id} and no 'default' entry; add one")
    entry, from_default = found
    if from_default:
        warnings.warn(f"{path} has no entry for {env_id}: using its 'default' entry")
    return entry


def write_configs(
    conf_dir: str | Path,
    algos: Sequence[str],
    tasks: Sequence[str],
    overrides: dict[str, Any],
    source_dir: str | Path | None = None,
) -> Path:
    """Write ``<conf_dir>/<algo>.yml`` for ``--conf-dir``: each task's entry of the configs in ``source_dir``
    (default: the packaged ones) with ``overrides`` on top, e.g. small networks for a quick run.

    :return: ``conf_dir``
    """
    conf_dir = Path(conf_dir)
    conf_dir.mkdir(parents=True, exist_ok=True)
    for algo in algos:
        entries = {task: {**load_hyperparams(algo, task, source_dir), **overrides} for task in tasks}
        (conf_dir / f"{algo}.yml").write_text(yaml.safe_dump(entries, sort_keys=False))
    return conf_dir


def _eval_policy_kwargs(text: str) -> dict[str, Any]:
    # The same namespace the zoo evaluates these strings in (torch as th, torch.nn as nn).
    value = eval(text, {"th": th, "nn": th.nn})
    if not isinstance(value, dict):
        raise ValueError(f"policy_kwargs must evaluate to a dict, got {value!r}")
    return value


def _schedule(value: Any) -> Any:
    """rl-zoo3's ``lin_<value>`` schedules (linear decay to 0 over the run); numbers pass through."""
    if isinstance(value, str):
        kind, _, initial = value.partition("_")
        if kind != "lin":
            raise ValueError(f"Unknown schedule {value!r}; rl-zoo3 schedules look like 'lin_3e-4'")
        return LinearSchedule(float(initial), 0.0, 1.0)
    return value


@dataclass
class BuiltRun:
    """A model ready to learn, with what the runner needs to evaluate it and to record its config.

    :param model: the algorithm instance
    :param make_eval_env: builds the evaluation env (same wrappers as training, no Monitor)
    :param hyperparams: the config entry as used (for ``config.yml``)
    :param n_demo_episodes: demo episodes given to the model
    """

    model: OffPolicyAlgorithm
    make_eval_env: Callable[[], gym.Env]
    hyperparams: dict[str, Any]
    n_demo_episodes: int


class EnvFactory:
    """Makes the task's env with the config's ``env_kwargs`` and, if asked, data-driven action scaling.

    :param env_id: registered id
    :param env_kwargs: keyword arguments of ``gym.make``
    :param scaling: ``(low, high)`` bounds of :class:`DemoActionScaling`, or ``None``
    """

    def __init__(self, env_id: str, env_kwargs: dict[str, Any], scaling: tuple[np.ndarray, np.ndarray] | None):
        self.env_id, self.env_kwargs, self.scaling = env_id, env_kwargs, scaling

    def __call__(self) -> gym.Env:
        env = gym.make(self.env_id, **self.env_kwargs)
        if self.scaling is not None:
            env = DemoActionScaling(env, *self.scaling)
        return env


def pixel_entry(algo: str, device: str = "auto", conf_dir: str | Path | None = None) -> dict[str, Any]:
    """The settings of ``algo`` for pixel observations: the ``pixels`` entry of ``<conf_dir>/<algo>.yml`` (sized
    for a CPU), or its ``pixels-gpu`` entry (the paper's sizes) when ``device`` is a CUDA device. They go on top
    of the task's entry.

    :raises ValueError: when the file has no such entry (the algorithm has not been set up for pixels)
    """
    gpu = device.startswith("cuda") or (device == "auto" and th.cuda.is_available())
    key = "pixels-gpu" if gpu else "pixels"
    path = Path(conf_dir or config_dir()) / f"{algo}.yml"
    entries = yaml.safe_load(path.read_text()) if path.exists() else {}
    if not isinstance(entries, dict) or key not in entries:
        raise ValueError(
            f"{path} has no {key!r} entry: {algo} is not set up for pixel observations (CQN, ARSQ, DrQ-v2+, BC "
            "and SAC are; run the others from state, or add the entry)"
        )
    return dict(entries[key])


def prepare(
    algo: str,
    env_id: str,
    demos: list[Episode],
    conf_dir: str | Path | None = None,
    env_overrides: dict[str, Any] | None = None,
    device: str = "auto",
) -> tuple[dict[str, Any], EnvFactory, list[Episode]]:
    """Read the config entry and derive the env factory and the demos in the env's action units.

    :param env_overrides: options of ``gym.make`` set for the whole grid (the observation mode: ``obs``,
        ``cameras``, ``image_size``, ``frame_stack``); a pixel mode adds :func:`pixel_entry` to the config entry
        and the ``MultiInputPolicy`` (the pixel modes' observations are Dicts, one image per camera)
    :return: ``(hyperparams, env_factory, demos)``; ``hyperparams`` is the config entry as the run uses it
    """
    hyperparams = load_hyperparams(algo, env_id, conf_dir)
    bad = sorted(set(hyperparams) & _UNSUPPORTED_ZOO_KEYS)
    if bad:
        raise ValueError(
            f"zoo_configs/{algo}.yml entry {env_id}: the benchmark runner does not support {bad}; remove them "
            "(the runner builds the env itself: a Monitor, the task's time limit, optional demo action scaling)"
        )
    env_kwargs = dict(hyperparams.get("env_kwargs") or {})
    overrides = env_overrides or {}
    if overrides.get("obs", "state") != "state":
        pixels = pixel_entry(algo, device, conf_dir)
        env_kwargs.update(pixels.pop("env_kwargs", None) or {})
        hyperparams = {**hyperparams, **pixels, "policy": "MultiInputPolicy"}
    if overrides:  # the grid's options have the last word; the config's entry is written with them
        env_kwargs.update(overrides)
        hyperparams = {**hyperparams, "env_kwargs": env_kwargs}
    scaling = None
    if hyperparams.get("demo_action_scaling", False):
        wrapped = DemoActionScaling.from_demos(gym.make(env_id, **env_kwargs), demos, keep_dims=(-1,))
        scaling = (wrapped.low, wrapped.high)
        demos = wrapped.scale_episodes(demos)
        wrapped.close()
    return hyperparams, EnvFactory(env_id, env_kwargs, scaling), demos


def model_kwargs(
    algo: str, hyperparams: dict[str, Any], action_space: spaces.Box, observation_space: spaces.Space
) -> dict[str, Any]:
    """Constructor arguments of ``algo`` from a config entry: zoo keys translated (``policy_kwargs``
    strings, schedules, action noise) and, for the baselines, the demo buffer set up. Which keys the
    class takes is its constructor's to say (:func:`construct`), as in rl-zoo3.
    """
    kwargs = {k: v for k, v in hyperparams.items() if k not in _ZOO_KEYS}
    if isinstance(kwargs.get("policy_kwargs"), str):
        kwargs["policy_kwargs"] = _eval_policy_kwargs(kwargs["policy_kwargs"])
    if "learning_rate" in kwargs:
        kwargs["learning_rate"] = _schedule(kwargs["learning_rate"])
    if isinstance(kwargs.get("train_freq"), list):
        kwargs["train_freq"] = tuple(kwargs["train_freq"])
    noise_type = hyperparams.get("noise_type")
    if noise_type is not None:
        dim = int(np.prod(action_space.shape))
        sigma = float(hyperparams.get("noise_std", 0.1)) * np.ones(dim)
        noise_cls = {"normal": NormalActionNoise, "ornstein-uhlenbeck": OrnsteinUhlenbeckActionNoise}.get(noise_type)
        if noise_cls is None:
            raise ValueError(f"Unknown noise_type {noise_type!r}; use 'normal' or 'ornstein-uhlenbeck'")
        kwargs["action_noise"] = noise_cls(mean=np.zeros(dim), sigma=sigma)
    if not ALGOS[algo].takes_demos:
        buffer_kwargs = {k: kwargs.pop(k) for k in _BUFFER_KEYS if k in kwargs}
        kwargs["replay_buffer_class"] = (
            DemoDictReplayBuffer if isinstance(observation_space, spaces.Dict) else DemoReplayBuffer
        )
        kwargs["replay_buffer_kwargs"] = {**buffer_kwargs, **(kwargs.get("replay_buffer_kwargs") or {})}
    return kwargs


_UNEXPECTED = re.compile(r"unexpected keyword argument '(\w+)'")


def construct(algo: str, policy: Any, env: Any, kwargs: dict[str, Any], budget: int, setup: bool = True) -> Any:
    """``algo``'s model from :func:`model_kwargs`' arguments, its networks and buffer built when ``setup``.

    The class's own constructor checks the keys (an unknown one is named, with the config it came from).
    The model is first made without its networks (``_init_setup_model=False``, as SB3's ``load`` does), so
    that the buffer is sized and discounted from the model's own settings, whichever class declares them:

    - ``buffer_size`` at most ``budget + 1`` rows: FIFO never overwrites within the run, and no memory
      is reserved beyond it;
    - a baseline's demo buffer discounts its n-step returns with the model's ``gamma``.

    :param budget: env steps of the run plus the demo rows
    """
    info = ALGOS[algo]
    cls = info.load()
    try:
        model = cls(policy, env, _init_setup_model=False, **kwargs)
    except TypeError as err:
        found = _UNEXPECTED.search(str(err))
        if found is None:
            raise
        hint = ""
        if found[1] == "demo_batch_size" and not info.takes_demos:
            hint = "; the baselines' batches hold round(batch_size * demo_fraction) demo rows: set demo_fraction"
        raise ValueError(
            f"zoo_configs/{algo}.yml: {found[1]!r} is not an argument of {cls.__name__} (nor a zoo key){hint}"
        ) from None
    model.buffer_size = min(int(model.buffer_size), budget + 1)
    if not info.takes_demos:
        model.replay_buffer_kwargs.setdefault("gamma", model.gamma)
    if setup:
        model._setup_model()
    return model


def demo_rows(demos: Sequence[Episode]) -> int:
    return int(sum(episode_length(ep) for ep in demos))


def fill_demo_store(model: OffPolicyAlgorithm, demos: Sequence[Episode], bc_data: str = "successes") -> int:
    """Put ``demos`` (env action units) into a baseline's :class:`DemoReplayBuffer`, as CQN does for itself
    (``bc_data``: which episodes are BC data, see :meth:`DemoReplayBuffer.add_episodes`).

    :return: the number of episodes in the demo store
    """
    buffer = model.replay_buffer
    if not isinstance(buffer, DemoReplayBuffer):
        raise TypeError(f"{type(model).__name__} has a {type(buffer).__name__}, not a DemoReplayBuffer")
    assert isinstance(model.action_space, spaces.Box)
    prepared: list[Episode] = []
    for i, ep in enumerate(demos):
        actions = check_actions(ep["actions"], model.action_space, i)
        prepared.append(
            cast(
                Episode,
                {
                    **ep,
                    "observations": match_observations(
                        ep["observations"], model.observation_space, i, buffer.frame_stack
                    ),
                    "actions": model.policy.scale_action(actions),
                },
            )
        )
    return buffer.add_episodes(prepared, as_demos=bc_data)


def frame_stack_of(env: Any) -> int:
    """The frames a VecEnv's or a gym env's observations stack (``c2f_envs`` envs made with ``frame_stack=K``)."""
    if isinstance(env, VecEnv):
        return env_frame_stack(env)
    try:
        return int(env.get_wrapper_attr("frame_stack"))
    except AttributeError:
        return 1


def build_model(
    algo: str,
    env: Any,
    hyperparams: dict[str, Any],
    demos: list[Episode],
    seed: int,
    budget: int,
    device: str = "auto",
    bc_data: str | None = None,
) -> OffPolicyAlgorithm:
    """A fresh model of ``algo`` on ``env`` with ``demos`` in its demo store (env action units).

    :param bc_data: which episodes are BC data for every algorithm (``"successes"`` or ``"all"``); ``None``:
        each algorithm's default (successes for the RL methods, every episode for ``bc``)
    """
    info = ALGOS[algo]
    kwargs = model_kwargs(algo, hyperparams, env.action_space, env.observation_space)
    kwargs.update(seed=seed, device=device, verbose=0)
    policy = hyperparams.get("policy", "MlpPolicy")
    budget += demo_rows(demos)
    if info.takes_demos:
        if bc_data is not None:
            kwargs["bc_data"] = bc_data
        model = construct(algo, policy, env, {**kwargs, "demonstrations": demos}, budget)
    else:
        # An env that stacks frames: the buffer keeps one frame a row and rebuilds the stacks (as CQN's does).
        kwargs["replay_buffer_kwargs"] = {"frame_stack": frame_stack_of(env), **kwargs["replay_buffer_kwargs"]}
        model = construct(algo, policy, env, kwargs, budget)
        n = fill_demo_store(model, demos, bc_data or "successes")
        if n != len(demos) and bc_data != "all":
            warnings.warn(f"Only {n} of {len(demos)} demos are successful episodes; the others are online data only")
    return model


def offline_updates(model: Any, requested: int) -> int:
    """Updates of the offline phase: ``--pretrain`` when given, else what an offline-only algorithm
    (one with an ``offline_updates`` attribute, e.g. BC) declares, else none."""
    return requested or int(getattr(model, "offline_updates", 0))


def pretrain(model: OffPolicyAlgorithm, n_updates: int) -> None:
    """``n_updates`` updates on what the replay buffer holds, before any interaction (the offline phase).

    CQN and ARSQ run their own ``pretrain`` (demo store and online store, BC on demo rows). The SB3
    baselines run their ``train()`` on the same data: the 50/50 batches of their demo buffer (successful
    episodes in the demo half, every episode in the online store), with the logger that ``learn()`` would
    set up (``train()`` records to it).
    """
    if n_updates < 1:
        raise ValueError(f"pretrain needs a positive number of updates, got {n_updates}")
    own = getattr(model, "pretrain", None)
    if own is not None:
        own(n_updates)
        return
    if model.replay_buffer is None or model.replay_buffer.size() == 0:
        raise RuntimeError(f"{type(model).__name__} has no data to pretrain on: fill its demo store first")
    if getattr(model, "_logger", None) is None:
        model._logger = configure_logger(model.verbose, model.tensorboard_log, "pretrain", True)
    model.train(gradient_steps=n_updates, batch_size=model.batch_size)


def load_model(algo: str, path: str | Path, env: Any, device: str = "auto") -> OffPolicyAlgorithm:
    """Load a checkpointed model of ``algo`` onto ``env``."""
    model: OffPolicyAlgorithm = ALGOS[algo].load().load(path, env=env, device=device)
    return model
