"""The simulated robot: a UR5-like 6-DoF arm with a two-finger gripper on a table, in MuJoCo.

The scene is one MJCF model built here. End-effector deltas are executed the way the paper's
robot executes them: the commanded tool pose is turned into joint targets by inverse
kinematics (damped least squares on MuJoCo's Jacobians, within joint limits), and the arm is
driven there by position actuators through straight-line Cartesian waypoints while the physics
runs, so it pushes objects and stops at contacts instead of passing through them.

Frames follow the paper's Appendix C: x points away from the operator (forward), y to the
left, z up; the tool points down at the home pose. Rotations follow the lookup table's signs:
positive roll tips the tool to the left (right-handed about x), negative pitch tilts it up
(towards forward), and positive yaw and positive gripper rotation both turn the tool
clockwise seen from above (so at the home pose they are the same motion, which is what the
8D -> 7D fold of ``lerobot_clip_rt.vocabulary`` relies on). A grasp holds an object rigidly once the
closing fingers contain it (a simplification of friction grasping; pushing stays physical).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

ARM_JOINTS = ("shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3")
HOME_TCP = np.array([0.45, 0.0, 0.25])
HOME_ROTATION = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
"""Tool frame at home: fingers open along world y, tool z (approach) pointing down."""
WORKSPACE_LOW = np.array([0.2, -0.4, 0.015])
WORKSPACE_HIGH = np.array([0.75, 0.4, 0.45])
"""The box the tool centre point may be commanded into (metres)."""
FINGER_OPEN = 0.04
CUPS, DICE, PLATES = 3, 3, 2
CUP_RADIUS, CUP_HALF_HEIGHT = 0.028, 0.045
DIE_HALF = 0.02
PLATE_RADIUS, PLATE_HALF_HEIGHT = 0.07, 0.004
WAYPOINT_SPACING = 0.02
SUBSTEPS_PER_WAYPOINT = 12
MAX_SETTLE_SUBSTEPS = 150


def _object_bodies() -> str:
    bodies = []
    for i in range(CUPS):
        bodies.append(
            f'<body name="cup{i}" pos="{3 + i} 3 -0.6"><freejoint/>'
            f'<geom name="cup{i}" type="cylinder" size="{CUP_RADIUS} {CUP_HALF_HEIGHT}" mass="0.08" '
            f'friction="1.0 0.01 0.001" rgba="1 0 0 1"/></body>'
        )
    for i in range(DICE):
        bodies.append(
            f'<body name="dice{i}" pos="{3 + i} 4 -0.6"><freejoint/>'
            f'<geom name="dice{i}" type="box" size="{DIE_HALF} {DIE_HALF} {DIE_HALF}" mass="0.05" '
            f'friction="0.6 0.01 0.001" rgba="0 0 1 1"/></body>'
        )
    for i in range(PLATES):
        bodies.append(
            f'<body name="plate{i}" pos="{3 + i} 5 -0.6"><freejoint/>'
            f'<geom name="plate{i}" type="cylinder" size="{PLATE_RADIUS} {PLATE_HALF_HEIGHT}" mass="2.0" '
            f'friction="1.0 0.01 0.001" rgba="1 1 0 1"/></body>'
        )
    return "\n".join(bodies)


def _finger(name: str, side: int) -> str:
    """One finger: a pad sliding along the tool x axis, outwards on its own side when opening."""
    return (
        f'<body name="{name}" pos="0 0 0.055" gravcomp="1">'
        f'<joint name="{name}" type="slide" axis="{side} 0 0" range="0 {FINGER_OPEN}" damping="5"/>'
        f'<geom type="box" size="0.006 0.012 0.04" pos="{0.006 * side} 0 0.04" rgba="0.85 0.85 0.85 1" '
        f'mass="0.05" friction="1.5 0.01 0.001"/></body>'
    )


def scene_xml(width: int, height: int) -> str:
    """The MJCF of the table, arm, gripper, object pool and the fixed camera."""
    return f"""
