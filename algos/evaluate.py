"""Evaluate a trained run: ``python -m algos.evaluate RUN_DIR [--episodes 100] [--deterministic]``.

Every algorithm module provides ``SCHEMA`` (its config dataclass),
``make_trainer``, ``make_policy(cfg, env, ...) -> FrozenPolicy`` and
``policy_params(train_state)``. This loads the run's config and its latest checkpoint, then plays ``--episodes``
episodes per seed (all in parallel, vmapped) with the learned policy and
reports the mean episode return (mean over controlled agents) and the success
rate. :func:`evaluate` is the library entry point.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import yaml

import jaxmarl_sem
from jaxmarl_sem.run import load_run


def evaluate(env, policy, params, num_episodes: int, key, partner=None, partner_params=None, max_steps: int = 10_000):
    """Mean return, success rate and length of the first episode of ``num_episodes`` parallel envs."""
    agents = [a for a in env.agents if a in policy.agents]
    key, k_reset = jax.random.split(key)
    obs, state = jax.vmap(env.reset)(jax.random.split(k_reset, num_episodes))
    zeros = jnp.zeros((num_episodes,))
    carry0 = (
        key, obs, state, policy.init_carry(num_episodes),
        partner.init_carry(num_episodes) if partner else (),
        jnp.ones((num_episodes,), bool), jnp.zeros((num_episodes,), bool), zeros, zeros, zeros, jnp.int32(0),
    )

    def cond(carry):
        finished, t = carry[6], carry[10]
        return (~finished.all()) & (t < max_steps)

    def body(carry):
        key, obs, state, p_carry, q_carry, start, finished, ret, success, length, t = carry
        key, k_act, k_partner, k_step = jax.random.split(key, 4)
        p_carry, actions = policy.act(params, p_carry, obs, start, k_act, state)
        if partner is not None:
            q_carry, extra = partner.act(partner_params, q_carry, obs, start, k_partner, state)
            actions = {**actions, **extra}
        obs, state, rewards, dones, infos = jax.vmap(env.step)(jax.random.split(k_step, num_episodes), state, actions)
        live = ~finished
        ret = ret + live * jnp.mean(jnp.stack([rewards[a] for a in agents]), axis=0)
        length = length + live
        done = dones["__all__"]
        success = jnp.where(live & done, infos["success"].astype(jnp.float32), success)
        return key, obs, state, p_carry, q_carry, done, finished | done, ret, success, length, t + 1

    out = jax.lax.while_loop(cond, body, carry0)
    ret, success, length = out[7], out[8], out[9]
    return {"return": ret.mean(), "success": success.mean(), "episode_length": length.mean()}


def episode_limit(env) -> int:
    for name in ("time_limit", "episode_length", "max_steps"):
        if hasattr(env, name):
            return int(getattr(env, name))
    raise ValueError(f"{env.name} exposes no time_limit/episode_length; pass max_steps")


def collect_episodes(env, policy, params, num_episodes: int, key, partner=None, partner_params=None,
                     max_steps: int | None = None):
    """Play one episode in each of ``num_episodes`` envs and keep every state (no auto-reset).

    Returns ``(states, actions, length, success)``: states stacked ``[T + 1, N]``
    (a finished episode's last state is repeated), actions ``[T, N]`` per agent,
    the episode lengths ``[N]`` and successes ``[N]``, with ``T = max_steps``.
    :func:`episode` cuts one episode out for ``env.summarise_trajectory``.
    """
    max_steps = max_steps or episode_limit(env)
    key, k_reset = jax.random.split(key)
    obs, state = jax.vmap(env.reset)(jax.random.split(k_reset, num_episodes))
    carry0 = (obs, state, policy.init_carry(num_episodes), partner.init_carry(num_episodes) if partner else (),
              jnp.ones((num_episodes,), bool), jnp.zeros((num_episodes,), bool), jnp.zeros((num_episodes,), bool),
              jnp.zeros((num_episodes,), jnp.int32))

    def step(carry, key):
        obs, state, p_carry, q_carry, start, finished, success, length = carry
        k_act, k_partner, k_step = jax.random.split(key, 3)
        p_carry, actions = policy.act(params, p_carry, obs, start, k_act, state)
        if partner is not None:
            q_carry, extra = partner.act(partner_params, q_carry, obs, start, k_partner, state)
            actions = {**actions, **extra}
        new_obs, new_state, _, dones, infos = jax.vmap(env.step_env)(
            jax.random.split(k_step, num_episodes), state, actions
        )
        live = ~finished
        state = jax.tree.map(lambda n, o: jnp.where(live.reshape((-1,) + (1,) * (n.ndim - 1)), n, o), new_state, state)
        obs = jax.tree.map(lambda n, o: jnp.where(live.reshape((-1,) + (1,) * (n.ndim - 1)), n, o), new_obs, obs)
        done = dones["__all__"] & live
        success = success | (done & infos["success"])
        carry = (obs, state, p_carry, q_carry, jnp.zeros_like(start), finished | done, success, length + live)
        return carry, (state, actions)

    final, (states, actions) = jax.lax.scan(step, carry0, jax.random.split(key, max_steps))
    states = jax.tree.map(lambda s0, s: jnp.concatenate([s0[None], s]), state, states)
    return states, actions, final[7], final[6]


def episode(states, actions, length, i: int):
    """Episode ``i`` of :func:`collect_episodes` as numpy arrays: states ``[L + 1]``, actions ``[L]``."""
    n = int(length[i])
    cut_states = jax.tree.map(lambda x: np.asarray(x[: n + 1, i]), states)
    cut_actions = jax.tree.map(lambda x: np.asarray(x[:n, i]), actions)
    return cut_states, cut_actions


def main(argv=None):
    parser = argparse.ArgumentParser(description="Evaluate the latest checkpoint of a training run.")
    parser.add_argument("run_dir")
    parser.add_argument("--episodes", type=int, default=100, help="episodes per seed")
    parser.add_argument("--deterministic", action="store_true", help="greedy actions instead of sampling")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    module, cfg, env, state = load_run(args.run_dir)
    agents, partner, partner_params = None, None, None
    if hasattr(module, "evaluation_opponent"):  # e.g. league runs are evaluated against the scripted bot
        agents, partner, partner_params = module.evaluation_opponent(cfg.algo, env)
    policy = module.make_policy(cfg.algo, env, agents=agents, **({"deterministic": True} if args.deterministic else {}))
    results = []
    for s in range(cfg.num_seeds):
        params = module.policy_params(jax.tree.map(lambda x: x[s], state))
        r = evaluate(env, policy, params, args.episodes, jax.random.PRNGKey(args.seed + s), partner, partner_params)
        results.append({k: float(v) for k, v in r.items()})
        print(json.dumps({"seed": s, **results[-1]}))
    mean = {k: float(np.mean([r[k] for r in results])) for k in results[0]}
    print(json.dumps({"mean_over_seeds": mean, "episodes_per_seed": args.episodes}))
    return mean


if __name__ == "__main__":
    main()
