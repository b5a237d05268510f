"""The offline backend: a deterministic, clearly labelled stand-in for an LLM (no key, no network).

It is *not* a language model. For each environment it holds the catalogue of
parameterised coordination behaviours in :mod:`llm.behaviours` and answers
SemDiv's prompts (:mod:`llm.prompts`) from it, so that the real pipeline
(reward compiler, training, verification, head selection) runs end to end on
a fresh machine:

* ``semdiv/behaviour``: the first catalogue behaviour not yet listed in the
  prompt's previous behaviours (so it moves through the catalogue as the
  novelty feedback rejects proposals); once the catalogue is exhausted it
  repeats the first one, which the pipeline then rejects as not novel;
* ``semdiv/reward``: the catalogue's reward source for that behaviour;
* ``semdiv/alignment``: ``yes`` when the behaviour's summary pattern appears in
  at least half of the episode summaries;
* ``semdiv/select_head``: the head whose behaviour shares most keywords with
  the teammate's description (ties: the lowest index).

Every reply starts with ``[offline stand-in]`` and reports model
``offline-catalogue``; results obtained with it say so in their reports.
"""

from __future__ import annotations

from llm.behaviours import CATALOGUES, Behaviour
from llm.errors import LLMRequestError
from llm.prompts import episode_summaries, listed_heads, previous_behaviours, prompt_field
from llm.protocol import BackendReply, LLMRequest

LABEL = "[offline stand-in]"
MODEL = "offline-catalogue"


def _words(text: str) -> set[str]:
    return {w.strip(".,;:()").lower() for w in text.split()}


class OfflineBackend:
    def __init__(self, config=None):
        self.config = config

    def _catalogue(self, prompt: str) -> list[Behaviour]:
        env = prompt_field(prompt, "Environment")
        if env not in CATALOGUES:
            raise LLMRequestError(
                f"the offline backend has no catalogue for environment {env!r}; it knows {sorted(CATALOGUES)}"
            )
        return CATALOGUES[env]

    def _find(self, catalogue: list[Behaviour], text: str) -> Behaviour:
        for behaviour in catalogue:
            if behaviour.text == text:
                return behaviour
        # Not one of ours: the entry sharing most words with the description.
        return max(catalogue, key=lambda b: len(_words(b.text) & _words(text)))

    def complete(self, request: LLMRequest) -> BackendReply:
        prompt = request.messages[-1]["content"]
        catalogue = self._catalogue(prompt)
        purpose = request.purpose
        if purpose == "semdiv/behaviour":
            used = set(previous_behaviours(prompt))
            fresh = [b for b in catalogue if b.text not in used]
            text = f"{LABEL}\nBEHAVIOUR: {(fresh or catalogue)[0].text}"
        elif purpose == "semdiv/reward":
            behaviour = self._find(catalogue, prompt_field(prompt, "Behaviour") or "")
            text = f"{LABEL}\n```python\n{behaviour.reward_source}```"
        elif purpose == "semdiv/alignment":
            behaviour = self._find(catalogue, prompt_field(prompt, "Behaviour") or "")
            summaries = episode_summaries(prompt)
            shown = sum(behaviour.shown_in(s) for s in summaries)
            verdict = "yes" if summaries and 2 * shown >= len(summaries) else "no"
            text = f"{LABEL}\nVERDICT: {verdict}\nREASON: the behaviour is visible in {shown} of {len(summaries)} episodes."
        elif purpose == "semdiv/select_head":
            heads = listed_heads(prompt)
            teammate = _words(prompt_field(prompt, "Teammate") or "")
            scores = [len(set(self._find(catalogue, h).keywords) & teammate) for h in heads]
            best = max(range(len(heads)), key=lambda i: (scores[i], -i)) if heads else 0
            text = f"{LABEL}\nHEAD: {best}"
        else:
            raise LLMRequestError(f"the offline backend cannot answer purpose {purpose!r}")
        return BackendReply(text=text, model=MODEL, prompt_tokens=len(prompt.split()),
                            completion_tokens=len(text.split()))

    def close(self) -> None:
        pass
