"""Predator-prey with small and large prey: MPE ``simple_tag`` physics, SemDiv's two prey types.

Predators (the learners) chase prey in a continuous 2-D arena with static
obstacles. The physics is exactly MPE2's ``simple_tag`` (``mpe2._mpe_utils.core``):
discrete or continuous force actions, soft contact forces between every pair of
colliding entities, damping and a speed cap. There are two prey types:

* a **small** prey is captured when at least one predator touches it;
* a **large** prey is captured only when at least ``large_prey_catchers``
  predators (default 2) touch it on the same step.

"Touching" is MPE's ``is_collision``: centre distance strictly less than the sum
of the two radii, measured after the step's physics update.

``make("predator_prey")`` is SemDiv's configuration: 2 predators, one small and
one large prey, 2 obstacles, 25 steps; the episode ends on the first capture
(or at the time limit) and it succeeds when a capture happened. Prey are
scripted (``prey_policy="heuristic"``, rules below) unless
``prey_policy="external"``, which turns them into agents with ``simple_tag``'s
good-agent observation and reward. With ``reward_mode="tag"`` predators get
``simple_tag``'s adversary reward instead of capture rewards and the episode only
ends at the time limit, so::

    PredatorPrey(num_predators=3, num_small_prey=1, num_large_prey=0, num_obstacles=2,
                 prey_policy="external", reward_mode="tag", end_on_capture=False, time_limit=25)

is MPE2 ``simple_tag_v4`` (== ``simple_tag_v3``: ``num_good=1, num_adversaries=3,
num_obstacles=2, max_cycles=25``, discrete actions) step for step: same agent
names, observation layout, rewards, dynamics and episode length (checked by
``tests/test_predator_prey.py`` against mpe2 itself).

Entities are indexed, in this order (``P`` predators, ``S`` small prey, ``L``
large prey, ``O`` obstacles, ``N = S + L`` prey, ``M = P + N`` movable
entities, ``E = M + O`` entities)::

    0 .. P-1        predators      agents "adversary_0" .. "adversary_{P-1}"
    P .. P+S-1      small prey     agents "agent_0" .. "agent_{S-1}" (external prey only)
    P+S .. M-1      large prey     agents "agent_{S}" .. "agent_{N-1}" (external prey only)
    M .. E-1        obstacles      (static, never agents)

Agent names follow MPE (``adversary_i`` = predator ``i``, ``agent_j`` = prey
``j``), so code written for ``simple_tag`` works unchanged. With the default
heuristic prey only the predators are agents.

State fields
------------
pos : float32 [E, 2]
    Positions of every entity in world units (arena centre at the origin; agents
    start uniformly in [-1, 1]^2, obstacles in [-0.9, 0.9]^2, nothing holds them
    inside; x then y). Rows in entity order: predators ``0..P-1``, small prey
    ``P..P+S-1``, large prey ``P+S..M-1``, obstacles ``M..E-1``. Default
    configuration: ``E = 6`` (rows 0-1 predators, row 2 small prey, row 3 large
    prey, rows 4-5 obstacles). Radii (defaults): predators 0.075, small prey
    0.05, large prey 0.1, obstacles 0.2; two entities touch when their centre
    distance is below the sum of their radii.
vel : float32 [M, 2]
    Velocities of the movable entities (predators then prey, same rows as
    ``pos[:M]``) in world units per second; one step lasts ``dt`` = 0.1 s.
    Obstacles never move and have no row. Speeds never exceed the entity's
    ``max_speed`` (defaults: predators 1.0, small prey 1.3, large prey 0.8).
captured : bool [N]
    ``captured[j]`` is true when prey ``j`` (row ``P + j`` of ``pos``) has been
    captured at least once in this episode (capture rules in ``Rewards``; in
    ``reward_mode="tag"`` it records that the capture condition was met).
prey_large : bool [N]
    Constant prey type: ``prey_large[j]`` is true for large prey (``j >= S``),
    false for small prey.
step : int32 scalar
    Steps taken in the current episode (0 after reset; equals ``time_limit`` on
    the state returned by the step that ends an episode at the time limit).

Observations
------------
Float32 vectors, exactly ``simple_tag``'s layout (all positions are relative to
the observer except its own position)::

    [self_vel (2), self_pos (2),
     obstacle_pos - self_pos          (2 per obstacle, obstacle order),
     other_pos - self_pos             (2 per other movable entity, entity order
                                       without the observer: predators, small, large prey),
     prey velocities                  (2 per prey, prey order, without the observer)]

Sizes: predator ``4 + 2*O + 2*(M-1) + 2*N``, prey ``4 + 2*O + 2*(M-1) + 2*(N-1)``
(default configuration: 18 per predator; simple_tag's configuration: 16 per
predator, 14 for the prey).
The prey type is given by slot position (small prey slots come first).
``get_global_state`` is ``[pos.ravel() (2E), vel.ravel() (2M), captured (N),
step / time_limit (1)]`` as float32.

Actions
-------
Discrete(5), MPE's mapping: 0 no-op, 1 left (-x), 2 right (+x), 3 down (-y),
4 up (+y); the force is the unit direction times the entity's ``accel``.
With ``continuous_actions=True``: Box(0, 1, (5,)) as in MPE, force
``accel * (a[2] - a[1], a[4] - a[3])`` (``a[0]`` is ignored; actions are
clipped to [0, 1] first, as MPE2's wrapper does). ``agent_classes`` groups the
agents as ``{"predators": [...], "prey": [...]}`` (prey only when external).

Heuristic prey (``prey_policy="heuristic"``) push, every step, with force
``accel * prey_effort * d / max(|d|, 1)`` where ``d`` is the sum of

* flight: for every predator within ``prey_flee_radius`` (centre distance
  ``r``), the unit vector away from it times ``1 - r / prey_flee_radius``;
* obstacle avoidance: for every obstacle, the unit vector away from it times
  ``clip(1 - gap / 0.1, 0, 1)``, ``gap`` being the distance between the surfaces;
* boundary: per axis, ``-sign(x) * max(0, |x| - 0.8) / 0.2`` (pushes back
  towards the centre past 0.8 and at full strength at 1.0, where simple_tag's
  boundary penalty for prey begins to bite);
* noise: a standard normal 2-vector times ``prey_noise``.

So a prey stands nearly still (jittering) until a predator comes within
``prey_flee_radius``, then runs away with a force that grows as the predator gets
closer. Large prey use the same rule with their own size, accel and max speed
(by default radius 0.1, accel 3.0, max speed 0.8: bigger and slower than small
prey, so two predators can pin one). Defaults ``prey_flee_radius=0.75``,
``prey_effort=1.0``, ``prey_noise=0.3``. Tuned so that, in the default
configuration, uniformly random predators succeed in about 2-5 % of episodes
(mostly prey that spawn next to a predator), while untrained scripts succeed
far more often: both predators steering straight at the small prey about 40 %,
with lead pursuit about 65 %, both chasing the large prey about 30 % (20 %
large-prey captures).

Rewards
-------
``reward_mode="capture"`` (default): each step every predator gets the shared
team reward ``small_prey_reward * (small prey captured this step) +
large_prey_reward * (large prey captured this step)``. A small prey is captured
on a step when >= 1 predator touches it after the physics update, a large prey
when >= ``large_prey_catchers`` predators touch it at once. With
``end_on_capture=False`` a captured prey is respawned uniformly in [-1, 1]^2
with zero velocity and may be captured again.

``reward_mode="tag"``: every predator gets ``simple_tag``'s adversary reward,
``+10`` for every (predator, prey) pair touching after the update (shared), for
both prey types; nothing is respawned.

External prey (``prey_policy="external"``), both modes: ``simple_tag``'s
good-agent reward, ``-10`` per predator touching it, minus the boundary penalty
``sum over x, y of bound(|coordinate|)`` with ``bound(x) = 0`` for ``x < 0.9``,
``10 (x - 0.9)`` for ``x < 1`` and ``min(exp(2x - 2), 10)`` beyond.

Episode end
-----------
The episode ends on the step after which ``step == time_limit`` (exactly
``time_limit`` transitions), or, when ``end_on_capture`` (default in
``reward_mode="capture"``), on the first step on which any prey is captured.
``end_on_capture=None`` (the default) means True for ``"capture"`` and False for
``"tag"``; True together with ``"tag"`` is rejected.
``infos["success"]`` is true on the final step when at least one prey was
captured during the episode (for ``"tag"``: the capture condition held on some
step). Every agent's done equals ``dones["__all__"]``. Per-step infos:
``captured_small`` / ``captured_large`` (int32, prey of that type captured on
this step).

Differences from simple_tag
---------------------------
* Two prey types; capture rules, capture rewards, end on capture and respawn
  (``reward_mode="capture"``) do not exist in simple_tag. Large prey physics
  (``large_prey_*``) has no simple_tag counterpart.
* Prey may be scripted (heuristic above) instead of agents.
* simple_tag's unused 2-dim communication state (agents are silent) is not
  kept; neither are colours or rendering.
* Float32 instead of MPE's float64 physics. Over 25-step episodes with random
  actions everything agrees with MPE2 to a few 1e-5; long chains of contacts
  (predators pressing on a prey) amplify rounding (the soft contact force about
  doubles a position error per step), so such trajectories can drift past 1e-4
  while every single transition still agrees to < 1e-5.
* Unlike JaxMARL's ``MPE_simple_tag_v3`` (26 transitions per episode, obstacles
  spawned in [-1, 1]^2), episodes last exactly ``time_limit`` steps and obstacles
  spawn in [-0.9, 0.9]^2, as in MPE2.
"""

