"""A sparse-reward robosuite 1.5 environment (Panda arm) with joint-delta control and pixel observations.

MuJoCo and robosuite are imported inside :class:`RobosuiteC2FEnv` so that importing :mod:`c2f_envs`
stays cheap.
"""

from __future__ import annotations

import logging
import sys
from collections.abc import Sequence
from typing import Any

import numpy as np

# Re-exported: these names were importable from here before c2f_envs.base held them.
from c2f_envs.base import CONTROL_MODES as CONTROL_MODES
from c2f_envs.base import OBS_MODES as OBS_MODES
from c2f_envs.base import PROPRIO_DIM as PROPRIO_DIM
from c2f_envs.base import PROPRIO_KEY as PROPRIO_KEY
from c2f_envs.base import REWARD_MODES as REWARD_MODES
from c2f_envs.base import C2FEnv, _valid_choice
from c2f_envs.base import SimFaultDetector as SimFaultDetector
from c2f_envs.base import fault_step as fault_step

#: robosuite environments of the suite (single Panda arm; Wipe and the two-arm tasks are left out).
RS_TASK_NAMES = (
    "Lift",
    "Stack",
    "Door",
    "PickPlaceCan",
    "NutAssemblyRound",
    "NutAssemblySquare",
)
#: Cameras of robosuite's single-arm scenes (``sideview`` is missing from the PickPlace scenes).
CAMERAS = ("agentview", "frontview", "birdview", "sideview", "robot0_robotview", "robot0_eye_in_hand")
#: Eef position (3) and quaternion (4, xyzw as robosuite gives it) follow the proprioceptive part.
EEF_DIM = 7
#: Width of the Panda gripper when fully open (two fingers of 4 cm travel each), for the opening in [0, 1].
_GRIPPER_TRAVEL = 0.08
#: Bound of the eef and object-state entries of the state observation (m, rad, or unitless).
_SCENE_BOUND = 10.0
_LOGGER_NAME = "robosuite_logs"


class _DropBelowError(logging.Filter):
    def filter(self, record: logging.LogRecord) -> bool:
        return record.levelno >= logging.ERROR


def _import_robosuite() -> Any:
    """Import robosuite without its import-time chatter.

    Importing robosuite logs warnings about a missing private macro file and optional packages, and every
    env creation logs the controller file it loads; none of them concern this suite. The logger is kept
    at WARNING afterwards so that robosuite's real warnings still show.
    """
    logger = logging.getLogger(_LOGGER_NAME)
    if "robosuite" not in sys.modules:
        quiet = _DropBelowError()
        logger.addFilter(quiet)
        try:
            import robosuite
        finally:
            logger.removeFilter(quiet)
    import robosuite

    logger.setLevel(logging.WARNING)
    return robosuite


