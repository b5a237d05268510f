"""MAPPO (and IPPO): PPO with a parameter-shared actor, fully on device.

    python -m algos.mappo env=predator_prey
    python -m algos.ippo env=lbf algo.recurrent=true

One update = a rollout of ``num_steps`` steps in ``num_envs`` vmapped
environments, generalised advantage estimation, then ``update_epochs`` epochs
of ``num_minibatches`` minibatches of the clipped PPO loss (value clipping,
entropy bonus, gradient clipping). The whole run is ``lax.scan`` over updates
inside the jitted chunks that ``jaxmarl_sem.run.train`` calls, vmapped over
seeds and sharded over devices.

* ``critic="global"`` (MAPPO): the critic sees ``env.get_global_state`` plus the
  agent's one-hot index; ``critic="local"`` (IPPO): the critic sees the agent's
  own observation.
* ``recurrent=true`` puts a GRU after the MLP in actor and critic; episode
  starts reset it.
* Discrete action spaces use a masked categorical policy, continuous ones a
  diagonal Gaussian (the environment clips to its bounds).
* ``lr_schedule``: ``constant``, ``linear`` (annealed to 0) or ``adaptive_kl``
  (as rsl_rl / TRAPS: divide the learning rate by 1.5 when the policy KL exceeds
  twice ``desired_kl``, multiply by 1.5 when it falls below half of it).
* ``controlled_agents`` restricts training to a subset of the env's agents;
  the others act through a :class:`jaxmarl_sem.policy.FrozenPolicy` given to
  :func:`make_trainer` with its parameters.
"""

from __future__ import annotations

import dataclasses
from functools import partial
from pathlib import Path
from typing import Any, Optional, Tuple

import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import struct

import jaxmarl_sem
from jaxmarl_sem import distributed
from algos.league import LeagueConfig, make_league, teams
from jaxmarl_sem.networks import Actor, Critic, initial_hidden
from jaxmarl_sem.policy import FrozenPolicy
from jaxmarl_sem.run import Trainer
from jaxmarl_sem.wrappers import LogWrapper, base_state

CONFIG_DIR = Path(__file__).parent / "conf"


@dataclasses.dataclass(frozen=True)
class PPOConfig:
    critic: str = "global"  # "global" (MAPPO) or "local" (IPPO)
    num_envs: int = 64
    num_steps: int = 128
    total_env_steps: int = 1_000_000
    update_epochs: int = 4
    num_minibatches: int = 4
    lr: float = 2.5e-4
    lr_schedule: str = "linear"  # constant | linear | adaptive_kl
    desired_kl: float = 0.01
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_eps: float = 0.2
    value_clip_eps: float = 0.2  # <= 0 disables value clipping
    ent_coef: float = 0.01
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    normalize_advantages: bool = True
    actor_hidden: Tuple[int, ...] = (64, 64)
    critic_hidden: Tuple[int, ...] = (64, 64)
    activation: str = "tanh"
    recurrent: bool = False
    network: str = "mlp"  # "entity": Global Entity Encoder in front of the actor (env.entity_view)
    controlled_agents: Optional[Tuple[str, ...]] = None  # default: all agents
    league: LeagueConfig = LeagueConfig()  # self-play league + dense-reward curriculum (two-team envs)

    def __post_init__(self):
        choices = {
            "critic": ("global", "local"),
            "lr_schedule": ("constant", "linear", "adaptive_kl"),
            "network": ("mlp", "entity"),
        }
        for field, valid in choices.items():
            if getattr(self, field) not in valid:
                raise ValueError(f"algo.{field}={getattr(self, field)!r}; choose one of {', '.join(valid)}")
        if self.num_envs % self.num_minibatches:
            raise ValueError(
                f"algo.num_envs={self.num_envs} must be a multiple of algo.num_minibatches={self.num_minibatches}"
            )


class Transition(struct.PyTreeNode):
    obs: jax.Array  # [E, A, obs]
    critic_in: jax.Array  # [E, A, c]
    avail: Any  # [E, A, n] or None
    episode_start: jax.Array  # [E] true where obs is the first of an episode
    action: jax.Array  # [E, A, ...]
    log_prob: jax.Array  # [E, A]
    value: jax.Array  # [E, A]
    reward: jax.Array  # [E, A]
    done: jax.Array  # [E]
    info: dict


class RunnerState(struct.PyTreeNode):
    params: dict
    opt_state: Any
    lr: jax.Array
    env_state: Any  # batched over E
    obs: dict  # agent -> [E, ...]
    episode_start: jax.Array  # [E]
    actor_h: jax.Array  # [E * A, H] (env-major)
    critic_h: jax.Array
    partner_params: Any
    partner_carry: Any
    key: jax.Array
    update: jax.Array


