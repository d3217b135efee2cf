"""Config of the language teleoperator."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from lerobot.teleoperators.config import TeleoperatorConfig

from lerobot_clip_rt.data.translate import TRANSLATORS
from lerobot_clip_rt.errors import ConfigError
from lerobot_clip_rt.llm import LLMConfig

STDIN = "-"


@TeleoperatorConfig.register_subclass("clip_rt_language")
@dataclass(kw_only=True)
class ClipRTLanguageConfig(TeleoperatorConfig):
    """A person types motions ("move left a lot"); each line becomes one 8D end-effector delta."""

    # Where the commands come from, one per line: "-" is standard input; a path is read as a
    # named pipe (created when missing), so a person can type into it from a second terminal
    # (`cat > PATH`) while LeRobot's own key controls read the first.
    input: str = STDIN
    # A JSON-lines file every executed line is appended to (its text and action): lerobot-record
    # stores numbers and images only, and `clip-rt-convert transcript` adds these words to the
    # recorded dataset as its per-frame supervision.
    transcript: Path | None = None
    # offline (the grammar, no network) or llm (an OpenAI-compatible endpoint, --teleop.llm.*).
    translator: str = "offline"
    llm: LLMConfig = field(default_factory=LLMConfig)
    # Warn after this many seconds without a typed line: the robot holds, and lerobot-record keeps
    # saving still frames (an episode recorded with nobody typing is all HOLD). 0: never.
    quiet_warning_s: float = 30.0

    def __post_init__(self) -> None:
        if self.translator not in TRANSLATORS:
            raise ConfigError(f"--teleop.translator must be one of {', '.join(TRANSLATORS)}, not '{self.translator}'")
        if self.quiet_warning_s < 0:
            raise ConfigError(f"--teleop.quiet_warning_s must be >= 0, not {self.quiet_warning_s}")
