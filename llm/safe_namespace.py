"""What LLM-written reward code can see: a curated ``jnp``, a few builtins, ``AGENTS``, ``NUM_AGENTS``.

``jnp`` here is not the ``jax.numpy`` module but a read-only object exposing
only :data:`JNP_NAMES` (pure array functions, dtypes, constants) and
``jnp.linalg.norm``. Everything else of ``jax.numpy`` and ``jax`` is out of
reach: file I/O (``load``, ``save``, ``fromfile``, ``frombuffer``), host
callbacks (``jax.debug.callback``, ``jax.pure_callback``, ``io_callback``),
functions that call Python callables (``vectorize``, ``frompyfunc``,
``piecewise``, ``apply_along_axis``, ``fromfunction``), ``jnp.lib``, ``np``.

The sandbox (:mod:`llm.sandbox`) rewrites ``+ * ** << %`` into
:func:`safe_binop`, which refuses Python-level bombs that a static check
cannot see (``10 ** 10 ** 10``, ``'x' * 10 ** 9``, ``[0] * 10 ** 9``,
``[[0] * 999] * 999``, lists doubled in a loop) and ``%`` string formatting;
on arrays it is the plain operator. The ``jnp`` functions refuse nested
Python lists of more than :data:`MAX_ARGUMENT_ELEMENTS` elements (converted
on the host, uninterruptibly). Dtype calls such as ``jnp.float32(x)`` are not
wrapped; with these limits and the sandbox's loop bound, the largest list
they can be handed is ~10^7 elements.
"""

from __future__ import annotations

import builtins
import functools
import math
import operator
from typing import Any, Iterable

import jax
import jax.numpy as jnp
import numpy as np

JNP_NAMES: tuple[str, ...] = tuple(
    """
    abs absolute add all allclose amax amin any arange arccos arccosh arcsin arcsinh arctan arctan2 arctanh
    argmax argmin argsort argwhere around array asarray atleast_1d atleast_2d average bincount broadcast_arrays
    broadcast_to cbrt ceil clip concatenate copysign cos cosh count_nonzero cross cumprod cumsum deg2rad degrees
    diag diagonal diff divide dot einsum equal exp exp2 expand_dims expm1 eye fabs flip fliplr flipud floor
    floor_divide fmax fmin fmod full full_like greater greater_equal heaviside hstack hypot identity inner isclose
    isfinite isinf isnan linspace log log10 log1p log2 logaddexp logical_and logical_not logical_or logical_xor
    matmul max maximum mean median meshgrid min minimum mod moveaxis multiply nan_to_num nanmax nanmean nanmin
    nansum ndim negative nonzero not_equal ones ones_like outer power prod ptp rad2deg radians reciprocal
    remainder repeat reshape rint roll round searchsorted select shape sign signbit sin sinc sinh size sort sqrt
    square squeeze stack std subtract sum swapaxes take take_along_axis tan tanh tensordot tile trace transpose
    tril triu true_divide trunc unique var vstack where zeros zeros_like
    bool_ int8 int16 int32 uint8 uint32 float16 float32
    pi e inf nan
    """.split()
)
LINALG_NAMES: tuple[str, ...] = ("norm",)

# Attributes and methods allowed on any value (arrays, the ``.at[]`` helper, the ``action`` dict).
ARRAY_ATTRS: frozenset[str] = frozenset(
    """
    shape ndim size dtype T
    sum mean max min prod std var any all argmax argmin cumsum cumprod
    astype reshape squeeze ravel flatten transpose clip round dot
    at set add multiply divide get
    items keys values
    """.split()
)

MAX_INT_BITS = 4096  # Python ints bigger than this are refused
MAX_SEQUENCE_LEN = 1_000  # Python lists / tuples / strings built by + or * with more (nested) elements are refused
MAX_ARGUMENT_ELEMENTS = 100_000  # nested Python lists / tuples handed to a jnp function


class ReadOnlyNamespace:
    """Attribute access to an explicit set of members; anything else is an AttributeError naming the allowed ones."""

    def __init__(self, name: str, members: dict[str, Any]):
        object.__setattr__(self, "_name", name)
        object.__setattr__(self, "_members", dict(members))

    def __getattr__(self, attr: str):
        members = object.__getattribute__(self, "_members")
        if attr in members:
            return members[attr]
        name = object.__getattribute__(self, "_name")
        raise AttributeError(f"{name}.{attr} is not available in the reward sandbox; allowed: {', '.join(members)}")

    def __setattr__(self, attr, value):
        raise AttributeError(f"{self._name} is read-only")

    def __dir__(self):
        return list(self._members)

    def __repr__(self) -> str:
        return f"<sandboxed {self._name}>"


def deep_len(obj, limit: int) -> int:
    """Elements of nested lists / tuples (shared sublists count every time), counting stops past ``limit``."""
    if isinstance(obj, (str, bytes)):
        return len(obj)
    if not isinstance(obj, (list, tuple)):
        return 1
    total, stack = 0, [obj]
    while stack and total <= limit:
        item = stack.pop()
        if isinstance(item, (list, tuple)):
            total += len(item)
            stack.extend(x for x in item if isinstance(x, (list, tuple)))
    return total


