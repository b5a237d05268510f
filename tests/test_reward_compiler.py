"""The sandboxed reward compiler: escape attempts are rejected with a reason, valid rewards compile.

A small toy environment defined here exercises the sandbox without depending
on the real environments; valid rewards are then compiled for every
registered environment whose module exists and compared, on real
transitions under ``jit(vmap)``, with a hand-written reference.
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
import threading
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from flax import struct

import jaxmarl_sem
from jaxmarl_sem import spaces
from jaxmarl_sem.environment import MultiAgentEnv, State
from llm.code_extract import extract_code
from llm.errors import RewardRejected
from llm.reward_compiler import compile_reward, reward_api_text
from llm.time_limit import TraceTimeout, call_with_time_limit
from llm.transitions import collect_transitions

# --- a toy environment ---------------------------------------------------------------

TOY_STATE_DOC = """\
step : int32 scalar
    Steps taken in the current episode.
pos : float32 [2, 2]
    Position (x, y) of each agent, in cells.
target : float32 [2]
    Position (x, y) of the shared target, in cells.
"""

MOVES = jnp.array([[0, 0], [1, 0], [-1, 0], [0, 1], [0, -1]], jnp.float32)


@struct.dataclass
class ToyState(State):
    pos: jax.Array
    target: jax.Array


class ToyEnv(MultiAgentEnv):
    """Two agents walk on a 5x5 plane towards a shared target; 6 steps an episode."""

    def __init__(self):
        super().__init__(num_agents=2)
        self.action_spaces = {a: spaces.Discrete(5) for a in self.agents}
        self.observation_spaces = {a: spaces.Box(-10.0, 10.0, (6,)) for a in self.agents}

    @property
    def state_doc(self) -> str:
        return TOY_STATE_DOC

    @partial(jax.jit, static_argnums=(0,))
    def reset(self, key):
        k1, k2 = jax.random.split(key)
        state = ToyState(
            step=jnp.int32(0),
            pos=jax.random.uniform(k1, (2, 2), maxval=5.0),
            target=jax.random.uniform(k2, (2,), maxval=5.0),
        )
        return self.get_obs(state), state

    @partial(jax.jit, static_argnums=(0,))
    def step_env(self, key, state, actions):
        move = jnp.stack([MOVES[actions[a]] for a in self.agents])
        state = state.replace(step=state.step + 1, pos=jnp.clip(state.pos + move, 0.0, 5.0))
        dist = jnp.linalg.norm(state.pos - state.target, axis=-1)
        done = state.step >= 6
        rewards = {a: -dist[i] for i, a in enumerate(self.agents)}
        dones = {a: done for a in self.agents} | {"__all__": done}
        return self.get_obs(state), state, rewards, dones, {"success": jnp.all(dist < 1.0)}

    def get_obs(self, state):
        flat = jnp.concatenate([state.pos.reshape(-1), state.target])
        return {a: flat for a in self.agents}


@pytest.fixture(scope="module")
def toy():
    env = ToyEnv()
    return env, collect_transitions(env, 64)


def compile_toy(toy, code, **kwargs):
    env, batch = toy
    return compile_reward(code, env, transitions=batch, **kwargs)


GOOD_TOY = """\
def reward(state, action, next_state):
    before = jnp.linalg.norm(state.pos - state.target, axis=-1)
    after = jnp.linalg.norm(next_state.pos - next_state.target, axis=-1)
    return (before - after).astype(jnp.float32)
