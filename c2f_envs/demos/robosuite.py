"""Scripted experts for the robosuite tasks of the suite (robosuite ships none).

Each expert is a sequence of phases planned in task space (approach, grasp, lift, carry, place, release /
grasp the handle, press, pull), with goals recomputed every step from the simulator's object poses. A
phase's goal pose (grip-site position, gripper pointing down with a yaw, gripper command) is turned into
an action of the env's own control mode:

* ``joint_delta``: one damped-least-squares differential-IK step from the current joint *targets* (the
  forward kinematics of the targets, not of the measured joints, so the tracking lag of the PD
  controller is not integrated into the targets), with a null-space pull towards the start posture;
  the action is the change of the targets in units of ``max_joint_delta``.
* ``ee_delta``: the position and axis-angle orientation error of the measured grip site, in units of
  robosuite's OSC limits (5 cm, 0.5 rad per step) and scaled up by :data:`OSC_GAIN` (the OSC reaches
  only part of a commanded delta within one step).

The expert acts in the env itself, so the recorded actions are genuine actions of that env and replay
exactly from the episode's reset seed (MuJoCo is deterministic).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Any

import numpy as np

from c2f_envs.demos import Perturbation, hold_action

#: Grip-site rotation with the gripper pointing straight down at yaw 0 (columns: site x, y, z in the
#: world): the Panda's start pose in robosuite, with the fingers closing along the world y axis.
_R_DOWN = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
#: robosuite's OSC_POSE limits per step for an action of 1 (``output_max`` of the default config).
_OSC_POS, _OSC_ROT = 0.05, 0.5
#: OSC moves the arm by only a fraction of a commanded delta within one 50 ms step (its goal is relative
#: to the measured pose): the ee_delta expert asks for this many times the planned step.
OSC_GAIN = 3.0

Goal = tuple[np.ndarray, np.ndarray]
Actions = Iterator[np.ndarray]


def _rz(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _axis_rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation matrix of ``angle`` about the unit vector ``axis`` (Rodrigues)."""
    k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    return np.eye(3) + np.sin(angle) * k + (1.0 - np.cos(angle)) * (k @ k)


def down(yaw: float) -> np.ndarray:
    """Grip-site rotation with the gripper pointing down, turned by ``yaw`` about the world z axis."""
    return _rz(yaw) @ _R_DOWN


def _yaw_of(quat_wxyz: np.ndarray) -> float:
    """Rotation about the world z axis of a body that stays upright (MuJoCo's wxyz quaternion)."""
    w, x, y, z = quat_wxyz
    return float(np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)))


def _wrap(angle: float, period: float) -> float:
    """``angle`` shifted by multiples of ``period`` into ``[-period / 2, period / 2)``."""
    return float((angle + period / 2.0) % period - period / 2.0)


def _clip_norm(v: np.ndarray, limit: float) -> np.ndarray:
    n = float(np.linalg.norm(v))
    return v if n <= limit else v * (limit / n)


def _rotation_error(target: np.ndarray, current: np.ndarray) -> np.ndarray:
    """Axis-angle vector (world frame) of the rotation taking ``current`` to ``target``."""
    import mujoco

    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, (target @ current.T).reshape(-1))
    vel = np.zeros(3)
    mujoco.mju_quat2Vel(vel, quat, 1.0)
    return vel


