"""Trajectory-to-text summaries (the LLM's view of an episode) name the events that happened."""

import jax
import jax.numpy as jnp
import numpy as np

import jaxmarl_sem
from algos.evaluate import collect_episodes, episode
from envs.lbf import LOAD, UP
from jaxmarl_sem.policy import random_policy, scripted_policy


def test_lbf_summary_names_the_collected_food():
    env = jaxmarl_sem.make("lbf")
    _, s0 = env.reset(jax.random.PRNGKey(0))
    s0 = s0.replace(agent_pos=jnp.array([[2, 0], [0, 1]], jnp.int32))
    s1 = env.step_env(jax.random.PRNGKey(0), s0, {"agent_0": jnp.int32(UP), "agent_1": jnp.int32(LOAD)})[1]
    s2 = env.step_env(jax.random.PRNGKey(0), s1, {"agent_0": jnp.int32(LOAD), "agent_1": jnp.int32(LOAD)})[1]
    states = jax.tree.map(lambda *xs: np.stack(xs), s0, s1, s2)
    text = env.summarise_trajectory(states)
    assert "step 2: agent_0 and agent_1 collected the level-2 food at (0,0) (top-left corner)" in text
    assert "agent_0 (level 1) moved (2,0) -> (1,0)" in text


def test_collected_episodes_end_where_the_env_says():
    env = jaxmarl_sem.make("predator_prey")
    policy = random_policy(env, env.agents)
    states, actions, length, success = jax.jit(lambda k: collect_episodes(env, policy, None, 64, k))(
        jax.random.PRNGKey(0))
    assert states.step.shape == (26, 64) and actions["adversary_0"].shape == (25, 64)
    lengths = np.asarray(length)
    assert ((lengths == 25) | np.asarray(success)).all(), "episodes end at the time limit or on a capture"
    assert (np.asarray(states.step)[lengths, np.arange(64)] == lengths).all()
    caught = int(np.argmax(np.asarray(success)))
    if bool(success[caught]):
        assert "captured the" in env.summarise_trajectory(*episode(states, actions, length, caught))


def test_cut_summary_reports_every_robot():
    env = jaxmarl_sem.make("cut", n_robots=3, n_targets=2, vocab_size=6)
    says_two = scripted_policy(env.agents, lambda o, s, k: {a: jnp.full((8,), 2 if a.startswith("comm") else 4)
                                                             for a in env.agents})
    states, actions, length, _ = collect_episodes(env, says_two, None, 8, jax.random.PRNGKey(0))
    text = env.summarise_trajectory(*episode(states, actions, length, 0))
    for i in range(3):
        assert f"robot {i} (target" in text
    assert "said symbol 2 x25" in text
