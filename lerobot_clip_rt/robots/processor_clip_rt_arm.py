"""CLIP-RT's 8D end-effector deltas -> joint targets of a real arm, with LeRobot's end-effector steps.

``make_clip_rt_arm_pipeline`` chains one CLIP-RT step and four of LeRobot's (``lerobot.robots.
so_follower.robot_kinematic_processor``, placo kinematics, the ``kinematics`` extra):

1. ``ClipRTDeltaToEEReference``: the lookup table's world-frame translation and roll/pitch/yaw and
   tool-axis turn, as the tool-frame delta ``EEReferenceAndDelta`` composes; the gripper command
   as the discrete open/stay/close that ``GripperVelocityToJoint`` reads;
2. ``EEReferenceAndDelta``: the absolute target, from the pose latched when the primitive began;
3. ``EEBoundsAndSafety``: the workspace box, and a rate limit per call;
4. ``GripperVelocityToJoint``: the gripper position;
5. ``InverseKinematicsEEToJoints``: joint targets.

A primitive moves up to 20 cm or 90 degrees, so ``ClipRTArm`` runs it as waypoints: fractions of
the delta from the same latched start, one pipeline call each.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from lerobot.configs.types import FeatureType, PipelineFeatureType, PolicyFeature
from lerobot.model.kinematics import RobotKinematics
from lerobot.processor import (
    ProcessorStepRegistry,
    RobotAction,
    RobotActionProcessorStep,
    RobotObservation,
    RobotProcessorPipeline,
    TransitionKey,
)
from lerobot.processor.converters import robot_action_observation_to_transition, transition_to_robot_action
from lerobot.robots.so_follower.robot_kinematic_processor import (
    EEBoundsAndSafety,
    EEReferenceAndDelta,
    GripperVelocityToJoint,
    InverseKinematicsEEToJoints,
)
from scipy.spatial.transform import Rotation

from lerobot_clip_rt.robots.config_clip_rt_tabletop import ACTION_NAMES
from lerobot_clip_rt.vocabulary import GRIPPER_CLOSE, GRIPPER_OPEN

EE_REFERENCE_INPUTS = ("enabled", "target_x", "target_y", "target_z", "target_wx", "target_wy", "target_wz",
                       "gripper_vel")  # fmt: skip
DISCRETE_GRIPPER = {GRIPPER_CLOSE: 0.0, GRIPPER_OPEN: 2.0}
"""GripperVelocityToJoint's discrete commands: 0 close, 1 stay, 2 open."""


@ProcessorStepRegistry.register("clip_rt_delta_to_ee_reference")
@dataclass
class ClipRTDeltaToEEReference(RobotActionProcessorStep):
    """The lookup table's delta (world-frame roll, pitch, yaw applied to the tool, then a turn about
    the tool axis, as in the sim) as the tool-frame rotation vector ``EEReferenceAndDelta`` takes."""

    kinematics: RobotKinematics
    motor_names: list[str]
    _start_rotation: np.ndarray | None = field(default=None, init=False, repr=False)

    def action(self, action: RobotAction) -> RobotAction:
        dx, dy, dz, roll, pitch, yaw, turn, gripper = (float(action.pop(name)) for name in ACTION_NAMES)
        if self._start_rotation is None:  # latched with EEReferenceAndDelta's reference
            observation = self.transition.get(TransitionKey.OBSERVATION) or {}
            joints = np.array([float(observation[f"{name}.pos"]) for name in self.motor_names])
            self._start_rotation = self.kinematics.forward_kinematics(joints)[:3, :3]
        start = self._start_rotation
        world_turn = Rotation.from_euler("xyz", [roll, pitch, -yaw]).as_matrix()
        tool_turn = Rotation.from_matrix(start.T @ world_turn @ start) * Rotation.from_rotvec([0, 0, turn])
        wx, wy, wz = tool_turn.as_rotvec()
        action.update(enabled=True, target_x=dx, target_y=dy, target_z=dz, target_wx=wx, target_wy=wy, target_wz=wz,
                      gripper_vel=DISCRETE_GRIPPER.get(gripper, 1.0))  # fmt: skip
        return action

    def reset(self) -> None:
        self._start_rotation = None

    def transform_features(
        self, features: dict[PipelineFeatureType, dict[str, PolicyFeature]]
    ) -> dict[PipelineFeatureType, dict[str, PolicyFeature]]:
        for name in ACTION_NAMES:
            features[PipelineFeatureType.ACTION].pop(name, None)
        for name in EE_REFERENCE_INPUTS:
            features[PipelineFeatureType.ACTION][name] = PolicyFeature(type=FeatureType.ACTION, shape=(1,))
        return features


def make_clip_rt_arm_pipeline(
    kinematics: RobotKinematics,
    motor_names: list[str],
    workspace_min: list[float],
    workspace_max: list[float],
    max_ee_step_m: float,
    gripper_closed: float,
    orientation_weight: float,
) -> RobotProcessorPipeline[tuple[RobotAction, RobotObservation], RobotAction]:
    """(CLIP-RT delta, joint observation) -> joint targets; ``reset()`` it when a primitive begins.

    ``motor_names`` are the arm's joints as the URDF and the robot's ``<name>.pos`` keys name them,
    the gripper last. Positions are clipped to the workspace box and move at most
    ``max_ee_step_m`` per call (rate-limited, not refused, as LeRobot does for live control).
    """
    return RobotProcessorPipeline[tuple[RobotAction, RobotObservation], RobotAction](
        steps=[
            ClipRTDeltaToEEReference(kinematics=kinematics, motor_names=motor_names),
            EEReferenceAndDelta(
                kinematics=kinematics,
                end_effector_step_sizes={"x": 1.0, "y": 1.0, "z": 1.0},
                motor_names=motor_names,
                use_latched_reference=True,
            ),
            EEBoundsAndSafety(
                end_effector_bounds={"min": np.asarray(workspace_min), "max": np.asarray(workspace_max)},
                max_ee_step_m=max_ee_step_m,
                raise_on_jump=False,
            ),
            GripperVelocityToJoint(speed_factor=1.0, clip_min=0.0, clip_max=gripper_closed, discrete_gripper=True),
            InverseKinematicsEEToJoints(
                kinematics=kinematics, motor_names=motor_names, orientation_weight=orientation_weight
            ),
        ],
        to_transition=robot_action_observation_to_transition,
        to_output=transition_to_robot_action,
    )