from __future__ import annotations

from functools import partial
from numbers import Integral, Real

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from jaxmarl_sem.environment import MultiAgentEnv, State
from jaxmarl_sem.spaces import Box, Discrete

_TAG_REWARD = 10.0  # simple_tag's +10 / -10 per predator-prey collision
_BOUNDARY_START = 0.8  # heuristic prey: boundary push starts here ...
_BOUNDARY_FULL = 1.0  # ... and reaches full strength here
_OBSTACLE_RANGE = 0.1  # heuristic prey: obstacle avoidance within this surface gap


@struct.dataclass
class PredatorPreyState(State):
    pos: jax.Array  # float32 [E, 2], entity positions
    vel: jax.Array  # float32 [M, 2], velocities of predators and prey
    captured: jax.Array  # bool [N], prey captured at least once this episode
    prey_large: jax.Array  # bool [N], constant prey type


def _int_arg(name, value, low, high=None):
    ok = isinstance(value, Integral) and not isinstance(value, bool) and value >= low
    ok = ok and (high is None or value <= high)
    if not ok:
        valid = f"an integer >= {low}" if high is None else f"an integer in [{low}, {high}]"
        if name == "large_prey_catchers" and high is not None:
            valid += f" (at most num_predators={high})"
        raise ValueError(f"{name}={value!r} is invalid; {name} must be {valid}")
    return int(value)


