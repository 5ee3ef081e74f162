"""What the suite's MuJoCo envs share: argument checks, spaces, rendering, the step and reset logic and the
simulator-fault machinery.

:class:`C2FEnv` is the base of :class:`~c2f_envs.metaworld_env.MetaWorldC2FEnv` and
:class:`~c2f_envs.robosuite_env.RobosuiteC2FEnv`; each of them adds what is specific to its simulator (the
scene, the arm's torque law, success and reward, the cameras). MuJoCo is imported when the first env is made,
so that importing :mod:`c2f_envs` stays cheap.
"""

from __future__ import annotations

import abc
import atexit
import math
import os
import sys
import weakref
from collections.abc import Sequence
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

CONTROL_MODES = ("joint_delta", "ee_delta")
OBS_MODES = ("state", "pixels", "pixels+state")
#: ``"sparse"``: 1 on the step of success, which ends the episode; ``"dense"``: the simulator's own shaped
#: reward (Meta-World's, robosuite's ``reward_shaping=True``) on every step, episodes ended by the time limit.
REWARD_MODES = ("sparse", "dense")
#: Key of the proprioceptive vector in Dict observations.
PROPRIO_KEY = "proprio"
#: The proprioceptive vector: 7 arm joint positions and the gripper opening.
PROPRIO_DIM = 8
#: MuJoCo warnings that mean the simulation went unstable. MuJoCo answers the first three by silently
#: resetting the state to the model's defaults (the arm would teleport), so their counters are the only trace.
SIM_FAULT_WARNINGS = (
    "mjWARN_BADQPOS",
    "mjWARN_BADQVEL",
    "mjWARN_BADQACC",
    "mjWARN_BADCTRL",
    "mjWARN_CNSTRFULL",
    "mjWARN_CONTACTFULL",
)
#: Largest constraint force (contacts, joint limits, welds; N or N m) of a sane step. Random actions stay
#: below ~1.3e3 in both suites (MuJoCo's soft contacts keep even a 5 cm interpenetration below 30 N).
MAX_CONSTRAINT_FORCE = 1e6
#: Largest joint speed (m/s or rad/s) of a sane step; random actions stay below ~6. A faster body has been
#: flung by an instability (at 1e4 m/s an object tunnels through the table without any MuJoCo warning).
MAX_SPEED = 1e3


#: Envs holding an OpenGL renderer: closed at exit, before MuJoCo's own exit hook terminates EGL (a
#: renderer freed by garbage collection after that prints EGL errors).
_OPEN_RENDERERS: weakref.WeakSet[C2FEnv] = weakref.WeakSet()


def _close_renderers() -> None:
    for env in list(_OPEN_RENDERERS):
        env._close_renderer()


def _valid_choice(name: str, value: Any, choices: Sequence[Any]) -> None:
    if value not in choices:
        raise ValueError(f"Invalid {name}={value!r}; valid choices: {', '.join(repr(c) for c in choices)}")


def _valid_cameras(cameras: Sequence[str] | str, choices: Sequence[str]) -> tuple[str, ...]:
    """``cameras`` as a tuple of distinct names from ``choices`` (one name may be passed as a string)."""
    cameras = (cameras,) if isinstance(cameras, str) else tuple(cameras)
    if not cameras:
        raise ValueError(f"cameras must name at least one camera of {', '.join(choices)}")
    for cam in cameras:
        _valid_choice("camera", cam, choices)
    if len(set(cameras)) != len(cameras):
        raise ValueError(f"cameras must not repeat a camera: {cameras}")
    return cameras


