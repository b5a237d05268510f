"""Training and measuring teammates and the multi-head agent (the jitted side of SemDiv).

* :func:`train_teammates` trains ``K`` candidate teammates in one vmapped VDN
  program, each on the task reward plus its own generated reward (picked with
  ``lax.switch`` inside :class:`~jaxmarl_sem.wrappers.ShapedRewardWrapper`),
  whose weight decays from 1 to 0 over training; it returns their parameters
  at several checkpoints.
* :func:`train_agent_head` trains head ``k`` of the multi-head agent against a
  teammate, sampling its checkpoints (the env batch is split between them),
  starting from the agent of the previous iteration and pulling the shared
  feature extractor towards it with an L2 penalty (SemDiv Eq. 4).
* :func:`pair_metrics` plays agent (one head) + teammate: return, success and
  the share of episodes in which a predicate on the trajectory holds (R2).
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Callable, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from algos import vdn
from algos.evaluate import collect_episodes, episode, evaluate
from jaxmarl_sem.policy import FrozenPolicy
from jaxmarl_sem.wrappers import LogState, ShapedRewardWrapper, ShapedState


# Jitted with the env and policies static: the pipeline reuses the same policy objects (see
# :func:`policy_of`), so every evaluation after the first of its shape skips compilation.
_evaluate = jax.jit(evaluate, static_argnums=(0, 1, 3, 5))
collect_jitted = jax.jit(collect_episodes, static_argnums=(0, 1, 3, 5))


@functools.lru_cache(maxsize=None)
def policy_of(cfg: vdn.VDNConfig, env, agents: tuple | None = None) -> FrozenPolicy:
    """The greedy VDN policy, one object per (config, env, agents) so that jitted evaluations are reused."""
    return vdn.make_policy(cfg, env, agents=agents)


def _set_reward_index(state, indices):
    """Give candidate ``k`` (leading axis of the vmapped training state) reward function ``k``."""
    log: LogState = state.env_state
    shaped: ShapedState = log.env_state
    index = jnp.broadcast_to(jnp.asarray(indices, jnp.int32)[:, None], shaped.reward_index.shape)
    return state.replace(env_state=log.replace(env_state=shaped.replace(reward_index=index)))


def train_teammates(env, reward_fns: Sequence[Callable], cfg: vdn.VDNConfig, num_checkpoints: int, key):
    """``(checkpoints, metrics)``: ``checkpoints[c]`` is the params pytree of all K candidates
    (leading axis K) after ``(c + 1) / num_checkpoints`` of training; ``metrics`` per update ``[K, U]``."""
    per_env_steps = cfg.total_env_steps // cfg.num_envs
    shaped = ShapedRewardWrapper(env, tuple(reward_fns), decay_steps=per_env_steps)
    steps_per_update = cfg.num_envs * cfg.num_steps
    updates = max(num_checkpoints, -(-cfg.total_env_steps // steps_per_update))
    per_chunk = -(-updates // num_checkpoints)
    cfg = dataclasses.replace(cfg, total_env_steps=per_chunk * num_checkpoints * steps_per_update)
    trainer = vdn.make_trainer(cfg, shaped, updates_per_chunk=per_chunk)
    k = len(reward_fns)
    state = jax.jit(jax.vmap(trainer.init))(jax.random.split(key, k))
    state = _set_reward_index(state, np.arange(k))
    chunk = jax.jit(jax.vmap(trainer.chunk))
    checkpoints, history = [], []
    for _ in range(num_checkpoints):
        state, metrics = chunk(state)
        checkpoints.append(state.params)
        history.append(jax.device_get(metrics))
    metrics = {name: np.concatenate([h[name] for h in history], axis=1) for name in history[0]}
    return checkpoints, metrics


def checkpoint_mixture(policy: FrozenPolicy, num_envs: int, num_checkpoints: int) -> FrozenPolicy:
    """A partner whose env batch is split evenly between ``num_checkpoints`` stacked parameter sets."""
    if num_envs % num_checkpoints:
        raise ValueError(f"num_envs={num_envs} must be a multiple of the {num_checkpoints} teammate checkpoints")
    group = num_envs // num_checkpoints

    def split(x):
        return x.reshape((num_checkpoints, group) + x.shape[1:])

    def init_carry(n):
        return jax.vmap(lambda _: policy.init_carry(group))(jnp.arange(num_checkpoints))

    def act(params, carry, obs, done, key, state):
        keys = jax.random.split(key, num_checkpoints)
        carry, actions = jax.vmap(policy.act)(params, carry, *jax.tree.map(split, (obs, done)), keys,
                                              jax.tree.map(split, state))
        return carry, jax.tree.map(lambda x: x.reshape((num_envs,) + x.shape[2:]), actions)

    return FrozenPolicy(policy.agents, act, init_carry, name=f"{policy.name} x{num_checkpoints} checkpoints")


def stack(trees):
    return jax.tree.map(lambda *xs: jnp.stack(xs), *trees)


@functools.lru_cache(maxsize=None)
def _mixture(teammate_cfg: vdn.VDNConfig, env, teammate_agents: tuple, num_envs: int, num_checkpoints: int):
    return checkpoint_mixture(policy_of(teammate_cfg, env, teammate_agents), num_envs, num_checkpoints)


def teammate_partner(env, teammate_cfg: vdn.VDNConfig, teammate_agents, checkpoints, num_envs: int):
    """``(partner, params)``: the teammate's policy for ``teammate_agents`` over its checkpoints."""
    partner = _mixture(teammate_cfg, env, tuple(teammate_agents), num_envs, len(checkpoints))
    return partner, stack(checkpoints)


