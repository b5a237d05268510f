"""``ScriptedBackend``: answers from a list or a callable, for tests and dry runs.

``ScriptedBackend(["reply 1", "reply 2"])`` hands the replies out in order;
an item that is an exception (instance or class) is raised instead, which is
how tests exercise retries and failure paths; a :class:`BackendReply` item is
returned as is (to set token counts or cost). ``ScriptedBackend(fn)`` calls
``fn(request)`` for every attempt, which may return a string or a
``BackendReply`` or raise. Every request received is kept in ``requests``.
"""

from __future__ import annotations

from typing import Callable, Sequence, Union

from llm.errors import LLMError
from llm.protocol import BackendReply, LLMRequest, estimate_tokens

Item = Union[str, BackendReply, BaseException, type]


class ScriptedBackend:
    def __init__(
        self,
        replies: Sequence[Item] | Callable[[LLMRequest], str | BackendReply],
        *,
        cost_per_call: float = 0.0,
        model: str = "scripted",
    ):
        self._replies = replies if callable(replies) else list(replies)
        self.cost_per_call = float(cost_per_call)
        self.model = model
        self.requests: list[LLMRequest] = []

    @classmethod
    def from_config(cls, config) -> "ScriptedBackend":
        options = dict(config.backend_options)
        if "replies" not in options:
            raise LLMError("backend 'scripted' needs backend_options['replies'] (a list of strings or a callable)")
        return cls(options.pop("replies"), **options)

    @property
    def calls(self) -> int:
        return len(self.requests)

    def complete(self, request: LLMRequest) -> BackendReply:
        index = len(self.requests)
        self.requests.append(request)
        if callable(self._replies):
            item = self._replies(request)
        elif index < len(self._replies):
            item = self._replies[index]
        else:
            raise LLMError(
                f"scripted backend has no reply left: it holds {len(self._replies)} and this is request"
                f" {index + 1} (purpose {request.purpose!r})",
                purpose=request.purpose,
                model=self.model,
            )
        if isinstance(item, type) and issubclass(item, BaseException):
            raise item(f"scripted failure {item.__name__}")
        if isinstance(item, BaseException):
            raise item
        if isinstance(item, BackendReply):
            return item
        if not isinstance(item, str):
            raise TypeError(f"scripted reply {index} must be a string, BackendReply or exception, got {item!r:.100}")
        prompt = " ".join(m["content"] for m in request.messages)
        return BackendReply(
            text=item,
            model=self.model,
            prompt_tokens=estimate_tokens(prompt),
            completion_tokens=estimate_tokens(item),
            cost_usd=self.cost_per_call,
        )

    def close(self) -> None:
        pass