class SimFaultDetector:
    """Finds MuJoCo instabilities after a step: warning counters, non-finite ``qpos``, huge speeds or forces.

    The suite's envs end an episode whose simulation went unstable with ``truncated=True`` and
    ``info["sim_error"]`` (the text :meth:`check` returns) instead of returning garbage or raising, so
    a long run only loses that episode. A check costs a few microseconds (a step costs 0.2-7 ms).

    :param mujoco: the mujoco module
    :param data: the ``MjData`` of the env
    :param max_force: bound on the constraint forces (:data:`MAX_CONSTRAINT_FORCE`)
    :param max_speed: bound on ``|qvel|`` (:data:`MAX_SPEED`)
    """

    def __init__(
        self, mujoco: Any, data: Any, max_force: float = MAX_CONSTRAINT_FORCE, max_speed: float = MAX_SPEED
    ) -> None:
        self.data = data
        self.max_force = float(max_force)
        self.max_speed = float(max_speed)
        self._names = SIM_FAULT_WARNINGS
        self._warnings = np.array([int(getattr(mujoco.mjtWarning, name)) for name in SIM_FAULT_WARNINGS])

    def clear(self) -> None:
        """Zero the fault counters (at reset: MuJoCo's own resets zero them too, soft resets may not)."""
        self.data.warning.number[self._warnings] = 0

    def check(self) -> str | None:
        """What went wrong in the step just taken, or None."""
        data = self.data
        counts = data.warning.number[self._warnings]
        if counts.any():
            i = int(np.flatnonzero(counts)[0])
            info = int(data.warning[int(self._warnings[i])].lastinfo)
            return f"MuJoCo warning {self._names[i]} (index {info}, {int(counts[i])}x): the simulation went unstable"
        # One sum: a NaN or inf anywhere makes it non-finite.
        if not math.isfinite(float(data.qpos.sum())):
            return "non-finite qpos after the step"
        # ``not x <= bound`` is also true for NaN (numpy's max propagates it).
        speed = float(np.abs(data.qvel).max(initial=0.0))
        if not speed <= self.max_speed:
            return f"joint speed {speed:.3g} above {self.max_speed:.3g} (a body was flung)"
        force = float(np.abs(data.efc_force).max(initial=0.0))
        if not force <= self.max_force:
            return f"constraint force {force:.3g} above {self.max_force:.3g} (interpenetration or an explosion)"
        return None


def _import_mujoco() -> Any:
    """Import MuJoCo, defaulting to the headless EGL backend.

    MuJoCo picks its OpenGL backend once, at import; without ``MUJOCO_GL`` it picks GLFW, which needs a
    display. EGL works on machines without one (llvmpipe on a CPU).
    """
    if "mujoco" not in sys.modules:
        os.environ.setdefault("MUJOCO_GL", "egl")
    import mujoco

    return mujoco


def fault_step(env: Any, fault: str) -> tuple[Any, float, bool, bool, dict[str, Any]]:
    """End ``env``'s episode on a simulator fault: the last sane observation, truncation, physics reset.

    Used by :meth:`C2FEnv.step` (``n_sim_errors``, ``_faulted``, ``_succeeded``, ``_last_obs``, ``sim_faults``,
    ``model``, ``data`` and ``_mujoco`` are the attributes it needs).
    """
    env.n_sim_errors += 1
    env._faulted = fault
    # Back to a sane state at once (what the next reset() builds on, and what render() would draw).
    try:
        env._mujoco.mj_resetData(env.model, env.data)
        env._mujoco.mj_forward(env.model, env.data)
    except env._mujoco.FatalError:  # MuJoCo still failing: reset() rebuilds the state from scratch
        pass
    env.sim_faults.clear()
    # A dense-reward episode that reached its goal before the fault still succeeded (C2FEnv.step's info).
    return env._last_obs, 0.0, False, True, {"is_success": env._succeeded, "success": False, "sim_error": fault}