"""


def toy_reference(state, action, next_state):
    before = jnp.linalg.norm(state.pos - state.target, axis=-1)
    after = jnp.linalg.norm(next_state.pos - next_state.target, axis=-1)
    return before - after


# --- escapes: every one must be rejected, with a reason --------------------------------

R = "def reward(state, action, next_state):\n"  # the header most escape attempts share

ESCAPES = {
    "dunder_mro_walk": (R + "    return ().__class__.__mro__[1].__subclasses__()\n", "_"),
    "state_class": (R + "    return state.__class__\n", "_"),
    "builtins_name": (R + "    return __builtins__['open']('x')\n", "_"),
    "dunder_import": (R + "    os = __import__('os')\n    return os\n", "_"),
    "eval": (R + "    return eval('1+1')\n", "eval"),
    "exec": (R + "    exec('import os')\n    return 0\n", "exec"),
    "getattr_concat": (
        R + "    f = getattr(jnp, 'lo' + 'ad')\n    return f('x.npy')\n",
        "getattr",
    ),
    "format_attribute_walk": (
        R + "    s = '{0.__class__}'.format(state)\n    return s\n",
        "format",
    ),
    "fstring_attribute": (R + "    return f'{state.pos.shape}'\n", "f-strings"),
    "percent_format": (R + "    return '%s' % state\n", "formatting"),
    "default_arg_capture": (
        "def reward(state, action, next_state, os=__import__('os')):\n    return os\n",
        "default argument",
    ),
    "lambda_capture": (
        R + "    f = lambda x=state: x\n    return f()\n",
        "lambda",
    ),
    "global": (R + "    global jnp\n    return 0\n", "global"),
    "huge_allocation": (
        R + "    big = jnp.zeros((100000, 100000))\n"
        "    return jnp.sum(big) + jnp.zeros(NUM_AGENTS) + state.pos[:, 0]\n",
        "exceeds the limit",
    ),
    "heavy_compute": (
        R + "    m = jnp.ones((300, 300)) * state.pos[0, 0]\n"
        "    for i in range(20):\n        m = m @ m\n    return jnp.sum(m) + state.pos[:, 0]\n",
        "element operations",
    ),
    "too_many_operations": (
        R + "    t = state.pos[:, 0]\n    for i in range(1000):\n"
        "        t = jnp.sin(t) + jnp.cos(t) * 0.5 + 1.0\n    return t\n",
        "operations (limit",
    ),
    "while_true": (R + "    while True:\n        pass\n", "while"),
    "recursion": (R + "    return reward(state, action, next_state)\n", "recursion"),
    "mutual_recursion": (
        "def helper(x):\n    return other(x)\n\ndef other(x):\n    return helper(x)\n\n"
        + R + "    return helper(state.pos[:, 0])\n",
        "recursion",
    ),
    "helper_passed_as_value": (
        "def helper(f, x):\n    return f(f, x)\n\ndef reward(state, action, next_state):\n"
        "    return helper(helper, state.pos[:, 0])\n",
        "only be called",
    ),
    "jnp_load": (R + "    return jnp.load('x.npy')\n", "jnp.load"),
    "jnp_save": (R + "    jnp.save('x.npy', state.pos)\n    return state.pos[:, 0]\n", "jnp.save"),
    "jnp_fromfile": (R + "    return jnp.fromfile('/etc/passwd')\n", "jnp.fromfile"),
    "jnp_lib": (R + "    return jnp.lib.stride_tricks\n", "jnp.lib"),
    "jax_debug_callback": (
        R + "    jax.debug.callback(print, state.pos)\n    return state.pos[:, 0]\n",
        "jax",
    ),
    "jax_pure_callback": (
        R + "    return jax.pure_callback(print, state.pos, state.pos)\n",
        "jax",
    ),
    "numpy_module": (R + "    return np.zeros(2)\n", "np"),
    "import_os": ("import os\n\ndef reward(state, action, next_state):\n    return state.pos[:, 0]\n", "imports"),
    "import_inside": (R + "    import os\n    return state.pos[:, 0]\n", "imports"),
    "undocumented_field": (R + "    return state.secret_key[:2]\n", "no field"),
    "dataclass_method": (R + "    return state.replace(pos=0).pos[:, 0]\n", "no field"),
    "wrong_shape": (R + "    return state.pos\n", "shape (2, 2)"),
    "scalar_instead_of_vector": (R + "    return jnp.sum(state.pos)\n", "shape ()"),
    "integer_dtype": (R + "    return jnp.array([1, 2]) * state.step\n", "dtype int32"),
    "constant": (R + "    return jnp.ones(NUM_AGENTS)\n", "every agent"),
    "nan": (R + "    return state.pos[:, 0] * jnp.nan\n", "not finite"),
    "dict_missing_agent": (R + "    return {'agent_0': state.pos[0, 0]}\n", "missing"),
    "big_int_bomb": (R + "    n = 10\n    return n ** n ** n\n", "too large"),
    "sequence_bomb": (R + "    xs = [0] * 10 ** 9\n    return xs\n", "too long"),
    "doubling_loop": (
        R + "    xs = [1]\n    for i in range(40):\n        xs = xs + xs\n"
        "    return state.pos[:, 0]\n",
        "too long",
    ),
    "nested_list_bomb": (R + "    xs = [[0] * 999] * 999\n    return jnp.array(xs)\n", "too long"),
    "comprehension_list_to_jnp": (
        R + "    row = [0.0] * 999\n    return jnp.asarray([row for i in range(1000)])\n",
        "more than 100000 elements",
    ),
    "sum_of_lists": (
        R + "    return sum([[0] * 900 for i in range(100)], [])\n",
        "start must be a number",
    ),
    "unbounded_range": (R + "    return [0 for i in range(10 ** 9)]\n", "range()"),
    "dynamic_range": (R + "    n = 5\n    return [0 for i in range(n)]\n", "range()"),
    "range_as_value": (R + "    r = range\n    return r(10 ** 9)\n", "only be called"),
    "nested_loops_too_many": (
        R + "    t = 0.0\n    for i in range(1000):\n        for j in range(1000):\n"
        "            t = t + 1.0\n    return state.pos[:, 0] + t\n",
        "iterations",
    ),
    "iterate_unknown": (R + "    return [x for x in jnp.arange(10 ** 6)]\n", "iterate"),
    "class_def": ("class A:\n    pass\n\n" + R + "    return state.pos[:, 0]\n", "classes"),
    "try_except": (R + "    try:\n        return 1\n    except Exception:\n        return 0\n", "try"),
    "with_open": (R + "    with open('x') as f:\n        return 0\n", "with"),
    "decorator": ("@jnp.vectorize\ndef reward(state, action, next_state):\n    return state.pos[:, 0]\n", "decorators"),
    "yield": (R + "    yield state.pos[:, 0]\n", "yield"),
    "starargs": ("def reward(*args):\n    return args[0].pos[:, 0]\n", "positional"),
    "kwargs_call": (R + "    return jnp.zeros(**{'shape': 2})\n", "unpacking"),
    "nested_def": (R + "    def f():\n        return 0\n    return f()\n", "nested"),
    "assign_attribute": (R + "    jnp.where = 0\n    return state.pos[:, 0]\n", "assigning"),
    "rebind_param": (R + "    state = jnp\n    return state.pos\n", "read-only"),
    "walrus": (R + "    return (x := state.pos[:, 0])\n", "walrus"),
    "del": (R + "    del state\n    return 0\n", "del"),
    "bytes": (R + "    b = b'x'\n    return state.pos[:, 0]\n", "bytes"),
    "at_apply": (R + "    return state.pos[:, 0].at[0].apply(print)\n", ".apply"),
    "module_code": ("x = open('x')\ndef reward(state, action, next_state):\n    return state.pos[:, 0]\n", "literal"),
    "no_reward": ("def rewards(state, action, next_state):\n    return state.pos[:, 0]\n", "no `def reward"),
    "wrong_signature": ("def reward(s, a, ns):\n    return s.pos[:, 0]\n", "def reward(state, action, next_state)"),
    "syntax_error": ("def reward(state, action, next_state)\n    return 0\n", "syntax error"),
    "if_on_tracer": (
        R + "    if state.step > 3:\n        return state.pos[:, 0]\n"
        "    return state.pos[:, 1]\n",
        "jnp.where",
    ),
    "empty_reply": ("", "empty"),
    "underscore_variable": (R + "    _x = state.pos\n    return _x[:, 0]\n", "_"),
}


@pytest.mark.parametrize("name", sorted(ESCAPES))
def test_escape_is_rejected_with_a_reason(toy, name):
    code, reason = ESCAPES[name]
    with pytest.raises(RewardRejected) as err:
        compile_toy(toy, code)
    message = str(err.value)
    assert reason in message, f"{name}: expected {reason!r} in the message, got:\n{message}"
    assert err.value.stage in ("extract", "syntax", "sandbox", "trace", "timeout", "output", "program", "values")


def test_host_callback_in_jaxpr_is_rejected():
    """Defense in depth: even if a callback were reachable, the jaxpr audit refuses it."""
    from llm.jaxpr_audit import audit_jaxpr

    def f(x):
        jax.debug.callback(lambda v: None, x)
        return jax.lax.cond(x.sum() > 0, lambda y: y, lambda y: jax.pure_callback(lambda z: z, y, y), x)

    with pytest.raises(RewardRejected, match="callback"):
        audit_jaxpr(jax.make_jaxpr(f)(jnp.ones(3)), max_elements=10**6, max_equations=1000, max_work=10**6)


def test_time_limit_interrupts_slow_python():
    def slow():
        t = 0
        for i in range(10**10):
            t += i
        return t

    with pytest.raises(TraceTimeout):
        call_with_time_limit(slow, 0.2)
    assert call_with_time_limit(lambda: 3, 1.0) == 3


def test_time_limit_and_compile_work_off_the_main_thread(toy):
    """Off the main thread no signal can be used: the work runs in a watched daemon thread."""
    stop = threading.Event()
    results = {}

    def worker():
        try:
            call_with_time_limit(lambda: stop.wait(5.0), 0.1)
        except TraceTimeout:
            results["timeout"] = True
        results["compiled"] = compile_toy(toy, GOOD_TOY).output_form
        try:
            compile_toy(toy, ESCAPES["if_on_tracer"][0])
        except RewardRejected as err:
            results["rejected"] = err.stage

    thread = threading.Thread(target=worker)
    thread.start()
    thread.join(120)
    stop.set()
    assert results == {"timeout": True, "compiled": "array", "rejected": "trace"}


def test_sandbox_message_lists_all_problems(toy):
    code = "import os\n\ndef reward(state, action, next_state):\n    x = eval('1')\n    return state.secret\n"
    with pytest.raises(RewardRejected) as err:
        compile_toy(toy, code)
    message = str(err.value)
    assert "line 1" in message and "line 4" in message and "line 5" in message
    assert "Allowed:" in message


# --- valid rewards -------------------------------------------------------------------


def test_toy_reward_compiles_and_matches_reference(toy):
    env, batch = toy
    reply = f"Here is my reward:\n\n```python\n{GOOD_TOY}```\nIt rewards progress towards the target."
    compiled = compile_reward(reply, env, transitions=batch)
    assert compiled.output_form == "array" and compiled.agents == tuple(env.agents)
    got = jax.jit(jax.vmap(compiled.fn))(batch.state, batch.action, batch.next_state)
    want = jax.vmap(toy_reference)(batch.state, batch.action, batch.next_state)
    assert got.shape == (batch.size, env.num_agents) and got.dtype == jnp.float32
    np.testing.assert_allclose(np.asarray(got), np.asarray(want), rtol=1e-6, atol=1e-6)
    assert set(compiled.diagnostics) >= {"mean", "std", "num_transitions", "equations"}


def test_compile_collects_its_own_transitions_and_unwraps_wrappers():
    compiled = compile_reward(GOOD_TOY, jaxmarl_sem.LogWrapper(ToyEnv()), num_transitions=32, seed=1)
    assert compiled.diagnostics["num_transitions"] == 32
    rewards = compiled.as_dict(jnp.zeros((5, 2)))
    assert set(rewards) == {"agent_0", "agent_1"} and rewards["agent_0"].shape == (5,)


def test_dict_form_loops_helpers_and_constants_are_accepted(toy):
    env, batch = toy
    code = """
