"""A sparse-reward Meta-World v3 environment with joint-delta control and pixel observations.

MuJoCo and Meta-World are imported inside :class:`MetaWorldC2FEnv` so that importing :mod:`c2f_envs`
stays cheap.
"""

from __future__ import annotations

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
#: Cameras of the Meta-World scene.
CAMERAS = ("corner", "corner2", "corner3", "corner4", "topview", "behindGripper", "gripperPOV")
#: Cameras whose images MuJoCo renders upside down in Meta-World's scene: flipped back to upright.
_ROTATED_CAMERAS = frozenset({"corner", "corner2", "corner3", "corner4"})
ARM_JOINTS = tuple(f"right_j{i}" for i in range(7))
#: Key of the proprioceptive vector in Dict observations.
PROPRIO_KEY = "proprio"
PROPRIO_DIM = len(ARM_JOINTS) + 1
MW_OBS_DIM = 39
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
_OPEN_RENDERERS: weakref.WeakSet[MetaWorldC2FEnv] = weakref.WeakSet()


def _close_renderers() -> None:
    for env in list(_OPEN_RENDERERS):
        env._close_renderer()


def _valid_choice(name: str, value: Any, choices: Sequence[Any]) -> None:
    if value not in choices:
        raise ValueError(f"Invalid {name}={value!r}; valid choices: {', '.join(repr(c) for c in choices)}")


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

    Shared by the Meta-World and robosuite envs (``n_sim_errors``, ``_faulted``, ``_last_obs``,
    ``sim_faults``, ``model``, ``data`` and ``_mujoco`` are their common attributes).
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
    return env._last_obs, 0.0, False, True, {"is_success": False, "sim_error": fault}


