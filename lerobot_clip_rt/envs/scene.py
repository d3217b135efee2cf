"""What the tabletop sim contains: the MJCF of the table, the arm, the gripper, the object pool
and the fixed camera, with the sizes the tasks and the scripted operator reason with.

No MuJoCo import here: the task definitions (and LeRobot's registration of the env) read these
constants without loading the simulator.
"""

from __future__ import annotations

import numpy as np

STATE_DIM = 7
"""The env's ``agent_pos``: tool position (3), tool rotation from home as a rotation vector (3), gripper."""
ARM_JOINTS = ("shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3")
TCP_FRAME = "tcp"
"""The tool centre point's site (and the sim arm URDF's frame of the same name)."""
WORKSPACE_LOW = np.array([0.2, -0.4, 0.015])
WORKSPACE_HIGH = np.array([0.75, 0.4, 0.45])
"""The box the tool centre point may be commanded into (metres)."""
FINGER_OPEN = 0.04
HOUSING_OPEN_RGBA, HOUSING_CLOSED_RGBA = (0.15, 0.15, 0.17, 1), (0.1, 0.8, 0.9, 1)
"""The gripper housing is dark while the fingers are open and lit cyan (a colour no object has)
once they close. At the tiny backbone's 64 px a finger travels about one pixel, which the paper's
camera at 378 px shows plainly; without the light, the policy could not see a grasp it had made
and looped on "close the gripper" or on lowering and raising an open hand over the object."""
CUPS, DICE, PLATES = 3, 3, 2
CUP_RADIUS, CUP_HALF_HEIGHT = 0.028, 0.045
DIE_HALF = 0.02
PLATE_RADIUS, PLATE_HALF_HEIGHT = 0.07, 0.004
TISSUE_BOX_HALF = (0.06, 0.045, 0.04)
"""Outer half sizes of the tissue box: a floor, four walls and a lid with a slot along its y axis."""
TISSUE_HALF = (0.002, 0.03, 0.06)
"""A sheet: thin along its x axis, so the fingers can only close on it across that axis."""
WALL = 0.004
SLOT_HALF = 0.004
LAPTOP_HALF = (0.08, 0.11, 0.006)
LID_HALF = (0.08, 0.11, 0.004)
CAR_HALF = (0.045, 0.025, 0.015)
"""A toy car's body; it heads along its +x axis."""
BIN_HALF = (0.08, 0.08, 0.07)
BIN_LID_HALF = (0.08, 0.08, 0.005)
BIN_LID_PRESSED_RAD = -0.06
"""How far the lid of the press-to-open bin gives when pressed (its latch lets go past -0.03)."""
STAMP_HALF = (0.02, 0.02, 0.012)
"""The stamp's base; its bottom is the stamp's face, and a handle stands on it."""
COVER_CUP_RADIUS, COVER_CUP_HALF_HEIGHT, COVER_CUP_WALL = 0.034, 0.04, 0.004
"""A hollow cup (a base and a ring of walls) that can be put upside down over a toy."""
BEAR_RADIUS = 0.016
"""A toy bear: a ball of this radius with a smaller head on it."""
MARKER_RADIUS, MARKER_HALF_LENGTH = 0.008, 0.05
"""A board marker; held, its tip sticks out 7 cm below the tool centre point."""
BOARD_HALF = (0.09, 0.12, 0.004)
"""A whiteboard lying on the table."""
ERASER_HALF = (0.035, 0.018, 0.012)
"""A whiteboard eraser: long along x, so the fingers (opening along y at home) close across it."""
SCOOP_TRAY_HALF = (0.035, 0.03, 0.002)
"""The scoop's tray (open at its far end); the scoop's origin is at the middle of its upright handle."""
SCOOP_TRAY_CENTRE = (0.035, 0.0, -0.05)
"""Where the tray's floor lies in the scoop's frame: in front of and below the handle."""
FOOD, FOOD_RADIUS = 6, 0.007
"""Dog food: pellets the scoop pours (free balls, in the scene only once poured)."""
BOWL_RADIUS, BOWL_HALF_HEIGHT = 0.065, 0.02
CABINET_HALF = (0.08, 0.1, 0.12)
"""A cabinet on the table; its door is on the face towards the robot, hinged at its left edge."""
CABINET_HANDLE = (-0.03, -0.17, 0.06)
"""The handle's centre in the door's frame (its hinge): 3 cm in front of the door, near its free edge,
6 cm above the middle (the arm, pointing forward, cannot come much lower without its forearm
touching the table)."""
HINGED_HANDLES = {"cabinet_handle": "cabinet_door"}
"""Handles the gripper can hold (geom -> the hinge joint of the door they turn; see TabletopRobot)."""
SHAPE_HALF = 0.015
"""The circle and the square printed on the whiteboard (a line is drawn from one to the other)."""
INK_MARKS = 20
"""Flat marks left on a surface (a stamp's prints, a marker's strokes): a pool of visual-only boxes."""
LID_OPEN_RAD = 1.92
"""The lid's hinge limit: 110 degrees open, leaning back, so gravity holds it open until pushed past upright."""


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
    bodies.append(_tissue_box())
    bodies.append(_with_hinged_lid("laptop", 7, LAPTOP_HALF, LID_HALF, (0, LID_OPEN_RAD), (1.5, 0.3)))
    bodies.append(_car())
    # the trashcan's latch and spring are set per episode (tasks.OpenTrashcanTask)
    bodies.append(_with_hinged_lid("trash_bin", 9, BIN_HALF, BIN_LID_HALF, (BIN_LID_PRESSED_RAD, 1.4), (3.0, 0.1)))
    bodies.append(_stamp())
    bodies.append(_hollow_cylinder("cover_cup", (6, 7), COVER_CUP_RADIUS, COVER_CUP_HALF_HEIGHT, walls=10))
    bodies.append(
        f'<body name="bear" pos="5 6 -0.6"><freejoint/>'
        f'<geom name="bear" type="sphere" size="{BEAR_RADIUS}" mass="0.02" friction="1.0 0.01 0.001"/>'
        f'<geom type="sphere" size="{0.7 * BEAR_RADIUS}" pos="0 0 {1.6 * BEAR_RADIUS}" mass="0.01"/></body>'
    )
    bodies.append(
        f'<body name="marker" pos="7 6 -0.6"><freejoint/>'
        f'<geom name="marker" type="cylinder" size="{MARKER_RADIUS} {MARKER_HALF_LENGTH}" mass="0.02" '
        f'rgba="0.1 0.1 0.1 1"/></body>'
    )
    board = " ".join(map(str, BOARD_HALF))
    bodies.append(
        f'<body name="whiteboard" pos="8 6 -0.6"><freejoint/>'
        f'<geom name="whiteboard" type="box" size="{board}" mass="2.0" rgba="0.97 0.97 0.97 1"/></body>'
    )
    eraser = " ".join(map(str, ERASER_HALF))
    bodies.append(
        f'<body name="eraser" pos="9 6 -0.6"><freejoint/>'
        f'<geom name="eraser" type="box" size="{eraser}" mass="0.05" friction="1.0 0.01 0.001"/></body>'
    )
    bodies.append(_cabinet())
    bodies.append(_scoop())
    bodies.append(_hollow_cylinder("bowl", (7, 7), BOWL_RADIUS, BOWL_HALF_HEIGHT, walls=14))
    bodies.extend(
        f'<body name="food{i}" pos="{4 + 0.05 * i} 9 -0.6"><freejoint/>'
        f'<geom name="food{i}" type="sphere" size="{FOOD_RADIUS}" mass="0.002" condim="6" '
        f'friction="1.0 0.02 0.02" rgba="0.45 0.28 0.12 1"/></body>'
        for i in range(FOOD)
    )
    tissue = " ".join(map(str, TISSUE_HALF))
    bodies.append(
        f'<body name="tissue" pos="4 6 -0.6"><freejoint/>'
        f'<geom name="tissue" type="box" size="{tissue}" mass="0.005" rgba="0.97 0.97 0.97 1"/></body>'
    )
    return "\n".join(bodies)


