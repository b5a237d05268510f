"""Cooperative Unknown Target (CUT) game, as defined in section 4 of the CUT paper (the
MADDPG language-expressiveness study, seed 002; Table 1 gives T_episode = 25).

``n_robots`` robots move in a 2-D world towards ``n_targets`` fixed target points. The target
of each robot is fixed at reset; no robot knows its own target, and each robot knows the
target of exactly one *other* robot. Robots talk by broadcasting one symbol per step from a
vocabulary ``W`` (``|W| = vocab_size``) or the empty symbol. Each robot is two agents of the
Markov game: a movement-agent ``move_i`` and a communication-agent ``comm_i``
(``agent_classes`` -> ``{"move": [...], "comm": [...]}``). Agents are ordered
``move_0 .. move_{n_r-1}, comm_0 .. comm_{n_r-1}``.

Notation: ``n_r = n_robots``, ``n_t = n_targets``, ``W = vocab_size``, ``T = episode_length``,
``d = delta``. Indices are 0-based (the paper's are 1-based). Coordinates are
``(axis 0, axis 1)``; the paper's ``up`` is ``(-d, 0)`` and ``right`` is ``(0, +d)``, so axis 0
is the *vertical* axis growing downwards and axis 1 the horizontal axis growing rightwards
(row/column, image convention). Distances are Manhattan (L1): ``d1(a, b) = |a0-b0| + |a1-b1|``.

State fields
------------
robot_pos : float32 [n_robots, 2]
    Position of each robot, ``(axis 0 = vertical, down positive; axis 1 = horizontal, right
    positive)``, world units (targets and initial robots lie in the unit square [0, 1]^2).
    Not clipped: robots may leave the unit square (the paper has ``x_r in R^2``).
robot_vel : float32 [n_robots, 2]
    Velocity of each robot, world units per step, same axes; 0 at reset. Always an integer
    multiple of ``delta`` per axis (no damping, no clipping).
target_pos : float32 [n_targets, 2]
    Position of each target, same axes, uniform in [0, 1)^2 at reset; never changes.
robot_target : int32 [n_robots]
    ``robot_target[i]`` in ``0 .. n_targets-1`` is the index of robot i's own (true) target,
    uniform and independent per robot (several robots may share a target); never changes.
    Robot i does NOT observe it.
known_robot : int32 [n_robots]
    The paper's tau_r: robot i knows the target of robot ``known_robot[i]``. A derangement of
    ``0 .. n_robots-1`` (``known_robot[i] != i`` and every robot appears exactly once, i.e.
    each robot's target is known by exactly one other robot); uniform over derangements;
    never changes.
known_target : int32 [n_robots]
    The paper's tau_t: ``known_target[i] = robot_target[known_robot[i]]``, the target index
    that robot i knows (for robot ``known_robot[i]``); never changes.
last_symbol : int32 [n_robots]
    Symbol broadcast by each robot's communication-agent at the previous step, in
    ``0 .. vocab_size``; 0 is the empty symbol (no symbol sent), ``1 .. vocab_size`` the
    symbols of W. All 0 at reset.
step : int32 scalar
    Steps taken in the current episode, 0 at reset; the episode ends when it reaches
    ``episode_length``.

Observations
------------
``move_i`` (Eq. 2), float32 vector of length ``2 n_t + n_r (W + 1)``:

* ``[2k, 2k+1]`` for ``k = 0 .. n_t-1``: ``target_pos[k] - robot_pos[i]`` (axis 0, axis 1);
* then ``n_r`` one-hot blocks of size ``W + 1``: block ``j`` is ``one_hot(last_symbol[j])``,
  for every robot ``j = 0 .. n_r-1`` in robot order (the agent's own robot included);
* only with ``observe_velocity=True`` (not in the paper): ``robot_vel[i]`` (2 floats) last.

A symbol emitted by ``comm_j`` at step t is therefore seen by every movement-agent in the
observation returned by that step (used for its action at step t+1). The offsets are bounded
by ``1 + d T (T-1) / 2`` in absolute value (the furthest a robot can get from the unit square
in T steps); the observation space is a Box with that bound (plus 1e-3 slack) and [0, 1] for
the one-hot part.

``comm_i`` (Eq. 3), float32 vector of length ``n_r + n_t``:
``concat(one_hot(known_robot[i], n_r), one_hot(known_target[i], n_t))``; constant during an
episode. Box in [0, 1].

Actions
-------
``move_i``: ``Discrete(5)``, 0 = up, 1 = right, 2 = down, 3 = left, 4 = none, changing the
velocity by ``(-d, 0), (0, +d), (+d, 0), (0, -d), (0, 0)`` respectively (the paper's list).
``comm_i``: ``Discrete(vocab_size + 1)``, 0 = empty symbol, ``1 .. vocab_size`` = symbols
(with ``vocab_size = 0`` the only action is 0). Integer actions; out-of-range values are
clipped to the valid range.

Transition (deterministic): ``robot_pos <- robot_pos + robot_vel`` (with the *old*
velocity), then ``robot_vel <- robot_vel + dv(move action)``, ``last_symbol <- comm
action``, ``step <- step + 1``. Targets and associations never change.

Rewards
-------
Computed on the state after the transition (new positions), per step, float32:

* ``move_i`` (Eq. 4-5): ``-d1(robot_pos[i], target_pos[robot_target[i]])``, minus the
  Manhattan distance of robot i from its own target. Eq. 4 writes it as
  ``sum_j -d1(x_r_i, x_t[known_target[j]]) * [known_robot[j] == i]``; since exactly one
  robot j knows robot i's target and then ``known_target[j] = robot_target[i]``, the sum has
  exactly one term and equals the expression above.
* ``comm_i`` (Eq. 6): ``-d1(robot_pos[known_robot[i]], target_pos[known_target[i]])``, minus
  the Manhattan distance of the robot whose target robot i knows from that target.

Episode end
-----------
Exactly ``episode_length`` (default 25, the paper's T_episode) steps: ``dones`` are all True
on the step where ``step`` reaches ``episode_length``, False before. There is no other
termination. ``infos``:

* ``success`` (bool): on the final step, every robot is within ``success_radius`` (Manhattan)
  of its own target; False on other steps.
* ``mean_distance`` (float32): mean over robots of the Manhattan distance from the own target
  after the transition (every step).

Differences from the CUT paper
------------------------------
The paper leaves these open; the choices here:

* ``delta`` (robot acceleration) = 0.02 per step (world = unit square). Velocities are
  undamped multiples of ``d`` per axis, so a robot covers a per-axis offset D and stops in
  about ``2 sqrt(D / d)`` steps, one axis per step: the mean per-axis offset 1/3 takes ~8
  steps per axis, ~16 for both, which fits in 25 steps with slack while still requiring
  braking. In a quick numpy simulation (20,000 episodes, not a benchmark) a greedy oracle
  controller (knows its target, one-step look-ahead on the stopping point) ended within 0.1
  of its target in ~88% of episodes with d = 0.02 (66% with d = 0.01). It is
  also of the order of MPE's per-step speed increment (``accel 5 * dt 0.1 * dt 0.1`` = 0.05
  in a 2-wide world = 0.025 in a unit world), the framework of the game the paper builds on.
* No velocity damping or clipping and no position clipping by default: the paper's update
  ``x <- x + v, v <- v + dv`` is followed literally (position first, with the old velocity).
  Because Eq. (2) gives movement agents no velocity, a memoryless policy then cannot brake
  reliably (MADDPG learns little in this setting, see ``tests/test_maddpg.py``). Two options,
  off by default, restore what the paper's MPE-based reference world [14] has:
  ``damping`` (``v <- (1 - damping) v + dv``; MPE uses 0.25) and ``observe_velocity``
  (the robot's own velocity appended to the movement observation, 2 more floats).
* Targets and initial robot positions uniform in ``[0, 1)^2``; robot targets uniform and
  independent (may coincide); ``known_robot`` uniform over derangements (the paper says
  "at least one" robot knows each association in words but formalises it as exactly one,
  ``exists! j != i: tau_r_j = i``, which with ``tau_r_i != i`` is a derangement).
  Sampling: for ``n_robots <= 7`` an index into the static table of all derangements
  (exactly uniform, constant cost); above, the first derangement among
  ``DERANGEMENT_PROPOSALS`` = 64 random permutations (exactly uniform given success; failure
  probability < (1 - 1/e)^64 ~ 2e-13) with a uniformly random ``n_robots``-cycle as fallback
  (always a derangement).
* ``success`` and ``success_radius`` (default 0.1 Manhattan, = 5 d) are not in the paper
  (it reports rewards only); ``mean_distance`` likewise.
* Observation offsets are floats, symbols one-hot, as in the paper's section 4.2 network
  inputs (the observation *is* the network input).

Hand-made communication policies (section 4.3) are provided as pure jittable functions,
:func:`nocomm_symbol` (always the empty symbol) and :func:`opt_symbol`
(``1 + known_robot * n_targets + known_target``, one symbol per association, needs
``vocab_size >= n_robots * n_targets``), and as :meth:`CooperativeUnknownTarget.handmade_comm_actions`.
"""

