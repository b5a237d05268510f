"""Rule tests for the Cooperative Unknown Target game (envs/cut.py), from hand-built states."""

import itertools
from functools import lru_cache

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxmarl_sem
from envs.cut import (
    MOVE_DOWN,
    MOVE_LEFT,
    MOVE_NONE,
    MOVE_RIGHT,
    MOVE_UP,
    CooperativeUnknownTarget,
    CUTState,
    derangement_table,
    nocomm_symbol,
    opt_symbol,
    random_cycle,
    sample_derangement,
    sample_derangement_rejection,
)


@lru_cache(maxsize=None)
def make(**kwargs):
    return CooperativeUnknownTarget(**kwargs)


def cut(n_robots=2, n_targets=2, vocab_size=4, **kw):
    return make(n_robots=n_robots, n_targets=n_targets, vocab_size=vocab_size, **kw)


def hand_state(robot_pos, target_pos, robot_target, known_robot, robot_vel=None, last_symbol=None, step=0):
    robot_pos = jnp.asarray(robot_pos, jnp.float32)
    n_r = robot_pos.shape[0]
    robot_target = jnp.asarray(robot_target, jnp.int32)
    known_robot = jnp.asarray(known_robot, jnp.int32)
    return CUTState(
        step=jnp.int32(step),
        robot_pos=robot_pos,
        robot_vel=jnp.zeros((n_r, 2), jnp.float32) if robot_vel is None else jnp.asarray(robot_vel, jnp.float32),
        target_pos=jnp.asarray(target_pos, jnp.float32),
        robot_target=robot_target,
        known_robot=known_robot,
        known_target=robot_target[known_robot],
        last_symbol=jnp.zeros((n_r,), jnp.int32) if last_symbol is None else jnp.asarray(last_symbol, jnp.int32),
    )


def act(env, move, comm):
    actions = {a: jnp.int32(m) for a, m in zip(env.move_agents, move)}
    actions |= {a: jnp.int32(c) for a, c in zip(env.comm_agents, comm)}
    return actions


KEY = jax.random.PRNGKey(0)


# --- construction -----------------------------------------------------------------------


def test_registered_defaults_and_agents():
    env = jaxmarl_sem.make("cut")
    assert (env.n_robots, env.n_targets, env.vocab_size, env.episode_length) == (2, 2, 4, 25)
    assert env.agents == ["move_0", "move_1", "comm_0", "comm_1"]
    assert env.agent_classes == {"move": ["move_0", "move_1"], "comm": ["comm_0", "comm_1"]}
    assert env.action_space("move_0").n == 5
    assert env.action_space("comm_1").n == 5  # |W| + 1
    assert env.observation_space("move_0").shape == (2 * 2 + 2 * 5,)
    assert env.observation_space("comm_0").shape == (2 + 2,)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"n_robots": 1}, r"n_robots=1 .*>= 2"),
        ({"n_robots": 0}, r"n_robots=0 .*>= 2"),
        ({"n_robots": 2.5}, r"n_robots=2.5 .*integer >= 2"),
        ({"n_targets": 0}, r"n_targets=0 .*>= 1"),
        ({"vocab_size": -1}, r"vocab_size=-1 .*>= 0"),
        ({"delta": 0.0}, r"delta=0.0 .*> 0"),
        ({"delta": float("inf")}, r"delta=inf .*finite"),
        ({"episode_length": 0}, r"episode_length=0 .*>= 1"),
        ({"success_radius": -0.1}, r"success_radius=-0.1 .*>= 0"),
        ({"n_robots": True}, r"n_robots=True"),
    ],
)
def test_bad_arguments_raise_with_name_value_and_range(kwargs, match):
    with pytest.raises(ValueError, match=match):
        CooperativeUnknownTarget(**kwargs)


# --- rewards -----------------------------------------------------------------------------


def test_rewards_are_negative_manhattan_distances_with_shared_targets():
    env = cut(3, 2)
    # Robots 0 and 1 share target 1; robot 2 has target 0.
    robot_pos = [[0.1, 0.2], [0.9, 0.4], [0.5, 0.5]]
    target_pos = [[0.0, 1.0], [0.3, 0.3]]
    robot_target = [1, 1, 0]
    known_robot = [2, 0, 1]  # robot 0 knows robot 2's target, 1 knows 0's, 2 knows 1's
    state = hand_state(robot_pos, target_pos, robot_target, known_robot)
    _, new, rewards, _, infos = env.step_env(KEY, state, act(env, [MOVE_NONE] * 3, [0] * 3))
    np.testing.assert_array_equal(new.robot_pos, state.robot_pos)  # zero velocity: nobody moved

    rp, tp = np.asarray(robot_pos, np.float32), np.asarray(target_pos, np.float32)
    own = np.array([np.abs(rp[i] - tp[robot_target[i]]).sum() for i in range(3)])
    np.testing.assert_allclose(own, [0.3, 0.7, 1.0], atol=1e-6)
    for i in range(3):
        np.testing.assert_allclose(rewards[f"move_{i}"], -own[i], rtol=1e-6)
        # comm_i is rewarded with the distance of the robot whose target it knows.
        np.testing.assert_allclose(rewards[f"comm_{i}"], -own[known_robot[i]], rtol=1e-6)
    np.testing.assert_allclose(infos["mean_distance"], own.mean(), rtol=1e-6)


