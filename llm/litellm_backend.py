"""``LiteLLMBackend``: one attempt through ``litellm.completion``, errors mapped to ``LLMError``.

litellm takes seconds to import and, with no internet, aborts the interpreter
at exit unless ``LITELLM_LOCAL_MODEL_COST_MAP`` is set; so it is imported on
the first request only (:func:`import_litellm`), never at package import.

Keys: with ``api_key_env`` the key is read from that variable (missing or
empty is an ``LLMAuthError`` before any request is sent). Without it and
without ``api_base``, litellm's provider table says which variables the model
needs (``OPENAI_API_KEY`` for ``gpt-4o``, ...), checked the same way. With
``api_base`` and no ``api_key_env``, a placeholder key is sent: local
OpenAI-compatible servers ignore it.
"""

from __future__ import annotations

import os
from typing import Any

from llm.errors import (
    LLMAuthError,
    LLMBadReply,
    LLMConnectionError,
    LLMError,
    LLMRateLimited,
    LLMRequestError,
    LLMServerError,
    LLMTimeout,
)
from llm.protocol import BackendReply, LLMRequest

PLACEHOLDER_KEY = "sk-no-key-needed"


def import_litellm():
    """Import litellm the safe way (local cost map, no banner on errors)."""
    os.environ.setdefault("LITELLM_LOCAL_MODEL_COST_MAP", "True")
    import litellm

    litellm.suppress_debug_info = True
    return litellm


class LiteLLMBackend:
    def __init__(self, config):
        self.config = config

    # --- keys ---------------------------------------------------------

    def _api_key(self, litellm, model: str) -> str | None:
        env = self.config.api_key_env
        if env is not None:
            value = os.environ.get(env, "")
            if not value.strip():
                raise LLMAuthError(
                    f"no API key for model {model!r}: environment variable {env} is "
                    f"{'empty' if env in os.environ else 'not set'}. Export it, or set llm.api_key_env to the"
                    " variable that holds the key, or use llm.backend=offline / llm.mode=replay",
                    model=model,
                )
            return value
        if self.config.api_base is not None:
            return PLACEHOLDER_KEY
        try:
            check = litellm.validate_environment(model=model)
        except Exception:  # unknown provider: let the request itself report it
            return None
        missing = [k for k in check.get("missing_keys", []) if "KEY" in k or "TOKEN" in k]
        if missing:
            raise LLMAuthError(
                f"no API key for model {model!r}: environment variable(s) {', '.join(missing)} not set."
                " Export the key, or set llm.api_key_env, or point llm.api_base at a local server,"
                " or use llm.backend=offline / llm.mode=replay",
                model=model,
            )
        return None

    # --- one attempt ----------------------------------------------------

    def complete(self, request: LLMRequest) -> BackendReply:
        litellm = import_litellm()
        model = request.model
        kwargs: dict[str, Any] = dict(request.sampling)
        api_key = self._api_key(litellm, model)
        if api_key is not None:
            kwargs["api_key"] = api_key
        if self.config.api_base is not None:
            kwargs["api_base"] = self.config.api_base
        try:
            response = litellm.completion(
                model=model,
                messages=[dict(m) for m in request.messages],
                timeout=request.timeout_s,
                num_retries=0,  # the client retries, with back-off and a record of each attempt
                max_retries=0,
                **kwargs,
            )
        except Exception as err:  # litellm raises many types; map them all
            raise classify_error(litellm, err, model, self.config.api_base, request.timeout_s) from err
        return parse_response(litellm, response, model)

    def close(self) -> None:
        pass


def parse_response(litellm, response, model: str) -> BackendReply:
    try:
        choice = response.choices[0]
        text = choice.message.content
    except (AttributeError, IndexError, KeyError, TypeError) as err:
        raise LLMBadReply(f"malformed reply from {model!r}: no choices/message ({err})", model=model) from err
    if not isinstance(text, str) or not text.strip():
        reason = getattr(choice, "finish_reason", None)
        raise LLMBadReply(
            f"malformed reply from {model!r}: message content is {text!r:.50} (finish_reason={reason!r})",
            model=model,
        )
    usage = getattr(response, "usage", None)
    prompt_tokens = int(getattr(usage, "prompt_tokens", 0) or 0)
    completion_tokens = int(getattr(usage, "completion_tokens", 0) or 0)
    try:
        cost = float(litellm.completion_cost(completion_response=response) or 0.0)
    except Exception:  # model missing from the price table (local servers, ollama)
        cost = 0.0
    return BackendReply(
        text=text,
        model=str(getattr(response, "model", None) or model),
        prompt_tokens=prompt_tokens,
        completion_tokens=completion_tokens,
        cost_usd=cost,
    )


def classify_error(litellm, err: Exception, model: str, api_base: str | None, timeout_s: float) -> LLMError:
    """Map a litellm / openai / httpx exception to an ``LLMError`` subclass with a readable message."""
    where = api_base or "the provider's default endpoint"
    text = str(err).replace("litellm.", "").strip().rstrip(".")
    if len(text) > 400:
        text = text[:400] + "..."
    lowered = text.lower()
    exc = litellm.exceptions
    kw = dict(model=model)
    if isinstance(err, exc.Timeout) or "timed out" in lowered or "timeout" in type(err).__name__.lower():
        return LLMTimeout(f"request to {model!r} at {where} timed out after {timeout_s:g} s: {text}", **kw)
    refused = "connect" in lowered and ("refused" in lowered or "failed" in lowered)
    if isinstance(err, exc.APIConnectionError) or "connection error" in lowered or refused:
        return LLMConnectionError(
            f"cannot reach {where} for model {model!r}: {text}. Is the server running and llm.api_base right?", **kw
        )
    if isinstance(err, (exc.AuthenticationError, exc.PermissionDeniedError)) or "missing credentials" in lowered:
        return LLMAuthError(f"the provider rejected the API key for {model!r}: {text}", **kw)
    if isinstance(err, exc.RateLimitError):
        return LLMRateLimited(f"rate-limited by the provider for {model!r}: {text}", **kw)
    if isinstance(err, (exc.NotFoundError, exc.BadRequestError, exc.UnprocessableEntityError)):
        return LLMRequestError(f"the provider refused the request for {model!r}: {text}", **kw)
    if isinstance(err, (exc.ServiceUnavailableError, exc.InternalServerError, exc.BadGatewayError, exc.APIError)):
        return LLMServerError(f"server error from {where} for {model!r}: {text}", **kw)
    return LLMError(f"unexpected {type(err).__name__} from litellm for {model!r}: {text}", **kw)
