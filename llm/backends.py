"""Backend registry: ``register_backend(name, factory)`` and ``make_backend(config)``.

A factory is called as ``factory(config: LLMConfig)`` and returns an object
with ``complete(request: LLMRequest) -> BackendReply`` (and optionally
``close()``), see :class:`llm.protocol.Backend`. Factories may be given as
``"module:attr"`` strings so that a backend's module, and its heavy
dependencies, load only when that backend is used. The built-in names:

=========  ===================================  ===================================
name       entry point                          notes
=========  ===================================  ===================================
litellm    ``llm.litellm_backend:LiteLLMBackend``  default; imports litellm on first call
scripted   ``llm.scripted:ScriptedBackend.from_config``  ``backend_options["replies"]``
local      ``llm.local_backend:LocalBackend``   optional extra ``local-llm``
offline    ``llm.offline:OfflineBackend``       catalogue of behaviours per env
=========  ===================================  ===================================

``llm/offline.py`` plugs in by defining ``OfflineBackend(config)``; until it
exists, asking for ``backend="offline"`` raises ``LLMBackendUnavailable``.
Backend-specific settings (e.g. which environment's catalogue to use) go in
``config.backend_options``; ``request.purpose`` tells what the pipeline is
asking for. Backends are built lazily, on the first request that needs one
(never in replay mode), so a failure to build is a recorded failed attempt.
"""

from __future__ import annotations

import importlib
from typing import Any, Callable

from llm.errors import LLMBackendUnavailable

Factory = Callable[[Any], Any]

_BACKENDS: dict[str, str | Factory] = {}


def register_backend(name: str, factory: str | Factory) -> None:
    """Register (or replace) backend ``name``; ``factory(config)`` builds it."""
    if not isinstance(name, str) or not name:
        raise ValueError(f"backend name must be a non-empty string, got {name!r}")
    _BACKENDS[name] = factory


def available_backends() -> list[str]:
    return sorted(_BACKENDS)


def _resolve(name: str, entry: str | Factory) -> Factory:
    if callable(entry):
        return entry
    module_name, _, attr = entry.partition(":")
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as err:
        if err.name == module_name:
            raise LLMBackendUnavailable(
                f"backend {name!r} is registered as {entry!r} but module {module_name!r} does not exist"
            ) from err
        raise
    target: Any = module
    for part in attr.split("."):
        target = getattr(target, part)
    return target


def make_backend(config) -> Any:
    """Build the backend ``config.backend`` names."""
    if config.backend not in _BACKENDS:
        raise LLMBackendUnavailable(
            f"unknown LLM backend {config.backend!r}; registered backends: {', '.join(available_backends())}"
        )
    return _resolve(config.backend, _BACKENDS[config.backend])(config)


register_backend("litellm", "llm.litellm_backend:LiteLLMBackend")
register_backend("scripted", "llm.scripted:ScriptedBackend.from_config")
register_backend("local", "llm.local_backend:LocalBackend")
register_backend("offline", "llm.offline:OfflineBackend")
