"""LLM layer: the client every pipeline uses, and the sandboxed reward compiler.

Importing this package never imports litellm (seconds to import, and it needs
``LITELLM_LOCAL_MODEL_COST_MAP`` on machines without internet); the litellm
backend imports it on its first request.
"""

from llm.backends import available_backends, make_backend, register_backend
from llm.client import LLMClient
from llm.config import LLMConfig
from llm.errors import (
    BudgetExceeded,
    LLMAuthError,
    LLMBackendUnavailable,
    LLMBadReply,
    LLMConnectionError,
    LLMError,
    LLMRateLimited,
    LLMRequestError,
    LLMServerError,
    LLMTimeout,
    ReplayMiss,
    RewardRejected,
)
from llm.protocol import BackendReply, LLMReply, LLMRequest
from llm.reward_compiler import CompiledReward, compile_reward, reward_api_text
from llm.scripted import ScriptedBackend
from llm.transitions import Transitions, collect_transitions

__all__ = [
    "LLMClient",
    "LLMConfig",
    "LLMReply",
    "LLMRequest",
    "BackendReply",
    "ScriptedBackend",
    "register_backend",
    "make_backend",
    "available_backends",
    "LLMError",
    "LLMAuthError",
    "LLMBackendUnavailable",
    "LLMBadReply",
    "LLMConnectionError",
    "LLMRateLimited",
    "LLMRequestError",
    "LLMServerError",
    "LLMTimeout",
    "BudgetExceeded",
    "ReplayMiss",
    "RewardRejected",
    "CompiledReward",
    "compile_reward",
    "reward_api_text",
    "collect_transitions",
    "Transitions",
]