class Arm:
    """Turns goal poses of the grip site into actions of a :class:`~c2f_envs.robosuite_env.RobosuiteC2FEnv`.

    :param env: the unwrapped env.
    :param max_speed: largest grip-site displacement planned per step (m).
    :param max_turn: largest rotation planned per step (rad).
    :param damping: damping of the least-squares IK (m); keeps steps bounded near singularities.
    :param posture_gain: fraction of the distance to the start posture recovered per step in the
        Jacobian's null space (joint_delta only).
    """

    def __init__(
        self,
        env: Any,
        max_speed: float = 0.015,
        max_turn: float = 0.1,
        damping: float = 0.05,
        posture_gain: float = 0.05,
    ) -> None:
        import mujoco

        self._mujoco = mujoco
        self.env = env
        self.max_speed = max_speed
        self.max_turn = max_turn
        self.damping = damping
        self.posture_gain = posture_gain
        self._kin = mujoco.MjData(env.model)
        self._arm_qpos = env._arm_qpos
        self._arm_dof = env._arm_dof
        self._site = env._eef_site
        self._low, self._high = env.joint_limits
        self.rest = env.joint_positions
        #: ee_delta only: multiples of the planned translation and rotation steps sent to the OSC.
        self.osc_gain = OSC_GAIN
        self.osc_turn_gain = OSC_GAIN

    def reset(self) -> None:
        """Take the current joint positions as the posture to stay near (call after ``env.reset``)."""
        self.rest = self.env.joint_positions
        self.osc_gain = self.osc_turn_gain = OSC_GAIN

    # -------------------------------------------------------------- poses
    @property
    def position(self) -> np.ndarray:
        """Measured grip-site position."""
        return self.env.eef_position

    @property
    def rotation(self) -> np.ndarray:
        """Measured grip-site rotation matrix."""
        return self.env.eef_rotation

    @property
    def yaw(self) -> float:
        """Measured yaw of the grip site about the world z axis (0 at the start pose)."""
        x_axis = self.env.eef_rotation[:, 0]
        return float(np.arctan2(-x_axis[0], x_axis[1]))

    def finger_yaw(self, object_yaw: float, symmetry: float) -> float:
        """The gripper yaw nearest to the current one that closes the fingers along an object axis.

        :param object_yaw: yaw of the object axis the fingers should close along (the fingers close
            along the world y axis at yaw 0).
        :param symmetry: the object's rotational symmetry about z (``pi / 2`` for a cube, ``pi`` for a bar).
        """
        return self.yaw + _wrap(object_yaw - np.pi / 2 - self.yaw, symmetry)

    def feasible_turn(self, turns: np.ndarray) -> float:
        """The smallest of the candidate yaw ``turns`` (rad) that the wrist can make within its joint range.

        With the gripper pointing down, turning it by ``t`` about the world z axis moves the last joint by
        about ``-t``; a candidate is feasible if that keeps the joint 0.2 rad inside its limits.
        """
        wrist = self.env.joint_positions[-1]
        order = np.argsort(np.abs(turns))
        for t in np.asarray(turns)[order]:
            if self._low[-1] + 0.2 < wrist - t < self._high[-1] - 0.2:
                return float(t)
        return float(np.asarray(turns)[order[0]])

    def error(self, goal: Goal) -> tuple[float, float]:
        """Distance (m) and rotation angle (rad) from the measured grip-site pose to ``goal``."""
        position, rotation = goal
        return float(np.linalg.norm(position - self.position)), float(
            np.linalg.norm(_rotation_error(rotation, self.rotation))
        )

    # -------------------------------------------------------------- actions
    def action(self, goal: Goal, grip: float) -> np.ndarray:
        """One step of the env's control mode towards the grip-site pose ``goal``, with a gripper command."""
        position, rotation = goal
        if self.env.control == "ee_delta":
            dp = _clip_norm(position - self.position, self.max_speed)
            dr = _clip_norm(_rotation_error(rotation, self.rotation), self.max_turn)
            command = np.concatenate([self.osc_gain * dp / _OSC_POS, self.osc_turn_gain * dr / _OSC_ROT])
            return np.clip(np.append(command, grip), -1.0, 1.0).astype(np.float32)
        return np.append(self._joint_delta(position, rotation), grip).astype(np.float32)

    def _joint_delta(self, goal: np.ndarray, rotation: np.ndarray) -> np.ndarray:
        mujoco, env, kin = self._mujoco, self.env, self._kin
        target = env.joint_targets
        kin.qpos[:] = env.data.qpos
        kin.qpos[self._arm_qpos] = target
        mujoco.mj_kinematics(env.model, kin)
        mujoco.mj_comPos(env.model, kin)
        position = kin.site_xpos[self._site]
        current = kin.site_xmat[self._site].reshape(3, 3)
        error = np.concatenate(
            [_clip_norm(goal - position, self.max_speed), _clip_norm(_rotation_error(rotation, current), self.max_turn)]
        )
        jacp = np.zeros((3, env.model.nv))
        jacr = np.zeros((3, env.model.nv))
        mujoco.mj_jacSite(env.model, kin, jacp, jacr, self._site)
        jac = np.vstack([jacp[:, self._arm_dof], jacr[:, self._arm_dof]])
        inv = jac.T @ np.linalg.inv(jac @ jac.T + self.damping**2 * np.eye(6))
        dq = inv @ error
        # Secondary task: drift back towards the start posture without disturbing the grip-site motion.
        null = np.eye(len(target)) - inv @ jac
        dq += null @ (self.posture_gain * (self.rest - target))
        dq = np.clip(target + dq, self._low + 0.02, self._high - 0.02) - target
        peak = float(np.abs(dq).max())
        if peak > env.max_joint_delta:
            dq *= env.max_joint_delta / peak
        return dq / env.max_joint_delta

    # -------------------------------------------------------------- phases
    def move(
        self,
        goal: Callable[[], Goal],
        grip: float,
        tol: float = 0.01,
        rot_tol: float = 0.1,
        max_steps: int = 80,
        patience: int = 15,
    ) -> Actions:
        """Actions towards ``goal()`` (re-evaluated every step) until the grip site is there.

        Ends early when the error (distance plus 0.1 m per rad of rotation) has not shrunk by 1 mm for
        ``patience`` steps (blocked, or at the end of the arm's reach), and after ``max_steps`` at most.
        """
        best, since = np.inf, 0
        for _ in range(max_steps):
            target = goal()
            distance, angle = self.error(target)
            if distance < tol and angle < rot_tol:
                return
            # Progress in position and orientation together (0.1 rad counts as 1 cm).
            progress = distance + 0.1 * angle
            if progress < best - 0.001:
                best, since = progress, 0
            else:
                since += 1
                if since > patience:
                    return
            yield self.action(target, grip)

    def hold(self, goal: Callable[[], Goal], grip: float, steps: int) -> Actions:
        """``steps`` actions towards ``goal()`` (e.g. while the gripper closes)."""
        for _ in range(steps):
            yield self.action(goal(), grip)

    def turn(self, joint: int, lead: float, grip: float, until: Callable[[], bool], max_steps: int) -> Actions:
        """Carry a grasped handle round a hinge joint of the scene.

        The goal is the grip-site pose at the start, turned about the joint's axis by the angle the joint
        has turned since, plus ``lead`` rad: tied to the joint's angle, so a slipping grasp does not make
        the goal run away.

        :param joint: MuJoCo id of the hinge joint.
        :param until: stop condition, checked before each step.
        """
        data = self.env.data
        adr = self.env.model.jnt_qposadr[joint]
        start_angle = float(data.qpos[adr])
        point, axis = data.xanchor[joint].copy(), data.xaxis[joint].copy()
        position, rotation = self.position, self.rotation
        for _ in range(max_steps):
            if until():
                return
            rot = _axis_rotation(axis, float(data.qpos[adr]) - start_angle + lead)
            yield self.action((point + rot @ (position - point), rot @ rotation), grip)