def _float_arg(name, value, low=0.0, low_inclusive=False, high=None, high_inclusive=True):
    ok = isinstance(value, Real) and not isinstance(value, bool) and np.isfinite(value)
    if ok:
        ok = value >= low if low_inclusive else value > low
        if high is not None:
            ok = ok and (value <= high if high_inclusive else value < high)
    if not ok:
        lo = f"{'>=' if low_inclusive else '>'} {low}"
        hi = "" if high is None else f" and {'<=' if high_inclusive else '<'} {high}"
        raise ValueError(f"{name}={value!r} is invalid; {name} must be a finite number {lo}{hi}")
    return float(value)


def _finite_arg(name, value):
    if not (isinstance(value, Real) and not isinstance(value, bool) and np.isfinite(value)):
        raise ValueError(f"{name}={value!r} is invalid; {name} must be a finite number")
    return float(value)


def _choice_arg(name, value, choices):
    if value not in choices:
        raise ValueError(f"{name}={value!r} is invalid; {name} must be one of {', '.join(map(repr, choices))}")
    return value


def _bool_arg(name, value):
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name}={value!r} is invalid; {name} must be True or False")
    return bool(value)


def _bound(x):
    """simple_tag's boundary penalty for one coordinate (elementwise)."""
    ax = jnp.abs(x)
    return jnp.where(ax < 0.9, 0.0, jnp.where(ax < 1.0, (ax - 0.9) * 10.0, jnp.minimum(jnp.exp(2.0 * ax - 2.0), 10.0)))


