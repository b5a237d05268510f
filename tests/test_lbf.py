"""Level-Based Foraging: rules from hand-built states, and a differential test against lbforaging."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxmarl_sem
from envs.lbf import DOWN, LEFT, LOAD, NOOP, RIGHT, UP, LBFState

KEY = jax.random.PRNGKey(0)


def state_of(env, agent_pos, agent_level, food_pos, food_level, food_eaten=None, step=0):
    m = len(food_pos)
    return LBFState(
        step=jnp.int32(step),
        agent_pos=jnp.asarray(agent_pos, jnp.int32),
        agent_level=jnp.asarray(agent_level, jnp.int32),
        food_pos=jnp.asarray(food_pos, jnp.int32),
        food_level=jnp.asarray(food_level, jnp.int32),
        food_eaten=jnp.zeros((m,), bool) if food_eaten is None else jnp.asarray(food_eaten),
    )


def act(env, *actions):
    return {a: jnp.int32(x) for a, x in zip(env.agents, actions)}


CORNERS = [(0, 0), (0, 5), (5, 0), (5, 5)]


def test_semdiv_defaults():
    env = jaxmarl_sem.make("lbf")
    assert (env.grid_size, env.num_agents, env.num_food, env.time_limit) == (6, 2, 4, 9)
    spawn = {(2, 2), (2, 3), (3, 2), (3, 3)}
    for k in jax.random.split(KEY, 50):
        _, s = env.reset(k)
        cells = {tuple(map(int, p)) for p in s.agent_pos}
        assert len(cells) == 2 and cells <= spawn
        assert [tuple(map(int, p)) for p in s.food_pos] == CORNERS
        assert s.food_level.tolist() == [2, 2, 2, 2] and s.agent_level.tolist() == [1, 1]


def test_load_with_insufficient_level_fails():
    env = jaxmarl_sem.make("lbf")
    s = state_of(env, [(1, 0), (3, 3)], [1, 1], CORNERS, [2, 2, 2, 2])
    _, s2, r, d, info = env.step_env(KEY, s, act(env, LOAD, NOOP))
    assert not bool(s2.food_eaten.any())
    assert float(r["agent_0"]) == 0.0 and not bool(d["__all__"]) and not bool(info["success"])


def test_load_with_sufficient_level_collects_and_ends():
    env = jaxmarl_sem.make("lbf")
    # Both level-1 agents next to the (0, 0) food: one below it, one to its right.
    s = state_of(env, [(1, 0), (0, 1)], [1, 1], CORNERS, [2, 2, 2, 2])
    _, s2, r, d, info = env.step_env(KEY, s, act(env, LOAD, LOAD))
    assert s2.food_eaten.tolist() == [True, False, False, False]
    assert float(r["agent_0"]) == 1.0 and float(r["agent_1"]) == 1.0
    assert bool(d["__all__"]) and bool(info["success"])
    # Only one of them loading is not enough.
    _, s3, r3, _, _ = env.step_env(KEY, s, act(env, LOAD, NOOP))
    assert not bool(s3.food_eaten.any()) and float(r3["agent_1"]) == 0.0


def test_a_high_level_agent_collects_alone_with_lbforaging_scoring():
    env = jaxmarl_sem.make(
        "lbf", collect_reward=None, normalize_reward=True, end_on_first_food=False, max_agent_level=2
    )
    s = state_of(env, [(1, 0), (3, 3)], [2, 1], CORNERS, [2, 2, 2, 2])
    _, s2, r, d, _ = env.step_env(KEY, s, act(env, LOAD, NOOP))
    assert s2.food_eaten.tolist() == [True, False, False, False]
    # level * food / (group level * all food levels) = 2*2 / (2*8)
    assert float(r["agent_0"]) == pytest.approx(0.25) and float(r["agent_1"]) == 0.0
    assert not bool(d["__all__"])


def test_failed_load_penalty():
    env = jaxmarl_sem.make("lbf", collect_reward=None, penalty=0.5)
    s = state_of(env, [(1, 0), (3, 3)], [1, 1], CORNERS, [2, 2, 2, 2])
    _, _, r, _, _ = env.step_env(KEY, s, act(env, LOAD, LOAD))
    # agent_1 has no adjacent food: its LOAD is illegal and becomes NOOP (no penalty).
    assert float(r["agent_0"]) == -0.5 and float(r["agent_1"]) == 0.0


def test_illegal_moves_become_noop():
    env = jaxmarl_sem.make("lbf")
    s = state_of(env, [(0, 1), (5, 4)], [1, 1], CORNERS, [2, 2, 2, 2])
    legal = env.get_avail_actions(s)
    assert legal["agent_0"].tolist() == [True, False, True, False, True, True]  # up: wall, left: food
    _, s2, _, _, _ = env.step_env(KEY, s, act(env, UP, RIGHT))  # off grid; onto the (5,5) food
    assert s2.agent_pos.tolist() == [[0, 1], [5, 4]]
    _, s3, _, _, _ = env.step_env(KEY, s, act(env, LEFT, DOWN))
    assert s3.agent_pos.tolist() == [[0, 1], [5, 4]]


def test_movement_conflicts():
    env = jaxmarl_sem.make("lbf", num_agents=3, agent_spawn_cells=None)
    # Two agents aiming at the same cell both stay; the third moves freely.
    s = state_of(env, [(2, 1), (2, 3), (4, 4)], [1, 1, 1], CORNERS, [2, 2, 2, 2])
    _, s2, _, _, _ = env.step_env(KEY, s, act(env, RIGHT, LEFT, UP))
    assert s2.agent_pos.tolist() == [[2, 1], [2, 3], [3, 4]]
    # Swapping cells is allowed (as in lbforaging).
    s = state_of(env, [(2, 2), (2, 3), (4, 4)], [1, 1, 1], CORNERS, [2, 2, 2, 2])
    _, s2, _, _, _ = env.step_env(KEY, s, act(env, RIGHT, LEFT, NOOP))
    assert s2.agent_pos.tolist() == [[2, 3], [2, 2], [4, 4]]
    # Moving into the cell of an agent that stays fails.
    _, s2, _, _, _ = env.step_env(KEY, s, act(env, RIGHT, NOOP, NOOP))
    assert s2.agent_pos.tolist() == [[2, 2], [2, 3], [4, 4]]
    # Chain: agent_0 follows agent_1, whose move is blocked by a conflict with agent_2.
    s = state_of(env, [(2, 1), (2, 2), (2, 4)], [1, 1, 1], CORNERS, [2, 2, 2, 2])
    _, s2, _, _, _ = env.step_env(KEY, s, act(env, RIGHT, RIGHT, LEFT))
    assert s2.agent_pos.tolist() == [[2, 1], [2, 2], [2, 4]]


def test_time_limit_is_exact():
    env = jaxmarl_sem.make("lbf")
    _, s = env.reset(KEY)
    for t in range(1, 10):
        _, s, _, d, info = env.step_env(KEY, s, act(env, NOOP, NOOP))
        assert int(s.step) == t
        assert bool(d["__all__"]) == (t == 9)
    assert not bool(info["success"])


def test_random_spawn_follows_lbforaging_rules():
    env = jaxmarl_sem.make(
        "lbf", grid_size=8, num_agents=3, num_food=3, food_positions=None, agent_spawn_cells=None,
        max_food_level=None, max_agent_level=3,
    )
    states = jax.vmap(env.reset)(jax.random.split(KEY, 500))[1]
    fp, ap = np.asarray(states.food_pos), np.asarray(states.agent_pos)
    placed = ~np.asarray(states.food_eaten)
    assert placed.all()
    assert ((fp >= 1) & (fp <= 6)).all(), "foods are never on the border"
    for i in range(3):
        for j in range(3):
            if i == j:
                continue
            d = np.abs(fp[:, i] - fp[:, j])
            assert not ((d.max(-1) <= 1) | ((d.min(-1) == 0) & (d.max(-1) <= 2))).any()
        assert not (fp[:, i][:, None] == ap).all(-1).any(), "no food under an agent"
    agent_cells = ap[:, :, 0] * 8 + ap[:, :, 1]
    assert all(len(set(row)) == 3 for row in agent_cells.tolist())
    lowest3 = np.sort(np.asarray(states.agent_level), axis=1)[:, :3].sum(1)
    assert (np.asarray(states.food_level) <= lowest3[:, None]).all()


# --- differential test against the original implementation -----------------

lbforaging = pytest.importorskip("lbforaging.foraging.environment")


def copy_into_lbforaging(ref, state):
    ref.reset(seed=0)
    ref.field = np.zeros(ref.field_size, np.int32)
    for (r, c), level, eaten in zip(state.food_pos.tolist(), state.food_level.tolist(), state.food_eaten.tolist()):
        if not eaten:
            ref.field[r, c] = level
    for player, pos, level in zip(ref.players, state.agent_pos.tolist(), state.agent_level.tolist()):
        player.setup(tuple(pos), level, ref.field_size)
    ref.current_step = 0
    ref._food_spawned = ref.field.sum()
    ref._game_over = False
    ref._gen_valid_moves()
    return ref._make_gym_obs()


def quirk_visible(env, agent_pos):
    """lbforaging shows an agent farther than ``sight`` when the viewer is near the top/left border."""
    pos = np.asarray(agent_pos)
    s = env.sight
    rel = pos[None, :, :] - pos[:, None, :] + np.minimum(s, pos)[:, None, :]
    in_window = ((rel >= 0) & (rel <= 2 * s)).all(-1)
    in_sight = (np.abs(pos[None] - pos[:, None]) <= s).all(-1)
    return bool((in_window & ~in_sight).any())


def assert_obs_equal(env, obs, ref_obs, agent_pos, where):
    # Food triples always match; agent triples match unless lbforaging's border quirk applies.
    food_len = 3 * env.num_food
    compare = slice(None) if not quirk_visible(env, agent_pos) else slice(0, food_len)
    for i, a in enumerate(env.agents):
        np.testing.assert_array_equal(np.asarray(obs[a])[compare], ref_obs[i][compare], err_msg=f"{a} {where}")


CONFIGS = [
    dict(grid_size=8, num_agents=2, num_food=3, sight=8, max_agent_level=2, time_limit=25, normalize_reward=True),
    dict(grid_size=7, num_agents=3, num_food=2, sight=2, max_agent_level=3, time_limit=20, normalize_reward=True),
    dict(grid_size=6, num_agents=2, num_food=2, sight=1, max_agent_level=2, time_limit=15, normalize_reward=False,
         force_coop=True, penalty=0.1),
]


@pytest.mark.parametrize("config", CONFIGS, ids=lambda c: f"{c['grid_size']}x{c['num_agents']}p{c['num_food']}f")
def test_matches_lbforaging(config):
    env = jaxmarl_sem.make(
        "lbf", food_positions=None, agent_spawn_cells=None, max_food_level=None, end_on_first_food=False,
        collect_reward=None, **config,
    )
    ref = lbforaging.ForagingEnv(
        players=env.num_agents, min_player_level=1, max_player_level=env.max_agent_level, min_food_level=1,
        max_food_level=None, field_size=(env.grid_size, env.grid_size), max_num_food=env.num_food,
        sight=env.sight, max_episode_steps=env.time_limit, force_coop=env.force_coop,
        normalize_reward=env.normalize_reward, penalty=env.penalty,
    )
    step = jax.jit(env.step_env)
    rng = np.random.default_rng(0)
    episodes, overlaps, steps_compared, rewarded_steps = 0, 0, 0, 0
    for k in jax.random.split(jax.random.PRNGKey(1), 40):
        _, state = env.reset(k)
        ref_obs = copy_into_lbforaging(ref, state)
        assert_obs_equal(env, env.get_obs(state), ref_obs, state.agent_pos, "at reset")
        for t in range(env.time_limit):
            # Bias towards LOAD so that foods actually get collected.
            actions = rng.choice(6, size=env.num_agents, p=[0.1, 0.15, 0.15, 0.15, 0.15, 0.3])
            ref_obs, ref_rewards, ref_done, _, _ = ref.step(actions.tolist())
            ref_cells = [p.position for p in ref.players]
            if len(set(ref_cells)) < len(ref_cells):
                overlaps += 1  # lbforaging put two agents on one cell: a documented difference
                break
            obs, state, rewards, dones, _ = step(k, state, {a: jnp.int32(x) for a, x in zip(env.agents, actions)})
            steps_compared += 1
            assert [tuple(p) for p in state.agent_pos.tolist()] == ref_cells
            assert_obs_equal(env, obs, ref_obs, state.agent_pos, f"at step {t + 1}")
            for i, a in enumerate(env.agents):
                assert float(rewards[a]) == pytest.approx(ref_rewards[i], abs=1e-6)
            assert bool(dones["__all__"]) == bool(ref_done), f"done differs at step {t + 1}"
            rewarded_steps += any(r != 0 for r in ref_rewards)
            if ref_done:
                assert int(state.step) == t + 1
                break
        episodes += 1
    assert episodes >= 35 and overlaps <= 5 and steps_compared > 200
    assert rewarded_steps >= 5, "the comparison must include collected (or penalised) loads"
