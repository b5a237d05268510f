"""Wrappers: episode statistics, decaying shaped rewards, the JaxMARL adapter."""

import jax
import jax.numpy as jnp
import pytest

import jaxmarl_sem
from envs.lbf import LOAD, NOOP, LBFState
from jaxmarl_sem.wrappers import LogWrapper, ShapedRewardWrapper, base_state


def noop(env, batch=None):
    shape = () if batch is None else (batch,)
    return {a: jnp.full(shape, NOOP, jnp.int32) for a in env.agents}


def test_log_wrapper_reports_finished_episodes():
    env = LogWrapper(jaxmarl_sem.make("lbf"))
    obs, state = env.reset(jax.random.PRNGKey(0))
    for t in range(1, 10):
        obs, state, rewards, dones, infos = env.step(jax.random.PRNGKey(t), state, noop(env))
        assert bool(infos["returned_episode"]) == (t == 9)
    assert int(infos["returned_episode_length"]) == 9
    assert not bool(infos["returned_episode_success"])
    assert int(state.episode_length) == 0, "counters restart with the next episode"

    # A collected food: return 1 for both agents, success, and a 1-step episode.
    corners = jnp.array([[0, 0], [0, 5], [5, 0], [5, 5]], jnp.int32)
    ready = LBFState(step=jnp.int32(0), agent_pos=jnp.array([[1, 0], [0, 1]], jnp.int32),
                     agent_level=jnp.array([1, 1], jnp.int32), food_pos=corners,
                     food_level=jnp.full((4,), 2, jnp.int32), food_eaten=jnp.zeros((4,), bool))
    state = state.replace(env_state=ready)
    _, state, _, _, infos = env.step(jax.random.PRNGKey(0), state, {a: jnp.int32(LOAD) for a in env.agents})
    assert bool(infos["returned_episode"]) and bool(infos["returned_episode_success"])
    assert infos["returned_episode_returns"].tolist() == [1.0, 1.0]
    assert int(infos["returned_episode_length"]) == 1


def test_shaped_reward_decays_and_switches():
    base = jaxmarl_sem.make("lbf")
    ones = lambda s, a, n: jnp.ones((2,))  # noqa: E731
    by_row = lambda s, a, n: n.agent_pos[:, 0].astype(jnp.float32)  # noqa: E731
    env = ShapedRewardWrapper(base, (ones, by_row), decay_steps=20)
    _, state = env.reset(jax.random.PRNGKey(0))
    weights = []
    for t in range(25):
        _, state, rewards, dones, infos = env.step(jax.random.PRNGKey(t), state, noop(env))
        weights.append(float(infos["shaping_weight"]))
        assert float(rewards["agent_0"]) == pytest.approx(weights[-1])  # task reward is 0 while idle
    assert weights[0] == 1.0 and weights[10] == pytest.approx(0.5) and weights[20:] == [0.0] * 5
    assert int(state.shaping_steps) == 25, "the decay clock survives episode resets"
    assert int(base_state(state).step) == 25 - 18  # two 9-step episodes have ended

    state = ShapedRewardWrapper.with_reward_index(env.reset(jax.random.PRNGKey(1))[1], 1)
    _, next_state, rewards, _, infos = env.step(jax.random.PRNGKey(0), state, noop(env))
    rows = next_state.env_state.agent_pos[:, 0].astype(jnp.float32)
    assert [float(rewards[a]) for a in env.agents] == rows.tolist()
    assert float(infos["shaping_reward"]) == pytest.approx(float(rows.mean()))


def test_shaped_rewards_vmap_over_candidates():
    env = ShapedRewardWrapper(jaxmarl_sem.make("lbf"), (lambda s, a, n: jnp.ones((2,)),
                                                         lambda s, a, n: -jnp.ones((2,))), decay_steps=100)
    _, states = jax.vmap(env.reset)(jax.random.split(jax.random.PRNGKey(0), 4))
    states = jax.vmap(ShapedRewardWrapper.with_reward_index)(states, jnp.array([0, 1, 0, 1]))
    _, _, rewards, _, _ = jax.jit(jax.vmap(env.step))(jax.random.split(jax.random.PRNGKey(1), 4), states,
                                                      noop(env, 4))
    assert rewards["agent_1"].tolist() == [1.0, -1.0, 1.0, -1.0]


jaxmarl = pytest.importorskip("jaxmarl")


@pytest.mark.parametrize("env_id", ["MPE_simple_spread_v3", "overcooked", "HeuristicEnemySMAX"])
def test_jaxmarl_adapter_runs_jaxmarl_envs(env_id):
    env = jaxmarl_sem.make(f"jaxmarl/{env_id}")
    obs, state = jax.vmap(env.reset)(jax.random.split(jax.random.PRNGKey(0), 4))
    for agent in env.agents:
        assert obs[agent].ndim == 2 and obs[agent].shape[1] == env.observation_space(agent).shape[0]
    step = jax.jit(jax.vmap(env.step))
    for t in range(3):
        actions = {a: jax.vmap(env.action_space(a).sample)(jax.random.split(jax.random.PRNGKey(t), 4))
                   for a in env.agents}
        obs, state, rewards, dones, infos = step(jax.random.split(jax.random.PRNGKey(t), 4), state, actions)
    assert infos["success"].shape == (4,) and env.get_global_state(jax.tree.map(lambda x: x[0], state)).ndim == 1


def test_ippo_trains_on_a_jaxmarl_env():
    from algos.mappo import PPOConfig, make_trainer

    env = jaxmarl_sem.make("jaxmarl/MPE_simple_spread_v3")
    trainer = make_trainer(PPOConfig(critic="global", num_envs=8, num_steps=8, total_env_steps=128), env, 2)
    state, metrics = jax.jit(trainer.chunk)(jax.jit(trainer.init)(jax.random.PRNGKey(0)))
    assert bool(jnp.isfinite(metrics["value_loss"]).all())


def test_jaxmarl_adapter_unknown_id():
    with pytest.raises(ValueError, match="MPE_simple_spread_v3"):
        jaxmarl_sem.make("jaxmarl/NoSuchEnv")
