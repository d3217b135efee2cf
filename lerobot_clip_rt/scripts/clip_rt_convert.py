"""``clip-rt-convert <source> [--options]``: robot data into a LeRobotDataset (v3) with CLIP-RT's
supervision columns, one subcommand per source (``lerobot_clip_rt.converters``).

Examples::

    clip-rt-convert teleop --inputs='[outputs/teleop,outputs/sta]' --output=outputs/dataset
    clip-rt-convert libero --inputs='[data/libero_object]' --output=outputs/libero_object
    clip-rt-convert --help
    clip-rt-convert oxe --help
"""

from __future__ import annotations

import logging
import sys

from lerobot_clip_rt.converters import CONVERTERS, load_converter
from lerobot_clip_rt.errors import parse_config

USAGE = "usage: clip-rt-convert {" + ",".join(CONVERTERS) + "} [--help] [--option=value ...]"


def _help() -> str:
    lines = [USAGE, "", "Convert robot data into a LeRobotDataset (v3) with CLIP-RT's supervision columns.", ""]
    lines += [f"  {name:<10s} {what}" for name, (_, _, what) in CONVERTERS.items()]
    lines += ["", "clip-rt-convert <source> --help lists a converter's options."]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] in (["-h"], ["--help"]):
        print(_help())
        return
    if not argv or argv[0] not in CONVERTERS:
        print(_help(), file=sys.stderr)
        if argv:
            print(f"\nerror: unknown source '{argv[0]}'", file=sys.stderr)
        raise SystemExit(2)
    module, config_class = load_converter(argv[0])
    logging.basicConfig(level=logging.INFO)
    config = parse_config(config_class, args=argv[1:])
    counts = module.convert(config)
    print(f"{argv[0]}: " + ", ".join(f"{k}={v}" for k, v in counts.items()) + f" -> {config.output}")


if __name__ == "__main__":
    main()
