"""Level-Based Foraging (LBF), vectorised.

Agents with levels walk on a square grid and collect foods with levels: a food
is collected when the agents standing next to it (up/down/left/right) and
choosing LOAD have levels summing to at least the food's level. The general
rules are those of the original ``lbforaging`` package (v2.0.0);
``make("lbf")`` with no arguments gives the SemDiv configuration: 6x6 grid,
four level-2 foods at (0,0), (0,5), (5,0), (5,5), two level-1 agents spawned at
distinct random cells among (2,2), (2,3), (3,2), (3,3), a shared reward of 1
when a food is collected, and the episode ends when one food is collected or
after 9 steps. Neither agent can collect a food alone, so they must agree on
which corner to go to.

Coordinates are ``(row, col)``, row 0 at the top; UP decreases the row.

State fields
------------
agent_pos : int32 [num_agents, 2]
    (row, col) cell of each agent; 0 <= row, col < grid_size. Agents never share a cell.
agent_level : int32 [num_agents]
    Level of each agent (fixed during an episode).
food_pos : int32 [num_food, 2]
    (row, col) cell of each food; still reported after the food is eaten.
food_level : int32 [num_food]
    Level of each food: the summed level of the loading agents must be >= this.
    0 for a food slot that could not be placed at reset (such a slot starts eaten).
food_eaten : bool [num_food]
    True once the food has been collected (it is then gone from the grid).
step : int32 []
    Steps taken in the current episode (0 after reset, 1 after the first step).

Observations
------------
Per agent a float32 vector of length ``3 * num_food + 3 * num_agents``, as
``lbforaging``'s vector observation (``observe_agent_levels=True``): first one
``(row, col, level)`` triple per food the agent can see (uneaten and within
``sight`` cells in both axes), in row-major order of position, then one triple
per visible agent, the observing agent first and the others in index order.
Unused slots are ``(-1, -1, 0)``. Coordinates are relative to the top-left
corner of the agent's view window: ``pos - own_pos + min(sight, own_pos)``,
which is the absolute position when ``sight >= grid_size`` (the default).

Actions
-------
``Discrete(6)``: 0 NOOP, 1 UP (row - 1), 2 DOWN (row + 1), 3 LEFT (col - 1),
4 RIGHT (col + 1), 5 LOAD. A move off the grid or onto an uneaten food, or LOAD
with no uneaten food adjacent, is illegal and executed as NOOP
(``get_avail_actions`` gives the legal ones). Agents that target the same cell
all stay; an agent whose target cell is occupied by an agent that stays also
stays (two agents may swap cells).

Rewards
-------
With ``collect_reward`` set (SemDiv, default 1.0): every agent receives
``collect_reward`` times the number of foods collected on this step (a shared
team reward). With ``collect_reward=None`` (lbforaging scoring): each loading
agent of a collected food receives ``agent_level * food_level``, divided by
``(sum of its group's levels) * (sum of all food levels)`` when
``normalize_reward``; agents in a failed loading group receive ``-penalty``.

Episode end
-----------
``dones`` are all true when one food has been collected
(``end_on_first_food=True``, SemDiv) or all foods have been collected
(``False``, lbforaging), or when ``step`` reaches ``time_limit``.
``infos["success"]`` is true on the last step when the episode ended by that
food condition rather than by the time limit.

Differences from lbforaging
---------------------------
* lbforaging moves every agent that is the only one to claim its target cell,
  even when that cell is occupied by an agent whose own move failed, which can
  put two agents on one cell. Here such a move fails too (resolved to a fixed
  point), so agents never overlap.
* lbforaging's ``adjacent_food_location`` ignores a food in row 0 or column 0
  (it tests ``row > 1`` / ``col > 1``) and then crashes on LOAD; with corner
  foods (SemDiv) this matters. Here all four neighbours count.
* A loading agent next to several foods loads the first of up, down, left,
  right, deterministically (lbforaging's choice depends on set iteration order).
  lbforaging's own spawn rule never puts two foods next to one cell.
* lbforaging shows another agent when it lies inside the viewer's window
  *coordinates* ``[0, 2 * sight]``, which near the top or left border reaches
  farther than ``sight`` cells (foods use the true window). Here every entity is
  visible exactly when it is within ``sight`` cells in both axes.
* Random spawning follows lbforaging's rules (agents anywhere, foods off the
  border with no food in the surrounding 3x3 block or within 2 cells in a
  straight line) but not its random-number sequence.
The differential test (``tests/test_lbf.py``) checks that observations,
rewards and dones match ``lbforaging`` step by step from identical states.
"""

