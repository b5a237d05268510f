"""VDN: recurrent Q-learning with a value-decomposed joint Q, fully on device (PyMARL set-up).

    python -m algos.vdn env=lbf
    python -m algos.vdn env=lbf algo.double_q=false algo.optimizer=rmsprop

The controlled agents share one :class:`jaxmarl_sem.networks.QNetwork` (MLP,
GRU(64), MLP head of Q-values; several heads for SemDiv's multi-head agent,
``head`` picks the one that acts and learns). Its input is the agent's
observation, plus (as PyMARL's ``obs_last_action`` / ``obs_agent_id``) the
one-hot of its previous action (zeros at an episode start) and the one-hot of
its index among the controlled agents. VDN's joint value is the sum of the
controlled agents' chosen-action Q-values,
``Q_tot(h_t, a_t) = sum_i Q(h^i_t, a^i_t)``, trained on the squared TD error
``Q_tot(h_t, a_t) - (r_t + gamma (1 - done_t) Q_tot^target(h_{t+1}, a*_{t+1}))``
with ``a*`` the greedy *legal* action (``get_avail_actions``) of the target
network, or of the online network with ``double_q`` (PyMARL's default).

One update = a rollout of ``num_steps`` steps in ``num_envs`` vmapped,
auto-resetting environments with epsilon-greedy legal actions, added to the
replay buffer, then ``num_learner_updates`` gradient steps on sampled
sequences. The whole run is ``lax.scan`` over updates inside the jitted chunks
that ``jaxmarl_sem.run.train`` calls, vmapped over seeds and sharded over
devices.

Replay buffer
    ``flashbax.make_trajectory_buffer`` over the environment batch: row ``e``
    of the buffer is environment ``e``'s stream of steps, each rollout is
    appended along the time axis (``buffer_size`` time steps in all, i.e.
    ``buffer_size // num_envs`` per environment, oldest overwritten), and
    ``sample`` returns ``batch_size`` windows of ``sample_sequence_length``
    consecutive steps (any start, ``period=1``). This keeps the env batch as
    the buffer's leading axis (it shards like the env state; every device
    samples from its own environments) and needs neither padding nor
    a known episode length, which a buffer of whole fixed-length episodes
    (PyMARL's) would. A window may begin in the middle of an episode, whose
    GRU state is then unknown: the GRU starts from zeros at the window start
    and is reset at every episode start inside it (``networks.ScannedGRU``),
    and only steps whose episode began inside the window enter the loss, so
    every trained Q-value sees exactly the history it would see when acting.
    With episodes of at most ``T`` steps a window of ``2 T`` steps always holds
    at least ``T`` trained steps (LBF: ``T = 9``, default window 20). For
    episodes longer than the window set ``burn_in=k``: steps at window index
    ``>= k`` of an episode that began before the window are trained too, from
    the zero state after ``k`` steps of GRU warm-up (R2D2's zero-state
    burn-in). The buffer state is part of the training state (checkpointed,
    restored on resume).
Targets
    A separate target network, ``target <- tau * online + (1 - tau) * target``
    every ``target_update_interval`` gradient steps (``tau=1``: PyMARL's hard
    copy). ``done`` ends the bootstrap both on termination and on the time
    limit: the GRU can count steps, so the fixed horizon is part of the
    (partially observed) state and a timeout is a true end.
Exploration
    epsilon-greedy over the legal actions, epsilon annealed linearly from
    ``epsilon_start`` to ``epsilon_finish`` over ``epsilon_anneal_steps`` env
    steps (all environments together, like PyMARL's ``t_env``), then constant.
Reward
    The TD target uses the team reward: ``team_reward="mean"`` (default)
    averages the controlled agents' rewards, which is the team reward when it
    is shared (LBF/SemDiv give every agent the same reward, so the mean is
    that reward and ``return`` below is the same number); ``"sum"`` adds
    individual rewards.

* ``controlled_agents`` restricts training to a subset of the env's agents;
  the others act through a :class:`jaxmarl_sem.policy.FrozenPolicy` given to
  :func:`make_trainer` with its parameters (SemDiv: a new agent learning to
  play with fixed teammates).
* :func:`make_policy` turns the trained Q-network (``state.params``) into a
  greedy or epsilon-greedy FrozenPolicy, e.g. a SemDiv teammate.

Metrics per update: ``return`` (mean over controlled agents), ``success``,
``episode_length`` (NaN when no episode finished in the rollout), ``episodes``,
``loss`` (masked mean squared TD error), ``q_mean`` (mean trained ``Q_tot``),
``grad_norm`` (NaN while the buffer is still too short to sample), ``epsilon``.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, Optional, Tuple

import flashbax as fbx
import jax
import jax.numpy as jnp
import optax
from flax import struct

import jaxmarl_sem
from jaxmarl_sem import distributed
from jaxmarl_sem.networks import QNetwork, ScannedGRU
from jaxmarl_sem.policy import FrozenPolicy
from jaxmarl_sem.run import Trainer
from jaxmarl_sem.wrappers import LogWrapper

CONFIG_DIR = Path(__file__).parent / "conf"
NEG = -1e9  # Q-value given to illegal actions (finite, so that 0 * NEG stays 0)


@dataclasses.dataclass(frozen=True)
class VDNConfig:
    num_envs: int = 64
    num_steps: int = 2  # rollout length per update
    total_env_steps: int = 300_000
    buffer_size: int = 50_000  # time steps over all envs (buffer_size // num_envs per env)
    batch_size: int = 32  # sampled sequences per gradient step
    sample_sequence_length: int = 20  # >= 2 x the longest episode keeps >= 1 whole episode per sequence
    burn_in: Optional[int] = None  # None: train only steps whose episode starts in the sequence (see docstring)
    learning_starts: int = 2_000  # env steps (all envs) before the first gradient step
    num_learner_updates: int = 1  # gradient steps per rollout
    optimizer: str = "adam"  # adam | rmsprop (PyMARL: RMSprop, alpha 0.99, eps 1e-5)
    lr: float = 1e-3  # PyMARL: 5e-4; 1e-3 learns LBF faster here (Adam)
    gamma: float = 0.99
    max_grad_norm: float = 10.0  # PyMARL grad_norm_clip
    target_update_interval: int = 20  # gradient steps between target updates (PyMARL: 200 episodes)
    tau: float = 1.0  # 1: hard copy; < 1: Polyak averaging at each target update
    double_q: bool = True
    td_lambda: float = 0.0  # 0: one-step targets (PyMARL); > 0: TD(lambda) over the sequence (pymarl2: 0.6)
    epsilon_start: float = 1.0
    epsilon_finish: float = 0.05
    epsilon_anneal_steps: int = 30_000  # env steps (all envs); PyMARL: 50_000
    team_reward: str = "mean"  # mean | sum of the controlled agents' rewards
    hidden: Tuple[int, ...] = (64, 64, 64)  # MLP before the GRU; the GRU has hidden[-1] units
    head_hidden: Tuple[int, ...] = (64, 64)
    activation: str = "relu"
    obs_last_action: bool = True  # one-hot of the agent's previous action in its input
    obs_agent_id: bool = True  # one-hot of the agent's index among controlled_agents in its input
    num_heads: int = 1
    head: int = 0  # the head that acts and is trained
    controlled_agents: Optional[Tuple[str, ...]] = None  # default: all agents

    def __post_init__(self):
        choices = {"optimizer": ("adam", "rmsprop"), "team_reward": ("mean", "sum")}
        for field, valid in choices.items():
            if getattr(self, field) not in valid:
                raise ValueError(f"algo.{field}={getattr(self, field)!r}; choose one of {', '.join(valid)}")
        if not 0 <= self.head < self.num_heads:
            raise ValueError(f"algo.head={self.head} must lie in [0, algo.num_heads={self.num_heads})")
        if self.sample_sequence_length < 2:
            raise ValueError(f"algo.sample_sequence_length={self.sample_sequence_length} must be >= 2")
        if self.buffer_size // self.num_envs < self.sample_sequence_length:
            raise ValueError(
                f"algo.buffer_size={self.buffer_size} holds {self.buffer_size // self.num_envs} steps per env, "
                f"fewer than algo.sample_sequence_length={self.sample_sequence_length}"
            )
        if not 0 < self.tau <= 1:
            raise ValueError(f"algo.tau={self.tau} must lie in (0, 1]")


class Step(struct.PyTreeNode):
    """One time step of one environment, as stored in the buffer (fields ``[A, ...]`` or scalars)."""

    x: jax.Array  # [A, D] network input (obs, last action, agent id)
    avail: jax.Array  # [A, n] legal actions
    action: jax.Array  # [A]
    reward: jax.Array  # [] team reward
    done: jax.Array  # [] the episode ended with this step
    start: jax.Array  # [] x is the first observation of an episode


class RunnerState(struct.PyTreeNode):
    params: dict
    target_params: dict
    opt_state: Any
    buffer: Any  # flashbax TrajectoryBufferState, experience [E, buffer_size // E, ...]
    env_state: Any  # batched over E
    obs: dict  # agent -> [E, ...]
    start: jax.Array  # [E] true where obs is the first of an episode
    last_action: jax.Array  # [E, A]
    hidden: jax.Array  # [E * A, H] (env-major)
    partner_params: Any
    partner_carry: Any
    key: jax.Array
    update: jax.Array  # updates (rollouts) done
    grad_steps: jax.Array  # gradient steps done


# --- pieces shared by the trainer and make_policy --------------------------


def q_network(cfg: VDNConfig, action_dim: int) -> QNetwork:
    return QNetwork(action_dim, cfg.hidden, cfg.head_hidden, cfg.num_heads, cfg.activation)


def agent_inputs(cfg: VDNConfig, obs, last_action, start, agent_ids, action_dim: int):
    """Network input ``[E, A, D]`` from stacked obs ``[E, A, obs]``, ``last_action [E, A]``, ``start [E]``."""
    parts = [obs.reshape(obs.shape[:2] + (-1,)).astype(jnp.float32)]
    if cfg.obs_last_action:
        parts.append(jax.nn.one_hot(last_action, action_dim) * (1.0 - start[:, None, None]))
    if cfg.obs_agent_id:
        parts.append(jnp.broadcast_to(agent_ids, obs.shape[:2] + agent_ids.shape[-1:]))
    return jnp.concatenate(parts, axis=-1)


def masked_q(q, avail):
    return jnp.where(avail, q, NEG)


def epsilon_greedy(key, q, avail, epsilon):
    """Greedy legal action, or with probability ``epsilon`` a uniformly random legal one."""
    k_explore, k_random = jax.random.split(key)
    greedy = jnp.argmax(masked_q(q, avail), axis=-1)
    random = jax.random.categorical(k_random, jnp.where(avail, 0.0, NEG))
    explore = jax.random.uniform(k_explore, greedy.shape) < epsilon
    return jnp.where(explore, random, greedy).astype(jnp.int32)


def _agents_and_dims(cfg: VDNConfig, env):
    agents = tuple(cfg.controlled_agents or env.agents)
    unknown = sorted(set(agents) - set(env.agents))
    if unknown:
        raise ValueError(f"algo.controlled_agents has {unknown}, not agents of {env.name}: {env.agents}")
    obs_space, act_space = env.observation_space(agents[0]), env.action_space(agents[0])
    if not hasattr(act_space, "n"):
        raise ValueError(f"VDN needs discrete actions; {agents[0]} of {env.name} has {act_space}")
    for a in agents:
        if env.observation_space(a).shape != obs_space.shape or getattr(env.action_space(a), "n", None) != act_space.n:
            raise ValueError(f"parameter sharing needs identical spaces; {a} differs from {agents[0]}")
    return agents, act_space.n


def make_trainer(
    cfg: VDNConfig,
    env,
    updates_per_chunk: int,
    partner: FrozenPolicy | None = None,
    partner_params: Any = None,
    init_params: Any = None,
    anchor_params: Any = None,
    extractor_l2: float = 0.0,
) -> Trainer:
    """Trainer of ``cfg`` on ``env``; uncontrolled agents act through ``partner`` with ``partner_params``.

    ``init_params`` starts the Q-network from given parameters (a previous SemDiv agent) instead of
    a fresh initialisation. With ``anchor_params`` and ``extractor_l2 > 0`` the loss adds
    ``extractor_l2 * ||torso - anchor torso||^2`` over the shared MLP+GRU feature extractor
    (SemDiv Eq. 4: keeps what was learned for earlier teammates while a new head is trained).
    """
    if extractor_l2 > 0 and anchor_params is None:
        raise ValueError("extractor_l2 > 0 needs anchor_params (the feature extractor to stay close to)")
    env = LogWrapper(env)
    agents, action_dim = _agents_and_dims(cfg, env)
    others = tuple(a for a in env.agents if a not in agents)
    if others and (partner is None or set(partner.agents) != set(others)):
        raise ValueError(f"agents {list(others)} are not controlled: give a FrozenPolicy acting for exactly them")
    num_agents, num_envs = len(agents), cfg.num_envs
    agent_index = jnp.asarray([env.agents.index(a) for a in agents])
    agent_ids = jnp.eye(num_agents)
    width = cfg.hidden[-1]

    network = q_network(cfg, action_dim)
    steps_per_update = num_envs * cfg.num_steps
    num_updates = max(1, -(-cfg.total_env_steps // steps_per_update))
    num_updates = -(-num_updates // updates_per_chunk) * updates_per_chunk

    shards = distributed.num_shards()
    if num_envs % shards or cfg.batch_size % shards:
        raise ValueError(
            f"algo.num_envs={num_envs} and algo.batch_size={cfg.batch_size} must be multiples of {shards} devices"
        )
    min_length = max(cfg.sample_sequence_length, -(-cfg.learning_starts // num_envs))
    buffer = fbx.make_trajectory_buffer(
        add_batch_size=num_envs,
        sample_batch_size=cfg.batch_size // shards,
        sample_sequence_length=cfg.sample_sequence_length,
        period=1,
        min_length_time_axis=min(min_length, cfg.buffer_size // num_envs),
        max_length_time_axis=cfg.buffer_size // num_envs,
    )

    if cfg.optimizer == "adam":
        base = optax.adam(cfg.lr, eps=1e-5)
    else:
        base = optax.rmsprop(cfg.lr, decay=0.99, eps=1e-5)
    optimiser = optax.chain(optax.clip_by_global_norm(cfg.max_grad_norm), base)

    def epsilon_at(update):
        frac = jnp.minimum(update * steps_per_update / max(cfg.epsilon_anneal_steps, 1), 1.0)
        return cfg.epsilon_start + frac * (cfg.epsilon_finish - cfg.epsilon_start)

    # --- per-step helpers ------------------------------------------------

    def stack_obs(obs):  # agent dict of [E, ...] -> [E, A, ...]
        return jnp.stack([obs[a] for a in agents], axis=1)

    def avail_actions(env_state):  # [E, A, n]
        avail = jax.vmap(env.get_avail_actions)(env_state)
        return jnp.stack([avail[a] for a in agents], axis=1)

    def team_reward(rewards):
        r = jnp.stack([rewards[a] for a in agents], axis=1).astype(jnp.float32)
        return r.mean(-1) if cfg.team_reward == "mean" else r.sum(-1)

    # --- init ------------------------------------------------------------

    def init(key):
        key, k_net, k_env = jax.random.split(key, 3)
        obs, env_state = jax.vmap(env.reset)(jax.random.split(k_env, num_envs))
        start = jnp.ones((num_envs,), bool)
        last_action = jnp.zeros((num_envs, num_agents), jnp.int32)
        x = agent_inputs(cfg, stack_obs(obs), last_action, start, agent_ids, action_dim)
        hidden = ScannedGRU.initial_state(num_envs * num_agents, width)
        if init_params is None:
            params = network.init(k_net, hidden, x.reshape(1, num_envs * num_agents, -1), jnp.repeat(start, num_agents)[None])
        else:
            params = init_params
        example = Step(
            x=x[0], avail=avail_actions(env_state)[0], action=last_action[0],
            reward=jnp.float32(0), done=jnp.bool_(False), start=jnp.bool_(True),
        )
        return RunnerState(
            params=params,
            target_params=params,
            opt_state=optimiser.init(params),
            buffer=buffer.init(example),
            env_state=env_state,
            obs=obs,
            start=start,
            last_action=last_action,
            hidden=hidden,
            partner_params=partner_params,
            partner_carry=partner.init_carry(num_envs) if partner else (),
            key=key,
            update=jnp.int32(0),
            grad_steps=jnp.int32(0),
        )

    # --- rollout ---------------------------------------------------------

    def env_step(runner, epsilon):
        key, k_act, k_partner, k_env = jax.random.split(runner.key, 4)
        x = agent_inputs(cfg, stack_obs(runner.obs), runner.last_action, runner.start, agent_ids, action_dim)
        avail = avail_actions(runner.env_state)
        hidden, q = network.apply(
            runner.params, runner.hidden, x.reshape(1, num_envs * num_agents, -1),
            jnp.repeat(runner.start, num_agents)[None], cfg.head,
        )
        action = epsilon_greedy(k_act, q[0].reshape(num_envs, num_agents, -1), avail, epsilon)
        actions = {a: action[:, i] for i, a in enumerate(agents)}
        partner_carry = runner.partner_carry
        if partner is not None:
            partner_carry, partner_actions = partner.act(
                runner.partner_params, partner_carry, runner.obs, runner.start, k_partner, runner.env_state.env_state
            )
            actions.update(partner_actions)
        obs, env_state, rewards, dones, infos = jax.vmap(env.step)(
            jax.random.split(k_env, num_envs), runner.env_state, actions
        )
        done = dones["__all__"]
        step = Step(x=x, avail=avail, action=action, reward=team_reward(rewards), done=done, start=runner.start)
        info = {
            "returned_episode": infos["returned_episode"],
            "return": infos["returned_episode_returns"][:, agent_index].mean(-1),
            "length": infos["returned_episode_length"],
            "success": infos["returned_episode_success"],
        }
        runner = runner.replace(
            env_state=env_state, obs=obs, start=done, last_action=action, hidden=hidden,
            partner_carry=partner_carry, key=key,
        )
        return runner, (step, info)

    # --- learning --------------------------------------------------------

    def sample(buffer_state, key):
        """``batch_size`` sequences ``[B, L, ...]``, each device drawing from its own environments."""
        def split(x):
            return x.reshape((shards, -1) + x.shape[1:])

        local = buffer_state.replace(experience=jax.tree.map(split, buffer_state.experience))
        axes = buffer_state.replace(
            experience=jax.tree.map(lambda _: 0, buffer_state.experience), current_index=None, is_full=None
        )
        seqs = jax.vmap(buffer.sample, in_axes=(axes, 0))(local, jax.random.split(key, shards)).experience
        return jax.tree.map(lambda x: x.reshape((-1,) + x.shape[2:]), seqs)

    def loss_fn(params, target_params, seq):
        """Masked mean squared TD error of ``Q_tot`` on sequences ``seq`` (fields ``[B, L, ...]``)."""
        batch, length = seq.done.shape
        time_major = lambda x: x.swapaxes(0, 1)  # noqa: E731
        x = time_major(seq.x).reshape(length, batch * num_agents, -1)
        starts = jnp.repeat(time_major(seq.start), num_agents, axis=1)
        h0 = ScannedGRU.initial_state(batch * num_agents, width)
        _, q = network.apply(params, h0, x, starts, cfg.head)
        _, q_target = network.apply(target_params, h0, x, starts, cfg.head)
        q, q_target = (v.reshape(length, batch, num_agents, -1) for v in (q, q_target))
        avail, action = time_major(seq.avail), time_major(seq.action)
        chosen = jnp.take_along_axis(q, action[..., None], axis=-1)[..., 0].sum(-1)  # [L, B] Q_tot
        if cfg.double_q:
            best = jnp.argmax(masked_q(jax.lax.stop_gradient(q), avail), axis=-1)
            next_q = jnp.take_along_axis(q_target, best[..., None], axis=-1)[..., 0]
        else:
            next_q = masked_q(q_target, avail).max(-1)
        next_q = next_q.sum(-1)  # [L, B] target Q_tot
        reward, done = time_major(seq.reward), time_major(seq.done).astype(jnp.float32)
        # TD(lambda) targets, backwards over the sequence (lambda = 0: the one-step target).
        def backward(ret, t):
            r, d, v = t
            ret = r + cfg.gamma * (1.0 - d) * ((1.0 - cfg.td_lambda) * v + cfg.td_lambda * ret)
            return ret, ret

        _, target = jax.lax.scan(backward, next_q[-1], (reward[:-1], done[:-1], next_q[1:]), reverse=True)
        td = chosen[:-1] - jax.lax.stop_gradient(target)
        # Train only where the GRU state is exact: the step's episode started inside the sequence.
        valid = jnp.cumsum(time_major(seq.start), axis=0) > 0
        if cfg.burn_in is not None:
            valid = valid | (jnp.arange(length) >= cfg.burn_in)[:, None]
        mask = valid[:-1].astype(jnp.float32)
        count = jnp.maximum(mask.sum(), 1.0)
        loss = (jnp.square(td) * mask).sum() / count
        if extractor_l2 > 0:
            drift = jax.tree.map(lambda p, a: jnp.sum(jnp.square(p - a)), params["params"]["torso"],
                                 anchor_params["params"]["torso"])
            loss = loss + extractor_l2 * sum(jax.tree.leaves(drift))
        return loss, {"q_mean": (chosen[:-1] * mask).sum() / count}

    def learn(carry, key):
        params, target_params, opt_state, grad_steps, buffer_state = carry

        def step(_):
            seq = sample(buffer_state, key)
            (loss, aux), grads = jax.value_and_grad(loss_fn, has_aux=True)(params, target_params, seq)
            updates, new_opt_state = optimiser.update(grads, opt_state, params)
            new_params = optax.apply_updates(params, updates)
            steps = grad_steps + 1
            new_target = jax.tree.map(
                lambda t, p: jnp.where(steps % cfg.target_update_interval == 0, cfg.tau * p + (1 - cfg.tau) * t, t),
                target_params, new_params,
            )
            stats = {"loss": loss, "q_mean": aux["q_mean"], "grad_norm": optax.global_norm(grads)}
            return (new_params, new_target, new_opt_state, steps), stats

        def skip(_):
            nan = jnp.float32(jnp.nan)
            return (params, target_params, opt_state, grad_steps), {"loss": nan, "q_mean": nan, "grad_norm": nan}

        out, stats = jax.lax.cond(buffer.can_sample(buffer_state), step, skip, None)
        return (*out, buffer_state), stats

    def update(runner, _):
        epsilon = epsilon_at(runner.update)
        runner, (traj, info) = jax.lax.scan(lambda r, _: env_step(r, epsilon), runner, None, cfg.num_steps)
        # Time-major [T, E, ...] -> the buffer's env-major [E, T, ...].
        buffer_state = buffer.add(runner.buffer, jax.tree.map(lambda x: x.swapaxes(0, 1), traj))
        key, k_learn = jax.random.split(runner.key)
        carry = (runner.params, runner.target_params, runner.opt_state, runner.grad_steps, buffer_state)
        (params, target_params, opt_state, grad_steps, _), stats = jax.lax.scan(
            learn, carry, jax.random.split(k_learn, cfg.num_learner_updates)
        )
        runner = runner.replace(
            params=params, target_params=target_params, opt_state=opt_state, buffer=buffer_state,
            key=key, update=runner.update + 1, grad_steps=grad_steps,
        )
        finished = info["returned_episode"]
        count = finished.sum()
        episode_mean = lambda x: jnp.where(count > 0, (x * finished).sum() / jnp.maximum(count, 1), jnp.nan)  # noqa: E731
        metrics = {k: v.mean() for k, v in stats.items()}
        metrics.update(
            {
                "return": episode_mean(info["return"]),
                "success": episode_mean(info["success"].astype(jnp.float32)),
                "episode_length": episode_mean(info["length"].astype(jnp.float32)),
                "episodes": count.astype(jnp.float32),
                "epsilon": epsilon,
            }
        )
        return runner, metrics

    def chunk(runner):
        return jax.lax.scan(update, runner, None, updates_per_chunk)

    def batch_axes(runner):
        def is_batched(x):
            return hasattr(x, "shape") and x.ndim > 0 and x.shape[0] in (num_envs, num_envs * num_agents)

        flags = jax.tree.map(lambda _: False, runner)
        return flags.replace(
            buffer=flags.buffer.replace(experience=jax.tree.map(lambda _: True, runner.buffer.experience)),
            env_state=jax.tree.map(lambda _: True, runner.env_state),
            obs=jax.tree.map(lambda _: True, runner.obs),
            start=True,
            last_action=True,
            hidden=True,
            partner_carry=jax.tree.map(is_batched, runner.partner_carry),
        )

    return Trainer(
        init=init,
        chunk=chunk,
        num_updates=num_updates,
        env_steps_per_update=steps_per_update,
        batch_axes=batch_axes,
    )


def make_policy(cfg: VDNConfig, env, agents=None, epsilon: float = 0.0, deterministic: bool | None = None) -> FrozenPolicy:
    """The trained Q-network as a greedy (``epsilon=0``) or epsilon-greedy FrozenPolicy for ``agents``.

    ``deterministic=True`` (``algos.evaluate --deterministic``) forces the greedy policy.

    ``params`` = ``state.params`` of a :func:`make_trainer` state; ``agents``
    (default: the controlled agents) may be any subset of the agents it was
    trained for, each keeping its training agent id.
    """
    if deterministic:
        epsilon = 0.0
    trained, action_dim = _agents_and_dims(cfg, env)
    agents = tuple(agents or trained)
    if not set(agents) <= set(trained):
        raise ValueError(f"agents {list(agents)} must be among the trained agents {list(trained)}")
    network = q_network(cfg, action_dim)
    agent_ids = jnp.eye(len(trained))[jnp.asarray([trained.index(a) for a in agents])]
    n, width = len(agents), cfg.hidden[-1]

    def init_carry(num_envs):
        return ScannedGRU.initial_state(num_envs * n, width), jnp.zeros((num_envs, n), jnp.int32)

    def act(params, carry, obs, done, key, state):
        hidden, last_action = carry
        num_envs = done.shape[0]
        x = agent_inputs(cfg, jnp.stack([obs[a] for a in agents], axis=1), last_action, done, agent_ids, action_dim)
        masks = jax.vmap(env.get_avail_actions)(state)
        avail = jnp.stack([masks[a] for a in agents], axis=1)
        hidden, q = network.apply(params, hidden, x.reshape(1, num_envs * n, -1), jnp.repeat(done, n)[None], cfg.head)
        action = epsilon_greedy(key, q[0].reshape(num_envs, n, -1), avail, epsilon)
        return (hidden, action), {a: action[:, i] for i, a in enumerate(agents)}

    return FrozenPolicy(agents, act, init_carry, name="vdn")


SCHEMA = VDNConfig


def policy_params(state: RunnerState):
    """The parameters :func:`make_policy` needs, from a (per-seed) training state."""
    return state.params


def build(run_cfg) -> Trainer:
    env = jaxmarl_sem.make(run_cfg.env_name, **run_cfg.env_kwargs)
    return make_trainer(run_cfg.algo, env, run_cfg.logging.updates_per_chunk)


def main(argv=None):
    from jaxmarl_sem.cli import run_cli

    return run_cli(CONFIG_DIR, "vdn", VDNConfig, build, argv, module="algos.vdn")


if __name__ == "__main__":
    main()
