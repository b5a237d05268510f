"""The multi-agent environment API (signature-compatible with JaxMARL's ``MultiAgentEnv``).

An environment is a Python object holding static configuration; all dynamic
data lives in a ``flax.struct.dataclass`` state. Per-agent quantities are dicts
keyed by agent name::

    obs, state = env.reset(key)
    obs, state, rewards, dones, infos = env.step(key, state, actions)

``dones["__all__"]`` marks the end of the episode; ``step`` then auto-resets
(the returned ``obs``/``state`` are those of the new episode), while
``step_env`` performs one transition without reset. ``infos`` holds per-env
arrays; every environment reports ``infos["success"]`` (bool, meaningful on
the step where ``dones["__all__"]`` is true) so that wrappers can log success
rates uniformly.

Beyond JaxMARL, environments here also provide:

* ``get_global_state(state)``: the centralised-critic input used by MAPPO.
* ``state_doc``: the documented state fields (name, shape, meaning) that the
  LLM reward writer sees; taken from the module docstring's ``State fields``
  section.
"""

from __future__ import annotations

import inspect
import re
import sys
from functools import partial
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from jaxmarl_sem.spaces import Box, Space

Obs = dict[str, jax.Array]
Actions = dict[str, jax.Array]
Rewards = dict[str, jax.Array]
Dones = dict[str, jax.Array]
Infos = dict[str, Any]


@struct.dataclass
class State:
    """Fields every environment state has; environments subclass it."""

    step: jax.Array  # int32 scalar, steps taken in the current episode


def select_tree(pred: jax.Array, on_true, on_false):
    """``lax.select`` leaf by leaf; ``pred`` is a boolean scalar."""
    return jax.tree.map(lambda a, b: jax.lax.select(pred, a, b), on_true, on_false)


class MultiAgentEnv:
    """Base class. Subclasses implement ``reset``, ``step_env`` and ``get_obs``."""

    # True when observations are a deterministic function of the state: ``step``
    # then computes them once, from the post-reset state, instead of for both
    # the continued and the reset episode (XLA drops the unused copies).
    obs_from_state: bool = False

    def __init__(self, num_agents: int):
        self.num_agents = num_agents
        self.agents: list[str] = [f"agent_{i}" for i in range(num_agents)]
        self.observation_spaces: dict[str, Space] = {}
        self.action_spaces: dict[str, Space] = {}

    # --- the JaxMARL API -------------------------------------------------

    @partial(jax.jit, static_argnums=(0,))
    def reset(self, key: jax.Array) -> tuple[Obs, State]:
        raise NotImplementedError

    @partial(jax.jit, static_argnums=(0,))
    def step(self, key: jax.Array, state: State, actions: Actions, reset_state: State | None = None):
        """One transition, auto-resetting when the episode ends."""
        key, key_reset = jax.random.split(key)
        obs_st, state_st, rewards, dones, infos = self.step_env(key, state, actions)
        if reset_state is None:
            obs_re, state_re = self.reset(key_reset)
        else:
            state_re, obs_re = reset_state, self.get_obs(reset_state)
        done = dones["__all__"]
        state = select_tree(done, state_re, state_st)
        obs = self.get_obs(state) if self.obs_from_state else select_tree(done, obs_re, obs_st)
        return obs, state, rewards, dones, infos

    def step_env(self, key: jax.Array, state: State, actions: Actions):
        raise NotImplementedError

    def get_obs(self, state: State) -> Obs:
        raise NotImplementedError

    def get_avail_actions(self, state: State) -> dict[str, jax.Array]:
        """Boolean masks of legal actions; by default every discrete action is legal."""
        masks = {}
        for agent in self.agents:
            space = self.action_space(agent)
            n = getattr(space, "n", None)
            masks[agent] = jnp.ones((n,), dtype=bool) if n is not None else jnp.ones(space.shape, bool)
        return masks

    def observation_space(self, agent: str) -> Space:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> Space:
        return self.action_spaces[agent]

    @property
    def name(self) -> str:
        return type(self).__name__

    @property
    def agent_classes(self) -> dict[str, list[str]]:
        """Groups of agents that may share a policy, e.g. movement vs communication agents."""
        return {"agent": list(self.agents)}

    # --- extensions ------------------------------------------------------

    def get_global_state(self, state: State) -> jax.Array:
        """Centralised-critic input. Default: every agent's observation, concatenated."""
        obs = self.get_obs(state)
        return jnp.concatenate([obs[a].reshape(-1).astype(jnp.float32) for a in self.agents])

    def global_state_space(self) -> Space:
        size = sum(int(jnp.prod(jnp.array(self.observation_space(a).shape))) for a in self.agents)
        return Box(-jnp.inf, jnp.inf, (size,))

    def summarise_trajectory(self, states, actions: dict | None = None) -> str:
        """Key events of one episode as text (for LLM prompts), computed on the host.

        ``states`` is the episode's states stacked over time (leading axis
        ``T + 1``: the reset state, then the state after each step, before any
        auto-reset), ``actions`` maps agents to ``[T, ...]``. Environments
        override this with the events that matter to them.
        """
        return f"An episode of {int(np.asarray(states.step)[-1])} steps."

    @property
    def state_doc(self) -> str:
        """The ``State fields`` section of the environment module's docstring."""
        return docstring_section(sys.modules[type(self).__module__].__doc__ or "", "State fields")


def docstring_section(doc: str, title: str) -> str:
    """Text of a ``Title\\n-----`` section of a numpy-style docstring ('' when absent)."""
    doc = inspect.cleandoc(doc)
    pattern = rf"^{re.escape(title)}\n-+\n(.*?)(?=^\S[^\n]*\n-+\n|\Z)"
    match = re.search(pattern, doc, flags=re.M | re.S)
    return match.group(1).strip() if match else ""
