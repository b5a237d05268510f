"""Static checks of LLM-written reward code, and the rewrite it is executed in.

:func:`check_reward_source` parses the code with ``ast`` and accepts only a
small subset of Python; every problem found is reported (with its line) in
one :class:`~llm.errors.RewardRejected` whose message the LLM can act on.
The rules:

* Module level: ``def`` statements, a docstring, and ``NAME = <literal>``
  constants. Exactly one ``def reward(state, action, next_state)``; other
  top-level ``def``\\ s are helpers. No decorators, default values, ``*args``
  or ``**kwargs``; annotations are allowed and ignored. No nested ``def``,
  no ``lambda``, no recursion (direct or mutual), and helpers may only be
  called, never passed around.
* No ``import`` (a leading ``import jax.numpy as jnp`` is dropped, since
  ``jnp`` is predefined), ``global``, ``nonlocal``, ``class``, ``try``,
  ``with``, ``while``, ``del``, ``raise``, ``assert``, ``match``,
  ``async``/``await``, ``yield``, walrus, sets, ``*``/``**`` unpacking,
  f-strings, ``%`` string formatting, bytes literals.
* ``for`` loops and comprehensions iterate only over ``range(...)`` with
  static bounds (int literals, ``NUM_AGENTS``, ``len(AGENTS)``, module
  constants, ``state.<field>.shape[k]``), ``AGENTS``, ``action`` /
  ``action.items()`` / ``.keys()`` / ``.values()``, a state field, a literal
  list/tuple, or ``zip``/``enumerate`` of those; the total number of loop
  iterations (nested loops and helper calls multiplied) is at most
  :data:`MAX_LOOP_ITERATIONS`. ``range`` arguments must be static
  everywhere, with at most :data:`MAX_RANGE` elements.
* Names: no identifier (name, attribute, argument, keyword) may start with
  ``_``. Loads resolve only to parameters, local variables, module
  constants, helpers (called), the safe builtins (called), ``jnp``,
  ``AGENTS``, ``NUM_AGENTS``. Parameters and predefined names cannot be
  reassigned.
* Attributes: ``jnp.<name>`` for names in
  :data:`llm.safe_namespace.JNP_NAMES` and ``jnp.linalg.norm``;
  ``state.<field>`` / ``next_state.<field>`` for the environment state's
  fields (nested dataclasses by dotted path); on any other value, only
  :data:`llm.safe_namespace.ARRAY_ATTRS`. Attributes are never assigned.

:func:`rewrite_reward_ast` then routes ``+ * ** << %`` through
:func:`llm.safe_namespace.safe_binop` (size limits on Python objects) and
strips annotations, and the code is executed with only
:func:`llm.safe_namespace.reward_globals` in scope.
"""

from __future__ import annotations

import ast
import dataclasses
import difflib
from typing import Any

from llm.errors import RewardRejected
from llm.safe_namespace import ARRAY_ATTRS, BINOP_HELPER, JNP_NAMES, LINALG_NAMES, SAFE_BUILTINS

PARAMS = ("state", "action", "next_state")
STATE_PARAMS = ("state", "next_state")
PREDEFINED = ("jnp", "AGENTS", "NUM_AGENTS")
MAX_SOURCE_CHARS = 20_000
MAX_RANGE = 1024
MAX_LOOP_ITERATIONS = 10_000
MAX_ISSUES = 12

FORBIDDEN_NAMES = {
    "getattr": "reflection", "setattr": "reflection", "delattr": "reflection", "hasattr": "reflection",
    "eval": "dynamic code", "exec": "dynamic code", "compile": "dynamic code", "__import__": "imports",
    "open": "file access", "globals": "reflection", "locals": "reflection", "vars": "reflection",
    "dir": "reflection", "type": "reflection", "object": "reflection", "super": "reflection",
    "isinstance": "reflection", "issubclass": "reflection", "callable": "reflection", "id": "reflection",
    "format": "string formatting", "str": "strings", "repr": "strings", "print": "output", "input": "input",
    "breakpoint": "debugging", "help": "interactive help", "iter": "iterators", "next": "iterators",
    "map": "use a comprehension", "filter": "use a comprehension", "sorted": "use jnp.sort",
    "memoryview": "raw memory", "bytes": "raw memory", "bytearray": "raw memory", "exit": "exit", "quit": "exit",
    "jax": "only jnp is available", "np": "only jnp is available", "numpy": "only jnp is available",
    "lax": "only jnp is available", "os": "no system access", "sys": "no system access",
}  # fmt: skip