from __future__ import annotations

import itertools
import math
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from jaxmarl_sem.environment import MultiAgentEnv, State
from jaxmarl_sem.spaces import Box, Discrete

# Velocity change per movement action, in units of delta: up, right, down, left, none.
MOVE_DV = np.array([[-1.0, 0.0], [0.0, 1.0], [1.0, 0.0], [0.0, -1.0], [0.0, 0.0]], dtype=np.float32)
MOVE_UP, MOVE_RIGHT, MOVE_DOWN, MOVE_LEFT, MOVE_NONE = range(5)
EMPTY_SYMBOL = 0

# Largest n for which all derangements are tabulated (D(7) = 1854 rows).
DERANGEMENT_TABLE_MAX_N = 7
# Random permutations tried per reset by the rejection sampler (n > DERANGEMENT_TABLE_MAX_N).
DERANGEMENT_PROPOSALS = 64
# Slack added to the analytic observation / global-state bounds (float32 rounding).
_BOUND_SLACK = 1e-3


@struct.dataclass
class CUTState(State):
    robot_pos: jax.Array  # float32 [n_r, 2]
    robot_vel: jax.Array  # float32 [n_r, 2]
    target_pos: jax.Array  # float32 [n_t, 2]
    robot_target: jax.Array  # int32 [n_r]
    known_robot: jax.Array  # int32 [n_r], a derangement
    known_target: jax.Array  # int32 [n_r] = robot_target[known_robot]
    last_symbol: jax.Array  # int32 [n_r], 0 = empty