OPEN, CLOSE = -1.0, 1.0
#: Steps for the Panda gripper to close or open fully (robosuite moves its command by 0.2 per step).
GRIP_STEPS = 10


def _pick(arm: Arm, grasp: Callable[[], Goal], approach: np.ndarray | None = None) -> Actions:
    """Approach the grasp pose from ``approach`` (default 8 cm above), move in, close the gripper."""
    offset = np.array([0.0, 0.0, 0.08]) if approach is None else approach
    rotation = grasp()[1]  # fixed at the start: the goal position follows the object if it moves
    yield from arm.move(lambda: (grasp()[0] + offset, rotation), OPEN, tol=0.02, max_steps=100)
    yield from arm.move(lambda: (grasp()[0] + offset, rotation), OPEN, tol=0.008, rot_tol=0.05, max_steps=30)
    yield from arm.move(lambda: (grasp()[0], rotation), OPEN, tol=0.005, rot_tol=0.05, max_steps=60)
    yield from arm.hold(lambda: (grasp()[0], rotation), CLOSE, GRIP_STEPS)


def _place(
    arm: Arm,
    offset: Callable[[], np.ndarray],
    carry_height: float,
    lower_tol: float = 0.006,
    turn: Callable[[], float] | None = None,
) -> Actions:
    """Carry a grasped object to a place goal, release it and back off upwards.

    :param offset: the grip-site displacement that brings the object to its place pose (re-evaluated
        every step from the object's measured pose, so that a slipped grasp is corrected).
    :param carry_height: grip-site height of the transfer.
    :param turn: the yaw (rad) still to turn the object by for its place pose (re-evaluated every step);
        ``None`` keeps the gripper's yaw.
    """
    fixed = arm.rotation

    def rotation() -> np.ndarray:
        # A nearby goal, so that the shortest rotation to it runs the way the (possibly > pi) turn goes.
        return fixed if turn is None else down(arm.yaw + float(np.clip(turn(), -0.5, 0.5)))

    start = arm.position
    yield from arm.move(lambda: (np.array([start[0], start[1], carry_height]), fixed), CLOSE, tol=0.02)

    def above() -> Goal:
        goal = arm.position + offset()
        return np.array([goal[0], goal[1], carry_height]), rotation()

    yield from arm.move(above, CLOSE, tol=0.02, max_steps=120)
    yield from arm.move(above, CLOSE, tol=0.004, rot_tol=0.03, max_steps=40)
    yield from arm.move(lambda: (arm.position + offset(), rotation()), CLOSE, tol=lower_tol, max_steps=80)
    goal = arm.position.copy()
    final = arm.rotation
    yield from arm.hold(lambda: (goal, final), OPEN, GRIP_STEPS)
    up = goal + np.array([0.0, 0.0, 0.12])
    yield from arm.move(lambda: (up, final), OPEN, tol=0.01, max_steps=60)


