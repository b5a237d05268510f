"""Environment wrappers.

* :class:`LogWrapper` tracks episode returns, lengths and success inside the
  jitted step, so training loops can log them without host round-trips.
* :class:`ShapedRewardWrapper` adds decaying extra rewards (LLM-written ones)
  to the task reward, several of them selectable inside one vmapped program.
* :class:`JaxMARLAdapter` lets our algorithms drive JaxMARL environments
  (SMAX, Overcooked, MPE, ...) when the optional ``jaxmarl`` package is
  installed: it converts spaces, flattens image observations and fills in the
  ``success`` info and global state our algorithms expect.
"""

from __future__ import annotations

from functools import partial
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from jaxmarl_sem import spaces
from jaxmarl_sem.environment import MultiAgentEnv, State, select_tree


class Wrapper:
    """Forwards every attribute it does not define to the wrapped environment."""

    def __init__(self, env):
        self._env = env

    def __getattr__(self, name: str):
        return getattr(self._env, name)

    @property
    def unwrapped(self):
        env = self._env
        while isinstance(env, Wrapper):
            env = env._env
        return env


@struct.dataclass
class LogState:
    env_state: Any
    episode_returns: jax.Array  # [num_agents], running return of the current episode
    episode_length: jax.Array  # int32
    returned_episode_returns: jax.Array  # [num_agents], return of the last finished episode
    returned_episode_length: jax.Array
    returned_episode_success: jax.Array  # bool, success of the last finished episode


class LogWrapper(Wrapper):
    """Adds episode statistics to ``infos``.

    ``infos["returned_episode"]`` is true on the step that ends an episode;
    ``returned_episode_returns`` / ``_length`` / ``_success`` hold the statistics
    of the most recently finished episode, so averaging them over the steps where
    ``returned_episode`` is true gives per-episode means.
    """

    @partial(jax.jit, static_argnums=(0,))
    def reset(self, key):
        obs, env_state = self._env.reset(key)
        n = self._env.num_agents
        zeros = jnp.zeros((n,), jnp.float32)
        return obs, LogState(env_state, zeros, jnp.int32(0), zeros, jnp.int32(0), jnp.asarray(False))

    @partial(jax.jit, static_argnums=(0,))
    def step(self, key, state: LogState, actions, reset_state=None):
        obs, env_state, rewards, dones, infos = self._env.step(key, state.env_state, actions, reset_state)
        done = dones["__all__"]
        reward_vec = jnp.stack([rewards[a] for a in self._env.agents]).astype(jnp.float32)
        returns = state.episode_returns + reward_vec
        length = state.episode_length + 1
        success = jnp.asarray(infos.get("success", False), bool)
        new_state = LogState(
            env_state=env_state,
            episode_returns=returns * (1 - done),
            episode_length=length * (1 - done),
            returned_episode_returns=jnp.where(done, returns, state.returned_episode_returns),
            returned_episode_length=jnp.where(done, length, state.returned_episode_length),
            returned_episode_success=jnp.where(done, success, state.returned_episode_success),
        )
        infos = dict(infos)
        infos.update(
            returned_episode=done,
            returned_episode_returns=new_state.returned_episode_returns,
            returned_episode_length=new_state.returned_episode_length,
            returned_episode_success=new_state.returned_episode_success,
        )
        return obs, new_state, rewards, dones, infos

    def get_obs(self, state):
        return self._env.get_obs(state.env_state if isinstance(state, LogState) else state)

    def get_global_state(self, state):
        return self._env.get_global_state(state.env_state if isinstance(state, LogState) else state)

    def get_avail_actions(self, state):
        return self._env.get_avail_actions(state.env_state if isinstance(state, LogState) else state)


def base_state(state):
    """The environment's own state inside any stack of this module's wrapper states."""
    while isinstance(state, (LogState, ShapedState)):
        state = state.env_state
    return state