# --- derangements ---------------------------------------------------------------------


def derangement_table(n: int) -> np.ndarray:
    """All derangements of ``0 .. n-1`` (int32 ``[D(n), n]``, lexicographic order)."""
    rows = [p for p in itertools.permutations(range(n)) if all(p[i] != i for i in range(n))]
    return np.asarray(rows, dtype=np.int32).reshape(len(rows), n)


def random_cycle(key: jax.Array, n: int) -> jax.Array:
    """A uniformly random n-cycle (``c[p[k]] = p[k+1 mod n]``); a derangement for n >= 2."""
    p = jax.random.permutation(key, n).astype(jnp.int32)
    return jnp.zeros((n,), jnp.int32).at[p].set(jnp.roll(p, -1))


def sample_derangement_rejection(key: jax.Array, n: int, num_proposals: int = DERANGEMENT_PROPOSALS) -> jax.Array:
    """First derangement among ``num_proposals`` random permutations; random n-cycle if none.

    Fixed cost (``num_proposals`` permutations of n), vmap-friendly. Conditional on a proposal
    being accepted the result is exactly uniform over derangements.
    """
    k_perm, k_fallback = jax.random.split(key)
    perms = jax.vmap(lambda k: jax.random.permutation(k, n))(jax.random.split(k_perm, num_proposals))
    perms = perms.astype(jnp.int32)
    ok = jnp.all(perms != jnp.arange(n, dtype=jnp.int32), axis=1)
    first = jnp.argmax(ok)
    return jnp.where(jnp.any(ok), perms[first], random_cycle(k_fallback, n))


def sample_derangement(key: jax.Array, n: int) -> jax.Array:
    """Uniform random derangement of ``0 .. n-1`` (n >= 2), int32 ``[n]``, constant cost."""
    if n < 2:
        raise ValueError(f"a derangement needs n >= 2, got n={n!r}")
    if n <= DERANGEMENT_TABLE_MAX_N:
        table = jnp.asarray(derangement_table(n))
        return table[jax.random.randint(key, (), 0, table.shape[0])]
    return sample_derangement_rejection(key, n)


# --- hand-made communication policies (section 4.3) ----------------------------------


def nocomm_symbol(known_robot: jax.Array, known_target: jax.Array, n_targets: int | None = None) -> jax.Array:
    """NoComm policy, Eq. 7: always the empty symbol 0 (works with any vocabulary, also |W| = 0).

    Broadcasts over any shape of ``known_robot`` / ``known_target``; int32.
    """
    return jnp.zeros(jnp.broadcast_shapes(jnp.shape(known_robot), jnp.shape(known_target)), jnp.int32)