BANNED_STATEMENTS = {
    ast.Import: "imports are not allowed (jnp, AGENTS and NUM_AGENTS are predefined)",
    ast.ImportFrom: "imports are not allowed (jnp, AGENTS and NUM_AGENTS are predefined)",
    ast.Global: "'global' is not allowed",
    ast.Nonlocal: "'nonlocal' is not allowed",
    ast.ClassDef: "classes are not allowed",
    ast.Try: "try/except is not allowed",
    ast.With: "'with' is not allowed",
    ast.AsyncWith: "'async with' is not allowed",
    ast.AsyncFor: "'async for' is not allowed",
    ast.AsyncFunctionDef: "async functions are not allowed",
    ast.While: "while loops are not allowed; use for i in range(<small constant>) or jnp array operations",
    ast.Delete: "'del' is not allowed",
    ast.Raise: "'raise' is not allowed",
    ast.Assert: "'assert' is not allowed (it cannot test traced arrays)",
    ast.Lambda: "lambda is not allowed; define a top-level helper function instead",
    ast.NamedExpr: "the walrus operator := is not allowed",
    ast.Await: "'await' is not allowed",
    ast.Yield: "'yield' is not allowed",
    ast.YieldFrom: "'yield from' is not allowed",
    ast.JoinedStr: "f-strings are not allowed",
    ast.Set: "sets are not allowed; use a tuple or a list",
    ast.SetComp: "set comprehensions are not allowed",
    ast.Starred: "* unpacking is not allowed",
}
if hasattr(ast, "TryStar"):
    BANNED_STATEMENTS[ast.TryStar] = "try/except* is not allowed"
if hasattr(ast, "Match"):
    BANNED_STATEMENTS[ast.Match] = "'match' is not allowed"

ALLOWED_NODES = (
    ast.Module, ast.FunctionDef, ast.arguments, ast.arg, ast.Return, ast.Assign, ast.AugAssign, ast.AnnAssign,
    ast.For, ast.If, ast.Expr, ast.Pass, ast.Break, ast.Continue,
    ast.BoolOp, ast.BinOp, ast.UnaryOp, ast.Compare, ast.IfExp, ast.Call, ast.keyword, ast.Constant,
    ast.Attribute, ast.Subscript, ast.Slice, ast.Name, ast.List, ast.Tuple, ast.Dict,
    ast.ListComp, ast.DictComp, ast.GeneratorExp, ast.comprehension,
    ast.expr_context, ast.boolop, ast.operator, ast.unaryop, ast.cmpop,
)  # fmt: skip

RULES_SUMMARY = (
    "Allowed: one `def reward(state, action, next_state)` plus optional top-level helper defs and"
    " NAME = <literal> constants; jnp.<function> (a curated subset of jax.numpy), jnp.linalg.norm,"
    " state/next_state fields, array methods (" + ", ".join(sorted(ARRAY_ATTRS)) + "), the builtins "
    + ", ".join(SAFE_BUILTINS)
    + ", AGENTS, NUM_AGENTS; if/else, return, assignments, for loops and comprehensions over"
    " range(<static bound>), AGENTS, action.items() or zip/enumerate of those. Not allowed: imports, names"
    " starting with _, while, lambda, try, with, class, global, f-strings, string formatting, recursion."
)


# --- the environment's state fields ------------------------------------------------


class Fields(dict):
    """``{field: leaf | Fields}``: the fields of one (sub-)dataclass of the state."""