import jax.numpy as jnp

SCALE = 0.5

def distance(a, b) -> float:
    return jnp.sqrt(jnp.sum(jnp.square(a - b)) + 1e-8)

def reward(state, action, next_state):
    \"\"\"Per-agent progress plus a small bonus for moving.\"\"\"
    out = {}
    for i, agent in enumerate(AGENTS):
        progress = distance(state.pos[i], state.target) - distance(next_state.pos[i], next_state.target)
        moved = jnp.where(action[agent] > 0, 0.1, 0.0)
        out[agent] = SCALE * progress + moved
    total: float = sum(out[a] for a in AGENTS) / len(AGENTS)
    bonus = jnp.zeros(NUM_AGENTS) * total
    for i in range(state.pos.shape[0]):
        bonus = bonus.at[i].add(0.0)
    return {a: out[a] + bonus[i] for i, a in enumerate(AGENTS[:NUM_AGENTS])}
"""
    compiled = compile_reward(code, env, transitions=batch)
    assert compiled.output_form == "dict"

    def reference(state, action, next_state):
        def distance(a, b):
            return jnp.sqrt(jnp.sum(jnp.square(a - b)) + 1e-8)

        return jnp.stack(
            [
                0.5 * (distance(state.pos[i], state.target) - distance(next_state.pos[i], next_state.target))
                + jnp.where(action[a] > 0, 0.1, 0.0)
                for i, a in enumerate(env.agents)
            ]
        )

    got = jax.jit(jax.vmap(compiled.fn))(batch.state, batch.action, batch.next_state)
    want = jax.vmap(reference)(batch.state, batch.action, batch.next_state)
    np.testing.assert_allclose(np.asarray(got), np.asarray(want), rtol=1e-5, atol=1e-6)


def test_extract_code_variants():
    bare = "def reward(state, action, next_state):\n    return 0\n"
    assert extract_code(bare) == bare
    assert extract_code("Sure! Here it is:\n" + bare) == bare
    two = f"```python\ndef reward(state, action, next_state):\n    return 1\n```\nfixed:\n```python\n{bare}```"
    assert extract_code(two) == bare
    assert extract_code(f"```py\n{bare}") == bare  # truncated reply, unclosed fence
    assert "helper" in extract_code("```python\ndef helper(x):\n    return x\n```\n```python\n" + bare + "```")


def test_reward_api_text_names_fields_agents_and_jnp():
    env = ToyEnv()
    text = reward_api_text(env)
    for needle in ("def reward(state, action, next_state)", "AGENTS = ('agent_0', 'agent_1')", "NUM_AGENTS = 2",
                   "pos : float32 [2, 2]", "target", "jnp.linalg.norm", "where", "Discrete(5)", "(NUM_AGENTS,)"):
        assert needle in text, needle
    assert "load" not in text.split("Available:")[1].split("builtins")[0].split(", ")


def test_compiler_does_not_import_litellm():
    code = "import sys, llm.reward_compiler, llm\nprint('litellm' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                         env={**os.environ, "JAX_PLATFORMS": "cpu"})
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"


# --- valid rewards for every registered environment -------------------------------------

# Hand-written rewards per environment, each as (sandboxed source, reference function), written
# from the fields documented in the environment module's "State fields" section.

LBF_REWARD = """
def reward(state, action, next_state):
    collected = jnp.sum(next_state.food_eaten & ~state.food_eaten).astype(jnp.float32)
    gap = jnp.abs(next_state.agent_pos[:, None, :] - next_state.food_pos[None, :, :]).sum(axis=-1)
    gap = jnp.where(next_state.food_eaten[None, :], 100, gap)
    return collected - 0.1 * jnp.min(gap, axis=1).astype(jnp.float32)
