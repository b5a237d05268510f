"""MADDPG (algos/maddpg.py) on the CUT game: communication is learned, the hand-made baselines, policies, config.

The learning tests use the CUT env with 2 robots x 2 targets and ``delta=0.005``
instead of the default 0.02. Movement policies only see target offsets and
symbols (no velocity) and the env's motion is undamped, so a memoryless policy
cannot brake; with the default 0.02 the best such policy is barely better than
not moving at all and knowing the own target is worth little. With 0.005 a
robot that knows its target gets clearly closer to it within the 25 steps
(hand-written memoryless policies, team return over 2000 episodes: accelerate
towards the own target about -45, towards the middle of the two targets about
-52.5, not moving -67.4).

They also use ``critic_input="global"`` (the env's global state, velocities
included, rather than the observations, which leave out the velocities and
learn far more slowly) and ``actor_lr=2e-3``: with the paper's 1e-2 every
hidden ReLU of the communication actors (two distinct inputs each) dies within
a few hundred steps and no symbol is ever learned; 1e-3 learns them too slowly
for this budget.

Wall time, measured twice on 2 CPU cores shared with other jobs (load about
3.3): the whole file 237 s and 255 s (the communication test 136-140 s, the
Opt/NoComm test 65-79 s, the rest 34 s).
"""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxmarl_sem
from algos import maddpg
from algos.evaluate import evaluate
from algos.maddpg import MADDPGConfig, handmade_comm_policy, make_policy, make_trainer, policy_params
from jaxmarl_sem.config import ConfigError, load_config
from jaxmarl_sem.run import Checkpoints

SEEDS = 2
VALIDATION_EPISODES = 500
# 8 gradient steps (batch 512) per update of 32 episodes = 800 transitions: the original MADDPG's ratio.
LEARN = MADDPGConfig(num_envs=32, num_steps=25, actor_lr=2e-3, critic_input="global")
UPDATES_PER_CHUNK = 25


def cut(vocab_size, **kwargs):
    return jaxmarl_sem.make("cut", n_robots=2, n_targets=2, vocab_size=vocab_size, delta=0.005, **kwargs)


