"""Frozen policies for the agents an algorithm does not train.

SemDiv trains an agent against fixed teammates, the self-play league trains a
team against past snapshots or a scripted bot: the agents outside
``controlled_agents`` then act through a :class:`FrozenPolicy`. It is a pair of
pure functions with its parameters passed in explicitly, so that a population of
partners can be stacked and vmapped, and nothing is trained through it::

    carry = policy.init_carry(num_envs)
    carry, actions = policy.act(params, carry, obs, done, key, state)

``obs`` maps agent name to a ``[num_envs, ...]`` array (all agents of the env),
``done`` is ``[num_envs]`` (true where an episode just restarted), ``state`` is
the batched env state (scripted policies may read it) and ``actions`` maps each
of ``policy.agents`` to ``[num_envs, ...]``.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable, Sequence

import jax
import jax.numpy as jnp


@dataclasses.dataclass(frozen=True)
class FrozenPolicy:
    agents: tuple[str, ...]
    act: Callable[..., tuple[Any, dict]]
    init_carry: Callable[[int], Any] = lambda num_envs: ()
    name: str = "frozen"


def random_policy(env, agents: Sequence[str]) -> FrozenPolicy:
    """Uniformly random legal actions (respects ``get_avail_actions`` for discrete spaces)."""
    agents = tuple(agents)

    def act(params, carry, obs, done, key, state):
        avail = jax.vmap(env.get_avail_actions)(state)
        actions = {}
        for agent, k in zip(agents, jax.random.split(key, len(agents))):
            space = env.action_space(agent)
            if hasattr(space, "n"):
                logits = jnp.where(avail[agent], 0.0, -jnp.inf)
                actions[agent] = jax.random.categorical(k, logits).astype(jnp.int32)
            else:
                batch = done.shape[0]
                actions[agent] = jax.random.uniform(
                    k, (batch,) + tuple(space.shape), minval=space.low, maxval=space.high
                )
        return carry, actions

    return FrozenPolicy(agents, act, name="random")


def scripted_policy(agents: Sequence[str], fn: Callable[[dict, Any, jax.Array], dict], name: str = "scripted"):
    """Wrap ``fn(obs, state, key) -> actions`` (batched) as a parameter-free FrozenPolicy."""

    def act(params, carry, obs, done, key, state):
        return carry, fn(obs, state, key)

    return FrozenPolicy(tuple(agents), act, name=name)
