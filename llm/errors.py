"""Exceptions of the LLM layer, grouped by what a pipeline should do with them.

* :class:`LLMError` and its subclasses: one request failed (no key, endpoint
  down, timeout, malformed reply, ...). The run goes on: the pipeline skips
  the candidate, falls back, or retries later. ``retryable`` says whether the
  client retried it with back-off before giving up.
* :class:`BudgetExceeded`: the run's LLM budget is spent. Not an ``LLMError``,
  so that ``except LLMError`` does not swallow it; pipelines catch it to stop
  the LLM part of the run cleanly (and keep training, or save and exit).
* :class:`ReplayMiss`: a replayed run asked for something that was not
  recorded, i.e. the run diverged from the recording. A hard error.
* :class:`RewardRejected`: LLM-written reward code failed the sandbox; the
  message is written for the LLM to read and fix its code.
"""

from __future__ import annotations


class LLMError(Exception):
    """A request to the LLM failed; the message says why and what to do."""

    retryable = False

    def __init__(self, message: str, *, purpose: str | None = None, model: str | None = None):
        super().__init__(message)
        self.purpose = purpose
        self.model = model


class LLMAuthError(LLMError):
    """Missing, empty or rejected API key."""


class LLMConnectionError(LLMError):
    """The endpoint cannot be reached (nothing listening, DNS, refused connection)."""

    retryable = True


class LLMTimeout(LLMError):
    """The request took longer than ``LLMConfig.timeout_s``."""

    retryable = True


class LLMRateLimited(LLMError):
    """The provider asked us to slow down (HTTP 429)."""

    retryable = True


class LLMServerError(LLMError):
    """The provider failed on its side (HTTP 5xx, overloaded)."""

    retryable = True


class LLMRequestError(LLMError):
    """The provider refused the request itself (unknown model, bad parameters, context too long)."""


class LLMBadReply(LLMError):
    """The reply had no usable text (no choices, empty or non-string content)."""

    retryable = True


class LLMBackendUnavailable(LLMError):
    """The configured backend cannot be built (unknown name, optional package missing)."""


ERROR_TYPES: dict[str, type[LLMError]] = {
    cls.__name__: cls
    for cls in (
        LLMError,
        LLMAuthError,
        LLMConnectionError,
        LLMTimeout,
        LLMRateLimited,
        LLMServerError,
        LLMRequestError,
        LLMBadReply,
        LLMBackendUnavailable,
    )
}


class BudgetExceeded(Exception):
    """The run's LLM cost budget (``LLMConfig.budget_usd``) is spent; stop asking the LLM."""

    def __init__(self, spent_usd: float, budget_usd: float, purpose: str | None = None):
        self.spent_usd = spent_usd
        self.budget_usd = budget_usd
        self.purpose = purpose
        super().__init__(
            f"LLM budget exceeded: spent ${spent_usd:.4f} of ${budget_usd:.4f}"
            + (f" (refused request for {purpose!r})" if purpose else "")
            + "; raise llm.budget_usd to continue"
        )


class ReplayMiss(RuntimeError):
    """Replay mode got a request that the recording does not hold."""


class RewardRejected(ValueError):
    """LLM-written reward code was refused; ``str(err)`` tells the LLM what to fix.

    ``stage`` names the check that failed: ``extract``, ``syntax``, ``sandbox``,
    ``trace``, ``timeout``, ``output``, ``program`` or ``values``.
    """

    def __init__(self, message: str, stage: str):
        super().__init__(message)
        self.stage = stage