def field_tree(state: Any) -> Fields:
    """Fields of a (possibly nested) dataclass state; leaves keep ``shape``/``dtype`` (arrays or ShapeDtypeStruct)."""
    tree = Fields()
    for field in dataclasses.fields(state):
        value = getattr(state, field.name)
        tree[field.name] = field_tree(value) if dataclasses.is_dataclass(value) else value
    return tree


@dataclasses.dataclass
class _Function:
    name: str
    node: ast.FunctionDef
    locals: set[str]
    iterations: int = 0
    calls: list[tuple[str, int]] = dataclasses.field(default_factory=list)  # (helper, loop multiplier)


def _state_path(node: ast.AST) -> tuple[str, list[str]] | None:
    """``state.a.b`` -> ("state", ["a", "b"]); None when not rooted at state / next_state."""
    attrs = []
    while isinstance(node, ast.Attribute):
        attrs.append(node.attr)
        node = node.value
    if isinstance(node, ast.Name) and node.id in STATE_PARAMS and attrs:
        return node.id, attrs[::-1]
    return None


def _drop_jnp_import(tree: ast.Module) -> None:
    """Drop top-level ``import jax.numpy as jnp`` (harmless: jnp is predefined); other imports stay, to be refused."""

    def is_jnp_import(stmt):
        return (
            isinstance(stmt, ast.Import)
            and len(stmt.names) == 1
            and stmt.names[0].name == "jax.numpy"
            and stmt.names[0].asname == "jnp"
        )

    tree.body = [s for s in tree.body if not is_jnp_import(s)]