def _half_height(env: Any, body_id: int) -> float:
    """Largest half-height of the body's box or cylinder geoms."""
    import mujoco

    heights = []
    for g in np.flatnonzero(env.model.geom_bodyid == body_id):
        size = env.model.geom_size[g]
        heights.append(size[1] if env.model.geom_type[g] == mujoco.mjtGeom.mjGEOM_CYLINDER else size[2])
    return float(max(heights))


def _lift_expert(env: Any, arm: Arm) -> Actions:
    rs = env.robosuite_env
    body = rs.cube_body_id

    def grasp() -> Goal:
        return env.data.xpos[body].copy(), down(arm.finger_yaw(_yaw_of(env.data.xquat[body]), np.pi / 2))

    yield from _pick(arm, grasp)
    up = arm.position + np.array([0.0, 0.0, 0.15])
    rotation = arm.rotation
    yield from arm.move(lambda: (up, rotation), CLOSE, tol=0.01, max_steps=60)


def _stack_expert(env: Any, arm: Arm) -> Actions:
    rs = env.robosuite_env
    a_id, b_id = rs.cubeA_body_id, rs.cubeB_body_id
    half_a, half_b = _half_height(env, a_id), _half_height(env, b_id)

    def grasp() -> Goal:
        return env.data.xpos[a_id].copy(), down(arm.finger_yaw(_yaw_of(env.data.xquat[a_id]), np.pi / 2))

    def offset() -> np.ndarray:
        # cubeA centred on cubeB, 3 mm above its top face.
        return env.data.xpos[b_id] + np.array([0.0, 0.0, half_b + half_a + 0.003]) - env.data.xpos[a_id]

    yield from _pick(arm, grasp)
    yield from _place(arm, offset, env.data.xpos[b_id][2] + half_b + 2 * half_a + 0.06)