from __future__ import annotations

from functools import partial
from typing import Sequence

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from jaxmarl_sem.environment import MultiAgentEnv, State
from jaxmarl_sem.spaces import Box, Discrete

NOOP, UP, DOWN, LEFT, RIGHT, LOAD = range(6)
ACTION_NAMES = ("NOOP", "UP", "DOWN", "LEFT", "RIGHT", "LOAD")
# Row/col change of each action; NOOP and LOAD stay.
MOVES = jnp.array([[0, 0], [-1, 0], [1, 0], [0, -1], [0, 1], [0, 0]], dtype=jnp.int32)
# Neighbour offsets in lbforaging's search order: up, down, left, right.
NEIGHBOURS = MOVES[1:5]

SEMDIV_FOOD_POSITIONS = ((0, 0), (0, 5), (5, 0), (5, 5))
SEMDIV_SPAWN_CELLS = ((2, 2), (2, 3), (3, 2), (3, 3))


@struct.dataclass
class LBFState(State):
    agent_pos: jax.Array
    agent_level: jax.Array
    food_pos: jax.Array
    food_level: jax.Array
    food_eaten: jax.Array


def sample_true(u, mask):
    """Index of a uniformly chosen True entry of a 1-D mask, given ``u ~ U[0, 1)``, and whether one exists.

    One uniform per draw, where ``choice(p=...)`` or ``categorical`` draw one per cell.
    """
    count = mask.sum()
    rank = jnp.minimum(jnp.floor(u * count), count - 1)
    index = jnp.argmax(jnp.cumsum(mask) > rank)
    return index, count > 0


def sample_true_2d(u, mask):
    """(row, col) of a uniformly chosen True cell of a 2-D mask, given ``u ~ U[0, 1)``, and whether one exists.

    Picks the row from the row counts, then the column within that row: XLA lowers
    ``cumsum`` to an O(n^2) reduce-window, so two cumsums of length G beat one of G^2.
    """
    row_count = mask.sum(axis=1)
    row_end = jnp.cumsum(row_count)
    count = row_end[-1]
    rank = jnp.minimum(jnp.floor(u * count), count - 1)
    row = jnp.argmax(row_end > rank)
    col = jnp.argmax(jnp.cumsum(mask[row]) > rank - (row_end[row] - row_count[row]))
    return row, col, count > 0


def _check(condition: bool, message: str) -> None:
    if not condition:
        raise ValueError(message)