def test_move_reward_equals_the_indicator_sum_of_eq4():
    env = cut(4, 3)
    states = jax.vmap(env.reset)(jax.random.split(KEY, 64))[1]
    step = jax.vmap(env.step_env, in_axes=(None, 0, None))
    _, new, rewards, _, _ = step(KEY, states, act(env, [MOVE_NONE] * 4, [0] * 4))
    rp, tp = np.asarray(new.robot_pos), np.asarray(new.target_pos)
    kr, kt = np.asarray(new.known_robot), np.asarray(new.known_target)
    for b in range(64):
        for i in range(4):
            # Eq. 4: sum_j -d1(x_r_i, x_t[tau_t_j]) * [tau_r_j == i]
            eq4 = sum(-np.abs(rp[b, i] - tp[b, kt[b, j]]).sum() * (kr[b, j] == i) for j in range(4))
            np.testing.assert_allclose(rewards[f"move_{i}"][b], eq4, rtol=1e-6)
            eq6 = -np.abs(rp[b, kr[b, i]] - tp[b, kt[b, i]]).sum()
            np.testing.assert_allclose(rewards[f"comm_{i}"][b], eq6, rtol=1e-6)


def test_rewards_use_the_state_after_the_move():
    env = cut(2, 1)
    state = hand_state(
        [[0.5, 0.5], [0.2, 0.2]], [[0.0, 0.0]], [0, 0], [1, 0], robot_vel=[[0.1, -0.2], [0.0, 0.0]]
    )
    _, new, rewards, _, _ = env.step_env(KEY, state, act(env, [MOVE_UP, MOVE_NONE], [0, 0]))
    np.testing.assert_allclose(new.robot_pos[0], [0.6, 0.3], rtol=1e-6)
    np.testing.assert_allclose(rewards["move_0"], -0.9, rtol=1e-6)
    np.testing.assert_allclose(rewards["comm_1"], -0.9, rtol=1e-6)  # comm_1 knows robot 0
    np.testing.assert_allclose(rewards["move_1"], -0.4, rtol=1e-6)


# --- initial state -------------------------------------------------------------------------


@pytest.mark.parametrize("n_robots, n_targets", [(2, 2), (3, 2), (4, 3), (3, 1)])
def test_initial_state_constraints_over_many_resets(n_robots, n_targets):
    env = cut(n_robots, n_targets)
    n = 2000
    obs, s = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(n_robots * 10 + n_targets), n))
    kr, rt, kt = np.asarray(s.known_robot), np.asarray(s.robot_target), np.asarray(s.known_target)
    assert kr.dtype == rt.dtype == kt.dtype == np.int32
    # Derangement: no robot knows its own target; each robot's target known by exactly one robot.
    assert not (kr == np.arange(n_robots)).any()
    np.testing.assert_array_equal(np.sort(kr, axis=1), np.broadcast_to(np.arange(n_robots), kr.shape))
    np.testing.assert_array_equal(kt, np.take_along_axis(rt, kr, axis=1))
    assert rt.min() >= 0 and rt.max() < n_targets
    assert set(np.unique(rt)) == set(range(n_targets))
    for x in (s.robot_pos, s.target_pos):
        assert float(x.min()) >= 0.0 and float(x.max()) < 1.0
    assert not np.asarray(s.robot_vel).any() and not np.asarray(s.last_symbol).any()
    assert not np.asarray(s.step).any()
    # Uniform over derangements (D(2)=1, D(3)=2, D(4)=9): each within 25% of n / D.
    rows = [tuple(r) for r in kr]
    table = [tuple(r) for r in derangement_table(n_robots)]
    counts = np.array([rows.count(r) for r in table])
    assert counts.sum() == n
    assert np.all(np.abs(counts - n / len(table)) < 0.25 * n / len(table)), counts


