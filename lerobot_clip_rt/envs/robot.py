"""The simulated robot: a UR5-like 6-DoF arm with a two-finger gripper on a table, in MuJoCo.

The scene is one MJCF model (``lerobot_clip_rt.envs.scene``). End-effector deltas are executed the way the paper's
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
closing fingers contain it (a simplification of friction grasping; pushing stays physical), and
a held door handle turns its door on its hinge to follow the hand.
"""

from __future__ import annotations

import atexit
import os
import weakref
from dataclasses import dataclass

if not os.environ.get("DISPLAY"):  # headless: render offscreen through EGL (MuJoCo reads it when imported)
    os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from lerobot_clip_rt.envs.scene import (
    ARM_JOINTS,
    FINGER_OPEN,
    HINGED_HANDLES,
    HOUSING_CLOSED_RGBA,
    HOUSING_OPEN_RGBA,
    INK_MARKS,
    SHADOW_MAP_SIZE,
    WORKSPACE_HIGH,
    WORKSPACE_LOW,
    scene_xml,
)

HOME_TCP = np.array([0.45, 0.0, 0.25])
HOME_ROTATION = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
"""Tool frame at home: fingers open along world y, tool z (approach) pointing down."""
WAYPOINT_SPACING = 0.02
SUBSTEPS_PER_WAYPOINT = 12
JOINT_WAYPOINT_RAD = 0.05
"""Largest joint change between the waypoints of a joint-space move."""
MAX_SETTLE_SUBSTEPS = 150
HIDDEN_GROUP = 3
"""Geom group of what is not on the table; MuJoCo's renderer draws groups 0-2 by default."""
SHEET_GRASP_COS = np.cos(np.radians(25))
"""A sheet is held when its thin axis is within 25 degrees of the fingers' opening axis."""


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
        # IK runs on the arm alone: the same kinematic chain without the object pool, whose free
        # bodies would make every one of its forward-kinematics passes several times dearer.
        self._ik_model = mujoco.MjModel.from_xml_string(scene_xml(width, height, objects=False))
        self._ik_data = mujoco.MjData(self._ik_model)
        self._ik_qpos = np.array([self._ik_model.joint(j).qposadr[0] for j in ARM_JOINTS])
        self._ik_dofs = np.array([self._ik_model.joint(j).dofadr[0] for j in ARM_JOINTS])
        self._ik_tcp = self._ik_model.site("tcp").id
        self.arm_qpos = np.array([self.model.joint(j).qposadr[0] for j in ARM_JOINTS])
        self.arm_dofs = np.array([self.model.joint(j).dofadr[0] for j in ARM_JOINTS])
        self.limits = np.array([self.model.joint(j).range for j in ARM_JOINTS])
        self.finger_qpos = np.array([self.model.joint(f).qposadr[0] for f in ("finger_left", "finger_right")])
        self.tcp = self.model.site("tcp").id
        self.gripper_body = self.model.body("gripper").id
        self._hand_bodies = {self.gripper_body, self.model.body("finger_left").id, self.model.body("finger_right").id}
        self.home_joints = self._solve_home()
        self.attached: str | None = None
        self.held_handle: str | None = None
        """A door handle (``HINGED_HANDLES``) in the closed fingers: its door follows the hand."""
        self._attach_offset = np.eye(4)
        self.gripper_open = True
        self._housing = self.model.geom("gripper_housing").id
        self._ink = np.array([self.model.geom(f"ink{i}").id for i in range(INK_MARKS)])
        self._decals = np.array([*self._ink, self.model.geom("circle").id, self.model.geom("square").id])
        self._decals_hidden = self.model.geom_pos[self._decals].copy()
        self.ink_used = 0
        self._renderers: dict[tuple[int, int], mujoco.Renderer] = {}
        # Freed when the robot is collected, and at exit before MuJoCo's own exit hook terminates
        # EGL (registered below, after it); left to Renderer.__del__ they end a command that never
        # closed its robot with "Exception ignored ... EGLError" noise.
        self._free_renderers = weakref.finalize(self, _close_renderers, self._renderers)

    def camera_image(self, size: tuple[int, int]) -> np.ndarray:
        """The fixed camera's current view, (height, width) -> (H, W, 3) uint8."""
        if size not in self._renderers:
            # The shadow map is read when a renderer is made: about four texels per image pixel
            # look as the scene's 1024 do (0.2 grey levels apart on average at 96 px), and a 96 px
            # frame renders in 13 ms instead of 21 on Mesa's CPU GL.
            self.model.vis.quality.shadowsize = min(SHADOW_MAP_SIZE, 1 << (4 * max(size) - 1).bit_length())
            first = not self._renderers
            self._renderers[size] = mujoco.Renderer(self.model, *size)
            if first:  # after MuJoCo's eglTerminate, registered with its first context: exit hooks run LIFO
                atexit.register(self._free_renderers)
        renderer = self._renderers[size]
        renderer.update_scene(self.data, camera="front")
        return renderer.render().copy()

    def close(self) -> None:
        """Free the renderers (their GL contexts)."""
        _close_renderers(self._renderers)

    # ------------------------------------------------------------------------------ state

    def tcp_pose(self) -> tuple[np.ndarray, np.ndarray]:
        return self.data.site_xpos[self.tcp].copy(), self.data.site_xmat[self.tcp].reshape(3, 3).copy()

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

    def touches_unheld_object(self) -> bool:
        """Whether the gripper or a finger touches an object (not the arm, the table, or what the
        hand holds: a grasped object, a door by its handle)."""
        ignored = {self.model.body("base").id, 0}
        if self.attached is not None:
            ignored.add(self.model.body(self.attached).rootid[0])
        if self.held_handle is not None:
            ignored.add(self.model.body_rootid[self.model.geom(self.held_handle).bodyid[0]])
        for contact in self.data.contact[: self.data.ncon]:
            first, second = self.model.geom_bodyid[[contact.geom1, contact.geom2]]
            for mine, other in ((first, second), (second, first)):
                if mine in self._hand_bodies and self.model.body_rootid[other] not in ignored:
                    return True
        return False

    # ------------------------------------------------------------------------------ control

    def reset(self) -> None:
        if self.attached is not None:
            self._set_collisions(self.attached, True)
        self._release_handle()
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[self.arm_qpos] = self.home_joints
        self.data.qpos[self.finger_qpos] = FINGER_OPEN
        self.data.ctrl[:6] = self.home_joints
        self.data.ctrl[6:] = FINGER_OPEN
        self.attached = None
        self._set_gripper_state(open_=True)
        self.model.geom_pos[self._decals] = self._decals_hidden
        self.model.geom_group[self._decals] = HIDDEN_GROUP
        self.ink_used = 0
        mujoco.mj_forward(self.model, self.data)

    def add_ink(
        self,
        position: np.ndarray,
        rgba: tuple[float, float, float, float],
        half_size: tuple[float, float] = (0.012, 0.012),
        yaw: float = 0.0,
    ) -> int:
        """Leave a flat mark centred at ``position``: a stamp's square print, or a marker's stroke (a
        long thin box turned by ``yaw``). The oldest mark is reused once all are out. Returns its geom."""
        geom = int(self._ink[self.ink_used % INK_MARKS])
        self.model.geom_size[geom, :2] = half_size
        self.model.geom_quat[geom] = (np.cos(yaw / 2), 0, 0, np.sin(yaw / 2))
        self.show_decal(geom, position, rgba)
        self.ink_used += 1
        return geom

    def set_food_visible(self, visible: bool) -> None:
        """Show or hide the food drawn in the scoop's tray (the pellets it pours are bodies of their own)."""
        for i in range(3):
            self.model.geom_rgba[self.model.geom(f"scoop_food{i}").id, 3] = float(visible)

    def hide_decal(self, geom: int | str) -> None:
        """Take a decal off the table (wiped ink)."""
        geom = self.model.geom(geom).id
        self.model.geom_pos[geom] = self._decals_hidden[np.flatnonzero(self._decals == geom)[0]]
        self.model.geom_group[geom] = HIDDEN_GROUP
        mujoco.mj_kinematics(self.model, self.data)

    def show_decal(self, geom: int | str, position: np.ndarray, rgba: tuple[float, float, float, float]) -> None:
        """Put a visual-only flat geom of the scene (an ink mark, a shape printed on the whiteboard) at
        ``position``; every reset takes them all off the table again."""
        geom = self.model.geom(geom).id
        self.model.geom_pos[geom] = position
        self.model.geom_rgba[geom] = rgba
        self.model.geom_group[geom] = 0
        mujoco.mj_kinematics(self.model, self.data)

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

    def move_joints(self, target: np.ndarray) -> None:
        """Drive the arm joints (radians) to ``target`` along a straight line in joint space."""
        target = np.clip(target, self.limits[:, 0], self.limits[:, 1])
        start = self.data.qpos[self.arm_qpos].copy()
        steps = max(1, int(np.ceil(np.abs(target - start).max() / JOINT_WAYPOINT_RAD)))
        for k in range(1, steps + 1):
            self.data.ctrl[:6] = start + (target - start) * k / steps
            for _ in range(SUBSTEPS_PER_WAYPOINT):
                self._physics_step()
        self.settle()

    def set_gripper(self, open_: bool, graspable: list[str]) -> None:
        """Open or close the fingers; closing on an object between them grasps it.

        A grasped object follows the gripper rigidly and stops colliding until it is released,
        so the fingers hold it without squeezing the arm off its target.
        """
        self._set_gripper_state(open_)
        if open_:
            if self.attached is not None:
                self._set_collisions(self.attached, True)
            self.attached = None
            self._release_handle()
            self.data.ctrl[6:] = FINGER_OPEN
        elif self.attached is None and self.held_handle is None:
            mujoco.mj_forward(self.model, self.data)
            self.attached = self._object_between_fingers(graspable)
            self.data.ctrl[6:] = 0.0
            if self.attached is None:
                self._grasp_handle()
            else:
                self._set_collisions(self.attached, False)
                self.data.ctrl[6:] = min(FINGER_OPEN, float(self.model.geom(self.attached).size[0]))
                self._attach_offset = np.linalg.inv(self._pose_matrix(*self._gripper_pose())) @ self._pose_matrix(
                    *self.body_pose(self.attached)
                )
        self.settle(60)

    def _set_gripper_state(self, open_: bool) -> None:
        """Record the command and show it: the housing lights up while closed (see ``HOUSING_OPEN_RGBA``)."""
        self.gripper_open = open_
        self.model.geom_rgba[self._housing] = HOUSING_OPEN_RGBA if open_ else HOUSING_CLOSED_RGBA

    def _grasp_handle(self) -> None:
        """Hold a door handle that lies between the fingers: the door stops colliding (as a grasped
        object does) and turns on its hinge to follow the hand (``_physics_step``)."""
        for handle, joint in HINGED_HANDLES.items():
            if self._between_fingers(self.data.geom_xpos[self.model.geom(handle).id]):
                self.held_handle = handle
                self._door_collisions(joint, enabled=False)
                self.data.ctrl[6:] = float(self.model.geom(handle).size[0])
                return

    def _release_handle(self) -> None:
        if self.held_handle is not None:
            self._door_collisions(HINGED_HANDLES[self.held_handle], enabled=True)
        self.held_handle = None

    def _door_collisions(self, joint: str, enabled: bool) -> None:
        self._set_geom_collisions(np.flatnonzero(self.model.geom_bodyid == self.model.joint(joint).bodyid[0]), enabled)

    def _turn_door_to_hand(self) -> None:
        """Set the held handle's door to the hinge angle that brings the handle nearest the tool."""
        joint = self.model.joint(HINGED_HANDLES[self.held_handle])
        door = joint.bodyid[0]
        hinge, frame = self.data.xpos[door], self.data.xmat[door].reshape(3, 3)
        axis = frame @ joint.axis
        handle = self.data.geom_xpos[self.model.geom(self.held_handle).id] - hinge
        tool = self.tcp_pose()[0] - hinge
        # Signed angle about the hinge axis from the handle's direction to the tool's.
        turn = np.arctan2(axis @ np.cross(handle, tool), handle @ tool - (axis @ handle) * (axis @ tool))
        angle = np.clip(self.data.qpos[joint.qposadr[0]] + turn, *joint.range)
        self.data.qpos[joint.qposadr[0]] = angle
        self.data.qvel[joint.dofadr[0]] = 0.0
        mujoco.mj_kinematics(self.model, self.data)

    def set_in_scene(self, body: str, in_scene: bool) -> None:
        """Objects of the pool that an episode does not use float, collision-free, out of view and
        out of the renderer's geom groups (it draws groups 0-2: drawing the whole pool costs 15%)."""
        self.model.body_gravcomp[self._parts_of(body)] = 0.0 if in_scene else 1.0
        self.model.geom_group[self._geoms_of(body)] = 0 if in_scene else HIDDEN_GROUP
        self._set_collisions(body, in_scene)
        if not in_scene:
            self.set_body_pose(body, self.model.body(body).pos)

    def set_color(self, body: str, rgba: tuple[float, float, float, float]) -> None:
        self.model.geom_rgba[self._geoms_of(body)] = rgba

    def _parts_of(self, body: str) -> np.ndarray:
        """The body and the bodies attached to it (a laptop's lid)."""
        return np.flatnonzero(self.model.body_rootid == self.model.body(body).id)

    def _geoms_of(self, body: str) -> np.ndarray:
        return np.flatnonzero(np.isin(self.model.geom_bodyid, self._parts_of(body)))

    def heading(self, name: str) -> np.ndarray:
        """The body's x axis, levelled and of unit length: where a car or a laptop points."""
        level = self.body_pose(name)[1][:, 0] * np.array([1, 1, 0])
        return level / np.linalg.norm(level)

    def turn_body(self, name: str, yaw: float) -> None:
        """Turn a free body about the vertical to ``yaw`` where it stands (before the physics runs)."""
        adr = self.model.jnt_qposadr[self.model.body(name).jntadr[0]]
        self.data.qpos[adr + 3 : adr + 7] = (np.cos(yaw / 2), 0, 0, np.sin(yaw / 2))

    def set_body_velocity(self, name: str, linear: np.ndarray) -> None:
        """Set a free body's linear velocity (world frame); it keeps no angular velocity."""
        dof = self.model.jnt_dofadr[self.model.body(name).jntadr[0]]
        self.data.qvel[dof : dof + 3] = linear
        self.data.qvel[dof + 3 : dof + 6] = 0

    def set_joint_spring(self, joint: str, stiffness: float, rest: float) -> None:
        """Make a joint a spring towards ``rest`` (radians for a hinge)."""
        self.model.jnt_stiffness[self.model.joint(joint).id] = stiffness
        self.model.qpos_spring[self.model.joint(joint).qposadr[0]] = rest

    def joint_position(self, joint: str) -> float:
        return float(self.data.qpos[self.model.joint(joint).qposadr[0]])

    def set_joint_position(self, joint: str, value: float) -> None:
        self.data.qpos[self.model.joint(joint).qposadr[0]] = value
        self.data.qvel[self.model.joint(joint).dofadr[0]] = 0.0

    def _set_collisions(self, body: str, enabled: bool) -> None:
        self._set_geom_collisions(self._geoms_of(body), enabled)

    def _set_geom_collisions(self, geoms: np.ndarray, enabled: bool) -> None:
        self.model.geom_contype[geoms] = self.model.geom_conaffinity[geoms] = int(enabled)

    def _between_fingers(self, point: np.ndarray) -> bool:
        """Whether ``point`` lies between the finger pads: across the opening (tool x), within the
        pad width (y) and the pad height (z)."""
        position, rotation = self.tcp_pose()
        local = rotation.T @ (point - position)
        return abs(local[0]) < FINGER_OPEN + 0.01 and abs(local[1]) < 0.03 and -0.07 < local[2] < 0.03

    def _object_between_fingers(self, names: list[str]) -> str | None:
        position, rotation = self.tcp_pose()
        best, best_distance = None, np.inf
        for name in names:
            centre = self.body_pose(name)[0]
            if self._between_fingers(centre) and self._fingers_close_on(name, rotation[:, 0]):
                distance = np.linalg.norm(centre - position)
                if distance < best_distance:
                    best, best_distance = name, distance
        return best

    def _fingers_close_on(self, name: str, opening_axis: np.ndarray) -> bool:
        """Whether closing fingers hold the object: it must fit between the open fingers, and a
        sheet (a box much thinner one way, such as a tissue) only across its thin side."""
        geom = self.model.geom(name)
        axes = self.body_pose(name)[1]
        along = np.abs(axes.T @ opening_axis)  # |cos| between the opening and each body axis
        size = geom.size
        if geom.type[0] == mujoco.mjtGeom.mjGEOM_CYLINDER:
            half_width = size[0] * np.sqrt(max(0.0, 1 - along[2] ** 2)) + size[1] * along[2]
        else:
            half_width = float(along @ size)
        if half_width > FINGER_OPEN:
            return False
        thinnest = int(np.argmin(size))
        is_sheet = geom.type[0] == mujoco.mjtGeom.mjGEOM_BOX and size[thinnest] < 0.2 * size.max()
        return not is_sheet or along[thinnest] > SHEET_GRASP_COS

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
        if self.held_handle is not None:
            self._turn_door_to_hand()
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
        model, data = self._ik_model, self._ik_data
        q = seed.copy()
        jac_position = np.zeros((3, model.nv))
        jac_rotation = np.zeros((3, model.nv))
        damping = 1e-4
        for _ in range(iterations):
            data.qpos[self._ik_qpos] = q
            mujoco.mj_kinematics(model, data)
            mujoco.mj_comPos(model, data)
            current_position = data.site_xpos[self._ik_tcp]
            current_rotation = data.site_xmat[self._ik_tcp].reshape(3, 3)
            error = np.concatenate(
                [position - current_position, Rotation.from_matrix(rotation @ current_rotation.T).as_rotvec() * 0.3]
            )
            if np.linalg.norm(error[:3]) < 1e-4 and np.linalg.norm(error[3:]) < 3e-4:
                break
            mujoco.mj_jacSite(model, data, jac_position, jac_rotation, self._ik_tcp)
            jacobian = np.vstack([jac_position[:, self._ik_dofs], 0.3 * jac_rotation[:, self._ik_dofs]])
            step = jacobian.T @ np.linalg.solve(jacobian @ jacobian.T + damping * np.eye(6), error)
            q = np.clip(q + step, self.limits[:, 0], self.limits[:, 1])
        return q

    def _solve_home(self) -> np.ndarray:
        """Home joints: tool at HOME_TCP pointing down, elbow up (seeded like a UR5's home)."""
        seed = np.array([-0.25, -0.1, 1.8, -0.13, -1.5708, 2.9])
        mujoco.mj_forward(self.model, self.data)
        return self.solve_ik(HOME_TCP, HOME_ROTATION, seed, iterations=300)


def _close_renderers(renderers: dict[tuple[int, int], mujoco.Renderer]) -> None:
    for renderer in renderers.values():
        renderer.close()
    renderers.clear()
