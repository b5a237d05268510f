"""On-device self-play league and dense-reward curriculum (TRAPS section 2.5), for MAPPO on two-team envs.

The learner plays the first team (blue); the second team (yellow) is played by
a :class:`~jaxmarl_sem.policy.FrozenPolicy` that splits the environment batch
into groups: the first ``bot_fraction`` of the envs face the scripted bot, the
rest are divided evenly among the ``pool_size`` slots of a pool of past
learner snapshots, stored as stacked actor parameters and applied with
``vmap``. Observations are in each team's own frame, so the learner's actor
plays yellow unchanged.

After every update (inside the jitted training step, through MAPPO's
``update_hook``):

* win rates against the pool and against the bot are measured on the episodes
  that finished in each group (a win = the learner scored) and smoothed with
  an exponential moving average;
* when the smoothed win rate against the pool reaches ``join_win_rate`` (with
  at least ``min_episodes`` pool episodes seen), the current actor joins the
  pool, replacing the oldest snapshot, and the pool win rate restarts at 0.5;
* curriculum: dense reward terms are on until the smoothed win rate against
  the bot first reaches ``curriculum_win_rate``; then they are switched off for
  good (the env's ``dense_reward_scale`` becomes 0) and the event is logged as
  ``curriculum/dense_rewards`` dropping from 1 to 0.

The pool starts as ``pool_size`` copies of the initial actor.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable

import jax
import jax.numpy as jnp
from flax import struct

from jaxmarl_sem.policy import FrozenPolicy
from jaxmarl_sem.wrappers import LogState


@dataclasses.dataclass(frozen=True)
class LeagueConfig:
    enabled: bool = False
    pool_size: int = 4
    bot_fraction: float = 0.25
    join_win_rate: float = 0.6
    min_episodes: int = 16
    curriculum: bool = True
    curriculum_win_rate: float = 0.5
    ema: float = 0.9


class LeagueState(struct.PyTreeNode):
    pool: Any  # actor params, every leaf with a leading [pool_size] axis
    next_slot: jax.Array  # int32: the slot the next snapshot overwrites
    snapshots: jax.Array  # int32: snapshots added so far
    pool_episodes: jax.Array  # float32: pool episodes seen since the last snapshot
    win_pool: jax.Array  # float32 EMA
    win_bot: jax.Array  # float32 EMA
    dense_on: jax.Array  # bool


def teams(env) -> tuple[list[str], list[str]]:
    classes = env.agent_classes
    if set(classes) != {"blue", "yellow"}:
        raise ValueError(f"the league needs a two-team env with 'blue' and 'yellow' agents, got {list(classes)}")
    return list(classes["blue"]), list(classes["yellow"])


def make_league(cfg: LeagueConfig, env, num_envs: int, opponent_policy: FrozenPolicy, bot_actions: Callable):
    """``(partner, partner_init, update_hook)`` for :func:`algos.mappo.make_trainer`.

    ``opponent_policy`` is the learner's actor acting for the yellow agents
    (params = actor params); ``bot_actions(env_state) -> {yellow agent: action}``
    is the scripted bot for one (unbatched) env state.
    """
    _, yellow = teams(env)
    num_bot = int(round(cfg.bot_fraction * num_envs))
    num_pool_envs = num_envs - num_bot
    if cfg.pool_size < 1 or num_pool_envs % cfg.pool_size:
        raise ValueError(
            f"algo.num_envs={num_envs} minus the {num_bot} bot envs must split evenly over "
            f"algo.league.pool_size={cfg.pool_size} pool slots"
        )
    group = num_pool_envs // cfg.pool_size

    def act(params: LeagueState, carry, obs, done, key, state):
        k_pool, _ = jax.random.split(key)
        bot_states = jax.tree.map(lambda x: x[:num_bot], state)
        bot = jax.vmap(bot_actions)(bot_states)
        if num_pool_envs == 0:  # bot_fraction = 1: every env faces the scripted bot
            return carry, bot

        def split(x):  # [E, ...] -> [pool_size, group, ...] over the pool envs
            return x[num_bot:].reshape((cfg.pool_size, group) + x.shape[1:])

        pool_obs, pool_done, pool_state = jax.tree.map(split, (obs, done, state))
        keys = jax.random.split(k_pool, cfg.pool_size)
        _, pool = jax.vmap(lambda p, o, d, k, s: opponent_policy.act(p, opponent_policy.init_carry(group), o, d, k, s))(
            params.pool, pool_obs, pool_done, keys, pool_state
        )
        return carry, {
            a: jnp.concatenate([bot[a], pool[a].reshape((num_pool_envs,) + pool[a].shape[2:])]) for a in yellow
        }

    def init(actor_params) -> LeagueState:
        return LeagueState(
            pool=jax.tree.map(lambda x: jnp.broadcast_to(x, (cfg.pool_size,) + x.shape), actor_params),
            next_slot=jnp.int32(0),
            snapshots=jnp.int32(0),
            pool_episodes=jnp.float32(0),
            win_pool=jnp.float32(0.5),
            win_bot=jnp.float32(0.0),
            dense_on=jnp.asarray(True),
        )

    in_bot = jnp.arange(num_envs) < num_bot

    def update_hook(runner, info, metrics):
        league: LeagueState = runner.partner_params
        finished = info["returned_episode"]  # [T, E]
        won = finished & info["goal_blue"].astype(bool)
        bot_n = (finished & in_bot).sum()
        pool_n = (finished & ~in_bot).sum()
        bot_rate = (won & in_bot).sum() / jnp.maximum(bot_n, 1)
        pool_rate = (won & ~in_bot).sum() / jnp.maximum(pool_n, 1)
        win_bot = jnp.where(bot_n > 0, cfg.ema * league.win_bot + (1 - cfg.ema) * bot_rate, league.win_bot)
        win_pool = jnp.where(pool_n > 0, cfg.ema * league.win_pool + (1 - cfg.ema) * pool_rate, league.win_pool)
        pool_episodes = league.pool_episodes + pool_n
        join = (win_pool >= cfg.join_win_rate) & (pool_episodes >= cfg.min_episodes)
        actor = runner.params["actor"]
        pool = jax.tree.map(
            lambda p, a: jnp.where(join, p.at[league.next_slot].set(a), p), league.pool, actor
        )
        dense_on = league.dense_on & ~(cfg.curriculum & (win_bot >= cfg.curriculum_win_rate))
        league = LeagueState(
            pool=pool,
            next_slot=jnp.where(join, (league.next_slot + 1) % cfg.pool_size, league.next_slot),
            snapshots=league.snapshots + join,
            pool_episodes=jnp.where(join, 0.0, pool_episodes),
            win_pool=jnp.where(join, 0.5, win_pool),
            win_bot=win_bot,
            dense_on=dense_on,
        )
        scale = jnp.where(dense_on, 1.0, 0.0).astype(jnp.float32)
        env_state = runner.env_state
        inner = env_state.env_state if isinstance(env_state, LogState) else env_state
        inner = inner.replace(dense_reward_scale=jnp.full_like(inner.dense_reward_scale, scale))
        env_state = env_state.replace(env_state=inner) if isinstance(env_state, LogState) else inner
        metrics = dict(
            metrics,
            **{
                "league/win_rate_bot": bot_rate,
                "league/win_rate_pool": pool_rate,
                "league/win_rate_bot_ema": win_bot,
                "league/win_rate_pool_ema": win_pool,
                "league/snapshots": league.snapshots.astype(jnp.float32),
                "curriculum/dense_rewards": scale,
            },
        )
        return runner.replace(partner_params=league, env_state=env_state), metrics

    partner = FrozenPolicy(tuple(yellow), act, name="league")
    return partner, init, update_hook
