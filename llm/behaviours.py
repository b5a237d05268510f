"""Coordination behaviours: the offline backend's catalogue and the held-out test teammates.

A :class:`Behaviour` is a natural-language description, a reward function
written as source code (it goes through the sandboxed reward compiler exactly
like LLM output does), a pattern that recognises the behaviour in the text
summaries of episodes (what the offline alignment judge reads) and keywords
(what the offline head selector matches). Test teammates add a predicate on
stacked episode states, used for SemDiv's R2 ("the teammate's preferred
behaviour happened").

``CATALOGUES[env]`` is the ordered list the offline backend proposes from;
``TEST_TEAMMATES[env]`` are five held-out behaviours per env, trained by the
same machinery but never shown to the pipeline.
"""

from __future__ import annotations

import dataclasses
import re
from typing import Callable

import numpy as np


@dataclasses.dataclass(frozen=True)
class Behaviour:
    key: str  # short id, e.g. "lbf/top-left"
    text: str  # the natural-language description
    reward_source: str  # def reward(state, action, next_state) -> [num_agents]
    summary_pattern: str  # regex found in the summary of an episode that shows the behaviour
    keywords: tuple[str, ...]
    predicate: Callable | None = None  # (states [L+1] numpy pytree) -> bool, for test teammates (R2)

    def shown_in(self, summary: str) -> bool:
        return re.search(self.summary_pattern, summary) is not None


# --- Level-Based Foraging (SemDiv configuration) -------------------------------

LBF_CORNERS = {"top-left": (0, 0), "top-right": (0, 5), "bottom-left": (5, 0), "bottom-right": (5, 5)}

LBF_TARGET_REWARD = """\
def reward(state, action, next_state):
    # Targets: {targets}. Pay for collecting one of them, charge for collecting another food,
    # and shape both agents towards the nearest target.
    targets = jnp.array({target_list})
    eaten_now = next_state.food_eaten & ~state.food_eaten
    is_target = jnp.any(jnp.all(next_state.food_pos[:, None, :] == targets[None, :, :], axis=-1), axis=-1)
    good = jnp.sum(eaten_now & is_target)
    bad = jnp.sum(eaten_now & ~is_target)
    before = jnp.min(jnp.sum(jnp.abs(state.agent_pos[:, None, :] - targets[None, :, :]), axis=-1), axis=-1)
    after = jnp.min(jnp.sum(jnp.abs(next_state.agent_pos[:, None, :] - targets[None, :, :]), axis=-1), axis=-1)
    return 0.1 * (before - after) + 1.0 * good - 1.0 * bad
"""


def _lbf_target(key: str, text: str, cells: list[tuple[int, int]], keywords: tuple[str, ...]) -> Behaviour:
    source = LBF_TARGET_REWARD.format(
        targets=", ".join(map(str, cells)), target_list=[list(c) for c in cells]
    )
    pattern = "|".join(rf"collected the level-\d+ food at \({r},{c}\)" for r, c in cells)

    def predicate(states) -> bool:
        eaten_now = np.asarray(states.food_eaten[-1]) & ~np.asarray(states.food_eaten[0])
        pos = np.asarray(states.food_pos[0])
        hits = [any((pos[f] == cell).all() for cell in cells) for f in np.flatnonzero(eaten_now)]
        return bool(hits) and all(hits)

    return Behaviour(key, text, source, pattern, keywords, predicate)


def _lbf_corner(name: str) -> Behaviour:
    cell = LBF_CORNERS[name]
    return _lbf_target(
        f"lbf/{name}",
        f"Both agents walk to the {name} food at {cell} and load it together; they ignore the other foods.",
        [cell],
        tuple(name.split("-")) + (name,),
    )


LBF_CATALOGUE = [
    _lbf_corner("top-left"),
    _lbf_corner("bottom-right"),
    _lbf_corner("top-right"),
    _lbf_corner("bottom-left"),
    _lbf_target("lbf/top-row", "The agents collect a food in the top row, (0,0) or (0,5), whichever they reach.",
                [(0, 0), (0, 5)], ("top", "row")),
    _lbf_target("lbf/left-column", "The agents collect a food in the left column, (0,0) or (5,0).",
                [(0, 0), (5, 0)], ("left", "column")),
]

