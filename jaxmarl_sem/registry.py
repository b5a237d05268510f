"""Environment registry: ``make(name, **kwargs)``.

The core package does not import the environments (imports flow
``jaxmarl_sem <- envs``). Instead, packages announce their environments through
the ``jaxmarl_sem.envs`` entry-point group (see ``pyproject.toml``); each entry
point is a function that calls :func:`register`. Entry points are strings such
as ``"envs.lbf:LevelBasedForaging"``, so an environment's module (and its heavy
dependencies, e.g. MuJoCo) is imported only when that environment is made.
"""

from __future__ import annotations

import dataclasses
import difflib
import importlib
import importlib.metadata
import inspect
from typing import Any, Callable

ENTRY_POINT_GROUP = "jaxmarl_sem.envs"


class UnknownEnvironmentError(ValueError):
    pass


class InvalidEnvironmentArgument(TypeError):
    pass


@dataclasses.dataclass(frozen=True)
class EnvSpec:
    name: str
    entry_point: str | Callable[..., Any]
    kwargs: dict[str, Any]
    description: str = ""

    def factory(self) -> Callable[..., Any]:
        if callable(self.entry_point):
            return self.entry_point
        module_name, _, attr = self.entry_point.partition(":")
        return getattr(importlib.import_module(module_name), attr)


_REGISTRY: dict[str, EnvSpec] = {}
_plugins_loaded = False


def register(name: str, entry_point: str | Callable[..., Any], description: str = "", **kwargs: Any) -> None:
    """Register ``name``; ``kwargs`` are the scenario's defaults, overridable in ``make``."""
    _REGISTRY[name] = EnvSpec(name, entry_point, dict(kwargs), description)


def _load_plugins() -> None:
    global _plugins_loaded
    if _plugins_loaded:
        return
    _plugins_loaded = True
    for entry_point in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP):
        entry_point.load()()


def registered_envs() -> list[str]:
    _load_plugins()
    return sorted(_REGISTRY)


JAXMARL_PREFIX = "jaxmarl/"


def env_spec(name: str) -> EnvSpec:
    _load_plugins()
    if name.startswith(JAXMARL_PREFIX):
        # Any JaxMARL environment, e.g. "jaxmarl/SMAX", behind the adapter (optional extra).
        from functools import partial

        from jaxmarl_sem.wrappers import make_jaxmarl

        return EnvSpec(name, partial(make_jaxmarl, name[len(JAXMARL_PREFIX):]), {})
    if name not in _REGISTRY:
        close = difflib.get_close_matches(name, _REGISTRY, n=1)
        hint = f" Did you mean {close[0]!r}?" if close else ""
        raise UnknownEnvironmentError(
            f"unknown environment {name!r}.{hint} Registered environments: {', '.join(sorted(_REGISTRY))}"
            f" (and any JaxMARL environment as '{JAXMARL_PREFIX}<name>')"
        )
    return _REGISTRY[name]


def valid_kwargs(name: str) -> dict[str, Any]:
    """Keyword arguments ``make(name, ...)`` accepts, with their defaults for this scenario."""
    spec = env_spec(name)
    params = inspect.signature(spec.factory()).parameters
    defaults = {
        k: p.default
        for k, p in params.items()
        if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY) and k != "self"
    }
    defaults.update(spec.kwargs)
    return defaults


def make(name: str, **kwargs: Any):
    """Build a registered environment; unknown names and keywords raise with the valid choices."""
    spec = env_spec(name)
    factory = spec.factory()
    params = inspect.signature(factory).parameters
    takes_any = any(p.kind == p.VAR_KEYWORD for p in params.values())
    if not takes_any:
        unknown = sorted(set(kwargs) - set(params))
        if unknown:
            valid = ", ".join(sorted(valid_kwargs(name)))
            raise InvalidEnvironmentArgument(
                f"make({name!r}) got unknown keyword(s) {', '.join(map(repr, unknown))}. Valid keywords: {valid}"
            )
    return factory(**{**spec.kwargs, **kwargs})
