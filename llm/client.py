"""``LLMClient``: the one interface every pipeline uses to ask an LLM.

::

    client = LLMClient(LLMConfig(model="gpt-4o", budget_usd=2.0), run_dir="runs/exp1")
    try:
        reply = client.complete(messages, purpose="semdiv/reward")
    except BudgetExceeded:
        ...  # stop asking; keep training or save and exit
    except LLMError as err:
        ...  # this request failed (no key, endpoint down, bad reply): skip or fall back
    logger.log(client.metrics())

What the client adds on top of a backend (see :mod:`llm.backends`):

* retries of transient failures (timeouts, connection errors, 429, 5xx,
  malformed replies) with exponential back-off, ``max_retries`` extra
  attempts at most; permanent ones (bad key, bad request) fail at once;
* a per-run cost budget (:class:`llm.errors.BudgetExceeded`);
* the call log: every attempt, successful or not, is one JSONL line in
  ``<run_dir>/llm_calls.jsonl`` (see :mod:`llm.call_log`);
* modes ``live`` / ``record`` / ``replay`` (see :mod:`llm.config`): a replay
  answers each request with the recorded outcome of the identical request
  (same model, messages and sampling settings), the n-th repeat getting the
  n-th recorded outcome, with no backend at all, so a run re-does bit for bit.

Backend exceptions that are not ``LLMError`` (a bug in a backend) are logged
and re-raised as ``LLMError`` too, so a pipeline's ``except LLMError`` keeps
the run alive. Calls are thread-safe, but replay order is only reproducible
when a run issues its requests in a deterministic order.
"""

from __future__ import annotations

import time
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Callable, Sequence

from llm.backends import make_backend
from llm.call_log import CACHE_FILE, CALLS_FILE, CallLog, Recording
from llm.config import LLMConfig
from llm.errors import ERROR_TYPES, BudgetExceeded, LLMError, ReplayMiss
from llm.protocol import BackendReply, LLMReply, LLMRequest, Message, normalize_messages, prompt_preview, request_key
from llm.usage import Usage

MAX_BACKOFF_S = 30.0


def _now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="milliseconds")