<mujoco model="clip_rt_tabletop">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" gravity="0 0 -9.81" integrator="implicitfast"/>
  <visual><global offwidth="{width}" offheight="{height}"/><quality shadowsize="1024"/></visual>
  <default>
    <joint damping="60" armature="0.05"/>
    <position kp="1500" forcerange="-400 400"/>
    <geom condim="4" solref="0.004 1"/>
  </default>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.82 0.82 0.8" rgb2="0.76 0.76 0.74" width="256"
             height="256"/>
    <material name="table" texture="grid" texrepeat="6 6"/>
    <material name="arm" rgba="0.55 0.6 0.65 1"/>
    <material name="dark" rgba="0.15 0.15 0.17 1"/>
  </asset>
  <worldbody>
    <light pos="0.3 0.4 1.6" dir="0 -0.2 -1" diffuse="0.8 0.8 0.8" castshadow="true"/>
    <light pos="-0.5 -0.5 1.2" dir="0.4 0.3 -1" diffuse="0.3 0.3 0.3" castshadow="false"/>
    <geom name="floor" type="plane" size="10 10 0.1" pos="0 0 -0.7" rgba="0.3 0.3 0.3 1"/>
    <geom name="table" type="box" size="0.55 0.6 0.02" pos="0.35 0 -0.02" material="table"/>
    <body name="view_target" pos="0.45 0 0.05"/>
    <camera name="front" pos="-0.1 0.45 0.75" mode="targetbody" target="view_target" fovy="45"/>
    <body name="base" pos="0 0 0">
      <geom type="cylinder" size="0.065 0.045" pos="0 0 0.045" material="dark"/>
      <body name="shoulder" pos="0 0 0.089" gravcomp="1">
        <joint name="shoulder_pan" axis="0 0 1" range="-3.1416 3.1416"/>
        <geom type="cylinder" size="0.06 0.06" quat="0.7071 0.7071 0 0" material="arm" mass="3.7"/>
        <body name="upper_arm" pos="0 0.136 0" gravcomp="1">
          <joint name="shoulder_lift" axis="0 1 0" range="-3.1416 3.1416"/>
          <geom type="capsule" fromto="0 0 0 0 0 0.425" size="0.05" material="arm" mass="8.4"/>
          <body name="forearm" pos="0 -0.12 0.425" gravcomp="1">
            <joint name="elbow" axis="0 1 0" range="-3.0 3.0"/>
            <geom type="capsule" fromto="0 0 0 0 0 0.392" size="0.04" material="arm" mass="2.3"/>
            <body name="wrist1" pos="0 0 0.392" gravcomp="1">
              <joint name="wrist_1" axis="0 1 0" range="-3.1416 3.1416"/>
              <geom type="cylinder" size="0.038 0.04" pos="0 0.05 0" quat="0.7071 0.7071 0 0" material="arm"
                    mass="1.2"/>
              <body name="wrist2" pos="0 0.093 0" gravcomp="1">
                <joint name="wrist_2" axis="0 0 1" range="-3.1416 3.1416"/>
                <geom type="cylinder" size="0.038 0.04" pos="0 0 0.05" material="arm" mass="1.2"/>
                <body name="wrist3" pos="0 0 0.095" gravcomp="1">
                  <joint name="wrist_3" axis="0 1 0" range="-6.2832 6.2832"/>
                  <geom type="cylinder" size="0.035 0.02" pos="0 0.06 0" quat="0.7071 0.7071 0 0"
                        material="dark" mass="0.2"/>
                  <body name="gripper" pos="0 0.082 0" quat="0.7071 -0.7071 0 0" gravcomp="1">
                    <geom type="box" size="0.05 0.02 0.025" pos="0 0 0.03" material="dark" mass="0.4"/>
                    <site name="tcp" pos="0 0 0.13" size="0.005" rgba="1 0 0 0"/>
                    {_finger("finger_left", 1)}
                    {_finger("finger_right", -1)}
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
    {_object_bodies()}
  </worldbody>
  <contact>
    <exclude body1="base" body2="shoulder"/>
    <exclude body1="shoulder" body2="upper_arm"/>
    <exclude body1="upper_arm" body2="forearm"/>
    <exclude body1="forearm" body2="wrist1"/>
    <exclude body1="wrist1" body2="wrist2"/>
    <exclude body1="wrist2" body2="wrist3"/>
    <exclude body1="wrist3" body2="gripper"/>
    <exclude body1="gripper" body2="finger_left"/>
    <exclude body1="gripper" body2="finger_right"/>
    <exclude body1="finger_left" body2="finger_right"/>
  </contact>
  <actuator>
    {"".join(f'<position name="{j}" joint="{j}"/>' for j in ARM_JOINTS)}
    <position name="finger_left" joint="finger_left" kp="300" forcerange="-40 40"/>
    <position name="finger_right" joint="finger_right" kp="300" forcerange="-40 40"/>
  </actuator>