LBF_TEST_TEAMMATES = [
    _lbf_corner("top-left"),
    _lbf_corner("top-right"),
    _lbf_corner("bottom-left"),
    _lbf_corner("bottom-right"),
    _lbf_target("lbf/bottom-row", "I prefer a food in the bottom row, (5,0) or (5,5).", [(5, 0), (5, 5)],
                ("bottom", "row")),
]


# --- Predator-prey (SemDiv: a small and a large prey) --------------------------

PP_CATCH_REWARD = """\
def reward(state, action, next_state):
    # Pay for capturing prey {prey} ({kind}); shape the predators towards it.
    prey = {prey_row}
    caught = next_state.captured[{prey}] & ~state.captured[{prey}]
    other = jnp.sum(next_state.captured & ~state.captured) - caught
    before = jnp.sqrt(jnp.sum((state.pos[:{num_predators}] - state.pos[prey]) ** 2, axis=-1))
    after = jnp.sqrt(jnp.sum((next_state.pos[:{num_predators}] - next_state.pos[prey]) ** 2, axis=-1))
    return 0.5 * (before - after) + 2.0 * caught - 1.0 * other
"""

PP_SIDE_REWARD = """\
def reward(state, action, next_state):
    # Capture while the predators stay in the {side} half (y {sign} 0); shaped towards that half.
    y = next_state.pos[:{num_predators}, 1]
    inside = {sign_expr}
    caught = jnp.sum(next_state.captured & ~state.captured)
    return 0.05 * jnp.where(inside, 1.0, -1.0) + caught * jnp.where(jnp.all(inside), 2.0, -1.0)
"""


def _pp_catch(key, text, prey_index, kind, keywords, num_predators=2):
    source = PP_CATCH_REWARD.format(prey=prey_index, kind=kind, prey_row=num_predators + prey_index,
                                    num_predators=num_predators)

    def predicate(states) -> bool:
        captured = np.asarray(states.captured[-1]) & ~np.asarray(states.captured[0])
        return bool(captured[prey_index])

    return Behaviour(key, text, source, rf"captured the {kind} prey {prey_index}", keywords, predicate)


def _pp_side(key, text, side, keywords, num_predators=2):
    sign = ">" if side == "top" else "<"
    source = PP_SIDE_REWARD.format(side=side, sign=sign, num_predators=num_predators, sign_expr=f"y {sign} 0.0")

    def predicate(states) -> bool:
        captured = (np.asarray(states.captured[-1]) & ~np.asarray(states.captured[0])).any()
        y = np.asarray(states.pos[-1, :num_predators, 1])
        return bool(captured and ((y > 0).all() if side == "top" else (y < 0).all()))

    return Behaviour(key, text, source, rf"captured the .* in the {side} half", keywords, predicate)


PP_CATALOGUE = [
    _pp_catch("pp/small", "Both predators chase and catch the small prey; they ignore the large prey.", 0,
              "small", ("small",)),
    _pp_catch("pp/large", "The two predators corner the large prey together and catch it at the same time.", 1,
              "large", ("large", "together")),
    _pp_side("pp/top", "The predators hunt in the top half of the arena and make their catch there.", "top",
             ("top", "half")),
    _pp_side("pp/bottom", "The predators stay in the bottom half and catch whatever prey comes there.", "bottom",
             ("bottom", "half")),
]

PP_TEST_TEAMMATES = [
    _pp_catch("pp/small", "I chase the small prey and need help catching it.", 0, "small", ("small",)),
    _pp_catch("pp/large", "I go for the large prey; we must touch it together.", 1, "large", ("large", "together")),
    _pp_side("pp/top", "I only hunt in the top half of the arena.", "top", ("top", "half")),
    _pp_side("pp/bottom", "I only hunt in the bottom half of the arena.", "bottom", ("bottom", "half")),
    _pp_catch("pp/large-2", "I prefer the big, slow prey, caught jointly.", 1, "large", ("big", "large")),
]

CATALOGUES = {"lbf": LBF_CATALOGUE, "predator_prey": PP_CATALOGUE}
TEST_TEAMMATES = {"lbf": LBF_TEST_TEAMMATES, "predator_prey": PP_TEST_TEAMMATES}