class LLMClient:
    def __init__(
        self,
        config: LLMConfig | None = None,
        *,
        run_dir: str | Path | None = None,
        backend: Any | None = None,
        sleep: Callable[[float], None] = time.sleep,
    ):
        """``backend`` overrides ``config.backend`` with a ready instance (e.g. a ``ScriptedBackend``)."""
        self.config = config = config or LLMConfig()
        self.run_dir = Path(run_dir) if run_dir is not None else None
        self.log = CallLog(self.run_dir / CALLS_FILE if self.run_dir is not None else None)
        self.usage = Usage(budget_usd=config.budget_usd)
        self._backend = backend
        self._sleep = sleep
        self._store: CallLog | None = None
        self._recording: Recording | None = None
        if config.mode == "record":
            path = Path(config.cache_path) if config.cache_path else None
            if path is None and self.run_dir is not None:
                path = self.run_dir / CACHE_FILE
            if path is None:
                raise ValueError("llm.mode=record needs llm.cache_path or a run_dir to write the recording to")
            if path.exists() and path.stat().st_size > 0:
                raise ValueError(
                    f"llm.cache_path {path} already holds a recording; record each run into a fresh file"
                    " (replay hands out outcomes in order, so two runs in one file would mix)"
                )
            self._store = CallLog(path)
        elif config.mode == "replay":
            if not config.cache_path:
                raise ValueError("llm.mode=replay needs llm.cache_path: a recording or an earlier run's folder")
            self._recording = Recording.load(config.cache_path)

    # --- public API ------------------------------------------------------

    @property
    def backend(self):
        if self._backend is None:
            self._backend = make_backend(self.config)
        return self._backend

    def metrics(self) -> dict[str, float]:
        return self.usage.metrics()

    def complete(
        self,
        messages: str | Sequence[Message],
        *,
        purpose: str,
        temperature: float | None = None,
        max_tokens: int | None = None,
        **sampling: Any,
    ) -> LLMReply:
        """Ask the model; raises ``LLMError`` (request failed), ``BudgetExceeded`` or ``ReplayMiss``.

        ``sampling`` holds extra provider settings (``seed``, ``top_p``, ``stop``,
        ``response_format``, ...); they are sent and are part of the request key.
        """
        cfg = self.config
        msgs = normalize_messages(messages)
        settings = {
            "temperature": cfg.temperature if temperature is None else float(temperature),
            "max_tokens": cfg.max_tokens if max_tokens is None else int(max_tokens),
            **{k: v for k, v in sampling.items() if v is not None},
        }
        key = request_key(cfg.model, msgs, settings)
        request = LLMRequest(cfg.model, tuple(msgs), settings, purpose, cfg.timeout_s, key)
        try:
            self.usage.check_budget(purpose)
        except BudgetExceeded as err:
            self._log(request, attempt=0, final=False, error=err)
            raise
        if self._recording is not None:
            return self._replay(request)
        return self._call(request)

    def close(self) -> None:
        close = getattr(self._backend, "close", None)
        if close is not None:
            close()

    def __enter__(self) -> "LLMClient":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # --- live / record -------------------------------------------------

    def _call(self, request: LLMRequest) -> LLMReply:
        attempts = self.config.max_retries + 1
        failures = 0
        for attempt in range(1, attempts + 1):
            start = time.monotonic()
            try:
                reply = self.backend.complete(request)
                if not isinstance(reply, BackendReply) or not isinstance(reply.text, str):
                    raise LLMError(f"backend returned {type(reply).__name__}, expected BackendReply with text")
            except Exception as raw:
                latency = time.monotonic() - start
                err = raw if isinstance(raw, LLMError) else LLMError(f"backend raised {type(raw).__name__}: {raw}")
                err.purpose, err.model = request.purpose, err.model or request.model
                final = not (err.retryable and attempt < attempts)
                self.usage.add_failure(latency)
                record = self._log(request, attempt, final, error=err, latency=latency, failures_before=failures)
                if final:
                    if self._store is not None:
                        self._store.append(record)
                    if err is raw:
                        raise
                    raise err from raw
                failures += 1
                self._sleep(min(MAX_BACKOFF_S, self.config.retry_backoff_s * 2 ** (attempt - 1)))
                continue
            latency = time.monotonic() - start
            self.usage.add_reply(reply.prompt_tokens, reply.completion_tokens, reply.cost_usd, latency, cached=False)
            record = self._log(request, attempt, True, reply=reply, latency=latency, failures_before=failures)
            if self._store is not None:
                self._store.append(record)
            return LLMReply(
                text=reply.text,
                model=reply.model,
                prompt_tokens=reply.prompt_tokens,
                completion_tokens=reply.completion_tokens,
                cost_usd=reply.cost_usd,
                cached=False,
                key=request.key,
                purpose=request.purpose,
                latency_s=latency,
                attempts=attempt,
            )
        raise AssertionError("unreachable")  # pragma: no cover

    # --- replay --------------------------------------------------------

    def _replay(self, request: LLMRequest) -> LLMReply:
        recording = self._recording
        outcome, index = recording.next(request.key)
        if outcome is None:
            recorded = recording.recorded(request.key)
            err = ReplayMiss(
                f"replay miss for purpose {request.purpose!r}: this is request #{index} with key"
                f" {request.key[:16]} for model {request.model!r}, but {recording.source} recorded"
                f" {recorded} such request(s). Prompt (last user message, first 200 chars):"
                f" {prompt_preview(request.messages)!r}. The run diverged from the recording"
                " (other code, config, seed or model); record it again with llm.mode=record"
            )
            self._log(request, attempt=0, final=False, error=err, cached=True)
            raise err
        for _ in range(int(outcome.get("failures_before", 0))):
            self.usage.add_failure()
        error = outcome.get("error")
        if error:
            cls = ERROR_TYPES.get(error.get("type"), LLMError)
            err = cls(f"(replayed) {error.get('message', '')}", purpose=request.purpose, model=request.model)
            self.usage.add_failure(cost_usd=float(outcome.get("cost_usd") or 0.0))
            self._log(request, outcome.get("attempt", 1), True, error=err, cached=True)
            raise err
        reply = BackendReply(
            text=outcome["text"],
            model=outcome.get("reply_model") or request.model,
            prompt_tokens=int(outcome.get("prompt_tokens") or 0),
            completion_tokens=int(outcome.get("completion_tokens") or 0),
            cost_usd=float(outcome.get("cost_usd") or 0.0),
        )
        self.usage.add_reply(reply.prompt_tokens, reply.completion_tokens, reply.cost_usd, 0.0, cached=True)
        self._log(
            request, outcome.get("attempt", 1), True, reply=reply, cached=True,
            failures_before=int(outcome.get("failures_before", 0)),
        )
        return LLMReply(
            text=reply.text,
            model=reply.model,
            prompt_tokens=reply.prompt_tokens,
            completion_tokens=reply.completion_tokens,
            cost_usd=reply.cost_usd,
            cached=True,
            key=request.key,
            purpose=request.purpose,
            latency_s=0.0,
            attempts=int(outcome.get("attempt", 1)),
        )

    # --- log -------------------------------------------------------------

    def _log(
        self,
        request: LLMRequest,
        attempt: int,
        final: bool,
        *,
        reply: BackendReply | None = None,
        error: BaseException | None = None,
        latency: float = 0.0,
        cached: bool = False,
        failures_before: int = 0,
    ) -> dict[str, Any]:
        record = {
            "timestamp": _now(),
            "purpose": request.purpose,
            "mode": self.config.mode,
            "backend": self.config.backend,
            "key": request.key,
            "model": request.model,
            "messages": list(request.messages),
            "sampling": request.sampling,
            "attempt": attempt,
            "final": final,
            "failures_before": failures_before,
            "text": reply.text if reply is not None else None,
            "reply_model": reply.model if reply is not None else None,
            "prompt_tokens": reply.prompt_tokens if reply is not None else 0,
            "completion_tokens": reply.completion_tokens if reply is not None else 0,
            "cost_usd": reply.cost_usd if reply is not None else 0.0,
            "latency_s": round(latency, 6),
            "cached": cached,
            "error": None if error is None else {"type": type(error).__name__, "message": str(error)},
        }
        self.log.append(record)
        return record
