"""Turn untrusted LLM-written reward code into a jittable reward function, or say what is wrong.

::

    compiled = compile_reward(llm_reply_text, env)       # raises RewardRejected
    rewards = jax.vmap(compiled.fn)(states, actions, next_states)   # [batch, num_agents] float32

The code must define ``def reward(state, action, next_state)`` using only
``jnp`` (a curated subset), the env's documented state fields, ``AGENTS`` and
``NUM_AGENTS`` (the prompt text is :func:`reward_api_text`). Canonical
output: a float array of shape ``[num_agents]`` in ``env.agents`` order; a
dict ``{agent: float scalar}`` with exactly the agent names (or a list/tuple
of ``num_agents`` scalars) is accepted and stacked into that form. The
returned ``CompiledReward.fn`` always returns float32 ``[num_agents]``.

Steps, each failing with a :class:`~llm.errors.RewardRejected` whose
``stage`` names it and whose message the LLM can act on:

1. ``extract``: the code block of the reply (:mod:`llm.code_extract`).
2. ``syntax`` / ``sandbox``: the ``ast`` whitelist (:mod:`llm.sandbox`).
3. The checked code is rewritten (size-checked operators) and executed with
   only :func:`llm.safe_namespace.reward_globals` as globals and a handful of
   safe builtins.
4. ``trace`` / ``timeout`` / ``output``: ``jax.make_jaxpr`` of one
   transition under a time limit (:mod:`llm.time_limit`); the output must be
   ``[num_agents]`` floating (or the dict form).
5. ``program``: the jaxpr, sub-jaxprs included, has no host callbacks and
   no intermediate larger than ``max_intermediate_elements`` per transition,
   at most ``max_equations`` operations and ``max_work`` estimated element
   operations per transition (:mod:`llm.jaxpr_audit`).
6. ``values``: ``jit(vmap(fn))`` on ``num_transitions`` real transitions
   collected with random actions (:mod:`llm.transitions`); non-finite values,
   or one value for every agent and transition, are refused.

Wrapped environments are compiled against ``env.unwrapped``.
"""

from __future__ import annotations

import dataclasses
import time
import traceback
from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np

from llm.code_extract import extract_code
from llm.errors import RewardRejected
from llm.jaxpr_audit import audit_jaxpr
from llm.reward_prompt import reward_api_text
from llm.safe_namespace import reward_globals
from llm.sandbox import check_reward_source, field_tree, rewrite_reward_ast
from llm.time_limit import TraceTimeout, call_with_time_limit
from llm.transitions import Transitions, collect_transitions, transition_structure

__all__ = ["CompiledReward", "compile_reward", "reward_api_text", "RewardRejected"]

DEFAULT_MAX_INTERMEDIATE_ELEMENTS = 100_000
DEFAULT_MAX_EQUATIONS = 5_000
DEFAULT_MAX_WORK = 10_000_000
MAX_MESSAGE_CHARS = 800


@dataclasses.dataclass(frozen=True)
class CompiledReward:
    fn: Callable  # (state, action, next_state) -> float32 [num_agents]; pure, jittable, vmappable
    source: str  # the code that was compiled (extracted from the reply)
    agents: tuple[str, ...]
    output_form: str  # what the code returned: "array", "dict" or "sequence"
    diagnostics: dict[str, Any]  # reward statistics on the check batch, program size, timings

    def __call__(self, state, action, next_state) -> jax.Array:
        return self.fn(state, action, next_state)

    def as_dict(self, rewards: jax.Array) -> dict[str, jax.Array]:
        """``[..., num_agents]`` -> ``{agent: [...]}``, the env's reward format."""
        return {agent: rewards[..., i] for i, agent in enumerate(self.agents)}