def _pick_place_expert(env: Any, arm: Arm) -> Actions:
    rs = env.robosuite_env
    body = rs.obj_body_id[rs.objects[rs.object_id].name]
    # The target bin's quadrant, near its corner closest to the robot: its centre lies at the edge of
    # the Panda's reach.
    low = rs.target_bin_placements[rs.object_id][:2] - rs.bin_size[:2] / 4
    goal = np.array([low[0] + 0.05, low[1] + 0.07, rs.bin2_pos[2]])
    rest_height = float(env.data.xpos[body][2] - rs.bin1_pos[2])

    def grasp() -> Goal:
        return env.data.xpos[body].copy(), down(arm.yaw)

    def offset() -> np.ndarray:
        # Object 3 cm above where it would rest in the target bin.
        return goal + np.array([0.0, 0.0, rest_height + 0.03]) - env.data.xpos[body]

    yield from _pick(arm, grasp)
    yield from _place(arm, offset, carry_height=rs.bin2_pos[2] + 0.22, lower_tol=0.01)


def _nut_expert(env: Any, arm: Arm) -> Actions:
    rs = env.robosuite_env
    nut = rs.nuts[rs.nut_id]
    body = rs.obj_body_id[nut.name]
    handle = env.model.site(nut.important_sites["handle"]).id
    peg = rs.peg1_body_id if rs.nut_id == 0 else rs.peg2_body_id
    peg_top = float(env.data.xpos[peg][2] + _half_height(env, peg))

    def grasp() -> Goal:
        # Fingers across the handle bar (along the nut's y axis).
        yaw = arm.finger_yaw(_yaw_of(env.data.xquat[body]) + np.pi / 2, np.pi)
        return env.data.site_xpos[handle].copy(), down(yaw)

    def offset() -> np.ndarray:
        # Nut centre on the peg axis with its ring around the peg's top, then released to slide down.
        return np.array([*env.data.xpos[peg][:2], peg_top - 0.02]) - env.data.xpos[body]

    # Turn the nut so that its handle points back at the robot (within 60 degrees): with the handle on the
    # far side, the grip site would have to reach 6 cm past the peg, beyond the Panda's reach. The round
    # nut can take any yaw on its peg, the square one every quarter turn (its peg is axis-aligned).
    base = env.data.xpos[env.model.body(rs.robots[0].robot_model.root_body).id]
    toward_robot = float(np.arctan2(*(base[:2] - env.data.xpos[peg][:2])[::-1]))

    def turn() -> float:
        handle_yaw = _yaw_of(env.data.xquat[body])  # the handle lies along the nut's x axis
        off = _wrap(handle_yaw - toward_robot, 2 * np.pi)
        if nut.name == "SquareNut":
            aligned = _wrap(-handle_yaw, np.pi / 2)
            turns = aligned + np.pi / 2 * np.arange(-4, 5)
            turns = turns[np.abs([_wrap(off + t, 2 * np.pi) for t in turns]) <= np.pi / 4 + 1e-6]
        else:
            nearest = float(np.clip(off, -np.pi / 3, np.pi / 3)) - off
            turns = nearest + 2 * np.pi * np.arange(-1, 2)
        return arm.feasible_turn(turns)

    yield from _pick(arm, grasp)
    # A nut held by its handle swings when the OSC turns it fast (ee_delta): turn at the planned rate.
    arm.osc_turn_gain = 1.0
    yield from _place(arm, offset, carry_height=peg_top + 0.06, lower_tol=0.004, turn=turn)


#: Latch angle (rad) the Door expert turns the lever to before pulling: the latch clears the frame only
#: past ~1.0-1.2 rad (measured by holding the latch at fixed angles and pushing the door).
DOOR_LATCH_OPEN = 1.3


