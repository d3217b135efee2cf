"""``clip-rt-demo``: the whole CLIP-RT loop on CPU with the embedded tiny backbone (``lerobot_clip_rt.demo``).

Scripted language teleop in the tabletop sim, STA, conversion, ``lerobot-train``, ``lerobot-eval``
against a random-primitive baseline, a results table and plots; a rerun reuses finished stages.

Examples::

    clip-rt-demo
    clip-rt-demo --methods='[clip_rt,clip_rt_plus]'
    clip-rt-demo --methods='[clip_rt,passive,action,zero]' --output=outputs/ablations
    clip-rt-demo --help
"""

from __future__ import annotations

import logging

from lerobot_clip_rt.demo import DemoConfig, run_demo
from lerobot_clip_rt.errors import parse_config


def main() -> None:
    logging.basicConfig(level=logging.WARNING)
    # The demo's datasets hold images, not videos: LeRobot's video-decoder fallback notice is noise here.
    logging.getLogger("lerobot.utils.import_utils").setLevel(logging.ERROR)
    run_demo(parse_config(DemoConfig))


if __name__ == "__main__":
    main()