class LevelBasedForaging(MultiAgentEnv):
    obs_from_state = True
    def __init__(
        self,
        grid_size: int = 6,
        num_agents: int = 2,
        num_food: int = 4,
        sight: int | None = None,
        time_limit: int = 9,
        min_agent_level: int = 1,
        max_agent_level: int = 1,
        min_food_level: int = 2,
        max_food_level: int | None = 2,
        force_coop: bool = False,
        food_positions: Sequence[Sequence[int]] | None = SEMDIV_FOOD_POSITIONS,
        agent_spawn_cells: Sequence[Sequence[int]] | None = SEMDIV_SPAWN_CELLS,
        end_on_first_food: bool = True,
        collect_reward: float | None = 1.0,
        normalize_reward: bool = True,
        penalty: float = 0.0,
    ):
        _check(int(grid_size) >= 2, f"grid_size must be an integer >= 2, got grid_size={grid_size!r}")
        _check(int(num_agents) >= 1, f"num_agents must be >= 1, got num_agents={num_agents!r}")
        _check(int(num_food) >= 1, f"num_food must be >= 1, got num_food={num_food!r}")
        _check(int(time_limit) >= 1, f"time_limit must be >= 1, got time_limit={time_limit!r}")
        _check(
            1 <= min_agent_level <= max_agent_level,
            f"need 1 <= min_agent_level <= max_agent_level, got {min_agent_level!r} and {max_agent_level!r}",
        )
        _check(min_food_level >= 1, f"min_food_level must be >= 1, got min_food_level={min_food_level!r}")
        _check(
            max_food_level is None or min_food_level <= max_food_level,
            f"need min_food_level <= max_food_level, got {min_food_level!r} and {max_food_level!r}",
        )
        _check(sight is None or sight >= 1, f"sight must be >= 1 or None (full view), got sight={sight!r}")
        _check(penalty >= 0, f"penalty must be >= 0, got penalty={penalty!r}")
        super().__init__(int(num_agents))
        self.grid_size = int(grid_size)
        self.num_food = int(num_food)
        self.sight = self.grid_size if sight is None else int(sight)
        self.time_limit = int(time_limit)
        self.min_agent_level, self.max_agent_level = int(min_agent_level), int(max_agent_level)
        self.min_food_level = int(min_food_level)
        self.max_food_level = None if max_food_level is None else int(max_food_level)
        self.force_coop = bool(force_coop)
        self.end_on_first_food = bool(end_on_first_food)
        self.collect_reward = None if collect_reward is None else float(collect_reward)
        self.normalize_reward = bool(normalize_reward)
        self.penalty = float(penalty)
        self.food_positions = self._cells(food_positions, "food_positions")
        self.agent_spawn_cells = self._cells(agent_spawn_cells, "agent_spawn_cells")
        if self.food_positions is not None:
            _check(
                len(self.food_positions) == self.num_food,
                f"food_positions has {len(self.food_positions)} cells but num_food={self.num_food}; "
                "give one cell per food or food_positions=None for random placement",
            )
        if self.food_positions is not None and self.agent_spawn_cells is not None:
            clash = jnp.all(self.agent_spawn_cells[:, None] == self.food_positions[None], -1).any()
            _check(not bool(clash), "agent_spawn_cells must not contain a cell of food_positions")
        spawn_cells = self.grid_size**2 if self.agent_spawn_cells is None else len(self.agent_spawn_cells)
        if self.agent_spawn_cells is None and self.food_positions is not None:
            spawn_cells -= len(self.food_positions)
        _check(
            spawn_cells >= self.num_agents,
            f"num_agents={self.num_agents} agents do not fit in {spawn_cells} spawn cells",
        )

        self.agents = [f"agent_{i}" for i in range(self.num_agents)]
        self.food_level_cap = self.max_food_level or 3 * self.max_agent_level
        obs_high = jnp.array(
            [self.grid_size - 1, self.grid_size - 1, self.food_level_cap] * self.num_food
            + [self.grid_size - 1, self.grid_size - 1, self.max_agent_level] * self.num_agents,
            dtype=jnp.float32,
        )
        obs_low = jnp.array([-1.0, -1.0, 0.0] * (self.num_food + self.num_agents), dtype=jnp.float32)
        self.observation_spaces = {a: Box(obs_low, obs_high) for a in self.agents}
        self.action_spaces = {a: Discrete(6) for a in self.agents}

    def _cells(self, cells, name):
        if cells is None:
            return None
        array = jnp.asarray(cells, dtype=jnp.int32).reshape(-1, 2)
        inside = bool(jnp.all((array >= 0) & (array < self.grid_size)))
        _check(inside, f"{name} must lie inside the {self.grid_size}x{self.grid_size} grid, got {cells!r}")
        return array

    # --- reset -----------------------------------------------------------

    @partial(jax.jit, static_argnums=(0,))
    def reset(self, key):
        # One draw of uniforms for everything: resets run on every step under auto-reset,
        # and on the CPU the cost of random-number generation is per call, not per number.
        n, m = self.num_agents, self.num_food
        u_level, u_pos, u_food, u_food_level = jnp.split(jax.random.uniform(key, (2 * n + 2 * m,)), [n, 2 * n, 2 * n + m])
        span = self.max_agent_level - self.min_agent_level + 1
        agent_level = (self.min_agent_level + jnp.floor(u_level * span)).astype(jnp.int32)
        agent_pos = self._place_agents(u_pos)
        food_pos, food_placed = self._place_food(u_food, agent_pos)
        food_level = self._food_levels(u_food_level, agent_level)
        state = LBFState(
            step=jnp.int32(0),
            agent_pos=agent_pos,
            agent_level=agent_level,
            food_pos=food_pos,
            food_level=jnp.where(food_placed, food_level, 0),
            food_eaten=~food_placed,
        )
        return self.get_obs(state), state

    def _place_agents(self, uniforms):
        if self.agent_spawn_cells is not None:
            cells = self.agent_spawn_cells

            def place(free, u):
                index, _ = sample_true(u, free)
                return free & (jnp.arange(free.shape[0]) != index), cells[index]

            _, agent_pos = jax.lax.scan(place, jnp.ones((len(cells),), bool), uniforms, unroll=True)
            return agent_pos
        g = self.grid_size
        free = jnp.ones((g, g), bool)
        if self.food_positions is not None:
            free = free.at[self.food_positions[:, 0], self.food_positions[:, 1]].set(False)
        rows, cols = jnp.arange(g)[:, None], jnp.arange(g)[None, :]

        def place(free, u):
            r, c, _ = sample_true_2d(u, free)
            return free & ~((rows == r) & (cols == c)), jnp.stack([r, c]).astype(jnp.int32)

        _, agent_pos = jax.lax.scan(place, free, uniforms, unroll=True)
        return agent_pos

    def _place_food(self, uniforms, agent_pos):
        if self.food_positions is not None:
            return self.food_positions, jnp.ones((self.num_food,), bool)
        g = self.grid_size
        rows, cols = jnp.arange(g)[:, None], jnp.arange(g)[None, :]
        interior = (rows >= 1) & (rows <= g - 2) & (cols >= 1) & (cols <= g - 2)
        occupied = jnp.any((rows[..., None] == agent_pos[:, 0]) & (cols[..., None] == agent_pos[:, 1]), axis=-1)

        def place(free, u):
            r, c, ok = sample_true_2d(u, free)
            dr, dc = jnp.abs(rows - r), jnp.abs(cols - c)
            # lbforaging: no other food in the 3x3 block, nor within 2 cells in a straight line.
            blocked = ((dr <= 1) & (dc <= 1)) | ((dr == 0) & (dc <= 2)) | ((dc == 0) & (dr <= 2))
            free = jnp.where(ok, free & ~blocked, free)
            return free, (jnp.stack([r, c]).astype(jnp.int32), ok)

        _, (food_pos, placed) = jax.lax.scan(place, interior & ~occupied, uniforms, unroll=True)
        return food_pos, placed

    def _food_levels(self, uniforms, agent_level):
        if self.max_food_level is None:
            # lbforaging: foods up to the summed level of the three lowest-level agents.
            high = jnp.sort(agent_level)[:3].sum()
        else:
            high = jnp.int32(self.max_food_level)
        if self.force_coop:
            return jnp.full((self.num_food,), high, jnp.int32)
        span = high - self.min_food_level + 1
        return (self.min_food_level + jnp.floor(uniforms * span)).astype(jnp.int32)

    # --- step ------------------------------------------------------------

    def _food_at(self, state, cells):
        """[..., m] mask: uneaten food f lies at each of ``cells`` [..., 2]."""
        same = jnp.all(cells[..., None, :] == state.food_pos, axis=-1)
        return same & ~state.food_eaten

    def _legal(self, state):
        """[n, 6] legal-action mask from the current state."""
        targets = state.agent_pos[:, None, :] + MOVES[None, 1:5, :]  # [n, 4, 2]
        inside = jnp.all((targets >= 0) & (targets < self.grid_size), axis=-1)
        onto_food = jnp.any(self._food_at(state, targets), axis=-1)
        can_move = inside & ~onto_food
        can_load = jnp.any(self._food_at(state, targets), axis=(-1, -2))
        ones = jnp.ones((self.num_agents, 1), bool)
        return jnp.concatenate([ones, can_move, can_load[:, None]], axis=1)

    @partial(jax.jit, static_argnums=(0,))
    def get_avail_actions(self, state):
        legal = self._legal(state)
        return {a: legal[i] for i, a in enumerate(self.agents)}

    def _move(self, agent_pos, actions):
        target = agent_pos + MOVES[actions]
        n = self.num_agents
        others = ~jnp.eye(n, dtype=bool)
        same_target = jnp.all(target[:, None] == target[None, :], axis=-1) & others
        moves = jnp.any(target != agent_pos, axis=-1) & ~jnp.any(same_target, axis=1)

        def settle(_, moves):
            # A move into the cell of an agent that stays fails too.
            final = jnp.where(moves[:, None], target, agent_pos)
            blocked = jnp.all(target[:, None] == final[None, :], axis=-1) & others & ~moves[None, :]
            return moves & ~jnp.any(blocked, axis=1)

        moves = jax.lax.fori_loop(0, n, settle, moves)
        return jnp.where(moves[:, None], target, agent_pos)

    @partial(jax.jit, static_argnums=(0,))
    def step_env(self, key, state, actions):
        act = jnp.stack([jnp.asarray(actions[a], jnp.int32) for a in self.agents])
        legal = self._legal(state)
        act = jnp.where(jnp.take_along_axis(legal, act[:, None], axis=1)[:, 0], act, NOOP)
        agent_pos = self._move(state.agent_pos, act)

        # Each loading agent targets its first adjacent uneaten food (up, down, left, right).
        neighbours = agent_pos[:, None, :] + NEIGHBOURS[None]  # [n, 4, 2]
        adjacent = self._food_at(state, neighbours)  # [n, 4, m]
        first_dir = jnp.argmax(jnp.any(adjacent, axis=-1), axis=1)  # [n]
        target_food = jnp.argmax(adjacent[jnp.arange(self.num_agents), first_dir], axis=-1)
        loading = (act == LOAD) & jnp.any(adjacent, axis=(1, 2))
        group = loading[:, None] & (target_food[:, None] == jnp.arange(self.num_food))  # [n, m]
        group_level = jnp.sum(group * state.agent_level[:, None], axis=0)  # [m]
        collected = jnp.any(group, axis=0) & (group_level >= state.food_level)  # [m]
        failed = jnp.any(group, axis=0) & ~collected

        if self.collect_reward is not None:
            reward = jnp.full((self.num_agents,), self.collect_reward * collected.sum(), jnp.float32)
        else:
            share = state.agent_level[:, None] * state.food_level[None, :]
            if self.normalize_reward:
                share = share / jnp.maximum(group_level[None, :] * state.food_level.sum(), 1)
            reward = jnp.sum(jnp.where(group & collected, share, 0.0), axis=1)
            reward = reward - self.penalty * jnp.any(group & failed, axis=1)
        reward = reward.astype(jnp.float32)

        food_eaten = state.food_eaten | collected
        step = state.step + 1
        if self.end_on_first_food:
            food_done = jnp.any(food_eaten & (state.food_level > 0))
        else:
            food_done = jnp.all(food_eaten)
        done = food_done | (step >= self.time_limit)
        new_state = state.replace(step=step, agent_pos=agent_pos, food_eaten=food_eaten)
        rewards = {a: reward[i] for i, a in enumerate(self.agents)}
        dones = {a: done for a in self.agents}
        dones["__all__"] = done
        infos = {"success": food_done, "food_collected": collected.sum()}
        return self.get_obs(new_state), new_state, rewards, dones, infos

    # --- observations ----------------------------------------------------

    @partial(jax.jit, static_argnums=(0,))
    def get_obs(self, state):
        s, n, m = self.sight, self.num_agents, self.num_food
        me = state.agent_pos  # [n, 2]
        origin = me - jnp.minimum(s, me)  # top-left corner of each agent's view window

        def visible(pos):  # pos [k, 2] -> [n, k]
            return jnp.all(jnp.abs(pos[None, :, :] - me[:, None, :]) <= s, axis=-1)

        food_vis = visible(state.food_pos) & ~state.food_eaten[None, :]
        key = state.food_pos[:, 0] * self.grid_size + state.food_pos[:, 1]
        food_rank = jnp.sum(food_vis[:, None, :] & (key[None, None, :] < key[None, :, None]), axis=-1)
        food_rel = state.food_pos[None] - origin[:, None]  # [n, m, 2]
        food_triples = jnp.concatenate([food_rel, jnp.broadcast_to(state.food_level[None, :, None], (n, m, 1))], -1)
        food_part = self._compact(food_triples, food_vis, food_rank, m)

        agent_vis = visible(state.agent_pos)
        # Self first, then visible others in index order.
        idx = jnp.arange(n)
        order_key = jnp.where(idx[None, :] == idx[:, None], -1, idx[None, :])  # [n, n]
        agent_rank = jnp.sum(agent_vis[:, None, :] & (order_key[:, None, :] < order_key[:, :, None]), axis=-1)
        agent_rel = state.agent_pos[None] - origin[:, None]
        agent_triples = jnp.concatenate(
            [agent_rel, jnp.broadcast_to(state.agent_level[None, :, None], (n, n, 1))], -1
        )
        agent_part = self._compact(agent_triples, agent_vis, agent_rank, n)
        obs = jnp.concatenate([food_part, agent_part], axis=-1).astype(jnp.float32)
        return {a: obs[i] for i, a in enumerate(self.agents)}

    @staticmethod
    def _compact(triples, visible, rank, slots):
        """Put visible triples [n, k, 3] into slots by rank; empty slots are (-1, -1, 0)."""
        onehot = visible[:, :, None] & (rank[:, :, None] == jnp.arange(slots)[None, None, :])  # [n, k, slots]
        filled = jnp.einsum("nks,nkc->nsc", onehot.astype(jnp.int32), triples)
        used = jnp.any(onehot, axis=1)[..., None]
        empty = jnp.array([-1, -1, 0], jnp.int32)
        return jnp.where(used, filled, empty).reshape(triples.shape[0], slots * 3)

    def summarise_trajectory(self, states, actions=None) -> str:
        """Start and end positions, each agent's path, and which agents collected which food when."""
        pos = np.asarray(states.agent_pos)
        eaten = np.asarray(states.food_eaten)
        food_pos, food_level = np.asarray(states.food_pos[0]), np.asarray(states.food_level[0])
        g = self.grid_size - 1
        corner = {(0, 0): "top-left", (0, g): "top-right", (g, 0): "bottom-left", (g, g): "bottom-right"}

        def where(cell):
            name = corner.get(tuple(int(v) for v in cell))
            return f"({int(cell[0])},{int(cell[1])})" + (f" ({name} corner)" if name else "")

        lines = [f"Episode of {len(pos) - 1} steps on a {self.grid_size}x{self.grid_size} grid (row, col)."]
        for i, agent in enumerate(self.agents):
            path = [where(pos[0, i])]
            for t in range(1, len(pos)):
                if (pos[t, i] != pos[t - 1, i]).any():
                    path.append(f"({int(pos[t, i, 0])},{int(pos[t, i, 1])})")
            lines.append(f"{agent} (level {int(np.asarray(states.agent_level)[0, i])}) moved " + " -> ".join(path))
        for t in range(1, len(pos)):
            for f in np.flatnonzero(eaten[t] & ~eaten[t - 1]):
                near = [a for i, a in enumerate(self.agents) if np.abs(pos[t, i] - food_pos[f]).sum() == 1]
                lines.append(
                    f"step {t}: {' and '.join(near)} collected the level-{int(food_level[f])} food at {where(food_pos[f])}"
                )
        if not (eaten[-1] & ~eaten[0]).any():
            lines.append("No food was collected.")
        return "\n".join(lines)

    def get_global_state(self, state):
        g = max(self.grid_size - 1, 1)
        return jnp.concatenate(
            [
                state.agent_pos.reshape(-1) / g,
                state.agent_level / self.max_agent_level,
                state.food_pos.reshape(-1) / g,
                state.food_level / self.food_level_cap,
                state.food_eaten.astype(jnp.float32),
                jnp.atleast_1d(state.step / self.time_limit),
            ]
        ).astype(jnp.float32)

    def global_state_space(self):
        return Box(-1.0, 1.0, (3 * self.num_agents + 4 * self.num_food + 1,))
