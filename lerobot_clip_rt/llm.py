"""The OpenAI-compatible chat client shared by LLM translation (teleop) and LLM guidance (rollout)."""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass, field


class LLMError(RuntimeError):
    """The endpoint gave no usable answer (transport error, timeout, malformed response)."""


@dataclass
class LLMConfig:
    """An OpenAI-compatible chat endpoint. The key is read from the environment by default."""

    # Endpoint (default $OPENAI_BASE_URL or OpenAI's).
    base_url: str = field(default_factory=lambda: os.environ.get("OPENAI_BASE_URL", "https://api.openai.com/v1"))
    # Model name (default $CLIP_RT_LLM_MODEL or gpt-4o).
    model: str = field(default_factory=lambda: os.environ.get("CLIP_RT_LLM_MODEL", "gpt-4o"))
    # None reads $OPENAI_API_KEY.
    api_key: str | None = field(default=None, repr=False)
    # Seconds to wait for a reply.
    timeout_s: float = 20.0

    def resolved_key(self) -> str:
        return self.api_key or os.environ.get("OPENAI_API_KEY") or "not-needed"


class ChatClient:
    """One deterministic (temperature 0) chat completion per call, with no retries: a caller
    that is driving a robot decides itself what to do when the endpoint fails."""

    def __init__(self, config: LLMConfig):
        from openai import OpenAI  # the `llm` extra

        self.config = config
        self.client = OpenAI(
            base_url=config.base_url, api_key=config.resolved_key(), timeout=config.timeout_s, max_retries=0
        )

    def complete(self, system: str, user: str | list) -> str:
        """The reply's text; raises LLMError on any transport or protocol failure."""
        from openai import OpenAIError

        try:
            reply = self.client.chat.completions.create(
                model=self.config.model,
                messages=[{"role": "system", "content": system}, {"role": "user", "content": user}],
                temperature=0,
            )
            return reply.choices[0].message.content or ""
        except (OpenAIError, ValueError, IndexError, AttributeError, TypeError) as err:
            logging.warning("LLM endpoint %s failed: %s", self.config.base_url, type(err).__name__)
            raise LLMError(f"the LLM endpoint did not answer usefully ({type(err).__name__})") from err
