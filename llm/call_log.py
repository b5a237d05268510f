"""The JSONL call log of a run, and recordings read back for replay.

Every attempt the client makes is one line of ``<run_dir>/llm_calls.jsonl``::

    {"timestamp": "2025-01-01T12:00:00.000+00:00", "purpose": "semdiv/reward", "mode": "live",
     "backend": "litellm", "key": "<sha256>", "model": "gpt-4o", "messages": [...],
     "sampling": {"max_tokens": 1024, "temperature": 0.7}, "attempt": 1, "final": true,
     "text": "...", "reply_model": "gpt-4o-2024-08-06", "prompt_tokens": 812, "completion_tokens": 240,
     "cost_usd": 0.0044, "latency_s": 3.1, "cached": false, "error": null}

``key`` is :func:`llm.protocol.request_key` of (model, messages, sampling).
``final`` marks the outcome of a request (its successful attempt, or its last
failed one); ``error`` is ``{"type": "LLMTimeout", "message": "..."}`` for a
failed attempt. A :class:`Recording` keeps the final records, per key in file
order, so that the n-th identical request of a replay gets the n-th recorded
outcome, failures included: a replay takes the same path as the recorded run.
"""

from __future__ import annotations

import json
import threading
from collections import defaultdict
from pathlib import Path
from typing import Any

CALLS_FILE = "llm_calls.jsonl"
CACHE_FILE = "llm_cache.jsonl"


class CallLog:
    """Append-only JSONL file (or, with ``path=None``, records kept in memory only)."""

    def __init__(self, path: str | Path | None):
        self.path = Path(path) if path is not None else None
        self.records: list[dict[str, Any]] = []
        self._lock = threading.Lock()
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)

    def append(self, record: dict[str, Any]) -> None:
        line = json.dumps(record, ensure_ascii=False, sort_keys=True, default=repr)
        with self._lock:
            self.records.append(record)
            if self.path is not None:
                with self.path.open("a", encoding="utf-8") as f:
                    f.write(line + "\n")


def read_jsonl(path: Path) -> list[dict[str, Any]]:
    records = []
    with path.open(encoding="utf-8") as f:
        for number, line in enumerate(f, 1):
            if not line.strip():
                continue
            try:
                records.append(json.loads(line))
            except json.JSONDecodeError as err:
                raise ValueError(f"{path}:{number} is not valid JSON ({err}); the recording is corrupt") from err
    return records


def resolve_recording(path: str | Path) -> Path:
    """A recording file, or a run folder holding ``llm_cache.jsonl`` or ``llm_calls.jsonl``."""
    path = Path(path)
    if path.is_dir():
        for name in (CACHE_FILE, CALLS_FILE):
            if (path / name).is_file():
                return path / name
        raise FileNotFoundError(f"run folder {path} holds neither {CACHE_FILE} nor {CALLS_FILE}")
    if not path.is_file():
        raise FileNotFoundError(f"recording {path} does not exist")
    return path


class Recording:
    """Final outcomes per request key, handed out in recorded order."""

    def __init__(self, records: list[dict[str, Any]], source: str = "<memory>"):
        self.source = source
        self._outcomes: dict[str, list[dict[str, Any]]] = defaultdict(list)
        for record in records:
            if record.get("final"):
                self._outcomes[record["key"]].append(record)
        self._served: dict[str, int] = defaultdict(int)
        self._lock = threading.Lock()

    @classmethod
    def load(cls, path: str | Path) -> "Recording":
        file = resolve_recording(path)
        return cls(read_jsonl(file), source=str(file))

    def __len__(self) -> int:
        return sum(len(v) for v in self._outcomes.values())

    def recorded(self, key: str) -> int:
        return len(self._outcomes.get(key, ()))

    def next(self, key: str) -> tuple[dict[str, Any] | None, int]:
        """The next unserved outcome for ``key`` (None when exhausted) and its 1-based index."""
        with self._lock:
            index = self._served[key]
            outcomes = self._outcomes.get(key, [])
            if index >= len(outcomes):
                return None, index + 1
            self._served[key] = index + 1
            return outcomes[index], index + 1
