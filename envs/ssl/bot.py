"""Scripted SSL bot (the TRAPS 3.1 baseline), pure and jittable.

``scripted_bot_actions(env, state, team)`` returns normalised actions ``[M,
4]`` (the env's action convention) for all slots of ``team`` (0 blue, 1
yellow; rows of inactive slots are zero). It reads the noise-free state in the
team's own frame (``env.team_view``), so it plays either side and serves as
opponent (``SSLEnv(opponent_policy="scripted")``) or as teammate (take its
rows for the slots the learner does not control, see ``bot_actions_dict``).

Roles, recomputed every step:

* attacker: the active field robot nearest the ball. It drives to a staging
  point 0.35 m behind the ball on the goal-ball line (detouring sideways when
  it is on the wrong side of the ball), then onto the ball, facing the
  opponent goal, and kicks at full speed once it holds the ball, faces the
  goal centre within ``aim_tolerance`` rad and is within ``shoot_range`` m
  of it (farther away it dribbles the ball forward).
* defender: the first other field robot (slot order) stands 1.4 m from its own
  goal centre towards the ball (just outside the defense area), facing the
  ball.
* supporters: any further field robots wait 1 m behind the ball's x at y =
  -+1.5 m (the side away from the ball), facing the ball.
* keeper (only with ``keeper_slot``): that robot stays on its goal line,
  between the ball and the goal centre, facing the ball, and clears the ball
  (full kick) when it holds it.

Targets become velocity commands with a proportional law (gain 3 /s, capped
at the env's ``max_speed``, 1 m/s within 0.3 m of the ball) and a turning law
(gain 4 /s, capped at ``max_angular_speed``).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from envs.ssl.env import to_ego, wrap_angle


def _unit(v):
    return v / jnp.maximum(jnp.linalg.norm(v, axis=-1, keepdims=True), 1e-6)


def scripted_bot_actions(
    env,
    state,
    team: int,
    keeper_slot: int | None = None,
    aim_tolerance: float = 0.15,
    shoot_range: float = 4.5,
    key: jax.Array | None = None,
) -> jax.Array:
    """Normalised actions ``[M, 4]`` for ``team``'s slots (``key`` is unused: the bot is deterministic)."""
    del key
    M, f = env.M, env.field
    tv = env.team_view(state, team)
    P, Y, A = tv["pos"][:M], tv["yaw"][:M], tv["active"][:M]
    b = tv["ball_pos"]
    goal = jnp.array([f.half_length, 0.0])
    own_goal = -goal
    rr, rb = f.robot_radius, f.ball_radius

    is_keeper = jnp.zeros((M,), bool) if keeper_slot is None else jnp.arange(M) == keeper_slot
    field_player = A & ~is_keeper
    dist_ball = jnp.linalg.norm(P - b, axis=-1)
    attacker_idx = jnp.argmin(jnp.where(field_player, dist_ball, jnp.inf))
    is_attacker = (jnp.arange(M) == attacker_idx) & field_player
    others = field_player & ~is_attacker
    rank = jnp.cumsum(others) - 1  # order among the non-attacking field players
    is_defender = others & (rank == 0)
    is_support = others & (rank > 0)

    # Attacker: staging point behind the ball, then onto it.
    u = _unit(goal - b)
    perp = jnp.array([-u[1], u[0]])
    rel = P - b
    along = rel @ u
    lateral = rel @ perp
    aligned = (along < -0.05) & (jnp.abs(lateral) < 0.06)
    staging = b - 0.35 * u
    wrong_side = (along > -0.2) & (jnp.abs(lateral) < 0.3)
    side = jnp.where(lateral >= 0, 1.0, -1.0)
    detour = b - 0.1 * u + side[:, None] * 0.35 * perp
    onto = b - (rr + rb - 0.01) * u
    t_att = jnp.where(aligned[:, None], onto, jnp.where(wrong_side[:, None], detour, staging))
    yaw_att = jnp.broadcast_to(jnp.arctan2(u[1], u[0]), (M,))

    # Defender, supporters, keeper.
    to_ball_from_goal = _unit(b - own_goal)
    t_def = own_goal + (f.defense_depth + 0.4) * to_ball_from_goal
    sup_y = jnp.where(b[1] >= 0, -1.5, 1.5) * jnp.where(rank % 2 == 1, 1.0, -1.0)
    t_sup = jnp.stack([jnp.clip(b[0] - 1.0, -f.half_length + 1.5, f.half_length - 1.0) * jnp.ones(M), sup_y], -1)
    keeper_x = -f.half_length + rr + 0.05
    dx = jnp.maximum(b[0] - own_goal[0], 0.05)
    y_line = (b[1] - own_goal[1]) * (keeper_x - own_goal[0]) / dx
    t_keep = jnp.stack([jnp.full((M,), keeper_x), jnp.full((M,), jnp.clip(y_line, -f.goal_half_width + 0.05,
                                                                           f.goal_half_width - 0.05))], -1)
    to_ball = b - P
    yaw_ball = jnp.arctan2(to_ball[:, 1], to_ball[:, 0])

    target = jnp.where(is_attacker[:, None], t_att, jnp.where(is_defender[:, None], t_def,
                       jnp.where(is_support[:, None], t_sup, jnp.where(is_keeper[:, None], t_keep, P))))
    yaw_t = jnp.where(is_attacker, yaw_att, yaw_ball)

    # Velocity and turning laws.
    v = 3.0 * (target - P)
    cap = jnp.where(is_attacker & (dist_ball < 0.3), jnp.minimum(1.0, env.max_speed), env.max_speed)
    vn = jnp.linalg.norm(v, axis=-1)
    v = v * jnp.minimum(1.0, cap / jnp.maximum(vn, 1e-6))[:, None]
    c, s = jnp.cos(Y), jnp.sin(Y)
    v_ego = to_ego(v, c, s) / env.max_speed
    w = jnp.clip(4.0 * wrap_angle(yaw_t - Y), -env.max_angular_speed, env.max_angular_speed) / env.max_angular_speed

    # Kick: the attacker when it holds the ball and faces the goal; the keeper whenever it holds the ball.
    holds = tv["possession"][:M]
    to_goal = goal - P
    aim_err = jnp.abs(wrap_angle(jnp.arctan2(to_goal[:, 1], to_goal[:, 0]) - Y))
    in_range = jnp.linalg.norm(to_goal, axis=-1) < shoot_range
    kick = holds & ((is_attacker & (aim_err < aim_tolerance) & in_range) | is_keeper)
    actions = jnp.concatenate([v_ego, w[:, None], jnp.where(kick, 1.0, -1.0)[:, None]], -1)
    return jnp.where(A[:, None], jnp.clip(actions, -1.0, 1.0), 0.0)


def bot_actions_dict(env, state, team: int, keeper_slot: int | None = None) -> dict[str, jax.Array]:
    """``{agent: action}`` from the bot for the env's agents of ``team`` (e.g. scripted teammates)."""
    prefix = "blue" if team == 0 else "yellow"
    acts = scripted_bot_actions(env, state, team, keeper_slot=keeper_slot)
    return {a: acts[int(a.split("_")[1])] for a in env.agents if a.startswith(prefix + "_")}
