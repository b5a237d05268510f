"""``reward_api_text(env)``: what an LLM is told before it writes a reward function."""

from __future__ import annotations

import sys

import jax

from jaxmarl_sem.environment import docstring_section
from llm.safe_namespace import ARRAY_ATTRS, JNP_NAMES, SAFE_BUILTINS
from llm.sandbox import MAX_LOOP_ITERATIONS, MAX_RANGE
from llm.transitions import transition_structure


def _unwrap(env):
    return getattr(env, "unwrapped", env)


def _action_text(env) -> str:
    lines = []
    for agent in env.agents:
        space = env.action_space(agent)
        lines.append(f"    action[{agent!r}]: {space!r}, shape {tuple(space.shape)}, dtype {space.dtype}")
    doc = docstring_section(sys.modules[type(env).__module__].__doc__ or "", "Actions")
    return "\n".join(lines) + (f"\n\n{doc}" if doc else "")


def _shapes_text(env) -> str:
    """Concrete shapes of this configuration (the docstring often writes them symbolically)."""
    leaves = jax.tree_util.tree_flatten_with_path(transition_structure(env).state)[0]
    return "\n".join(
        f"    {jax.tree_util.keystr(path).lstrip('.')}: shape {tuple(x.shape)}, dtype {x.dtype}" for path, x in leaves
    )


def reward_api_text(env) -> str:
    env = _unwrap(env)
    agents = tuple(env.agents)
    state_doc = env.state_doc or "(this environment documents no state fields)"
    return f"""\
Write a Python function

    def reward(state, action, next_state):
        ...

that returns the reward of every agent for one transition of the {env.name} environment.
It is traced with JAX (jit and vmap): write it with jnp array operations on ONE transition
(no batch axis); Python `if` on array values is not possible, use jnp.where.

Arguments
    state       the environment state before the step (fields below)
    action      dict agent name -> action array taken at this step
    next_state  the state after the step, before any episode reset

Return (canonical form) a float32 array of shape (NUM_AGENTS,), agents in the order of AGENTS;
a dict {{agent name: float scalar}} with exactly the agent names is also accepted. The reward must
be finite and must vary between transitions.

Predefined names
    AGENTS = {agents!r}
    NUM_AGENTS = {len(agents)}
    jnp: a curated subset of jax.numpy (no imports needed or allowed). Available:
        {", ".join(JNP_NAMES)}, and jnp.linalg.norm
    builtins: {", ".join(SAFE_BUILTINS)} (range only with constant bounds, at most {MAX_RANGE})
    array attributes and methods: {", ".join(sorted(ARRAY_ATTRS))}

Rules: one top-level `def reward(state, action, next_state)`, optional top-level helper
functions (no recursion) and NAME = <literal> constants. No imports, no names starting with
`_`, no while, lambda, try, with, class, global, f-strings or string formatting. for loops and
comprehensions only over range(<constant>), AGENTS, action.items() or zip/enumerate of those
(at most {MAX_LOOP_ITERATIONS} iterations in total); prefer vectorised jnp operations.

Actions
{_action_text(env)}

State fields (state.<field> and next_state.<field>; nothing else of the state is accessible)
{state_doc}

Shapes in this configuration
{_shapes_text(env)}
"""
