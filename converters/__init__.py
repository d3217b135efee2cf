"""Dataset converters (installed as ``lerobot_clip_rt.converters``): source data -> LeRobotDataset v3.

Every converter writes through ``writer.DatasetWriter``; ``clip-rt-convert <source>`` runs one.
"""

from __future__ import annotations

from importlib import import_module
from types import ModuleType

# subcommand -> (module, config class, what it reads); a module is imported only when its subcommand runs
CONVERTERS = {
    "teleop": ("teleop", "TeleopConvertConfig", "language-teleop, STA and rollout episodes (raw/task_<i>/episode_<j>)"),
    "oxe": ("oxe", "OxeConvertConfig", "Open X-Embodiment datasets in RLDS / TFDS format"),
    "libero": ("libero", "LiberoConvertConfig", "LIBERO demonstrations (*_demo.hdf5)"),
    "transcript": ("transcript", "TranscriptConvertConfig", "a lerobot-record dataset and its language transcript"),
    "vocabulary": ("vocabulary", "VocabularyConvertConfig", "any LeRobotDataset (e.g. joints): its actions in words"),
}


def load_converter(source: str) -> tuple[ModuleType, type]:
    """The converter module of ``clip-rt-convert <source>`` (with its ``convert``) and its config class."""
    module_name, config_name, _ = CONVERTERS[source]
    module = import_module(f"{__name__}.{module_name}")
    return module, getattr(module, config_name)