def _stamp() -> str:
    x, y, z = STAMP_HALF
    return (
        f'<body name="stamp" pos="6 6 -0.6"><freejoint/>'
        f'<geom name="stamp" type="box" size="{x} {y} {z}" mass="0.04" friction="1.0 0.01 0.001"/>'
        f'<geom type="cylinder" size="0.008 0.02" pos="0 0 {z + 0.02}" mass="0.01" rgba="0.35 0.2 0.1 1"/></body>'
    )


def _hollow_cylinder(name: str, pool_xy: tuple, radius: float, half_height: float, walls: int) -> str:
    """A cup or a bowl: a base and a ring of walls. Upright, its opening is at the top; the base is
    the named geom."""
    wall = COVER_CUP_WALL
    half_width = radius * np.tan(np.pi / walls) + 0.001
    ring = "".join(
        f'<geom type="box" size="{wall / 2} {half_width:.4f} {half_height}" '
        f'pos="{(radius - wall / 2) * np.cos(a):.4f} {(radius - wall / 2) * np.sin(a):.4f} 0" '
        f'euler="0 0 {a:.4f}" mass="0.004"/>'
        for a in np.arange(walls) * 2 * np.pi / walls
    )
    return (
        f'<body name="{name}" pos="{pool_xy[0]} {pool_xy[1]} -0.6"><freejoint/>'
        f'<geom name="{name}" type="cylinder" size="{radius} {wall / 2}" pos="0 0 {-half_height + wall / 2}" '
        f'mass="0.02" friction="1.0 0.01 0.001"/>{ring}</body>'
    )


