"""RoboCup Small Size League (Division B) field in MuJoCo MJX, as a multi-agent env.

Robots of two teams, blue and yellow, and a ball on a 9 x 6 m field, simulated
by MJX (``envs/ssl/model.py`` builds the MJCF) and stepped as a pure function,
so ``jax.jit(jax.vmap(env.step))`` runs thousands of fields at once. The
design follows the TRAPS SSL environment (TRAPS Extended TDP 2026, Tables 1-3,
Eq. 1), itself built on MARLadona.

Frames and units
----------------
Metres, seconds, radians, SI throughout. The *world frame* has its origin at
the centre mark, +x towards the yellow goal (blue attacks +x, yellow attacks
-x), +y to the left of blue's attacking direction, yaw counter-clockwise from
+x. Every position, velocity and yaw in the state is in the world frame. A
team's *team frame* is the world frame for blue and the world rotated by 180
degrees about the centre for yellow (x -> -x, y -> -y, yaw -> yaw + pi): in
its own team frame every team attacks +x (a rotation, not a reflection, so
turning left stays turning left). A robot's *ego frame* is centred on the
robot, +x along its heading (its kicker faces +x).

Robots live in *slots*: slots ``0 .. M-1`` are blue robots ``blue_0 ..``,
slots ``M .. 2M-1`` are yellow robots ``yellow_0 ..``, where
``M = max_robots_per_team``. Slots of robots not on the field (``num_blue <
M`` or ``num_yellow < M``) are *inactive*: they are not simulated, sit at
fixed parking spots outside the walls (y = 10 m) with zero velocity, have
``active == False`` and are masked out of observations, rewards and the global
state.

State fields
------------
step : int32 scalar
    Control steps taken in the current episode (0 after reset).
qpos : float32 [3 * num_sim + 2]
    MJX generalised positions of the simulated bodies: ``x, y, yaw`` of each
    simulated robot (in slot order: active blue, then active yellow), then the
    ball's ``x, y``. World frame, m and rad. Internal; prefer the fields below,
    which always agree with it.
qvel : float32 [3 * num_sim + 2]
    MJX generalised velocities, same layout as ``qpos`` (m/s, rad/s). Internal.
robot_pos : float32 [2M, 2]
    Robot centre positions (x, y) by slot, world frame, m. Inactive slots hold
    their parking spot (outside the walls).
robot_yaw : float32 [2M]
    Robot headings by slot, world frame, rad, wrapped to [-pi, pi). The kicker
    and dribbler face the heading.
robot_vel : float32 [2M, 2]
    Robot linear velocities (vx, vy) by slot, world frame, m/s (0 when inactive).
robot_omega : float32 [2M]
    Robot angular velocities by slot, rad/s, counter-clockwise positive.
ball_pos : float32 [2]
    Ball centre (x, y), world frame, m. The ball rolls on the floor (centre at
    height 0.0215 m); it never leaves the floor in this model.
ball_vel : float32 [2]
    Ball velocity (vx, vy), world frame, m/s; its speed never exceeds 6.5 m/s.
active : bool [2M]
    Whether each slot's robot is on the field (fixed by the scenario).
possession : bool [2M]
    At the end of the step, whether each robot's dribbler holds the ball (the
    ball is inside that robot's capture region in front of the kicker and this
    robot is the closest claimant, see ``Dribbler``). At most one is true.
kick_cooldown : int32 [2M]
    Control steps until each robot can kick (and dribble) again; 0 = ready.
kicked : bool [2M]
    Whether each robot kicked the ball during the last step.
collided : bool [2M]
    Whether each robot touched another robot (either team) during any physics
    sub-step of the last step.
touched : bool [2M]
    Whether each robot touched the ball during any sub-step of the last step.
last_touch_team : int32 scalar
    Team that touched the ball most recently in this episode: -1 nobody yet,
    0 blue, 1 yellow.
last_touch_robot : int32 scalar
    Slot of the robot that touched the ball most recently (-1 nobody yet).
event : int32 scalar
    First terminal event of the last step, detected after every physics
    sub-step: 0 none, 1 blue scored (ball entirely over the +x goal line
    between the posts), 2 yellow scored (over the -x goal line between the
    posts), 3 ball out of the field (entirely over a touch line or a goal line
    outside the goal).
last_action : float32 [2M, 4]
    The normalised action each slot executed in the last step (clipped to
    [-1, 1]; zeros for inactive slots and at reset), see ``Actions``.
dense_reward_scale : float32 scalar
    Multiplier of the dense reward terms (1.0 after the first reset). The
    training loop may set it (``state.replace(dense_reward_scale=...)``) to
    anneal dense rewards; ``step`` carries it over through auto-resets.
rng : uint32 [2]
    PRNG key for the actors' observation noise of this state.

Observations
------------
One flat float32 vector per agent, identical in size for every team size with
the same ``max_robots_per_team`` M (K = 2M - 1 entity slots)::

    [ ego (D_EGO = 25) | entities (K * D_ENT, D_ENT = 8) | entity mask (K) ]

ego, in the robot's team frame (t) or its ego frame (e)::

    0-1   own position (x, y), t, m                    noise 0.002
    2-3   own heading (cos, sin), t                    noise 0.002
    4-5   own velocity (vx, vy), e, m/s                noise 0.005
    6     own angular velocity, rad/s                  noise 0.005
    7-8   ball position relative to the robot, e, m    noise 0.002
    9-10  ball velocity relative to the robot, e, m/s  noise 0.005
    11-12 opponent goal centre relative, e, m          noise 0.002
    13-14 own goal centre relative, e, m               noise 0.002
    15    1 if the own dribbler holds the ball         noise 0
    16    1 if the own kicker is ready                 noise 0
    17-22 field info: half length, half width, goal half width, goal depth,
          defense-area depth, defense-area half width (m)   noise 0
    23-24 active teammates (self included) / M, active opponents / M  noise 0

entities: first the M-1 teammates (slot order, self skipped), then the M
opponents (slot order); each ``[dx, dy, cos dyaw, sin dyaw, dvx, dvy,
is_teammate, is_opponent]`` with position and velocity relative to the robot
in its ego frame (noise 0.002 on pose, 0.005 on velocity); padded (inactive)
entities are all zeros with mask 0. ``SSLEnv.entity_view(obs)`` splits a
(batched) observation into ``(ego [..., 25], entities [..., K, 8], mask [...,
K])`` for an entity encoder; ``SSLEnv.obs_layout`` names the slices. Noise
(Table 1 of TRAPS) is Gaussian, added per element when ``obs_noise`` is true
(actor only: ``get_global_state`` is noise-free) and drawn from ``state.rng``.

``get_global_state`` (centralised critic) is noise-free and from blue's
perspective (world frame): per slot (blue slots, then yellow) ``[x, y, cos,
sin, vx, vy, omega, active, possession, kick_ready]`` (zeros when inactive),
then the ball ``[x, y, vx, vy]``, the fraction of the time limit left and the
last touch one-hot ``[nobody, own team, opponent]``. ``team_global_state(state,
team)`` gives the same from yellow's perspective (its team frame, own slots
first) for a yellow critic in self-play.

Actions
-------
Per agent a ``Box([-1, 1]^4)``, clipped to the box, mapped to physical targets:

* ``a[0:2] * max_speed`` is the target velocity (vx, vy) in the robot's own
  frame (+x = forward), its norm clipped to ``max_speed`` (default 2 m/s);
* ``a[2] * max_angular_speed`` is the target angular velocity (6 rad/s);
* ``max(a[3], 0) * max_kick_speed`` is the kick speed (TRAPS: [0, 6] m/s); a
  kick fires when it is at least ``kick_threshold`` (0.5 m/s), the ball is in
  the capture region and the kicker is ready.

A PD velocity controller turns targets into a world-frame force and a torque
on the robot base, applied as generalised forces (``qfrc_applied``) on its
slide-x, slide-y and hinge-z joints every physics sub-step::

    F   = m * clip(kp (v_target - v) - kd a_meas, |.| <= max_accel)
    tau = I * clip(kp (w_target - w) - kd alpha_meas, |.| <= max_angular_accel)

with ``a_meas`` the acceleration measured over the previous sub-step (0 at the
first sub-step of a control step). The kick sets the ball's velocity to
``min(speed, 6.5) m/s`` along the robot's heading (absolute, not added to the
robot's velocity); the kicker then cools down for ``kick_cooldown_steps``
control steps, during which that robot's dribbler is off too.

Dribbler: the capture region is a box in front of the robot, ``x`` in
``[r_robot + r_ball - 0.015, r_robot + r_ball + 0.03]`` and ``|y| <= 0.04`` in
the ego frame. Among robots whose region holds the ball and whose kicker is
ready, the one whose dribbler point (``r_robot + r_ball + 0.002`` ahead) is
nearest holds the ball: a spring-damper force pulls the ball towards that
point and its velocity, capped at ``dribbler_max_accel`` (10 m/s^2) times the
ball's mass. So the ball is taken away when an opponent's contact pushes it
out of the region (contacts are far stiffer than the cap), when another
robot's dribbler point gets nearer, or when the holder turns or accelerates
harder than the cap allows.

Rewards
-------
TRAPS Table 3 and Eq. 1. Unweighted terms, each in its team's frame:

* ``score`` (shared, sparse): +1 when the own team scores, -1 when the
  opponent scores (zero-sum).
* ``ball_out`` (shared, sparse): -1 for the team that touched the ball last
  when it leaves the field (0 for the other team and when nobody touched it).
* ``collision`` (per robot, sparse): -1 when the robot touched another robot.
* ``ball_to_goal_velocity`` (shared, dense): ball velocity towards the
  opponent goal centre, m/s.
* ``robot_to_ball_velocity`` (per robot, dense): robot velocity towards the
  ball, m/s.
* ``robot_to_ball_direction`` (per robot, dense): cosine between the robot's
  heading and the direction to the ball.
* ``dribbling`` (per robot, dense, Eq. 1): ``-|v_i|`` while robot i holds the
  ball.

``reward = sum_k w_k term_k`` over sparse terms plus ``dense_reward_scale *
sum_k w_k term_k`` over dense terms, with weights ``reward_weights`` (TRAPS's
scales by default: 100, 1, 1, 0.2, 0.5, 0.05, 0.3). Isaac Lab multiplies each
term by the step's dt as well; that uniform factor is left out here.
``infos["reward_terms/<name>"]`` is a float32 ``[num_agents]`` array of the
unweighted terms (agent order ``env.agents``).

Episode end
-----------
A goal, the ball leaving the field (both detected after every physics
sub-step, the first event latched, so a 6.5 m/s ball cannot skip them), the
time limit (``time_limit`` control steps, default 400 = 20 s at 0.05 s per
step) or, when ``end_on_possession_loss`` (football academy), the first touch
of the ball by a yellow robot. ``infos``: ``success`` (blue scored on this
final step), ``goal_blue``, ``goal_yellow``, ``ball_out``, ``time_out``,
``possession_lost``, ``event`` (as in the state), all per env.

Differences from TRAPS
----------------------
* Max linear speed 2 m/s instead of Table 2's 0.2 m/s (which would make a
  robot cross the 9 m field in 45 s; SSL robots drive 2-3.5 m/s).
* Planar physics: robots slide on x/y/yaw joints and the ball on x/y joints,
  with every collision shape centred at the ball's height, so no ball spin,
  chip kicks or airborne balls; rolling resistance is a constant 0.5 m/s^2
  deceleration (Coulomb-like, never reversing the ball) applied after every
  sub-step instead of MuJoCo rolling friction. Contacts are frictionless
  (condim 1).
* Walls and goals are solid for robots through a kinematic projection after
  every sub-step (position pushed out, inward velocity removed) instead of
  contacts; the ball collides with the goals' walls (capsules) in MJX, and
  needs no field walls since leaving the field ends the episode.
* Observations include other robots' velocities, own kicker/dribbler flags and
  both goals' relative positions.
"""