def opt_symbol(
    known_robot: jax.Array,
    known_target: jax.Array,
    n_targets: int,
    *,
    n_robots: int | None = None,
    vocab_size: int | None = None,
) -> jax.Array:
    """Opt policy, Eq. 8: one symbol per robot-target association.

    ``1 + known_robot * n_targets + known_target`` (0-based indices; symbol 0 stays the empty
    symbol), an injective map of ``(known_robot, known_target)`` onto ``1 .. n_robots *
    n_targets``. The vocabulary must hold ``n_robots * n_targets`` symbols: pass ``n_robots``
    and ``vocab_size`` (static ints) to have that checked. Broadcasts; int32; jittable
    (``n_targets`` static).
    """
    n_targets = int(n_targets)
    if n_targets < 1:
        raise ValueError(f"opt_symbol: n_targets={n_targets!r} is invalid; it must be an integer >= 1")
    if vocab_size is not None and n_robots is not None and int(vocab_size) < int(n_robots) * n_targets:
        raise ValueError(
            f"opt_symbol needs vocab_size >= n_robots * n_targets = {int(n_robots) * n_targets} "
            f"(one symbol per robot-target association), got vocab_size={vocab_size!r}"
        )
    known_robot = jnp.asarray(known_robot, jnp.int32)
    known_target = jnp.asarray(known_target, jnp.int32)
    return 1 + known_robot * n_targets + known_target


HANDMADE_POLICIES = {"nocomm": nocomm_symbol, "opt": opt_symbol}


# --- the environment -----------------------------------------------------------------


def _check_int(name: str, value, minimum: int, why: str = "") -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or int(value) < minimum:
        raise ValueError(f"{name}={value!r} is invalid: it must be an integer >= {minimum}{why}")
    return int(value)


def _check_float(name: str, value, *, positive: bool) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        v = float("nan")
    if isinstance(value, bool) or not math.isfinite(v) or (v <= 0 if positive else v < 0):
        valid = "a finite number > 0" if positive else "a finite number >= 0"
        raise ValueError(f"{name}={value!r} is invalid: it must be {valid}")
    return v