def _door_expert(env: Any, arm: Arm) -> Actions:
    rs = env.robosuite_env
    hinge, latch = (env.model.joint(name).id for name in rs.door.joints[:2])
    hinge_adr, latch_adr = env.model.jnt_qposadr[hinge], env.model.jnt_qposadr[latch]
    handle = rs.door_handle_site_id
    # A side grasp: the gripper points at the door along the latch axis (the door's normal), its fingers
    # closing vertically round the lever's tip. From above, the hand (~20 cm wide along its fingers)
    # would hit the door: the lever stands only ~8 cm off the door's face.
    into_door = env.data.xaxis[latch].copy()
    fingers = np.array([0.0, 0.0, -1.0])
    rotation = np.column_stack([fingers, np.cross(into_door, fingers), into_door])

    def grasp() -> Goal:
        return env.data.site_xpos[handle].copy(), rotation

    yield from _pick(arm, grasp, approach=-0.08 * into_door)
    # Turn the lever down (rolling the wrist with it) until the latch clears, then pull the door open
    # round its hinge; the clamp's friction holds the lever while the door swings.
    yield from arm.turn(latch, 0.15, CLOSE, lambda: env.data.qpos[latch_adr] > DOOR_LATCH_OPEN, max_steps=60)
    yield from arm.turn(hinge, 0.1, CLOSE, lambda: env.data.qpos[hinge_adr] > 0.32, max_steps=120)


#: The scripted expert of each robosuite task: a generator of actions given the env and an Arm.
EXPERTS: dict[str, Callable[[Any, Arm], Actions]] = {
    "Lift": _lift_expert,
    "Stack": _stack_expert,
    "Door": _door_expert,
    "PickPlaceCan": _pick_place_expert,
    "NutAssemblyRound": _nut_expert,
    "NutAssemblySquare": _nut_expert,
}


class RobosuitePlanner:
    """Runs a task's scripted expert in a state-only copy of an env; same interface as the Meta-World planner.

    :param base: the unwrapped env whose task and controller settings are copied.
    :param limit: the episode's step limit.
    """

    def __init__(self, base: Any, limit: int) -> None:
        from c2f_envs.robosuite_env import RobosuiteC2FEnv

        if base.task not in EXPERTS:
            raise ValueError(f"No scripted expert for {base.task}; experts exist for {', '.join(EXPERTS)}")
        self.limit = limit
        self.expert = EXPERTS[base.task]
        # The planning copy runs the sparse task: its termination on success is the planner's success signal.
        kwargs: dict[str, Any] = {**base.init_kwargs, "obs": "state", "render_mode": None, "reward": "sparse"}
        self.env = RobosuiteC2FEnv(**kwargs)
        self.arm = Arm(self.env)

    def _run(self, seed: int, perturb: Perturbation | None) -> tuple[np.ndarray, bool]:
        """The expert's actions from ``reset(seed=seed)``, each through ``perturb`` (if any) before its step.

        Without ``perturb`` the run stops when the expert's phases end; with it, the expert holds still
        from then on (:func:`~c2f_envs.demos.hold_action`) up to the time limit.

        :return: the actions and whether the task succeeded
        """
        self.env.reset(seed=seed)
        self.arm.reset()
        actions: list[np.ndarray] = []
        expert = self.expert(self.env, self.arm)
        last = None
        while len(actions) < self.limit:
            action = next(expert, None)
            if action is None:
                if perturb is None or last is None:
                    break
                action = hold_action(last)
            last = action
            if perturb is not None:
                action = perturb(action)
            _, _, terminated, truncated, _ = self.env.step(action)
            actions.append(action)
            if terminated or truncated:
                return np.stack(actions), bool(terminated)
        if not actions:  # the expert had nothing to do
            space: Any = self.env.action_space
            return np.zeros((0, *space.shape), np.float32), False
        return np.stack(actions), False

    def plan(self, seed: int) -> np.ndarray | None:
        """Actions that solve the task from ``reset(seed=seed)`` in the env's control mode, or ``None``."""
        actions, success = self._run(seed, None)
        return actions if success else None

    def rollout(self, seed: int, perturb: Perturbation) -> np.ndarray:
        """The expert's actions from ``reset(seed=seed)``, each passed through ``perturb`` before its step.

        The phases re-plan from the simulator's state every step, so the expert reacts to what the
        perturbed actions did; the run goes on to the time limit or the end of the episode.
        """
        return self._run(seed, perturb)[0]

    def close(self) -> None:
        self.env.close()