def compile_reward(
    source: str,
    env,
    *,
    num_transitions: int = 256,
    trace_timeout_s: float = 10.0,
    max_intermediate_elements: int = DEFAULT_MAX_INTERMEDIATE_ELEMENTS,
    max_equations: int = DEFAULT_MAX_EQUATIONS,
    max_work: int = DEFAULT_MAX_WORK,
    transitions: Transitions | None = None,
    seed: int = 0,
    reject_constant: bool = True,
) -> CompiledReward:
    """Check and compile ``source`` (an LLM reply or bare code) for ``env``; raises ``RewardRejected``.

    ``transitions`` (from :func:`llm.transitions.collect_transitions`) replaces
    the batch collected with ``num_transitions`` and ``seed``.
    """
    env = getattr(env, "unwrapped", env)
    agents = tuple(env.agents)
    code = extract_code(source)

    # 2-3: static checks, rewrite, definitions.
    structure = transitions.take(0) if transitions is not None else transition_structure(env)
    tree, _ = check_reward_source(code, field_tree(structure.state), agents)
    namespace = reward_globals(agents)
    try:
        exec(compile(rewrite_reward_ast(tree), "<reward>", "exec"), namespace)
    except Exception as err:
        raise RewardRejected(f"defining the reward failed: {_describe(err, code)}", "trace") from None
    user_fn = namespace["reward"]

    def call_user(state, action, next_state):
        return user_fn(state, dict(action), next_state)

    # 4: trace one transition under a time limit.
    start = time.monotonic()
    try:
        closed, out = call_with_time_limit(
            lambda: jax.make_jaxpr(call_user, return_shape=True)(*_abstract(structure)), trace_timeout_s
        )
    except TraceTimeout:
        raise RewardRejected(
            f"tracing the reward took longer than {trace_timeout_s:g} s; avoid long Python loops and use"
            " vectorised jnp operations",
            "timeout",
        ) from None
    except Exception as err:
        raise RewardRejected(f"tracing the reward failed: {_describe(err, code)}", "trace") from None
    trace_s = time.monotonic() - start
    form = _check_output(out, agents)

    # 5: the traced program.
    stats = audit_jaxpr(
        closed, max_elements=max_intermediate_elements, max_equations=max_equations, max_work=max_work
    )

    # 6: real transitions.
    fn = _canonical(call_user, agents, form)
    batch = transitions if transitions is not None else collect_transitions(env, num_transitions, seed=seed)
    start = time.monotonic()
    try:
        values = call_with_time_limit(
            lambda: np.asarray(jax.jit(jax.vmap(fn))(batch.state, batch.action, batch.next_state)),
            max(trace_timeout_s, 30.0),
        )
    except TraceTimeout:
        raise RewardRejected("running the reward on the check batch took too long", "timeout") from None
    except Exception as err:
        raise RewardRejected(f"running the reward under jit(vmap) failed: {_describe(err, code)}", "trace") from None
    run_s = time.monotonic() - start
    _check_values(values, agents, reject_constant)

    diagnostics = {
        "num_transitions": int(values.shape[0]),
        "mean": values.mean(axis=0).tolist(),
        "std": values.std(axis=0).tolist(),
        "min": values.min(axis=0).tolist(),
        "max": values.max(axis=0).tolist(),
        "nonzero_fraction": float((values != 0).mean()),
        "equations": stats["equations"],
        "largest_value_elements": stats["largest_value"],
        "work": stats["work"],
        "trace_s": trace_s,
        "run_s": run_s,
    }
    return CompiledReward(fn=fn, source=code, agents=agents, output_form=form, diagnostics=diagnostics)


# --- helpers -------------------------------------------------------------------------


def _abstract(transition: Transitions) -> Transitions:
    return jax.tree.map(lambda x: jax.ShapeDtypeStruct(tuple(x.shape), x.dtype), transition)


def _is_float(dtype) -> bool:
    return jnp.issubdtype(dtype, jnp.floating)


def _is_float_scalar(x) -> bool:
    return getattr(x, "shape", None) == () and _is_float(x.dtype)


def _describe_leaf(x) -> str:
    if hasattr(x, "shape") and hasattr(x, "dtype"):
        return f"array of shape {tuple(x.shape)} and dtype {x.dtype}"
    return type(x).__name__


