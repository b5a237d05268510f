"""IPPO / MAPPO learn: budgets are fixed here and the assertions fail if learning is broken."""

import jax
import jax.numpy as jnp
import pytest

import jaxmarl_sem
from algos.evaluate import evaluate
from algos.mappo import PPOConfig, make_policy, make_trainer, policy_params
from envs.lbf import LEFT, LOAD, NOOP, UP
from jaxmarl_sem.policy import random_policy, scripted_policy

# LBF (SemDiv): 64 envs x 16 steps per update, 160 updates = 164k env steps.
LBF_BUDGET = dict(num_envs=64, num_steps=16, total_env_steps=163_840, lr=1e-3)


def train(cfg, env, seeds=2, chunk_updates=20, partner=None, partner_params=None):
    trainer = make_trainer(cfg, env, updates_per_chunk=chunk_updates, partner=partner, partner_params=partner_params)
    state = jax.jit(jax.vmap(trainer.init))(jax.random.split(jax.random.PRNGKey(0), seeds))
    chunk = jax.jit(jax.vmap(trainer.chunk))
    history = []
    for _ in range(trainer.num_updates // chunk_updates):
        state, metrics = chunk(state)
        history.append(metrics)
    metrics = jax.tree.map(lambda *xs: jnp.concatenate(xs, axis=1), *history)
    return state, metrics


def evaluate_seeds(cfg, env, state, episodes=256, **kwargs):
    policy = make_policy(cfg, env)
    results = []
    for s in range(jax.tree.leaves(state)[0].shape[0]):
        params = policy_params(jax.tree.map(lambda x: x[s], state))
        results.append(jax.jit(lambda p, k: evaluate(env, policy, p, episodes, k, **kwargs))(params, jax.random.PRNGKey(s)))
    return results


@pytest.mark.parametrize("critic", ["local", "global"], ids=["ippo", "mappo"])
def test_ppo_solves_semdiv_lbf(critic):
    env = jaxmarl_sem.make("lbf")
    cfg = PPOConfig(critic=critic, **LBF_BUDGET)
    state, metrics = train(cfg, env)
    assert float(jnp.nanmean(metrics["success"][:, :5])) < 0.3, "success should start low"
    for result in evaluate_seeds(cfg, env, state):
        assert float(result["success"]) >= 0.9, result


def test_recurrent_ippo_learns_lbf():
    env = jaxmarl_sem.make("lbf")
    cfg = PPOConfig(critic="local", recurrent=True, **LBF_BUDGET)
    state, _ = train(cfg, env, seeds=1)
    assert float(evaluate_seeds(cfg, env, state)[0]["success"]) >= 0.9


def test_mappo_learns_predator_prey():
    env = jaxmarl_sem.make("predator_prey")
    cfg = PPOConfig(critic="global", num_envs=128, num_steps=25, total_env_steps=1_280_000, lr=1e-3)
    state, _ = train(cfg, env, seeds=1)
    learned = evaluate_seeds(cfg, env, state, episodes=512)[0]
    rand = random_policy(env, env.agents)
    baseline = jax.jit(lambda k: evaluate(env, rand, None, 512, k))(jax.random.PRNGKey(9))
    assert float(baseline["success"]) < 0.15
    assert float(learned["return"]) > 3 * float(baseline["return"]) + 0.1, (learned, baseline)


def corner_walker(obs, state, key):
    """agent_1 walks to (0, 1) next to the (0, 0) food and loads there."""
    pos = state.agent_pos[:, 1]
    action = jnp.where(pos[:, 1] > 1, LEFT, jnp.where(pos[:, 1] < 1, NOOP, jnp.where(pos[:, 0] > 0, UP, LOAD)))
    return {"agent_1": action.astype(jnp.int32)}


def test_controlled_agents_learn_with_a_frozen_partner():
    env = jaxmarl_sem.make("lbf")
    partner = scripted_policy(["agent_1"], corner_walker)
    cfg = PPOConfig(critic="local", controlled_agents=("agent_0",), **LBF_BUDGET)
    state, metrics = train(cfg, env, seeds=1, partner=partner)
    policy = make_policy(cfg, env)
    params = policy_params(jax.tree.map(lambda x: x[0], state))
    result = evaluate(env, policy, params, 256, jax.random.PRNGKey(1), partner=partner)
    assert float(result["success"]) >= 0.9
    # The learner goes to the partner's corner: the food collected is always the (0, 0) one.
    obs, s = jax.vmap(env.reset)(jax.random.split(jax.random.PRNGKey(2), 64))
    carry = policy.init_carry(64)
    for t in range(9):
        carry, actions = policy.act(params, carry, obs, jnp.full((64,), t == 0), jax.random.PRNGKey(t), s)
        actions.update(corner_walker(obs, s, None))
        obs, s2, _, dones, _ = jax.vmap(env.step_env)(jax.random.split(jax.random.PRNGKey(t), 64), s, actions)
        assert not bool(s2.food_eaten[:, 1:].any()), "only the partner's food should ever be collected"
        s = s2


def test_partner_is_required_for_uncontrolled_agents():
    env = jaxmarl_sem.make("lbf")
    with pytest.raises(ValueError, match="agent_1"):
        make_trainer(PPOConfig(controlled_agents=("agent_0",)), env, 1)
    with pytest.raises(ValueError, match="agent_7"):
        make_trainer(PPOConfig(controlled_agents=("agent_7",)), env, 1)


def test_vmapped_seeds_differ_and_reproduce_individually():
    env = jaxmarl_sem.make("lbf")
    cfg = PPOConfig(critic="local", num_envs=16, num_steps=8, total_env_steps=16 * 8 * 4, lr=1e-3)
    trainer = make_trainer(cfg, env, updates_per_chunk=4)
    keys = jax.random.split(jax.random.PRNGKey(0), 4)
    batched, _ = jax.jit(jax.vmap(trainer.chunk))(jax.jit(jax.vmap(trainer.init))(keys))
    kernels = [jax.tree.leaves(jax.tree.map(lambda x: x[s], batched.params))[0] for s in range(4)]
    for i in range(4):
        for j in range(i):
            assert not bool(jnp.allclose(kernels[i], kernels[j])), "seeds must give different results"
    single, _ = jax.jit(trainer.chunk)(jax.jit(trainer.init)(keys[2]))
    for a, b in zip(jax.tree.leaves(single.params), jax.tree.leaves(jax.tree.map(lambda x: x[2], batched.params))):
        assert bool(jnp.allclose(a, b, atol=1e-5)), "seed 2 alone must reproduce seed 2 of the batch"
