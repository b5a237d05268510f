"""MADDPG for discrete actions (Gumbel-Softmax), one actor and one critic per agent, fully on device.

    python -m algos.maddpg env=cut env.n_robots=3 env.n_targets=3 env.vocab_size=9
    python -m algos.maddpg env=cut algo.handmade_comm=opt    # the CUT paper's Opt baseline

The defaults are the CUT paper's (section 4.2 and Table 1): actors and critics
with two 64-unit ReLU hidden layers, Adam with learning rate 1e-2, batch 512,
replay memory 1e6, gradient-norm clipping 0.5, gamma 0.95, 20 000 learning
episodes; soft target updates with tau = 0.01 and the 1e-3 penalty on the
squared actor logits are the original MADDPG code's (Lowe et al. 2017).

Per agent, per class. MADDPG learns one policy per agent ("each agent learns to
communicate and to understand the received symbols independently"): every
controlled agent has its own actor, critic, target networks and Adam state.
Agents are grouped by ``env.agent_classes`` (CUT: ``move`` and ``comm``); all
agents of a class share one network topology, so their parameters are stacked
along a leading agent axis and the networks, the losses and the optimiser
(gradient clipping included, i.e. per agent) are ``vmap``-ped over that axis.
The only Python loop is over the classes.

Actors. An actor maps its agent's observation to logits. Acting samples the
categorical distribution ``softmax(logits)`` through the Gumbel-max trick
(``argmax(logits + g)``): that is the exploration, there is no other noise. In
the losses the action is the straight-through Gumbel-Softmax sample: the
forward value is the one-hot of ``argmax(logits + g)``, the gradient that of
``softmax((logits + g) / gumbel_temperature)``. Deterministic play
(:func:`make_policy`) takes ``argmax(logits)``.

Critics. ``Q_i(o_1, .., o_N, a_1, .., a_N)``: the concatenated observations of
all agents of the env (``env.agents`` order) and the one-hot actions of all of
them (frozen partners included); ``critic_input="global"`` replaces the
observations by ``env.get_global_state`` (for CUT it holds the velocities and
the robot-target associations, which no observation does). Critic target
``r_i + gamma (1 - done) Q'_i(o', a')`` with ``a'`` the target actors' straight-through samples for
controlled agents and the actions the frozen partners really took next; the
episode end is treated as terminal (the CUT horizon T = T_episode = 25). Actor
loss of agent i: ``-Q_i(o, a_1, .., a_i ~ GS(pi_i(o_i)), .., a_N)`` with the
other agents' actions from the replay batch, evaluated with the just-updated
critic (as the original code), plus ``actor_logit_reg * mean(logits^2)``.

Action masks. ``state.action_mask[class]`` (float32 ``[n_agents, n_actions]``,
all ones after ``init``) marks each controlled agent's allowed actions. A
masked action's logit is ``-inf`` wherever the actor is used (acting, the
target actors' samples in the critic target, the actor loss), so it is never
taken and has probability and gradient 0 in the Gumbel-Softmax, and the logit
penalty is the mean over the allowed actions only. Replacing the mask in the
state after ``init`` (it is data, so it may differ between vmapped runs) makes
a run with an action space padded to ``A`` actions learn the problem with the
allowed ones (``benchmarks/cut_expressiveness.py`` trains every CUT vocabulary
size in one program this way); ``make_policy(..., masked=True)`` plays it.

Budget and update ratio. The run lasts ``total_episodes`` episodes of
``episode_steps`` steps (default: the env's ``episode_length`` or
``time_limit``). One update = ``num_steps`` steps of ``num_envs`` vmapped
environments (default 25 x 32 = one episode per environment, 800 transitions)
added to a ``flashbax`` flat buffer, then ``updates_per_rollout`` gradient
steps (default 8) on batches of ``batch_size`` transitions; each gradient step
updates every critic, then every actor, then the targets (Polyak, ``tau``).
8 steps per 800 transitions is the original MADDPG ratio (one step every 100
env steps; the paper's 20 000 episodes give 5 000 gradient steps). Gradient
steps start once ``learning_starts`` transitions are in the buffer (default
512 x 25, the original's ``batch_size * max_episode_len``); before that the
update only collects.

Replay. ``fbx.make_flat_buffer`` with one row per environment: each timestep
stores ``(obs, actions of all agents, rewards, done)`` and a sample is a pair of
consecutive timesteps of one environment (``second.obs`` is the next
observation, ``second.action`` the partners' next actions). Its capacity is
``min(buffer_size, transitions of the whole run)``: the same FIFO behaviour
(nothing is ever evicted when the run is shorter than the buffer) without
allocating unused memory. The buffer state is part of the training state, so
checkpoints hold it and a resumed run equals an uninterrupted one (all
randomness comes from the state's key). Under multi-device sharding the
environments are split over devices and the buffer is replicated.

``controlled_agents`` restricts learning to some agents; the others act
through a :class:`jaxmarl_sem.policy.FrozenPolicy` given to
:func:`make_trainer` with its parameters. :func:`handmade_comm_policy` gives
the CUT paper's NoComm / Opt communication policies (section 4.3);
``algo.handmade_comm=opt|nocomm`` uses them from the command line, learning
only the movement agents.

On CUT with the defaults (the paper's settings) little is learned: the
movement observations hold no velocity and the env's motion is undamped, so a
memoryless movement policy cannot brake (with ``delta=0.02`` the best one is
barely better than not moving, and knowing the own target is worth little), and
with ``actor_lr=1e-2`` the hidden ReLUs of the communication actors (two
distinct inputs each) die within a few hundred gradient steps, so no symbol is
ever learned. ``tests/test_maddpg.py`` shows communication being learned with
``delta=0.005``, ``critic_input=global`` and ``actor_lr=2e-3``.

Metrics per update: ``return`` (mean over controlled agents of the episode
return) and ``team_return`` (sum over all agents of the episode reward, the
paper's overall reward), ``success`` (NaN when no episode finished in the
update), ``actor_loss``, ``critic_loss``, ``q_mean`` (means over agents and
gradient steps, NaN before learning starts), ``episodes``. ``SCHEMA``,
``build``, ``make_policy``, ``policy_params`` and ``evaluation_opponent`` serve
``jaxmarl_sem.run.load_run`` and ``algos.evaluate``.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, Optional, Sequence, Tuple

import flashbax as fbx
import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import struct

import jaxmarl_sem
from jaxmarl_sem.policy import FrozenPolicy
from jaxmarl_sem.run import Trainer
from jaxmarl_sem.wrappers import LogWrapper

CONFIG_DIR = Path(__file__).parent / "conf"
HANDMADE_COMM = ("opt", "nocomm")
ACTIVATIONS = {"relu": nn.relu, "tanh": nn.tanh, "elu": nn.elu, "gelu": nn.gelu}


@dataclasses.dataclass(frozen=True)
class MADDPGConfig:
    num_envs: int = 32
    num_steps: int = 25  # env steps per update (per environment)
    total_episodes: int = 20_000
    episode_steps: Optional[int] = None  # steps per episode for the budget; default: the env's
    updates_per_rollout: int = 8  # gradient steps per update
    batch_size: int = 512
    buffer_size: int = 1_000_000  # transitions
    learning_starts: int = 12_800  # transitions in the buffer before the first gradient step
    actor_lr: float = 1e-2
    critic_lr: float = 1e-2
    max_grad_norm: float = 0.5  # per network of each agent
    gamma: float = 0.95
    tau: float = 0.01  # target <- (1 - tau) target + tau online, every gradient step
    gumbel_temperature: float = 1.0
    actor_logit_reg: float = 1e-3  # weight of mean(logits^2) in the actor loss
    actor_hidden: Tuple[int, ...] = (64, 64)
    critic_hidden: Tuple[int, ...] = (64, 64)
    activation: str = "relu"
    critic_input: str = "obs"  # "obs": all agents' observations (MADDPG); "global": env.get_global_state
    controlled_agents: Optional[Tuple[str, ...]] = None  # default: all agents
    handmade_comm: Optional[str] = None  # CUT: "opt" | "nocomm" comm agents (section 4.3); learn the others

    def __post_init__(self):
        positive = ("num_envs", "num_steps", "total_episodes", "updates_per_rollout", "batch_size", "buffer_size")
        for field in positive:
            value = getattr(self, field)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ValueError(f"algo.{field}={value!r} is invalid: it must be an integer >= 1")
        if self.episode_steps is not None and self.episode_steps < 1:
            raise ValueError(f"algo.episode_steps={self.episode_steps!r} is invalid: it must be null or >= 1")
        for field in ("actor_lr", "critic_lr", "max_grad_norm", "gumbel_temperature"):
            if not getattr(self, field) > 0:
                raise ValueError(f"algo.{field}={getattr(self, field)!r} is invalid: it must be > 0")
        if not 0 <= self.gamma <= 1 or not 0 < self.tau <= 1:
            raise ValueError(f"algo.gamma={self.gamma!r} must be in [0, 1] and algo.tau={self.tau!r} in (0, 1]")
        if self.learning_starts < 0 or self.actor_logit_reg < 0:
            raise ValueError("algo.learning_starts and algo.actor_logit_reg must be >= 0")
        if self.activation not in ACTIVATIONS:
            raise ValueError(f"algo.activation={self.activation!r}; choose one of {', '.join(ACTIVATIONS)}")
        if self.critic_input not in ("obs", "global"):
            raise ValueError(f"algo.critic_input={self.critic_input!r}; choose obs or global")
        if self.handmade_comm is not None and self.handmade_comm not in HANDMADE_COMM:
            raise ValueError(f"algo.handmade_comm={self.handmade_comm!r}; choose null or one of {HANDMADE_COMM}")


# --- networks and Gumbel-Softmax ---------------------------------------------------------


class MLPHead(nn.Module):
    """``hidden`` ReLU layers, then a linear layer of ``out`` units (actor logits or the critic's Q).

    Glorot-uniform weights and zero biases, the original MADDPG's initialisation. (Not the
    orthogonal one of ``jaxmarl_sem.networks``: its QR, ``vmap``-ped over stacked agents, can
    deadlock jaxlib's CPU thread pool when two batched QRs run at once.)
    """

    hidden: Sequence[int]
    out: int
    activation: str = "relu"

    @nn.compact
    def __call__(self, x):
        act = ACTIVATIONS[self.activation]
        for width in self.hidden:
            x = act(nn.Dense(width, kernel_init=nn.initializers.glorot_uniform())(x))
        return nn.Dense(self.out, kernel_init=nn.initializers.glorot_uniform())(x)


def gumbel_softmax(key: jax.Array, logits: jax.Array, temperature: float) -> jax.Array:
    """Straight-through Gumbel-Softmax: one-hot of ``argmax(logits + g)`` forward, soft gradient."""
    soft = jax.nn.softmax((logits + jax.random.gumbel(key, logits.shape)) / temperature)
    hard = jax.nn.one_hot(jnp.argmax(soft, -1), logits.shape[-1], dtype=soft.dtype)
    return hard + soft - jax.lax.stop_gradient(soft)


@dataclasses.dataclass(frozen=True)
class AgentClass:
    """The controlled agents of one ``env.agent_classes`` entry (static)."""

    name: str
    agents: Tuple[str, ...]
    index: np.ndarray  # [n] positions in env.agents
    n_actions: int
    place: np.ndarray  # [n, n_actions, joint_dim] puts an agent's one-hot into the joint action vector
    mask: np.ndarray  # [n, joint_dim] 1 on the agent's slot of the joint action vector


def agent_classes(env, agents: Sequence[str]) -> tuple[list[AgentClass], np.ndarray]:
    """The classes of ``agents`` (empty classes dropped) and the per-agent action counts of ``env.agents``."""
    n_actions = []
    for a in env.agents:
        space = env.action_space(a)
        if not hasattr(space, "n"):
            raise ValueError(f"MADDPG here needs discrete actions; {a} has {type(space).__name__}")
        n_actions.append(int(space.n))
    n_actions = np.asarray(n_actions)
    offsets = np.concatenate([[0], np.cumsum(n_actions)])
    joint = int(offsets[-1])
    classes = env.agent_classes if hasattr(env, "agent_classes") else {"agent": list(env.agents)}
    covered = {a for members in classes.values() for a in members}
    if set(agents) - covered:
        classes = dict(classes) | {"other": [a for a in env.agents if a not in covered]}
    groups = []
    for name, members in classes.items():
        mine = tuple(a for a in members if a in agents)
        if not mine:
            continue
        obs_shape, n = env.observation_space(mine[0]).shape, int(env.action_space(mine[0]).n)
        for a in mine:
            if env.observation_space(a).shape != obs_shape or int(env.action_space(a).n) != n:
                raise ValueError(f"agents of class {name!r} need identical spaces; {a} differs from {mine[0]}")
        index = np.asarray([env.agents.index(a) for a in mine])
        place = np.zeros((len(mine), n, joint), np.float32)
        for k, i in enumerate(index):
            place[k, :, offsets[i]: offsets[i] + n] = np.eye(n, dtype=np.float32)
        groups.append(AgentClass(name, mine, index, n, place, place.max(axis=1)))
    return groups, n_actions


def class_obs(obs: dict, group: AgentClass) -> jax.Array:
    return jnp.stack([obs[a] for a in group.agents])  # [n, B, d]


def actor_logits(actor: nn.Module, params, obs: jax.Array) -> jax.Array:
    """Stacked params ``[n, ...]`` and observations ``[n, B, d]`` -> logits ``[n, B, A]``."""
    return jax.vmap(actor.apply)(params, obs)


def masked_logits(logits: jax.Array, mask: jax.Array) -> jax.Array:
    """``logits [n, B, A]`` with ``-inf`` where ``mask [n, A]`` is 0 (never sampled, probability 0)."""
    return jnp.where(mask[:, None, :] > 0, logits, -jnp.inf)


def logit_penalty(logits: jax.Array, mask: jax.Array) -> jax.Array:
    """``[n]``: mean of ``logits ** 2`` over the batch and the allowed actions of each agent."""
    return jnp.sum(jnp.square(logits) * mask[:, None, :], axis=(1, 2)) / (logits.shape[1] * jnp.sum(mask, -1))


# --- training ----------------------------------------------------------------------------


class MADDPGState(struct.PyTreeNode):
    params: dict  # {"actor": {class: stacked}, "critic": {class: stacked}}
    target_params: dict
    opt_state: dict  # {"actor": {class: per-agent (vmapped) optax state}, "critic": ...}
    buffer: Any  # flashbax TrajectoryBufferState, rows = environments
    env_state: Any  # batched over E
    obs: dict  # agent -> [E, ...]
    episode_start: jax.Array  # [E] true where obs is the first of an episode
    partner_params: Any
    partner_carry: Any
    key: jax.Array
    update: jax.Array
    action_mask: dict  # {class: float32 [n, n_actions]}, 1 = allowed; all ones after init


def controlled_agents(cfg: MADDPGConfig, env) -> tuple[str, ...]:
    """``cfg.controlled_agents``; by default all agents, or all but ``comm_*`` under ``handmade_comm``."""
    if cfg.controlled_agents is not None:
        return tuple(cfg.controlled_agents)
    if cfg.handmade_comm is not None:
        return tuple(a for a in env.agents if a not in getattr(env, "comm_agents", ()))
    return tuple(env.agents)


def _episode_steps(cfg: MADDPGConfig, env) -> int:
    if cfg.episode_steps is not None:
        return cfg.episode_steps
    for attr in ("episode_length", "time_limit"):
        if isinstance(getattr(env, attr, None), int):
            return getattr(env, attr)
    raise ValueError(f"{env.name} has no episode_length / time_limit: set algo.episode_steps")


def make_trainer(
    cfg: MADDPGConfig,
    env,
    updates_per_chunk: int,
    partner: FrozenPolicy | None = None,
    partner_params: Any = None,
) -> Trainer:
    env = LogWrapper(env)
    if partner is None and cfg.handmade_comm is not None:
        partner = handmade_comm_policy(env, cfg.handmade_comm)
    agents = controlled_agents(cfg, env)
    unknown = sorted(set(agents) - set(env.agents))
    if unknown:
        raise ValueError(f"algo.controlled_agents has {unknown}, not agents of {env.name}: {env.agents}")
    others = tuple(a for a in env.agents if a not in agents)
    if others and (partner is None or set(partner.agents) != set(others)):
        raise ValueError(f"agents {list(others)} are not controlled: give a FrozenPolicy acting for exactly them")
    groups, n_actions = agent_classes(env, agents)
    controlled_index = jnp.asarray([env.agents.index(a) for a in agents])
    num_envs, num_steps = cfg.num_envs, cfg.num_steps

    actors = {g.name: MLPHead(cfg.actor_hidden, g.n_actions, cfg.activation) for g in groups}
    critic = MLPHead(cfg.critic_hidden, 1, cfg.activation)
    actor_opt = optax.chain(optax.clip_by_global_norm(cfg.max_grad_norm), optax.adam(cfg.actor_lr))
    critic_opt = optax.chain(optax.clip_by_global_norm(cfg.max_grad_norm), optax.adam(cfg.critic_lr))

    steps_per_update = num_envs * num_steps
    total_steps = cfg.total_episodes * _episode_steps(cfg, env)
    num_updates = max(1, -(-total_steps // steps_per_update))
    num_updates = -(-num_updates // updates_per_chunk) * updates_per_chunk
    capacity = min(cfg.buffer_size, num_updates * steps_per_update)
    if capacity // num_envs < 2 or cfg.batch_size > capacity:
        raise ValueError(
            f"algo.buffer_size={cfg.buffer_size} is too small: it must hold >= 2 steps of algo.num_envs={num_envs} "
            f"environments and >= algo.batch_size={cfg.batch_size} transitions"
        )
    buffer = fbx.make_flat_buffer(
        max_length=capacity, min_length=num_envs, sample_batch_size=cfg.batch_size,
        add_sequences=True, add_batch_size=num_envs,
    )

    def critic_obs(timestep):  # -> [B, C]: all agents' observations, or the global state
        if cfg.critic_input == "global":
            return timestep["global"]
        return jnp.concatenate([timestep["obs"][a] for a in env.agents], -1)

    def global_state(env_state):  # [E, G], stored only when the critic reads it
        return {"global": jax.vmap(env.get_global_state)(env_state)} if cfg.critic_input == "global" else {}

    def joint_onehot(action):  # [B, N] int -> [B, sum n_actions]
        onehots = [jax.nn.one_hot(action[:, i], n, dtype=jnp.float32) for i, n in enumerate(n_actions)]
        return jnp.concatenate(onehots, -1)

    def q_values(params, x, joint):
        """Q of each agent of a class: stacked params, shared ``x [B, d]``, ``joint [B, D]`` or ``[n, B, D]``."""
        axis = 0 if joint.ndim == 3 else None
        q = jax.vmap(lambda p, j: critic.apply(p, jnp.concatenate([x, j], -1)), in_axes=(0, axis))(params, joint)
        return q[..., 0]  # [n, B]

    # --- init ------------------------------------------------------------

    def init(key):
        key, k_env, k_net = jax.random.split(key, 3)
        obs, env_state = jax.vmap(env.reset)(jax.random.split(k_env, num_envs))
        x = critic_obs({"obs": obs} | global_state(env_state))
        j = jnp.zeros((num_envs, int(n_actions.sum())), jnp.float32)
        params = {"actor": {}, "critic": {}}
        for g, k in zip(groups, jax.random.split(k_net, len(groups))):
            k_a, k_c = jax.random.split(k)
            o = class_obs(obs, g)
            params["actor"][g.name] = jax.vmap(actors[g.name].init)(jax.random.split(k_a, len(g.agents)), o)
            params["critic"][g.name] = jax.vmap(critic.init, in_axes=(0, None))(
                jax.random.split(k_c, len(g.agents)), jnp.concatenate([x, j], -1)
            )
        opt_state = {
            "actor": {c: jax.vmap(actor_opt.init)(p) for c, p in params["actor"].items()},
            "critic": {c: jax.vmap(critic_opt.init)(p) for c, p in params["critic"].items()},
        }
        timestep = {
            "obs": obs,
            "action": jnp.zeros((num_envs, env.num_agents), jnp.int32),
            "reward": jnp.zeros((num_envs, env.num_agents), jnp.float32),
            "done": jnp.zeros((num_envs,), bool),
        } | global_state(env_state)
        buffer_state = buffer.init(jax.tree.map(lambda v: v[0], timestep))
        buffer_state = buffer_state.replace(current_index=jnp.asarray(buffer_state.current_index).astype(jnp.int32))
        return MADDPGState(
            params=params,
            target_params=params,
            opt_state=opt_state,
            buffer=buffer_state,
            env_state=env_state,
            obs=obs,
            episode_start=jnp.ones((num_envs,), bool),
            partner_params=partner_params,
            partner_carry=partner.init_carry(num_envs) if partner else (),
            key=key,
            update=jnp.int32(0),
            action_mask={g.name: jnp.ones((len(g.agents), g.n_actions), jnp.float32) for g in groups},
        )

    # --- acting ----------------------------------------------------------

    def env_step(runner, _):
        key, k_act, k_partner, k_env = jax.random.split(runner.key, 4)
        actions = {}
        for g, k in zip(groups, jax.random.split(k_act, len(groups))):
            logits = actor_logits(actors[g.name], runner.params["actor"][g.name], class_obs(runner.obs, g))
            logits = masked_logits(logits, runner.action_mask[g.name])
            act = jnp.argmax(logits + jax.random.gumbel(k, logits.shape), -1).astype(jnp.int32)  # [n, E]
            actions.update({a: act[i] for i, a in enumerate(g.agents)})
        partner_carry = runner.partner_carry
        if partner is not None:
            partner_carry, partner_actions = partner.act(
                runner.partner_params, partner_carry, runner.obs, runner.episode_start, k_partner,
                runner.env_state.env_state,
            )
            actions.update({a: jnp.asarray(v).astype(jnp.int32) for a, v in partner_actions.items()})
        obs, env_state, rewards, dones, infos = jax.vmap(env.step)(
            jax.random.split(k_env, num_envs), runner.env_state, actions
        )
        done = dones["__all__"]
        timestep = {
            "obs": runner.obs,
            "action": jnp.stack([actions[a] for a in env.agents], -1),
            "reward": jnp.stack([rewards[a] for a in env.agents], -1).astype(jnp.float32),
            "done": done,
        } | global_state(runner.env_state)
        episode_returns = infos["returned_episode_returns"]  # [E, N]
        info = {
            "finished": infos["returned_episode"],
            "return": episode_returns[:, controlled_index].mean(-1),
            "team_return": episode_returns.sum(-1),
            "success": infos["returned_episode_success"],
        }
        runner = runner.replace(
            env_state=env_state, obs=obs, episode_start=done, partner_carry=partner_carry, key=key
        )
        return runner, (timestep, info)

    # --- learning --------------------------------------------------------

    def critic_loss(critic_params, target_params, batch, key, mask):
        first, second = batch.first, batch.second
        x, x_next = critic_obs(first), critic_obs(second)
        joint = joint_onehot(first["action"])
        # Next joint action: controlled agents from their target actors, partners as they acted.
        next_joint = joint_onehot(second["action"])
        for g, k in zip(groups, jax.random.split(key, len(groups))):
            logits = actor_logits(actors[g.name], target_params["actor"][g.name], class_obs(second["obs"], g))
            y = gumbel_softmax(k, masked_logits(logits, mask[g.name]), cfg.gumbel_temperature)
            next_joint = next_joint * (1 - g.mask.sum(0)) + jnp.einsum("nba,nad->bd", y, g.place)
        not_done = 1.0 - first["done"].astype(jnp.float32)
        total, losses, qs = 0.0, [], []
        for g in groups:
            q = q_values(critic_params[g.name], x, joint)  # [n, B]
            q_next = q_values(target_params["critic"][g.name], x_next, next_joint)
            target = first["reward"][:, g.index].T + cfg.gamma * not_done * q_next
            loss = jnp.mean(jnp.square(q - jax.lax.stop_gradient(target)), axis=1)  # [n], one per agent
            total = total + loss.sum()
            losses.append(loss)
            qs.append(q.mean(1))
        return total, (jnp.concatenate(losses).mean(), jnp.concatenate(qs).mean())

    def actor_loss(actor_params, critic_params, batch, key, mask):
        first = batch.first
        x, joint = critic_obs(first), joint_onehot(first["action"])
        total, losses = 0.0, []
        for g, k in zip(groups, jax.random.split(key, len(groups))):
            logits = actor_logits(actors[g.name], actor_params[g.name], class_obs(first["obs"], g))  # [n, B, A]
            y = gumbel_softmax(k, masked_logits(logits, mask[g.name]), cfg.gumbel_temperature)
            # Agent k's own action replaced by its sample, the others' from the batch: [n, B, D].
            own = joint[None] * (1 - g.mask[:, None, :]) + jnp.einsum("nba,nad->nbd", y, g.place)
            q = q_values(critic_params[g.name], x, own)
            loss = -q.mean(1) + cfg.actor_logit_reg * logit_penalty(logits, mask[g.name])
            total = total + loss.sum()
            losses.append(loss)
        return total, jnp.concatenate(losses).mean()

    def apply_per_agent(optimiser, grads, opt_state, params):
        """One optax step per agent (vmapped over each class's stacked agent axis)."""
        new_params, new_state = {}, {}
        for c in params:
            updates, new_state[c] = jax.vmap(optimiser.update)(grads[c], opt_state[c], params[c])
            new_params[c] = optax.apply_updates(params[c], updates)
        return new_params, new_state

    def gradient_step(carry, key, buffer_state, mask):
        params, target, opt_state = carry
        k_sample, k_critic, k_actor = jax.random.split(key, 3)
        batch = buffer.sample(buffer_state, k_sample).experience
        (_, (c_loss, q_mean)), grads = jax.value_and_grad(critic_loss, has_aux=True)(
            params["critic"], target, batch, k_critic, mask
        )
        critic_params, critic_state = apply_per_agent(critic_opt, grads, opt_state["critic"], params["critic"])
        (_, a_loss), grads = jax.value_and_grad(actor_loss, has_aux=True)(
            params["actor"], critic_params, batch, k_actor, mask
        )
        actor_params, actor_state = apply_per_agent(actor_opt, grads, opt_state["actor"], params["actor"])
        params = {"actor": actor_params, "critic": critic_params}
        target = optax.incremental_update(params, target, cfg.tau)
        opt_state = {"actor": actor_state, "critic": critic_state}
        return (params, target, opt_state), {"actor_loss": a_loss, "critic_loss": c_loss, "q_mean": q_mean}

    def learn(runner, key):
        carry = (runner.params, runner.target_params, runner.opt_state)
        keys = jax.random.split(key, cfg.updates_per_rollout)
        carry, stats = jax.lax.scan(lambda c, k: gradient_step(c, k, runner.buffer, runner.action_mask), carry, keys)
        return carry, jax.tree.map(jnp.mean, stats)

    def skip(runner, key):
        nan = jnp.float32(jnp.nan)
        return (runner.params, runner.target_params, runner.opt_state), {
            "actor_loss": nan, "critic_loss": nan, "q_mean": nan,
        }

    def update(runner, _):
        runner, (traj, info) = jax.lax.scan(env_step, runner, None, num_steps)
        runner = runner.replace(buffer=buffer.add(runner.buffer, jax.tree.map(lambda x: jnp.swapaxes(x, 0, 1), traj)))
        steps_in_buffer = (runner.update + 1) * num_steps  # per environment (one buffer row each)
        ready = (steps_in_buffer >= 2) & (steps_in_buffer * num_envs >= cfg.learning_starts)
        key, k_learn = jax.random.split(runner.key)
        (params, target, opt_state), stats = jax.lax.cond(ready, learn, skip, runner, k_learn)
        runner = runner.replace(
            params=params, target_params=target, opt_state=opt_state, key=key, update=runner.update + 1
        )
        finished = info["finished"]
        count = finished.sum()

        def episode_mean(x):
            return jnp.where(count > 0, (x * finished).sum() / jnp.maximum(count, 1), jnp.nan)

        metrics = dict(stats)
        metrics.update(
            {
                "return": episode_mean(info["return"]),
                "team_return": episode_mean(info["team_return"]),
                "success": episode_mean(info["success"].astype(jnp.float32)),
                "episodes": count.astype(jnp.float32),
            }
        )
        return runner, metrics

    def chunk(runner):
        return jax.lax.scan(update, runner, None, updates_per_chunk)

    def batch_axes(runner):
        def is_batched(x):
            return hasattr(x, "shape") and x.ndim > 0 and x.shape[0] == num_envs

        flags = jax.tree.map(lambda _: False, runner)
        return flags.replace(
            env_state=jax.tree.map(lambda _: True, runner.env_state),
            obs=jax.tree.map(lambda _: True, runner.obs),
            episode_start=True,
            partner_carry=jax.tree.map(is_batched, runner.partner_carry),
        )

    return Trainer(
        init=init,
        chunk=chunk,
        num_updates=num_updates,
        env_steps_per_update=steps_per_update,
        batch_axes=batch_axes,
        final_metric="team_return",
    )


# --- policies ----------------------------------------------------------------------------


def make_policy(cfg: MADDPGConfig, env, agents=None, deterministic: bool = True, masked: bool = False) -> FrozenPolicy:
    """The trained actors as a FrozenPolicy; its params are ``state.params["actor"]``.

    ``agents`` (default: the controlled agents; all agents when ``controlled_agents`` is null)
    picks which of them act. ``deterministic`` plays ``argmax(logits)``, otherwise samples.
    ``masked=True`` takes params ``(state.params["actor"], state.action_mask)`` and never plays a
    masked action (for runs trained with a replaced action mask).
    """
    trained = controlled_agents(cfg, env)
    agents = tuple(agents or trained)
    if set(agents) - set(trained):
        raise ValueError(f"agents {sorted(set(agents) - set(trained))} have no trained actor (trained: {trained})")
    groups, _ = agent_classes(env, trained)
    actors = {g.name: MLPHead(cfg.actor_hidden, g.n_actions, cfg.activation) for g in groups}

    def act(params, carry, obs, done, key, state):
        params, mask = params if masked else (params, None)
        actions = {}
        for g, k in zip(groups, jax.random.split(key, len(groups))):
            if not set(g.agents) & set(agents):
                continue
            logits = actor_logits(actors[g.name], params[g.name], class_obs(obs, g))
            if masked:
                logits = masked_logits(logits, mask[g.name])
            if not deterministic:
                logits = logits + jax.random.gumbel(k, logits.shape)
            act = jnp.argmax(logits, -1).astype(jnp.int32)
            actions.update({a: act[i] for i, a in enumerate(g.agents) if a in agents})
        return carry, actions

    return FrozenPolicy(agents, act, name="maddpg")


def handmade_comm_policy(env, kind: str) -> FrozenPolicy:
    """The CUT paper's hand-made communication policies (section 4.3) for every ``comm_i``.

    ``kind="nocomm"`` always sends the empty symbol (any vocabulary, also 0); ``kind="opt"``
    one symbol per robot-target association (needs ``vocab_size >= n_robots * n_targets``).
    """
    cut = env.unwrapped if hasattr(env, "unwrapped") else env
    if kind not in HANDMADE_COMM:
        raise ValueError(f"kind={kind!r} is invalid: choose one of {HANDMADE_COMM}")
    if not hasattr(cut, "handmade_comm_actions"):
        raise ValueError(f"hand-made communication policies need the CUT env, not {cut.name}")
    if kind == "opt" and cut.vocab_size < cut.n_robots * cut.n_targets:
        raise ValueError(
            f"the Opt policy needs vocab_size >= n_robots * n_targets = {cut.n_robots * cut.n_targets}, "
            f"got vocab_size={cut.vocab_size}"
        )

    def act(params, carry, obs, done, key, state):
        return carry, cut.handmade_comm_actions(state, kind)

    return FrozenPolicy(tuple(cut.comm_agents), act, name=kind)


SCHEMA = MADDPGConfig


def policy_params(state: MADDPGState):
    """The parameters :func:`make_policy` needs, from a (per-seed) training state."""
    return state.params["actor"]


def evaluation_opponent(cfg: MADDPGConfig, env):
    """``(agents, partner, partner_params)`` for ``algos.evaluate``: the hand-made comm policy, if any."""
    if cfg.handmade_comm is None:
        return None, None, None
    return None, handmade_comm_policy(env, cfg.handmade_comm), None


# --- command line ------------------------------------------------------------------------


def build(run_cfg) -> Trainer:
    env = jaxmarl_sem.make(run_cfg.env_name, **run_cfg.env_kwargs)
    return make_trainer(run_cfg.algo, env, run_cfg.logging.updates_per_chunk)


def main(argv=None):
    from jaxmarl_sem.cli import run_cli

    return run_cli(CONFIG_DIR, "maddpg", MADDPGConfig, build, argv, module="algos.maddpg")


if __name__ == "__main__":
    main()