def _check_output(out, agents: tuple[str, ...]) -> str:
    n = len(agents)
    expected = (
        f"return a float array of shape ({n},) (one reward per agent, in the order {list(agents)}),"
        f" or a dict {{agent: float scalar}} with keys {list(agents)}"
    )
    if isinstance(out, dict):
        keys = list(out)
        missing = [a for a in agents if a not in out]
        extra = [k for k in keys if k not in agents]
        if missing or extra:
            raise RewardRejected(
                f"reward returned a dict with keys {keys}; missing {missing}, unexpected {extra}. {expected}", "output"
            )
        bad = {a: _describe_leaf(v) for a, v in out.items() if not _is_float_scalar(v)}
        if bad:
            raise RewardRejected(f"reward dict values must be float scalars; got {bad}. {expected}", "output")
        return "dict"
    if isinstance(out, (list, tuple)):
        if len(out) != n or not all(_is_float_scalar(v) for v in out):
            found = [_describe_leaf(v) for v in out][:8]
            raise RewardRejected(f"reward returned a {type(out).__name__} of {found}. {expected}", "output")
        return "sequence"
    if hasattr(out, "shape") and hasattr(out, "dtype"):
        shape = tuple(out.shape)
        if shape != (n,):
            raise RewardRejected(f"reward returned shape {shape}, expected ({n},). {expected}", "output")
        if not _is_float(out.dtype):
            raise RewardRejected(
                f"reward returned dtype {out.dtype}, expected a floating dtype; use .astype(jnp.float32). {expected}",
                "output",
            )
        return "array"
    raise RewardRejected(f"reward returned {_describe_leaf(out)}. {expected}", "output")


def _canonical(call_user: Callable, agents: tuple[str, ...], form: str) -> Callable:
    def fn(state, action, next_state):
        out = call_user(state, action, next_state)
        if form == "dict":
            out = jnp.stack([jnp.asarray(out[a]) for a in agents])
        elif form == "sequence":
            out = jnp.stack([jnp.asarray(x) for x in out])
        return jnp.asarray(out, dtype=jnp.float32).reshape(len(agents))

    return fn


def _check_values(values: np.ndarray, agents: tuple[str, ...], reject_constant: bool) -> None:
    bad = ~np.isfinite(values)
    if bad.any():
        i, j = map(int, np.argwhere(bad)[0])
        raise RewardRejected(
            f"reward is not finite on {int(bad.sum())} of {values.size} (transition, agent) pairs, e.g."
            f" {values[i, j]} for {agents[j]} on transition {i}; guard divisions, sqrt and log"
            " (e.g. jnp.sqrt(x + 1e-8), jnp.maximum(d, 1e-6))",
            "values",
        )
    if reject_constant and values.size and np.all(values == values.flat[0]):
        raise RewardRejected(
            f"reward is {float(values.flat[0])} for every agent on all {values.shape[0]} transitions collected with"
            " random actions, so it cannot guide learning; make it depend on the state, the change of state or"
            " the actions (e.g. add a dense shaping term)",
            "values",
        )


_CONTROL_FLOW_HINT = (
    "Python control flow (if, while, and, or, not, bool(), int(), float(), builtin min/max) cannot depend on"
    " array values under jit; use jnp.where, jnp.logical_and/or/not, jnp.minimum/maximum"
)


def _user_frame(err: BaseException) -> traceback.FrameSummary | None:
    seen = set()
    while err is not None and id(err) not in seen:
        seen.add(id(err))
        frames = [f for f in traceback.extract_tb(err.__traceback__) if f.filename == "<reward>"]
        if frames:
            return frames[-1]
        err = err.__cause__ or err.__context__
    return None


def _describe(err: BaseException, code: str) -> str:
    """``line N: `code`: Type: message`` plus a hint for common JAX mistakes."""
    frame = _user_frame(err)
    where = ""
    if frame is not None and frame.lineno:
        lines = code.splitlines()
        text = lines[frame.lineno - 1].strip() if frame.lineno <= len(lines) else ""
        where = f"line {frame.lineno}: `{text}`: "
    message = " ".join(str(err).split())
    if len(message) > MAX_MESSAGE_CHARS:
        message = message[:MAX_MESSAGE_CHARS] + "..."
    hint = ""
    if isinstance(err, (jax.errors.TracerBoolConversionError, jax.errors.ConcretizationTypeError)):
        hint = f". {_CONTROL_FLOW_HINT}"
    elif isinstance(err, TypeError) and "does not support item assignment" in message:
        hint = ". JAX arrays are immutable: use x = x.at[i].set(v)"
    return f"{where}{type(err).__name__}: {message}{hint}"
