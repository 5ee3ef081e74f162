"""Base class of the coarse-to-fine algorithms: the training template, demonstrations, pretraining, analysis.

CQN and ARSQ differ only in their networks and losses; everything around them
(demo loading and validation, the demo-augmented buffer, warm-up quantisation,
``pretrain``, ``q_value``, the non-finite loss check, the count of simulator faults) lives here.
Saving and loading (atomic files, version and env stamps) are :class:`sb3_c2f.common.persistence.SafeSaving`'s,
the class this one extends.
"""

from __future__ import annotations

import warnings
from abc import abstractmethod
from typing import Any, ClassVar, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.base_class import maybe_make_env
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.callbacks import BaseCallback, ConvertCallback
from stable_baselines3.common.noise import ActionNoise
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule
from stable_baselines3.common.utils import configure_logger
from tqdm.auto import tqdm

from sb3_c2f.common.buffers import (
    DEMO_MODES,
    DemoDictReplayBuffer,
    DemoReplayBuffer,
    DemoReplayBufferSamples,
    demo_mode,
    env_frame_stack,
)
from sb3_c2f.common.demos import (
    DemoSource,
    Episode,
    check_actions,
    match_observations,
    resolve_demonstrations,
    validate_episode,
)
from sb3_c2f.common.loss_guard import LossGuard
from sb3_c2f.common.networks import augment_observations
from sb3_c2f.common.persistence import SafeSaving, env_id_of, is_loading
from sb3_c2f.common.policies import C2FPolicy, check_policy_space
from sb3_c2f.common.precision import check_mixed_precision, use_bf16
from sb3_c2f.common.sim_faults import SimFaultCounter
from sb3_c2f.common.utils import (
    CHECK_FINITE_MODES,
    check_choice,
    describe_non_finite,
    import_env_suite,
)

SelfC2F = TypeVar("SelfC2F", bound="C2FOffPolicyAlgorithm")


def check_action_space(space: spaces.Space) -> None:
    """Coarse-to-fine discretisation needs a Box with finite bounds."""
    if not isinstance(space, spaces.Box):
        raise ValueError(
            f"Coarse-to-fine algorithms need a continuous Box action space, got {space}. "
            "For discrete actions use SB3's DQN or QR-DQN."
        )
    if not (np.all(np.isfinite(space.low)) and np.all(np.isfinite(space.high))):
        raise ValueError(
            f"The action space {space} has infinite bounds; coarse-to-fine discretisation needs finite bounds. "
            "Wrap the env with gymnasium.wrappers.ClipAction or RescaleAction."
        )


#: Loss normalisations (issue "faithful by default", item 5): ``"authors"`` as in the authors' code,
#: ``"mean"`` this project's first version (each loss a plain mean over its terms; see each algorithm).
LOSS_NORMALIZATIONS = ("authors", "mean")