def make_trainer(
    cfg: PPOConfig,
    env,
    updates_per_chunk: int,
    partner: FrozenPolicy | None = None,
    partner_params: Any = None,
    update_hook=None,
    partner_init=None,
) -> Trainer:
    """Build the training program.

    ``partner`` acts for the agents outside ``cfg.controlled_agents`` with
    ``partner_params``, or with ``partner_init(initial_actor_params)`` when
    given. ``update_hook(runner, traj_info, metrics) -> (runner, metrics)`` runs
    inside the jitted update, after learning (the league grows its pool there).
    """
    env = LogWrapper(env)
    agents = tuple(cfg.controlled_agents or env.agents)
    unknown = sorted(set(agents) - set(env.agents))
    if unknown:
        raise ValueError(f"algo.controlled_agents has {unknown}, not agents of {env.name}: {env.agents}")
    others = tuple(a for a in env.agents if a not in agents)
    if others and (partner is None or set(partner.agents) != set(others)):
        raise ValueError(f"agents {list(others)} are not controlled: give a FrozenPolicy acting for exactly them")
    num_agents, num_envs = len(agents), cfg.num_envs
    obs_space, act_space = env.observation_space(agents[0]), env.action_space(agents[0])
    for a in agents:
        if env.observation_space(a).shape != obs_space.shape or type(env.action_space(a)) is not type(act_space):
            raise ValueError(f"parameter sharing needs identical spaces; {a} differs from {agents[0]}")
    discrete = hasattr(act_space, "n")
    action_dim = act_space.n if discrete else int(np.prod(act_space.shape))
    agent_index = jnp.asarray([env.agents.index(a) for a in agents])

    entity_view = getattr(env, "entity_view", None) if cfg.network == "entity" else None
    if cfg.network == "entity" and entity_view is None:
        raise ValueError(f"algo.network=entity needs an env with entity_view(); {env.name} has none")
    actor = Actor(action_dim, discrete, cfg.actor_hidden, cfg.activation, cfg.recurrent, entity_view)
    critic = Critic(cfg.critic_hidden, cfg.activation, cfg.recurrent)
    steps_per_update = num_envs * cfg.num_steps
    num_updates = max(1, -(-cfg.total_env_steps // steps_per_update))
    num_updates = -(-num_updates // updates_per_chunk) * updates_per_chunk
    shards = distributed.num_shards()

    def lr_at(update, lr):
        if cfg.lr_schedule == "linear":
            return cfg.lr * (1.0 - update / num_updates)
        return lr

    optimiser = optax.chain(
        optax.clip_by_global_norm(cfg.max_grad_norm),
        optax.inject_hyperparams(optax.adam)(learning_rate=cfg.lr, eps=1e-5),
    )

    # --- per-step helpers ------------------------------------------------

    def stack_obs(obs):  # agent dict of [E, ...] -> [E, A, ...]
        return jnp.stack([obs[a] for a in agents], axis=1)

    def critic_input(obs_stacked, env_state):
        if cfg.critic == "local":
            return obs_stacked
        world = jax.vmap(env.get_global_state)(env_state)  # [E, G]
        ids = jnp.broadcast_to(jnp.eye(num_agents), (num_envs, num_agents, num_agents))
        return jnp.concatenate([jnp.broadcast_to(world[:, None], (num_envs, num_agents, world.shape[-1])), ids], -1)

    def avail_actions(env_state):
        if not discrete:
            return None
        avail = jax.vmap(env.get_avail_actions)(env_state)
        return jnp.stack([avail[a] for a in agents], axis=1)

    def flat(x):  # [E, A, ...] -> [1, E*A, ...] (time-major, env-major)
        return x.reshape((1, -1) + x.shape[2:])

    def agent_starts(episode_start):  # [E] -> [1, E*A]
        return jnp.repeat(episode_start, num_agents)[None]

    # --- init ------------------------------------------------------------

    def init(key):
        key, k_actor, k_critic, k_env = jax.random.split(key, 4)
        obs, env_state = jax.vmap(env.reset)(jax.random.split(k_env, num_envs))
        obs_s = stack_obs(obs)
        c_in = critic_input(obs_s, env_state)
        starts = jnp.ones((num_envs,), bool)
        actor_h = initial_hidden(cfg.recurrent, num_envs * num_agents, cfg.actor_hidden[-1])
        critic_h = initial_hidden(cfg.recurrent, num_envs * num_agents, cfg.critic_hidden[-1])
        params = {
            "actor": actor.init(k_actor, actor_h, flat(obs_s), agent_starts(starts)),
            "critic": critic.init(k_critic, critic_h, flat(c_in), agent_starts(starts)),
        }
        return RunnerState(
            params=params,
            opt_state=optimiser.init(params),
            lr=jnp.float32(cfg.lr),
            env_state=env_state,
            obs=obs,
            episode_start=starts,
            actor_h=actor_h,
            critic_h=critic_h,
            partner_params=partner_init(params["actor"]) if partner_init else partner_params,
            partner_carry=partner.init_carry(num_envs) if partner else (),
            key=key,
            update=jnp.int32(0),
        )

    # --- rollout ---------------------------------------------------------

    def env_step(runner, _):
        key, k_act, k_partner, k_env = jax.random.split(runner.key, 4)
        obs_s = stack_obs(runner.obs)
        c_in = critic_input(obs_s, runner.env_state)
        avail = avail_actions(runner.env_state)
        starts = agent_starts(runner.episode_start)
        actor_h, dist = actor.apply(
            runner.params["actor"], runner.actor_h, flat(obs_s), starts, None if avail is None else flat(avail)
        )
        critic_h, value = critic.apply(runner.params["critic"], runner.critic_h, flat(c_in), starts)
        action = dist.sample(seed=k_act)
        log_prob = dist.log_prob(action)
        action = action[0].reshape((num_envs, num_agents) + action.shape[2:])
        actions = {a: action[:, i] for i, a in enumerate(agents)}
        partner_carry = runner.partner_carry
        if partner is not None:
            partner_carry, partner_actions = partner.act(
                runner.partner_params, partner_carry, runner.obs, runner.episode_start, k_partner,
                base_state(runner.env_state),
            )
            actions.update(partner_actions)
        obs, env_state, rewards, dones, infos = jax.vmap(env.step)(
            jax.random.split(k_env, num_envs), runner.env_state, actions
        )
        done = dones["__all__"]
        transition = Transition(
            obs=obs_s,
            critic_in=c_in,
            avail=avail,
            episode_start=runner.episode_start,
            action=action,
            log_prob=log_prob[0].reshape(num_envs, num_agents),
            value=value[0].reshape(num_envs, num_agents),
            reward=jnp.stack([rewards[a] for a in agents], axis=1),
            done=done,
            info={
                # Per-env scalars of the env (e.g. goals), for update hooks such as the league's.
                **{k: v for k, v in infos.items() if getattr(v, "shape", None) == (num_envs,)},
                "returned_episode": infos["returned_episode"],
                "return": infos["returned_episode_returns"][:, agent_index].mean(-1),
                "length": infos["returned_episode_length"],
                "success": infos["returned_episode_success"],
            },
        )
        runner = runner.replace(
            env_state=env_state, obs=obs, episode_start=done, actor_h=actor_h, critic_h=critic_h,
            partner_carry=partner_carry, key=key,
        )
        return runner, transition

    def advantages(traj, last_value):
        def backward(carry, t):
            gae, next_value = carry
            not_done = 1.0 - t.done[:, None].astype(jnp.float32)
            delta = t.reward + cfg.gamma * next_value * not_done - t.value
            gae = delta + cfg.gamma * cfg.gae_lambda * not_done * gae
            return (gae, t.value), gae

        _, adv = jax.lax.scan(backward, (jnp.zeros_like(last_value), last_value), traj, reverse=True)
        return adv, adv + traj.value

    # --- update ----------------------------------------------------------

    def loss_fn(params, h0, batch, adv, targets):
        """``batch`` fields are [T, e, A, ...] for a minibatch of e environments."""
        t_len, e = batch.done.shape
        starts = jnp.repeat(batch.episode_start, num_agents, axis=1)  # [T, e*A]
        to_seq = lambda x: x.reshape((t_len, e * num_agents) + x.shape[3:])  # noqa: E731
        avail = None if batch.avail is None else to_seq(batch.avail)
        _, dist = actor.apply(params["actor"], h0["actor"], to_seq(batch.obs), starts, avail)
        _, value = critic.apply(params["critic"], h0["critic"], to_seq(batch.critic_in), starts)
        log_prob = dist.log_prob(to_seq(batch.action))
        old_log_prob, old_value = to_seq(batch.log_prob), to_seq(batch.value)
        adv, targets = to_seq(adv), to_seq(targets)
        if cfg.normalize_advantages:
            adv = (adv - adv.mean()) / (adv.std() + 1e-8)
        log_ratio = log_prob - old_log_prob
        ratio = jnp.exp(log_ratio)
        policy_loss = -jnp.minimum(ratio * adv, jnp.clip(ratio, 1 - cfg.clip_eps, 1 + cfg.clip_eps) * adv).mean()
        value_loss = jnp.square(value - targets)
        if cfg.value_clip_eps > 0:
            clipped = old_value + jnp.clip(value - old_value, -cfg.value_clip_eps, cfg.value_clip_eps)
            value_loss = jnp.maximum(value_loss, jnp.square(clipped - targets))
        value_loss = 0.5 * value_loss.mean()
        entropy = dist.entropy().mean()
        total = policy_loss + cfg.vf_coef * value_loss - cfg.ent_coef * entropy
        approx_kl = ((ratio - 1.0) - log_ratio).mean()
        clip_frac = (jnp.abs(ratio - 1.0) > cfg.clip_eps).mean()
        return total, {
            "policy_loss": policy_loss, "value_loss": value_loss, "entropy": entropy,
            "approx_kl": approx_kl, "clip_frac": clip_frac,
        }

    def update_minibatch(carry, indices, traj, h0, adv, targets):
        params, opt_state, lr = carry
        take = lambda x: jnp.take(x, indices, axis=1)  # noqa: E731  (env axis of [T, E, ...])
        mb = jax.tree.map(take, traj)
        mb_h0 = jax.tree.map(lambda h: h.reshape((num_envs, num_agents, -1))[indices].reshape(-1, h.shape[-1]), h0)
        grads, stats = jax.grad(loss_fn, has_aux=True)(params, mb_h0, mb, take(adv), take(targets))
        clip_state, adam_state = opt_state
        opt_state = (clip_state, adam_state._replace(hyperparams={**adam_state.hyperparams, "learning_rate": lr}))
        updates, opt_state = optimiser.update(grads, opt_state, params)
        params = optax.apply_updates(params, updates)
        if cfg.lr_schedule == "adaptive_kl":
            kl = stats["approx_kl"]
            lr = jnp.where(kl > 2 * cfg.desired_kl, jnp.maximum(lr / 1.5, 1e-5), lr)
            lr = jnp.where((kl < cfg.desired_kl / 2) & (kl > 0), jnp.minimum(lr * 1.5, 1e-2), lr)
        return (params, opt_state, lr), stats

    def update(runner, _):
        h0 = {"actor": runner.actor_h, "critic": runner.critic_h}
        runner, traj = jax.lax.scan(env_step, runner, None, cfg.num_steps)
        # Bootstrap value of the state after the rollout.
        c_in = critic_input(stack_obs(runner.obs), runner.env_state)
        _, last_value = critic.apply(
            runner.params["critic"], runner.critic_h, flat(c_in), agent_starts(runner.episode_start)
        )
        adv, targets = advantages(traj, last_value[0].reshape(num_envs, num_agents))
        train_traj = traj.replace(info={})

        def epoch(carry, key):
            indices = distributed.minibatch_indices(key, num_envs, cfg.num_minibatches, shards)
            step = partial(update_minibatch, traj=train_traj, h0=h0, adv=adv, targets=targets)
            return jax.lax.scan(step, carry, indices)

        key, k_epochs = jax.random.split(runner.key)
        lr = lr_at(runner.update, runner.lr)
        (params, opt_state, lr), stats = jax.lax.scan(
            epoch, (runner.params, runner.opt_state, lr), jax.random.split(k_epochs, cfg.update_epochs)
        )
        runner = runner.replace(params=params, opt_state=opt_state, lr=lr, key=key, update=runner.update + 1)
        finished = traj.info["returned_episode"]
        count = finished.sum()
        episode_mean = lambda x: jnp.where(count > 0, (x * finished).sum() / jnp.maximum(count, 1), jnp.nan)  # noqa: E731
        metrics = {k: v.mean() for k, v in stats.items()}
        metrics.update(
            {
                "return": episode_mean(traj.info["return"]),
                "success": episode_mean(traj.info["success"].astype(jnp.float32)),
                "episode_length": episode_mean(traj.info["length"].astype(jnp.float32)),
                "episodes": count.astype(jnp.float32),
                "lr": lr,
            }
        )
        if update_hook is not None:
            runner, metrics = update_hook(runner, traj.info, metrics)
        return runner, metrics

    def chunk(runner):
        return jax.lax.scan(update, runner, None, updates_per_chunk)

    def batch_axes(runner):
        def is_batched(x):
            return hasattr(x, "shape") and x.ndim > 0 and x.shape[0] in (num_envs, num_envs * num_agents)

        flags = jax.tree.map(lambda _: False, runner)
        return flags.replace(
            env_state=jax.tree.map(lambda _: True, runner.env_state),
            obs=jax.tree.map(lambda _: True, runner.obs),
            episode_start=True,
            actor_h=True,
            critic_h=True,
            partner_carry=jax.tree.map(is_batched, runner.partner_carry),
        )

    return Trainer(
        init=init,
        chunk=chunk,
        num_updates=num_updates,
        env_steps_per_update=steps_per_update,
        batch_axes=batch_axes,
    )


def make_policy(cfg: PPOConfig, env, agents=None, deterministic: bool = False) -> FrozenPolicy:
    """The trained actor as a FrozenPolicy (params = ``runner.params["actor"]``), e.g. as a partner."""
    agents = tuple(agents or cfg.controlled_agents or env.agents)
    act_space = env.action_space(agents[0])
    discrete = hasattr(act_space, "n")
    entity_view = getattr(env, "entity_view", None) if cfg.network == "entity" else None
    actor = Actor(act_space.n if discrete else int(np.prod(act_space.shape)), discrete, cfg.actor_hidden,
                  cfg.activation, cfg.recurrent, entity_view)
    n = len(agents)

    def init_carry(num_envs):
        return initial_hidden(cfg.recurrent, num_envs * n, cfg.actor_hidden[-1])

    def act(params, carry, obs, done, key, state):
        x = jnp.stack([obs[a] for a in agents], axis=1)
        num_envs = x.shape[0]
        avail = None
        if discrete:
            masks = jax.vmap(env.get_avail_actions)(state)
            avail = jnp.stack([masks[a] for a in agents], axis=1).reshape((1, num_envs * n, -1))
        carry, dist = actor.apply(params, carry, x.reshape((1, num_envs * n) + x.shape[2:]),
                                  jnp.repeat(done, n)[None], avail)
        action = dist.mode() if deterministic else dist.sample(seed=key)
        action = action[0].reshape((num_envs, n) + action.shape[2:])
        return carry, {a: action[:, i] for i, a in enumerate(agents)}

    return FrozenPolicy(agents, act, init_carry, name="ppo")


SCHEMA = PPOConfig


def policy_params(runner: RunnerState):
    """The parameters :func:`make_policy` needs, from a (per-seed) training state."""
    return runner.params["actor"]


def evaluation_opponent(cfg: PPOConfig, env):
    """``(learner_agents, opponent, opponent_params)`` to evaluate a run: league runs play the scripted bot."""
    if not cfg.league.enabled:
        return None, None, None
    from envs.ssl.bot import bot_actions_dict
    from jaxmarl_sem.policy import scripted_policy

    blue, yellow = teams(env)
    bot = scripted_policy(yellow, lambda obs, state, key: jax.vmap(lambda s: bot_actions_dict(env, s, team=1))(state),
                          name="scripted bot")
    return blue, bot, None


def make_league_trainer(cfg: PPOConfig, env, updates_per_chunk: int) -> Trainer:
    """MAPPO for the blue team against the self-play league (pool of past selves + scripted bot)."""
    from envs.ssl.bot import bot_actions_dict  # the league's bot is the SSL scripted bot

    blue, yellow = teams(env)
    if cfg.recurrent:
        raise ValueError("the league needs a feed-forward actor (algo.recurrent=false)")
    cfg = dataclasses.replace(cfg, controlled_agents=tuple(blue))
    opponent = make_policy(cfg, env, agents=yellow)
    partner, partner_init, hook = make_league(
        cfg.league, env, cfg.num_envs, opponent, lambda state: bot_actions_dict(env, state, team=1)
    )
    return make_trainer(cfg, env, updates_per_chunk, partner=partner, partner_init=partner_init, update_hook=hook)


def build(run_cfg) -> Trainer:
    env = jaxmarl_sem.make(run_cfg.env_name, **run_cfg.env_kwargs)
    if run_cfg.algo.league.enabled:
        return make_league_trainer(run_cfg.algo, env, run_cfg.logging.updates_per_chunk)
    return make_trainer(run_cfg.algo, env, run_cfg.logging.updates_per_chunk)


def main(argv=None, config_name: str = "mappo"):
    from jaxmarl_sem.cli import run_cli

    return run_cli(CONFIG_DIR, config_name, PPOConfig, build, argv, module=f"algos.{config_name}")


if __name__ == "__main__":
    main()
