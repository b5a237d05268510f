"""jaxmarl-sem core: environment API, spaces, registry, wrappers, networks and run utilities."""

from jaxmarl_sem import spaces
from jaxmarl_sem.batching import flatten_agents, stack_agents, unflatten_agents, unstack_agents
from jaxmarl_sem.environment import MultiAgentEnv, State
from jaxmarl_sem.registry import make, register, registered_envs, valid_kwargs
from jaxmarl_sem.wrappers import JaxMARLAdapter, LogWrapper

__all__ = [
    "MultiAgentEnv",
    "State",
    "make",
    "register",
    "registered_envs",
    "valid_kwargs",
    "spaces",
    "LogWrapper",
    "JaxMARLAdapter",
    "stack_agents",
    "unstack_agents",
    "flatten_agents",
    "unflatten_agents",
]
