"""``clip-rt-libero-demos``: the scripted LIBERO expert's demonstrations in LIBERO's own hdf5 layout
(``lerobot_clip_rt.data.libero_expert``); a rerun resumes.

Examples::

    clip-rt-libero-demos --suite=libero_object --task_ids='[0,1,2]' --episodes=20 --output=data/libero_object
    clip-rt-libero-demos --help
"""

from __future__ import annotations

import logging
import os

from lerobot_clip_rt.data.libero_expert import LiberoDemosConfig, collect
from lerobot_clip_rt.errors import parse_config


def main() -> None:
    logging.basicConfig(level=logging.WARNING)
    os.environ.setdefault("MUJOCO_GL", "egl")
    collect(parse_config(LiberoDemosConfig))


if __name__ == "__main__":
    main()
