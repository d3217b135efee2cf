"""``clip-rt-pretrain``: CLIP-RT pretrained on the sim's Common tasks, then fine-tuned and evaluated
on the Novel ones (``lerobot_clip_rt.pretrain``).

Examples::

    clip-rt-pretrain
    clip-rt-pretrain --help
"""

from __future__ import annotations

import logging

from lerobot_clip_rt.errors import parse_config
from lerobot_clip_rt.pretrain import PretrainConfig, pretrain


def main() -> None:
    logging.basicConfig(level=logging.WARNING)
    logging.getLogger("lerobot.utils.import_utils").setLevel(logging.ERROR)
    pretrain(parse_config(PretrainConfig))


if __name__ == "__main__":
    main()
