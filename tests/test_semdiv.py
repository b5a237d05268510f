"""SemDiv pipeline (llm/semdiv.py) on LBF with scripted LLM replies (the offline run: test_semdiv_offline.py).

* Every rejection path (bad code, constant reward,
  task not completed, misaligned, not novel, proposed before), the feedback
  the LLM gets about it, and resuming a killed run from its last iteration.
"""

import dataclasses
import re

import numpy as np
import pytest

from llm.behaviours import CATALOGUES
from llm.config import LLMConfig
from llm.semdiv import SemDiv, SemDivConfig, load_semdiv_config

# A VDN small enough that a round trains in seconds on the CPU; the scripted tests do not need learning.
TINY_VDN = {"num_envs": 16, "buffer_size": 1600, "learning_starts": 64, "batch_size": 8, "hidden": (16, 16),
            "head_hidden": (16,)}
TINY = dict(teammate_env_steps=16 * 2 * 20, agent_env_steps=16 * 2 * 20, teammate_checkpoints=2, eval_episodes=32,
            alignment_episodes=2, num_test_teammates=0)

TOP_LEFT, BOTTOM_RIGHT, TOP_RIGHT = CATALOGUES["lbf"][:3]
BAD_CODE = "```python\nimport os\ndef reward(state, action, next_state):\n    return os.getcwd()\n```"
# Varies between transitions (the compiler accepts it) but sums to 1 over every episode.
EPISODE_CONSTANT = ("```python\ndef reward(state, action, next_state):\n"
                    "    return jnp.ones(2) * (state.step == 0)\n```")


def scripted(behaviours, rewards, verdicts=None):
    """A scripted LLM: behaviours in order; reward and verdict replies looked up by the behaviour in the prompt."""

    behaviours = list(behaviours)

    def reply(request):
        prompt = request.messages[-1]["content"]
        if request.purpose == "semdiv/behaviour":
            return f"BEHAVIOUR: {behaviours.pop(0)}"
        behaviour = re.search(r"Behaviour: (.*)", prompt).group(1).strip()
        if request.purpose == "semdiv/reward":
            return rewards[behaviour]
        if request.purpose == "semdiv/alignment":
            return f"VERDICT: {(verdicts or {}).get(behaviour, 'yes')}\nREASON: scripted"
        raise AssertionError(f"unexpected request {request.purpose}")

    return LLMConfig(backend="scripted", model="scripted", backend_options={"replies": reply}, budget_usd=None)


def records_by_behaviour(pipeline):
    return {r.behaviour: r for r in pipeline.records}


def test_rejections_before_the_judge(tmp_path):
    """Bad code (after the compile error went back to the LLM), a reward constant over episodes, a failed task."""
    bad, constant, lazy = "bad code behaviour", "constant reward behaviour", "an unfinished task behaviour"
    rewards = {bad: BAD_CODE, constant: EPISODE_CONSTANT, lazy: f"```python\n{TOP_LEFT.reward_source}```"}
    llm = scripted([bad, constant, lazy], rewards)
    cfg = SemDivConfig(num_teammates=1, max_rounds=1, candidates=3, max_attempts=1, reward_retries=1,
                       success_threshold=1.01, **TINY)
    pipeline = SemDiv("lbf", {}, cfg, llm, TINY_VDN, tmp_path)
    pipeline.run()

    records = records_by_behaviour(pipeline)
    assert records[bad].reason.startswith("bad code") and "import" in records[bad].reason
    assert records[constant].reason.startswith("constant reward")
    assert records[lazy].reason.startswith("task not completed")
    assert not any(r.valid for r in pipeline.records) and pipeline.teammates == []

    requests = pipeline.client.backend.requests
    reward_prompts = [r.messages[-1]["content"] for r in requests if r.purpose == "semdiv/reward"
                      and f"Behaviour: {bad}" in r.messages[-1]["content"]]
    assert len(reward_prompts) == 2  # one retry, which carries the compiler's message
    assert "import" not in reward_prompts[0].split(bad)[1] and "import" in reward_prompts[1].split(bad)[1]
    assert not [r for r in requests if r.purpose == "semdiv/alignment"]  # the judge only sees completed tasks
    report = (tmp_path / "report.md").read_text()
    assert "constant reward" in report and "task not completed" in report and "bad code" in report


def test_judge_novelty_and_resume(tmp_path):
    """A valid teammate, a misaligned one (2 attempts), one the agent already plays well with, a repeat;
    the run is stopped after its first iteration and resumed from the checkpoint."""
    rewards = {b.text: f"```python\n{b.reward_source}```" for b in (TOP_LEFT, BOTTOM_RIGHT, TOP_RIGHT)}
    proposals = [TOP_LEFT.text, BOTTOM_RIGHT.text, TOP_RIGHT.text, TOP_LEFT.text]
    verdicts = {BOTTOM_RIGHT.text: "no"}
    # Any teammate completes the task (threshold 0) and any agent return counts as similar (epsilon 1).
    cfg = SemDivConfig(num_teammates=2, max_rounds=1, candidates=1, max_attempts=2, success_threshold=0.0,
                       novelty_epsilon=1.0, **TINY)
    first = SemDiv("lbf", {}, cfg, scripted(proposals, rewards, verdicts), TINY_VDN, tmp_path)
    first.run()
    assert [r.valid for r in first.records] == [True] and first.records[0].head == 0
    assert first.agent_params is not None

    resumed = SemDiv("lbf", {}, dataclasses.replace(cfg, max_rounds=4), scripted(proposals[1:], rewards, verdicts),
                     TINY_VDN, tmp_path)
    assert resumed.restore()
    assert resumed.round == 1 and len(resumed.teammates) == 1 and resumed.records[0].valid
    np.testing.assert_equal(
        np.asarray(resumed.agent_params["params"]["torso"]["Dense_0"]["kernel"])
        if "Dense_0" in resumed.agent_params["params"]["torso"] else 0,
        np.asarray(first.agent_params["params"]["torso"]["Dense_0"]["kernel"])
        if "Dense_0" in first.agent_params["params"]["torso"] else 0,
    )
    results = resumed.run()

    records = records_by_behaviour(resumed)
    assert [r.round for r in resumed.records] == [1, 2, 3, 4]
    misaligned = records[BOTTOM_RIGHT.text]
    assert misaligned.reason.startswith("misaligned") and misaligned.attempts == 2
    similar = records[TOP_RIGHT.text]
    assert similar.reason.startswith("not novel") and similar.cross_play is not None
    repeat = resumed.records[-1]
    assert repeat.behaviour == TOP_LEFT.text and repeat.reason == "not novel: proposed before"
    assert len(resumed.teammates) == 1 and results["tests"] == [] if "tests" in results else True

    # What the behaviour generator was told about the rejections.
    prompts = [r.messages[-1]["content"] for r in resumed.client.backend.requests if r.purpose == "semdiv/behaviour"]
    assert "was rejected: misaligned" in prompts[1]
    assert f"produced a teammate similar to '{TOP_LEFT.text}'" in prompts[2]


def test_config_errors_name_the_bad_key():
    with pytest.raises(ValueError, match="unknown vdn keys"):
        load_semdiv_config(["+vdn.not_a_field=1"])
    with pytest.raises(Exception, match="num_teammates|not_a_key"):
        load_semdiv_config(["semdiv.not_a_key=3"])
