"""``clip-rt-convert <source> [--options]``: one subcommand per data source."""

from __future__ import annotations

import logging
import sys
from importlib import import_module

from lerobot_clip_rt.errors import parse_config

# subcommand -> (module, config class, what it reads); a module is imported only when its subcommand runs
CONVERTERS = {
    "teleop": ("teleop", "TeleopConvertConfig", "language-teleop, STA and rollout episodes (raw/task_<i>/episode_<j>)"),
    "oxe": ("oxe", "OxeConvertConfig", "Open X-Embodiment datasets in RLDS / TFDS format"),
    "libero": ("libero", "LiberoConvertConfig", "LIBERO demonstrations (*_demo.hdf5)"),
    "transcript": ("transcript", "TranscriptConvertConfig", "a lerobot-record dataset and its language transcript"),
    "vocabulary": ("vocabulary", "VocabularyConvertConfig", "any LeRobotDataset (e.g. joints): its actions in words"),
}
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
    module_name, config_name, _ = CONVERTERS[argv[0]]
    module = import_module(f"{__package__}.{module_name}")
    logging.basicConfig(level=logging.INFO)
    config = parse_config(getattr(module, config_name), args=argv[1:])
    counts = module.convert(config)
    print(f"{argv[0]}: " + ", ".join(f"{k}={v}" for k, v in counts.items()) + f" -> {config.output}")
