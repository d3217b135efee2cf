"""The README's command blocks, as a user copies them: every option of the project's own commands
parses, and every plugin type they hand to LeRobot's commands is registered."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest
from lerobot.configs.policies import PreTrainedConfig
from lerobot.envs.configs import EnvConfig
from lerobot.robots import RobotConfig
from lerobot.teleoperators import TeleoperatorConfig

from lerobot_clip_rt.collaboration import RolloutConfig
from lerobot_clip_rt.converters import load_converter
from lerobot_clip_rt.data.augmentation import AugmentConfig
from lerobot_clip_rt.data.libero_expert import LiberoDemosConfig
from lerobot_clip_rt.data.teleop import TeleopConfig
from lerobot_clip_rt.demo import DemoConfig
from lerobot_clip_rt.errors import parse_config
from lerobot_clip_rt.pretrain import PretrainConfig

README = Path(__file__).resolve().parents[1] / "README.md"
CONFIGS = {
    "clip-rt-teleop": TeleopConfig,
    "clip-rt-augment": AugmentConfig,
    "clip-rt-rollout": RolloutConfig,
    "clip-rt-demo": DemoConfig,
    "clip-rt-pretrain": PretrainConfig,
    "clip-rt-libero-demos": LiberoDemosConfig,
}
PLUGIN_TYPES = {"policy": PreTrainedConfig, "env": EnvConfig, "robot": RobotConfig, "teleop": TeleoperatorConfig}


def readme_commands() -> list[list[str]]:
    """Each command line of the README's bash blocks, continuation lines joined, as argv; the
    placeholders a user fills in (``<you>``, ``$USER``, ``=...``, ``...``, an optional
    ``[--flag]``) filled in or dropped."""
    commands = []
    for block in re.findall(r"```bash\n(.*?)```", README.read_text(), re.S):
        for line in re.sub(r"\\\n\s*", " ", block).splitlines():
            line = re.sub(r"\s#\s.*$", "", line).strip()
            if not line or line.startswith("#"):
                continue
            line = re.sub(r"\[--[^\]]*\]", "", line).replace("<you>", "user").replace("$USER", "user")
            line = re.sub(r"=\.\.\.(?=\s|$)", "=path", line)
            commands.append([word for word in shlex.split(line) if word != "..."])
    return commands


def test_every_readme_line_is_a_whole_command_and_every_console_script_has_one():
    """A line that starts with an option is a continuation whose backslash is missing."""
    programs = {argv[0] for argv in readme_commands()}
    assert all(not program.startswith("-") for program in programs), sorted(programs)
    assert {*CONFIGS, "clip-rt-convert", "clip-rt-plot"} <= programs, sorted(programs)


@pytest.mark.parametrize("argv", [a for a in readme_commands() if a[0] in CONFIGS or a[0] == "clip-rt-convert"],
                         ids=lambda argv: " ".join(argv)[:60])  # fmt: skip
def test_the_project_commands_options_parse(argv):
    if argv[0] == "clip-rt-convert":
        config_class, options = load_converter(argv[1])[1], argv[2:]
    else:
        config_class, options = CONFIGS[argv[0]], argv[1:]
    parse_config(config_class, args=options)


def test_the_plugin_types_handed_to_lerobot_are_registered():
    handed = [
        (kind, value)
        for argv in readme_commands()
        if argv[0].startswith("lerobot-") or "lerobot-train)" in " ".join(argv)
        for kind, value in re.findall(r"--(\w+)\.type=(\w+)", " ".join(argv))
        if kind in PLUGIN_TYPES
    ]
    assert {kind for kind, _ in handed} == set(PLUGIN_TYPES)
    for kind, value in handed:
        assert value in PLUGIN_TYPES[kind].get_known_choices(), f"--{kind}.type={value} is not registered"
