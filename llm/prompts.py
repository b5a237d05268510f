"""SemDiv's prompts (after the paper's Appendix F) and the parsers of their answers.

Every prompt names the environment on a line ``Environment: <name>`` and ends
with an explicit answer format, which :func:`parse_behaviour`,
:func:`parse_verdict` and :func:`parse_head` read back; reward replies go to
the sandboxed reward compiler, which extracts the code block itself.
"""

from __future__ import annotations

import re
from typing import Sequence

from llm.errors import LLMBadReply

SYSTEM = (
    "You are an expert in cooperative multi-agent reinforcement learning who designs teammates with "
    "distinct, concrete coordination behaviours."
)

TASKS = {
    "lbf": (
        "Level-Based Foraging on a 6x6 grid. Two level-1 agents start near the centre; four level-2 foods lie in "
        "the corners (0,0), (0,5), (5,0), (5,5). A food is collected when both agents stand next to it and "
        "choose LOAD on the same step; the team then gets reward 1 and the episode ends. Episodes last at most "
        "9 steps, so the agents must agree quickly on one food."
    ),
    "predator_prey": (
        "Predator-prey in a 2-D arena [-1, 1]^2 with two obstacles. Two predators (the learners) chase a small "
        "prey, which one predator can catch by touching it, and a large, slower prey, which needs both predators "
        "touching it at the same time. A capture ends the episode (small prey reward 1, large prey reward 3); "
        "episodes last at most 25 steps."
    ),
}


def task_description(env_name: str) -> str:
    return TASKS.get(env_name, f"The multi-agent environment '{env_name}'.")


def _messages(user: str) -> list[dict]:
    return [{"role": "system", "content": SYSTEM}, {"role": "user", "content": user}]


def behaviour_prompt(env_name: str, previous: Sequence[tuple[str, str]], feedback: Sequence[str]) -> list[dict]:
    """``previous``: (behaviour text, status) pairs, status e.g. ``valid`` or ``rejected: <reason>``."""
    lines = [f"Environment: {env_name}", f"Task: {task_description(env_name)}", ""]
    if previous:
        lines.append("Previously generated behaviours (do not repeat them):")
        lines += [f"- [{status}] {text}" for text, status in previous]
        lines.append("")
    if feedback:
        lines.append("Feedback on earlier proposals:")
        lines += [f"* {item}" for item in feedback]
        lines.append("")
    lines.append(
        "Come up with one new, possible and concrete coordination behaviour for the team, different from the "
        "previous ones. Answer with one line: BEHAVIOUR: <one sentence>"
    )
    return _messages("\n".join(lines))


def reward_prompt(env_name: str, api_text: str, behaviour: str, feedback: Sequence[str]) -> list[dict]:
    lines = [f"Environment: {env_name}", f"Task: {task_description(env_name)}", "", api_text, "",
             f"Behaviour: {behaviour}", ""]
    if feedback:
        lines.append("Your previous reward functions for this behaviour were rejected:")
        lines += [f"* {item}" for item in feedback]
        lines.append("")
    lines.append(
        "Write a reward function, added to the task reward during training, that makes a team show this "
        "behaviour. Answer with one ```python code block that defines def reward(state, action, next_state)."
    )
    return _messages("\n".join(lines))


def alignment_prompt(env_name: str, behaviour: str, summaries: Sequence[str]) -> list[dict]:
    lines = [f"Environment: {env_name}", f"Behaviour: {behaviour}", "",
             "Summaries of episodes played by a team trained for this behaviour:"]
    for i, summary in enumerate(summaries):
        lines += [f"Episode {i + 1}:", summary, ""]
    lines.append(
        "Does the team show the behaviour in most of these episodes? Answer with two lines:\n"
        "VERDICT: yes|no\nREASON: <one sentence>"
    )
    return _messages("\n".join(lines))


def head_prompt(env_name: str, heads: Sequence[str], teammate: str) -> list[dict]:
    lines = [f"Environment: {env_name}", f"Task: {task_description(env_name)}", "",
             "Our agent has one policy head per coordination behaviour it has learned:"]
    lines += [f"Head {i}: {text}" for i, text in enumerate(heads)]
    lines += ["", f"Teammate: {teammate}", "",
              "Select the head that can best coordinate with this teammate. Answer with one line: HEAD: <index>"]
    return _messages("\n".join(lines))


def parse_behaviour(text: str) -> str:
    match = re.search(r"BEHAVIOU?R:\s*(.+)", text)
    line = match.group(1) if match else text.strip().splitlines()[-1] if text.strip() else ""
    line = line.strip().strip('"')
    if len(line) < 10:
        raise LLMBadReply(
            f"no behaviour in the reply (expected 'BEHAVIOUR: <sentence of 10+ characters>'): {text[:200]!r}"
        )
    return line


def parse_verdict(text: str) -> tuple[bool, str]:
    match = re.search(r"VERDICT:\s*(yes|no)", text, flags=re.I)
    if not match:
        raise LLMBadReply(f"no verdict in the reply (expected 'VERDICT: yes|no'): {text[:200]!r}")
    reason = re.search(r"REASON:\s*(.+)", text)
    return match.group(1).lower() == "yes", reason.group(1).strip() if reason else ""


def parse_head(text: str, num_heads: int) -> int:
    match = re.search(r"HEAD:\s*(\d+)", text)
    if not match or not 0 <= int(match.group(1)) < num_heads:
        raise LLMBadReply(f"no valid head index in [0, {num_heads}) in the reply: {text[:200]!r}")
    return int(match.group(1))


# Parsers of the prompt side, used by the offline backend (llm/offline.py).

def prompt_field(prompt: str, name: str) -> str | None:
    match = re.search(rf"^{name}:\s*(.+)$", prompt, flags=re.M)
    return match.group(1).strip() if match else None


def previous_behaviours(prompt: str) -> list[str]:
    return [m.group(1).strip() for m in re.finditer(r"^- \[[^\]]*\] (.+)$", prompt, flags=re.M)]


def listed_heads(prompt: str) -> list[str]:
    return [m.group(1).strip() for m in re.finditer(r"^Head \d+: (.+)$", prompt, flags=re.M)]


def episode_summaries(prompt: str) -> list[str]:
    parts = re.split(r"^Episode \d+:\n", prompt, flags=re.M)[1:]
    return [p.split("\n\nDoes the team")[0].strip() for p in parts]
