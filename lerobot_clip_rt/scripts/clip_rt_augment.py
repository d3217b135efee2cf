"""``clip-rt-augment``: stochastic trajectory augmentation (STA) of recorded teleop demos
(``lerobot_clip_rt.data.augmentation``); a rerun keeps what exists.

Examples::

    clip-rt-augment --input=outputs/teleop --output=outputs/sta --per_demo=3
    clip-rt-augment --help
"""

from __future__ import annotations

import logging

from lerobot_clip_rt.data.augmentation import AugmentConfig, augment_demos
from lerobot_clip_rt.errors import parse_config


def main() -> None:
    config = parse_config(AugmentConfig)
    logging.basicConfig(level=logging.INFO)
    counts = augment_demos(config)
    print(
        f"STA: {counts['demos']} demos -> {counts['kept']} augmented trajectories kept "
        f"({counts['existed']} existed, {counts['kept'] - counts['existed']} new with {counts['frames']} frames), "
        f"{counts['dropped']} dropped"
    )


if __name__ == "__main__":
    main()
