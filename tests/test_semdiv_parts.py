"""SemDiv's parts that need no training: prompts and their parsers, the offline backend, head similarity."""

import pytest

import jaxmarl_sem
from llm import LLMClient, LLMConfig, compile_reward
from llm.behaviours import CATALOGUES, TEST_TEAMMATES
from llm.errors import LLMBadReply
from llm.prompts import (alignment_prompt, behaviour_prompt, head_prompt, parse_behaviour, parse_head,
                         parse_verdict, reward_prompt)
from llm.selection import similarity_head


@pytest.fixture
def offline(tmp_path):
    return LLMClient(LLMConfig(backend="offline", model="offline-catalogue"), run_dir=tmp_path)


def test_offline_backend_walks_the_catalogue(offline):
    previous = []
    for expected in CATALOGUES["lbf"]:
        reply = offline.complete(behaviour_prompt("lbf", previous, []), purpose="semdiv/behaviour").text
        assert reply.startswith("[offline stand-in]")
        behaviour = parse_behaviour(reply)
        assert behaviour == expected.text
        previous.append((behaviour, "rejected: not novel"))
    # Exhausted: it repeats the first one (the pipeline rejects it as proposed before).
    reply = offline.complete(behaviour_prompt("lbf", previous, []), purpose="semdiv/behaviour").text
    assert parse_behaviour(reply) == CATALOGUES["lbf"][0].text


def test_offline_rewards_compile_and_judge_from_summaries(offline):
    env = jaxmarl_sem.make("lbf")
    behaviour = CATALOGUES["lbf"][0]
    reply = offline.complete(reward_prompt("lbf", "API", behaviour.text, []), purpose="semdiv/reward").text
    assert compile_reward(reply, env).source.strip() == behaviour.reward_source.strip()
    shown = "step 4: agent_0 and agent_1 collected the level-2 food at (0,0) (top-left corner)"
    other = "step 4: agent_0 and agent_1 collected the level-2 food at (5,5) (bottom-right corner)"
    yes = offline.complete(alignment_prompt("lbf", behaviour.text, [shown, shown, other]), purpose="semdiv/alignment")
    no = offline.complete(alignment_prompt("lbf", behaviour.text, [other, other, shown]), purpose="semdiv/alignment")
    assert parse_verdict(yes.text)[0] is True and parse_verdict(no.text)[0] is False


def test_head_selection_offline_and_by_similarity(offline):
    heads = [b.text for b in CATALOGUES["lbf"][:4]]  # top-left, bottom-right, top-right, bottom-left
    for teammate, expected in zip(TEST_TEAMMATES["lbf"][:4], [0, 2, 3, 1]):
        reply = offline.complete(head_prompt("lbf", heads, teammate.text), purpose="semdiv/select_head").text
        assert parse_head(reply, len(heads)) == expected
        assert similarity_head(teammate.text, heads) == expected


def test_parsers_reject_malformed_replies():
    with pytest.raises(LLMBadReply):
        parse_verdict("maybe")
    with pytest.raises(LLMBadReply):
        parse_head("HEAD: 7", 3)
    with pytest.raises(LLMBadReply):
        parse_behaviour("ok")


@pytest.mark.parametrize("env_name", sorted(TEST_TEAMMATES))
def test_every_catalogue_and_test_reward_compiles(env_name):
    env = jaxmarl_sem.make(env_name)
    for behaviour in CATALOGUES[env_name] + TEST_TEAMMATES[env_name]:
        compile_reward(behaviour.reward_source, env)
