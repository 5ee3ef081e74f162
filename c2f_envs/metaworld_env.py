"""A sparse-reward Meta-World v3 environment with joint-delta control and pixel observations.

MuJoCo and Meta-World are imported inside :class:`MetaWorldC2FEnv` so that importing :mod:`c2f_envs`
stays cheap.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from typing import Any

import numpy as np

# The shared names are re-exported: they were defined here before c2f_envs.base held them.
from c2f_envs.base import CONTROL_MODES as CONTROL_MODES
from c2f_envs.base import MAX_CONSTRAINT_FORCE as MAX_CONSTRAINT_FORCE
from c2f_envs.base import MAX_SPEED as MAX_SPEED
from c2f_envs.base import OBS_MODES as OBS_MODES
from c2f_envs.base import PROPRIO_DIM as PROPRIO_DIM
from c2f_envs.base import PROPRIO_KEY as PROPRIO_KEY
from c2f_envs.base import REWARD_MODES as REWARD_MODES
from c2f_envs.base import SIM_FAULT_WARNINGS as SIM_FAULT_WARNINGS
from c2f_envs.base import C2FEnv, _valid_choice
from c2f_envs.base import SimFaultDetector as SimFaultDetector
from c2f_envs.base import fault_step as fault_step

#: Cameras of the Meta-World scene.
CAMERAS = ("corner", "corner2", "corner3", "corner4", "topview", "behindGripper", "gripperPOV")
#: Cameras whose images MuJoCo renders upside down in Meta-World's scene: flipped back to upright.
_ROTATED_CAMERAS = frozenset({"corner", "corner2", "corner3", "corner4"})
ARM_JOINTS = tuple(f"right_j{i}" for i in range(7))
MW_OBS_DIM = 39


class MetaWorldC2FEnv(C2FEnv):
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
    :param reward: ``"sparse"`` (default) or ``"dense"`` (see above; :data:`~c2f_envs.base.REWARD_MODES`).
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
        super().__init__(
            task=task,
            control=control,
            obs=obs,
            cameras=cameras,
            camera_choices=CAMERAS,
            image_size=image_size,
            render_mode=render_mode,
            max_joint_delta=max_joint_delta,
            kp=kp,
            max_tracking_error=max_tracking_error,
            feedforward=feedforward,
            joint_limit_margin=joint_limit_margin,
            reward=reward,
        )
        from metaworld.env_dict import ALL_V3_ENVIRONMENTS

        _valid_choice("task", task, tuple(ALL_V3_ENVIRONMENTS))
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
        self._n_substeps = int(mw.frame_skip)
        self._target = np.zeros(len(ARM_JOINTS))
        self._mw_obs = np.zeros(MW_OBS_DIM)
        self._shaped = 0.0  # Meta-World's shaped reward of the last step (the dense mode)
        mw_space = mw.sawyer_observation_space
        self._finish_init(PROPRIO_DIM if control == "joint_delta" else 4, mw_space.low, mw_space.high)

    # ------------------------------------------------------------------ rendering
    def _render_camera(self, camera: str) -> np.ndarray:
        self._renderer.update_scene(self.data, camera=camera)
        img = self._renderer.render()
        if camera in _ROTATED_CAMERAS:
            img = img[::-1, ::-1]
        return np.ascontiguousarray(img)

    # ------------------------------------------------------------------ observations
    def _gripper_opening(self) -> np.ndarray:
        # Meta-World's gripper reading: finger distance normalised to [0, 1] (1 = fully open).
        return self._mw_obs[3:4]

    def _scene_state(self) -> np.ndarray:
        return self._mw_obs

    def expert_observation(self) -> np.ndarray:
        """The 39-d Meta-World observation of the current state, the input of Meta-World's scripted policies."""
        return self._mw_obs.copy()

    # ------------------------------------------------------------------ gym API
    def _reset_sim(self) -> None:
        # Object and goal positions are drawn from the task's own random ranges with this env's np_random.
        self._mw.np_random = self.np_random
        # Meta-World's reset moves the hand to its start through the mocap weld (on after mj_resetData).
        mw_obs, _ = self._mw.reset()
        self._mw_obs = np.asarray(mw_obs, dtype=np.float64)
        if self.control == "joint_delta":
            # The weld would fight the joint controller: the arm is driven by joint torques only.
            self.data.eq_active[self._weld_ids] = 0
            self._target = self.data.qpos[self._arm_qpos].copy()

    def _physics_step(self, action: np.ndarray) -> tuple[Any, Any]:
        """One step of 5 physics substeps of 2.5 ms: Meta-World's own (``ee_delta``) or the joint controller's.

        :return: Meta-World's observation after the step, and for ``ee_delta`` its reward and info.
        """
        if self.control == "ee_delta":
            mw_obs, shaped, _, _, mw_info = self._mw.step(action)
            return mw_obs, (shaped, mw_info)
        self._joint_step(action)
        mw = self._mw
        mw.curr_path_length += 1
        for site in mw._target_site_config:
            mw._set_pos_site(*site)
        self._mujoco.mj_forward(self.model, self.data)
        return np.clip(mw._get_obs(), mw.sawyer_observation_space.low, mw.sawyer_observation_space.high), None

    def _evaluate(self, action: np.ndarray, outcome: tuple[Any, Any]) -> bool:
        mw_obs, evaluation = outcome
        self._mw_obs = np.asarray(mw_obs, dtype=np.float64)
        if self.control == "joint_delta":
            # Meta-World's success tests depend on object poses only; the action enters its shaped reward
            # (the dense mode) in its own 4-d layout, of which only the gripper effort exists here.
            evaluation = self._mw.evaluate_state(self._mw_obs, np.array([0.0, 0.0, 0.0, action[-1]]))
        self._shaped, mw_info = evaluation
        return bool(mw_info["success"])

    def _shaped_reward(self, action: np.ndarray) -> float:
        return float(self._shaped)

    def _joint_step(self, action: np.ndarray) -> None:
        self.data.ctrl[:] = (action[7], -action[7])
        self._drive_arm(action)
        self._mujoco.mj_rnePostConstraint(self.model, self.data)

    def _apply_arm_torque(self, setpoint: np.ndarray, velocity: np.ndarray) -> None:
        # PD torques towards the set-point, plus gravity and Coriolis compensation (qfrc_bias).
        data, arm = self.data, self._arm_dof
        q = data.qpos[self._arm_qpos]
        inertia = data.qM[self._arm_madr]
        # Critical damping per joint, less the joint's own passive damping.
        kd = np.maximum(0.0, 2.0 * np.sqrt(self.kp * inertia) - self._arm_damping)
        data.qfrc_applied[arm] = self.kp * (setpoint - q) + kd * (velocity - data.qvel[arm]) + data.qfrc_bias[arm]

    def _close_sim(self) -> None:
        self._mw.close()