from __future__ import annotations

from functools import partial
from typing import Callable

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from flax import struct
from mujoco import mjx

from jaxmarl_sem.environment import MultiAgentEnv, State
from jaxmarl_sem.spaces import Box
from envs.ssl.model import IMPLS, JACOBIANS, ROBOT_SHAPES, FieldGeometry, build_mjcf

BALL_SPEED_LIMIT = 6.5  # m/s, SSL rule limit; no ball in this env moves faster
D_EGO = 25
D_ENT = 8
NUM_TERMS_OBS_FIELD = 6

REWARD_TERMS = (
    "score",
    "ball_out",
    "collision",
    "ball_to_goal_velocity",
    "robot_to_ball_velocity",
    "robot_to_ball_direction",
    "dribbling",
)
DENSE_TERMS = ("ball_to_goal_velocity", "robot_to_ball_velocity", "robot_to_ball_direction", "dribbling")
DEFAULT_REWARD_WEIGHTS = {
    "score": 100.0,
    "ball_out": 1.0,
    "collision": 1.0,
    "ball_to_goal_velocity": 0.2,
    "robot_to_ball_velocity": 0.5,
    "robot_to_ball_direction": 0.05,
    "dribbling": 0.3,
}

EVENT_NONE, EVENT_GOAL_BLUE, EVENT_GOAL_YELLOW, EVENT_OUT = 0, 1, 2, 3
SPAWNS = ("random", "academy_3v1_keeper")
OPPONENT_POLICIES = (None, "scripted", "scripted_keeper")
PARK_Y = 10.0  # inactive robots are parked at y = 10 m, outside the walls


@struct.dataclass
class SSLState(State):
    qpos: jax.Array
    qvel: jax.Array
    robot_pos: jax.Array
    robot_yaw: jax.Array
    robot_vel: jax.Array
    robot_omega: jax.Array
    ball_pos: jax.Array
    ball_vel: jax.Array
    active: jax.Array
    possession: jax.Array
    kick_cooldown: jax.Array
    kicked: jax.Array
    collided: jax.Array
    touched: jax.Array
    last_touch_team: jax.Array
    last_touch_robot: jax.Array
    event: jax.Array
    last_action: jax.Array
    dense_reward_scale: jax.Array
    rng: jax.Array


def wrap_angle(a):
    return (a + jnp.pi) % (2 * jnp.pi) - jnp.pi


def to_ego(vec, c, s):
    """Rotate world/team-frame vectors ``[..., 2]`` into a frame of heading (cos, sin)."""
    x, y = vec[..., 0], vec[..., 1]
    return jnp.stack([c * x + s * y, -s * x + c * y], axis=-1)


def from_ego(vec, c, s):
    x, y = vec[..., 0], vec[..., 1]
    return jnp.stack([c * x - s * y, s * x + c * y], axis=-1)