class _Checker(ast.NodeVisitor):
    def __init__(self, fields: Fields, num_agents: int):
        self.fields = fields
        self.num_agents = num_agents
        self.issues: list[tuple[int, str]] = []
        self.constants: dict[str, Any] = {}
        self.functions: dict[str, _Function] = {}
        self.current: _Function | None = None
        self.multiplier = 1
        self.mention_jnp = False

    def issue(self, node: ast.AST, message: str) -> None:
        item = (getattr(node, "lineno", 0), message)
        if item not in self.issues:
            self.issues.append(item)

    # --- module ----------------------------------------------------------

    def check_module(self, tree: ast.Module) -> None:
        for stmt in tree.body:
            if isinstance(stmt, ast.FunctionDef):
                if stmt.name in self.functions:
                    self.issue(stmt, f"function {stmt.name!r} is defined twice")
                self.functions[stmt.name] = _Function(stmt.name, stmt, set())
            elif _is_string_statement(stmt):
                pass  # docstring / comment string
            elif isinstance(stmt, ast.Assign) and len(stmt.targets) == 1 and isinstance(stmt.targets[0], ast.Name):
                self.check_constant(stmt)
            elif type(stmt) in BANNED_STATEMENTS:
                self.issue(stmt, BANNED_STATEMENTS[type(stmt)])
            else:
                self.issue(
                    stmt,
                    f"{type(stmt).__name__} statements are not allowed at module level; only def statements and"
                    " NAME = <literal> constants",
                )
        if "reward" not in self.functions:
            self.issue(tree, "no `def reward(state, action, next_state)` found; define exactly that function")
        for fn in self.functions.values():
            self.check_function(fn)
        self.check_call_graph()

    def check_constant(self, stmt: ast.Assign) -> None:
        name = stmt.targets[0].id
        if self.reserved(name) or name.startswith("_") or name in self.functions:
            self.issue(stmt, f"cannot assign to {name!r}: the name is predefined or reserved")
            return
        try:
            value = ast.literal_eval(stmt.value)
        except (ValueError, TypeError, SyntaxError, MemoryError, RecursionError):
            self.issue(stmt, f"module-level {name} must be a literal (number, bool, string or tuple of those)")
            return
        if not _is_small_literal(value):
            self.issue(stmt, f"module-level {name} must be a small literal (number, bool, short string or tuple)")
            return
        self.constants[name] = value

    def reserved(self, name: str) -> bool:
        return name in PARAMS or name in PREDEFINED or name in SAFE_BUILTINS or name in FORBIDDEN_NAMES

    # --- functions -------------------------------------------------------

    def check_function(self, fn: _Function) -> None:
        node = fn.node
        if node.name.startswith("_"):
            self.issue(node, f"function name {node.name!r} must not start with _")
        if self.reserved(node.name):
            self.issue(node, f"function name {node.name!r} is predefined or reserved; pick another name")
        if node.decorator_list:
            self.issue(node, f"decorators are not allowed (on {node.name!r})")
        args = node.args
        if args.vararg or args.kwarg or args.kwonlyargs or args.posonlyargs:
            self.issue(node, f"{node.name!r} may only take plain positional parameters (no *args, **kwargs, /, *)")
        if args.defaults or args.kw_defaults:
            self.issue(node, f"default argument values are not allowed (in {node.name!r})")
        names = [a.arg for a in args.args]
        if node.name == "reward" and names != list(PARAMS):
            got = ", ".join(names)
            self.issue(node, f"reward must be defined as `def reward(state, action, next_state)`, got ({got})")
        for a in args.args:
            if a.arg.startswith("_"):
                self.issue(a, f"parameter name {a.arg!r} must not start with _")
            elif a.arg in PREDEFINED or a.arg in SAFE_BUILTINS or a.arg in self.functions:
                self.issue(a, f"parameter name {a.arg!r} shadows a predefined name")
        fn.locals = set(names) | _assigned_names(node.body)
        self.current, self.multiplier = fn, 1
        for stmt in node.body:
            self.visit(stmt)
        self.current = None

    def check_call_graph(self) -> None:
        state: dict[str, int] = {}  # 1 visiting, 2 done
        totals: dict[str, int] = {}

        def total(name: str, stack: list[str]) -> int:
            if state.get(name) == 1:
                cycle = " -> ".join(stack[stack.index(name):] + [name])
                self.issue(self.functions[name].node, f"recursion is not allowed ({cycle})")
                return 0
            if state.get(name) == 2:
                return totals[name]
            state[name] = 1
            fn = self.functions[name]
            count = fn.iterations + sum(m * total(callee, stack + [name]) for callee, m in fn.calls)
            state[name], totals[name] = 2, count
            return count

        for name in self.functions:
            total(name, [])
        if "reward" in totals and totals["reward"] > MAX_LOOP_ITERATIONS:
            self.issue(
                self.functions["reward"].node,
                f"loops would run up to {totals['reward']} iterations in total (limit {MAX_LOOP_ITERATIONS});"
                " use vectorised jnp operations instead of Python loops",
            )

    # --- generic -----------------------------------------------------------

    def generic_visit(self, node: ast.AST) -> None:
        if type(node) in BANNED_STATEMENTS:
            self.issue(node, BANNED_STATEMENTS[type(node)])
            return
        if not isinstance(node, ALLOWED_NODES):
            self.issue(node, f"Python construct {type(node).__name__} is not allowed")
            return
        super().generic_visit(node)

    def visit_FunctionDef(self, node: ast.FunctionDef) -> None:
        self.issue(node, f"nested function {node.name!r} is not allowed; define helpers at top level")

    def visit_arg(self, node: ast.arg) -> None:
        pass  # annotations are dropped, names are checked in check_function

    def visit_Constant(self, node: ast.Constant) -> None:
        if isinstance(node.value, bytes):
            self.issue(node, "bytes literals are not allowed")

    def visit_Name(self, node: ast.Name) -> None:
        name = node.id
        if name.startswith("_"):
            self.issue(node, f"names starting with _ are not allowed ({name!r})")
        elif name in FORBIDDEN_NAMES:
            self.issue(node, f"{name!r} is not allowed ({FORBIDDEN_NAMES[name]})")
        elif isinstance(node.ctx, ast.Store):
            if self.reserved(name) or name in self.functions:
                self.issue(node, f"cannot assign to {name!r}: parameters and predefined names are read-only")
        elif name == "jnp":
            self.issue(node, "jnp can only be used as jnp.<function>")
        elif name in self.functions or name in SAFE_BUILTINS:
            self.issue(node, f"{name!r} can only be called, not used as a value")
        elif not (self.current and name in self.current.locals) and name not in self.constants and name not in (
            "AGENTS",
            "NUM_AGENTS",
        ):
            self.issue(node, f"name {name!r} is not defined; {self.known_names()}")

    def known_names(self) -> str:
        local = sorted(self.current.locals) if self.current else []
        return (
            "available names: " + ", ".join(local + sorted(self.constants) + ["AGENTS", "NUM_AGENTS", "jnp"])
            + "; builtins: " + ", ".join(SAFE_BUILTINS)
        )

    def visit_Attribute(self, node: ast.Attribute) -> None:
        if node.attr.startswith("_"):
            self.issue(node, f"attributes starting with _ are not allowed (.{node.attr})")
            return
        if not isinstance(node.ctx, ast.Load):
            self.issue(node, f"assigning to attributes is not allowed (.{node.attr})")
            return
        value = node.value
        if isinstance(value, ast.Name) and value.id == "jnp":
            if node.attr == "linalg":
                self.issue(node, "jnp.linalg can only be used as jnp.linalg.norm(...)")
            elif node.attr not in JNP_NAMES:
                close = difflib.get_close_matches(node.attr, JNP_NAMES, n=3)
                hint = f" (did you mean {', '.join('jnp.' + c for c in close)}?)" if close else ""
                self.issue(node, f"jnp.{node.attr} is not available in the sandbox{hint}; see the jnp names below")
                self.mention_jnp = True
            return
        if isinstance(value, ast.Attribute) and isinstance(value.value, ast.Name) and value.value.id == "jnp" and (
            value.attr == "linalg"
        ):
            if node.attr not in LINALG_NAMES:
                self.issue(node, f"jnp.linalg.{node.attr} is not available; allowed: jnp.linalg.norm")
            return
        path = _state_path(node)
        if path is not None:
            self.check_state_path(node, *path)
            return
        if node.attr not in ARRAY_ATTRS:
            self.issue(
                node,
                f"attribute .{node.attr} is not allowed here; only state/next_state fields and the array"
                " attributes/methods listed below",
            )
        self.visit(value)

    def check_state_path(self, node: ast.AST, root: str, attrs: list[str]) -> None:
        tree: Any = self.fields
        for i, attr in enumerate(attrs):
            where = ".".join([root] + attrs[:i])
            if isinstance(tree, Fields):
                if attr not in tree:
                    self.issue(node, f"{where} has no field {attr!r}; documented fields: {', '.join(tree)}")
                    return
                tree = tree[attr]
            elif attr not in ARRAY_ATTRS:
                self.issue(node, f"attribute .{attr} is not allowed on {where}; see the array attributes/methods below")
                return

    def visit_Subscript(self, node: ast.Subscript) -> None:
        if isinstance(node.ctx, ast.Store):
            target = node.value
            if not (isinstance(target, ast.Name) and self.current and target.id in self.current.locals
                    and target.id not in PARAMS):
                self.issue(node, "item assignment is only allowed on local variables (for arrays use x.at[i].set(v))")
                return
        self.visit(node.value)
        self.visit(node.slice)

    def visit_BinOp(self, node: ast.BinOp) -> None:
        if isinstance(node.op, ast.Mod) and (
            isinstance(node.left, ast.JoinedStr)
            or isinstance(node.left, ast.Constant) and isinstance(node.left.value, (str, bytes))
        ):
            self.issue(node, "% string formatting is not allowed")
            return
        self.generic_visit(node)

    def visit_AugAssign(self, node: ast.AugAssign) -> None:
        if not isinstance(node.target, ast.Name):
            self.issue(node, "augmented assignment (+= etc.) is only allowed on plain variables")
            return
        self.generic_visit(node)

    def visit_AnnAssign(self, node: ast.AnnAssign) -> None:
        if not isinstance(node.target, ast.Name):
            self.issue(node, "annotated assignment is only allowed on plain variables")
            return
        self.visit(node.target)
        if node.value is not None:
            self.visit(node.value)

    def visit_Call(self, node: ast.Call) -> None:
        func = node.func
        for kw in node.keywords:
            if kw.arg is None:
                self.issue(node, "** unpacking in calls is not allowed")
            elif kw.arg.startswith("_"):
                self.issue(node, f"keyword arguments starting with _ are not allowed ({kw.arg}=)")
            self.visit(kw.value)
        for arg in node.args:
            self.visit(arg)
        if isinstance(func, ast.Name):
            name = func.id
            if name.startswith("_"):
                self.issue(node, f"names starting with _ are not allowed ({name!r})")
            elif name in FORBIDDEN_NAMES:
                self.issue(node, f"{name}() is not allowed ({FORBIDDEN_NAMES[name]})")
            elif name in self.functions:
                if self.current is not None:
                    self.current.calls.append((name, self.multiplier))
            elif name == "range":
                if self.range_length(node) is None:
                    self.issue(
                        node,
                        "range() needs 1 to 3 static integer arguments (literals, NUM_AGENTS, len(AGENTS),"
                        f" module constants, state.<field>.shape[k]) and at most {MAX_RANGE} elements",
                    )
            elif name not in SAFE_BUILTINS:
                self.visit(func)  # a local variable holding a function, or an unknown name
            return
        self.visit(func)

    # --- loops -------------------------------------------------------------

    def visit_For(self, node: ast.For) -> None:
        self.check_target(node.target)
        bound = self.iter_bound(node.iter)
        self.visit(node.iter)
        if bound is None:
            self.issue(node, self.loop_rule())
            bound = 1
        self.add_iterations(bound)
        saved, self.multiplier = self.multiplier, self.multiplier * max(bound, 1)
        for stmt in node.body:
            self.visit(stmt)
        self.multiplier = saved
        for stmt in node.orelse:
            self.visit(stmt)

    def visit_comprehension_node(self, node, elements: list[ast.AST]) -> None:
        saved = self.multiplier
        for gen in node.generators:
            if gen.is_async:
                self.issue(node, "async comprehensions are not allowed")
            self.check_target(gen.target)
            bound = self.iter_bound(gen.iter)
            self.visit(gen.iter)
            if bound is None:
                self.issue(node, self.loop_rule())
                bound = 1
            self.add_iterations(bound)
            self.multiplier *= max(bound, 1)
            for cond in gen.ifs:
                self.visit(cond)
        for element in elements:
            self.visit(element)
        self.multiplier = saved

    def visit_ListComp(self, node):
        self.visit_comprehension_node(node, [node.elt])

    def visit_GeneratorExp(self, node):
        self.visit_comprehension_node(node, [node.elt])

    def visit_DictComp(self, node):
        self.visit_comprehension_node(node, [node.key, node.value])

    def add_iterations(self, bound: int) -> None:
        if self.current is not None:
            self.current.iterations += self.multiplier * bound

    def check_target(self, target: ast.AST) -> None:
        if isinstance(target, ast.Name):
            self.visit(target)
        elif isinstance(target, (ast.Tuple, ast.List)):
            for element in target.elts:
                self.check_target(element)
        else:
            self.issue(target, "loop variables must be plain names (or tuples of names)")

    @staticmethod
    def loop_rule() -> str:
        return (
            "for loops and comprehensions may only iterate over range(<static bound>), AGENTS, action,"
            " action.items()/keys()/values(), a state field, a literal list/tuple, or zip/enumerate of those"
        )

    def iter_bound(self, node: ast.AST) -> int | None:
        """Static number of iterations over ``node``, or None when it is not an allowed iterable."""
        if isinstance(node, ast.Name) and node.id in ("AGENTS", "action"):
            return self.num_agents
        if isinstance(node, (ast.List, ast.Tuple)):
            return len(node.elts)
        if isinstance(node, ast.Subscript) and isinstance(node.slice, ast.Slice):
            return self.iter_bound(node.value)  # a slice of an allowed iterable is no longer than it
        path = _state_path(node)
        if path is not None:
            leaf = self.leaf(*path)
            shape = getattr(leaf, "shape", None)
            return int(shape[0]) if shape else None
        if not isinstance(node, ast.Call) or node.keywords:
            return None
        func = node.func
        if isinstance(func, ast.Name) and func.id == "range":
            return self.range_length(node)
        if isinstance(func, ast.Name) and func.id == "zip" and node.args:
            bounds = [self.iter_bound(a) for a in node.args]
            return None if None in bounds else min(bounds)
        if isinstance(func, ast.Name) and func.id == "enumerate" and 1 <= len(node.args) <= 2:
            if len(node.args) == 2 and self.static_int(node.args[1]) is None:
                return None
            return self.iter_bound(node.args[0])
        if (
            isinstance(func, ast.Attribute)
            and isinstance(func.value, ast.Name)
            and func.value.id == "action"
            and func.attr in ("items", "keys", "values")
            and not node.args
        ):
            return self.num_agents
        return None

    def range_length(self, node: ast.Call) -> int | None:
        if node.keywords or not 1 <= len(node.args) <= 3:
            return None
        values = [self.static_int(a) for a in node.args]
        if None in values or (len(values) == 3 and values[2] == 0):
            return None
        length = len(range(*values))
        return length if length <= MAX_RANGE else None

    def leaf(self, root: str, attrs: list[str]):
        tree: Any = self.fields
        for attr in attrs:
            if not isinstance(tree, Fields) or attr not in tree:
                return None
            tree = tree[attr]
        return None if isinstance(tree, Fields) else tree

    def static_int(self, node: ast.AST) -> int | None:
        """Value of a small static integer expression, or None."""
        value = self._static(node)
        return value if isinstance(value, int) and abs(value) <= 10**6 else None

    def _static(self, node: ast.AST):
        if isinstance(node, ast.Constant) and isinstance(node.value, int):
            return int(node.value)
        if isinstance(node, ast.Name):
            if node.id == "NUM_AGENTS":
                return self.num_agents
            value = self.constants.get(node.id)
            return value if isinstance(value, int) else None
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
            value = self.static_int(node.operand)
            return None if value is None else (-value if isinstance(node.op, ast.USub) else value)
        if isinstance(node, ast.BinOp) and isinstance(node.op, (ast.Add, ast.Sub, ast.Mult, ast.FloorDiv, ast.Mod)):
            a, b = self.static_int(node.left), self.static_int(node.right)
            if a is None or b is None or (b == 0 and isinstance(node.op, (ast.FloorDiv, ast.Mod))):
                return None
            ops = {ast.Add: a + b, ast.Sub: a - b, ast.Mult: a * b}
            if type(node.op) in ops:
                return ops[type(node.op)]
            return a // b if isinstance(node.op, ast.FloorDiv) else a % b
        is_len = isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "len"
        if is_len and len(node.args) == 1 and not node.keywords:
            arg = node.args[0]
            if isinstance(arg, ast.Name) and arg.id in ("AGENTS", "action"):
                return self.num_agents
            path = _state_path(arg)
            shape = getattr(self.leaf(*path), "shape", None) if path else None
            return int(shape[0]) if shape else None
        if isinstance(node, ast.Subscript) and isinstance(node.value, ast.Attribute) and node.value.attr == "shape":
            path = _state_path(node.value.value)
            shape = getattr(self.leaf(*path), "shape", None) if path else None
            index = self.static_int(node.slice)
            if shape is not None and index is not None and -len(shape) <= index < len(shape):
                return int(shape[index])
        return None