def _convert_space(space) -> spaces.Space:
    """A JaxMARL / gymnax space as one of ours (image observations become flat boxes)."""
    kind = type(space).__name__
    if kind == "Discrete":
        return spaces.Discrete(int(space.n))
    if kind == "MultiDiscrete":
        return spaces.MultiDiscrete(np.asarray(space.num_categories))
    if kind == "Box":
        shape = (int(np.prod(space.shape)),)
        low = np.broadcast_to(np.asarray(space.low, np.float32), space.shape).reshape(shape)
        high = np.broadcast_to(np.asarray(space.high, np.float32), space.shape).reshape(shape)
        return spaces.Box(low, high, shape)
    raise TypeError(f"cannot convert JaxMARL space {space!r}; supported: Discrete, MultiDiscrete, Box")


@struct.dataclass
class AdapterState(State):
    inner: Any
    team_return: jax.Array  # summed reward of all agents so far this episode


class JaxMARLAdapter(MultiAgentEnv):
    """Runs a JaxMARL environment through this package's API.

    Observations are flattened to float vectors (extra keys such as SMAX's
    ``world_state`` are dropped; it serves as the global state instead).
    ``infos["success"]`` is ``success_fn(state, rewards)`` on the final step;
    by default "the team's summed episode reward is positive" (Overcooked: a
    soup was delivered).
    """

    def __init__(self, env, success_fn=None):
        super().__init__(env.num_agents)
        self.inner = env
        self.agents = list(env.agents)
        self.success_fn = success_fn or (lambda state, rewards: state.team_return > 0)
        self.observation_spaces = {a: _convert_space(env.observation_space(a)) for a in self.agents}
        self.action_spaces = {a: _convert_space(env.action_space(a)) for a in self.agents}

    @property
    def name(self) -> str:
        return f"jaxmarl/{self.inner.name}"

    def _flat(self, obs):
        return {a: obs[a].reshape(-1).astype(jnp.float32) for a in self.agents}

    @partial(jax.jit, static_argnums=(0,))
    def reset(self, key):
        obs, inner = self.inner.reset(key)
        return self._flat(obs), AdapterState(step=jnp.int32(0), inner=inner, team_return=jnp.float32(0))

    def step_env(self, key, state, actions):
        obs, inner, rewards, dones, infos = self.inner.step_env(key, state.inner, actions)
        rewards = {a: jnp.asarray(rewards[a], jnp.float32) for a in self.agents}
        new_state = AdapterState(
            step=state.step + 1, inner=inner, team_return=state.team_return + sum(rewards.values())
        )
        infos = {k: v for k, v in infos.items() if isinstance(v, jax.Array) and v.ndim == 0}
        infos["success"] = jnp.logical_and(dones["__all__"], self.success_fn(new_state, rewards))
        dones = {k: dones[k] for k in self.agents + ["__all__"]}
        return self._flat(obs), new_state, rewards, dones, infos

    def get_obs(self, state):
        return self._flat(self.inner.get_obs(state.inner))

    def get_avail_actions(self, state):
        try:
            return self.inner.get_avail_actions(state.inner)
        except NotImplementedError:  # e.g. JaxMARL's MPE: every action is always legal
            return super().get_avail_actions(state)

    def get_global_state(self, state):
        if hasattr(self.inner, "get_world_state"):
            return self.inner.get_world_state(state.inner).reshape(-1).astype(jnp.float32)
        return super().get_global_state(state)


def _smax_won(state, rewards):
    # SMAX pays each ally >= 1 on the step its team wins (as JaxMARL's SMAXLogWrapper counts wins).
    return jnp.mean(jnp.stack(list(rewards.values()))) >= 1.0


def make_jaxmarl(env_id: str, **kwargs):
    """``make("jaxmarl/<env_id>")``: a JaxMARL environment behind :class:`JaxMARLAdapter`."""
    try:
        import jaxmarl
    except ImportError as err:
        raise ImportError(
            "JaxMARL environments need the optional 'jaxmarl' package: pip install 'jaxmarl-sem[jaxmarl]'"
        ) from err
    if env_id not in jaxmarl.registered_envs:
        raise ValueError(f"unknown JaxMARL environment {env_id!r}; JaxMARL has: {', '.join(jaxmarl.registered_envs)}")
    success_fn = _smax_won if "SMAX" in env_id else None
    return JaxMARLAdapter(jaxmarl.make(env_id, **kwargs), success_fn=success_fn)