class C2FEnv(gym.Env, abc.ABC):
    """The base of the suite's MuJoCo envs: one task, a sparse (or dense) reward, joint-delta control, pixels.

    It checks and keeps the arguments the suites share, builds the action and observation spaces, renders,
    runs the joint-delta controller's substeps and turns a step's physics into the gym API (reward mode,
    ``info["is_success"]`` and ``info["success"]``, simulator faults). A suite's subclass builds its simulator in
    ``__init__`` (setting ``model``, ``data``, the arm's indices and joint range, ``_target`` and ``_n_substeps``),
    then calls :meth:`_finish_init`, and implements the abstract methods. See the suites' classes for the meaning of
    the arguments.

    :param camera_choices: the cameras of the suite's scenes, which ``cameras`` must name.
    :param suite_options: the suite's own float options that must be ``>= 0`` (checked with
        ``joint_limit_margin`` and named in its error, recorded in :attr:`init_kwargs` before ``reward``).
    """

    #: The simulator's ``MjModel`` and ``MjData``.
    model: Any
    data: Any
    #: ``qpos`` indices of the 7 arm joints, and the joints' range (rad).
    _arm_qpos: np.ndarray
    _joint_low: np.ndarray
    _joint_high: np.ndarray
    #: Joint targets of the PD controller (rad), and the physics steps of one env step.
    _target: np.ndarray
    _n_substeps: int

    def __init__(
        self,
        *,
        task: str,
        control: str,
        obs: str,
        cameras: Sequence[str] | str,
        camera_choices: Sequence[str],
        image_size: int,
        render_mode: str | None,
        max_joint_delta: float,
        kp: float,
        max_tracking_error: float,
        feedforward: bool,
        joint_limit_margin: float,
        reward: str,
        suite_options: dict[str, float] | None = None,
    ) -> None:
        super().__init__()
        # Checked in a fixed order (the first bad argument is the one the error names), each kept once checked.
        _valid_choice("control", control, CONTROL_MODES)
        self.control = control
        _valid_choice("obs", obs, OBS_MODES)
        self.obs_mode = obs
        _valid_choice("reward", reward, REWARD_MODES)
        self.reward_mode = reward
        _valid_choice("render_mode", render_mode, (None, *self.metadata["render_modes"]))
        self.render_mode = render_mode
        self.cameras = _valid_cameras(cameras, camera_choices)
        if int(image_size) != image_size or image_size <= 0:
            raise ValueError(f"image_size must be a positive int, got {image_size!r}")
        self.image_size = int(image_size)
        suite_options = suite_options or {}
        nonnegative = {"joint_limit_margin": joint_limit_margin, **suite_options}
        if min(max_joint_delta, kp, max_tracking_error) <= 0 or min(nonnegative.values()) < 0:
            raise ValueError(
                f"max_joint_delta, kp and max_tracking_error must be > 0, {' and '.join(nonnegative)} >= 0"
            )
        self.max_joint_delta = float(max_joint_delta)
        self.kp = float(kp)
        self.max_tracking_error = float(max_tracking_error)
        self.feedforward = bool(feedforward)
        self.joint_limit_margin = float(joint_limit_margin)
        self.task = task
        #: The constructor arguments, for making copies of this env (e.g. for demo planning).
        self.init_kwargs: dict[str, Any] = {
            "task": task,
            "control": control,
            "obs": obs,
            "cameras": self.cameras,
            "image_size": self.image_size,
            "render_mode": render_mode,
            "max_joint_delta": self.max_joint_delta,
            "kp": self.kp,
            "max_tracking_error": self.max_tracking_error,
            "feedforward": self.feedforward,
            "joint_limit_margin": self.joint_limit_margin,
            **{name: float(value) for name, value in suite_options.items()},
            "reward": reward,
        }
        self._mujoco = _import_mujoco()
        self._renderer: Any = None
        #: Steps that ended in a simulator fault since the env was made.
        self.n_sim_errors = 0
        self._faulted: str | None = None
        self._succeeded = False  # the task succeeded at a step of this episode (info["is_success"])
        self._last_obs: Any = None

    def _finish_init(self, action_dim: int, scene_low: np.ndarray, scene_high: np.ndarray) -> None:
        """Make the fault detector, the spaces and (for pixel observations) the renderer, once the scene exists.

        :param action_dim: size of the action vector in [-1, 1].
        :param scene_low: lower bounds of the suite's part of the state vector (after the proprioceptive part).
        :param scene_high: its upper bounds.
        """
        self.sim_faults = SimFaultDetector(self._mujoco, self.data)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(action_dim,), dtype=np.float32)
        proprio_low = np.concatenate([self._joint_low, [0.0]]).astype(np.float32)
        proprio_high = np.concatenate([self._joint_high, [1.0]]).astype(np.float32)
        self._state_low = np.concatenate([proprio_low, scene_low]).astype(np.float32)
        self._state_high = np.concatenate([proprio_high, scene_high]).astype(np.float32)
        if self.obs_mode == "state":
            self.observation_space = spaces.Box(self._state_low, self._state_high, dtype=np.float32)
        else:
            image_space = spaces.Box(0, 255, shape=(self.image_size, self.image_size, 3), dtype=np.uint8)
            obs_spaces: dict[str, spaces.Space] = {cam: image_space for cam in self.cameras}
            if self.obs_mode == "pixels+state":
                obs_spaces[PROPRIO_KEY] = spaces.Box(proprio_low, proprio_high, dtype=np.float32)
            self.observation_space = spaces.Dict(obs_spaces)
            self._renderer = self._make_renderer()

    # ------------------------------------------------------------------ rendering
    def _make_renderer(self) -> Any:
        """An offscreen renderer of ``image_size`` images, closed at exit if the env is not closed before."""
        model = self.model
        # Anti-aliasing, shadows and reflections make a CPU (llvmpipe) frame several times slower, for no
        # visible gain at 84x84. All before the first render: the renderer uploads the model once, and soft
        # resets keep these edits.
        model.vis.quality.offsamples = 0
        model.light_castshadow[:] = 0
        model.mat_reflectance[:] = 0
        size = self.image_size
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, size)
        model.vis.global_.offheight = max(model.vis.global_.offheight, size)
        try:
            renderer = self._mujoco.Renderer(model, height=size, width=size)
        except Exception as exc:
            backend = os.environ.get("MUJOCO_GL", "<unset>")
            raise RuntimeError(
                f"Could not create an offscreen MuJoCo renderer with MUJOCO_GL={backend} ({exc}). Pixel "
                "observations need a headless OpenGL backend: set MUJOCO_GL=egl (Debian package libegl1, "
                "plus libgl1-mesa-dri for a CPU) or MUJOCO_GL=osmesa (Debian package libosmesa6) in the "
                "environment before mujoco is first imported."
            ) from exc
        if not _OPEN_RENDERERS:
            # Registered after MuJoCo's GL hooks, so it runs before them (exit hooks run last-in first-out).
            atexit.unregister(_close_renderers)
            atexit.register(_close_renderers)
        _OPEN_RENDERERS.add(self)
        return renderer

    def _close_renderer(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        _OPEN_RENDERERS.discard(self)

    @abc.abstractmethod
    def _render_camera(self, camera: str) -> np.ndarray:
        """The current uint8 ``(image_size, image_size, 3)`` image of ``camera``, upright."""

    def render(self) -> np.ndarray | None:
        """Return the first camera's uint8 image when ``render_mode="rgb_array"``, else ``None``."""
        if self.render_mode != "rgb_array":
            return None
        if self._renderer is None:
            self._renderer = self._make_renderer()
        return self._render_camera(self.cameras[0])

    # ------------------------------------------------------------------ observations
    @abc.abstractmethod
    def _gripper_opening(self) -> Any:
        """The gripper opening in [0, 1] (1 = fully open), the last entry of the proprioceptive vector."""

    @abc.abstractmethod
    def _scene_state(self) -> np.ndarray:
        """The suite's part of the state observation, bounded by ``_finish_init``'s ``scene_low`` and ``scene_high``."""

    def _proprio(self) -> np.ndarray:
        return np.append(self.data.qpos[self._arm_qpos], self._gripper_opening()).astype(np.float32)

    def _get_obs(self) -> np.ndarray | dict[str, np.ndarray]:
        proprio = self._proprio()
        if self.obs_mode == "state":
            state = np.concatenate([proprio, self._scene_state().astype(np.float32)])
            return np.clip(state, self._state_low, self._state_high)
        out: dict[str, np.ndarray] = {cam: self._render_camera(cam) for cam in self.cameras}
        if self.obs_mode == "pixels+state":
            out[PROPRIO_KEY] = np.clip(proprio, self._state_low[:PROPRIO_DIM], self._state_high[:PROPRIO_DIM])
        return out

    @property
    def joint_positions(self) -> np.ndarray:
        """Measured positions of the 7 arm joints (rad)."""
        return self.data.qpos[self._arm_qpos].copy()

    @property
    def joint_targets(self) -> np.ndarray:
        """Current joint targets of the PD controller (rad); only meaningful with ``control="joint_delta"``."""
        return self._target.copy()

    # ------------------------------------------------------------------ gym API
    @abc.abstractmethod
    def _reset_sim(self) -> None:
        """Reset the simulator to a new episode start drawn from ``np_random`` (already seeded)."""

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray | dict[str, np.ndarray], dict[str, Any]]:
        """Reset the task; the episode start is drawn from ``np_random`` (seeded by ``seed``)."""
        super().reset(seed=seed)
        self._reset_sim()
        self.sim_faults.clear()
        self._faulted = None
        self._succeeded = False
        self._last_obs = self._get_obs()
        return self._last_obs, {"is_success": False, "success": False}

    @abc.abstractmethod
    def _physics_step(self, action: np.ndarray) -> Any:
        """Run the physics of one step of the clipped ``action``; what it returns goes to :meth:`_evaluate`.

        A ``mujoco.FatalError`` it raises ends the episode as a simulator fault.
        """

    @abc.abstractmethod
    def _evaluate(self, action: np.ndarray, outcome: Any) -> bool:
        """Take in a step that did not fault (``outcome``: :meth:`_physics_step`'s result); did the task succeed?"""

    @abc.abstractmethod
    def _shaped_reward(self, action: np.ndarray) -> float:
        """The simulator's shaped reward of the step (``reward="dense"``), asked for after the observation."""

    def step(
        self, action: np.ndarray
    ) -> tuple[np.ndarray | dict[str, np.ndarray], SupportsFloat, bool, bool, dict[str, Any]]:
        """Apply one action (the suite's physics substeps) and return the reward (``reward`` mode).

        ``info["success"]`` is whether the task is solved at this step (Meta-World's key), ``info["is_success"]``
        whether it was at this step or an earlier one of the episode: the episode's success, which SB3 reads at
        an episode's last step (``rollout/success_rate``, ``EvalCallback``). The two differ only with
        ``reward="dense"``, whose episodes run on after their goal.
        """
        action = np.asarray(action, dtype=np.float64)
        if action.shape != self.action_space.shape:
            raise ValueError(f"Expected an action of shape {self.action_space.shape}, got {action.shape}")
        if self._faulted is not None:
            raise RuntimeError(f"The last step ended in a simulator fault ({self._faulted}): call reset() first")
        action = np.clip(action, -1.0, 1.0)
        try:
            outcome = self._physics_step(action)
            fault = self.sim_faults.check()
        except self._mujoco.FatalError as exc:
            fault = f"MuJoCo error: {exc}"
        if fault is not None:
            return fault_step(self, fault)
        success = bool(self._evaluate(action, outcome))
        self._succeeded = self._succeeded or success
        self._last_obs = self._get_obs()
        info = {"is_success": self._succeeded, "success": success}
        if self.reward_mode == "dense":
            return self._last_obs, self._shaped_reward(action), False, False, info
        return self._last_obs, float(success), success, False, info

    @abc.abstractmethod
    def _apply_arm_torque(self, setpoint: np.ndarray, velocity: np.ndarray) -> None:
        """Set the arm's torques of one physics substep towards the joint ``setpoint`` and ``velocity``."""

    def _drive_arm(self, action: np.ndarray) -> None:
        """Move the joint targets by ``action[:7]`` and run the ``_n_substeps`` physics substeps towards them.

        The targets stay within ``max_tracking_error`` of the measured joints and within ``joint_limit_margin``
        of their range; the gripper command and the suite's own bookkeeping of a step are left to the caller.
        """
        mujoco, model, data = self._mujoco, self.model, self.data
        q = data.qpos[self._arm_qpos]
        start = self._target
        target = start + action[:7] * self.max_joint_delta
        target = np.clip(target, q - self.max_tracking_error, q + self.max_tracking_error)
        target = np.clip(target, self._joint_low - self.joint_limit_margin, self._joint_high + self.joint_limit_margin)
        self._target = target
        n_sub = self._n_substeps
        # The target moves at constant speed through the step (a ramp with velocity feed-forward), so the
        # arm tracks it without the lag of a step change.
        velocity = (target - start) / (n_sub * model.opt.timestep) if self.feedforward else np.zeros(len(target))
        for k in range(n_sub):
            mujoco.mj_step1(model, data)
            setpoint = start + (target - start) * ((k + 1) / n_sub) if self.feedforward else target
            self._apply_arm_torque(setpoint, velocity)
            mujoco.mj_step2(model, data)

    @abc.abstractmethod
    def _close_sim(self) -> None:
        """Free the simulator."""

    def close(self) -> None:
        """Free the renderer and the simulation."""
        self._close_renderer()
        self._close_sim()
        super().close()
