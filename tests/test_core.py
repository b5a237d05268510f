"""The core API: spaces, registry errors, agent stacking, docstring sections."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxmarl_sem
from jaxmarl_sem import spaces
from jaxmarl_sem.environment import docstring_section
from jaxmarl_sem.registry import InvalidEnvironmentArgument, UnknownEnvironmentError


def test_discrete_sample_and_contains():
    space = spaces.Discrete(5)
    samples = jax.vmap(space.sample)(jax.random.split(jax.random.PRNGKey(0), 256))
    assert samples.dtype == jnp.int32
    assert set(np.unique(samples).tolist()) == set(range(5))
    assert bool(jax.jit(space.contains)(jnp.int32(4)))
    assert not bool(jax.jit(space.contains)(jnp.int32(5)))
    assert not bool(jax.jit(space.contains)(jnp.int32(-1)))


def test_box_sample_and_contains():
    space = spaces.Box(-1.0, 2.0, (3,))
    x = jax.jit(space.sample)(jax.random.PRNGKey(1))
    assert x.shape == (3,) and bool(space.contains(x))
    assert not bool(space.contains(jnp.array([0.0, 0.0, 2.5])))
    assert not bool(space.contains(jnp.zeros((4,))))
    unbounded = spaces.Box(-jnp.inf, jnp.inf, (2,))
    assert bool(unbounded.contains(unbounded.sample(jax.random.PRNGKey(2))))


def test_multidiscrete():
    space = spaces.MultiDiscrete([2, 3])
    x = space.sample(jax.random.PRNGKey(0))
    assert bool(space.contains(x))
    assert not bool(space.contains(jnp.array([1, 3])))


def test_space_errors_name_the_bad_value():
    with pytest.raises(ValueError, match="n=0"):
        spaces.Discrete(0)
    with pytest.raises(ValueError, match="low <= high"):
        spaces.Box(1.0, 0.0, (1,))


def test_unknown_env_lists_registered_names():
    with pytest.raises(UnknownEnvironmentError) as err:
        jaxmarl_sem.make("lbff")
    message = str(err.value)
    assert "'lbff'" in message and "Did you mean 'lbf'" in message
    for name in jaxmarl_sem.registered_envs():
        assert name in message


def test_unknown_keyword_lists_valid_keywords():
    with pytest.raises(InvalidEnvironmentArgument) as err:
        jaxmarl_sem.make("lbf", grid_sise=8)
    message = str(err.value)
    assert "'grid_sise'" in message and "grid_size" in message and "time_limit" in message


def test_stack_unstack_roundtrip():
    agents = ["a", "b", "c"]
    per_agent = {a: {"x": jnp.full((4, 2), i), "y": jnp.full((4,), -i)} for i, a in enumerate(agents)}
    stacked = jaxmarl_sem.stack_agents(per_agent, agents)
    assert stacked["x"].shape == (3, 4, 2)
    back = jaxmarl_sem.unstack_agents(stacked, agents)
    flat = jaxmarl_sem.flatten_agents(per_agent, agents)
    assert flat["x"].shape == (12, 2)
    back_flat = jaxmarl_sem.unflatten_agents(flat, agents)
    for a in agents:
        np.testing.assert_array_equal(back[a]["x"], per_agent[a]["x"])
        np.testing.assert_array_equal(back_flat[a]["y"], per_agent[a]["y"])


def test_docstring_section():
    doc = """Title.

    State fields
    ------------
    pos : [n, 2] int32
        where things are.

    Actions
    -------
    0 NOOP
    """
    section = docstring_section(doc, "State fields")
    assert section.startswith("pos : [n, 2] int32") and "NOOP" not in section
    assert docstring_section(doc, "Rewards") == ""
