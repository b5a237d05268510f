"""Top-down match videos of the SSL field (matplotlib frames + imageio; no OpenGL).

Command line::

    python -m envs.ssl.render [RUN_DIR] --out match.mp4 \\
        [--opponent scripted|self] [--scenario ssl_3v3] [--steps 400] [--seed 0]

With ``RUN_DIR`` (a training run folder), :func:`load_checkpoint_policy`
restores its latest checkpoint and the greedy learned actor plays blue against
the scripted bot (or itself); without it the scripted bot plays every robot of
``--scenario``. ``.gif`` needs only Pillow; ``.mp4`` needs the
``imageio-ffmpeg`` package (the CLI writes a ``.gif`` when that is missing).

Library use::

    states = rollout_states(env, policy_fn, key, steps)   # stacked, time-major, one env
    render_episode(env, states, "match.gif")

``policy_fn(key, state, obs) -> {agent: action}``. ``rollout_states`` records
the state after every step *before* auto-reset (so goals are visible), then
continues from a fresh episode; the scoreboard counts goal events.
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np

from envs.ssl.env import EVENT_GOAL_BLUE, EVENT_GOAL_YELLOW, EVENT_OUT, SSLEnv
from jaxmarl_sem.environment import select_tree

PolicyFn = Callable[[jax.Array, object, dict], dict]


def scripted_policy(env: SSLEnv) -> PolicyFn:
    """Scripted bot for every agent of the env (blue and, if agents, yellow)."""
    from envs.ssl.bot import bot_actions_dict

    def policy(key, state, obs):
        acts = bot_actions_dict(env, state, 0)
        if env.yellow_controlled:
            acts.update(bot_actions_dict(env, state, 1))
        return acts

    return policy


def load_checkpoint_policy(run_dir: str, opponent: str = "scripted", seed: int = 0):
    """``(env, policy)`` from a training run folder: its env, and its learned actor (seed ``seed``,
    greedy actions) for the blue robots; yellow robots (when they are agents) are played by the
    scripted bot (``opponent="scripted"``) or by the same actor (``"self"``)."""
    from jaxmarl_sem.run import load_run
    from envs.ssl.bot import bot_actions_dict

    module, cfg, env, state = load_run(run_dir)
    env = env if not env.obs_noise else type(env)(**{**cfg.env_kwargs, "obs_noise": False})
    blue = [a for a in env.agents if a.startswith("blue")]
    yellow = [a for a in env.agents if a.startswith("yellow")]
    learned = blue + (yellow if opponent == "self" else [])
    actor = module.make_policy(cfg.algo, env, agents=learned, deterministic=True)
    params = module.policy_params(jax.tree.map(lambda x: x[seed], state))

    def policy(key, state, obs):
        batched = jax.tree.map(lambda x: x[None], (obs, state))
        _, acts = actor.act(params, actor.init_carry(1), batched[0], jnp.zeros((1,), bool), key, batched[1])
        acts = {a: x[0] for a, x in acts.items()}
        if yellow and opponent == "scripted":
            acts.update(bot_actions_dict(env, state, 1))
        return acts

    return env, policy


def rollout_states(env: SSLEnv, policy_fn: PolicyFn, key: jax.Array, steps: int):
    """``steps + 1`` states (stacked pytree, time-major) of one env, starting with a reset state."""

    def body(carry, key):
        obs, state = carry
        k_act, k_step, k_reset = jax.random.split(key, 3)
        actions = policy_fn(k_act, state, obs)
        obs2, state2, _, dones, _ = env.step_env(k_step, state, actions)
        obs_r, state_r = env.reset(k_reset)
        state_r = state_r.replace(dense_reward_scale=state2.dense_reward_scale)
        done = dones["__all__"]
        nxt = (select_tree(done, obs_r, obs2), select_tree(done, state_r, state2))
        return nxt, state2

    k0, key = jax.random.split(key)
    obs, state = env.reset(k0)
    run = jax.jit(lambda c, ks: jax.lax.scan(body, c, ks))
    _, states = run((obs, state), jax.random.split(key, steps))
    return jax.tree.map(lambda a, b: jnp.concatenate([a[None], b]), state, states)


def _field_artists(ax, env: SSLEnv):
    import matplotlib.patches as mp

    f = env.field
    hl, hw = f.half_length, f.half_width
    ax.set_facecolor("#1f7a1f")
    ax.add_patch(mp.Rectangle((-f.wall_x, -f.wall_y), 2 * f.wall_x, 2 * f.wall_y, fill=False, ec="k", lw=3))
    line = dict(color="white", lw=1.5)
    ax.add_patch(mp.Rectangle((-hl, -hw), 2 * hl, 2 * hw, fill=False, ec="white", lw=1.5))
    ax.plot([0, 0], [-hw, hw], **line)
    ax.add_patch(mp.Circle((0, 0), f.center_circle_radius, fill=False, ec="white", lw=1.5))
    for sx in (-1, 1):
        ax.add_patch(mp.Rectangle((sx * hl - (f.defense_depth if sx > 0 else 0), -f.defense_half_width),
                                  f.defense_depth, 2 * f.defense_half_width, fill=False, ec="white", lw=1.5))
        x0 = sx * hl if sx > 0 else -hl - f.goal_depth
        colour = "gold" if sx > 0 else "royalblue"
        ax.add_patch(mp.Rectangle((x0, -f.goal_half_width), f.goal_depth, 2 * f.goal_half_width,
                                  fc=colour, ec="k", lw=2, alpha=0.6))
    ax.set_xlim(-f.wall_x - 0.1, f.wall_x + 0.1)
    ax.set_ylim(-f.wall_y - 0.1, f.wall_y + 0.6)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])


def render_episode(env: SSLEnv, states, path: str, fps: float | None = None, dpi: int = 80) -> str:
    """Draw stacked (time-major) single-env ``states`` to ``path`` (.gif or .mp4); returns ``path``."""
    import imageio.v2 as imageio
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.patches as mp
    import matplotlib.pyplot as plt

    if isinstance(states, (list, tuple)):
        states = jax.tree.map(lambda *xs: np.stack(xs), *states)
    st = jax.tree.map(np.asarray, states)
    T = st.robot_pos.shape[0]
    fps = fps or 1.0 / env.control_dt
    if path.endswith(".mp4"):
        try:
            import imageio_ffmpeg  # noqa: F401
        except ImportError as err:
            raise ImportError("writing .mp4 needs the imageio-ffmpeg package; write a .gif instead") from err
    elif not path.endswith(".gif"):
        raise ValueError(f"path={path!r}: the output must end in .gif or .mp4")

    f = env.field
    fig, ax = plt.subplots(figsize=(2 * f.wall_x + 0.4, 2 * f.wall_y + 1.0), dpi=dpi)
    fig.subplots_adjust(0, 0, 1, 1)
    _field_artists(ax, env)
    n = 2 * env.M
    bodies, noses, labels = [], [], []
    for i in range(n):
        blue = i < env.M
        body = mp.Circle((0, 0), f.robot_radius, fc="royalblue" if blue else "gold", ec="k", lw=1.5, zorder=3)
        ax.add_patch(body)
        bodies.append(body)
        noses.append(ax.plot([], [], color="k", lw=2.5, zorder=4)[0])
        labels.append(ax.text(0, 0, str(i % env.M), ha="center", va="center", fontsize=8, zorder=5,
                              color="white" if blue else "k"))
    ball = mp.Circle((0, 0), 0.05, fc="orange", ec="k", lw=0.8, zorder=6)  # drawn enlarged
    ax.add_patch(ball)
    text = ax.text(0, f.wall_y + 0.3, "", ha="center", va="center", fontsize=16, color="white",
                   bbox=dict(fc="black", alpha=0.6))

    score = np.zeros(2, int)
    frames = []
    for t in range(T):
        ev = int(st.event[t])
        if t > 0:
            score += [ev == EVENT_GOAL_BLUE, ev == EVENT_GOAL_YELLOW]
        note = {EVENT_GOAL_BLUE: "  GOAL blue", EVENT_GOAL_YELLOW: "  GOAL yellow", EVENT_OUT: "  ball out"}.get(ev, "")
        for i in range(n):
            on = bool(st.active[t, i])
            bodies[i].set_visible(on)
            noses[i].set_visible(on)
            labels[i].set_visible(on)
            if not on:
                continue
            x, y = st.robot_pos[t, i]
            yaw = st.robot_yaw[t, i]
            bodies[i].center = (x, y)
            c, s = np.cos(yaw), np.sin(yaw)
            half = 0.06
            nx, ny = x + 0.075 * c, y + 0.075 * s
            noses[i].set_data([nx - half * s, nx + half * s], [ny + half * c, ny - half * c])
            labels[i].set_position((x - 0.02 * c, y - 0.02 * s))
            bodies[i].set_linewidth(3.0 if st.possession[t, i] else 1.5)
        ball.center = tuple(st.ball_pos[t])
        text.set_text(f"blue {score[0]} : {score[1]} yellow    t = {int(st.step[t]) * env.control_dt:5.2f} s{note}")
        fig.canvas.draw()
        frames.append(np.asarray(fig.canvas.buffer_rgba())[..., :3].copy())
    plt.close(fig)
    if path.endswith(".gif"):
        imageio.mimsave(path, frames, duration=1.0 / fps, loop=0)
    else:
        imageio.mimsave(path, frames, fps=fps)
    return path


def main(argv=None) -> int:
    from envs.ssl import scenarios

    parser = argparse.ArgumentParser(prog="python -m envs.ssl.render", description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", nargs="?", default=None,
                        help="training run folder (its latest checkpoint plays blue); without it: bot vs bot")
    parser.add_argument("--out", default="match.gif", help="output .gif or .mp4")
    parser.add_argument("--opponent", choices=("scripted", "self"), default="scripted",
                        help="who plays yellow against a loaded policy")
    parser.add_argument("--scenario", default="ssl_3v3",
                        choices=("ssl_3v3", "ssl_2v2", "ssl_1v1", "football_3v1_keeper"))
    parser.add_argument("--steps", type=int, default=400, help="control steps to simulate")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--fps", type=float, default=None)
    args = parser.parse_args(argv)
    if args.run_dir:
        env, policy = load_checkpoint_policy(args.run_dir, args.opponent, args.seed)
    else:
        env = getattr(scenarios, args.scenario)(obs_noise=False)
        policy = scripted_policy(env)
    out = args.out
    if out.endswith(".mp4") and importlib.util.find_spec("imageio_ffmpeg") is None:
        out = out[: -len(".mp4")] + ".gif"
        print(f"note: .mp4 needs the imageio-ffmpeg package; writing {out} instead")
    states = rollout_states(env, policy, jax.random.PRNGKey(args.seed), args.steps)
    render_episode(env, states, out, fps=args.fps)
    args.out = out
    ev = np.asarray(states.event[1:])
    print(f"wrote {args.out}: {args.steps} steps, goals blue {int((ev == EVENT_GOAL_BLUE).sum())}, "
          f"yellow {int((ev == EVENT_GOAL_YELLOW).sum())}, balls out {int((ev == EVENT_OUT).sum())}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