class C2FOffPolicyAlgorithm(SafeSaving):
    """Off-policy algorithm with coarse-to-fine actions and a demo-augmented replay buffer.

    The arguments shared by CQN and ARSQ are declared here once, with their one default. A setting whose
    default differs between the algorithms (``learning_rate``, ``n_steps``, ``bc_margin``, ``bc_loss``) is a
    required keyword here and has its default where the algorithm declares it; the same holds for the
    policies (:class:`~sb3_c2f.common.policies.C2FPolicy` takes every setting its subclasses forward as a
    required keyword, and the algorithms' defaults are the only ones of the settings they forward).
    ``tests/test_algorithms.py`` checks that no setting has two defaults.

    :param policy: ``"MlpPolicy"``, ``"CnnPolicy"``, ``"MultiInputPolicy"`` or a policy class
    :param env: env or env id
    :param learning_rate: learning rate (constant or schedule)
    :param levels: coarse-to-fine levels ``L`` (3 in both papers' RLBench settings)
    :param bins: bins per level ``B`` (5 in both)
    :param act_with: ``"target"`` (both papers' RLBench settings) or ``"online"`` networks for acting
    :param buffer_size: online store rows
    :param learning_starts: env steps of uniform (quantised) random actions before learning
    :param batch_size: online rows per batch
    :param tau: Polyak coefficient of the target networks, applied every update
    :param gamma: discount
    :param train_freq: update every ``train_freq`` steps (or ``(n, "episode")``)
    :param gradient_steps: updates per rollout (-1: one per collected transition)
    :param weight_decay: optimizer weight decay (AdamW in both papers' manipulation settings)
    :param demonstrations: episodes (Minari layout), a path written by
        :func:`sb3_c2f.common.demos.save_episodes`, or ``"minari:<id>"``; they go into the
        demo store (and the online store) when the model is set up
    :param demo_batch_size: demo rows per batch, on top of ``batch_size`` online rows
    :param demo_buffer_size: capacity of the demo store (default: ``buffer_size``)
    :param bc_data: which episodes of ``demonstrations`` are BC data (demo store, BC loss):
        ``"successes"`` (default) or ``"all"`` (the authors' D4RL code: the whole dataset); see
        :meth:`add_demonstrations`
    :param n_steps: n-step return length (1 in both authors' released configs)
    :param relabel_successes: copy successful online episodes into the demo store
    :param sampling: ``"episode"`` (authors': an episode uniformly, then a step in it) or
        ``"transition"`` (uniform over stored transitions)
    :param rl_coef: weight of the RL loss
    :param bc_coef: weight of the BC loss on demo rows
    :param bc_margin: margin of the BC loss (each algorithm documents its sign convention)
    :param bc_loss: kind of BC loss (each algorithm lists its choices)
    :param loss_normalization: ``"authors"`` or ``"mean"`` (each algorithm documents both)
    :param augment_images: random shift of image observations in ``train()``
    :param max_grad_norm: gradient clipping (None: off, as in the papers)
    :param mixed_precision: run the update's matrix products under bf16 autocast (see :meth:`_autocast`):
        ``"auto"`` only where bf16 is native (a CUDA GPU with bf16, a CPU with AMX or AVX-512 BF16),
        ``True`` everywhere (with a warning where bf16 is emulated: many times slower), ``False`` never
    :param check_finite: NaN and inf in observations reaching ``predict`` and in what the replay buffer
        receives: ``"raise"`` (default) a ``ValueError`` naming where; ``"warn"`` warn once and let them
        through, as SB3's ``VecCheckNan`` does (a non-finite loss then stops training, whatever this says)
    :param replay_buffer_class: replay buffer class (default: the demo-augmented buffer)
    :param replay_buffer_kwargs: its keyword arguments
    :param policy_kwargs: policy keyword arguments
    :param stats_window_size: episodes in the rollout statistics
    :param tensorboard_log: tensorboard log folder
    :param verbose: verbosity
    :param seed: random seed
    :param device: torch device
    :param _init_setup_model: build the networks at construction
    """

    #: The algorithm's choices of ``bc_loss``.
    bc_losses: ClassVar[tuple[str, ...]] = ()
    policy: C2FPolicy
    replay_buffer: DemoReplayBuffer

    def __init__(
        self,
        policy: str | type[C2FPolicy],
        env: GymEnv | str | None,
        learning_rate: float | Schedule,
        *,
        n_steps: int,
        bc_margin: float,
        bc_loss: str,
        levels: int = 3,
        bins: int = 5,
        act_with: str = "target",
        buffer_size: int = 1_000_000,
        learning_starts: int = 100,
        batch_size: int = 256,
        tau: float = 0.02,
        gamma: float = 0.99,
        train_freq: int | tuple[int, str] = 1,
        gradient_steps: int = 1,
        weight_decay: float = 0.1,
        demonstrations: DemoSource | None = None,
        demo_batch_size: int = 256,
        demo_buffer_size: int | None = None,
        bc_data: str = "successes",
        relabel_successes: bool = True,
        sampling: str = "episode",
        rl_coef: float = 0.1,
        bc_coef: float = 1.0,
        loss_normalization: str = "authors",
        augment_images: bool = True,
        max_grad_norm: float | None = None,
        mixed_precision: bool | str = False,
        check_finite: str = "raise",
        replay_buffer_class: type[ReplayBuffer] | None = None,
        replay_buffer_kwargs: dict[str, Any] | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ) -> None:
        check_choice("bc_loss", bc_loss, self.bc_losses)
        check_choice("bc_data", bc_data, DEMO_MODES)
        check_choice("loss_normalization", loss_normalization, LOSS_NORMALIZATIONS)
        check_choice("check_finite", check_finite, CHECK_FINITE_MODES)
        if env is not None:
            # Check before SB3's assertion so that the user gets an actionable message.
            import_env_suite(env)
            env = maybe_make_env(env, verbose)
            check_action_space(env.action_space)  # type: ignore[union-attr]
        # The coarse-to-fine settings belong to the policy; the caller's policy_kwargs have the last word.
        policy_kwargs = {"levels": levels, "bins": bins, "act_with": act_with, **(policy_kwargs or {})}
        policy_kwargs["optimizer_kwargs"] = {"weight_decay": weight_decay, **policy_kwargs.get("optimizer_kwargs", {})}
        super().__init__(
            policy,
            env,  # type: ignore[arg-type]
            learning_rate,
            buffer_size=buffer_size,
            learning_starts=learning_starts,
            batch_size=batch_size,
            tau=tau,
            gamma=gamma,
            train_freq=train_freq,
            gradient_steps=gradient_steps,
            action_noise=None,
            replay_buffer_class=replay_buffer_class,
            replay_buffer_kwargs=replay_buffer_kwargs,
            optimize_memory_usage=False,
            policy_kwargs=policy_kwargs,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            verbose=verbose,
            device=device,
            seed=seed,
            support_multi_env=True,
            sde_support=False,
            supported_action_spaces=(spaces.Box,),
        )
        # SB3 would build its own NStepReplayBuffer from n_steps; our buffer takes it instead.
        self.n_steps = n_steps
        self.demonstrations = demonstrations
        self.demo_batch_size = demo_batch_size
        self.demo_buffer_size = demo_buffer_size
        self.relabel_successes = relabel_successes
        self.bc_data = bc_data
        self.sampling = sampling
        self.rl_coef = rl_coef
        self.bc_coef = bc_coef
        self.bc_margin = bc_margin
        self.bc_loss = bc_loss
        self.loss_normalization = loss_normalization
        self.augment_images = augment_images
        self.max_grad_norm = max_grad_norm
        self.mixed_precision = check_mixed_precision(mixed_precision)
        self.check_finite = check_finite
        self._policy_alias = policy if isinstance(policy, str) else None
        #: The task the model learns (its Gymnasium id), stamped into saved models and replay buffers.
        self.env_id = env_id_of(self.env)
        #: Simulator faults (``info["sim_error"]``, see :mod:`c2f_envs`) met while collecting, all runs together.
        self.n_sim_errors = 0
        #: The file this model was last saved to or loaded from (named by
        #: :class:`~sb3_c2f.common.loss_guard.NonFiniteLossError`).
        self.last_checkpoint: str | None = None
        if _init_setup_model:
            self._setup_model()

    # --- set-up -------------------------------------------------------------------------------
    def _setup_model(self) -> None:
        check_action_space(self.action_space)
        if self._policy_alias is not None:
            check_policy_space(self._policy_alias, self.observation_space)
        if self.replay_buffer_class is None:
            dict_obs = isinstance(self.observation_space, spaces.Dict)
            self.replay_buffer_class = DemoDictReplayBuffer if dict_obs else DemoReplayBuffer
        if issubclass(self.replay_buffer_class, DemoReplayBuffer):
            # Envs made with frame_stack=K say so; the buffer then stores only the newest frame of each
            # observation. Without an env (loading) a model keeps the K it was saved with.
            if self.env is not None:
                self.frame_stack = env_frame_stack(self.env)
            self.replay_buffer_kwargs = {
                # batch_size online rows and demo_batch_size demo rows: train() asks for their sum.
                "demo_fraction": self.demo_batch_size / (self.batch_size + self.demo_batch_size),
                "demo_buffer_size": self.demo_buffer_size,
                "n_steps": self.n_steps,
                "gamma": self.gamma,
                "relabel_successes": self.relabel_successes,
                "sampling": self.sampling,
                "frame_stack": getattr(self, "frame_stack", 1),
                "check_finite": getattr(self, "check_finite", "raise"),
                **self.replay_buffer_kwargs,
            }
        lenient = (
            is_loading()
            and issubclass(self.replay_buffer_class, DemoReplayBuffer)
            and "memory_check" not in self.replay_buffer_kwargs
        )
        if lenient:  # for this construction only: not stored with the model
            self.replay_buffer_kwargs["memory_check"] = "warn"
        try:
            with warnings.catch_warnings():
                warnings.filterwarnings("ignore", message=".*n_steps=.*is ignored because a custom")
                super()._setup_model()
        finally:
            if lenient:
                del self.replay_buffer_kwargs["memory_check"]
        self._create_aliases()
        #: The loss check of this model's updates (deferred on devices other than the CPU).
        self._loss_guard = LossGuard(deferred=self.device.type != "cpu")
        # Models saved before check_finite existed load with the default.
        self.policy.check_finite = getattr(self, "check_finite", "raise")
        demos = getattr(self, "demonstrations", None)
        if demos is not None:
            self.add_demonstrations(demos, as_demos=getattr(self, "bc_data", "successes"))
            # The episodes now live in the buffer; keep the source out of saved models.
            self.demonstrations = None

    def _create_aliases(self) -> None:
        """Expose the policy's networks as attributes (each algorithm names its own)."""

    def _excluded_save_params(self) -> list[str]:
        # Run-time state: the bookkeeping of a train() call.
        return [*super()._excluded_save_params(), "demonstrations", "_loss_guard"]

    def add_demonstrations(self, demonstrations: DemoSource, as_demos: bool | str = "successes") -> int:
        """Check episodes against the env's spaces and add them to the replay buffer.

        Actions are given in env units; observations as the env emits them (channel-last
        images are transposed to match SB3's channel-first image spaces). For an env made with
        ``frame_stack=K`` the episodes may hold single frames (the Minari layout, as
        ``c2f_envs.generate_demos`` records them) or ``K``-frame stacks.

        :param demonstrations: episodes, a demo file path, or ``"minari:<id>"``
        :param as_demos: which episodes are BC data, also put into the demo store (BC loss, demo half of
            each batch): ``"successes"`` (default; ``True`` is the same), ``"all"`` (every episode, as the
            authors' D4RL code treats a dataset), ``False`` none (the online store only: plain offline data)
        :return: the number of episodes added
        """
        demo_mode(as_demos)  # a bad value fails before any episode is read
        episodes = resolve_demonstrations(demonstrations)
        if not episodes:
            return 0
        assert isinstance(self.action_space, spaces.Box)
        frame_stack = getattr(self.replay_buffer, "frame_stack", 1)
        prepared: list[Episode] = []
        for i, ep in enumerate(episodes):
            validate_episode(ep, i)  # layout and finiteness first: NaN actions would pass the bounds check
            actions = check_actions(ep["actions"], self.action_space, i)
            obs = match_observations(ep["observations"], self.observation_space, i, frame_stack=frame_stack)
            prepared.append({**ep, "observations": obs, "actions": self.policy.scale_action(actions)})
        self._check_demonstrations(prepared)
        self.replay_buffer.add_episodes(prepared, as_demos=as_demos)
        return len(prepared)

    def _check_demonstrations(self, episodes: list[Episode]) -> None:
        """Refuse episodes that fit the spaces but not the algorithm's settings (CQN: its C51 support);
        called by :meth:`add_demonstrations` after the layout and space checks. Nothing to check here."""

    # --- acting -------------------------------------------------------------------------------
    def _sample_action(
        self,
        learning_starts: int,
        action_noise: ActionNoise | None = None,
        n_envs: int = 1,
    ) -> tuple[np.ndarray, np.ndarray]:
        if self.num_timesteps < learning_starts:
            uniform = np.array([self.action_space.sample() for _ in range(n_envs)])
            # Warm-up actions go onto the bin grid so that stored actions are ones the critic can output.
            scaled = self.policy.quantize(self.policy.scale_action(uniform))
        else:
            assert self._last_obs is not None, "self._last_obs was not set"
            unscaled, _ = self.predict(self._last_obs, deterministic=False)
            scaled = self.policy.scale_action(unscaled)
        return self.policy.unscale_action(scaled), scaled

    def _setup_learn(
        self,
        total_timesteps: int,
        callback: MaybeCallback = None,
        reset_num_timesteps: bool = True,
        tb_log_name: str = "run",
        progress_bar: bool = False,
    ) -> tuple[int, BaseCallback]:
        buffer = self.replay_buffer
        if isinstance(buffer, DemoReplayBuffer):
            env_stack = env_frame_stack(self.env)
            if buffer.frame_stack > 1 and env_stack > 1 and buffer.frame_stack != env_stack:
                raise ValueError(
                    f"The replay buffer rebuilds {buffer.frame_stack}-frame stacks but the env stacks "
                    f"{env_stack} frames: make the env with frame_stack={buffer.frame_stack}"
                )
            if reset_num_timesteps or self._last_obs is None:
                # The envs are about to be reset: episodes in progress must not be linked to the new ones.
                buffer.end_episodes()
            if buffer.n_envs != self.n_envs:
                buffer.n_envs = self.n_envs
                buffer.end_episodes()
        return super()._setup_learn(total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar)

    # --- training -------------------------------------------------------------------------------
    def _batch_rows(self, batch_size: int) -> int:
        """Rows per batch: ``batch_size`` online rows, plus ``demo_batch_size`` demo rows once there are demos."""
        buffer = self.replay_buffer
        if isinstance(buffer, DemoReplayBuffer) and buffer.n_demo_rows > 0:
            return batch_size + self.demo_batch_size
        return batch_size

    def train(self, gradient_steps: int, batch_size: int = 256) -> None:
        self.policy.set_training_mode(True)
        self._update_learning_rate(self.policy.optimizer)
        stats: dict[str, list[th.Tensor]] = {}
        guard = self._loss_guard
        guard.flags = []
        done = 0
        try:
            for done in range(gradient_steps):
                guard.update = self._n_updates + done + 1
                data = self.replay_buffer.sample(self._batch_rows(batch_size), env=self._vec_normalize_env)
                for key, value in self._update(data).items():
                    stats.setdefault(key, []).append(value)
            done = gradient_steps
        finally:
            self._n_updates += done  # the updates made, also when one of them failed
            guard.update = None
        guard.end_call(stats, self._n_updates, self.last_checkpoint)
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        # One .item() per statistic and call, not per update.
        for key, values in stats.items():
            self.logger.record(f"train/{key}", th.stack(values).mean().item())

    @abstractmethod
    def _update(self, data: DemoReplayBufferSamples) -> dict[str, th.Tensor]:
        """One gradient step on a batch; returns detached scalar statistics for the logger."""

    def _autocast(self) -> th.autocast:
        """bf16 autocast of the network passes of an update when ``mixed_precision`` says so.

        Matrix products run in bf16; each algorithm casts its outputs back to fp32 before the
        distributions, normalisations and losses. Several times faster on GPUs and on CPUs with
        AVX-512 BF16 or AMX, many times slower on CPUs without them (:mod:`sb3_c2f.common.precision`),
        which ``"auto"`` leaves in fp32.
        """
        enabled = use_bf16(self.mixed_precision, self.device)
        return th.autocast(device_type=self.device.type, dtype=th.bfloat16, enabled=enabled)

    def _augmented(self, data: DemoReplayBufferSamples) -> tuple[Any, Any]:
        """Observations and next observations, randomly shifted when they hold images (training only)."""
        obs, next_obs = data.observations, data.next_observations
        if self.augment_images and self.policy.image_keys:
            obs = augment_observations(obs, self.policy.image_keys)
            next_obs = augment_observations(next_obs, self.policy.image_keys)
        return obs, next_obs

    def _optimize(self, loss: th.Tensor, terms: dict[str, th.Tensor] | None = None) -> None:
        """Backward pass and optimizer step, with optional gradient clipping, unless the loss is not finite
        (:class:`~sb3_c2f.common.loss_guard.LossGuard`: raises
        :class:`~sb3_c2f.common.loss_guard.NonFiniteLossError` before ``backward`` on a CPU; on an accelerator
        zeroes the update's gradients and raises at the end of the call).

        :param loss: the loss to minimise
        :param terms: its terms (e.g. ``critic_loss``, ``bc_loss``), named in the error
        """
        optimizer = self.policy.optimizer
        self._loss_guard.before_backward(loss, terms or {}, self._n_updates, self.last_checkpoint)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        self._loss_guard.after_backward(loss, optimizer)
        if self.max_grad_norm is not None:
            th.nn.utils.clip_grad_norm_(optimizer.param_groups[0]["params"], self.max_grad_norm)
        optimizer.step()

    def learn(
        self: SelfC2F,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str | None = None,
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfC2F:
        """SB3's ``learn``; the tensorboard run is named after the algorithm unless ``tb_log_name`` is given."""
        return super().learn(
            total_timesteps=total_timesteps,
            callback=callback,
            log_interval=log_interval,
            tb_log_name=tb_log_name or type(self).__name__,
            reset_num_timesteps=reset_num_timesteps,
            progress_bar=progress_bar,
        )

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        # Every network lives in the policy; the optimizer is the policy's.
        return ["policy", "policy.optimizer"], []

    # --- offline phase and analysis -------------------------------------------------------------
    def pretrain(
        self: SelfC2F,
        gradient_steps: int,
        batch_size: int | None = None,
        progress_bar: bool = False,
        log_interval: int = 1000,
    ) -> SelfC2F:
        """Run ``gradient_steps`` updates on what the buffer holds, before any interaction.

        Works on a freshly built model: demos, offline episodes added with
        :meth:`add_demonstrations`, a loaded replay buffer, or any mix of them.

        :param gradient_steps: number of updates
        :param batch_size: online rows per batch (default: ``self.batch_size``)
        :param progress_bar: show a progress bar
        :param log_interval: dump the logger every this many updates
        """
        for name, value, optional in (
            ("gradient_steps", gradient_steps, False),
            ("batch_size", batch_size, True),
            ("log_interval", log_interval, False),
        ):
            if value is None and optional:
                continue
            if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
                raise ValueError(f"pretrain(): {name} must be a positive int, got {value!r}")
        if self.replay_buffer.size() == 0 and self.replay_buffer.n_demo_rows == 0:
            raise RuntimeError(
                "pretrain() needs data: pass demonstrations=..., call add_demonstrations(...) "
                "or load_replay_buffer(...) first"
            )
        if getattr(self, "_logger", None) is None:
            self._logger = configure_logger(self.verbose, self.tensorboard_log, "pretrain", True)
        batch_size = batch_size or self.batch_size
        done = 0
        with tqdm(total=gradient_steps, disable=not progress_bar, desc="pretrain") as bar:
            while done < gradient_steps:
                chunk = min(log_interval, gradient_steps - done)
                self.train(gradient_steps=chunk, batch_size=batch_size)
                done += chunk
                bar.update(chunk)
                self.logger.record("pretrain/updates", done)
                self.logger.dump(step=self._n_updates)
        return self

    def q_value(self, observation: np.ndarray | dict[str, np.ndarray], actions: np.ndarray) -> np.ndarray:
        """Q estimates of ``actions`` (env units) in a batch of observations, one per row.

        :param observation: a batch of observations (or a single one)
        :param actions: ``[batch, *action_shape]`` in the env's units
        :return: ``[batch]`` float array
        """
        self.policy.set_training_mode(False)
        self.policy.check_observation(observation, "q_value")
        # SB3 checks the observation's shape against the space (one observation or a batch).
        obs_tensor, _ = self.policy.obs_to_tensor(observation)
        n_obs = len(next(iter(obs_tensor.values())) if isinstance(obs_tensor, dict) else obs_tensor)
        shape = tuple(self.action_space.shape or ())
        acts = np.asarray(actions, dtype=np.float32)
        given = acts.shape
        if acts.shape == shape:
            acts = acts[None]
        if acts.shape != (n_obs, *shape):
            single = f" or {shape}" if n_obs == 1 else ""
            raise ValueError(
                f"q_value(): actions have shape {given}; for {n_obs} observation{'s' * (n_obs != 1)} they must have "
                f"shape {(n_obs, *shape)}{single} (one action of the action space {shape} per observation, env units)"
            )
        problem = describe_non_finite("actions", acts)
        if problem is not None:
            raise ValueError(f"q_value(): {problem}; actions must be finite")
        scaled = th.as_tensor(self.policy.scale_action(acts), device=self.device).reshape(len(acts), -1)
        with th.no_grad():
            q = self.policy.q_value(obs_tensor, scaled)
        return q.cpu().numpy().reshape(-1)

    # --- simulator faults -------------------------------------------------------------------------
    def _init_callback(self, callback: MaybeCallback, progress_bar: bool = False) -> BaseCallback:
        # Every learn() carries a SimFaultCounter beside the user's callbacks (model.n_sim_errors).
        given = [] if callback is None else list(callback) if isinstance(callback, list) else [callback]
        wrapped = [c if isinstance(c, BaseCallback) else ConvertCallback(c) for c in given]
        return super()._init_callback([*wrapped, SimFaultCounter()], progress_bar)
