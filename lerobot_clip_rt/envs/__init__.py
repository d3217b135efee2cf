"""Simulation: the tabletop env (``clip_rt_tabletop/<task>`` in gymnasium) and LIBERO's offline set-up.

Importing registers names only: the env config with LeRobot, each task's gym id, and a hook
that prepares offline LIBERO when LeRobot first makes a LIBERO env. MuJoCo is loaded (and
``MUJOCO_GL`` defaulted to EGL on a headless machine) when a tabletop env is first made.
"""

import gymnasium as gym

from lerobot_clip_rt.envs.configuration_tabletop import GYM_NAMESPACE, ClipRTTabletopEnv
from lerobot_clip_rt.envs.libero_setup import prepare_libero_when_first_made
from lerobot_clip_rt.envs.tasks import TASKS

prepare_libero_when_first_made()

for _task in TASKS:
    if f"{GYM_NAMESPACE}/{_task}" not in gym.registry:
        gym.register(
            id=f"{GYM_NAMESPACE}/{_task}",
            entry_point="lerobot_clip_rt.envs.tabletop:TabletopEnv",
            kwargs={"task": _task},
        )  # no TimeLimit wrapper: the env truncates at its own ``episode_length``

__all__ = ["ClipRTTabletopEnv"]
