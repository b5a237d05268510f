"""API contract every registered environment must meet.

jit(vmap(reset/step)) over a batch, determinism for a fixed key, observations
inside their spaces, auto-reset at episode end, finite values, documented
state fields.
"""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxmarl_sem
from jaxmarl_sem.environment import State

NUM_ENVS = 8
NUM_STEPS = 40

# Environments whose registered defaults are too heavy for a CPU smoke test get
# smaller settings here; everything else runs as registered.
SMOKE_KWARGS: dict[str, dict] = {
    name: {"time_limit": 20} for name in ("ssl_1v1", "ssl_2v2", "ssl_3v3", "football_3v1_keeper")
}


def env_names():
    return jaxmarl_sem.registered_envs()


@functools.lru_cache(maxsize=None)
def make(name):
    # One instance per env, so jitted functions (static on the env) compile once for all tests.
    return jaxmarl_sem.make(name, **SMOKE_KWARGS.get(name, {}))


def random_actions(env, key, batch):
    keys = jax.random.split(key, env.num_agents)
    return {
        a: jax.vmap(env.action_space(a).sample)(jax.random.split(k, batch)) for a, k in zip(env.agents, keys)
    }


@functools.lru_cache(maxsize=None)
def batched(env):
    return jax.jit(jax.vmap(env.reset)), jax.jit(jax.vmap(env.step))


def rollout(env, key):
    reset, step = batched(env)
    key, k_reset = jax.random.split(key)
    obs, state = reset(jax.random.split(k_reset, NUM_ENVS))

    def body(carry, key):
        obs, state = carry
        k_act, k_step = jax.random.split(key)
        actions = random_actions(env, k_act, NUM_ENVS)
        obs, state, rewards, dones, infos = step(jax.random.split(k_step, NUM_ENVS), state, actions)
        return (obs, state), (obs, rewards, dones, infos, state)

    # A Python loop over jitted steps keeps this test about step itself, not lax.scan.
    carry, traj = (obs, state), []
    for k in jax.random.split(key, NUM_STEPS):
        carry, out = body(carry, k)
        traj.append(out)
    return obs, traj


@pytest.mark.parametrize("name", env_names())
def test_interface(name):
    env = make(name)
    assert env.num_agents == len(env.agents) > 0
    assert len(set(env.agents)) == env.num_agents
    for agent in env.agents:
        assert env.observation_space(agent).shape is not None
        assert env.action_space(agent) is not None
    obs, state = env.reset(jax.random.PRNGKey(0))
    assert isinstance(state, State)
    assert set(obs) >= set(env.agents)
    assert env.get_global_state(state).ndim == 1
    assert env.get_global_state(state).shape == env.global_state_space().shape


@pytest.mark.parametrize("name", env_names())
def test_state_fields_are_documented(name):
    env = make(name)
    doc = env.state_doc
    assert doc, f"{name}: module docstring has no 'State fields' section"
    _, state = env.reset(jax.random.PRNGKey(0))
    for field in state.__dataclass_fields__:
        assert field in doc, f"{name}: state field {field!r} is not documented"


@pytest.mark.parametrize("name", env_names())
def test_vmapped_rollout_is_valid_and_deterministic(name):
    env = make(name)
    obs0, traj = rollout(env, jax.random.PRNGKey(42))
    _, traj_again = rollout(env, jax.random.PRNGKey(42))
    _, traj_other = rollout(env, jax.random.PRNGKey(7))

    same = jax.tree.map(lambda a, b: bool(jnp.array_equal(a, b)), traj, traj_again)
    assert all(jax.tree.leaves(same)), "same key must give the same trajectory"
    different = jax.tree.map(lambda a, b: not bool(jnp.array_equal(a, b)), traj[-1][4], traj_other[-1][4])
    assert any(jax.tree.leaves(different)), "different keys should give different trajectories"

    done_seen = False
    for obs, rewards, dones, infos, state in traj:
        for agent in env.agents:
            space = env.observation_space(agent)
            assert obs[agent].shape == (NUM_ENVS,) + tuple(space.shape)
            assert bool(jnp.all(jax.vmap(space.contains)(obs[agent]))), f"{agent} obs outside its space"
            assert rewards[agent].shape == (NUM_ENVS,)
            assert bool(jnp.all(jnp.isfinite(rewards[agent])))
            assert dones[agent].dtype == jnp.bool_
        assert "success" in infos and infos["success"].shape == (NUM_ENVS,)
        for leaf in jax.tree.leaves(state):
            if jnp.issubdtype(leaf.dtype, jnp.floating):
                assert bool(jnp.all(jnp.isfinite(leaf)))
        # Auto-reset: a finished episode restarts at step 0.
        done = dones["__all__"]
        if bool(done.any()):
            done_seen = True
            assert bool(jnp.all(jnp.where(done, state.step == 0, True)))
        assert bool(jnp.all(jnp.where(~done, state.step > 0, True)))
    assert done_seen, f"no episode of {name} ended within {NUM_STEPS} random steps"


@pytest.mark.parametrize("name", env_names())
def test_actions_are_legal_by_space(name):
    env = make(name)
    key = jax.random.PRNGKey(3)
    for agent in env.agents:
        space = env.action_space(agent)
        sample = space.sample(key)
        assert bool(space.contains(sample))
        masks = env.get_avail_actions(env.reset(key)[1])
        assert agent in masks