def _is_string_statement(stmt: ast.stmt) -> bool:
    return isinstance(stmt, ast.Expr) and isinstance(stmt.value, ast.Constant) and isinstance(stmt.value.value, str)


def _assigned_names(body: list[ast.stmt]) -> set[str]:
    names = set()
    for stmt in body:
        for node in ast.walk(stmt):
            if isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
                names.add(node.id)
    return names


def _is_small_literal(value) -> bool:
    if isinstance(value, (bool, int, float)):
        return not isinstance(value, int) or abs(value) <= 10**9
    if isinstance(value, str):
        return len(value) <= 200
    if isinstance(value, tuple):
        return len(value) <= 64 and all(_is_small_literal(v) for v in value)
    return False


# --- entry points ------------------------------------------------------------------


def parse_reward_source(code: str) -> ast.Module:
    if len(code) > MAX_SOURCE_CHARS:
        raise RewardRejected(f"reward code is {len(code)} characters long; the limit is {MAX_SOURCE_CHARS}", "syntax")
    try:
        tree = ast.parse(code, filename="<reward>", mode="exec")
    except SyntaxError as err:
        line = (err.text or "").strip()
        raise RewardRejected(f"syntax error at line {err.lineno}: {err.msg}: `{line}`", "syntax") from None
    except (ValueError, RecursionError, MemoryError) as err:
        raise RewardRejected(f"reward code cannot be parsed: {type(err).__name__}: {err}", "syntax") from None
    _drop_jnp_import(tree)
    return tree