def simplify_meshes(model: Any, cell: float) -> tuple[int, int]:
    """Coarsen the visual-only meshes of ``model`` in place by vertex clustering on a ``cell``-metre grid.

    Rendering robosuite's scenes on a CPU (llvmpipe) is bound by the ~170k triangles of the Panda and its
    mount, not by the image size: merging each mesh's vertices per grid cell and dropping the collapsed
    triangles cuts a frame's cost by 2-3x with no visible change at 84x84. Only meshes of geoms that never
    collide are touched (physics never reads their faces); vertices, normals and texture coordinates are
    kept, each face keeps its own corners' normal and texture indices, and the surviving faces are
    written to the front of the mesh's face block with ``mesh_facenum`` shortened. It must run before the
    renderer is created (the renderer uploads meshes once).

    :return: the number of faces of the touched meshes before and after.
    """
    import mujoco

    mesh_geoms: dict[int, list[int]] = {}
    for g in np.flatnonzero(model.geom_type == mujoco.mjtGeom.mjGEOM_MESH):
        mesh_geoms.setdefault(int(model.geom_dataid[g]), []).append(int(g))
    before = after = 0
    for mesh, geoms in mesh_geoms.items():
        if any(model.geom_contype[g] or model.geom_conaffinity[g] for g in geoms):
            continue
        vadr, vnum = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
        fadr, fnum = model.mesh_faceadr[mesh], model.mesh_facenum[mesh]
        faces = model.mesh_face[fadr : fadr + fnum]
        cells = np.floor(model.mesh_vert[vadr : vadr + vnum] / cell).astype(np.int64)
        _, first, cluster = np.unique(cells, axis=0, return_index=True, return_inverse=True)
        merged = first[cluster.reshape(-1)][faces]  # each vertex replaced by its cluster's first vertex
        keep = np.flatnonzero(
            (merged[:, 0] != merged[:, 1]) & (merged[:, 1] != merged[:, 2]) & (merged[:, 0] != merged[:, 2])
        )
        _, unique = np.unique(np.sort(merged[keep], axis=1), axis=0, return_index=True)
        keep = keep[np.sort(unique)]
        n = len(keep)
        normals = model.mesh_facenormal[fadr : fadr + fnum][keep]
        model.mesh_face[fadr : fadr + n] = merged[keep]
        model.mesh_facenormal[fadr : fadr + n] = normals
        if model.mesh_texcoordadr[mesh] >= 0:
            texcoords = model.mesh_facetexcoord[fadr : fadr + fnum][keep]
            model.mesh_facetexcoord[fadr : fadr + n] = texcoords
        model.mesh_facenum[mesh] = n
        before += int(fnum)
        after += n
    return before, after


def _controller_config(robosuite: Any, control: str) -> dict[str, Any]:
    """The composite controller config of the Panda: OSC_POSE (``ee_delta``) or absolute JOINT_POSITION."""
    from robosuite.controllers import load_composite_controller_config

    config = load_composite_controller_config(controller="BASIC", robot="Panda")
    arm = dict(config["body_parts"]["right"])
    if control == "joint_delta":
        # Stepping is done by this env in joint_delta mode; robosuite's controller only has to exist (and
        # accept absolute targets, should anything call it).
        arm.update(type="JOINT_POSITION", input_type="absolute", kp=1000, damping_ratio=1, qpos_limits=None)
        arm.pop("output_max", None)
        arm.pop("output_min", None)
    # Only the arm: the BASIC config also names parts the Panda lacks, and robosuite warns at every reset.
    config["body_parts"] = {"right": arm}
    return config


