"""VDN (algos/vdn.py): learning on SemDiv LBF, training against a frozen partner, policies, config, host loop.

The learning tests train on the CPU with small fixed budgets (measured: every one
of 8 seeds reaches greedy success 1.0 on LBF within ~154k env steps with these
hyper-parameters), vmapping two seeds in one program.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxmarl_sem
from algos import vdn
from algos.vdn import VDNConfig, make_policy, make_trainer
from envs.lbf import DOWN, LEFT, LOAD, RIGHT, UP
from jaxmarl_sem.config import load_config
from jaxmarl_sem.policy import FrozenPolicy

UPDATES_PER_CHUNK = 160  # 160 updates x 64 envs x 2 steps = 20,480 env steps per chunk
METRICS = ("return", "success", "episode_length", "loss", "epsilon", "q_mean")


def evaluate(env, policies, key, num_envs=512):
    """Success rate of the first episode of ``num_envs`` envs; ``policies`` = [(FrozenPolicy, params)]."""
    k_reset, k_run = jax.random.split(key)
    obs, state = jax.vmap(env.reset)(jax.random.split(k_reset, num_envs))
    carries = tuple(policy.init_carry(num_envs) for policy, _ in policies)
    start = jnp.ones((num_envs,), bool)
    over = jnp.zeros((num_envs,), bool)

    def step(carry, key):
        obs, state, carries, start, over, success = carry
        k_env, *keys = jax.random.split(key, len(policies) + 1)
        actions, new_carries = {}, []
        for (policy, params), c, k in zip(policies, carries, keys):
            c, acts = policy.act(params, c, obs, start, k, state)
            actions.update(acts)
            new_carries.append(c)
        obs, state, _, dones, infos = jax.vmap(env.step)(jax.random.split(k_env, num_envs), state, actions)
        done = dones["__all__"]
        success = success | (done & ~over & infos["success"])
        return (obs, state, tuple(new_carries), done, over | done, success), None

    # Every episode ends within time_limit steps.
    carry = (obs, state, carries, start, over, over)
    carry, _ = jax.lax.scan(step, carry, jax.random.split(k_run, env.time_limit))
    return carry[-1].mean()


def corner_partner(env, agent="agent_1"):
    """Scripted partner: walks next to food ``params`` (an index into env.food_positions) and loads.

    Its carry counts its calls, so the test can check that the trainer used it at every step.
    """
    index = env.agents.index(agent)
    foods = env.food_positions

    def act(params, carry, obs, done, key, state):
        delta = state.agent_pos[:, index] - foods[params]  # [E, 2]
        adjacent = jnp.abs(delta).sum(-1) == 1
        vertical = jnp.abs(delta[:, 0]) >= jnp.abs(delta[:, 1])
        move = jnp.where(vertical, jnp.where(delta[:, 0] > 0, UP, DOWN), jnp.where(delta[:, 1] > 0, LEFT, RIGHT))
        return carry + 1, {agent: jnp.where(adjacent, LOAD, move).astype(jnp.int32)}

    return FrozenPolicy((agent,), act, init_carry=lambda n: jnp.zeros((n,), jnp.int32), name="corner")


def train(trainer, num_seeds=2, seed=0, on_chunk=None):
    """``num_seeds`` vmapped seeds; ``on_chunk(index, state, chunk) -> state`` may replace the state."""
    init = jax.jit(jax.vmap(trainer.init))
    chunk = jax.jit(jax.vmap(trainer.chunk))
    state = init(jax.random.split(jax.random.PRNGKey(seed), num_seeds))
    initial_params = state.params
    history = []
    for c in range(trainer.num_updates // UPDATES_PER_CHUNK):
        if on_chunk is not None:
            state = on_chunk(c, state, chunk)
        state, metrics = chunk(state)
        history.append(jax.device_get(metrics))
    metrics = {k: np.concatenate([m[k] for m in history], axis=1) for k in history[0]}  # [seeds, updates]
    return state, initial_params, metrics


def episode_mean(metrics, key, updates):
    """Mean of ``metrics[key]`` over the episodes that ended in ``updates`` (a slice), all seeds together."""
    values, episodes = metrics[key][:, updates], metrics["episodes"][:, updates]
    return float(np.nansum(values * episodes) / episodes.sum())


def assert_trees_equal(a, b):
    assert jax.tree.structure(a) == jax.tree.structure(b)
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


@pytest.mark.slow
def test_vdn_learns_semdiv_lbf():
    env = jaxmarl_sem.make("lbf")
    cfg = VDNConfig(total_env_steps=8 * UPDATES_PER_CHUNK * 128)  # 163,840 env steps per seed
    trainer = make_trainer(cfg, env, UPDATES_PER_CHUNK)
    assert trainer.env_steps_per_update == 128 and trainer.num_updates == 8 * UPDATES_PER_CHUNK
    state, initial_params, metrics = train(trainer)

    assert set(METRICS) <= set(metrics)
    assert np.isnan(metrics["loss"][:, 0]).all()  # nothing to learn from before learning_starts
    assert np.isfinite(metrics["loss"][:, -100:]).all() and np.isfinite(metrics["q_mean"][:, -100:]).all()
    np.testing.assert_allclose(metrics["epsilon"][:, -1], cfg.epsilon_finish, rtol=1e-6)
    early, late = episode_mean(metrics, "success", slice(0, 40)), episode_mean(metrics, "success", slice(-40, None))
    assert early < 0.05 and late > 0.7, (early, late)  # epsilon ~ 1 at first, 0.05 at the end

    greedy = make_policy(cfg, env)
    assert greedy.agents == tuple(env.agents)
    score = jax.jit(jax.vmap(lambda p: evaluate(env, [(greedy, p)], jax.random.PRNGKey(7))))
    before, after = np.asarray(score(initial_params)), np.asarray(score(state.params))
    assert (before < 0.1).all(), before
    assert (after >= 0.9).all(), after


@pytest.mark.slow
def test_vdn_trains_one_agent_against_a_frozen_partner(tmp_path):
    """agent_0 learns to meet a scripted agent_1; halfway, the state goes through an orbax checkpoint."""
    from jaxmarl_sem.run import Checkpoints

    env = jaxmarl_sem.make("lbf")
    cfg = VDNConfig(total_env_steps=4 * UPDATES_PER_CHUNK * 128, controlled_agents=("agent_0",))
    partner = corner_partner(env)
    with pytest.raises(ValueError, match="not controlled"):
        make_trainer(cfg, env, UPDATES_PER_CHUNK)
    trainer = make_trainer(cfg, env, UPDATES_PER_CHUNK, partner=partner, partner_params=jnp.int32(0))

    def checkpoint_roundtrip(index, state, chunk):
        if index != 2:
            return state
        checkpoints = Checkpoints(tmp_path / "checkpoints", keep=1)
        checkpoints.save(index, state, {"updates": index})
        restored, meta = checkpoints.restore(index, state)
        checkpoints.close()
        assert meta == {"updates": index}
        # Resuming from the checkpoint continues exactly as the uninterrupted run (the buffer included).
        assert_trees_equal(chunk(restored), chunk(state))
        return restored

    state, _, metrics = train(trainer, on_chunk=checkpoint_roundtrip)

    # agent_1 acted through the partner at every step (its carry counts calls), with the given parameters.
    np.testing.assert_array_equal(state.partner_carry, trainer.num_updates * cfg.num_steps)
    np.testing.assert_array_equal(state.partner_params, 0)
    early, late = episode_mean(metrics, "success", slice(0, 40)), episode_mean(metrics, "success", slice(-40, None))
    assert early < 0.2 and late > 0.7, (early, late)  # from a random agent_0 to an epsilon-greedy trained one

    # agent_0 learnt to meet the partner at the top-left food: it fails when the partner goes elsewhere.
    agent_0 = make_policy(cfg, env)
    assert agent_0.agents == ("agent_0",)

    def score(params, corner):
        return evaluate(env, [(agent_0, params), (partner, corner)], jax.random.PRNGKey(7))

    score = jax.jit(jax.vmap(score, in_axes=(0, None)))
    top_left, bottom_right = np.asarray(score(state.params, 0)), np.asarray(score(state.params, 3))
    assert (top_left >= 0.8).all(), top_left
    assert (bottom_right < 0.3).all(), bottom_right


def test_make_policy_acts_legally():
    env = jaxmarl_sem.make("lbf")
    cfg = VDNConfig(num_envs=8, buffer_size=1024)
    params = jax.jit(make_trainer(cfg, env, 1).init)(jax.random.PRNGKey(0)).params  # untrained
    num_envs = 256

    @jax.jit
    def legal_fraction(key, epsilon):
        policy = make_policy(cfg, env, epsilon=epsilon)
        k_reset, k_run = jax.random.split(key)
        obs, state = jax.vmap(env.reset)(jax.random.split(k_reset, num_envs))

        def step(carry, key):
            obs, state, policy_carry, start = carry
            k_act, k_env = jax.random.split(key)
            policy_carry, actions = policy.act(params, policy_carry, obs, start, k_act, state)
            avail = jax.vmap(env.get_avail_actions)(state)
            legal = jnp.stack([jnp.take_along_axis(avail[a], actions[a][:, None], axis=1)[:, 0] for a in env.agents])
            obs, state, _, dones, _ = jax.vmap(env.step)(jax.random.split(k_env, num_envs), state, actions)
            return (obs, state, policy_carry, dones["__all__"]), (legal, avail)

        carry = (obs, state, policy.init_carry(num_envs), jnp.ones((num_envs,), bool))
        _, (legal, avail) = jax.lax.scan(step, carry, jax.random.split(k_run, 2 * env.time_limit))
        some_illegal = ~jnp.stack([avail[a].all(-1) for a in env.agents]).all()
        return legal.mean(), some_illegal

    for epsilon in (0.0, 0.3, 1.0):
        fraction, some_illegal = legal_fraction(jax.random.PRNGKey(1), epsilon)
        assert bool(some_illegal)  # the test visits states where some actions are illegal
        assert float(fraction) == 1.0, epsilon
    with pytest.raises(ValueError, match="trained agents"):
        make_policy(VDNConfig(controlled_agents=("agent_0",)), env, agents=("agent_1",))


def test_config_from_the_cli_files():
    cfg = load_config(vdn.CONFIG_DIR, "vdn", [], VDNConfig)
    assert cfg.algo_name == "vdn" and cfg.env_name == "lbf"
    assert cfg.algo == VDNConfig()  # algos/conf/algo/vdn.yaml mirrors the schema's defaults
    cfg = load_config(
        vdn.CONFIG_DIR, "vdn",
        ["algo.controlled_agents=[agent_0]", "algo.hidden=[32,32]", "algo.double_q=false", "algo.burn_in=4"],
        VDNConfig,
    )
    assert cfg.algo.controlled_agents == ("agent_0",) and cfg.algo.hidden == (32, 32)
    assert cfg.algo.double_q is False and cfg.algo.burn_in == 4
    with pytest.raises(ValueError, match="head"):
        load_config(vdn.CONFIG_DIR, "vdn", ["algo.head=1"], VDNConfig)
    with pytest.raises(ValueError, match="optimizer"):
        load_config(vdn.CONFIG_DIR, "vdn", ["algo.optimizer=sgd"], VDNConfig)


def test_main_runs_end_to_end(tmp_path):
    """``python -m algos.vdn ...``: metrics, and checkpoints that restore into the trainer's state."""
    from jaxmarl_sem.run import load_checkpoint

    overrides = [
        "algo.num_envs=8", "algo.total_env_steps=320", "algo.buffer_size=800", "algo.learning_starts=64",
        "algo.batch_size=4", "algo.hidden=[16]", "algo.head_hidden=[16]", "algo.num_heads=2", "algo.head=1",
        "algo.target_update_interval=1000", "num_seeds=2", "logging.updates_per_chunk=10", "logging.progress=false", "logging.tensorboard=false",
        "logging.plot=false", f"logging.runs_root={tmp_path}",
    ]
    run_dir = vdn.main(overrides)
    lines = (run_dir / "metrics.csv").read_text().splitlines()
    assert len(lines) == 1 + 20 * 2  # header + updates x seeds
    assert set(METRICS) <= set(lines[0].split(","))

    trainer = vdn.build(load_config(vdn.CONFIG_DIR, "vdn", overrides, VDNConfig))
    sharding = jax.sharding.SingleDeviceSharding(jax.devices()[0])
    like = jax.tree.map(
        lambda x: jax.ShapeDtypeStruct(x.shape, x.dtype, sharding=sharding),
        jax.eval_shape(jax.vmap(trainer.init), jax.random.split(jax.random.PRNGKey(0), 2)),
    )
    state, meta = load_checkpoint(run_dir, like)
    assert meta["updates"] == 20 and meta["env_steps"] == 320
    np.testing.assert_array_equal(state.update, 20)
    np.testing.assert_array_equal(state.buffer.current_index, 20 * 2)  # 2 steps per update, 100 per env kept
    # Only the selected head learns: the other keeps its initial values, which the target network still holds.
    online, target = state.params["params"], state.target_params["params"]
    assert not np.array_equal(online["heads_1"]["layers_1"]["kernel"], target["heads_1"]["layers_1"]["kernel"])
    assert_trees_equal(online["heads_0"], target["heads_0"])


