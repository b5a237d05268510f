"""Inspect a traced reward program: no host callbacks, no huge intermediates, bounded size.

:func:`audit_jaxpr` walks every equation of a ``ClosedJaxpr`` and of every
sub-jaxpr in its parameters (``pjit``, ``cond`` branches, ``scan`` /
``while`` bodies, custom derivatives, ...). It refuses:

* primitives that reach the host or have side effects: any name containing
  ``callback`` (``pure_callback``, ``io_callback``, ``debug_callback``),
  ``infeed`` / ``outfeed``, ``debug_print``;
* any value (input, constant or result of an equation) with more than
  ``max_elements`` elements; the limit is per transition, so a batch of B
  environments holds B times that;
* programs of more than ``max_equations`` equations in total (unrolled
  Python loops would make XLA compilation slow);
* programs whose estimated work exceeds ``max_work`` element operations per
  transition (an XLA computation cannot be interrupted once it runs, so the
  cost is bounded before running it). The estimate sums, over the leaf
  equations, the larger of the input and output element counts, times the
  contracted size for ``dot_general``.
"""

from __future__ import annotations

import math
from typing import Any, Iterator

from llm.errors import RewardRejected

BANNED_PRIMITIVE_PARTS = ("callback", "infeed", "outfeed", "debug_print")


def _sub_jaxprs(value: Any) -> Iterator[Any]:
    """Jaxprs found in one equation parameter (a Jaxpr, a ClosedJaxpr, or sequences of them)."""
    if hasattr(value, "eqns"):
        yield value
    elif hasattr(value, "jaxpr") and hasattr(value.jaxpr, "eqns"):
        yield value.jaxpr
    elif isinstance(value, (tuple, list)):
        for item in value:
            yield from _sub_jaxprs(item)


def _elements(var: Any) -> int:
    shape = getattr(getattr(var, "aval", None), "shape", ())
    return math.prod(int(d) for d in shape) if shape else 1


def _work(eqn: Any) -> int:
    out = sum(_elements(v) for v in eqn.outvars)
    inputs = sum(_elements(v) for v in eqn.invars)
    work = max(out, inputs)
    if eqn.primitive.name == "dot_general":
        (lhs_contract, _), _ = eqn.params["dimension_numbers"]
        lhs_shape = eqn.invars[0].aval.shape
        work = max(work, out * math.prod(int(lhs_shape[d]) for d in lhs_contract))
    return work


def audit_jaxpr(closed_jaxpr: Any, *, max_elements: int, max_equations: int, max_work: int) -> dict[str, int]:
    """Raise ``RewardRejected`` (stage ``program``); returns counts for diagnostics."""
    stats = {"equations": 0, "largest_value": 0, "work": 0}
    problems: list[str] = []
    stack = [closed_jaxpr.jaxpr]
    while stack:
        jaxpr = stack.pop()
        for var in list(jaxpr.invars) + list(jaxpr.constvars):
            stats["largest_value"] = max(stats["largest_value"], _elements(var))
        for eqn in jaxpr.eqns:
            stats["equations"] += 1
            name = eqn.primitive.name
            if any(part in name for part in BANNED_PRIMITIVE_PARTS):
                problems.append(f"the program calls the host ({name}); host callbacks and debug output are not allowed")
            for var in eqn.outvars:
                size = _elements(var)
                stats["largest_value"] = max(stats["largest_value"], size)
                if size > max_elements:
                    shape = tuple(var.aval.shape)
                    problems.append(
                        f"an intermediate array of shape {shape} ({size} elements, from {name}) exceeds the limit"
                        f" of {max_elements} elements per transition; compute with smaller arrays"
                    )
            subs = [sub for param in eqn.params.values() for sub in _sub_jaxprs(param)]
            if subs:
                stack.extend(subs)
            else:
                stats["work"] += _work(eqn)
    if stats["equations"] > max_equations:
        problems.append(
            f"the traced program has {stats['equations']} operations (limit {max_equations}); unrolled Python loops"
            " are the usual cause: use vectorised jnp operations"
        )
    if stats["work"] > max_work:
        problems.append(
            f"the program does about {stats['work']:.3g} element operations per transition (limit {max_work:.3g});"
            " compute with smaller arrays"
        )
    if problems:
        unique = list(dict.fromkeys(problems))[:5]
        raise RewardRejected("reward program rejected:\n" + "\n".join(f"  {p}" for p in unique), "program")
    return stats