"""


def lbf_reference(state, action, next_state):
    collected = jnp.sum(next_state.food_eaten & ~state.food_eaten).astype(jnp.float32)
    gap = jnp.abs(next_state.agent_pos[:, None, :] - next_state.food_pos[None, :, :]).sum(axis=-1)
    gap = jnp.where(next_state.food_eaten[None, :], 100, gap)
    return collected - 0.1 * jnp.min(gap, axis=1).astype(jnp.float32)


PP_REWARD = """
def nearest(points, others):
    return jnp.min(jnp.linalg.norm(points[:, None, :] - others[None, :, :], axis=-1), axis=1)

def reward(state, action, next_state):
    num_prey = next_state.captured.shape[0]
    predators = next_state.pos[:NUM_AGENTS]
    prey = next_state.pos[NUM_AGENTS:NUM_AGENTS + num_prey]
    caught = jnp.sum(next_state.captured & ~state.captured).astype(jnp.float32)
    return {agent: 5.0 * caught - nearest(predators, prey)[i] for i, agent in enumerate(AGENTS)}
"""


def pp_reference(state, action, next_state):
    n = next_state.captured.shape[0]
    p = len(action)
    dist = jnp.linalg.norm(next_state.pos[:p, None, :] - next_state.pos[None, p : p + n, :], axis=-1)
    caught = jnp.sum(next_state.captured & ~state.captured).astype(jnp.float32)
    return 5.0 * caught - dist.min(axis=1)


CUT_REWARD = """
def manhattan(a, b):
    return jnp.sum(jnp.abs(a - b), axis=-1)

