"""``clip-rt-teleop``: language-based teleoperation in the tabletop sim, recorded as raw episodes
(``lerobot_clip_rt.data.teleop``): a person, the scripted operator or an LLM translator; a rerun resumes.

Examples::

    clip-rt-teleop --tasks='[point,pick]' --episodes=10 --output=outputs/teleop
    clip-rt-teleop --tasks='[point,pick,push]' --episodes=10 --operator=scripted --output=outputs/teleop
    clip-rt-teleop --help
"""

from __future__ import annotations

import logging

from lerobot_clip_rt.data.episodes import task_folder
from lerobot_clip_rt.data.teleop import OperatorQuit, TeleopConfig, collect
from lerobot_clip_rt.errors import parse_config


def main() -> None:
    config = parse_config(TeleopConfig)
    logging.basicConfig(level=logging.INFO)
    try:
        report = collect(config)
    except OperatorQuit:
        print(f"\nstopped: the unfinished episode was discarded; complete episodes are kept in {config.output} "
              "(rerun to continue)")  # fmt: skip
        return
    for task, stats in report.items():
        print(f"{task} ({task_folder(config.output, config.tasks.index(task))}): {stats['existed']} existed, "
              f"{stats['kept'] - stats['existed']} new, {stats['failed']} failed attempts discarded")  # fmt: skip


if __name__ == "__main__":
    main()