class MetaWorldC2FEnv(gym.Env):
    """One Meta-World v3 task with a sparse reward, joint-delta or hand-delta control and pixel observations.

    Reward (``reward="sparse"``, the default) is ``1.0`` on the step the task succeeds (Meta-World's
    ``info["success"]``), which terminates the episode, and ``0.0`` otherwise. ``reward="dense"`` gives
    Meta-World's own shaped reward of the task (0 to 10 per step) and never terminates: the time limit ends
    the episode, as in Meta-World, so that reaching the goal early does not cut the return short.
    ``info["is_success"]`` is set on every step and on reset in both modes. Object
    and goal positions are drawn at every reset from the task's own random ranges with the env's
    ``np_random``, so ``reset(seed=s)`` reproduces an episode start exactly. The goal position is part of
    the state observation (Meta-World's "goal observable" setting). Time limits come from the
    registration (:data:`c2f_envs.tasks.TASKS`), not from this class.

    :param task: Meta-World v3 task name, e.g. ``"drawer-open-v3"``.
    :param control: ``"joint_delta"`` (default): 8-d action in [-1, 1], 7 arm joint-target deltas scaled
        by ``max_joint_delta`` rad and the gripper effort (+1 closes, -1 opens); the arm is driven by PD
        torques with gravity compensation towards accumulated joint targets. ``"ee_delta"``: Meta-World's
        native 4-d action (hand xyz delta of up to 1 cm per step through the mocap weld, and the gripper).
    :param obs: ``"state"`` (default): a float32 vector ``[7 joint positions, gripper opening, 39-d
        Meta-World observation]``; ``"pixels"``: a Dict of one uint8 ``(image_size, image_size, 3)`` image
        per camera; ``"pixels+state"``: the same Dict plus ``"proprio"``, the 8-d float32 vector of joint
        positions and gripper opening.
    :param cameras: camera names for pixel observations (default ``("corner",)``), from :data:`CAMERAS`.
    :param image_size: height and width of each image in pixels (default 84).
    :param render_mode: ``None`` or ``"rgb_array"`` (``render()`` returns the first camera's image).
    :param reward: ``"sparse"`` (default) or ``"dense"`` (see above; :data:`REWARD_MODES`).
    :param max_joint_delta: largest joint-target change per step, in rad, for an action of magnitude 1.
    :param kp: proportional gain of the joint PD controller (the damping gain is set per joint for
        critical damping from the joint-space inertia).
    :param max_tracking_error: bound on ``|target - q|`` per joint in rad, so that a blocked arm does not
        wind its target up into ever larger torques.
    :param feedforward: move the PD set-point along a ramp through the step with the matching velocity
        feed-forward (default), instead of a step change at the start of the step; the ramp removes most of
        the controller's tracking lag.
    :param joint_limit_margin: how far (rad) a target may lie beyond a joint's range, so that the arm can
        press against its joint limits as hard as the mocap-driven arm of ``ee_delta`` does.

    A step whose simulation goes unstable (see :class:`SimFaultDetector`; a ``mujoco.FatalError`` too)
    returns the previous observation, reward 0, ``truncated=True`` and ``info["sim_error"]`` (the cause),
    and resets the physics; the next call must be ``reset()``. ``n_sim_errors`` counts such steps.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 80}

    def __init__(
        self,
        task: str,
        control: str = "joint_delta",
        obs: str = "state",
        cameras: Sequence[str] | str = ("corner",),
        image_size: int = 84,
        render_mode: str | None = None,
        max_joint_delta: float = 0.05,
        kp: float = 1000.0,
        max_tracking_error: float = 0.25,
        feedforward: bool = True,
        joint_limit_margin: float = 0.1,
        reward: str = "sparse",
    ) -> None:
        super().__init__()
        _valid_choice("control", control, CONTROL_MODES)
        _valid_choice("obs", obs, OBS_MODES)
        _valid_choice("reward", reward, REWARD_MODES)
        _valid_choice("render_mode", render_mode, (None, *self.metadata["render_modes"]))
        cameras = (cameras,) if isinstance(cameras, str) else tuple(cameras)
        if not cameras:
            raise ValueError(f"cameras must name at least one camera of {', '.join(CAMERAS)}")
        for cam in cameras:
            _valid_choice("camera", cam, CAMERAS)
        if len(set(cameras)) != len(cameras):
            raise ValueError(f"cameras must not repeat a camera: {cameras}")
        if int(image_size) != image_size or image_size <= 0:
            raise ValueError(f"image_size must be a positive int, got {image_size!r}")
        if min(max_joint_delta, kp, max_tracking_error) <= 0 or joint_limit_margin < 0:
            raise ValueError("max_joint_delta, kp and max_tracking_error must be > 0, joint_limit_margin >= 0")

        self._mujoco = _import_mujoco()
        from metaworld.env_dict import ALL_V3_ENVIRONMENTS

        _valid_choice("task", task, tuple(ALL_V3_ENVIRONMENTS))
        self.task = task
        self.control = control
        self.obs_mode = obs
        self.cameras = cameras
        self.image_size = int(image_size)
        self.render_mode = render_mode
        self.max_joint_delta = float(max_joint_delta)
        self.kp = float(kp)
        self.max_tracking_error = float(max_tracking_error)
        self.feedforward = bool(feedforward)
        self.joint_limit_margin = float(joint_limit_margin)
        self.reward_mode = reward
        #: The constructor arguments, for making copies of this env (e.g. for demo planning).
        self.init_kwargs: dict[str, Any] = {
            "task": task,
            "control": control,
            "obs": obs,
            "cameras": cameras,
            "image_size": self.image_size,
            "render_mode": render_mode,
            "max_joint_delta": self.max_joint_delta,
            "kp": self.kp,
            "max_tracking_error": self.max_tracking_error,
            "feedforward": self.feedforward,
            "joint_limit_margin": self.joint_limit_margin,
            "reward": reward,
        }

        mw = ALL_V3_ENVIRONMENTS[task]()
        # Goal observable, fresh random object/goal positions on each reset drawn from mw.np_random
        # (which reset() points at this env's generator); no "set_task" needed.
        mw._partially_observable = False
        del mw.sawyer_observation_space  # cached with zero goal bounds: recompute with the goal space
        mw._set_task_called = True
        mw._freeze_rand_vec = False
        mw.seeded_rand_vec = True
        # Time limits belong to the TimeLimit wrapper of the registration; Meta-World raises past its own.
        mw.max_path_length = sys.maxsize
        mw.observation_space = mw.sawyer_observation_space
        self._mw = mw
        self.model = mw.model
        self.data = mw.data

        model = self.model
        self._arm_qpos = np.array([model.jnt_qposadr[model.joint(j).id] for j in ARM_JOINTS])
        self._arm_dof = np.array([model.jnt_dofadr[model.joint(j).id] for j in ARM_JOINTS])
        self._arm_madr = model.dof_Madr[self._arm_dof]
        self._arm_damping = model.dof_damping[self._arm_dof].copy()
        self._joint_low = model.jnt_range[[model.joint(j).id for j in ARM_JOINTS], 0].copy()
        self._joint_high = model.jnt_range[[model.joint(j).id for j in ARM_JOINTS], 1].copy()
        self._weld_ids = np.flatnonzero(model.eq_type == self._mujoco.mjtEq.mjEQ_WELD)
        self._target = np.zeros(len(ARM_JOINTS))
        self._mw_obs = np.zeros(MW_OBS_DIM)
        self._renderer: Any = None
        self.sim_faults = SimFaultDetector(self._mujoco, self.data)
        #: Steps that ended in a simulator fault since the env was made.
        self.n_sim_errors = 0
        self._faulted: str | None = None
        self._last_obs: Any = None

        if control == "joint_delta":
            self.action_space = spaces.Box(-1.0, 1.0, shape=(PROPRIO_DIM,), dtype=np.float32)
        else:
            self.action_space = spaces.Box(-1.0, 1.0, shape=(4,), dtype=np.float32)

        mw_space = mw.sawyer_observation_space
        proprio_low = np.concatenate([self._joint_low, [0.0]]).astype(np.float32)
        proprio_high = np.concatenate([self._joint_high, [1.0]]).astype(np.float32)
        self._state_low = np.concatenate([proprio_low, mw_space.low]).astype(np.float32)
        self._state_high = np.concatenate([proprio_high, mw_space.high]).astype(np.float32)
        if obs == "state":
            self.observation_space = spaces.Box(self._state_low, self._state_high, dtype=np.float32)
        else:
            image_space = spaces.Box(0, 255, shape=(self.image_size, self.image_size, 3), dtype=np.uint8)
            obs_spaces: dict[str, spaces.Space] = {cam: image_space for cam in cameras}
            if obs == "pixels+state":
                obs_spaces[PROPRIO_KEY] = spaces.Box(proprio_low, proprio_high, dtype=np.float32)
            self.observation_space = spaces.Dict(obs_spaces)
            self._renderer = self._make_renderer()

    # ------------------------------------------------------------------ rendering
    def _make_renderer(self) -> Any:
        model = self.model
        # Anti-aliasing, shadows and reflections make a CPU (llvmpipe) frame 10x slower, for no visible
        # gain at 84x84: turned off before the first render.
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

    def _render_camera(self, camera: str) -> np.ndarray:
        self._renderer.update_scene(self.data, camera=camera)
        img = self._renderer.render()
        if camera in _ROTATED_CAMERAS:
            img = img[::-1, ::-1]
        return np.ascontiguousarray(img)

    def render(self) -> np.ndarray | None:
        """Return the first camera's uint8 image when ``render_mode="rgb_array"``, else ``None``."""
        if self.render_mode != "rgb_array":
            return None
        if self._renderer is None:
            self._renderer = self._make_renderer()
        return self._render_camera(self.cameras[0])

    # ------------------------------------------------------------------ observations
    def _proprio(self) -> np.ndarray:
        # Meta-World's gripper reading: finger distance normalised to [0, 1] (1 = fully open).
        return np.concatenate([self.data.qpos[self._arm_qpos], self._mw_obs[3:4]]).astype(np.float32)

    def _get_obs(self) -> np.ndarray | dict[str, np.ndarray]:
        proprio = self._proprio()
        if self.obs_mode == "state":
            state = np.concatenate([proprio, self._mw_obs.astype(np.float32)])
            return np.clip(state, self._state_low, self._state_high)
        out: dict[str, np.ndarray] = {cam: self._render_camera(cam) for cam in self.cameras}
        if self.obs_mode == "pixels+state":
            out[PROPRIO_KEY] = np.clip(proprio, self._state_low[:PROPRIO_DIM], self._state_high[:PROPRIO_DIM])
        return out

    def expert_observation(self) -> np.ndarray:
        """The 39-d Meta-World observation of the current state, the input of Meta-World's scripted policies."""
        return self._mw_obs.copy()

    @property
    def joint_positions(self) -> np.ndarray:
        """Measured positions of the 7 arm joints (rad)."""
        return self.data.qpos[self._arm_qpos].copy()

    @property
    def joint_targets(self) -> np.ndarray:
        """Current joint targets of the PD controller (rad); only meaningful with ``control="joint_delta"``."""
        return self._target.copy()

    # ------------------------------------------------------------------ gym API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray | dict[str, np.ndarray], dict[str, Any]]:
        """Reset the task; object and goal positions are drawn from ``np_random`` (seeded by ``seed``)."""
        super().reset(seed=seed)
        self._mw.np_random = self.np_random
        # Meta-World's reset moves the hand to its start through the mocap weld (on after mj_resetData).
        mw_obs, _ = self._mw.reset()
        self._mw_obs = np.asarray(mw_obs, dtype=np.float64)
        if self.control == "joint_delta":
            # The weld would fight the joint controller: the arm is driven by joint torques only.
            self.data.eq_active[self._weld_ids] = 0
            self._target = self.data.qpos[self._arm_qpos].copy()
        self.sim_faults.clear()
        self._faulted = None
        self._last_obs = self._get_obs()
        return self._last_obs, {"is_success": False}

    def step(
        self, action: np.ndarray
    ) -> tuple[np.ndarray | dict[str, np.ndarray], SupportsFloat, bool, bool, dict[str, Any]]:
        """Apply one action (5 physics substeps of 2.5 ms) and return the reward (``reward`` mode)."""
        action = np.asarray(action, dtype=np.float64)
        if action.shape != self.action_space.shape:
            raise ValueError(f"Expected an action of shape {self.action_space.shape}, got {action.shape}")
        if self._faulted is not None:
            raise RuntimeError(f"The last step ended in a simulator fault ({self._faulted}): call reset() first")
        action = np.clip(action, -1.0, 1.0)
        try:
            if self.control == "ee_delta":
                mw_obs, shaped, _, _, mw_info = self._mw.step(action)
            else:
                self._joint_step(action)
                mw = self._mw
                mw.curr_path_length += 1
                for site in mw._target_site_config:
                    mw._set_pos_site(*site)
                self._mujoco.mj_forward(self.model, self.data)
                mw_obs = np.clip(mw._get_obs(), mw.sawyer_observation_space.low, mw.sawyer_observation_space.high)
            fault = self.sim_faults.check()
        except self._mujoco.FatalError as exc:
            fault = f"MuJoCo error: {exc}"
        if fault is not None:
            return fault_step(self, fault)
        self._mw_obs = np.asarray(mw_obs, dtype=np.float64)
        if self.control == "joint_delta":
            # Meta-World's success tests depend on object poses only; the action enters its shaped reward
            # (the dense mode) in its own 4-d layout, of which only the gripper effort exists here.
            shaped, mw_info = self._mw.evaluate_state(self._mw_obs, np.array([0.0, 0.0, 0.0, action[-1]]))
        success = bool(mw_info["success"])
        self._last_obs = self._get_obs()
        if self.reward_mode == "dense":
            return self._last_obs, float(shaped), False, False, {"is_success": success}
        return self._last_obs, float(success), success, False, {"is_success": success}

    def _joint_step(self, action: np.ndarray) -> None:
        mujoco, model, data = self._mujoco, self.model, self.data
        q = data.qpos[self._arm_qpos]
        start = self._target
        target = start + action[:7] * self.max_joint_delta
        target = np.clip(target, q - self.max_tracking_error, q + self.max_tracking_error)
        target = np.clip(target, self._joint_low - self.joint_limit_margin, self._joint_high + self.joint_limit_margin)
        self._target = target
        data.ctrl[:] = (action[7], -action[7])
        n_sub = self._mw.frame_skip
        # The target moves at constant speed through the step (a ramp with velocity feed-forward), so the
        # arm tracks it without the lag of a step change.
        velocity = (target - start) / (n_sub * model.opt.timestep) if self.feedforward else np.zeros(7)
        for k in range(n_sub):
            mujoco.mj_step1(model, data)
            setpoint = start + (target - start) * ((k + 1) / n_sub) if self.feedforward else target
            q = data.qpos[self._arm_qpos]
            qvel = data.qvel[self._arm_dof]
            inertia = data.qM[self._arm_madr]
            # Critical damping per joint, less the joint's own passive damping.
            kd = np.maximum(0.0, 2.0 * np.sqrt(self.kp * inertia) - self._arm_damping)
            data.qfrc_applied[self._arm_dof] = (
                self.kp * (setpoint - q) + kd * (velocity - qvel) + data.qfrc_bias[self._arm_dof]
            )
            mujoco.mj_step2(model, data)
        mujoco.mj_rnePostConstraint(model, data)

    def close(self) -> None:
        """Free the renderers and the simulation."""
        self._close_renderer()
        self._mw.close()
        super().close()