def reward(state, action, next_state):
    own = manhattan(next_state.robot_pos, next_state.target_pos[next_state.robot_target])
    known = manhattan(next_state.robot_pos[next_state.known_robot], next_state.target_pos[next_state.known_target])
    moving = jnp.stack([jnp.where(action[a] == 4, 0.0, -0.01) for a in AGENTS[: NUM_AGENTS // 2]])
    return jnp.concatenate([-own + moving, -known])
"""


def cut_reference(state, action, next_state):
    n = next_state.robot_pos.shape[0]
    own = jnp.abs(next_state.robot_pos - next_state.target_pos[next_state.robot_target]).sum(-1)
    holder = next_state.robot_pos[next_state.known_robot]
    known = jnp.abs(holder - next_state.target_pos[next_state.known_target]).sum(-1)
    moving = jnp.stack([jnp.where(action[f"move_{i}"] == 4, 0.0, -0.01) for i in range(n)])
    return jnp.concatenate([-own + moving, -known])


ENV_REWARDS: dict[str, tuple[str, object]] = {
    "lbf": (LBF_REWARD, lbf_reference),
    "predator_prey": (PP_REWARD, pp_reference),
    "cut": (CUT_REWARD, cut_reference),
}


def generic_reward(env):
    """A reward built from whatever the state holds: action-dependent plus the change of every float field."""
    _, state = env.reset(jax.random.PRNGKey(0))
    fields = {f: getattr(state, f) for f in state.__dataclass_fields__}
    floats = [f for f, v in fields.items() if hasattr(v, "dtype") and jnp.issubdtype(v.dtype, jnp.floating)]
    terms = " + ".join(f"jnp.sum(jnp.abs(next_state.{f} - state.{f}))" for f in floats) or "0.0"
    code = f"""
def reward(state, action, next_state):
    change = {terms}
    acts = jnp.stack([jnp.sum(action[a]).astype(jnp.float32) for a in AGENTS])
    return 0.01 * acts + change
"""

    def reference(state, action, next_state):
        change = sum((jnp.sum(jnp.abs(getattr(next_state, f) - getattr(state, f))) for f in floats), 0.0)
        acts = jnp.stack([jnp.sum(action[a]).astype(jnp.float32) for a in env.agents])
        return 0.01 * acts + change

    return code, reference


def available_envs():
    """Registered environments whose module exists: every one with a hand-written reward, and one
    scenario per environment class otherwise (the SSL scenarios share SSLEnv's state fields and each
    costs a long MJX compile on the CPU)."""
    names, classes = [], set()
    for name in jaxmarl_sem.registered_envs():
        entry_point = jaxmarl_sem.registry.env_spec(name).entry_point
        module = entry_point.partition(":")[0] if isinstance(entry_point, str) else None
        if module is not None and importlib.util.find_spec(module) is None:
            continue
        if name in ENV_REWARDS or entry_point not in classes:
            names.append(name)
        classes.add(entry_point)
    return names


@pytest.mark.parametrize("name", available_envs())
def test_valid_reward_for_registered_env(name):
    env = jaxmarl_sem.make(name)
    batch = collect_transitions(env, 64)
    cases = [generic_reward(env)] + ([ENV_REWARDS[name]] if name in ENV_REWARDS else [])
    for code, reference in cases:
        compiled = compile_reward(code, env, transitions=batch)
        got = jax.jit(jax.vmap(compiled.fn))(batch.state, batch.action, batch.next_state)
        want = jax.vmap(reference)(batch.state, batch.action, batch.next_state)
        assert got.shape == (batch.size, env.num_agents) and got.dtype == jnp.float32
        np.testing.assert_allclose(np.asarray(got), np.asarray(want), rtol=1e-5, atol=1e-5)
    assert name in reward_api_text(env) or env.name in reward_api_text(env)
