"""predator_prey: capture rules from hand-built states, and a differential test against MPE2 simple_tag."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxmarl_sem
from envs.predator_prey import PredatorPrey, PredatorPreyState

FAR = [(-0.9, 0.9), (0.9, -0.9), (0.9, 0.9), (-0.9, -0.9)]  # corners, for entities that must stay out of the way


def make_state(env, pos, vel=None, step=0):
    """A state with the given entity positions ([E, 2], entity order) and velocities ([M, 2])."""
    pos = jnp.asarray(pos, jnp.float32)
    assert pos.shape == (env.num_entities, 2)
    vel = jnp.zeros((env.num_movable, 2), jnp.float32) if vel is None else jnp.asarray(vel, jnp.float32)
    return PredatorPreyState(
        step=jnp.int32(step),
        pos=pos,
        vel=vel,
        captured=jnp.zeros((env.num_prey,), bool),
        prey_large=jnp.asarray(np.arange(env.num_prey) >= env.num_small_prey),
    )


def noop(env):
    return {a: jnp.int32(0) for a in env.agents}


KEY = jax.random.PRNGKey(0)


# --- configuration ------------------------------------------------------------


def test_default_is_semdiv_configuration():
    env = jaxmarl_sem.make("predator_prey")
    assert env.agents == ["adversary_0", "adversary_1"]
    assert (env.num_small_prey, env.num_large_prey, env.num_obstacles) == (1, 1, 2)
    assert env.time_limit == 25 and env.end_on_capture and env.large_prey_catchers == 2
    assert env.prey_policy == "heuristic" and env.reward_mode == "capture"
    # [vel 2, pos 2, 2 obstacles 4, 3 other movable 6, 2 prey velocities 4]
    assert env.observation_space("adversary_0").shape == (18,)
    _, state = env.reset(KEY)
    assert state.pos.shape == (6, 2) and state.vel.shape == (4, 2)
    assert state.pos.dtype == jnp.float32 and state.vel.dtype == jnp.float32
    assert state.prey_large.tolist() == [False, True]
    assert env.get_global_state(state).shape == env.global_state_space().shape == (6 * 2 + 4 * 2 + 2 + 1,)
    assert env.get_global_state(state).dtype == jnp.float32


@pytest.mark.parametrize(
    "kwargs, fragment",
    [
        (dict(num_predators=0), "num_predators=0"),
        (dict(num_small_prey=-1), "num_small_prey=-1"),
        (dict(num_small_prey=0, num_large_prey=0), "at least one prey"),
        (dict(time_limit=0), "time_limit=0"),
        (dict(time_limit=2.5), "time_limit=2.5"),
        (dict(large_prey_catchers=3), "large_prey_catchers=3"),
        (dict(prey_policy="learned"), "prey_policy='learned'"),
        (dict(reward_mode="dense"), "reward_mode='dense'"),
        (dict(reward_mode="tag", end_on_capture=True), "end_on_capture=True"),
        (dict(end_on_capture="yes"), "end_on_capture='yes'"),
        (dict(damping=1.0), "damping=1.0"),
        (dict(dt=0.0), "dt=0.0"),
        (dict(predator_size=-0.1), "predator_size=-0.1"),
        (dict(small_prey_reward=float("nan")), "small_prey_reward=nan"),
        (dict(prey_flee_radius=0), "prey_flee_radius=0"),
    ],
)
def test_bad_arguments_raise_with_name_value_and_valid_range(kwargs, fragment):
    with pytest.raises(ValueError) as err:
        PredatorPrey(**kwargs)
    message = str(err.value)
    assert fragment in message and "must" in message


# --- capture rules ---------------------------------------------------------------


def rules_env(**kwargs):
    return PredatorPrey(small_prey_reward=2.0, large_prey_reward=7.0, prey_noise=0.0, **kwargs)


def test_one_predator_touching_small_prey_captures_it():
    env = rules_env()
    # predator 0 touches the small prey (distance 0.1 < 0.075 + 0.05); everything else far apart
    state = make_state(env, [(0.0, 0.0), FAR[0], (0.1, 0.0), FAR[1], FAR[2], FAR[3]])
    _, new, rewards, dones, infos = env.step_env(KEY, state, noop(env))
    assert float(rewards["adversary_0"]) == 2.0 and float(rewards["adversary_1"]) == 2.0  # shared
    assert int(infos["captured_small"]) == 1 and int(infos["captured_large"]) == 0
    assert bool(dones["__all__"]) and bool(dones["adversary_0"]) and bool(infos["success"])
    assert new.captured.tolist() == [True, False]
    assert int(new.step) == 1


def test_one_predator_touching_large_prey_does_not_capture_it():
    env = rules_env()
    # predator 0 touches the large prey (distance 0.15 < 0.075 + 0.1), predator 1 is far away
    state = make_state(env, [(0.0, 0.0), FAR[0], FAR[1], (0.15, 0.0), FAR[2], FAR[3]])
    _, new, rewards, dones, infos = env.step_env(KEY, state, noop(env))
    assert float(rewards["adversary_0"]) == 0.0
    assert int(infos["captured_large"]) == 0 and int(infos["captured_small"]) == 0
    assert not bool(dones["__all__"]) and not bool(infos["success"])
    assert not bool(new.captured.any())


def test_two_predators_touching_large_prey_capture_it():
    env = rules_env()
    state = make_state(env, [(-0.15, 0.0), (0.15, 0.0), FAR[1], (0.0, 0.0), FAR[2], FAR[3]])
    _, new, rewards, dones, infos = env.step_env(KEY, state, noop(env))
    assert float(rewards["adversary_0"]) == 7.0 and float(rewards["adversary_1"]) == 7.0
    assert int(infos["captured_large"]) == 1 and int(infos["captured_small"]) == 0
    assert bool(dones["__all__"]) and bool(infos["success"])
    assert new.captured.tolist() == [False, True]


def test_large_prey_catchers_sets_the_number_of_predators_needed():
    env = rules_env(num_predators=3, large_prey_catchers=3)
    two = make_state(env, [(-0.15, 0.0), (0.15, 0.0), FAR[0], FAR[1], (0.0, 0.0), FAR[2], FAR[3]])
    assert int(env.step_env(KEY, two, noop(env))[4]["captured_large"]) == 0
    three = make_state(env, [(-0.15, 0.0), (0.15, 0.0), (0.0, 0.15), FAR[1], (0.0, 0.0), FAR[2], FAR[3]])
    _, _, rewards, dones, infos = env.step_env(KEY, three, noop(env))
    assert int(infos["captured_large"]) == 1 and float(rewards["adversary_2"]) == 7.0 and bool(dones["__all__"])


def test_small_and_large_captures_on_one_step_add_up():
    env = rules_env(num_predators=3)
    # predator 2 on the small prey, predators 0 and 1 on the large prey
    state = make_state(env, [(-0.15, 0.0), (0.15, 0.0), (0.6, 0.6), (0.7, 0.6), (0.0, 0.0), FAR[2], FAR[3]])
    _, _, rewards, _, infos = env.step_env(KEY, state, noop(env))
    assert float(rewards["adversary_0"]) == 9.0
    assert int(infos["captured_small"]) == 1 and int(infos["captured_large"]) == 1


def test_touching_is_measured_after_the_physics_update():
    env = rules_env()
    # distance 0.13 > 0.125: not touching now, but the predator moves 0.01 towards the prey this step
    vel = [(0.1, 0.0), (0.0, 0.0), (0.0, 0.0), (0.0, 0.0)]
    state = make_state(env, [(0.0, 0.0), FAR[0], (0.13, 0.0), FAR[1], FAR[2], FAR[3]], vel=vel)
    _, _, rewards, _, infos = env.step_env(KEY, state, noop(env))
    assert int(infos["captured_small"]) == 1 and float(rewards["adversary_0"]) == 2.0


def test_without_end_on_capture_the_prey_respawns_and_the_episode_goes_on():
    env = rules_env(end_on_capture=False, time_limit=3)
    state = make_state(env, [(0.0, 0.0), FAR[0], (0.1, 0.0), FAR[1], FAR[2], FAR[3]])
    _, new, rewards, dones, infos = env.step_env(KEY, state, noop(env))
    assert float(rewards["adversary_0"]) == 2.0 and int(infos["captured_small"]) == 1
    assert not bool(dones["__all__"]) and not bool(infos["success"])  # success is reported on the final step
    assert bool(new.captured[0])
    assert not np.allclose(np.asarray(new.pos[2]), [0.1, 0.0])  # respawned ...
    assert np.all(np.abs(np.asarray(new.pos[2])) <= 1.0) and np.all(np.asarray(new.vel[2]) == 0.0)  # ... at rest
    np.testing.assert_array_equal(new.pos[3], state.pos[3])  # the large prey was not captured
    state = new
    for expected_done in [False, True]:
        _, state, _, dones, infos = env.step_env(KEY, state, noop(env))
        assert bool(dones["__all__"]) == expected_done
    assert bool(infos["success"]) and int(state.step) == 3


@pytest.mark.parametrize(
    "kwargs",
    [dict(time_limit=1), dict(), dict(end_on_capture=False, reward_mode="tag", time_limit=7)],
)
def test_time_limit_ends_the_episode_after_exactly_time_limit_steps(kwargs):
    env = PredatorPrey(prey_noise=0.0, **kwargs)
    # predators in one corner, prey in the opposite one (outside the flee radius): no capture possible
    state = make_state(env, [(-0.9, -0.9), (-0.7, -0.9), (0.8, 0.8), (0.6, 0.9), (-0.5, 0.5), (0.5, -0.5)])
    step = jax.jit(env.step_env)
    for t in range(1, env.time_limit + 1):
        _, state, rewards, dones, infos = step(KEY, state, noop(env))
        assert int(state.step) == t
        assert bool(dones["__all__"]) == (t == env.time_limit), f"done at step {t}"
        assert all(bool(dones[a]) == (t == env.time_limit) for a in env.agents)
        assert float(rewards["adversary_0"]) == 0.0
    assert not bool(infos["success"])
    # the auto-resetting step starts a new episode at step 0 exactly then
    state = make_state(env, np.asarray(state.pos), step=env.time_limit - 1)
    _, after, _, dones, _ = env.step(KEY, state, noop(env))
    assert bool(dones["__all__"]) and int(after.step) == 0


def test_heuristic_prey_flee_a_nearby_predator():
    env = PredatorPrey(prey_noise=0.0)
    state = make_state(env, [(0.0, 0.0), FAR[0], (0.3, 0.0), (0.0, -0.4), FAR[2], FAR[3]])
    step = jax.jit(env.step_env)
    s = state
    for _ in range(3):
        _, s, _, _, _ = step(KEY, s, noop(env))
    assert float(s.pos[2, 0]) > 0.35 and abs(float(s.pos[2, 1])) < 1e-6  # small prey ran away along +x
    assert float(s.pos[3, 1]) < -0.42 and abs(float(s.pos[3, 0])) < 1e-6  # large prey along -y
    assert float(s.vel[2, 0]) > 0 and float(s.vel[3, 1]) < 0
    # a prey without predators in range (and no noise) stands still
    far = make_state(env, [(-0.9, -0.9), (-0.9, -0.7), (0.5, 0.5), (0.3, 0.6), (-0.5, 0.5), (0.5, -0.5)])
    _, s, _, _, _ = step(KEY, far, noop(env))
    np.testing.assert_allclose(np.asarray(s.vel[2:]), 0.0, atol=1e-12)  # (contact-force tails ~1e-34)
    # with the default noise the mean flight is still away from the predator
    noisy = PredatorPrey()
    keys = jax.random.split(KEY, 64)
    _, s, _, _, _ = jax.vmap(noisy.step_env, in_axes=(0, None, None))(keys, state, noop(noisy))
    assert float(jnp.mean(s.vel[:, 2, 0])) > 0.1


def test_heuristic_prey_turn_back_at_the_boundary():
    env = PredatorPrey(prey_noise=0.0)
    state = make_state(env, [FAR[3], (-0.9, -0.7), (0.97, 0.0), (0.0, -0.97), (-0.5, 0.5), (0.5, -0.3)])
    _, s, _, _, _ = env.step_env(KEY, state, noop(env))
    assert float(s.vel[2, 0]) < 0 and float(s.vel[3, 1]) > 0


def test_tag_mode_and_external_prey_rewards():
    env = PredatorPrey(prey_policy="external", reward_mode="tag")
    assert env.agents == ["adversary_0", "adversary_1", "agent_0", "agent_1"]
    # both predators touch the small prey, which sits past the boundary-penalty line at x = 0.95
    state = make_state(env, [(0.95, 0.1), (0.95, -0.1), (0.95, 0.0), FAR[1], (-0.5, 0.5), (0.0, 0.5)])
    _, new, rewards, dones, infos = env.step_env(KEY, state, noop(env))
    assert float(rewards["adversary_0"]) == pytest.approx(20.0) and float(rewards["adversary_1"]) == pytest.approx(20.0)
    assert float(rewards["agent_0"]) == pytest.approx(-20.0 - 0.5, abs=1e-5)  # 2 collisions, bound(0.95) = 0.5
    assert float(rewards["agent_1"]) == pytest.approx(0.0, abs=1e-5)  # untouched, |x| = |y| = 0.9
    assert not bool(dones["__all__"])  # tag episodes only end at the time limit
    assert int(infos["captured_small"]) == 1


def test_external_prey_boundary_penalty_matches_simple_tag():
    env = PredatorPrey(prey_policy="external", reward_mode="tag", num_large_prey=0)
    for x, expected in [(0.5, 0.0), (0.95, 0.5), (1.2, np.exp(0.4)), (3.0, 10.0)]:
        state = make_state(env, [FAR[0], FAR[1], (x, 0.0), (-0.5, 0.5), (0.0, 0.5)])
        _, _, rewards, _, _ = env.step_env(KEY, state, noop(env))
        assert float(rewards["agent_0"]) == pytest.approx(-expected, rel=1e-5, abs=1e-5)


def test_observation_layout():
    env = PredatorPrey()
    pos = np.array([(0.1, 0.2), (-0.3, 0.4), (0.5, -0.6), (0.7, 0.8), (-0.2, -0.1), (0.3, 0.0)], np.float32)
    vel = np.array([(0.01, 0.02), (0.03, 0.04), (0.05, 0.06), (0.07, 0.08)], np.float32)
    obs = env.get_obs(make_state(env, pos, vel))
    for i in range(2):
        others = [j for j in range(4) if j != i]
        expected = np.concatenate(
            [vel[i], pos[i], (pos[4:] - pos[i]).ravel(), (pos[others] - pos[i]).ravel(), vel[2:].ravel()]
        )
        np.testing.assert_allclose(obs[f"adversary_{i}"], expected, atol=1e-6)
    ext = PredatorPrey(prey_policy="external")
    obs = ext.get_obs(make_state(ext, pos, vel))
    expected = np.concatenate([vel[3], pos[3], (pos[4:] - pos[3]).ravel(), (pos[:3] - pos[3]).ravel(), vel[2]])
    np.testing.assert_allclose(obs["agent_1"], expected, atol=1e-6)
    assert ext.observation_space("agent_1").shape == expected.shape


def test_continuous_actions_match_discrete_ones():
    disc, cont = PredatorPrey(prey_noise=0.0), PredatorPrey(prey_noise=0.0, continuous_actions=True)
    assert cont.action_space("adversary_0").shape == (5,)
    state = make_state(disc, [(0.0, 0.0), (0.5, 0.0), FAR[0], FAR[1], FAR[2], FAR[3]])
    for action in range(5):
        one_hot = jnp.zeros((5,)).at[action].set(1.0)
        _, s_d, _, _, _ = disc.step_env(KEY, state, {a: jnp.int32(action) for a in disc.agents})
        _, s_c, _, _, _ = cont.step_env(KEY, state, {a: one_hot for a in cont.agents})
        np.testing.assert_allclose(s_c.vel, s_d.vel, atol=1e-7)


def test_random_predators_rarely_capture_and_chasing_predators_often_do():
    env = PredatorPrey()
    batch = 256

    def episode(key, chase):
        k_reset, key = jax.random.split(key)
        _, state = env.reset(k_reset)

        def body(carry, k):
            state, done, success = carry
            k_act, k_step = jax.random.split(k)
            if chase:  # both predators run at the small prey (MPE direction closest to the offset, braked)
                offset = state.pos[2] - state.pos[:2] - 0.3 * state.vel[:2]
                dirs = jnp.array([[-1, 0], [1, 0], [0, -1], [0, 1]], jnp.float32)
                acts = jnp.argmax(offset @ dirs.T, axis=-1) + 1
            else:
                acts = jax.random.randint(k_act, (2,), 0, 5)
            _, state, _, dones, infos = env.step_env(k_step, state, {a: acts[i] for i, a in enumerate(env.agents)})
            return (state, done | dones["__all__"], success | (~done & infos["success"])), None

        (_, _, success), _ = jax.lax.scan(body, (state, False, False), jax.random.split(key, env.time_limit))
        return success

    keys = jax.random.split(jax.random.PRNGKey(5), batch)
    random_rate = float(jax.jit(jax.vmap(lambda k: episode(k, False)))(keys).mean())
    chase_rate = float(jax.jit(jax.vmap(lambda k: episode(k, True)))(keys).mean())
    assert random_rate < 0.1, random_rate  # about 0.02-0.05, mostly prey that start next to a predator
    assert chase_rate > 0.3, chase_rate  # about 0.4 (a lead-pursuit script: about 0.65)


# --- differential tests against MPE2 simple_tag -----------------------------------------------
#
# MPE2 integrates in float64, we in float32. Free-running trajectories agree to a few 1e-5 with random
# actions; in long chains of contacts (predators pressing on a prey) the soft contact force roughly
# doubles a position error per step, so float32 rounding can grow past 1e-4 there. Contact-heavy play
# is therefore checked one transition at a time, re-synchronised from MPE2's state every step.


def simple_tag_pair(num_good, num_adversaries, num_obstacles, continuous=False):
    simple_tag = pytest.importorskip("mpe2.simple_tag_v4")
    ref = simple_tag.parallel_env(
        num_good=num_good,
        num_adversaries=num_adversaries,
        num_obstacles=num_obstacles,
        max_cycles=25,
        continuous_actions=continuous,
    )
    env = PredatorPrey(
        num_predators=num_adversaries,
        num_small_prey=num_good,
        num_large_prey=0,
        num_obstacles=num_obstacles,
        prey_policy="external",
        reward_mode="tag",
        end_on_capture=False,
        time_limit=25,
        continuous_actions=continuous,
    )
    assert env.agents == ref.possible_agents
    for a in env.agents:
        assert env.observation_space(a).shape == ref.observation_space(a).shape
    return env, ref


def world_state(env, world, step=0):
    return make_state(
        env, np.array([e.state.p_pos for e in world.entities]), np.array([a.state.p_vel for a in world.agents]), step
    )


def assert_step_matches(env, world, ref_out, out, atol, where):
    ref_obs, ref_rew, ref_term, ref_trunc, _ = ref_out
    obs, state, rewards, dones, _ = out
    for a in env.agents:
        np.testing.assert_allclose(obs[a], ref_obs[a], atol=atol, err_msg=f"obs {a} {where}")
        assert float(rewards[a]) == pytest.approx(ref_rew[a], abs=atol), f"reward {a} {where}"
        assert bool(dones[a]) == (ref_term[a] or ref_trunc[a]), f"done {a} {where}"
    np.testing.assert_allclose(state.pos, np.array([e.state.p_pos for e in world.entities]), atol=atol, err_msg=where)
    np.testing.assert_allclose(state.vel, np.array([a.state.p_vel for a in world.agents]), atol=atol, err_msg=where)


@pytest.mark.parametrize(
    "num_good, num_adversaries, num_obstacles, episodes, continuous",
    [(1, 3, 2, 20, False), (2, 2, 1, 5, False), (1, 3, 2, 4, True)],
)
def test_trajectories_match_mpe2_simple_tag(num_good, num_adversaries, num_obstacles, episodes, continuous):
    """Same initial state, same random actions: same observations, rewards, dynamics and episode length."""
    env, ref = simple_tag_pair(num_good, num_adversaries, num_obstacles, continuous)
    step, get_obs = jax.jit(env.step_env), jax.jit(env.get_obs)
    rng = np.random.default_rng(0)
    for episode in range(episodes):
        ref_obs, _ = ref.reset(seed=episode)
        world = ref.unwrapped.world
        state = world_state(env, world)
        obs = get_obs(state)
        for a in env.agents:
            np.testing.assert_allclose(obs[a], ref_obs[a], atol=1e-4)
        length = 0
        while ref.agents:
            if continuous:
                actions = {a: rng.random(5).astype(np.float32) for a in ref.agents}
            else:
                actions = {a: int(rng.integers(5)) for a in ref.agents}
            ref_out = ref.step(actions)
            out = step(jax.random.PRNGKey(length), state, {a: jnp.asarray(v) for a, v in actions.items()})
            state = out[1]
            length += 1
            assert_step_matches(env, world, ref_out, out, 1e-4, f"episode {episode} step {length}")
            assert bool(out[3]["__all__"]) == (not ref.agents)
        assert length == 25 and int(state.step) == 25


def _chasing_actions(rng, world, names, num_adversaries):
    """Predators mostly run at a prey (so they collide and push), everyone else acts at random."""
    dirs = np.array([[-1, 0], [1, 0], [0, -1], [0, 1]])
    prey = [a.state.p_pos for a in world.agents[num_adversaries:]]
    actions = {}
    for i, name in enumerate(names):
        if i < num_adversaries and rng.random() < 0.8:
            offset = prey[rng.integers(len(prey))] - world.agents[i].state.p_pos
            actions[name] = int(np.argmax(dirs @ offset)) + 1
        else:
            actions[name] = int(rng.integers(5))
    return actions


@pytest.mark.parametrize("num_good, num_adversaries, num_obstacles", [(1, 3, 2), (2, 2, 1)])
def test_contact_heavy_transitions_match_mpe2_simple_tag(num_good, num_adversaries, num_obstacles):
    """Every transition of chasing episodes, from MPE2's exact state: contact forces, collisions, rewards."""
    env, ref = simple_tag_pair(num_good, num_adversaries, num_obstacles)
    step = jax.jit(env.step_env)
    rng = np.random.default_rng(1)
    collisions = 0
    for episode in range(8):
        ref.reset(seed=100 + episode)
        world = ref.unwrapped.world
        t = 0
        while ref.agents:
            state = world_state(env, world, step=t)
            actions = _chasing_actions(rng, world, ref.agents, num_adversaries)
            ref_out = ref.step(actions)
            out = step(jax.random.PRNGKey(t), state, {a: jnp.asarray(v) for a, v in actions.items()})
            t += 1
            assert_step_matches(env, world, ref_out, out, 1e-5, f"episode {episode} step {t}")
            assert int(out[1].step) == t and bool(out[3]["__all__"]) == (not ref.agents)
            collisions += int(round(float(out[2]["adversary_0"]) / 10.0))
        assert t == 25
    assert collisions >= 20, f"only {collisions} predator-prey collisions: the test should exercise contacts"