class SSLEnv(MultiAgentEnv):
    """SSL Division B match (see the module docstring for every convention).

    Parameters
    ----------
    num_blue, num_yellow:
        Robots per team on the field (1 .. max_robots_per_team).
    max_robots_per_team:
        M, the padded team size: observation shapes depend on M only.
    opponent_policy:
        ``None``: yellow robots are agents too (self-play, scripted opponents
        handled outside). ``"scripted"`` / ``"scripted_keeper"``: yellow is
        played inside the env by ``envs.ssl.bot.scripted_bot_actions`` (the
        latter with its last robot as keeper) and only blue robots are agents.
        A callable ``f(env, state, key) -> [M, 4]`` normalised yellow actions
        is used the same way.
    time_limit:
        Control steps per episode (default 400 = 20 s).
    substeps, physics_dt:
        Physics sub-steps per control step and the MJX timestep (s); the
        control period is their product (default 5 x 0.01 s = 0.05 s).
    robot_shape:
        Collision primitive of the robots: ``"sphere"`` (default, fastest),
        ``"capsule"`` or ``"cylinder"``; all have the same 0.09 m radius at the
        ball's height, so in this planar model they differ in cost only.
    impl:
        MJX implementation, ``"jax"`` (default) or ``"warp"`` (needs
        ``mujoco_warp``).
    jacobian:
        ``"auto"`` (sparse on CPU, where dense deadlocks vmapped steps on 2
        cores, dense on accelerators), ``"sparse"`` or ``"dense"``.
    solver_iterations, ls_iterations:
        MJX Newton solver iterations and line-search iterations.
    max_speed, max_angular_speed, max_kick_speed, kick_threshold:
        Action mapping (m/s, rad/s, m/s, m/s), see ``Actions``.
    kick_cooldown_steps:
        Control steps between kicks of one robot.
    max_accel, max_angular_accel, pd_kp, pd_kd:
        PD velocity controller: acceleration limits (m/s^2, rad/s^2), P gain
        (1/s) and D gain (dimensionless, on the measured acceleration).
    ball_deceleration:
        Rolling resistance, m/s^2.
    dribbler_max_accel:
        Largest acceleration the dribbler imposes on the ball, m/s^2 (0 turns
        the dribbler off).
    reward_weights:
        Overrides of ``DEFAULT_REWARD_WEIGHTS`` (keys from ``REWARD_TERMS``).
    obs_noise:
        Add TRAPS Table 1's Gaussian noise to the actors' observations.
    spawn:
        ``"random"`` (robots in their own half, ball near the centre, random
        headings) or ``"academy_3v1_keeper"`` (see ``scenarios.py``).
    end_on_possession_loss:
        End the episode when a yellow robot touches the ball.
    """

    def __init__(
        self,
        num_blue: int = 3,
        num_yellow: int = 3,
        max_robots_per_team: int = 3,
        opponent_policy: str | Callable | None = None,
        time_limit: int = 400,
        substeps: int = 5,
        physics_dt: float = 0.01,
        robot_shape: str = "sphere",
        impl: str = "jax",
        jacobian: str = "auto",
        solver_iterations: int = 2,
        ls_iterations: int = 4,
        max_speed: float = 2.0,
        max_angular_speed: float = 6.0,
        max_kick_speed: float = 6.0,
        kick_threshold: float = 0.5,
        kick_cooldown_steps: int = 5,
        max_accel: float = 4.0,
        max_angular_accel: float = 40.0,
        pd_kp: float = 15.0,
        pd_kd: float = 0.05,
        ball_deceleration: float = 0.5,
        dribbler_max_accel: float = 10.0,
        reward_weights: dict[str, float] | None = None,
        obs_noise: bool = True,
        spawn: str = "random",
        end_on_possession_loss: bool = False,
        field: FieldGeometry = FieldGeometry(),
    ):
        M = int(max_robots_per_team)
        if M < 1:
            raise ValueError(f"max_robots_per_team={max_robots_per_team!r} must be >= 1")
        for name, value in (("num_blue", num_blue), ("num_yellow", num_yellow)):
            if not 1 <= int(value) <= M:
                raise ValueError(f"{name}={value!r} must lie in 1..max_robots_per_team={M}")
        if not (opponent_policy in OPPONENT_POLICIES or callable(opponent_policy)):
            raise ValueError(
                f"opponent_policy={opponent_policy!r} is not valid; use one of {OPPONENT_POLICIES} or a callable"
            )
        if int(time_limit) < 1:
            raise ValueError(f"time_limit={time_limit!r} must be >= 1")
        if int(substeps) < 1:
            raise ValueError(f"substeps={substeps!r} must be >= 1")
        if not physics_dt > 0:
            raise ValueError(f"physics_dt={physics_dt!r} must be > 0")
        if robot_shape not in ROBOT_SHAPES:
            raise ValueError(f"robot_shape={robot_shape!r} is not valid; choose one of {ROBOT_SHAPES}")
        if impl not in IMPLS:
            raise ValueError(f"impl={impl!r} is not valid; choose one of {IMPLS}")
        if jacobian not in JACOBIANS:
            raise ValueError(f"jacobian={jacobian!r} is not valid; choose one of {JACOBIANS}")
        if spawn not in SPAWNS:
            raise ValueError(f"spawn={spawn!r} is not valid; choose one of {SPAWNS}")
        if spawn == "academy_3v1_keeper" and (num_blue, num_yellow) != (3, 2):
            raise ValueError(f"spawn='academy_3v1_keeper' needs num_blue=3, num_yellow=2, got {num_blue}, {num_yellow}")
        weights = dict(DEFAULT_REWARD_WEIGHTS)
        for k, v in (reward_weights or {}).items():
            if k not in DEFAULT_REWARD_WEIGHTS:
                raise ValueError(f"reward_weights has unknown term {k!r}; valid terms: {', '.join(REWARD_TERMS)}")
            weights[k] = float(v)
        for name, value in (("max_speed", max_speed), ("max_kick_speed", max_kick_speed), ("max_accel", max_accel)):
            if not value > 0:
                raise ValueError(f"{name}={value!r} must be > 0")

        self.M = M
        self.num_blue, self.num_yellow = int(num_blue), int(num_yellow)
        self.opponent_policy = opponent_policy
        self.yellow_controlled = opponent_policy is None
        self.time_limit = int(time_limit)
        self.substeps = int(substeps)
        self.physics_dt = float(physics_dt)
        self.control_dt = self.substeps * self.physics_dt
        self.robot_shape, self.impl = robot_shape, impl
        self.field = field
        self.max_speed, self.max_angular_speed = float(max_speed), float(max_angular_speed)
        self.max_kick_speed, self.kick_threshold = float(max_kick_speed), float(kick_threshold)
        self.kick_cooldown_steps = int(kick_cooldown_steps)
        self.max_accel, self.max_angular_accel = float(max_accel), float(max_angular_accel)
        self.pd_kp, self.pd_kd = float(pd_kp), float(pd_kd)
        self.ball_deceleration = float(ball_deceleration)
        self.dribbler_max_accel = float(dribbler_max_accel)
        self.reward_weights = weights
        self.obs_noise = bool(obs_noise)
        self.spawn = spawn
        self.end_on_possession_loss = bool(end_on_possession_loss)
        # Dribbler / kicker geometry (ego frame, m) and spring-damper gains (1/s^2, 1/s).
        rr, rb = field.robot_radius, field.ball_radius
        self.capture_x = (rr + rb - 0.015, rr + rb + 0.03)
        self.capture_half_width = 0.04
        self.dribbler_point = rr + rb + 0.002
        self.dribbler_stiffness, self.dribbler_damping = 400.0, 40.0
        self.touch_distance = rr + rb + 0.005
        self.collision_distance = 2 * rr + 0.002

        # Slots and agents.
        self.slot_active = np.zeros(2 * M, bool)
        self.slot_active[: self.num_blue] = True
        self.slot_active[M : M + self.num_yellow] = True
        self.sim_slots = np.nonzero(self.slot_active)[0]
        self.num_sim = len(self.sim_slots)
        self.park_pos = np.stack([np.linspace(-4.0, 4.0, 2 * M), np.full(2 * M, PARK_Y)], -1).astype(np.float32)
        blue = [f"blue_{i}" for i in range(self.num_blue)]
        yellow = [f"yellow_{i}" for i in range(self.num_yellow)]
        agents = blue + (yellow if self.yellow_controlled else [])
        super().__init__(len(agents))
        self.agents = agents
        self.agent_slots = {a: i for i, a in enumerate(blue)}
        self.agent_slots.update({a: M + i for i, a in enumerate(yellow)})
        self.agent_slot_array = np.array([self.agent_slots[a] for a in self.agents])

        # Observation layout.
        self.K = 2 * M - 1
        self.obs_dim = D_EGO + self.K * D_ENT + self.K
        self.obs_layout = {
            "own_pos": slice(0, 2),
            "own_heading": slice(2, 4),
            "own_vel": slice(4, 6),
            "own_omega": slice(6, 7),
            "ball_rel_pos": slice(7, 9),
            "ball_rel_vel": slice(9, 11),
            "opp_goal_rel": slice(11, 13),
            "own_goal_rel": slice(13, 15),
            "has_ball": slice(15, 16),
            "kick_ready": slice(16, 17),
            "field_info": slice(17, 23),
            "num_robots": slice(23, 25),
            "ego": slice(0, D_EGO),
            "entities": slice(D_EGO, D_EGO + self.K * D_ENT),
            "entity_mask": slice(D_EGO + self.K * D_ENT, self.obs_dim),
        }
        ego_noise = np.array([0.002] * 4 + [0.005] * 3 + [0.002] * 2 + [0.005] * 2 + [0.002] * 4 + [0.0] * 10)
        ent_noise = np.array([0.002] * 4 + [0.005] * 2 + [0.0] * 2)
        self.ego_noise = ego_noise.astype(np.float32)
        self.ent_noise = ent_noise.astype(np.float32)
        # Entity index table: for own slot i (team frame, own slots 0..M-1), teammates then opponents.
        self.entity_index = np.array(
            [[j for j in range(M) if j != i] + list(range(M, 2 * M)) for i in range(M)], dtype=np.int32
        )
        self.entity_is_team = np.array([1.0] * (M - 1) + [0.0] * M, np.float32)

        obs_space = Box(-np.inf, np.inf, (self.obs_dim,))
        act_space = Box(-1.0, 1.0, (4,))
        self.observation_spaces = {a: obs_space for a in self.agents}
        self.action_spaces = {a: act_space for a in self.agents}

        # Physics.
        if jacobian == "auto":
            jacobian = "sparse" if jax.default_backend() == "cpu" else "dense"
        self.jacobian = jacobian
        self.mjcf = build_mjcf(
            self.num_sim,
            field=field,
            robot_shape=robot_shape,
            timestep=self.physics_dt,
            iterations=int(solver_iterations),
            ls_iterations=int(ls_iterations),
            jacobian=jacobian,
        )
        self.mj_model = mujoco.MjModel.from_xml_string(self.mjcf)
        self._mjx_model, self._data0 = _put(self.mj_model, impl)
        self.nq = self.mj_model.nq

    # --- helpers ------------------------------------------------------------

    @property
    def name(self) -> str:
        return f"SSL_{self.num_blue}v{self.num_yellow}"

    @property
    def agent_classes(self) -> dict[str, list[str]]:
        groups = {t: [a for a in self.agents if a.startswith(t)] for t in ("blue", "yellow")}
        return {t: agents for t, agents in groups.items() if agents}

    def entity_view(self, obs: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
        """Split observations ``[..., obs_dim]`` into ``(ego [..., 25], entities [..., K, 8], mask [..., K])``."""
        lay = self.obs_layout
        ego = obs[..., lay["ego"]]
        ents = obs[..., lay["entities"]].reshape(obs.shape[:-1] + (self.K, D_ENT))
        mask = obs[..., lay["entity_mask"]] > 0.5
        return ego, ents, mask

    def _sync(self, state: SSLState) -> SSLState:
        """``qpos``/``qvel`` from the friendly robot/ball fields (of the simulated slots)."""
        s = self.sim_slots
        rq = jnp.concatenate([state.robot_pos[s], state.robot_yaw[s, None]], -1).reshape(-1)
        rv = jnp.concatenate([state.robot_vel[s], state.robot_omega[s, None]], -1).reshape(-1)
        qpos = jnp.concatenate([rq, state.ball_pos]).astype(jnp.float32)
        qvel = jnp.concatenate([rv, state.ball_vel]).astype(jnp.float32)
        return state.replace(qpos=qpos, qvel=qvel)

    def _unsync(self, state: SSLState, qpos, qvel) -> SSLState:
        """Friendly fields from ``qpos``/``qvel``."""
        n, s = self.num_sim, self.sim_slots
        rq, rv = qpos[: 3 * n].reshape(n, 3), qvel[: 3 * n].reshape(n, 3)
        return state.replace(
            qpos=qpos,
            qvel=qvel,
            robot_pos=state.robot_pos.at[s].set(rq[:, :2]),
            robot_yaw=state.robot_yaw.at[s].set(wrap_angle(rq[:, 2])),
            robot_vel=state.robot_vel.at[s].set(rv[:, :2]),
            robot_omega=state.robot_omega.at[s].set(rv[:, 2]),
            ball_pos=qpos[3 * n : 3 * n + 2],
            ball_vel=qvel[3 * n : 3 * n + 2],
        )

    def set_bodies(self, state: SSLState, **fields) -> SSLState:
        """Replace any of ``robot_pos, robot_yaw, robot_vel, robot_omega, ball_pos, ball_vel`` (world frame)
        and keep ``qpos``/``qvel`` consistent; for tests, curricula and hand-built scenes. Jittable."""
        allowed = {"robot_pos", "robot_yaw", "robot_vel", "robot_omega", "ball_pos", "ball_vel"}
        bad = set(fields) - allowed
        if bad:
            raise ValueError(f"set_bodies got unknown field(s) {sorted(bad)}; valid: {sorted(allowed)}")
        fields = {k: jnp.asarray(v, jnp.float32) for k, v in fields.items()}
        state = state.replace(**fields)
        park = jnp.asarray(self.park_pos)
        act = jnp.asarray(self.slot_active)
        state = state.replace(
            robot_pos=jnp.where(act[:, None], state.robot_pos, park),
            robot_vel=jnp.where(act[:, None], state.robot_vel, 0.0),
            robot_omega=jnp.where(act, state.robot_omega, 0.0),
            robot_yaw=jnp.where(act, wrap_angle(state.robot_yaw), 0.0),
        )
        return self._sync(self._refresh_possession(state))

    def _capture(self, robot_pos, robot_yaw, ball_pos, ready):
        """(in_capture [n], holder one-hot [n]) for robots at ``robot_pos`` [n, 2]."""
        c, s = jnp.cos(robot_yaw), jnp.sin(robot_yaw)
        rel = to_ego(ball_pos[None, :] - robot_pos, c, s)
        inside = (rel[:, 0] >= self.capture_x[0]) & (rel[:, 0] <= self.capture_x[1])
        inside &= jnp.abs(rel[:, 1]) <= self.capture_half_width
        inside &= ready
        d = jnp.sum((rel - jnp.array([self.dribbler_point, 0.0])) ** 2, -1)
        d = jnp.where(inside, d, jnp.inf)
        holder = (jnp.arange(d.shape[0]) == jnp.argmin(d)) & inside
        return inside, holder

    def _refresh_possession(self, state: SSLState) -> SSLState:
        ready = (state.kick_cooldown == 0) & state.active & (self.dribbler_max_accel > 0)
        _, holder = self._capture(state.robot_pos, state.robot_yaw, state.ball_pos, ready)
        return state.replace(possession=holder)

    # --- reset ----------------------------------------------------------------

    def _spawn(self, key):
        M, f = self.M, self.field
        k1, k2, k3, k4 = jax.random.split(key, 4)
        if self.spawn == "academy_3v1_keeper":
            # Google Research Football academy_3_vs_1_with_keeper, GRF x in [-1, 1] -> 4.5 m,
            # GRF y in [-0.42, 0.42] -> 3 m; attackers (0.6, 0), (0.7, +-0.2), ball (0.62, 0) at blue_0's dribbler,
            # defender (0.75, 0), keeper on its goal line.
            sx, sy = f.half_length, f.half_width / 0.42
            pos = np.tile(self.park_pos, 1)
            pos[0] = (0.6 * sx, 0.0)
            pos[1] = (0.7 * sx, 0.2 * sy)
            pos[2] = (0.7 * sx, -0.2 * sy)
            pos[M + 0] = (0.75 * sx, 0.0)
            pos[M + 1] = (f.half_length - f.robot_radius - 0.05, 0.0)
            jitter = 0.05 * jax.random.uniform(k1, (2 * M, 2), minval=-1, maxval=1)
            pos = jnp.asarray(pos) + jnp.where(jnp.asarray(self.slot_active)[:, None], jitter, 0.0)
            yaw = jnp.where(jnp.arange(2 * M) < M, 0.0, jnp.pi)
            ball = pos[0] + jnp.array([self.dribbler_point, 0.0])
            return pos, yaw, ball
        # Random: each team's robots in their own half, one y-strip per robot (no overlaps).
        margin = f.robot_radius + 0.1
        u = jax.random.uniform(k1, (2, M, 2))
        strip = (2 * f.half_width - 2 * margin) / M
        y = -f.half_width + margin + strip * (jnp.arange(M)[None, :] + 0.1 + 0.8 * u[..., 1])
        x = 0.3 + (f.half_length - 0.3 - margin) * u[..., 0]
        y = y[:, jax.random.permutation(k4, M)]
        pos = jnp.concatenate([jnp.stack([-x[0], y[0]], -1), jnp.stack([x[1], y[1]], -1)])
        yaw = jax.random.uniform(k2, (2 * M,), minval=-jnp.pi, maxval=jnp.pi)
        ball = jax.random.uniform(k3, (2,), minval=-1.0, maxval=1.0) * jnp.array([1.5, 1.5])
        act = jnp.asarray(self.slot_active)
        dist = jnp.linalg.norm(pos - ball, axis=-1)
        clash = jnp.any(act & (dist < f.robot_radius + f.ball_radius + 0.05))
        ball = jnp.where(clash, jnp.zeros(2), ball)  # robots keep |x| >= 0.3, so the centre is free
        return pos, yaw, ball

    @partial(jax.jit, static_argnums=(0,))
    def reset(self, key: jax.Array):
        k_spawn, k_rng = jax.random.split(key)
        pos, yaw, ball = self._spawn(k_spawn)
        n = 2 * self.M
        zeros_b = jnp.zeros((n,), bool)
        state = SSLState(
            step=jnp.int32(0),
            qpos=jnp.zeros((self.nq,), jnp.float32),
            qvel=jnp.zeros((self.nq,), jnp.float32),
            robot_pos=pos.astype(jnp.float32),
            robot_yaw=yaw.astype(jnp.float32),
            robot_vel=jnp.zeros((n, 2), jnp.float32),
            robot_omega=jnp.zeros((n,), jnp.float32),
            ball_pos=ball.astype(jnp.float32),
            ball_vel=jnp.zeros((2,), jnp.float32),
            active=jnp.asarray(self.slot_active),
            possession=zeros_b,
            kick_cooldown=jnp.zeros((n,), jnp.int32),
            kicked=zeros_b,
            collided=zeros_b,
            touched=zeros_b,
            last_touch_team=jnp.int32(-1),
            last_touch_robot=jnp.int32(-1),
            event=jnp.int32(EVENT_NONE),
            last_action=jnp.zeros((n, 4), jnp.float32),
            dense_reward_scale=jnp.float32(1.0),
            rng=jax.random.key_data(k_rng) if _is_typed_key(k_rng) else k_rng,
        )
        state = self.set_bodies(state)
        return self.get_obs(state), state

    @partial(jax.jit, static_argnums=(0,))
    def step(self, key, state, actions, reset_state=None):
        """Auto-resetting step; the curriculum's ``dense_reward_scale`` survives resets."""
        obs, new_state, rewards, dones, infos = super().step(key, state, actions, reset_state)
        new_state = new_state.replace(dense_reward_scale=state.dense_reward_scale)
        return obs, new_state, rewards, dones, infos

    # --- dynamics ---------------------------------------------------------------

    def _slot_actions(self, key, state: SSLState, actions: dict) -> jax.Array:
        """Normalised actions ``[2M, 4]`` by slot (agents, then the internal opponent policy)."""
        act = jnp.zeros((2 * self.M, 4), jnp.float32)
        for a in self.agents:
            act = act.at[self.agent_slots[a]].set(jnp.asarray(actions[a], jnp.float32).reshape(4))
        if not self.yellow_controlled:
            if callable(self.opponent_policy):
                yellow = self.opponent_policy(self, state, key)
            else:
                from envs.ssl.bot import scripted_bot_actions

                keeper = self.num_yellow - 1 if self.opponent_policy == "scripted_keeper" else None
                yellow = scripted_bot_actions(self, state, team=1, keeper_slot=keeper)
            act = act.at[self.M :].set(jnp.asarray(yellow, jnp.float32).reshape(self.M, 4))
        act = jnp.clip(act, -1.0, 1.0)
        return jnp.where(jnp.asarray(self.slot_active)[:, None], act, 0.0)

    def _robot_clamp(self, p, v):
        """Keep robots (centres ``p`` [n, 2], velocities ``v``) inside the walls and out of the goals."""
        f, r = self.field, self.field.robot_radius
        lim = jnp.array([f.wall_x - r, f.wall_y - r])
        out_hi, out_lo = p > lim, p < -lim
        p = jnp.clip(p, -lim, lim)
        v = jnp.where(out_hi, jnp.minimum(v, 0.0), jnp.where(out_lo, jnp.maximum(v, 0.0), v))
        # Goals as solid boxes: |x| in [half_length, half_length + depth + wall], |y| <= goal half width + wall.
        side = jnp.where(p[:, 0] >= 0, 1.0, -1.0)
        q = jnp.stack([p[:, 0] * side, p[:, 1]], -1)  # mirrored so the goal is at +x
        bx0, bx1 = f.half_length, f.half_length + f.goal_depth + f.goal_wall
        by = f.goal_half_width + f.goal_wall
        closest = jnp.stack([jnp.clip(q[:, 0], bx0, bx1), jnp.clip(q[:, 1], -by, by)], -1)
        delta = q - closest
        dist = jnp.linalg.norm(delta, axis=-1)
        inside = dist < 1e-6
        # Outside the box: push along delta; inside (rare): push out through the front face.
        normal = jnp.where(inside[:, None], jnp.array([-1.0, 0.0]), delta / jnp.maximum(dist, 1e-6)[:, None])
        front = jnp.stack([jnp.full_like(q[:, 1], bx0 - r), q[:, 1]], -1)
        target = jnp.where(inside[:, None], front, closest + normal * r)
        hit = dist < r
        q = jnp.where(hit[:, None], target, q)
        vq = jnp.stack([v[:, 0] * side, v[:, 1]], -1)
        vn = jnp.sum(vq * normal, -1)
        vq = jnp.where((hit & (vn < 0))[:, None], vq - vn[:, None] * normal, vq)
        p = jnp.stack([q[:, 0] * side, q[:, 1]], -1)
        v = jnp.stack([vq[:, 0] * side, vq[:, 1]], -1)
        return p, v

    def _ball_event(self, b0, b1):
        """Event code for the ball moving from ``b0`` to ``b1`` during one sub-step."""
        f = self.field
        lx, ly = f.half_length + f.ball_radius, f.half_width + f.ball_radius
        over_x = jnp.abs(b1[0]) > lx
        over_y = jnp.abs(b1[1]) > ly
        line = jnp.sign(b1[0]) * lx
        dx = b1[0] - b0[0]
        t = jnp.clip((line - b0[0]) / jnp.where(jnp.abs(dx) > 1e-9, dx, 1e-9), 0.0, 1.0)
        y_cross = b0[1] + t * (b1[1] - b0[1])
        goal = over_x & (jnp.abs(y_cross) < f.goal_half_width) & ~over_y
        out = (over_x & ~goal) | over_y
        code = jnp.where(goal, jnp.where(b1[0] > 0, EVENT_GOAL_BLUE, EVENT_GOAL_YELLOW), EVENT_NONE)
        return jnp.where(out, EVENT_OUT, code).astype(jnp.int32)

    def _physics(self, state: SSLState, act: jax.Array) -> SSLState:
        """Run ``substeps`` MJX steps for normalised slot actions ``act`` [2M, 4]."""
        f, n, s = self.field, self.num_sim, self.sim_slots
        a = act[s]
        v_cmd = a[:, :2] * self.max_speed
        v_norm = jnp.linalg.norm(v_cmd, axis=-1, keepdims=True)
        v_cmd = v_cmd * jnp.minimum(1.0, self.max_speed / jnp.maximum(v_norm, 1e-9))
        w_cmd = a[:, 2] * self.max_angular_speed
        kick_speed = jnp.maximum(a[:, 3], 0.0) * self.max_kick_speed
        wants_kick = kick_speed >= self.kick_threshold
        kick_speed = jnp.minimum(kick_speed, BALL_SPEED_LIMIT)
        team_of = jnp.asarray((s >= self.M).astype(np.int32))
        m_r, i_r, m_b = f.robot_mass, f.robot_inertia_z, f.ball_mass
        dt = self.physics_dt
        mx = self._mjx_model

        def substep(carry, _):
            d, prev_rv, cooldown, event, lt_team, lt_robot, collided, touched, kicked = carry
            qpos, qvel = d.qpos, d.qvel
            rq, rv = qpos[: 3 * n].reshape(n, 3), qvel[: 3 * n].reshape(n, 3)
            p, yaw, v, w = rq[:, :2], rq[:, 2], rv[:, :2], rv[:, 2]
            b, vb = qpos[3 * n :], qvel[3 * n :]
            c, sn = jnp.cos(yaw), jnp.sin(yaw)
            # PD controller (world-frame targets), D on the acceleration measured over the last sub-step.
            acc = (rv - prev_rv) / dt
            v_tgt = from_ego(v_cmd, c, sn)
            a_lin = self.pd_kp * (v_tgt - v) - self.pd_kd * acc[:, :2]
            a_norm = jnp.linalg.norm(a_lin, axis=-1, keepdims=True)
            a_lin = a_lin * jnp.minimum(1.0, self.max_accel / jnp.maximum(a_norm, 1e-9))
            a_ang = jnp.clip(self.pd_kp * (w_cmd - w) - self.pd_kd * acc[:, 2], -self.max_angular_accel,
                             self.max_angular_accel)
            frc_robot = jnp.concatenate([m_r * a_lin, (i_r * a_ang)[:, None]], -1).reshape(-1)
            # Dribbler and kicker.
            ready = (cooldown == 0) & (self.dribbler_max_accel > 0)
            inside, holder = self._capture(p, yaw, b, ready)
            has_holder = jnp.any(holder)
            kick_now = holder & wants_kick
            any_kick = jnp.any(kick_now)
            heading = jnp.stack([c, sn], -1)
            kick_vel = jnp.sum(jnp.where(kick_now[:, None], kick_speed[:, None] * heading, 0.0), 0)
            vb = jnp.where(any_kick, kick_vel, vb)
            hp = jnp.sum(jnp.where(holder[:, None], p, 0.0), 0)
            hh = jnp.sum(jnp.where(holder[:, None], heading, 0.0), 0)
            hv = jnp.sum(jnp.where(holder[:, None], v, 0.0), 0)
            hw = jnp.sum(jnp.where(holder, w, 0.0))
            arm = self.dribbler_point * hh
            p_d = hp + arm
            v_d = hv + hw * jnp.array([-arm[1], arm[0]])
            a_b = self.dribbler_stiffness * (p_d - b) + self.dribbler_damping * (v_d - vb)
            a_bn = jnp.linalg.norm(a_b)
            a_b = a_b * jnp.minimum(1.0, self.dribbler_max_accel / jnp.maximum(a_bn, 1e-9))
            a_b = jnp.where(has_holder & ~any_kick, a_b, 0.0)
            cooldown = jnp.where(kick_now, self.kick_cooldown_steps, cooldown)
            kicked = kicked | kick_now
            qvel = qvel.at[3 * n :].set(vb)
            d = d.replace(qvel=qvel, qfrc_applied=jnp.concatenate([frc_robot, m_b * a_b]))
            d = mjx.step(mx, d)
            # Post-step kinematics: robot walls/goals, rolling resistance, ball speed limit.
            qpos, qvel = d.qpos, d.qvel
            rq, rv_new = qpos[: 3 * n].reshape(n, 3), qvel[: 3 * n].reshape(n, 3)
            p2, v2 = self._robot_clamp(rq[:, :2], rv_new[:, :2])
            rq = rq.at[:, :2].set(p2)
            rv_new = rv_new.at[:, :2].set(v2)
            b1, vb1 = qpos[3 * n :], qvel[3 * n :]
            speed = jnp.linalg.norm(vb1)
            new_speed = jnp.minimum(jnp.maximum(speed - self.ball_deceleration * dt, 0.0), BALL_SPEED_LIMIT)
            vb1 = vb1 * (new_speed / jnp.maximum(speed, 1e-9))
            qpos = jnp.concatenate([rq.reshape(-1), b1])
            qvel = jnp.concatenate([rv_new.reshape(-1), vb1])
            d = d.replace(qpos=qpos, qvel=qvel)
            # Events, touches, collisions.
            ev = self._ball_event(b, b1)
            event = jnp.where(event == EVENT_NONE, ev, event)
            dist_b = jnp.linalg.norm(p2 - b1[None, :], axis=-1)
            touch = dist_b < self.touch_distance
            any_touch = jnp.any(touch)
            nearest = jnp.argmin(dist_b)
            lt_team = jnp.where(any_touch, team_of[nearest], lt_team)
            lt_robot = jnp.where(any_touch, jnp.asarray(s)[nearest], lt_robot)
            dpp = jnp.linalg.norm(p2[:, None, :] - p2[None, :, :], axis=-1) + jnp.eye(n) * 1e3
            collided = collided | jnp.any(dpp < self.collision_distance, axis=1)
            touched = touched | touch
            return (d, rv, cooldown, event, lt_team, lt_robot, collided, touched, kicked), None

        d = self._data0.replace(qpos=state.qpos, qvel=state.qvel)
        rv0 = state.qvel[: 3 * n].reshape(n, 3)
        zeros = jnp.zeros((n,), bool)
        carry = (d, rv0, state.kick_cooldown[s], jnp.int32(EVENT_NONE), state.last_touch_team,
                 state.last_touch_robot, zeros, zeros, zeros)
        carry, _ = jax.lax.scan(substep, carry, None, length=self.substeps)
        d, _, cooldown, event, lt_team, lt_robot, collided, touched, kicked = carry
        cooldown = jnp.maximum(cooldown - 1, 0)
        z = jnp.zeros((2 * self.M,), bool)
        state = state.replace(
            kick_cooldown=state.kick_cooldown.at[s].set(cooldown),
            event=event,
            last_touch_team=lt_team.astype(jnp.int32),
            last_touch_robot=lt_robot.astype(jnp.int32),
            collided=z.at[s].set(collided),
            touched=z.at[s].set(touched),
            kicked=z.at[s].set(kicked),
        )
        state = self._unsync(state, d.qpos, d.qvel)
        return self._refresh_possession(state)

    @partial(jax.jit, static_argnums=(0,))
    def step_env(self, key: jax.Array, state: SSLState, actions: dict):
        k_opp, k_rng = jax.random.split(key)
        act = self._slot_actions(k_opp, state, actions)
        new = self._physics(state, act)
        new = new.replace(step=state.step + 1, last_action=act, rng=_key_data(k_rng))
        goal_blue = new.event == EVENT_GOAL_BLUE
        goal_yellow = new.event == EVENT_GOAL_YELLOW
        ball_out = new.event == EVENT_OUT
        time_out = new.step >= self.time_limit
        yellow_touch = jnp.any(new.touched[self.M :])
        possession_lost = jnp.asarray(self.end_on_possession_loss) & yellow_touch
        done = (new.event != EVENT_NONE) | time_out | possession_lost
        terms = self.reward_terms(new)
        rewards, term_infos = {}, {}
        w, scale = self.reward_weights, new.dense_reward_scale
        total = sum(w[k] * terms[k] * (scale if k in DENSE_TERMS else 1.0) for k in REWARD_TERMS)  # [2M]
        for a in self.agents:
            rewards[a] = total[self.agent_slots[a]].astype(jnp.float32)
        idx = jnp.asarray(self.agent_slot_array)
        for k in REWARD_TERMS:
            term_infos[f"reward_terms/{k}"] = terms[k][idx].astype(jnp.float32)
        dones = {a: done for a in self.agents}
        dones["__all__"] = done
        infos = {
            "success": done & goal_blue,
            "goal_blue": goal_blue,
            "goal_yellow": goal_yellow,
            "ball_out": ball_out,
            "time_out": time_out,
            "possession_lost": possession_lost,
            "event": new.event,
            **term_infos,
        }
        return self.get_obs(new), new, rewards, dones, infos

    # --- rewards --------------------------------------------------------------------

    def reward_terms(self, state: SSLState) -> dict[str, jax.Array]:
        """Unweighted reward terms by slot, ``{name: float32 [2M]}`` (0 for inactive slots)."""
        M, hl = self.M, self.field.half_length
        team = jnp.asarray(np.repeat([0, 1], M))
        sign = jnp.where(team == 0, 1.0, -1.0)  # world -> team frame: multiply x and y by sign
        goal_diff = (state.event == EVENT_GOAL_BLUE).astype(jnp.float32) - (state.event == EVENT_GOAL_YELLOW)
        score = sign * goal_diff
        out = state.event == EVENT_OUT
        ball_out = jnp.where(out & (state.last_touch_team == team), -1.0, 0.0)
        collision = jnp.where(state.collided, -1.0, 0.0)
        opp_goal = jnp.stack([sign * hl, jnp.zeros_like(sign)], -1)  # [2M, 2] world frame
        to_goal = opp_goal - state.ball_pos[None, :]
        to_goal = to_goal / jnp.maximum(jnp.linalg.norm(to_goal, axis=-1, keepdims=True), 1e-6)
        b2g = jnp.sum(state.ball_vel[None, :] * to_goal, -1)
        to_ball = state.ball_pos[None, :] - state.robot_pos
        to_ball = to_ball / jnp.maximum(jnp.linalg.norm(to_ball, axis=-1, keepdims=True), 1e-6)
        r2bv = jnp.sum(state.robot_vel * to_ball, -1)
        heading = jnp.stack([jnp.cos(state.robot_yaw), jnp.sin(state.robot_yaw)], -1)
        r2bd = jnp.sum(heading * to_ball, -1)
        dribbling = jnp.where(state.possession, -jnp.linalg.norm(state.robot_vel, axis=-1), 0.0)
        terms = {
            "score": score,
            "ball_out": ball_out,
            "collision": collision,
            "ball_to_goal_velocity": b2g,
            "robot_to_ball_velocity": r2bv,
            "robot_to_ball_direction": r2bd,
            "dribbling": dribbling,
        }
        return {k: jnp.where(state.active, v, 0.0).astype(jnp.float32) for k, v in terms.items()}

    # --- observations ---------------------------------------------------------------

    def team_view(self, state: SSLState, team: int) -> dict[str, jax.Array]:
        """State arrays in ``team``'s team frame (0 blue, 1 yellow), own slots first.

        Keys: pos [2M, 2], yaw [2M], vel [2M, 2], omega [2M], active, possession, kick_ready [2M] (bool),
        ball_pos [2], ball_vel [2].
        """
        M = self.M
        order = np.arange(2 * M) if team == 0 else np.concatenate([np.arange(M, 2 * M), np.arange(M)])
        sgn = 1.0 if team == 0 else -1.0
        yaw = state.robot_yaw[order] + (0.0 if team == 0 else jnp.pi)
        return {
            "pos": sgn * state.robot_pos[order],
            "yaw": wrap_angle(yaw),
            "vel": sgn * state.robot_vel[order],
            "omega": state.robot_omega[order],
            "active": state.active[order],
            "possession": state.possession[order],
            "kick_ready": (state.kick_cooldown == 0)[order],
            "ball_pos": sgn * state.ball_pos,
            "ball_vel": sgn * state.ball_vel,
        }

    def _team_obs(self, state: SSLState, team: int, key) -> jax.Array:
        """Observations ``[M, obs_dim]`` of ``team``'s slots (rows of inactive slots are meaningless)."""
        M, f = self.M, self.field
        tv = self.team_view(state, team)
        P, Y, V, W = tv["pos"], tv["yaw"], tv["vel"], tv["omega"]
        A = tv["active"]
        c, s = jnp.cos(Y[:M]), jnp.sin(Y[:M])
        own_p, own_v = P[:M], V[:M]
        opp_goal = jnp.array([f.half_length, 0.0])
        field_info = jnp.array([f.half_length, f.half_width, f.goal_half_width, f.goal_depth,
                                f.defense_depth, f.defense_half_width], jnp.float32)
        n_team = jnp.sum(A[:M]) / M
        n_opp = jnp.sum(A[M:]) / M
        ego = jnp.concatenate(
            [
                own_p,
                jnp.stack([c, s], -1),
                to_ego(own_v, c, s),
                W[:M, None],
                to_ego(tv["ball_pos"][None] - own_p, c, s),
                to_ego(tv["ball_vel"][None] - own_v, c, s),
                to_ego(opp_goal[None] - own_p, c, s),
                to_ego(-opp_goal[None] - own_p, c, s),
                tv["possession"][:M, None].astype(jnp.float32),
                tv["kick_ready"][:M, None].astype(jnp.float32),
                jnp.broadcast_to(field_info, (M, NUM_TERMS_OBS_FIELD)),
                jnp.broadcast_to(jnp.stack([n_team, n_opp]), (M, 2)),
            ],
            -1,
        )
        idx = jnp.asarray(self.entity_index)  # [M, K]
        cc, ss = c[:, None], s[:, None]
        dyaw = Y[idx] - Y[:M, None]
        flags = jnp.broadcast_to(jnp.asarray(self.entity_is_team), (M, self.K))
        ents = jnp.concatenate(
            [
                to_ego(P[idx] - own_p[:, None], cc, ss),
                jnp.cos(dyaw)[..., None],
                jnp.sin(dyaw)[..., None],
                to_ego(V[idx] - own_v[:, None], cc, ss),
                flags[..., None],
                (1.0 - flags)[..., None],
            ],
            -1,
        )  # [M, K, D_ENT]
        mask = A[idx].astype(jnp.float32)
        if self.obs_noise:
            k1, k2 = jax.random.split(key)
            ego = ego + jnp.asarray(self.ego_noise) * jax.random.normal(k1, ego.shape)
            ents = ents + jnp.asarray(self.ent_noise) * jax.random.normal(k2, ents.shape)
        ents = ents * mask[..., None]
        return jnp.concatenate([ego, ents.reshape(M, -1), mask], -1).astype(jnp.float32)

    @partial(jax.jit, static_argnums=(0,))
    def get_obs(self, state: SSLState) -> dict[str, jax.Array]:
        key = jax.random.wrap_key_data(state.rng) if self.obs_noise else None
        kb, ky = jax.random.split(key) if self.obs_noise else (None, None)
        obs_b = self._team_obs(state, 0, kb)
        obs = {f"blue_{i}": obs_b[i] for i in range(self.num_blue)}
        if self.yellow_controlled:
            obs_y = self._team_obs(state, 1, ky)
            obs.update({f"yellow_{i}": obs_y[i] for i in range(self.num_yellow)})
        return obs

    def team_global_state(self, state: SSLState, team: int) -> jax.Array:
        """Noise-free global state from ``team``'s perspective (see the module docstring)."""
        tv = self.team_view(state, team)
        act = tv["active"].astype(jnp.float32)
        robots = jnp.concatenate(
            [
                tv["pos"],
                jnp.cos(tv["yaw"])[:, None],
                jnp.sin(tv["yaw"])[:, None],
                tv["vel"],
                tv["omega"][:, None],
                act[:, None],
                tv["possession"][:, None].astype(jnp.float32),
                tv["kick_ready"][:, None].astype(jnp.float32),
            ],
            -1,
        ) * act[:, None]
        lt = state.last_touch_team
        own = lt == team
        touch = jnp.stack([lt < 0, own & (lt >= 0), (lt >= 0) & ~own]).astype(jnp.float32)
        time_left = 1.0 - state.step.astype(jnp.float32) / self.time_limit
        return jnp.concatenate(
            [robots.reshape(-1), tv["ball_pos"], tv["ball_vel"], time_left[None], touch]
        ).astype(jnp.float32)

    def summarise_trajectory(self, states, actions=None) -> str:
        """Kicks, passes, interceptions, shots, goals and the ball leaving the field, step by step."""
        M = self.M
        names = {i: f"blue_{i}" for i in range(self.num_blue)}
        names.update({M + i: f"yellow_{i}" for i in range(self.num_yellow)})
        kicked, touched = np.asarray(states.kicked), np.asarray(states.touched)
        team_of = lambda slot: "blue" if slot < M else "yellow"  # noqa: E731
        ball, ball_vel, event = np.asarray(states.ball_pos), np.asarray(states.ball_vel), np.asarray(states.event)
        lines = [f"Episode of {len(ball) - 1} control steps, {self.num_blue} blue vs {self.num_yellow} yellow "
                 f"(blue attacks +x). Ball starts at ({ball[0, 0]:.2f}, {ball[0, 1]:.2f}) m."]
        last_kicker = None
        for t in range(1, len(ball)):
            for slot in np.flatnonzero(touched[t] & ~kicked[t]):
                if slot not in names:
                    continue
                if last_kicker is not None and last_kicker != slot:
                    kind = "pass" if team_of(last_kicker) == team_of(slot) else "interception"
                    lines.append(f"step {t}: {names[slot]} received the ball from {names[last_kicker]} ({kind})")
                last_kicker = None
            for slot in np.flatnonzero(kicked[t]):
                if slot not in names:
                    continue
                # A shot: the ball heads for the opponent goal mouth (straight-line prediction, 0.2 m slack).
                goal_x = self.field.half_length if slot < M else -self.field.half_length
                vx, vy = ball_vel[t]
                heading = vx * np.sign(goal_x) > 0
                y_at_line = ball[t, 1] + vy * (goal_x - ball[t, 0]) / vx if heading else np.inf
                kind = "a shot at the opponent goal" if abs(y_at_line) < self.field.goal_half_width + 0.2 else "a kick"
                lines.append(f"step {t}: {names[slot]} made {kind} from ({ball[t, 0]:.2f}, {ball[t, 1]:.2f}) m "
                             f"at {np.hypot(*ball_vel[t]):.1f} m/s")
                last_kicker = slot
            if event[t] in (1, 2):
                lines.append(f"step {t}: {'blue' if event[t] == 1 else 'yellow'} scored a goal")
            elif event[t] == 3:
                lines.append(f"step {t}: the ball left the field at ({ball[t, 0]:.2f}, {ball[t, 1]:.2f}) m")
        if len(lines) == 1:
            lines.append("Nobody kicked the ball and nothing was scored.")
        lines.append(f"Ball ends at ({ball[-1, 0]:.2f}, {ball[-1, 1]:.2f}) m.")
        return "\n".join(lines)

    @partial(jax.jit, static_argnums=(0,))
    def get_global_state(self, state: SSLState) -> jax.Array:
        return self.team_global_state(state, 0)

    def global_state_space(self) -> Box:
        return Box(-np.inf, np.inf, (2 * self.M * 10 + 8,))


def _is_typed_key(key) -> bool:
    return jnp.issubdtype(key.dtype, jax.dtypes.prng_key)


def _key_data(key):
    return jax.random.key_data(key) if _is_typed_key(key) else key


def _put(mj_model, impl: str):
    """The MJX model and a zero data template for ``impl``."""
    if impl == "warp":
        import mujoco.mjx.warp as mjx_warp

        if not (mjx_warp.WARP_INSTALLED and mjx_warp.mujoco_warp is not None):
            raise ImportError(
                "impl='warp' needs MuJoCo Warp (warp-lang and the mujoco_warp backend of mujoco-mjx: "
                "pip install 'jaxmarl-sem[warp]') and an NVIDIA GPU; use impl='jax' otherwise"
            )
        mx = mjx.put_model(mj_model, impl="warp")
        return mx, mjx.make_data(mx)
    mx = mjx.put_model(mj_model, impl="jax")
    return mx, mjx.make_data(mx, impl="jax")

