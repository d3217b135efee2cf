"""``clip-rt-convert <source> [--options]``: one subcommand per data source."""

from __future__ import annotations

import logging
import sys

import draccus

from . import libero, oxe, teleop

CONVERTERS = {
    "teleop": (teleop.TeleopConvertConfig, teleop.convert),
    "oxe": (oxe.OxeConvertConfig, oxe.convert),
    "libero": (libero.LiberoConvertConfig, libero.convert),
}


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    if not argv or argv[0] not in CONVERTERS:
        print(f"usage: clip-rt-convert {{{','.join(CONVERTERS)}}} [--help] [--option=value ...]", file=sys.stderr)
        raise SystemExit(2)
    config_class, run = CONVERTERS[argv[0]]
    logging.basicConfig(level=logging.INFO)
    config = draccus.parse(config_class, args=argv[1:])
    counts = run(config)
    print(f"{argv[0]}: " + ", ".join(f"{k}={v}" for k, v in counts.items()) + f" -> {config.output}")