def train_agent_head(env, agent_cfg: vdn.VDNConfig, head: int, partner, partner_params, key,
                     init_params=None, extractor_l2: float = 0.0):
    """Train head ``head`` of the agent against ``partner``; returns ``(params, metrics)``."""
    cfg = dataclasses.replace(agent_cfg, head=head)
    steps_per_update = cfg.num_envs * cfg.num_steps
    updates = max(1, -(-cfg.total_env_steps // steps_per_update))
    trainer = vdn.make_trainer(cfg, env, updates_per_chunk=updates, partner=partner, partner_params=partner_params,
                               init_params=init_params, anchor_params=init_params if extractor_l2 > 0 else None,
                               extractor_l2=extractor_l2)
    state = jax.jit(trainer.init)(key)
    state, metrics = jax.jit(trainer.chunk)(state)
    return state.params, jax.device_get(metrics)


def pair_metrics(env, agent_policy, agent_params, partner, partner_params, episodes: int, key,
                 predicate: Callable | None = None) -> dict:
    """Return and success of agent + partner; with ``predicate`` also R2, its share of episodes."""
    if predicate is None:
        result = _evaluate(env, agent_policy, agent_params, episodes, key, partner, partner_params)
        return {k: float(v) for k, v in result.items()}
    states, actions, length, success = collect_jitted(env, agent_policy, agent_params, episodes, key, partner,
                                                partner_params)
    held = [predicate(episode(states, actions, length, i)[0]) for i in range(episodes)]
    return {"success": float(np.mean(np.asarray(success))), "r2": float(np.mean(held)),
            "episode_length": float(np.mean(np.asarray(length)))}


def generated_reward_spread(env, reward_fn, policy, checkpoints, episodes: int, key) -> float:
    """Std over episodes and checkpoints of the episode sum of ``reward_fn`` (0: constant during training)."""
    sums = []
    for i, params in enumerate(checkpoints):
        states, actions, length, _ = collect_jitted(env, policy, params, episodes, jax.random.fold_in(key, i))
        t = states.step.shape[0] - 1
        s, n = jax.tree.map(lambda x: x[:-1], states), jax.tree.map(lambda x: x[1:], states)
        r = jax.vmap(jax.vmap(reward_fn))(s, actions, n).mean(-1)  # [T, N]
        live = jnp.arange(t)[:, None] < length[None, :]
        sums.append(np.asarray((r * live).sum(0)))
    return float(np.std(np.concatenate(sums)))