def train(cfg, env):
    """Train ``SEEDS`` vmapped seeds; ``(state, team_return [seeds, updates], validation team return [seeds])``."""
    trainer = make_trainer(cfg, env, UPDATES_PER_CHUNK)
    chunk = jax.jit(jax.vmap(trainer.chunk))
    state = jax.jit(jax.vmap(trainer.init))(jax.random.split(jax.random.PRNGKey(0), SEEDS))
    curve = []
    for _ in range(trainer.num_updates // UPDATES_PER_CHUNK):
        state, metrics = chunk(state)
        curve.append(np.asarray(metrics["team_return"]))
    policy = make_policy(cfg, env)
    partner = handmade_comm_policy(env, cfg.handmade_comm) if cfg.handmade_comm else None
    # The same validation episodes (same key) for every run; "return" is the mean over the agents
    # the policy plays, and in CUT the team return is num_agents times that mean.
    validate = jax.jit(jax.vmap(lambda p: evaluate(env, policy, p, VALIDATION_EPISODES, jax.random.PRNGKey(7),
                                                   partner=partner)))
    validation = np.asarray(validate(policy_params(state))["return"]) * env.num_agents
    return state, np.concatenate(curve, axis=1), validation


def comm_symbols(cfg, params, vocab_size):
    """Greedy symbol of each comm agent for known target 0 and 1: ``[seeds, agents, 2]``."""
    actor = maddpg.MLPHead(cfg.actor_hidden, vocab_size + 1, cfg.activation)
    obs = jnp.stack([
        jnp.stack([jnp.concatenate([jax.nn.one_hot(1 - i, 2), jax.nn.one_hot(t, 2)]) for t in range(2)])
        for i in range(2)
    ])  # [agents, 2, 4]: comm_i knows the other robot's target t
    logits = jax.vmap(jax.vmap(actor.apply))(params["comm"], jnp.broadcast_to(obs, (SEEDS,) + obs.shape))
    return np.asarray(jnp.argmax(logits, -1))


def check_actions(env, policy, actions, num_envs):
    assert set(actions) == set(policy.agents)
    for agent, action in actions.items():
        assert action.shape == (num_envs,) and action.dtype == jnp.int32
        assert bool(jnp.all((action >= 0) & (action < env.action_space(agent).n))), (agent, action)


def test_learned_communication_beats_no_vocabulary():
    cfg = dataclasses.replace(LEARN, total_episodes=9600)  # 300 updates, 2400 gradient steps
    state, curve_w4, val_w4 = train(cfg, cut(4))
    env_w0 = cut(0)
    state_w0, curve_w0, val_w0 = train(cfg, env_w0)
    late_w4, late_w0 = curve_w4[:, -30:].mean(), curve_w0[:, -30:].mean()
    print(f"|W|=4: validation {val_w4}, late training {late_w4:.1f}; |W|=0: validation {val_w0}, late {late_w0:.1f}")
    assert np.isfinite(curve_w4).all() and np.isfinite(curve_w0).all()
    # Both learned to move (not moving scores about -67, the untrained policy about -70).
    assert val_w0.mean() > -58 and val_w4.mean() > -58
    # Communication: clearly better on the same validation episodes, and while training.
    assert val_w4.mean() > val_w0.mean() + 3.0
    assert late_w4 > late_w0 + 3.0
    # The symbols carry the association: in every seed some comm agent names the two targets differently.
    symbols = comm_symbols(cfg, policy_params(state), 4)
    assert (symbols[:, :, 0] != symbols[:, :, 1]).any(axis=1).all(), symbols
    # |W| = 0: the comm agents' single action is the empty symbol.
    seed0 = jax.tree.map(lambda x: x[0], state_w0)
    policy = make_policy(cfg, env_w0, deterministic=False)
    _, actions = policy.act(policy_params(seed0), (), seed0.obs, seed0.episode_start, jax.random.PRNGKey(1), None)
    check_actions(env_w0, policy, actions, cfg.num_envs)
    assert all(bool(jnp.all(actions[a] == 0)) for a in env_w0.comm_agents)


def test_opt_communication_baseline_beats_nocomm():
    cfg = dataclasses.replace(LEARN, total_episodes=6400)  # 200 updates, 1600 gradient steps
    opt_state, _, val_opt = train(dataclasses.replace(cfg, handmade_comm="opt"), cut(4))
    nocomm_state, _, val_nocomm = train(dataclasses.replace(cfg, handmade_comm="nocomm"), cut(4))
    print(f"Opt: validation {val_opt}; NoComm: validation {val_nocomm}")
    # Only the movement agents were learned.
    assert set(opt_state.params["actor"]) == {"move"} and set(nocomm_state.params["critic"]) == {"move"}
    assert val_opt.mean() > val_nocomm.mean() + 2.5


SMALL = MADDPGConfig(num_envs=8, total_episodes=32, batch_size=32, learning_starts=400)


@pytest.fixture(scope="module")
def small():
    """3 robots x 2 targets: a trainer (4 updates in 2 chunks of 2), its jitted chunk and the state after 1 chunk."""
    env = jaxmarl_sem.make("cut", n_robots=3, n_targets=2, vocab_size=4)
    trainer = make_trainer(SMALL, env, updates_per_chunk=2)
    chunk = jax.jit(jax.vmap(trainer.chunk))
    state, metrics = chunk(jax.jit(jax.vmap(trainer.init))(jax.random.split(jax.random.PRNGKey(0), 2)))
    return env, trainer, chunk, state, metrics


def test_make_policy_returns_valid_actions(small):
    env, _, _, state, metrics = small
    # The first update only collected (200 of the 400 transitions needed), the second learned.
    assert np.isnan(np.asarray(metrics["critic_loss"][:, 0])).all()
    assert all(np.isfinite(np.asarray(metrics[k][:, 1])).all() for k in ("actor_loss", "critic_loss", "q_mean"))
    assert (np.asarray(metrics["episodes"]) == 8).all()
    state = jax.tree.map(lambda x: x[0], state)  # seed 0
    params = policy_params(state)
    for deterministic in (True, False):
        for agents in (None, ("comm_1", "move_0")):
            policy = make_policy(SMALL, env, agents=agents, deterministic=deterministic)
            _, actions = policy.act(params, policy.init_carry(8), state.obs, state.episode_start,
                                    jax.random.PRNGKey(1), state.env_state.env_state)
            check_actions(env, policy, actions, 8)
            assert set(policy.agents) == set(agents or env.agents)
    greedy = make_policy(SMALL, env)
    again = [greedy.act(params, (), state.obs, state.episode_start, jax.random.PRNGKey(k), None)[1] for k in (2, 3)]
    assert all(bool(jnp.all(again[0][a] == again[1][a])) for a in env.agents), "deterministic means key-independent"
    with pytest.raises(ValueError, match="no trained actor"):
        make_policy(dataclasses.replace(SMALL, controlled_agents=("move_0",)), env, agents=("comm_0",))


def test_handmade_comm_policies():
    env = jaxmarl_sem.make("cut", n_robots=2, n_targets=2, vocab_size=4)
    obs, state = jax.vmap(env.reset)(jax.random.split(jax.random.PRNGKey(0), 16))
    _, opt = handmade_comm_policy(env, "opt").act(None, (), obs, None, None, state)
    expected = 1 + state.known_robot * 2 + state.known_target
    assert set(opt) == {"comm_0", "comm_1"}
    assert all(bool(jnp.all(opt[f"comm_{i}"] == expected[:, i])) for i in range(2))
    _, nocomm = handmade_comm_policy(env, "nocomm").act(None, (), obs, None, None, state)
    assert all(bool(jnp.all(v == 0)) for v in nocomm.values())
    with pytest.raises(ValueError, match="vocab_size >= n_robots \\* n_targets"):
        handmade_comm_policy(jaxmarl_sem.make("cut", vocab_size=3), "opt")
    with pytest.raises(ValueError, match="kind="):
        handmade_comm_policy(env, "best")


def test_checkpoint_round_trip_resumes_exactly(small, tmp_path):
    _, _, chunk, state, _ = small
    checkpoints = Checkpoints(tmp_path / "checkpoints", keep=1)
    checkpoints.save(2, state, {"updates": 2})
    restored, meta = checkpoints.restore(2, state)
    checkpoints.close()
    assert meta["updates"] == 2 and jax.tree.structure(restored) == jax.tree.structure(state)
    uninterrupted = chunk(state)
    resumed = chunk(jax.tree.map(lambda x: jnp.asarray(np.asarray(x)), restored))  # host copy: no recompile
    for a, b in zip(jax.tree.leaves(uninterrupted), jax.tree.leaves(resumed)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert bool(resumed[0].buffer.is_full.all())  # capacity = the run's 4 x 8 x 25 transitions


def test_config_loading():
    cfg = load_config(maddpg.CONFIG_DIR, "maddpg", ["env=cut", "env.vocab_size=9"], MADDPGConfig)
    assert cfg.algo_name == "maddpg" and cfg.env_name == "cut" and cfg.env_kwargs["vocab_size"] == 9
    algo = cfg.algo
    assert isinstance(algo, MADDPGConfig)
    # The CUT paper's Table 1 and section 4.2.
    assert (algo.batch_size, algo.buffer_size, algo.gamma, algo.max_grad_norm) == (512, 1_000_000, 0.95, 0.5)
    assert (algo.actor_lr, algo.critic_lr, algo.actor_hidden, algo.critic_hidden) == (1e-2, 1e-2, (64, 64), (64, 64))
    assert (algo.total_episodes, algo.activation, algo.controlled_agents) == (20_000, "relu", None)
    trainer = maddpg.build(cfg)
    assert trainer.env_steps_per_update == 32 * 25
    assert trainer.num_updates * trainer.env_steps_per_update >= 20_000 * 25
    override = load_config(maddpg.CONFIG_DIR, "maddpg", ["algo.handmade_comm=opt", "algo.total_episodes=64",
                                                         "algo.controlled_agents=[move_0,move_1]"], MADDPGConfig)
    assert override.algo.controlled_agents == ("move_0", "move_1") and override.algo.handmade_comm == "opt"
    with pytest.raises(ConfigError, match="batch_sise"):
        load_config(maddpg.CONFIG_DIR, "maddpg", ["algo.batch_sise=3"], MADDPGConfig)
    with pytest.raises(ValueError, match="handmade_comm"):
        MADDPGConfig(handmade_comm="perfect")
