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


def test_ssl_summary_names_kicks_passes_interceptions_shots_and_goals():
    """Synthetic 2v2 states (slots: blue 0-1, yellow 3-4 of M=3): pass, interception, shot and goal."""
    import types

    env = jaxmarl_sem.make("ssl_2v2")
    T, slots = 6, 2 * env.M
    kicked, touched = np.zeros((T, slots), bool), np.zeros((T, slots), bool)
    ball_vel = np.zeros((T, 2), np.float32)
    ball_pos = np.zeros((T, 2), np.float32)
    event = np.zeros((T,), np.int32)
    kicked[1, 0], ball_vel[1] = True, (0.0, 2.0)   # blue_0 kicks sideways ...
    touched[2, 1] = True                          # ... to blue_1: a pass
    kicked[3, 1], ball_vel[3] = True, (-1.0, 0.3)  # blue_1 kicks backwards ...
    touched[4, 3] = True                          # ... and yellow_0 gets it: an interception
    kicked[4, 3], ball_vel[4] = True, (-5.0, 0.0)  # yellow_0 shoots at the -x goal
    event[5] = 2
    states = types.SimpleNamespace(kicked=kicked, touched=touched, ball_pos=ball_pos, ball_vel=ball_vel, event=event)
    text = env.summarise_trajectory(states)
    assert "step 1: blue_0 made a kick" in text
    assert "step 2: blue_1 received the ball from blue_0 (pass)" in text
    assert "step 4: yellow_0 made a shot at the opponent goal" in text
    assert "step 5: yellow scored a goal" in text
    assert "interception" not in text  # yellow_0 kicked in the step it touched: no reception line
    touched[4, 3], kicked[4, 3] = True, False
    assert "step 4: yellow_0 received the ball from blue_1 (interception)" in env.summarise_trajectory(states)