def test_derangement_table_sizes():
    assert [len(derangement_table(n)) for n in range(2, 8)] == [1, 2, 9, 44, 265, 1854]


@pytest.mark.parametrize("n, proposals", [(2, 64), (3, 64), (9, 64), (5, 1)])
def test_rejection_sampler_always_gives_derangements(n, proposals):
    # proposals=1 exercises the random-cycle fallback (it fails with probability 1 - D(5)/5!).
    out = jax.jit(jax.vmap(lambda k: sample_derangement_rejection(k, n, proposals)))(
        jax.random.split(jax.random.PRNGKey(n), 2000)
    )
    out = np.asarray(out)
    assert not (out == np.arange(n)).any()
    np.testing.assert_array_equal(np.sort(out, axis=1), np.broadcast_to(np.arange(n), out.shape))
    distinct = {tuple(r) for r in out}
    if n <= 7:  # every derangement shows up
        assert distinct == {tuple(r) for r in derangement_table(n)}
    else:
        assert len(distinct) > 1
    if n > 7:  # large n goes through the rejection sampler in sample_derangement too
        out2 = np.asarray(jax.vmap(lambda k: sample_derangement(k, n))(jax.random.split(KEY, 200)))
        assert not (out2 == np.arange(n)).any()


def test_random_cycle_is_a_single_cycle():
    for k in jax.random.split(KEY, 20):
        c = np.asarray(random_cycle(k, 6))
        seen, i = [], 0
        for _ in range(6):
            seen.append(i)
            i = c[i]
        assert i == 0 and sorted(seen) == list(range(6))


# --- observations ----------------------------------------------------------------------


def test_observation_layout():
    env = cut(3, 2, vocab_size=3)
    robot_pos = [[0.1, 0.2], [0.9, 0.4], [0.5, 0.5]]
    target_pos = [[0.0, 1.0], [0.3, 0.3]]
    state = hand_state(robot_pos, target_pos, [1, 1, 0], [2, 0, 1], last_symbol=[2, 0, 3])
    obs = env.get_obs(state)
    rp, tp = np.asarray(robot_pos, np.float32), np.asarray(target_pos, np.float32)
    sym_blocks = np.concatenate([np.eye(4, dtype=np.float32)[w] for w in [2, 0, 3]])
    for i in range(3):
        expected = np.concatenate([(tp - rp[i]).reshape(-1), sym_blocks])
        assert obs[f"move_{i}"].shape == (2 * 2 + 3 * 4,) and obs[f"move_{i}"].dtype == jnp.float32
        np.testing.assert_allclose(obs[f"move_{i}"], expected, rtol=1e-6)
        assert bool(env.observation_space(f"move_{i}").contains(obs[f"move_{i}"]))
    # comm_i: one-hot known robot (3) then one-hot known target (2).
    np.testing.assert_array_equal(obs["comm_0"], [0, 0, 1, 1, 0])  # knows robot 2, target 0
    np.testing.assert_array_equal(obs["comm_1"], [1, 0, 0, 0, 1])  # knows robot 0, target 1
    np.testing.assert_array_equal(obs["comm_2"], [0, 1, 0, 0, 1])  # knows robot 1, target 1
    space = env.observation_space("comm_0")
    assert np.all(space.low == 0) and np.all(space.high == 1)
    move_space = env.observation_space("move_0")
    assert np.all(move_space.low[4:] == 0) and np.all(move_space.high[4:] == 1)


def test_symbols_emitted_at_t_are_seen_by_all_movement_agents_at_t_plus_1():
    env = cut(3, 2, vocab_size=4)
    _, state = env.reset(KEY)
    obs, state, *_ = env.step_env(KEY, state, act(env, [MOVE_NONE] * 3, [4, 0, 1]))
    np.testing.assert_array_equal(state.last_symbol, [4, 0, 1])
    blocks = np.concatenate([np.eye(5)[w] for w in [4, 0, 1]])
    for i in range(3):
        np.testing.assert_array_equal(obs[f"move_{i}"][4:], blocks)
    obs, state, *_ = env.step_env(KEY, state, act(env, [MOVE_NONE] * 3, [0, 2, 0]))
    blocks = np.concatenate([np.eye(5)[w] for w in [0, 2, 0]])
    for i in range(3):
        np.testing.assert_array_equal(obs[f"move_{i}"][4:], blocks)


