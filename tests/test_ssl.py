"""Rule tests of the SSL field (envs/ssl) from hand-built states.

One 1v1 env serves every physics test through a single compiled
``jit(vmap(step_env))`` over a batch of ``B`` hand-built scenes, so the module
compiles the MJX step once (plus a cheap reset for the 3v3 shape check and one
scripted football episode).
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxmarl_sem
from envs.ssl import scenarios
from envs.ssl.env import BALL_SPEED_LIMIT, D_EGO, D_ENT, EVENT_GOAL_BLUE, EVENT_GOAL_YELLOW, EVENT_OUT, SSLEnv

B = 4  # scenes per batched step
BLUE, YELLOW = 0, 3  # slots of blue_0 and yellow_0 with max_robots_per_team=3


@pytest.fixture(scope="module")
def env():
    # max_kick_speed=10 lets a full kick command ask for 10 m/s, above the 6.5 m/s rule limit.
    return SSLEnv(num_blue=1, num_yellow=1, max_robots_per_team=3, max_kick_speed=10.0, obs_noise=False)


@pytest.fixture(scope="module")
def vstep(env):
    return jax.jit(jax.vmap(env.step_env))


def scene(env, blue=(-1.0, -2.0, 0.0), yellow=(1.0, -2.0, np.pi), ball=(0.0, 2.0), ball_vel=(0.0, 0.0)):
    """A state with blue_0 and yellow_0 at ``(x, y, yaw)`` and the ball at rest or rolling."""
    _, state = env.reset(jax.random.PRNGKey(0))
    pos = np.array(state.robot_pos)
    yaw = np.array(state.robot_yaw)
    pos[BLUE], yaw[BLUE] = blue[:2], blue[2]
    pos[YELLOW], yaw[YELLOW] = yellow[:2], yellow[2]
    zeros = np.zeros_like(pos)
    return env.set_bodies(state, robot_pos=pos, robot_yaw=yaw, robot_vel=zeros, robot_omega=np.zeros(len(yaw)),
                          ball_pos=np.array(ball), ball_vel=np.array(ball_vel))


def batch(states):
    assert len(states) == B
    return jax.tree.map(lambda *xs: jnp.stack(xs), *states)


def actions(blue, yellow=(0.0, 0.0, 0.0, -1.0)):
    """Per-scene actions: ``blue`` / ``yellow`` are one action or ``B`` actions."""
    def arr(a):
        a = jnp.asarray(a, jnp.float32)
        return jnp.broadcast_to(a, (B, 4)) if a.ndim == 1 else a
    return {"blue_0": arr(blue), "yellow_0": arr(yellow)}


def run(vstep, states, acts, steps):
    """``steps`` batched control steps (no reset); returns the per-step states and infos."""
    keys = jax.random.split(jax.random.PRNGKey(1), steps)
    traj, infos = [], []
    for k in keys:
        _, states, rewards, dones, info = vstep(jax.random.split(k, B), states, acts)
        traj.append(states)
        infos.append((rewards, dones, info))
    return traj, infos


def first_event(traj):
    ev = np.stack([np.asarray(s.event) for s in traj])  # [T, B]
    return np.array([ev[np.nonzero(ev[:, b])[0][0], b] if ev[:, b].any() else 0 for b in range(B)])


def test_model_loads_and_steps_under_jit_vmap(env, vstep):
    assert env.jacobian in ("sparse", "dense")
    obs, states = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(0), B))
    for a in env.agents:
        assert obs[a].shape == (B, env.obs_dim)
    key = jax.random.PRNGKey(2)
    for _ in range(3):
        key, k1, k2 = jax.random.split(key, 3)
        acts = {a: jax.random.uniform(k, (B, 4), minval=-1, maxval=1)
                for a, k in zip(env.agents, jax.random.split(k1, 2))}
        obs, states, rewards, dones, infos = vstep(jax.random.split(k2, B), states, acts)
    assert bool(jnp.all(jnp.isfinite(states.qpos))) and bool(jnp.all(jnp.isfinite(states.qvel)))
    assert states.step.tolist() == [3] * B
    assert rewards["blue_0"].shape == (B,) and dones["__all__"].dtype == jnp.bool_
    assert infos["reward_terms/score"].shape == (B, env.num_agents)
    # Inactive slots stay parked and still.
    inactive = ~np.asarray(env.slot_active)
    np.testing.assert_allclose(np.asarray(states.robot_pos)[:, inactive], np.broadcast_to(env.park_pos[inactive],
                               (B, inactive.sum(), 2)))


def test_kicked_ball_never_exceeds_speed_limit(env, vstep):
    headings = [0.0, np.pi / 2, np.pi, -np.pi / 4]
    states = []
    for h in headings:
        ball = np.array([np.cos(h), np.sin(h)]) * env.dribbler_point
        states.append(scene(env, blue=(0.0, 0.0, h), ball=tuple(ball)))
    # Full kick command = 10 m/s with max_kick_speed=10, while driving forward at full speed.
    traj, _ = run(vstep, batch(states), actions((1.0, 0.0, 0.0, 1.0)), 4)
    speeds = np.stack([np.linalg.norm(np.asarray(s.ball_vel), axis=-1) for s in traj])
    assert speeds.max() <= BALL_SPEED_LIMIT + 1e-4
    assert np.asarray(traj[0].kicked)[:, BLUE].all()
    assert (speeds[0] > 0.9 * BALL_SPEED_LIMIT).all(), speeds[0]
    direction = np.asarray(traj[0].ball_vel) / speeds[0][:, None]
    np.testing.assert_allclose(direction, np.stack([np.cos(headings), np.sin(headings)], -1), atol=0.05)
    assert (np.asarray(traj[0].kick_cooldown)[:, BLUE] > 0).all()


def test_goals_and_ball_out(env, vstep):
    states = batch([
        scene(env, ball=(4.3, 0.1), ball_vel=(3.0, 0.0)),  # into the yellow goal: blue scores
        scene(env, ball=(-4.3, -0.2), ball_vel=(-3.0, 0.0)),  # into the blue goal: yellow scores
        # Over the touch line, last touched by yellow.
        scene(env, ball=(1.0, 2.9), ball_vel=(0.0, 2.0)).replace(last_touch_team=jnp.int32(1)),
        scene(env, ball=(4.3, 1.2), ball_vel=(3.0, 0.0)),  # over the goal line beside the goal
    ])
    traj, infos = run(vstep, states, actions((0.0, 0.0, 0.0, -1.0)), 6)
    assert first_event(traj).tolist() == [EVENT_GOAL_BLUE, EVENT_GOAL_YELLOW, EVENT_OUT, EVENT_OUT]
    done_step = [next(t for t, (_, d, _) in enumerate(infos) if d["__all__"][b]) for b in range(B)]
    rewards, _, info = infos[done_step[0]]
    assert bool(info["goal_blue"][0]) and bool(info["success"][0])
    assert float(info["reward_terms/score"][0, 0]) == 1.0 and float(info["reward_terms/score"][0, 1]) == -1.0
    assert float(rewards["blue_0"][0]) > 50 > -50 > float(rewards["yellow_0"][0])
    _, _, info = infos[done_step[1]]
    assert bool(info["goal_yellow"][1]) and not bool(info["success"][1])
    _, _, info = infos[done_step[2]]
    assert bool(info["ball_out"][2]) and not bool(info["success"][2])
    assert info["reward_terms/ball_out"][2].tolist() == [0.0, -1.0], "the team that touched it last pays"


def test_full_speed_goals_are_never_missed(env, vstep):
    """6.5 m/s shots from close range score although the ball moves 0.33 m per control step."""
    rp = env.dribbler_point
    shots = []
    for x, y, h in [(4.2, 0.0, 0.0), (3.9, 0.3, -0.5), (4.05, -0.35, 0.6)]:
        shots.append(scene(env, blue=(x, y, h), ball=(x + rp * np.cos(h), y + rp * np.sin(h))))
    # yellow_0 shoots into the blue goal.
    shots.append(scene(env, blue=(1.0, -2.0, 0.0), yellow=(-4.2, 0.1, np.pi), ball=(-4.2 - rp, 0.1)))
    kick = (0.0, 0.0, 0.0, 1.0)
    traj, _ = run(vstep, batch(shots), actions([kick, kick, kick, (0, 0, 0, -1)], [(0, 0, 0, -1)] * 3 + [kick]), 3)
    assert first_event(traj).tolist() == [EVENT_GOAL_BLUE] * 3 + [EVENT_GOAL_YELLOW]
    speeds = np.linalg.norm(np.asarray(traj[0].ball_vel), axis=-1)
    assert (speeds > 6.0).all(), speeds


def test_fast_ball_bounces_off_robots_and_posts(env, vstep):
    states = batch([
        scene(env, blue=(0.0, 0.0, 0.0), ball=(-0.8, 0.0), ball_vel=(6.5, 0.0)),  # head-on at 6.5 m/s
        scene(env, blue=(0.0, 0.0, 0.0), ball=(-0.8, 0.06), ball_vel=(6.5, 0.0)),  # glancing
        scene(env, blue=(0.0, 0.0, 1.0), ball=(-0.8, 0.0), ball_vel=(4.0, 0.0)),  # a turned robot
        scene(env, ball=(4.1, env.field.goal_half_width + 0.01), ball_vel=(6.5, 0.0)),  # onto the goal post
    ])
    traj, _ = run(vstep, states, actions((0.0, 0.0, 0.0, -1.0)), 4)
    ball_x = np.stack([np.asarray(s.ball_pos)[:, 0] for s in traj])  # [T, B]
    assert (ball_x[:, [0, 2]] < -0.09).all(), "a head-on ball never passes through the robot"
    assert (np.asarray(traj[-1].ball_vel)[[0, 2], 0] < 0).all(), "it bounces back"
    # The glancing ball slides off the robot's round front (frictionless contact) and never enters it.
    for s in traj:
        assert float(np.linalg.norm(np.asarray(s.ball_pos)[1] - np.asarray(s.robot_pos)[1, BLUE])) > 0.09
    assert float(traj[-1].ball_vel[1, 1]) > 1.0, "deflected sideways"
    assert first_event(traj)[3] == 0 and float(traj[-1].ball_vel[3, 0]) < 0, "the post sends it back"


def test_forward_command_moves_forward_at_any_heading(env, vstep):
    headings = np.array([0.0, 2.0, -2.5, np.pi / 2])
    states = batch([scene(env, blue=(0.0, 0.0, h), ball=(-3.0, -2.5)) for h in headings])
    traj, _ = run(vstep, states, actions((1.0, 0.0, 0.0, -1.0)), 12)
    end = traj[-1]
    disp = np.asarray(end.robot_pos)[:, BLUE]
    direction = disp / np.linalg.norm(disp, axis=-1, keepdims=True)
    np.testing.assert_allclose(direction, np.stack([np.cos(headings), np.sin(headings)], -1), atol=0.02)
    speed = np.linalg.norm(np.asarray(end.robot_vel)[:, BLUE], axis=-1)
    np.testing.assert_allclose(speed, env.max_speed, rtol=0.1)
    np.testing.assert_allclose(np.asarray(end.robot_yaw)[:, BLUE], headings, atol=0.02)


def test_ball_rolling_deceleration(env, vstep):
    states = batch([scene(env, ball=(-2.0, 0.0), ball_vel=(v, 0.0)) for v in (1.0, 2.0, 3.0, 4.0)])
    steps = 10
    traj, _ = run(vstep, states, actions((0.0, 0.0, 0.0, -1.0)), steps)
    v_end = np.linalg.norm(np.asarray(traj[-1].ball_vel), axis=-1)
    decel = (np.array([1.0, 2.0, 3.0, 4.0]) - v_end) / (steps * env.control_dt)
    np.testing.assert_allclose(decel, 0.5, atol=0.03)


def test_dribbler_holds_ball_and_opponent_can_take_it(env, vstep):
    rp = env.dribbler_point
    hold = scene(env, blue=(0.0, 0.0, 0.0), ball=(rp, 0.0))
    # The opponent drives into the ball from the side.
    steal = scene(env, blue=(0.0, 0.0, 0.0), yellow=(rp, 0.45, -np.pi / 2), ball=(rp, 0.0))
    states = batch([hold, hold, steal, hold])
    blue = [(-0.5, 0.0, 0.0, -1.0), (0.0, 0.0, 0.3, -1.0), (0.0, 0.0, 0.0, -1.0), (0.0, 0.0, 0.0, 0.1)]
    yellow = [(0, 0, 0, -1)] * 2 + [(1.0, 0.0, 0.0, -1.0)] + [(0, 0, 0, -1)]
    traj, _ = run(vstep, states, actions(blue, yellow), 10)
    end = traj[-1]
    poss = np.asarray(end.possession)
    assert poss[0, BLUE] and poss[1, BLUE], "driving backwards or turning slowly keeps the ball"
    assert not poss[2, BLUE], "an opponent pushing through the ball takes it away"
    assert np.asarray(traj[0].kicked)[3, BLUE], "a weak kick (1 m/s) above the threshold still kicks"
    assert float(np.linalg.norm(np.asarray(traj[0].ball_vel)[3])) == pytest.approx(1.0, abs=0.05)


def test_observation_shapes_match_across_team_sizes(env):
    env33 = scenarios.ssl_3v3(obs_noise=False)
    assert env33.obs_dim == env.obs_dim == D_EGO + 5 * D_ENT + 5
    obs11, _ = env.reset(jax.random.PRNGKey(0))
    obs33, _ = env33.reset(jax.random.PRNGKey(0))
    assert {obs11[a].shape for a in env.agents} == {obs33[a].shape for a in env33.agents}
    assert env.observation_space("blue_0").shape == env33.observation_space("yellow_2").shape
    stacked = jnp.stack([jnp.stack([obs33[a] for a in env33.agents])] * 2)  # [2, 6, D]
    ego, ents, mask = env33.entity_view(stacked)
    assert ego.shape == (2, 6, D_EGO) and ents.shape == (2, 6, 5, D_ENT) and mask.shape == (2, 6, 5)
    assert bool(mask.all())
    _, _, mask11 = env.entity_view(obs11["blue_0"])
    assert mask11.tolist() == [False, False, True, False, False]  # the one opponent
    assert env33.get_global_state(env33.reset(jax.random.PRNGKey(0))[1]).shape == env33.global_state_space().shape


def test_yellow_sees_the_field_mirrored(env):
    st = scene(env, blue=(-1.0, 0.5, 0.3), yellow=(1.0, -0.5, 0.3 + np.pi), ball=(0.4, 0.2), ball_vel=(0.5, 0.1))
    mirror = scene(env, blue=(-1.0, 0.5, 0.3), yellow=(1.0, -0.5, 0.3 + np.pi), ball=(-0.4, -0.2),
                   ball_vel=(-0.5, -0.1))
    obs, obs_m = env.get_obs(st), env.get_obs(mirror)
    np.testing.assert_allclose(obs["blue_0"], obs_m["yellow_0"], atol=1e-5)
    lay = env.obs_layout
    c, s = np.cos(0.3), np.sin(0.3)
    goal_rel = np.array([4.5 + 1.0, -0.5])  # opponent goal centre minus own position, team frame
    expected = [c * goal_rel[0] + s * goal_rel[1], -s * goal_rel[0] + c * goal_rel[1]]
    np.testing.assert_allclose(obs["blue_0"][lay["opp_goal_rel"]], expected, atol=1e-4)


def test_state_fields_documented_and_constructor_errors(env):
    _, state = env.reset(jax.random.PRNGKey(0))
    for field in state.__dataclass_fields__:
        assert f"\n{field} :" in "\n" + env.state_doc, field
    with pytest.raises(ValueError, match="robot_shape"):
        SSLEnv(robot_shape="cube")
    with pytest.raises(ValueError, match="num_blue"):
        SSLEnv(num_blue=4, max_robots_per_team=3)
    with pytest.raises(ValueError, match="reward_weights"):
        SSLEnv(reward_weights={"goal": 1.0})
    import mujoco.mjx.warp as mjx_warp

    if not mjx_warp.WARP_INSTALLED:
        with pytest.raises(ImportError, match="impl='warp'"):
            SSLEnv(num_blue=1, num_yellow=1, impl="warp")
    made = jaxmarl_sem.make("ssl_1v1", time_limit=20)
    assert made.agents == ["blue_0", "yellow_0"] and made.time_limit == 20
    with pytest.raises(TypeError, match="substep"):
        jaxmarl_sem.make("ssl_1v1", substep=3)


def test_football_3v1_keeper_scripted_episode():
    from envs.ssl.bot import bot_actions_dict

    fenv = scenarios.football_3v1_keeper(obs_noise=False)
    assert fenv.agents == ["blue_0", "blue_1", "blue_2"]
    obs, state = fenv.reset(jax.random.PRNGKey(0))
    assert bool(state.possession[0]), "the attacker starts with the ball"

    state = state.replace(dense_reward_scale=jnp.float32(0.5))

    @jax.jit
    def step(key, state):  # the auto-resetting step, to check what survives the reset
        return fenv.step(key, state, bot_actions_dict(fenv, state, 0))

    ended = None
    for key in jax.random.split(jax.random.PRNGKey(1), 120):
        _, state, rewards, dones, infos = step(key, state)
        assert set(rewards) == set(fenv.agents)
        if bool(dones["__all__"]):
            ended = {k: bool(infos[k]) for k in ("goal_blue", "ball_out", "possession_lost", "time_out")}
            break
    assert ended is not None and sum(ended.values()) >= 1, "the episode ends within 120 steps"
    assert int(state.step) == 0, "auto-reset"
    assert float(state.dense_reward_scale) == 0.5, "the curriculum's dense_reward_scale survives auto-reset"


def test_render_writes_frames(env, tmp_path):
    from envs.ssl.render import render_episode

    states = [env.reset(k)[1] for k in jax.random.split(jax.random.PRNGKey(0), 3)]
    path = render_episode(env, states, str(tmp_path / "match.gif"), dpi=30)
    import imageio.v2 as imageio

    frames = imageio.mimread(path)
    assert len(frames) == 3 and frames[0].ndim == 3
