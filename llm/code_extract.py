"""Pull the Python code out of an LLM reply.

The reply may hold the code in Markdown fences (```python, ```py or bare
```), possibly several blocks and some prose; or be bare code. Rules:

* With fences: the last block that defines ``def reward(`` (a reply that
  corrects itself ends with the corrected version), joined with the blocks
  between it and the previous reward-defining block (helpers in blocks of
  their own); if no block defines reward, all blocks joined. An unclosed fence
  (a truncated reply) runs to the end of the text.
* Without fences: the whole reply if it parses as Python; otherwise from
  the first line that starts a Python statement at column 0 (``def``,
  ``class``, ``import``, ``@``, ``#``, ``NAME =``, ...) to the end, so
  leading prose is dropped (nothing that parses is ever dropped).
"""

from __future__ import annotations

import ast
import re

from llm.errors import RewardRejected

_FENCE = re.compile(r"^[ \t]*```[ \t]*([A-Za-z0-9_+-]*)[^\n]*\n(.*?)(?:^[ \t]*```[ \t]*$|\Z)", re.M | re.S)
_CODE_START = re.compile(
    r"^(def |class |async |import |from |@|#|if |for |while |try:|with |[A-Za-z_][A-Za-z0-9_.]*\s*[+\-*/]?=)", re.M
)
_CODE_LANGS = {"", "python", "py", "python3"}


def extract_code(reply: str) -> str:
    """The code of ``reply``; raises ``RewardRejected`` (stage ``extract``) when there is none."""
    if not isinstance(reply, str) or not reply.strip():
        raise RewardRejected("the reply is empty; answer with one ```python code block defining reward", "extract")
    blocks = [m.group(2) for m in _FENCE.finditer(reply) if m.group(1).lower() in _CODE_LANGS]
    if blocks:
        with_reward = [i for i, b in enumerate(blocks) if re.search(r"^def reward\s*\(", b, re.M)]
        if with_reward:
            first = with_reward[-2] + 1 if len(with_reward) > 1 else 0
            blocks = blocks[first : with_reward[-1] + 1]
        code = "\n\n".join(b.strip("\n") for b in blocks)
    elif _parses(reply):
        code = reply
    else:
        start = _CODE_START.search(reply)
        code = reply[start.start():] if start else reply
    code = code.strip("\n")
    if not code.strip():
        raise RewardRejected("the reply holds no code; answer with one ```python code block defining reward", "extract")
    return code + "\n"


def _parses(text: str) -> bool:
    try:
        ast.parse(text)
    except (SyntaxError, ValueError, RecursionError, MemoryError):
        return False
    return True