def test_extreme_trajectory_stays_in_observation_and_global_spaces():
    env = cut(2, 2)
    state = hand_state([[0.0, 1.0], [1.0, 0.0]], [[1.0, 0.0], [0.0, 1.0]], [0, 1], [1, 0])
    space_m, space_g = env.observation_space("move_0"), env.global_state_space()
    for _ in range(env.episode_length):  # robot 0 accelerates up-right, robot 1 down-left all episode
        obs, state, *_ = env.step_env(KEY, state, act(env, [MOVE_UP, MOVE_DOWN], [0, 0]))
        assert bool(space_m.contains(obs["move_0"])) and bool(space_m.contains(obs["move_1"]))
        assert bool(space_g.contains(env.get_global_state(state)))
    np.testing.assert_allclose(state.robot_pos[0, 0], -env.delta * 25 * 24 / 2, rtol=1e-5)


# --- dynamics ---------------------------------------------------------------------------


def test_action_to_velocity_change_mapping():
    env = cut(2, 1)
    d = env.delta
    expected = {MOVE_UP: (-d, 0), MOVE_RIGHT: (0, d), MOVE_DOWN: (d, 0), MOVE_LEFT: (0, -d), MOVE_NONE: (0, 0)}
    for a, dv in expected.items():
        state = hand_state([[0.5, 0.5], [0.5, 0.5]], [[0.0, 0.0]], [0, 0], [1, 0])
        _, new, *_ = env.step_env(KEY, state, act(env, [a, MOVE_NONE], [0, 0]))
        np.testing.assert_allclose(new.robot_vel[0], dv, rtol=1e-6)
        np.testing.assert_array_equal(new.robot_pos[0], state.robot_pos[0])  # old velocity was 0


def test_dynamics_follow_x_plus_v_then_v_plus_dv_exactly():
    env = cut(3, 2)
    _, state = env.reset(KEY)
    rng = np.random.default_rng(0)
    x, v = np.asarray(state.robot_pos), np.asarray(state.robot_vel)
    dv_table = np.array([[-1, 0], [0, 1], [1, 0], [0, -1], [0, 0]], np.float32) * np.float32(env.delta)
    step = jax.jit(env.step_env)
    for _ in range(25):
        move = rng.integers(0, 5, 3)
        _, state, *_ = step(KEY, state, act(env, move, [0, 0, 0]))
        x, v = x + v, v + dv_table[move]
        np.testing.assert_array_equal(state.robot_pos, x)
        np.testing.assert_array_equal(state.robot_vel, v)
    np.testing.assert_array_equal(state.target_pos, env.reset(KEY)[1].target_pos)  # targets never move


# --- episode end and success -----------------------------------------------------------


def test_episode_ends_after_exactly_episode_length_steps():
    env = cut()
    _, state = env.reset(KEY)
    step_env, step = jax.jit(env.step_env), jax.jit(env.step)
    actions = act(env, [MOVE_RIGHT, MOVE_DOWN], [1, 2])
    s = state
    for t in range(1, 26):
        _, s, _, dones, infos = step_env(KEY, s, actions)
        assert int(s.step) == t
        assert all(bool(dones[a]) == (t == 25) for a in env.agents + ["__all__"])
        assert dones["__all__"].dtype == jnp.bool_ and infos["success"].dtype == jnp.bool_
    s = state
    for t in range(1, 26):
        _, s, _, dones, _ = step(jax.random.PRNGKey(t), s, actions)
    assert bool(dones["__all__"]) and int(s.step) == 0  # auto-reset
    assert not np.asarray(s.robot_vel).any()


def test_success_only_on_final_step_and_within_radius():
    env = cut(2, 2)
    T = env.episode_length
    at_target = hand_state([[0.2, 0.2], [0.7, 0.1]], [[0.2, 0.25], [0.7, 0.1]], [0, 1], [1, 0], step=T - 1)
    *_, dones, infos = env.step_env(KEY, at_target, act(env, [MOVE_NONE] * 2, [0, 0]))
    assert bool(dones["__all__"]) and bool(infos["success"])  # distances 0.05 and 0 <= 0.1
    early = at_target.replace(step=jnp.int32(T - 2))
    *_, dones, infos = env.step_env(KEY, early, act(env, [MOVE_NONE] * 2, [0, 0]))
    assert not bool(dones["__all__"]) and not bool(infos["success"])
    one_off = at_target.replace(robot_pos=jnp.array([[0.2, 0.2], [0.7, 0.3]], jnp.float32))
    *_, dones, infos = env.step_env(KEY, one_off, act(env, [MOVE_NONE] * 2, [0, 0]))
    assert bool(dones["__all__"]) and not bool(infos["success"])  # robot 1 is 0.2 away


# --- vocabulary -------------------------------------------------------------------------