def _without_diagonal(x):
    """``x[i, j]`` for ``j != i``: [n, n, ...] -> [n, n-1, ...] by reshapes (no gather)."""
    n = x.shape[0]
    rest = x.shape[2:]
    if n == 1:
        return jnp.zeros((1, 0) + rest, x.dtype)
    flat = x.reshape((n * n,) + rest)[1:]
    return flat.reshape((n - 1, n + 1) + rest)[:, :n].reshape((n, n - 1) + rest)


class PredatorPrey(MultiAgentEnv):
    """MPE predator-prey with small (1 catcher) and large (``large_prey_catchers``) prey; see the module doc."""


    obs_from_state = True  # observations are a function of the state (noise lives in the prey policy)

    def __init__(
        self,
        num_predators: int = 2,
        num_small_prey: int = 1,
        num_large_prey: int = 1,
        num_obstacles: int = 2,
        time_limit: int = 25,
        large_prey_catchers: int = 2,
        small_prey_reward: float = 1.0,
        large_prey_reward: float = 3.0,
        end_on_capture: bool | None = None,
        prey_policy: str = "heuristic",
        reward_mode: str = "capture",
        continuous_actions: bool = False,
        prey_flee_radius: float = 0.75,
        prey_effort: float = 1.0,
        prey_noise: float = 0.3,
        damping: float = 0.25,
        dt: float = 0.1,
        contact_force: float = 1e2,
        contact_margin: float = 1e-3,
        mass: float = 1.0,
        predator_size: float = 0.075,
        predator_accel: float = 3.0,
        predator_max_speed: float = 1.0,
        small_prey_size: float = 0.05,
        small_prey_accel: float = 4.0,
        small_prey_max_speed: float = 1.3,
        large_prey_size: float = 0.1,
        large_prey_accel: float = 3.0,
        large_prey_max_speed: float = 0.8,
        obstacle_size: float = 0.2,
    ):
        P = _int_arg("num_predators", num_predators, 1)
        S = _int_arg("num_small_prey", num_small_prey, 0)
        L = _int_arg("num_large_prey", num_large_prey, 0)
        O = _int_arg("num_obstacles", num_obstacles, 0)
        if S + L < 1:
            raise ValueError(
                f"num_small_prey={S!r} and num_large_prey={L!r} are invalid; there must be at least one prey"
                " (num_small_prey + num_large_prey >= 1)"
            )
        self.time_limit = _int_arg("time_limit", time_limit, 1)
        # (a large prey needing more predators than there are could never be caught)
        self.large_prey_catchers = _int_arg("large_prey_catchers", large_prey_catchers, 1, P if L else None)
        self.small_prey_reward = _finite_arg("small_prey_reward", small_prey_reward)
        self.large_prey_reward = _finite_arg("large_prey_reward", large_prey_reward)
        self.prey_policy = _choice_arg("prey_policy", prey_policy, ("heuristic", "external"))
        self.reward_mode = _choice_arg("reward_mode", reward_mode, ("capture", "tag"))
        if end_on_capture is None:
            end_on_capture = reward_mode == "capture"
        self.end_on_capture = _bool_arg("end_on_capture", end_on_capture)
        if self.end_on_capture and reward_mode == "tag":
            raise ValueError(
                "end_on_capture=True is invalid with reward_mode='tag': tag episodes only end at the time limit, so"
                " end_on_capture must be False or None (or use reward_mode='capture')"
            )
        self.continuous_actions = _bool_arg("continuous_actions", continuous_actions)
        self.prey_flee_radius = _float_arg("prey_flee_radius", prey_flee_radius)
        self.prey_effort = _float_arg("prey_effort", prey_effort, 0.0, True)
        self.prey_noise = _float_arg("prey_noise", prey_noise, 0.0, True)
        self.damping = _float_arg("damping", damping, 0.0, True, 1.0, False)
        self.dt = _float_arg("dt", dt)
        self.contact_force = _float_arg("contact_force", contact_force, 0.0, True)
        self.contact_margin = _float_arg("contact_margin", contact_margin)
        self.mass = _float_arg("mass", mass)
        body = {}  # radius, accel and max speed of each entity type
        for name, value in [
            ("predator_size", predator_size),
            ("predator_accel", predator_accel),
            ("predator_max_speed", predator_max_speed),
            ("small_prey_size", small_prey_size),
            ("small_prey_accel", small_prey_accel),
            ("small_prey_max_speed", small_prey_max_speed),
            ("large_prey_size", large_prey_size),
            ("large_prey_accel", large_prey_accel),
            ("large_prey_max_speed", large_prey_max_speed),
            ("obstacle_size", obstacle_size),
        ]:
            body[name] = _float_arg(name, value)
        self.entity_params = body

        self.num_predators, self.num_small_prey, self.num_large_prey, self.num_obstacles = P, S, L, O
        self.num_prey = N = S + L
        self.num_movable = M = P + N
        self.num_entities = E = M + O

        self.predators = [f"adversary_{i}" for i in range(P)]
        self.prey = [f"agent_{j}" for j in range(N)]
        agents = self.predators + (self.prey if self.prey_policy == "external" else [])
        super().__init__(len(agents))
        self.agents = agents
        self.num_controlled = len(agents)  # predators, then prey when external

        f32 = np.float32
        self.size = np.concatenate(
            [np.full(P, body["predator_size"]), np.full(S, body["small_prey_size"]),
             np.full(L, body["large_prey_size"]), np.full(O, body["obstacle_size"])]
        ).astype(f32)
        self.accel = np.concatenate(
            [np.full(P, body["predator_accel"]), np.full(S, body["small_prey_accel"]),
             np.full(L, body["large_prey_accel"])]
        ).astype(f32)
        self.max_speed = np.concatenate(
            [np.full(P, body["predator_max_speed"]), np.full(S, body["small_prey_max_speed"]),
             np.full(L, body["large_prey_max_speed"])]
        ).astype(f32)
        self.prey_large_np = np.arange(N) >= S
        self.catchers_needed = np.where(self.prey_large_np, self.large_prey_catchers, 1).astype(np.int32)
        self.prey_reward_np = np.where(self.prey_large_np, self.large_prey_reward, self.small_prey_reward).astype(f32)
        self.dist_min = (self.size[:M, None] + self.size[None, :]).astype(f32)  # [M, E]
        self.not_self = ~np.eye(M, E, dtype=bool)
        self.spawn_scale = np.where(np.arange(E) < M, 1.0, 0.9).astype(f32)[:, None]

        pred_dim = 4 + 2 * O + 2 * (M - 1) + 2 * N
        prey_dim = 4 + 2 * O + 2 * (M - 1) + 2 * (N - 1)
        self.observation_spaces = {a: Box(-jnp.inf, jnp.inf, (pred_dim,)) for a in self.predators}
        if self.prey_policy == "external":
            self.observation_spaces.update({a: Box(-jnp.inf, jnp.inf, (prey_dim,)) for a in self.prey})
        if self.continuous_actions:
            self.action_spaces = {a: Box(0.0, 1.0, (5,)) for a in self.agents}
        else:
            self.action_spaces = {a: Discrete(5) for a in self.agents}

    # --- API -------------------------------------------------------------

    @property
    def agent_classes(self) -> dict[str, list[str]]:
        classes = {"predators": list(self.predators)}
        if self.prey_policy == "external":
            classes["prey"] = list(self.prey)
        return classes

    @partial(jax.jit, static_argnums=(0,))
    def reset(self, key: jax.Array):
        # one draw for everything (random bits are the main cost of a reset on CPU): agents in
        # [-1, 1]^2, obstacles in [-0.9, 0.9]^2
        pos = jax.random.uniform(key, (self.num_entities, 2), jnp.float32, -1.0, 1.0) * jnp.asarray(self.spawn_scale)
        state = PredatorPreyState(
            step=jnp.int32(0),
            pos=pos,
            vel=jnp.zeros((self.num_movable, 2), jnp.float32),
            captured=jnp.zeros((self.num_prey,), bool),
            prey_large=jnp.asarray(self.prey_large_np),
        )
        return self.get_obs(state), state

    def _decode_actions(self, actions) -> tuple[jax.Array, jax.Array]:
        """Force components (x, y), each [num_controlled], from the agents' actions."""
        acts = [jnp.asarray(actions[a]) for a in self.agents]
        accel = self.accel[: self.num_controlled]
        if self.continuous_actions:
            # clipped to the space, as MPE2's ClipOutOfBoundsWrapper does
            a = jnp.clip(jnp.stack([x.reshape(5) for x in acts]).astype(jnp.float32), 0.0, 1.0)
            return (a[:, 2] - a[:, 1]) * accel, (a[:, 4] - a[:, 3]) * accel
        # MPE's mapping 0 no-op, 1 -x, 2 +x, 3 -y, 4 +y, by comparisons (cheaper than a gather under vmap)
        idx = jnp.stack([x.reshape(()) for x in acts]).astype(jnp.int32)
        ux = (idx == 2).astype(jnp.float32) - (idx == 1).astype(jnp.float32)
        uy = (idx == 4).astype(jnp.float32) - (idx == 3).astype(jnp.float32)
        return ux * accel, uy * accel

    def _heuristic_prey_force(self, key, px, py, dx, dy, dist) -> tuple[jax.Array, jax.Array]:
        """Force components (x, y), each [N], of the scripted prey (module doc, ``Actions``).

        ``dx, dy, dist`` [M, E] are the pre-step offsets row - column and their norms.
        """
        P, M = self.num_predators, self.num_movable
        inv = 1.0 / jnp.maximum(dist[P:M], 1e-6)  # [N, E]
        # flee predators within the flee radius
        w = jnp.clip(1.0 - dist[P:M, :P] / self.prey_flee_radius, 0.0, 1.0) * inv[:, :P]  # [N, P]
        hx = jnp.sum(w * dx[P:M, :P], axis=1)
        hy = jnp.sum(w * dy[P:M, :P], axis=1)
        # avoid obstacles
        if self.num_obstacles:
            gap = dist[P:M, M:] - self.dist_min[P:M, M:]
            w = jnp.clip(1.0 - gap / _OBSTACLE_RANGE, 0.0, 1.0) * inv[:, M:]  # [N, O]
            hx = hx + jnp.sum(w * dx[P:M, M:], axis=1)
            hy = hy + jnp.sum(w * dy[P:M, M:], axis=1)
        # stay inside the arena
        x, y = px[P:M], py[P:M]
        span = _BOUNDARY_FULL - _BOUNDARY_START
        hx = hx - jnp.sign(x) * jnp.maximum(jnp.abs(x) - _BOUNDARY_START, 0.0) / span
        hy = hy - jnp.sign(y) * jnp.maximum(jnp.abs(y) - _BOUNDARY_START, 0.0) / span
        if self.prey_noise > 0:
            noise = jax.random.normal(key, (2, self.num_prey), jnp.float32)
            hx, hy = hx + self.prey_noise * noise[0], hy + self.prey_noise * noise[1]
        scale = self.accel[P:M] * self.prey_effort / jnp.maximum(jnp.sqrt(hx * hx + hy * hy), 1.0)
        return hx * scale, hy * scale

    @partial(jax.jit, static_argnums=(0,))
    def step_env(self, key: jax.Array, state: PredatorPreyState, actions):
        P, N, M = self.num_predators, self.num_prey, self.num_movable
        respawn = self.reward_mode == "capture" and not self.end_on_capture
        k_noise, k_respawn = jax.random.split(key) if respawn else (key, None)
        pos, vel = state.pos, state.vel
        # x and y are handled as separate arrays: elementwise maths instead of reductions over a
        # trailing axis of size 2 keeps the vmapped step a few large loop fusions on CPU and GPU.
        px, py, vx, vy = pos[:, 0], pos[:, 1], vel[:, 0], vel[:, 1]

        # pairwise geometry before the step: rows = movable entities, columns = all entities
        dx = px[:M, None] - px[None, :]  # [M, E], p_row - p_col
        dy = py[:M, None] - py[None, :]
        dist = jnp.sqrt(dx * dx + dy * dy)  # [M, E]

        # action forces
        ux, uy = self._decode_actions(actions)
        if self.prey_policy == "heuristic":
            hx, hy = self._heuristic_prey_force(k_noise, px, py, dx, dy, dist)
            ux, uy = jnp.concatenate([ux, hx]), jnp.concatenate([uy, hy])

        # soft contact forces of every colliding pair (MPE's get_collision_force), summed per row
        k = self.contact_margin
        safe_dist = jnp.where(self.not_self, dist, 1.0)
        penetration = jnp.logaddexp(0.0, -(dist - self.dist_min) / k) * k
        coef = jnp.where(self.not_self, self.contact_force * penetration / safe_dist, 0.0)
        fx = ux + jnp.sum(coef * dx, axis=1)
        fy = uy + jnp.sum(coef * dy, axis=1)

        # integrate (MPE order: position with the old velocity, then damp, push, cap speed)
        nx = px[:M] + vx * self.dt
        ny = py[:M] + vy * self.dt
        vx = vx * (1.0 - self.damping) + fx * (self.dt / self.mass)
        vy = vy * (1.0 - self.damping) + fy * (self.dt / self.mass)
        speed = jnp.sqrt(vx * vx + vy * vy)
        scale = jnp.where(speed > self.max_speed, self.max_speed / jnp.where(speed > 0, speed, 1.0), 1.0)
        vx, vy = vx * scale, vy * scale

        # touching predators after the update
        tx = nx[P:][None, :] - nx[:P, None]  # [P, N]
        ty = ny[P:][None, :] - ny[:P, None]
        touching = jnp.sqrt(tx * tx + ty * ty) < self.dist_min[:P, P:M]  # [P, N]
        n_touch = jnp.sum(touching, axis=0, dtype=jnp.int32)  # [N]
        capture = n_touch >= self.catchers_needed  # [N]
        captured = state.captured | capture

        if self.reward_mode == "capture":
            team = jnp.sum(jnp.where(capture, jnp.asarray(self.prey_reward_np), 0.0))
        else:
            team = _TAG_REWARD * jnp.sum(n_touch).astype(jnp.float32)
        rewards = {a: team for a in self.predators}
        if self.prey_policy == "external":
            prey_rew = -_TAG_REWARD * n_touch.astype(jnp.float32) - _bound(nx[P:]) - _bound(ny[P:])
            rewards.update({a: prey_rew[j] for j, a in enumerate(self.prey)})

        if respawn:
            # captured prey reappear uniformly in [-1, 1]^2, at rest
            fresh = jax.random.uniform(k_respawn, (2, N), jnp.float32, -1.0, 1.0)
            moved = jnp.concatenate([jnp.zeros((P,), bool), capture])
            nx = jnp.where(moved, jnp.concatenate([nx[:P], fresh[0]]), nx)
            ny = jnp.where(moved, jnp.concatenate([ny[:P], fresh[1]]), ny)
            vx, vy = jnp.where(moved, 0.0, vx), jnp.where(moved, 0.0, vy)
        new_pos = jnp.concatenate([jnp.stack([nx, ny], axis=-1), pos[M:]])
        vel = jnp.stack([vx, vy], axis=-1)

        step = state.step + 1
        done = step >= self.time_limit
        if self.end_on_capture:
            done = done | jnp.any(capture)
        new_state = state.replace(step=step, pos=new_pos, vel=vel, captured=captured)

        dones = {a: done for a in self.agents}
        dones["__all__"] = done
        large = self.prey_large_np
        infos = {
            "success": done & jnp.any(captured),
            "captured_small": jnp.sum(capture & ~large, dtype=jnp.int32),
            "captured_large": jnp.sum(capture & large, dtype=jnp.int32),
        }
        return self.get_obs(new_state), new_state, rewards, dones, infos

    @partial(jax.jit, static_argnums=(0,))
    def get_obs(self, state: PredatorPreyState):
        P, M, O = self.num_predators, self.num_movable, self.num_obstacles
        A = self.num_controlled
        pos, vel = state.pos, state.vel
        own_pos = pos[:A]
        rel_obstacles = (pos[None, M:, :] - own_pos[:, None, :]).reshape(A, 2 * O)
        rel_movable = pos[None, :M, :] - pos[:M, None, :]  # [M, M, 2]
        rel_others = _without_diagonal(rel_movable)[:A].reshape(A, -1)
        prey_vel = vel[P:]
        common = [vel[:A], own_pos, rel_obstacles, rel_others]
        obs_pred = jnp.concatenate(
            [x[:P] for x in common] + [jnp.broadcast_to(prey_vel.reshape(1, -1), (P, prey_vel.size))], axis=-1
        )
        obs = {a: obs_pred[i] for i, a in enumerate(self.predators)}
        if self.prey_policy == "external":
            N = self.num_prey
            other_prey_vel = _without_diagonal(jnp.broadcast_to(prey_vel[None], (N, N, 2))).reshape(N, -1)
            obs_prey = jnp.concatenate([x[P:] for x in common] + [other_prey_vel], axis=-1)
            obs.update({a: obs_prey[j] for j, a in enumerate(self.prey)})
        return obs

    def summarise_trajectory(self, states, actions=None) -> str:
        """Captures (which prey, by which predators, when) and which prey each predator chased."""
        pos = np.asarray(states.pos)  # [T+1, E, 2]
        P, N = self.num_predators, self.num_prey
        names = [("large" if large else "small") + f" prey {j}" for j, large in enumerate(self.prey_large_np)]
        lines = [f"Episode of {len(pos) - 1} steps."]
        pred, prey = pos[:, :P], pos[:, P:P + N]
        dist = np.linalg.norm(pred[:, :, None] - prey[:, None], axis=-1)  # [T+1, P, N]
        touching = dist < self.size[:P, None] + self.size[None, P:P + N]
        for i, predator in enumerate(self.predators):
            nearest = np.bincount(dist[1:, i].argmin(-1), minlength=N)
            j = int(nearest.argmax())
            lines.append(f"{predator} was nearest to the {names[j]} on {nearest[j]} of {len(pos) - 1} steps"
                         f" and ended {dist[-1, i, j]:.2f} from it.")
        caught = False
        for t in range(1, len(pos)):
            for j in range(N):
                who = [self.predators[i] for i in range(P) if touching[t, i, j]]
                if len(who) >= self.catchers_needed[j]:
                    x, y = prey[t, j]
                    half = "top" if y > 0 else "bottom"
                    lines.append(f"step {t}: {' and '.join(who)} captured the {names[j]} at ({x:.2f}, {y:.2f}),"
                                 f" in the {half} half.")
                    caught = True
        if not caught:
            lines.append("No prey was captured.")
        return "\n".join(lines)

    def get_global_state(self, state: PredatorPreyState) -> jax.Array:
        return jnp.concatenate(
            [
                state.pos.reshape(-1),
                state.vel.reshape(-1),
                state.captured.astype(jnp.float32),
                (state.step.astype(jnp.float32) / self.time_limit).reshape(1),
            ]
        ).astype(jnp.float32)

    def global_state_space(self) -> Box:
        return Box(-jnp.inf, jnp.inf, (2 * self.num_entities + 2 * self.num_movable + self.num_prey + 1,))