class CooperativeUnknownTarget(MultiAgentEnv):
    """The CUT game (see the module docstring for state, observations, actions and rewards)."""

    obs_from_state = True

    def __init__(
        self,
        n_robots: int = 2,
        n_targets: int = 2,
        vocab_size: int = 4,
        delta: float = 0.02,
        episode_length: int = 25,
        success_radius: float = 0.1,
        damping: float = 0.0,
        observe_velocity: bool = False,
    ):
        self.n_robots = _check_int(
            "n_robots", n_robots, 2, " (each robot's target must be known by another robot)"
        )
        self.n_targets = _check_int("n_targets", n_targets, 1)
        self.vocab_size = _check_int("vocab_size", vocab_size, 0, " (0 = only the empty symbol)")
        self.delta = _check_float("delta", delta, positive=True)
        self.episode_length = _check_int("episode_length", episode_length, 1)
        self.success_radius = _check_float("success_radius", success_radius, positive=False)
        self.damping = _check_float("damping", damping, positive=False)
        if self.damping >= 1.0:
            raise ValueError(f"damping={damping!r} must lie in [0, 1)")
        self.observe_velocity = bool(observe_velocity)

        n_r, n_t, n_sym = self.n_robots, self.n_targets, self.vocab_size + 1
        super().__init__(2 * n_r)
        self.move_agents = [f"move_{i}" for i in range(n_r)]
        self.comm_agents = [f"comm_{i}" for i in range(n_r)]
        self.agents = self.move_agents + self.comm_agents
        self.num_symbols = n_sym

        # Bounds: |v| <= T d per axis, and the robot moves at most d T (T-1) / 2 per axis.
        T, d = self.episode_length, self.delta
        self.max_speed = T * d + _BOUND_SLACK
        self.max_travel = d * T * (T - 1) / 2 + _BOUND_SLACK
        offset_bound = 1.0 + self.max_travel

        n_vel = 2 if self.observe_velocity else 0
        self.move_obs_size = 2 * n_t + n_r * n_sym + n_vel
        self.comm_obs_size = n_r + n_t
        vel_bound = np.full(n_vel, self.max_speed)
        move_high = np.concatenate([np.full(2 * n_t, offset_bound), np.ones(n_r * n_sym), vel_bound]).astype(np.float32)
        move_low = np.concatenate([np.full(2 * n_t, -offset_bound), np.zeros(n_r * n_sym), -vel_bound]).astype(np.float32)
        move_obs = Box(move_low, move_high, (self.move_obs_size,))
        comm_obs = Box(0.0, 1.0, (self.comm_obs_size,))
        self.observation_spaces = {a: move_obs for a in self.move_agents} | {a: comm_obs for a in self.comm_agents}
        self.action_spaces = {a: Discrete(5) for a in self.move_agents} | {
            a: Discrete(n_sym) for a in self.comm_agents
        }
        self._move_dv = jnp.asarray(MOVE_DV * np.float32(d))

    # --- API ----------------------------------------------------------------------------

    @property
    def agent_classes(self) -> dict[str, list[str]]:
        return {"move": list(self.move_agents), "comm": list(self.comm_agents)}

    @partial(jax.jit, static_argnums=(0,))
    def reset(self, key: jax.Array):
        n_r, n_t = self.n_robots, self.n_targets
        k_rob, k_tgt, k_assoc, k_known = jax.random.split(key, 4)
        robot_target = jax.random.randint(k_assoc, (n_r,), 0, n_t, dtype=jnp.int32)
        known_robot = sample_derangement(k_known, n_r)
        state = CUTState(
            step=jnp.int32(0),
            robot_pos=jax.random.uniform(k_rob, (n_r, 2), jnp.float32),
            robot_vel=jnp.zeros((n_r, 2), jnp.float32),
            target_pos=jax.random.uniform(k_tgt, (n_t, 2), jnp.float32),
            robot_target=robot_target,
            known_robot=known_robot,
            known_target=robot_target[known_robot],
            last_symbol=jnp.zeros((n_r,), jnp.int32),
        )
        return self.get_obs(state), state

    @partial(jax.jit, static_argnums=(0,))
    def step_env(self, key: jax.Array, state: CUTState, actions: dict[str, jax.Array]):
        move = jnp.stack([jnp.asarray(actions[a]) for a in self.move_agents]).astype(jnp.int32)
        comm = jnp.stack([jnp.asarray(actions[a]) for a in self.comm_agents]).astype(jnp.int32)
        move = jnp.clip(move, 0, 4)
        comm = jnp.clip(comm, 0, self.vocab_size)

        state = state.replace(
            robot_pos=state.robot_pos + state.robot_vel,
            robot_vel=(1.0 - self.damping) * state.robot_vel + self._move_dv[move],
            last_symbol=comm,
            step=state.step + 1,
        )

        own_dist = self.own_target_distance(state)  # [n_r]
        r_move = -own_dist
        r_comm = -self.known_association_distance(state)
        rewards = {a: r_move[i] for i, a in enumerate(self.move_agents)}
        rewards |= {a: r_comm[i] for i, a in enumerate(self.comm_agents)}

        done = state.step >= self.episode_length
        dones = {a: done for a in self.agents} | {"__all__": done}
        infos = {
            "success": jnp.logical_and(done, jnp.all(own_dist <= self.success_radius)),
            "mean_distance": jnp.mean(own_dist),
        }
        return self.get_obs(state), state, rewards, dones, infos

    @partial(jax.jit, static_argnums=(0,))
    def get_obs(self, state: CUTState) -> dict[str, jax.Array]:
        n_r, n_t = self.n_robots, self.n_targets
        offsets = state.target_pos[None, :, :] - state.robot_pos[:, None, :]  # [n_r, n_t, 2]
        symbols = jax.nn.one_hot(state.last_symbol, self.num_symbols, dtype=jnp.float32).reshape(-1)
        parts = [offsets.reshape(n_r, 2 * n_t), jnp.broadcast_to(symbols, (n_r, symbols.shape[0]))]
        if self.observe_velocity:
            parts.append(state.robot_vel)
        move_obs = jnp.concatenate(parts, axis=1)
        comm_obs = jnp.concatenate(
            [
                jax.nn.one_hot(state.known_robot, n_r, dtype=jnp.float32),
                jax.nn.one_hot(state.known_target, n_t, dtype=jnp.float32),
            ],
            axis=1,
        )
        obs = {a: move_obs[i] for i, a in enumerate(self.move_agents)}
        obs |= {a: comm_obs[i] for i, a in enumerate(self.comm_agents)}
        return obs

    # --- rewards' building blocks ---------------------------------------------------------

    def own_target_distance(self, state: CUTState) -> jax.Array:
        """``[n_r]`` Manhattan distance of each robot from its own target (``-`` Eq. 4)."""
        return jnp.abs(state.robot_pos - state.target_pos[state.robot_target]).sum(-1)

    def known_association_distance(self, state: CUTState) -> jax.Array:
        """``[n_r]`` distance of robot ``known_robot[i]`` from target ``known_target[i]`` (``-`` Eq. 6)."""
        return jnp.abs(state.robot_pos[state.known_robot] - state.target_pos[state.known_target]).sum(-1)

    # --- centralised critic ---------------------------------------------------------------

    def summarise_trajectory(self, states, actions=None) -> str:
        """Final distance of each robot to its target, and the symbols each robot broadcast."""
        pos, tgt = np.asarray(states.robot_pos), np.asarray(states.target_pos[0])
        own = np.asarray(states.robot_target[0])
        lines = [f"Episode of {len(pos) - 1} steps, {self.n_robots} robots, {self.n_targets} targets, "
                 f"vocabulary of {self.vocab_size} symbols."]
        symbols = np.asarray(states.last_symbol)[1:]
        for i in range(self.n_robots):
            start, end = np.abs(pos[0, i] - tgt[own[i]]).sum(), np.abs(pos[-1, i] - tgt[own[i]]).sum()
            said = np.bincount(symbols[:, i], minlength=self.vocab_size + 1)
            top = ", ".join(f"symbol {k} x{said[k]}" for k in np.argsort(-said)[:3] if said[k] and k)
            lines.append(f"robot {i} (target {int(own[i])}): distance {start:.2f} -> {end:.2f}; said "
                         + (top or "nothing"))
        return "\n".join(lines)

    def get_global_state(self, state: CUTState) -> jax.Array:
        """1-D float32: ``robot_pos`` (2 n_r), ``robot_vel`` (2 n_r), ``target_pos`` (2 n_t),
        one-hot ``robot_target`` (n_r n_t), one-hot ``known_robot`` (n_r n_r), one-hot
        ``known_target`` (n_r n_t), one-hot ``last_symbol`` (n_r (W+1)), ``step / T`` (1);
        each block flattened row-major (robot-major)."""
        n_r, n_t = self.n_robots, self.n_targets
        parts = [
            state.robot_pos.reshape(-1),
            state.robot_vel.reshape(-1),
            state.target_pos.reshape(-1),
            jax.nn.one_hot(state.robot_target, n_t, dtype=jnp.float32).reshape(-1),
            jax.nn.one_hot(state.known_robot, n_r, dtype=jnp.float32).reshape(-1),
            jax.nn.one_hot(state.known_target, n_t, dtype=jnp.float32).reshape(-1),
            jax.nn.one_hot(state.last_symbol, self.num_symbols, dtype=jnp.float32).reshape(-1),
            (state.step.astype(jnp.float32) / self.episode_length).reshape(1),
        ]
        return jnp.concatenate([p.astype(jnp.float32) for p in parts])

    def global_state_space(self) -> Box:
        n_r, n_t = self.n_robots, self.n_targets
        n_onehot = n_r * n_t + n_r * n_r + n_r * n_t + n_r * self.num_symbols + 1
        low = np.concatenate(
            [
                np.full(2 * n_r, -self.max_travel),
                np.full(2 * n_r, -self.max_speed),
                np.zeros(2 * n_t),
                np.zeros(n_onehot),
            ]
        )
        high = np.concatenate(
            [
                np.full(2 * n_r, 1.0 + self.max_travel),
                np.full(2 * n_r, self.max_speed),
                np.ones(2 * n_t),
                np.ones(n_onehot),
            ]
        )
        return Box(low.astype(np.float32), high.astype(np.float32), (low.shape[0],))

    # --- hand-made communication policies ----------------------------------------------

    def handmade_comm_actions(self, state: CUTState, policy: str) -> dict[str, jax.Array]:
        """Actions of every ``comm_i`` under a section-4.3 policy, ``"nocomm"`` or ``"opt"``.

        ``"opt"`` raises ``ValueError`` unless ``vocab_size >= n_robots * n_targets``. Jittable
        (``policy`` static); works on batched states (leading axes) too.
        """
        if policy not in HANDMADE_POLICIES:
            raise ValueError(f"policy={policy!r} is invalid: valid policies are {sorted(HANDMADE_POLICIES)}")
        if policy == "opt":
            symbols = opt_symbol(
                state.known_robot,
                state.known_target,
                self.n_targets,
                n_robots=self.n_robots,
                vocab_size=self.vocab_size,
            )
        else:
            symbols = nocomm_symbol(state.known_robot, state.known_target, self.n_targets)
        return {a: symbols[..., i] for i, a in enumerate(self.comm_agents)}