def test_vocab_size_zero():
    env = cut(3, 2, vocab_size=0)
    for a in env.comm_agents:
        assert env.action_space(a).n == 1
    assert env.observation_space("move_0").shape == (2 * 2 + 3 * 1,)
    obs, state = env.reset(KEY)
    comm = env.handmade_comm_actions(state, "nocomm")
    actions = act(env, [MOVE_UP] * 3, [int(comm[a]) for a in env.comm_agents])
    obs, state, rewards, dones, _ = env.step_env(KEY, state, actions)
    np.testing.assert_array_equal(obs["move_2"][4:], [1, 1, 1])  # every symbol is the empty one
    with pytest.raises(ValueError, match=r"vocab_size >= n_robots \* n_targets = 6.*vocab_size=0"):
        env.handmade_comm_actions(state, "opt")


@pytest.mark.parametrize("n_robots, n_targets", [(2, 2), (3, 4), (4, 3)])
def test_opt_symbol_is_injective_over_associations(n_robots, n_targets):
    pairs = np.array(list(itertools.product(range(n_robots), range(n_targets))), np.int32)
    symbols = np.asarray(jax.jit(opt_symbol, static_argnums=2)(pairs[:, 0], pairs[:, 1], n_targets))
    assert len(set(symbols.tolist())) == n_robots * n_targets
    assert symbols.min() == 1 and symbols.max() == n_robots * n_targets  # never the empty symbol
    assert not np.asarray(nocomm_symbol(pairs[:, 0], pairs[:, 1])).any()
    # The env helper matches, and fits the smallest sufficient vocabulary.
    env = cut(n_robots, n_targets, vocab_size=n_robots * n_targets)
    _, state = env.reset(KEY)
    comm = env.handmade_comm_actions(state, "opt")
    for i, a in enumerate(env.comm_agents):
        assert int(comm[a]) == 1 + int(state.known_robot[i]) * n_targets + int(state.known_target[i])
        assert bool(env.action_space(a).contains(comm[a]))


def test_opt_symbol_rejects_a_too_small_vocabulary():
    with pytest.raises(ValueError, match=r"vocab_size >= n_robots \* n_targets = 6.*vocab_size=5"):
        opt_symbol(jnp.int32(0), jnp.int32(0), 3, n_robots=2, vocab_size=5)
    with pytest.raises(ValueError, match="policy='best'"):
        cut().handmade_comm_actions(cut().reset(KEY)[1], "best")


# --- global state -----------------------------------------------------------------------


def test_global_state_layout():
    env = cut(2, 3, vocab_size=1)
    state = hand_state(
        [[0.1, 0.2], [0.3, 0.4]], [[0.5, 0.6], [0.7, 0.8], [0.9, 1.0]], [2, 0], [1, 0],
        robot_vel=[[0.02, 0.0], [0.0, -0.04]], last_symbol=[1, 0], step=5,
    )
    g = np.asarray(env.get_global_state(state))
    expected = np.concatenate(
        [
            [0.1, 0.2, 0.3, 0.4], [0.02, 0.0, 0.0, -0.04], [0.5, 0.6, 0.7, 0.8, 0.9, 1.0],
            [0, 0, 1, 1, 0, 0],  # robot_target one-hot
            [0, 1, 1, 0],  # known_robot one-hot
            [1, 0, 0, 0, 0, 1],  # known_target = robot_target[known_robot] = [0, 2]
            [0, 1, 1, 0],  # last_symbol one-hot (W + 1 = 2)
            [5 / 25],
        ]
    )
    assert g.dtype == np.float32 and g.shape == env.global_state_space().shape
    np.testing.assert_allclose(g, expected, rtol=1e-6)


def test_optional_damping_and_velocity_observation():
    env = jaxmarl_sem.make("cut", damping=0.25, observe_velocity=True, vocab_size=2)
    _, state = env.reset(jax.random.PRNGKey(0))
    state = state.replace(robot_vel=jnp.full((2, 2), 0.04, jnp.float32))
    moves = {a: jnp.int32(4) for a in env.agents}  # no velocity change, empty symbols
    obs, nxt, *_ = env.step_env(jax.random.PRNGKey(1), state, moves)
    np.testing.assert_allclose(nxt.robot_pos, state.robot_pos + 0.04, atol=1e-6)
    np.testing.assert_allclose(nxt.robot_vel, 0.03, atol=1e-6)
    assert obs["move_0"].shape == (2 * 2 + 2 * 3 + 2,)
    np.testing.assert_allclose(obs["move_1"][-2:], nxt.robot_vel[1], atol=1e-6)
    with pytest.raises(ValueError, match="damping"):
        jaxmarl_sem.make("cut", damping=1.0)