def _cabinet() -> str:
    """A heavy box whose door (the body and hinge ``cabinet_door``, positive opens) swings out
    towards the robot, with an upright bar handle (the geom ``cabinet_handle``)."""
    x, y, z = CABINET_HALF
    hx, hy, hz = CABINET_HANDLE
    return (
        f'<body name="cabinet" pos="10 6 -0.6"><freejoint/>'
        f'<geom name="cabinet" type="box" size="{x} {y} {z}" mass="20" rgba="0.6 0.45 0.3 1"/>'
        f'<body name="cabinet_door" pos="{-x - 0.005} {y} 0">'
        f'<joint name="cabinet_door" type="hinge" axis="0 0 -1" range="0 1.9" damping="0.05"/>'
        f'<geom type="box" size="0.004 {y} {z - 0.005}" pos="0 {-y} 0" mass="0.3" rgba="0.7 0.55 0.38 1"/>'
        f'<geom name="cabinet_handle" type="cylinder" size="0.006 0.03" pos="{hx} {hy} {hz}" mass="0.02" '
        f'friction="1.5 0.01 0.001" rgba="0.2 0.2 0.2 1"/>'
        + "".join(
            f'<geom type="box" size="{abs(hx) / 2} 0.004 0.004" pos="{hx / 2} {hy} {hz + dz}" mass="0.005" '
            f'rgba="0.2 0.2 0.2 1"/>'
            for dz in (0.022, -0.022)
        )
        + "</body></body>"
    )


def _scoop() -> str:
    """A scoop held by an upright handle (the named geom), with a tray in front of its foot whose far
    end is open, and three pellets of food in it that are only seen (the task pours real ones)."""
    x, y, z = SCOOP_TRAY_HALF
    cx, _, cz = SCOOP_TRAY_CENTRE
    walls = [((0.002, y, 0.012), (cx - x, 0, cz + 0.012)), ((x, 0.002, 0.012), (cx, y, cz + 0.012)),
             ((x, 0.002, 0.012), (cx, -y, cz + 0.012))]  # fmt: skip
    parts = "".join(
        f'<geom type="box" size="{" ".join(map(str, half))}" pos="{" ".join(map(str, at))}" mass="0.005"/>'
        for half, at in [((x, y, z), (cx, 0, cz)), *walls]
    )
    food = "".join(
        f'<geom name="scoop_food{i}" type="sphere" size="{FOOD_RADIUS}" pos="{cx + dx} {dy} {cz + 0.009}" '
        f'contype="0" conaffinity="0" mass="0.0001" rgba="0.45 0.28 0.12 1"/>'
        for i, (dx, dy) in enumerate([(0.0, -0.012), (0.01, 0.01), (-0.012, 0.0)])
    )
    return (
        f'<body name="scoop" pos="7 8 -0.6"><freejoint/>'
        f'<geom name="scoop" type="box" size="0.008 0.008 0.04" mass="0.02" rgba="0.15 0.3 0.8 1"/>'
        f"{parts}{food}</body>"
    )


