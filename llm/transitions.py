"""A batch of real transitions from an environment, for checking reward functions.

``collect_transitions(env, n)`` runs ``num_envs`` environments in parallel
with uniformly random actions and returns ``Transitions(state, action,
next_state)`` with a leading batch axis of ``n``: ``next_state`` comes from
``env.step_env``, i.e. before any auto-reset (the state a reward function
sees at the end of an episode is the terminal one), while the rollout itself
continues from a reset state after an episode ends. Results are cached per
environment object, since a pipeline checks many candidate rewards against
the same environment.
"""

from __future__ import annotations

import math
import weakref
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from jaxmarl_sem.environment import select_tree


class Transitions(NamedTuple):
    state: Any  # env state pytree, leading axis [n]
    action: dict[str, jax.Array]  # agent -> [n, *action_shape]
    next_state: Any  # pre-reset successor states, leading axis [n]

    @property
    def size(self) -> int:
        return int(jax.tree.leaves(self.state)[0].shape[0])

    def take(self, i: int) -> "Transitions":
        """The i-th transition, without batch axis."""
        return jax.tree.map(lambda x: x[i], self)


_CACHE: "weakref.WeakKeyDictionary[Any, dict]" = weakref.WeakKeyDictionary()


def random_actions(env, key: jax.Array) -> dict[str, jax.Array]:
    keys = jax.random.split(key, env.num_agents)
    return {agent: env.action_space(agent).sample(k) for agent, k in zip(env.agents, keys)}


def collect_transitions(env, num_transitions: int = 256, *, seed: int = 0, num_envs: int = 16) -> Transitions:
    if num_transitions < 1:
        raise ValueError(f"num_transitions must be >= 1, got {num_transitions!r}")
    cache_key = (num_transitions, seed, num_envs)
    try:
        cached = _CACHE.setdefault(env, {})
    except TypeError:  # not weak-referenceable / hashable: no cache
        cached = {}
    if cache_key not in cached:
        cached[cache_key] = _collect(env, num_transitions, seed, num_envs)
    return cached[cache_key]


def _collect(env, num_transitions: int, seed: int, num_envs: int) -> Transitions:
    num_envs = min(num_envs, num_transitions)
    num_steps = math.ceil(num_transitions / num_envs)

    def one_step(state, key):
        k_act, k_step, k_reset = jax.random.split(key, 3)
        action = random_actions(env, k_act)
        _, next_state, _, dones, _ = env.step_env(k_step, state, action)
        _, reset_state = env.reset(k_reset)
        carry = select_tree(dones["__all__"], reset_state, next_state)
        return carry, Transitions(state, action, next_state)

    # A Python loop over one jitted batched step compiles faster than lax.scan on the CPU.
    step = jax.jit(jax.vmap(one_step))
    k_reset, k_steps = jax.random.split(jax.random.PRNGKey(seed))
    _, state = jax.jit(jax.vmap(env.reset))(jax.random.split(k_reset, num_envs))
    chunks = []
    for key in jax.random.split(k_steps, num_steps):
        state, chunk = step(state, jax.random.split(key, num_envs))
        chunks.append(chunk)
    return jax.tree.map(lambda *xs: jnp.concatenate(xs)[:num_transitions], *chunks)


def transition_structure(env) -> Transitions:
    """Shapes and dtypes of one transition (no batch axis), without running the environment."""
    state = jax.eval_shape(env.reset, jax.random.PRNGKey(0))[1]
    action = {
        agent: jax.ShapeDtypeStruct(tuple(env.action_space(agent).shape), jnp.dtype(env.action_space(agent).dtype))
        for agent in env.agents
    }
    return Transitions(state, action, state)
