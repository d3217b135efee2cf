"""``ClipRTLanguage``: typed natural-language supervision as a LeRobot teleoperator.

LeRobot's loops ask a teleoperator for an action at every tick. This one answers with the
translation of the next line the person typed (the same translators and validation as
``clip-rt-teleop``), or with ``HOLD`` (move nothing) when no new line has come: a person speaks
far more slowly than the loop runs. Refused lines are reported and never executed.
"""

from __future__ import annotations

import json
import logging
import os
import queue
import select
import stat
import sys
import threading
import time
from pathlib import Path
from typing import IO, Any

from lerobot.teleoperators.teleoperator import Teleoperator

from lerobot_clip_rt.data.episodes import DONE, HELP
from lerobot_clip_rt.data.translate import TranslationError, make_translator
from lerobot_clip_rt.robots.config_clip_rt_tabletop import ACTION_NAMES, NEW_SCENE
from lerobot_clip_rt.teleoperators.config_clip_rt_language import STDIN, ClipRTLanguageConfig
from lerobot_clip_rt.vocabulary import HOLD, MotionVocabulary, supervision_for

logger = logging.getLogger(__name__)

NEW_SCENE_WORDS = "new scene"
"""Typed alone, asks the sim robot for a new scene (between lerobot-record's episodes)."""
POLL_S = 0.1
"""How often the reader thread checks for the end of the session while no line comes."""


class ClipRTLanguage(Teleoperator):
    config_class = ClipRTLanguageConfig
    name = "clip_rt_language"

    def __init__(self, config: ClipRTLanguageConfig):
        super().__init__(config)
        self.config = config
        self.translator = make_translator(config.translator, config.llm)
        self._lines: queue.Queue[str | None] = queue.Queue()
        self._stream: IO[str] | None = None
        self._transcript: IO[str] | None = None
        self._closed_reported = False
        self._last_line_at = 0.0
        self._quiet_reported = False
        self._stop = threading.Event()
        self._reader: threading.Thread | None = None

    @property
    def action_features(self) -> dict:
        return dict.fromkeys(ACTION_NAMES, float)

    @property
    def feedback_features(self) -> dict:
        return {}

    @property
    def is_connected(self) -> bool:
        return self._stream is not None

    @property
    def is_calibrated(self) -> bool:
        return True

    def connect(self, calibrate: bool = True) -> None:
        if self._stream is not None:
            raise RuntimeError(f"{self} is already connected")
        self._stream = sys.stdin if self.config.input == STDIN else _open_commands(Path(self.config.input))
        if self.config.transcript is not None:
            self.config.transcript.parent.mkdir(parents=True, exist_ok=True)
            self._transcript = self.config.transcript.open("a", encoding="utf-8")
        self._stop.clear()
        self._last_line_at, self._quiet_reported = time.monotonic(), False
        self._reader = threading.Thread(target=self._read, args=(self._stream.fileno(),), daemon=True)
        self._reader.start()
        logger.info("%s: type motions such as 'move left a lot' into %s, one per line ('help' lists them)",
                    self.name, self._input_name)  # fmt: skip
        if self._stream is sys.stdin and sys.stdin.isatty():
            logger.warning("%s: LeRobot's commands redraw this terminal at every tick, over what you type; type "
                           "into a named pipe from a second terminal instead (--teleop.input=/tmp/say, then "
                           "cat > /tmp/say there)", self.name)  # fmt: skip

    def calibrate(self) -> None:
        """Nothing to calibrate: the device is a keyboard."""

    def configure(self) -> None:
        """Nothing to configure."""

    def get_action(self) -> dict[str, Any]:
        """The next typed line's action, or HOLD when none is waiting (never blocks)."""
        if self._stream is None:
            raise RuntimeError(f"{self} is not connected")
        while True:
            try:
                line = self._lines.get_nowait()
            except queue.Empty:
                self._warn_if_quiet()
                return _action(HOLD)
            self._last_line_at, self._quiet_reported = time.monotonic(), False
            if line is None:
                if not self._closed_reported:
                    logger.info("%s: the input has ended; the robot holds from now on", self.name)
                    self._closed_reported = True
                return _action(HOLD)
            text = line.strip()
            if not text:
                logger.info("%s: empty line, nothing to do ('help' lists the motions)", self.name)
                continue
            if text.lower() == HELP:
                logger.info("%s: say a motion in your own words, such as: %s ('%s' resets the sim's table)",
                            self.name, "; ".join(MotionVocabulary.default().texts), NEW_SCENE_WORDS)  # fmt: skip
                continue
            if text.lower() == DONE:
                logger.info("%s: end the episode with LeRobot's key: right arrow, or 'n' in its terminal", self.name)
                continue
            if text.lower() == NEW_SCENE_WORDS:
                logger.info("%s: a new scene is asked for", self.name)
                return {**_action(HOLD), NEW_SCENE: 1.0}
            try:
                translation = self.translator.translate(text)
            except TranslationError as err:
                logger.warning("%s: not executed: %s", self.name, err)
                continue
            logger.info("%s: '%s' -> %s", self.name, text, supervision_for(translation.action))
            if self._transcript is not None:
                self._transcript.write(json.dumps({"text": text, "action": translation.action.tolist()}) + "\n")
                self._transcript.flush()
            return _action(translation.action)

    def _warn_if_quiet(self) -> None:
        """Once per quiet stretch: nobody has typed for ``quiet_warning_s`` while the input is open."""
        quiet_s = time.monotonic() - self._last_line_at
        if self._closed_reported or self._quiet_reported or not 0 < self.config.quiet_warning_s <= quiet_s:
            return
        self._quiet_reported = True
        logger.warning("%s: nothing typed into %s for %.0f s: the robot holds still, and a recording keeps "
                       "saving still frames", self.name, self._input_name, quiet_s)  # fmt: skip

    @property
    def _input_name(self) -> str:
        return "standard input" if self.config.input == STDIN else self.config.input

    def send_feedback(self, feedback: dict[str, Any]) -> None:
        """A keyboard cannot be moved; feedback is ignored."""

    def disconnect(self) -> None:
        if self._stream is None:
            return
        self._stop.set()
        self._reader.join(timeout=2 * POLL_S)
        if self._stream is not sys.stdin:
            self._stream.close()
        if self._transcript is not None:
            self._transcript.close()
        self._stream = self._transcript = None

    def _read(self, fd: int) -> None:
        """Queue whole lines from ``fd`` until its end or ``disconnect``; unbuffered, so lines that
        arrive together are all queued at once and a pending read never outlives the session."""
        pending = b""
        while not self._stop.is_set():
            if not select.select([fd], [], [], POLL_S)[0]:
                continue
            chunk = os.read(fd, 4096)
            if not chunk:
                break
            *lines, pending = (pending + chunk).split(b"\n")
            for line in lines:
                self._lines.put(line.decode("utf-8", errors="replace"))
        if pending:
            self._lines.put(pending.decode("utf-8", errors="replace"))
        self._lines.put(None)


def _action(values: Any) -> dict[str, float]:
    return {name: float(v) for name, v in zip(ACTION_NAMES, values, strict=True)}


def _open_commands(path: Path) -> IO[str]:
    """A named pipe opened for reading without waiting for a writer, and never at end of input
    when a writer leaves (it is opened for writing too); a regular file is read once."""
    if not path.exists():
        os.mkfifo(path)
    if stat.S_ISFIFO(path.stat().st_mode):
        return open(os.open(path, os.O_RDWR), encoding="utf-8")
    return path.open(encoding="utf-8")
