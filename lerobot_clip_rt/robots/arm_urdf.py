"""The sim arm's kinematic chain as a URDF, for LeRobot's placo kinematics (``RobotKinematics``).

Written from the compiled MuJoCo model, so it cannot drift from the sim: one revolute joint per
arm joint with the model's axes and limits, fixed joints to the gripper and to the tool centre
point (frame ``tcp``). It is what the real-arm pipeline (``processor_clip_rt_arm``) is tested
with here; on a real arm the user passes the arm's own URDF, as LeRobot's docs do.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from lerobot_clip_rt.envs.scene import ARM_JOINTS, TCP_FRAME, scene_xml

BASE_LINK = "base"


def _origin(position: np.ndarray, quaternion_wxyz: np.ndarray) -> str:
    rpy = Rotation.from_quat(np.roll(quaternion_wxyz, -1)).as_euler("xyz")  # URDF: fixed-axis roll, pitch, yaw
    return f'<origin xyz="{" ".join(f"{v:.9g}" for v in position)}" rpy="{" ".join(f"{v:.9g}" for v in rpy)}"/>'


def _link(model: mujoco.MjModel, body: int, name: str) -> str:
    inertia = " ".join(f'{axis}="{v:.9g}"' for axis, v in zip(("ixx", "iyy", "izz"), model.body_inertia[body],
                                                             strict=True))  # fmt: skip
    return (f'  <link name="{name}"><inertial>{_origin(model.body_ipos[body], model.body_iquat[body])}'
            f'<mass value="{model.body_mass[body]:.9g}"/><inertia {inertia} ixy="0" ixz="0" iyz="0"/>'
            "</inertial></link>")  # fmt: skip


def arm_urdf() -> str:
    """The URDF text of the arm from its base to the tool centre point."""
    model = mujoco.MjModel.from_xml_string(scene_xml(64, 64, objects=False))
    parts = ['<?xml version="1.0"?>', '<robot name="clip_rt_tabletop_arm">', _link(model, model.body(BASE_LINK).id,
                                                                                   BASE_LINK)]  # fmt: skip
    body = model.body(BASE_LINK).id
    for joint_name in ARM_JOINTS:
        joint = model.joint(joint_name)
        child = int(joint.bodyid[0])
        if model.body_parentid[child] != body or np.any(joint.pos != 0):
            raise ValueError(f"the arm model is not a chain of joints at body origins (at '{joint_name}')")
        parts += [
            _link(model, child, model.body(child).name),
            f'  <joint name="{joint_name}" type="revolute"><parent link="{model.body(body).name}"/>'
            f'<child link="{model.body(child).name}"/>{_origin(model.body_pos[child], model.body_quat[child])}'
            f'<axis xyz="{" ".join(f"{v:.9g}" for v in joint.axis)}"/>'
            f'<limit lower="{joint.range[0]:.9g}" upper="{joint.range[1]:.9g}" effort="150" velocity="3.15"/></joint>',
        ]
        body = child
    gripper = model.body("gripper").id
    tcp = model.site(TCP_FRAME)
    if model.body_parentid[gripper] != body or tcp.bodyid[0] != gripper:
        raise ValueError("the gripper and its tcp site must sit on the last arm joint's body")
    parts += [
        _link(model, gripper, "gripper"),
        f'  <joint name="gripper_mount" type="fixed"><parent link="{model.body(body).name}"/><child link="gripper"/>'
        f"{_origin(model.body_pos[gripper], model.body_quat[gripper])}</joint>",
        f'  <link name="{TCP_FRAME}"/>',
        f'  <joint name="tcp_offset" type="fixed"><parent link="gripper"/><child link="{TCP_FRAME}"/>'
        f"{_origin(tcp.pos, tcp.quat)}</joint>",
        "</robot>",
    ]
    return "\n".join(parts) + "\n"


def write_arm_urdf(path: Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(arm_urdf())
    return path