def test_init_params_and_extractor_anchor():
    """SemDiv Eq. 4: training head 1 from a given agent, the L2 anchor keeps the shared extractor in place
    while the new head moves; head 0 is never touched."""
    env = jaxmarl_sem.make("lbf")
    cfg = VDNConfig(num_envs=16, buffer_size=1600, learning_starts=64, batch_size=8, hidden=(16, 16),
                    head_hidden=(16,), num_heads=2, head=1, total_env_steps=16 * 2 * 60, lr=1e-2)
    start = jax.jit(make_trainer(cfg, env, 60).init)(jax.random.PRNGKey(0)).params
    with pytest.raises(ValueError, match="anchor_params"):
        make_trainer(cfg, env, 60, extractor_l2=1.0)

    def train_from(l2):
        trainer = make_trainer(cfg, env, 60, init_params=start, anchor_params=start if l2 else None, extractor_l2=l2)
        state = jax.jit(trainer.init)(jax.random.PRNGKey(1))
        assert_trees_equal(state.params, start)
        state, _ = jax.jit(trainer.chunk)(state)
        return state.params["params"]

    def drift(a, b):
        return sum(float(jnp.sum(jnp.square(x - y))) for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)))

    free, anchored = train_from(0.0), train_from(1e4)
    for params in (free, anchored):
        assert_trees_equal(params["heads_0"], start["params"]["heads_0"])
        assert drift(params["heads_1"], start["params"]["heads_1"]) > 0
    assert drift(anchored["torso"], start["params"]["torso"]) < 0.01 * drift(free["torso"], start["params"]["torso"])