</mujoco>
"""


@dataclass
class MoveResult:
    """What happened to one commanded end-effector delta."""

    clipped: bool
    """The workspace box shortened the commanded motion."""
    executed_translation: np.ndarray
    """The translation actually commanded after clipping (what a recording should store)."""
    reached_error: float
    """Distance (m) between the commanded and the reached tool position after settling."""


class TabletopRobot:
    """MuJoCo model and data of the scene, with pose-level control of the arm and gripper."""

    def __init__(self, width: int = 128, height: int = 128):
        self.model = mujoco.MjModel.from_xml_string(scene_xml(width, height))
        self.data = mujoco.MjData(self.model)
        self._ik_data = mujoco.MjData(self.model)
        self.arm_qpos = np.array([self.model.joint(j).qposadr[0] for j in ARM_JOINTS])
        self.arm_dofs = np.array([self.model.joint(j).dofadr[0] for j in ARM_JOINTS])
        self.limits = np.array([self.model.joint(j).range for j in ARM_JOINTS])
        self.finger_qpos = np.array([self.model.joint(f).qposadr[0] for f in ("finger_left", "finger_right")])
        self.tcp = self.model.site("tcp").id
        self.gripper_body = self.model.body("gripper").id
        self.home_joints = self._solve_home()
        self.attached: str | None = None
        self._attach_offset = np.eye(4)
        self.gripper_open = True

    # ------------------------------------------------------------------------------ state

    def tcp_pose(self, data: mujoco.MjData | None = None) -> tuple[np.ndarray, np.ndarray]:
        data = self.data if data is None else data
        return data.site_xpos[self.tcp].copy(), data.site_xmat[self.tcp].reshape(3, 3).copy()

    def body_pose(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        body = self.data.body(name)
        return body.xpos.copy(), body.xmat.reshape(3, 3).copy()

    def set_body_pose(self, name: str, position: np.ndarray, quat_wxyz: np.ndarray | None = None) -> None:
        joint = self.model.body(name).jntadr[0]
        adr = self.model.jnt_qposadr[joint]
        self.data.qpos[adr : adr + 3] = position
        self.data.qpos[adr + 3 : adr + 7] = (1, 0, 0, 0) if quat_wxyz is None else quat_wxyz
        self.data.qvel[self.model.jnt_dofadr[joint] : self.model.jnt_dofadr[joint] + 6] = 0

    def finger_opening(self) -> float:
        return float(self.data.qpos[self.finger_qpos].sum())

    # ------------------------------------------------------------------------------ control

    def reset(self) -> None:
        if self.attached is not None:
            self._set_collisions(self.attached, True)
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[self.arm_qpos] = self.home_joints
        self.data.qpos[self.finger_qpos] = FINGER_OPEN
        self.data.ctrl[:6] = self.home_joints
        self.data.ctrl[6:] = FINGER_OPEN
        self.attached = None
        self.gripper_open = True
        mujoco.mj_forward(self.model, self.data)

    def settle(self, substeps: int = MAX_SETTLE_SUBSTEPS) -> None:
        """Step the physics until nothing moves (or ``substeps`` have passed)."""
        for i in range(substeps):
            self._physics_step()
            if i > 10 and np.abs(self.data.qvel).max() < 1e-3:
                break

    def move(self, delta_position: np.ndarray, roll_pitch_yaw: np.ndarray, gripper_rotation: float) -> MoveResult:
        """Execute one end-effector delta: world-frame translation and roll/pitch/yaw, tool-axis turn."""
        roll, pitch, yaw = roll_pitch_yaw
        delta_rotation = Rotation.from_euler("xyz", [roll, pitch, -yaw])
        position, rotation = self.tcp_pose()
        target = np.clip(position + delta_position, WORKSPACE_LOW, WORKSPACE_HIGH)
        clipped = not np.allclose(target, position + delta_position, atol=1e-4)
        target_rotation = (
            delta_rotation * Rotation.from_matrix(rotation) * Rotation.from_rotvec([0, 0, gripper_rotation])
        ).as_matrix()
        steps = max(1, int(np.ceil(np.linalg.norm(target - position) / WAYPOINT_SPACING)))
        steps = max(steps, int(np.ceil((delta_rotation.magnitude() + abs(gripper_rotation)) / 0.2)))
        joints = self.data.qpos[self.arm_qpos].copy()
        start = Rotation.from_matrix(rotation)
        turn = Rotation.from_matrix(target_rotation) * start.inv()
        for k in range(1, steps + 1):
            fraction = k / steps
            waypoint_rotation = (Rotation.from_rotvec(turn.as_rotvec() * fraction) * start).as_matrix()
            joints = self.solve_ik(position + (target - position) * fraction, waypoint_rotation, joints)
            self.data.ctrl[:6] = joints
            for _ in range(SUBSTEPS_PER_WAYPOINT):
                self._physics_step()
        self.settle()
        reached, _ = self.tcp_pose()
        return MoveResult(
            clipped=clipped,
            executed_translation=target - position,
            reached_error=float(np.linalg.norm(reached - target)),
        )

    def set_gripper(self, open_: bool, graspable: list[str]) -> None:
        """Open or close the fingers; closing on an object between them grasps it.

        A grasped object follows the gripper rigidly and stops colliding until it is released,
        so the fingers hold it without squeezing the arm off its target.
        """
        self.gripper_open = open_
        if open_:
            if self.attached is not None:
                self._set_collisions(self.attached, True)
            self.attached = None
            self.data.ctrl[6:] = FINGER_OPEN
        elif self.attached is None:
            mujoco.mj_forward(self.model, self.data)
            self.attached = self._object_between_fingers(graspable)
            self.data.ctrl[6:] = 0.0
            if self.attached is not None:
                self._set_collisions(self.attached, False)
                self.data.ctrl[6:] = min(FINGER_OPEN, float(self.model.geom(self.attached).size[0]))
                self._attach_offset = np.linalg.inv(self._pose_matrix(*self._gripper_pose())) @ self._pose_matrix(
                    *self.body_pose(self.attached)
                )
        self.settle(60)

    def set_in_scene(self, body: str, in_scene: bool) -> None:
        """Objects of the pool that an episode does not use float, collision-free, out of view."""
        self.model.body_gravcomp[self.model.body(body).id] = 0.0 if in_scene else 1.0
        self._set_collisions(body, in_scene)
        if not in_scene:
            self.set_body_pose(body, self.model.body(body).pos)

    def _set_collisions(self, body: str, enabled: bool) -> None:
        geom = self.model.geom(body).id
        self.model.geom_contype[geom] = self.model.geom_conaffinity[geom] = int(enabled)

    def _object_between_fingers(self, names: list[str]) -> str | None:
        position, rotation = self.tcp_pose()
        best, best_distance = None, np.inf
        for name in names:
            local = rotation.T @ (self.body_pose(name)[0] - position)
            # Between the finger pads: across the opening (x), the pad width (y) and pad height (z).
            if abs(local[0]) < FINGER_OPEN + 0.01 and abs(local[1]) < 0.03 and -0.07 < local[2] < 0.03:
                distance = np.linalg.norm(local)
                if distance < best_distance:
                    best, best_distance = name, distance
        return best

    # ------------------------------------------------------------------------------ internals

    def _gripper_pose(self) -> tuple[np.ndarray, np.ndarray]:
        return self.data.xpos[self.gripper_body].copy(), self.data.xmat[self.gripper_body].reshape(3, 3).copy()

    @staticmethod
    def _pose_matrix(position: np.ndarray, rotation: np.ndarray) -> np.ndarray:
        pose = np.eye(4)
        pose[:3, :3], pose[:3, 3] = rotation, position
        return pose

    def _physics_step(self) -> None:
        mujoco.mj_step(self.model, self.data)
        if self.attached is not None:
            mujoco.mj_kinematics(self.model, self.data)
            pose = self._pose_matrix(*self._gripper_pose()) @ self._attach_offset
            quat = np.empty(4)
            mujoco.mju_mat2Quat(quat, pose[:3, :3].ravel())
            self.set_body_pose(self.attached, pose[:3, 3], quat)

    def solve_ik(
        self, position: np.ndarray, rotation: np.ndarray, seed: np.ndarray, iterations: int = 60
    ) -> np.ndarray:
        """Joint angles placing the tool at (position, rotation), by damped least squares.

        Starts from ``seed`` and stays within the joint limits. Returns the best solution found.
        """
        data = self._ik_data
        data.qpos[:] = self.data.qpos
        q = seed.copy()
        jac_position = np.zeros((3, self.model.nv))
        jac_rotation = np.zeros((3, self.model.nv))
        damping = 1e-4
        for _ in range(iterations):
            data.qpos[self.arm_qpos] = q
            mujoco.mj_kinematics(self.model, data)
            mujoco.mj_comPos(self.model, data)
            current_position, current_rotation = self.tcp_pose(data)
            error = np.concatenate(
                [position - current_position, Rotation.from_matrix(rotation @ current_rotation.T).as_rotvec() * 0.3]
            )
            if np.linalg.norm(error[:3]) < 1e-4 and np.linalg.norm(error[3:]) < 3e-4:
                break
            mujoco.mj_jacSite(self.model, data, jac_position, jac_rotation, self.tcp)
            jacobian = np.vstack([jac_position[:, self.arm_dofs], 0.3 * jac_rotation[:, self.arm_dofs]])
            step = jacobian.T @ np.linalg.solve(jacobian @ jacobian.T + damping * np.eye(6), error)
            q = np.clip(q + step, self.limits[:, 0], self.limits[:, 1])
        return q

    def _solve_home(self) -> np.ndarray:
        """Home joints: tool at HOME_TCP pointing down, elbow up (seeded like a UR5's home)."""
        seed = np.array([-0.25, -0.1, 1.8, -0.13, -1.5708, 2.9])
        mujoco.mj_forward(self.model, self.data)
        return self.solve_ik(HOME_TCP, HOME_ROTATION, seed, iterations=300)
