"""Supervision -> action: the offline grammar and an LLM behind a real local HTTP endpoint."""

from __future__ import annotations

import logging
import math

import numpy as np
import pytest

from lerobot_clip_rt import vocabulary as v
from lerobot_clip_rt.data.translate import (
    LLMTranslator,
    OfflineTranslator,
    TranslationError,
    validate_action,
)
from lerobot_clip_rt.llm import LLMConfig


def test_offline_translator_understands_every_generated_phrasing():
    translator = OfflineTranslator()
    for pid in range(v.NUM_PRIMITIVES):
        for phrase in v.paraphrases(pid):
            translation = translator.translate(phrase)
            assert translation.primitive_id == pid, phrase
            np.testing.assert_allclose(translation.action, v.LOOKUP_TABLE[pid], atol=2e-4)


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("Move left a lot!", [0, 0.2, 0, 0, 0, 0, 0, -1]),
        ("move forward 3cm", [0.03, 0, 0, 0, 0, 0, 0, -1]),
        ("go back 25 mm", [-0.025, 0, 0, 0, 0, 0, 0, -1]),
        ("lift it up two centimeters", [0, 0, 0.02, 0, 0, 0, 0, -1]),
        ("turn right", [0, 0, 0, 0, 0, 0.7854, 0, -1]),
        ("rotate the gripper 30 degrees clockwise", [0, 0, 0, 0, 0, 0, math.radians(30), -1]),
        ("tilt end effector down a tiny bit", [0, 0, 0, 0, 0.0872, 0, 0, -1]),
        ("please grab it", [0, 0, 0, 0, 0, 0, 0, 0]),
        ("let go", [0, 0, 0, 0, 0, 0, 0, 1]),
    ],
)
def test_offline_translator_table(text, expected):
    np.testing.assert_allclose(OfflineTranslator().translate(text).action, expected, atol=1e-4)


@pytest.mark.parametrize(
    ("text", "reason"),
    [
        ("what a nice day", "does not describe"),
        ("", "empty"),
        ("go left and up", "one direction"),
        ("move up 50 cm", "at most 20 cm"),
        ("rotate gripper 120 degrees clockwise", "at most 90"),
        ("tilt the arm", "up or down"),
        ("roll the arm", "which way"),
        ("move left 10 degrees", "degrees are for rotations"),
        ("open and close the gripper", "open or close"),
    ],
)
def test_offline_translator_refuses(text, reason):
    with pytest.raises(TranslationError, match=reason):
        OfflineTranslator().translate(text)


def test_validation_rules():
    with pytest.raises(TranslationError, match="one motion at a time"):
        validate_action(np.array([0.1, 0.1, 0, 0, 0, 0, 0, -1]), "diagonal")
    with pytest.raises(TranslationError, match="gripper command"):
        validate_action(np.array([0, 0, 0, 0, 0, 0, 0, 0.5]), "half open")


def test_llm_translator_against_a_local_endpoint(caplog, chat_server):
    secret = "sk-test-secret-123"
    translator = LLMTranslator(LLMConfig(base_url=chat_server.base_url, model="tiny", api_key=secret, timeout_s=2))
    # A valid reply: degrees become radians, the table's angles snap to its printed values.
    chat_server.reply = "[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 45.0, -1]"
    translation = translator.translate("rotate gripper 45 degrees clockwise")
    assert translation.primitive_id == v.PRIMITIVE_TEXTS.index("rotate gripper 45 degrees clockwise")
    chat_server.reply = "Sure! The command is [0.0, 0.2, 0.0, 0.0, 0.0, 0.0, 0.0, -1]."
    assert translator.translate("move left a lot").primitive_id == 15
    request = chat_server.requests[-1]
    assert request["path"] == "/v1/chat/completions" and request["body"]["model"] == "tiny"
    assert "move left a lot" in request["body"]["messages"][-1]["content"]
    assert request["auth"] == f"Bearer {secret}"

    # Replies that must ask the operator again, never execute.
    for bad in ("I would move left.", "[0.1, 0.2]", "[0, 0, 0, 0, 0, 0, 0, -1]", "[0.5, 0, 0, 0, 0, 0, 0, -1]",
                "[0.0, 0.1, 0.1, 0, 0, 0, 0, -1]", '["a", 0, 0, 0, 0, 0, 0, -1]'):  # fmt: skip
        chat_server.reply = bad
        with pytest.raises(TranslationError):
            translator.translate("move left")

    chat_server.raw_body = b"{not json"
    with caplog.at_level(logging.DEBUG), pytest.raises(TranslationError, match="did not answer"):
        translator.translate("move left")
    chat_server.raw_body = None

    chat_server.delay_s = 1.5
    slow = LLMTranslator(LLMConfig(base_url=chat_server.base_url, model="tiny", api_key=secret, timeout_s=0.3))
    with caplog.at_level(logging.DEBUG), pytest.raises(TranslationError, match="Timeout"):
        slow.translate("move left")
    assert secret not in caplog.text
    assert secret not in repr(translator.chat.config)
