"""``LLMConfig``: which model, how to reach it, and how the run records it.

Backends (see :mod:`llm.backends`):

* ``litellm`` (default): any provider litellm knows, e.g. ``gpt-4o``,
  ``anthropic/claude-...``, ``ollama/llama3``, or an OpenAI-compatible server
  with ``model="openai/<name>"`` and ``api_base="http://127.0.0.1:PORT/v1"``.
* ``scripted``: replies from a list or a callable (tests).
* ``local``: a small GGUF model bundled in a PyPI package, served by
  ``llama-cpp-python`` on 127.0.0.1 (optional extra).
* ``offline``: a catalogue of behaviours per environment (``llm/offline.py``).

Modes:

* ``live``: call the backend; every attempt is appended to the run folder's
  ``llm_calls.jsonl``.
* ``record``: as ``live``, and the outcome of every request is also appended
  to ``cache_path`` (default ``<run_dir>/llm_cache.jsonl``), a recording that
  ``replay`` reads.
* ``replay``: answer only from ``cache_path`` (a recording, or the
  ``llm_calls.jsonl`` / run folder of any earlier run); nothing is sent
  anywhere, and a request that was not recorded raises ``ReplayMiss``.
"""

from __future__ import annotations

import dataclasses
from typing import Any

MODES = ("live", "record", "replay")


@dataclasses.dataclass
class LLMConfig:
    model: str = "gpt-4o"
    api_base: str | None = None  # e.g. "http://127.0.0.1:8000/v1" for an OpenAI-compatible server
    api_key_env: str | None = None  # name of the environment variable holding the key (never the key itself)
    backend: str = "litellm"
    mode: str = "live"
    temperature: float = 0.7
    max_tokens: int = 1024
    timeout_s: float = 60.0  # per attempt
    max_retries: int = 3  # extra attempts after the first, for transient errors only
    retry_backoff_s: float = 1.0  # wait before retry k is retry_backoff_s * 2**k (capped at 30 s)
    budget_usd: float | None = 5.0  # per run; None for no limit
    cache_path: str | None = None  # recording written by ``record`` and read by ``replay``
    backend_options: dict[str, Any] = dataclasses.field(default_factory=dict)

    def __post_init__(self):
        if self.mode not in MODES:
            raise ValueError(f"LLMConfig.mode={self.mode!r} is not valid; choose one of {', '.join(MODES)}")
        if not isinstance(self.model, str) or not self.model:
            raise ValueError(f"LLMConfig.model={self.model!r} must be a non-empty string such as 'gpt-4o'")
        if self.max_retries < 0:
            raise ValueError(f"LLMConfig.max_retries={self.max_retries!r} must be >= 0")
        if self.timeout_s <= 0:
            raise ValueError(f"LLMConfig.timeout_s={self.timeout_s!r} must be > 0")
        if self.max_tokens < 1:
            raise ValueError(f"LLMConfig.max_tokens={self.max_tokens!r} must be >= 1")
        if self.retry_backoff_s < 0:
            raise ValueError(f"LLMConfig.retry_backoff_s={self.retry_backoff_s!r} must be >= 0")
        if self.budget_usd is not None and self.budget_usd < 0:
            raise ValueError(f"LLMConfig.budget_usd={self.budget_usd!r} must be >= 0 or None (no limit)")
        if self.api_key_env is not None and not self.api_key_env.replace("_", "").isalnum():
            raise ValueError(
                f"LLMConfig.api_key_env must name an environment variable (e.g. 'OPENAI_API_KEY'),"
                f" not hold the key itself; got a value of length {len(self.api_key_env)}"
            )

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> "LLMConfig":
        """Build from a (Hydra/OmegaConf or plain) mapping; unknown keys raise with the valid ones."""
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(values) - names)
        if unknown:
            raise ValueError(f"unknown LLMConfig key(s) {', '.join(unknown)}; valid keys: {', '.join(sorted(names))}")
        return cls(**dict(values))
