"""Token, cost and call accounting for one run, and the budget check.

``metrics()`` is what a run logs next to its training metrics:

===========================  ==================================================
``llm/calls``                requests answered with a reply (replayed ones too)
``llm/failures``             failed attempts (each retry that failed counts)
``llm/cached_calls``         replies served from a recording
``llm/prompt_tokens``        prompt tokens of all answered requests
``llm/completion_tokens``    completion tokens of all answered requests
``llm/cost_usd``             dollars spent (recorded costs count in replay, so a
                             replay stops on the budget exactly where the
                             recorded run did)
``llm/latency_s``            seconds spent waiting on backends
===========================  ==================================================
"""

from __future__ import annotations

import dataclasses
import threading

from llm.errors import BudgetExceeded


@dataclasses.dataclass
class Usage:
    budget_usd: float | None = None
    calls: int = 0
    failures: int = 0
    cached_calls: int = 0
    prompt_tokens: int = 0
    completion_tokens: int = 0
    cost_usd: float = 0.0
    latency_s: float = 0.0
    _lock: threading.Lock = dataclasses.field(default_factory=threading.Lock, repr=False, compare=False)

    def check_budget(self, purpose: str | None = None) -> None:
        """Raise ``BudgetExceeded`` once the spend has reached the budget.

        Checked before each request: the request that crosses the budget is
        still answered (its money is spent), the next one is refused.
        """
        if self.budget_usd is not None and self.cost_usd >= self.budget_usd:
            raise BudgetExceeded(self.cost_usd, self.budget_usd, purpose)

    def add_reply(self, prompt_tokens: int, completion_tokens: int, cost_usd: float, latency_s: float, cached: bool):
        with self._lock:
            self.calls += 1
            self.cached_calls += int(cached)
            self.prompt_tokens += int(prompt_tokens)
            self.completion_tokens += int(completion_tokens)
            self.cost_usd += float(cost_usd)
            self.latency_s += float(latency_s)

    def add_failure(self, latency_s: float = 0.0, cost_usd: float = 0.0):
        with self._lock:
            self.failures += 1
            self.latency_s += float(latency_s)
            self.cost_usd += float(cost_usd)

    def metrics(self) -> dict[str, float]:
        return {
            "llm/calls": self.calls,
            "llm/failures": self.failures,
            "llm/cached_calls": self.cached_calls,
            "llm/prompt_tokens": self.prompt_tokens,
            "llm/completion_tokens": self.completion_tokens,
            "llm/cost_usd": self.cost_usd,
            "llm/latency_s": self.latency_s,
        }
