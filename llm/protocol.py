"""The data that flows between a pipeline, the client and a backend.

A pipeline calls ``LLMClient.complete(messages, purpose=...)`` and gets an
:class:`LLMReply`. The client hands each attempt to a backend as an
:class:`LLMRequest`; a backend answers with a :class:`BackendReply` or raises
an :class:`llm.errors.LLMError`.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from typing import Any, Protocol, Sequence

Message = dict[str, str]  # {"role": "system" | "user" | "assistant", "content": str}
ROLES = ("system", "user", "assistant", "tool")


def normalize_messages(messages: str | Sequence[Message]) -> list[Message]:
    """A string becomes one user message; otherwise check roles and string contents."""
    if isinstance(messages, str):
        return [{"role": "user", "content": messages}]
    out = []
    for i, message in enumerate(messages):
        if not isinstance(message, dict) or "role" not in message or "content" not in message:
            raise ValueError(f"message {i} must be a dict with 'role' and 'content', got {message!r:.200}")
        if message["role"] not in ROLES:
            raise ValueError(f"message {i} has role {message['role']!r}; valid roles: {', '.join(ROLES)}")
        if not isinstance(message["content"], str):
            raise ValueError(f"message {i} content must be a string, got {type(message['content']).__name__}")
        out.append({"role": message["role"], "content": message["content"]})
    if not out:
        raise ValueError("messages is empty")
    return out


def request_key(model: str, messages: Sequence[Message], sampling: dict[str, Any]) -> str:
    """sha256 of (model, messages, sampling settings), canonical JSON; the recording's lookup key."""
    try:
        blob = json.dumps(
            {"model": model, "messages": list(messages), "sampling": sampling},
            sort_keys=True,
            separators=(",", ":"),
            ensure_ascii=True,
        )
    except TypeError as err:
        raise ValueError(f"sampling settings must be JSON values (for the log and replay): {err}") from None
    return hashlib.sha256(blob.encode()).hexdigest()


def prompt_preview(messages: Sequence[Message], limit: int = 200) -> str:
    """First ``limit`` characters of the last user message (the part that varies between requests)."""
    users = [m["content"] for m in messages if m["role"] == "user"]
    text = users[-1] if users else messages[-1]["content"]
    return text[:limit]


@dataclasses.dataclass(frozen=True)
class LLMRequest:
    model: str
    messages: tuple[Message, ...]
    sampling: dict[str, Any]  # temperature, max_tokens and any extra settings (seed, top_p, stop, ...)
    purpose: str
    timeout_s: float
    key: str


@dataclasses.dataclass(frozen=True)
class BackendReply:
    text: str
    model: str
    prompt_tokens: int = 0
    completion_tokens: int = 0
    cost_usd: float = 0.0


@dataclasses.dataclass(frozen=True)
class LLMReply:
    text: str
    model: str
    prompt_tokens: int
    completion_tokens: int
    cost_usd: float
    cached: bool  # True when served from a recording (replay mode)
    key: str = ""
    purpose: str = ""
    latency_s: float = 0.0
    attempts: int = 1


class Backend(Protocol):
    """What a backend provides. Factories are called as ``factory(config: LLMConfig)``."""

    def complete(self, request: LLMRequest) -> BackendReply:
        """One attempt; raise an ``LLMError`` subclass on failure (``retryable`` ones are retried)."""
        ...

    def close(self) -> None:  # optional
        ...


def estimate_tokens(text: str) -> int:
    """Rough token count (4 characters a token) for backends that do not report usage."""
    return (len(text) + 3) // 4