class RobosuiteC2FEnv(C2FEnv):
    """One robosuite task with the Panda arm, a sparse (or dense) reward, joint-delta or OSC control and pixels.

    Reward (``reward="sparse"``, the default) is ``1.0`` on the step the task succeeds (robosuite's
    ``_check_success``), which terminates the episode, and ``0.0`` otherwise. ``reward="dense"`` gives
    robosuite's staged shaped reward (``reward_shaping=True``, at most 1 per step) and never terminates:
    the time limit ends the episode. ``info["is_success"]`` is set on every step and on reset in both modes. Object
    placements and the arm's initial joint noise are drawn at every reset by robosuite's samplers from a
    generator seeded by this env's ``np_random``, so ``reset(seed=s)`` reproduces an episode start
    exactly. Resets are soft (robosuite's ``hard_reset=False``: 2-5 ms instead of a 1-3 s model rebuild).
    Time limits come from the registration (:data:`c2f_envs.tasks.RS_TASKS`), not from this class.

    :param task: robosuite environment name, one of :data:`RS_TASK_NAMES`.
    :param obs: ``"state"`` (default): a float32 vector ``[7 joint positions, gripper opening, eef
        position (3), eef quaternion (4), robosuite's object-state vector]``; ``"pixels"``: a Dict of one
        uint8 ``(image_size, image_size, 3)`` image per camera; ``"pixels+state"``: the same Dict plus
        ``"proprio"``, the 8-d float32 vector of joint positions and gripper opening.
    :param cameras: camera names for pixel observations (default ``("agentview",)``), from :data:`CAMERAS`
        (the PickPlace scenes have no ``sideview``).
    :param image_size: height and width of each image in pixels (default 84).
    :param render_mode: ``None`` or ``"rgb_array"`` (``render()`` returns the first camera's image).
    :param render_mesh_cell: grid cell (m) for coarsening the visual meshes before the first render (see
        :func:`simplify_meshes`); ``0`` renders the original meshes (2-3x slower on a CPU).
    :param reward: ``"sparse"`` (default) or ``"dense"`` (see above).
    :param control: ``"joint_delta"`` (default): 8-d action in [-1, 1], 7 arm joint-target deltas scaled
        by ``max_joint_delta`` rad and the gripper (+1 closes, -1 opens, at robosuite's gripper speed); the
        arm is driven by computed-torque PD control (robosuite's JOINT_POSITION law, gravity compensated,
        torques clipped to the Panda's actuator limits) towards accumulated joint targets. ``"ee_delta"``:
        robosuite's OSC_POSE controller, 7-d action (eef position delta of up to 5 cm, axis-angle rotation
        delta of up to 0.5 rad, gripper), robosuite's own stepping.
    :param max_joint_delta: largest joint-target change per step, in rad, for an action of magnitude 1.
    :param kp: stiffness of the joint PD law in 1/s^2 (the torque is ``M (kp e + kd de) + bias``, ``kd =
        2 sqrt(kp)``, critical damping).
    :param max_tracking_error: bound on ``|target - q|`` per joint in rad (anti wind-up when blocked).
    :param feedforward: move the PD set-point along a ramp through the step with the matching velocity
        feed-forward (default), instead of a step change at the start of the step.
    :param joint_limit_margin: how far (rad) a target may lie beyond a joint's range.

    A step whose simulation goes unstable (see :class:`c2f_envs.base.SimFaultDetector`; a
    ``mujoco.FatalError`` too) returns the previous observation, reward 0, ``truncated=True`` and
    ``info["sim_error"]`` (the cause), and resets the physics; the next call must be ``reset()``.
    ``n_sim_errors`` counts such steps.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(
        self,
        task: str,
        *,
        obs: str = "state",
        cameras: Sequence[str] | str = ("agentview",),
        image_size: int = 84,
        render_mode: str | None = None,
        render_mesh_cell: float = 0.008,
        reward: str = "sparse",
        control: str = "joint_delta",
        max_joint_delta: float = 0.05,
        kp: float = 1000.0,
        max_tracking_error: float = 0.25,
        feedforward: bool = True,
        joint_limit_margin: float = 0.0,
    ) -> None:
        _valid_choice("task", task, RS_TASK_NAMES)
        super().__init__(
            task=task,
            suite_options={"render_mesh_cell": render_mesh_cell},
            obs=obs,
            cameras=cameras,
            camera_choices=CAMERAS,
            image_size=image_size,
            render_mode=render_mode,
            reward=reward,
            control=control,
            max_joint_delta=max_joint_delta,
            kp=kp,
            max_tracking_error=max_tracking_error,
            feedforward=feedforward,
            joint_limit_margin=joint_limit_margin,
        )
        robosuite = _import_robosuite()
        self.kd = 2.0 * float(np.sqrt(kp))
        self.render_mesh_cell = float(render_mesh_cell)

        self._rs = robosuite.make(
            task,
            robots="Panda",
            controller_configs=_controller_config(robosuite, control),
            has_renderer=False,
            has_offscreen_renderer=False,
            use_camera_obs=False,
            use_object_obs=True,
            reward_shaping=reward == "dense",
            hard_reset=False,
            # Time limits belong to the TimeLimit wrapper of the registration.
            ignore_done=True,
            # robosuite draws some of the model at construction from its generator (Lift's cube size):
            # a fixed seed builds the same scene in every env, so that an episode replays in a fresh env.
            # Placements are drawn at each reset from the reseeded generator (see reset).
            seed=0,
        )
        self.model = self._rs.sim.model._model
        self.data = self._rs.sim.data._data
        scene_cameras = tuple(self.model.camera(i).name for i in range(self.model.ncam))
        for cam in self.cameras:
            _valid_choice(f"camera (of the {task} scene)", cam, tuple(c for c in CAMERAS if c in scene_cameras))

        robot = self._rs.robots[0]
        self._robot = robot
        self._gripper = robot.gripper["right"]
        self._arm_qpos = np.asarray(robot._ref_joint_pos_indexes)
        self._arm_dof = np.asarray(robot._ref_joint_vel_indexes)
        self._arm_act = np.asarray(robot._ref_arm_joint_actuator_indexes)
        self._grip_qpos = np.asarray(robot._ref_gripper_joint_pos_indexes["right"])
        self._grip_act = np.asarray(robot._ref_joint_gripper_actuator_indexes["right"])
        self._eef_site = int(robot.eef_site_id["right"])
        model = self.model
        self._torque_low = model.actuator_ctrlrange[self._arm_act, 0].copy()
        self._torque_high = model.actuator_ctrlrange[self._arm_act, 1].copy()
        grip_range = model.actuator_ctrlrange[self._grip_act]
        # robosuite's GRIP controller maps the gripper's [-1, 1] command onto the finger actuators' range.
        self._grip_bias = grip_range.mean(axis=1)
        self._grip_weight = 0.5 * (grip_range[:, 1] - grip_range[:, 0])
        joint_ids = np.asarray(robot._ref_joint_indexes)
        self._joint_low = model.jnt_range[joint_ids, 0].copy()
        self._joint_high = model.jnt_range[joint_ids, 1].copy()
        self._n_substeps = int(round(self._rs.control_timestep / self._rs.model_timestep))
        self._target = np.zeros(len(self._arm_qpos))
        self._mass = np.zeros((model.nv, model.nv))
        self._arm_block = np.ix_(self._arm_dof, self._arm_dof)
        self._scene_option: Any = None
        act_dim = len(self._arm_qpos) + 1 if control == "joint_delta" else int(self._rs.action_dim)

        self._rs.reset()
        object_dim = len(self._object_state())
        # Positions, quaternions, offsets and hinge angles of the scene all lie well within +-10.
        scene = np.full(EEF_DIM + object_dim, _SCENE_BOUND, dtype=np.float32)
        self._finish_init(act_dim, -scene, scene)

    # ------------------------------------------------------------------ rendering
    def _make_renderer(self) -> Any:
        # With anti-aliasing, shadows and reflections off, the mesh detail is most of a CPU frame's cost;
        # coarsened, like those, before the renderer uploads the model (soft resets keep the edit).
        if self.render_mesh_cell > 0:
            simplify_meshes(self.model, self.render_mesh_cell)
        renderer = super()._make_renderer()
        # Visual meshes only, as robosuite's own renderer draws them (group 0 holds the collision meshes).
        self._scene_option = self._mujoco.MjvOption()
        self._scene_option.geomgroup[0] = 0
        return renderer

    def _render_camera(self, camera: str) -> np.ndarray:
        # mujoco.Renderer returns rows top-down already; robosuite's own renderer returns them bottom-up
        # (its images need a [::-1]), which this env does not use.
        self._renderer.update_scene(self.data, camera=camera, scene_option=self._scene_option)
        return self._renderer.render()

    # ------------------------------------------------------------------ observations
    def _object_state(self) -> np.ndarray:
        rs = self._rs
        rs._update_observables(force=True)
        values = [
            np.atleast_1d(ob.obs)
            for ob in rs._observables.values()
            if ob.modality == "object" and ob.is_enabled() and ob.is_active()
        ]
        return np.concatenate(values).astype(np.float64) if values else np.zeros(0)

    def _gripper_opening(self) -> float:
        fingers = self.data.qpos[self._grip_qpos]
        return (fingers[0] - fingers[1]) / _GRIPPER_TRAVEL

    def _scene_state(self) -> np.ndarray:
        return np.concatenate([self.eef_position, self._eef_quat(), self._object_state()])

    def _eef_quat(self) -> np.ndarray:
        quat = np.zeros(4)
        self._mujoco.mju_mat2Quat(quat, self.data.site_xmat[self._eef_site])
        return np.roll(quat, -1)  # MuJoCo's wxyz to robosuite's xyzw

    @property
    def robosuite_env(self) -> Any:
        """The wrapped robosuite environment (for scripted experts and inspection)."""
        return self._rs

    @property
    def eef_position(self) -> np.ndarray:
        """World position of the gripper's grip site (between the fingertips)."""
        return self.data.site_xpos[self._eef_site].copy()

    @property
    def eef_rotation(self) -> np.ndarray:
        """World rotation matrix (3x3) of the grip site."""
        return self.data.site_xmat[self._eef_site].reshape(3, 3).copy()

    def eef_jacobian(self) -> np.ndarray:
        """The grip site's 6x7 Jacobian (translation rows, then rotation) with respect to the arm joints."""
        jacp = np.zeros((3, self.model.nv))
        jacr = np.zeros((3, self.model.nv))
        self._mujoco.mj_jacSite(self.model, self.data, jacp, jacr, self._eef_site)
        return np.vstack([jacp[:, self._arm_dof], jacr[:, self._arm_dof]])

    @property
    def joint_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper limits of the 7 arm joints (rad)."""
        return self._joint_low.copy(), self._joint_high.copy()

    # ------------------------------------------------------------------ gym API
    def _reset_sim(self) -> None:
        # Placements and the initial joint noise: robosuite's samplers and robot reset share the env's
        # Generator object, reseeded in place from np_random.
        child = np.random.default_rng(self.np_random.integers(2**63))
        self._rs.rng.bit_generator.state = child.bit_generator.state
        self._rs.reset()
        self._target = self.data.qpos[self._arm_qpos].copy()

    def _physics_step(self, action: np.ndarray) -> None:
        """One step at 20 Hz (25 physics steps of 2 ms): robosuite's own (``ee_delta``) or the joint controller's."""
        if self.control == "ee_delta":
            self._rs.step(action)
        else:
            self._joint_step(action)

    def _evaluate(self, action: np.ndarray, outcome: Any) -> bool:
        return bool(self._rs._check_success())

    def _shaped_reward(self, action: np.ndarray) -> float:
        # robosuite's staged, shaped reward of the task (reward_shaping=True, scaled to at most 1 per step).
        return float(self._rs.reward(action))

    def _joint_step(self, action: np.ndarray) -> None:
        # robosuite's own step runs its controller stack in Python at every 2 ms substep (~75% of a step);
        # this loop applies the same computed-torque law directly, 3-4x faster.
        # The gripper command moves robosuite's gripper state (its speed per step), as its GRIP controller does.
        grip = self._gripper.format_action(action[7:8])
        self.data.ctrl[self._grip_act] = self._grip_bias + self._grip_weight * grip
        self._drive_arm(action)
        self._rs.timestep += 1
        self._rs.cur_time += self._rs.control_timestep

    def _apply_arm_torque(self, setpoint: np.ndarray, velocity: np.ndarray) -> None:
        # robosuite's JOINT_POSITION law: torque = M (kp e + kd de) + bias, clipped to the actuators' range.
        data, arm = self.data, self._arm_dof
        accel = self.kp * (setpoint - data.qpos[self._arm_qpos]) + self.kd * (velocity - data.qvel[arm])
        self._mujoco.mj_fullM(self.model, self._mass, data.qM)
        torque = self._mass[self._arm_block] @ accel + data.qfrc_bias[arm]
        # np.minimum/maximum: np.clip costs more than the physics on 7-vectors.
        data.ctrl[self._arm_act] = np.minimum(np.maximum(torque, self._torque_low), self._torque_high)

    def _close_sim(self) -> None:
        self._rs.close()