def _guarded(name: str, fn):
    """``fn`` refusing nested Python sequences too large to convert on the host."""

    @functools.wraps(fn)
    def call(*args, **kwargs):
        for value in (*args, *kwargs.values()):
            if isinstance(value, (list, tuple)) and deep_len(value, MAX_ARGUMENT_ELEMENTS) > MAX_ARGUMENT_ELEMENTS:
                raise OverflowError(
                    f"jnp.{name} got a Python list/tuple of more than {MAX_ARGUMENT_ELEMENTS} elements; use jnp arrays"
                )
        return fn(*args, **kwargs)

    return call


def curated_jnp() -> ReadOnlyNamespace:
    members = {}
    for name in JNP_NAMES:
        value = getattr(jnp, name)
        # Functions are guarded; dtypes (used as values, e.g. astype(jnp.float32)) and constants are not.
        is_function = callable(value) and not isinstance(value, type) and not hasattr(value, "dtype")
        members[name] = _guarded(name, value) if is_function else value
    linalg = {n: _guarded(f"linalg.{n}", getattr(jnp.linalg, n)) for n in LINALG_NAMES}
    members["linalg"] = ReadOnlyNamespace("jnp.linalg", linalg)
    return ReadOnlyNamespace("jnp", members)


# --- Python operators with size limits -----------------------------------------

_OPS = {
    "add": operator.add,
    "mul": operator.mul,
    "pow": operator.pow,
    "lshift": operator.lshift,
    "mod": operator.mod,
}
_SEQUENCES = (str, bytes, list, tuple)


def _is_int(x) -> bool:
    return isinstance(x, int)  # bool included


def safe_binop(op: str, a, b):
    """``a <op> b`` for op in add/mul/pow/lshift/mod, refusing oversized Python objects."""
    if isinstance(a, (jax.Array, np.ndarray, np.generic)) or isinstance(b, (jax.Array, np.ndarray, np.generic)):
        if op == "mod" and isinstance(a, (str, bytes)):
            raise TypeError("% string formatting is not allowed in reward code")
        return _OPS[op](a, b)
    if op == "mod" and isinstance(a, (str, bytes)):
        raise TypeError("% string formatting is not allowed in reward code")
    if _is_int(a) and _is_int(b):
        bits_a = max(abs(a), 1).bit_length()
        if op == "pow" and b > 0 and abs(a) > 1 and b * math.log2(abs(a)) > MAX_INT_BITS:
            raise OverflowError(f"integer power: {bits_a}-bit number to {b} is too large (limit {MAX_INT_BITS} bits)")
        if op == "mul" and bits_a + max(abs(b), 1).bit_length() > MAX_INT_BITS + 1:
            raise OverflowError(f"integer product is too large (limit {MAX_INT_BITS} bits)")
        if op == "lshift" and b > 0 and bits_a + b > MAX_INT_BITS:
            raise OverflowError(f"integer shift: {bits_a}-bit number by {b} is too large (limit {MAX_INT_BITS} bits)")
    elif op == "mul" and (isinstance(a, _SEQUENCES) and _is_int(b) or isinstance(b, _SEQUENCES) and _is_int(a)):
        seq, n = (a, b) if isinstance(a, _SEQUENCES) else (b, a)
        size = deep_len(seq, MAX_SEQUENCE_LEN) * max(n, 0)
        if size > MAX_SEQUENCE_LEN:
            raise OverflowError(f"sequence repetition of {size} elements is too long (limit {MAX_SEQUENCE_LEN})")
    elif op == "add" and isinstance(a, _SEQUENCES) and isinstance(b, _SEQUENCES):
        size = deep_len(a, MAX_SEQUENCE_LEN) + deep_len(b, MAX_SEQUENCE_LEN)
        if size > MAX_SEQUENCE_LEN:
            raise OverflowError(f"sequence of {size} elements is too long (limit {MAX_SEQUENCE_LEN})")
    return _OPS[op](a, b)


def safe_sum(iterable: Iterable, start=0):
    """``sum`` over numbers and arrays only (``sum(lists, [])`` would build unbounded lists)."""
    if isinstance(start, _SEQUENCES):
        raise TypeError("sum() start must be a number or an array in reward code")
    total = start
    for item in iterable:
        total = safe_binop("add", total, item)
    return total


SAFE_BUILTINS: dict[str, Any] = {
    "abs": builtins.abs,
    "min": builtins.min,
    "max": builtins.max,
    "sum": safe_sum,
    "range": builtins.range,  # the sandbox only lets it be called with small static bounds
    "len": builtins.len,
    "float": builtins.float,
    "int": builtins.int,
    "bool": builtins.bool,
    "round": builtins.round,
    "zip": builtins.zip,
    "enumerate": builtins.enumerate,
    "dict": builtins.dict,
    "list": builtins.list,
    "tuple": builtins.tuple,
}

BINOP_HELPER = "__sandbox_binop__"  # name the rewritten code calls; unreachable for user code (leading _)


def reward_globals(agents: Iterable[str], constants: dict[str, Any] | None = None) -> dict[str, Any]:
    """The globals reward code is executed in."""
    agents = tuple(agents)
    return {
        "__builtins__": dict(SAFE_BUILTINS),
        "__name__": "reward_sandbox",
        BINOP_HELPER: safe_binop,
        "jnp": curated_jnp(),
        "AGENTS": agents,
        "NUM_AGENTS": len(agents),
        **(constants or {}),
    }
