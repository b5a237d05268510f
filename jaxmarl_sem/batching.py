"""Stack and unstack per-agent dicts, for parameter-shared policies.

``stack_agents({"a": x_a, "b": x_b}, ["a", "b"])`` puts the agent on a new
leading axis (shape ``[num_agents, *x.shape]``); ``unstack_agents`` is its
inverse. ``flatten_agents`` / ``unflatten_agents`` additionally merge the agent
axis with the environment-batch axis (``[num_agents * num_envs, ...]``), the
layout PPO-style algorithms feed to one shared network.
"""

from __future__ import annotations

from typing import Sequence

import jax
import jax.numpy as jnp


def stack_agents(per_agent: dict, agents: Sequence[str]):
    """Dict of pytrees keyed by agent -> one pytree with a leading agent axis."""
    return jax.tree.map(lambda *xs: jnp.stack(xs), *[per_agent[a] for a in agents])


def unstack_agents(stacked, agents: Sequence[str]) -> dict:
    """Inverse of :func:`stack_agents`."""
    return {a: jax.tree.map(lambda x, i=i: x[i], stacked) for i, a in enumerate(agents)}


def flatten_agents(per_agent: dict, agents: Sequence[str]):
    """``{agent: [num_envs, ...]}`` -> ``[num_agents * num_envs, ...]`` (agent-major)."""
    return jax.tree.map(lambda x: x.reshape((-1,) + x.shape[2:]), stack_agents(per_agent, agents))


def unflatten_agents(flat, agents: Sequence[str]) -> dict:
    """Inverse of :func:`flatten_agents`."""
    n = len(agents)
    return unstack_agents(jax.tree.map(lambda x: x.reshape((n, -1) + x.shape[1:]), flat), agents)