def _ink_marks() -> str:
    """Visual-only flat boxes and the board's two shapes, kept under the table until a task puts them on it."""
    marks = "".join(
        f'<geom name="ink{i}" type="box" size="0.01 0.01 0.0005" pos="0 0 -0.5" contype="0" conaffinity="0" '
        f'rgba="0 0 0 1"/>'
        for i in range(INK_MARKS)
    )
    shapes = (
        f'<geom name="circle" type="cylinder" size="{SHAPE_HALF} 0.0005" pos="0 0 -0.5" contype="0" conaffinity="0"/>'
        f'<geom name="square" type="box" size="{SHAPE_HALF} {SHAPE_HALF} 0.0005" pos="0 0 -0.5" contype="0" '
        f'conaffinity="0"/>'
    )
    return marks + shapes


def _tissue_box() -> str:
    """A hollow box whose lid has a slot: the tissue stands on the floor, held upright by the slot."""
    x, y, z = TISSUE_BOX_HALF
    lid_half = (x - SLOT_HALF) / 2
    parts = [  # (half sizes, centre) in the box frame
        ((x, y, WALL), (0, 0, -z + WALL)),
        ((WALL, y, z), (x - WALL, 0, 0)), ((WALL, y, z), (-x + WALL, 0, 0)),
        ((x, WALL, z), (0, y - WALL, 0)), ((x, WALL, z), (0, -y + WALL, 0)),
        ((lid_half, y, WALL), (SLOT_HALF + lid_half, 0, z - WALL)),
        ((lid_half, y, WALL), (-SLOT_HALF - lid_half, 0, z - WALL)),
    ]  # fmt: skip
    geoms = "".join(
        f'<geom{' name="tissue_box"' if i == 0 else ""} type="box" size="{" ".join(map(str, half))}" '
        f'pos="{" ".join(map(str, centre))}" mass="0.15" friction="1.0 0.01 0.001"/>'
        for i, (half, centre) in enumerate(parts)
    )
    return f'<body name="tissue_box" pos="3 6 -0.6"><freejoint/>{geoms}</body>'


def _with_hinged_lid(name: str, pool_y: float, base: tuple, lid: tuple, lid_range: tuple, masses: tuple) -> str:
    """A box with a lid hinged at its top far edge (+x); closed, the lid lies on the box.

    The lid is the body ``<name>_lid`` with the hinge joint of the same name (positive opens)."""
    return (
        f'<body name="{name}" pos="3 {pool_y} -0.6"><freejoint/>'
        f'<geom name="{name}" type="box" size="{" ".join(map(str, base))}" mass="{masses[0]}"/>'
        f'<body name="{name}_lid" pos="{base[0]} 0 {base[2]}">'
        f'<joint name="{name}_lid" type="hinge" axis="0 1 0" range="{lid_range[0]} {lid_range[1]}" damping="0.03"/>'
        f'<geom type="box" size="{" ".join(map(str, lid))}" pos="{-lid[0]} 0 {lid[2]}" mass="{masses[1]}"/>'
        f"</body></body>"
    )