@struct.dataclass
class ShapedState:
    env_state: Any
    reward_index: jax.Array  # int32: which of the extra reward functions this env uses
    shaping_steps: jax.Array  # int32: steps taken since the start of training (survives resets)


class ShapedRewardWrapper(Wrapper):
    """Adds ``weight * reward_fns[i](state, action, next_state)`` to the task reward.

    SemDiv trains a teammate on the task reward plus an LLM-generated reward
    whose weight decays linearly from ``initial_weight`` to 0 over
    ``decay_steps`` environment steps of each env (all envs step together, so
    this is the training progress). ``reward_fns`` is a tuple of jittable
    ``fn(state, action_dict, next_state) -> [num_agents]`` (``next_state`` before
    any auto-reset); ``reward_index`` in the state picks one with ``lax.switch``,
    so several candidate rewards train in one vmapped program (set it with
    :meth:`with_reward_index`). ``infos`` gain ``task_reward`` and
    ``shaping_reward`` (means over agents, unweighted) and ``shaping_weight``.
    """

    def __init__(self, env, reward_fns, decay_steps: int, initial_weight: float = 1.0):
        super().__init__(env)
        if not reward_fns:
            raise ValueError("ShapedRewardWrapper needs at least one reward function")
        self.reward_fns = tuple(reward_fns)
        self.decay_steps = max(int(decay_steps), 1)
        self.initial_weight = float(initial_weight)

    def _inner(self, state):
        return state.env_state if isinstance(state, ShapedState) else state

    @partial(jax.jit, static_argnums=(0,))
    def reset(self, key):
        obs, env_state = self._env.reset(key)
        return obs, ShapedState(env_state, jnp.int32(0), jnp.int32(0))

    @staticmethod
    def with_reward_index(state: ShapedState, index) -> ShapedState:
        return state.replace(reward_index=jnp.asarray(index, jnp.int32))

    def weight(self, shaping_steps):
        return self.initial_weight * jnp.clip(1.0 - shaping_steps / self.decay_steps, 0.0, 1.0)

    @partial(jax.jit, static_argnums=(0,))
    def step(self, key, state: ShapedState, actions, reset_state=None):
        key, key_reset = jax.random.split(key)
        obs, next_state, rewards, dones, infos = self._env.step_env(key, state.env_state, actions)
        extra = jax.lax.switch(
            state.reward_index, [lambda s, a, n, f=f: jnp.asarray(f(s, a, n), jnp.float32) for f in self.reward_fns],
            state.env_state, actions, next_state,
        )
        weight = self.weight(state.shaping_steps)
        task = jnp.stack([rewards[a] for a in self._env.agents])
        shaped = {a: rewards[a] + weight * extra[i] for i, a in enumerate(self._env.agents)}
        infos = dict(infos, task_reward=task.mean(), shaping_reward=extra.mean(), shaping_weight=weight)
        if reset_state is None:
            obs_re, state_re = self._env.reset(key_reset)
        else:
            state_re, obs_re = reset_state, self._env.get_obs(reset_state)
        done = dones["__all__"]
        env_state = select_tree(done, state_re, next_state)
        if getattr(self._env, "obs_from_state", False):
            obs = self._env.get_obs(env_state)
        else:
            obs = select_tree(done, obs_re, obs)
        new_state = ShapedState(env_state, state.reward_index, state.shaping_steps + 1)
        return obs, new_state, shaped, dones, infos

    def step_env(self, key, state, actions):
        raise NotImplementedError("ShapedRewardWrapper handles resets itself; call step")

    def get_obs(self, state):
        return self._env.get_obs(self._inner(state))

    def get_global_state(self, state):
        return self._env.get_global_state(self._inner(state))

    def get_avail_actions(self, state):
        return self._env.get_avail_actions(self._inner(state))