def check_reward_source(code: str, fields: Fields, agents: tuple[str, ...]) -> tuple[ast.Module, dict]:
    """Parse and check; returns the tree and the module constants, or raises ``RewardRejected``."""
    tree = parse_reward_source(code)
    checker = _Checker(fields, len(agents))
    try:
        checker.check_module(tree)
    except RecursionError:
        raise RewardRejected("reward code is nested too deeply", "sandbox") from None
    if checker.issues:
        issues = sorted(checker.issues)[:MAX_ISSUES]
        lines = "\n".join(f"  line {n}: {msg}" if n else f"  {msg}" for n, msg in issues)
        more = len(checker.issues) - len(issues)
        extra = f"\n  ... and {more} more" if more > 0 else ""
        names = f"\njnp names: {', '.join(JNP_NAMES)}, linalg.norm" if checker.mention_jnp else ""
        raise RewardRejected(f"reward code rejected by the sandbox:\n{lines}{extra}\n{RULES_SUMMARY}{names}", "sandbox")
    return tree, checker.constants


class _Rewriter(ast.NodeTransformer):
    """Route size-sensitive operators through ``safe_binop``; drop annotations."""

    OPS = {ast.Add: "add", ast.Mult: "mul", ast.Pow: "pow", ast.LShift: "lshift", ast.Mod: "mod"}

    def _binop(self, op: ast.operator, left: ast.expr, right: ast.expr, like: ast.AST) -> ast.expr:
        call = ast.Call(
            func=ast.Name(id=BINOP_HELPER, ctx=ast.Load()),
            args=[ast.Constant(self.OPS[type(op)]), left, right],
            keywords=[],
        )
        return ast.copy_location(call, like)

    def visit_BinOp(self, node: ast.BinOp):
        self.generic_visit(node)
        if type(node.op) in self.OPS:
            return self._binop(node.op, node.left, node.right, node)
        return node

    def visit_AugAssign(self, node: ast.AugAssign):
        self.generic_visit(node)
        if type(node.op) not in self.OPS:
            return node
        load = ast.copy_location(ast.Name(id=node.target.id, ctx=ast.Load()), node.target)
        value = self._binop(node.op, load, node.value, node)
        return ast.copy_location(ast.Assign(targets=[node.target], value=value), node)

    def visit_AnnAssign(self, node: ast.AnnAssign):
        self.generic_visit(node)
        if node.value is None:
            return ast.copy_location(ast.Pass(), node)
        return ast.copy_location(ast.Assign(targets=[node.target], value=node.value), node)

    def visit_FunctionDef(self, node: ast.FunctionDef):
        node.returns = None
        for a in node.args.args:
            a.annotation = None
        self.generic_visit(node)
        return node


def rewrite_reward_ast(tree: ast.Module) -> ast.Module:
    return ast.fix_missing_locations(_Rewriter().visit(tree))