def _car() -> str:
    """A toy car: a body whose low friction wins over the table's (``priority``: it rolls) and four
    wheels that are only seen."""
    x, y, z = CAR_HALF
    wheels = "".join(
        f'<geom type="cylinder" size="0.012 0.004" pos="{sx * (x - 0.012)} {sy * (y + 0.004)} {-z + 0.012}" '
        f'quat="0.7071 0.7071 0 0" contype="0" conaffinity="0" mass="0.001" rgba="0.1 0.1 0.1 1"/>'
        for sx in (-1, 1)
        for sy in (-1, 1)
    )
    return (
        f'<body name="car" pos="3 8 -0.6"><freejoint/>'
        f'<geom name="car" type="box" size="{x} {y} {z}" mass="0.1" friction="0.15 0.01 0.001" priority="1"/>'
        f"{wheels}</body>"
    )


def _finger(name: str, side: int) -> str:
    """One finger: a pad sliding along the tool x axis, outwards on its own side when opening."""
    return (
        f'<body name="{name}" pos="0 0 0.055" gravcomp="1">'
        f'<joint name="{name}" type="slide" axis="{side} 0 0" range="0 {FINGER_OPEN}" damping="5"/>'
        f'<geom type="box" size="0.006 0.012 0.04" pos="{0.006 * side} 0 0.04" rgba="0.1 0.1 0.1 1" '
        f'mass="0.05" friction="1.5 0.01 0.001"/></body>'
    )


SHADOW_MAP_SIZE = 1024
"""The largest shadow map a camera image gets (see ``TabletopRobot.camera_image``)."""


def scene_xml(width: int, height: int, objects: bool = True) -> str:
    """The MJCF of the table, arm, gripper, object pool and the fixed camera (``objects=False``:
    without the pool, the model that inverse kinematics runs on).

    The camera faces the arm across the table and the fingers are dark against the light table:
    at the tiny backbone's 64 px, closing the gripper then changes 39-45 pixels instead of 13-22
    from the paper's left-behind viewpoint, where the arm also covers the gripper near objects
    (before the housing's light, ``HOUSING_OPEN_RGBA``).
    """
    housing = " ".join(map(str, HOUSING_OPEN_RGBA))
    return f"""
<mujoco model="clip_rt_tabletop">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" gravity="0 0 -9.81" integrator="implicitfast"/>
  <visual><global offwidth="{width}" offheight="{height}"/><quality shadowsize="{SHADOW_MAP_SIZE}"/></visual>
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
    <body name="view_target" pos="0.47 0 0.05"/>
    <camera name="front" pos="1.05 0 0.65" mode="targetbody" target="view_target" fovy="42"/>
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
              <joint name="wrist_1" axis="0 1 0" range="-6.2832 6.2832"/>
              <geom type="cylinder" size="0.038 0.04" pos="0 0.05 0" quat="0.7071 0.7071 0 0" material="arm"
                    mass="1.2"/>
              <body name="wrist2" pos="0 0.093 0" gravcomp="1">
                <joint name="wrist_2" axis="0 0 1" range="-6.2832 6.2832"/>
                <geom type="cylinder" size="0.038 0.04" pos="0 0 0.05" material="arm" mass="1.2"/>
                <body name="wrist3" pos="0 0 0.095" gravcomp="1">
                  <joint name="wrist_3" axis="0 1 0" range="-6.2832 6.2832"/>
                  <geom type="cylinder" size="0.035 0.02" pos="0 0.06 0" quat="0.7071 0.7071 0 0"
                        material="dark" mass="0.2"/>
                  <body name="gripper" pos="0 0.082 0" quat="0.7071 -0.7071 0 0" gravcomp="1">
                    <geom name="gripper_housing" type="box" size="0.05 0.02 0.025" pos="0 0 0.03" rgba="{housing}"
                          mass="0.4"/>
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
    {_object_bodies() + _ink_marks() if objects else ""}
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
    {'<exclude body1="trash_bin" body2="trash_bin_lid"/>' if objects else ""}
  </contact>
  <actuator>
    {"".join(f'<position name="{j}" joint="{j}"/>' for j in ARM_JOINTS)}
    <position name="finger_left" joint="finger_left" kp="300" forcerange="-40 40"/>
    <position name="finger_right" joint="finger_right" kp="300" forcerange="-40 40"/>
  </actuator>
</mujoco>
"""
