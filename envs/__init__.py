"""The environments of jaxmarl-sem.

``register_builtin_envs`` is this package's ``jaxmarl_sem.envs`` entry point
(see ``pyproject.toml``): ``jaxmarl_sem.make`` calls it once. Entry points are
strings, so e.g. MuJoCo is imported only when an SSL field is made.
"""

from jaxmarl_sem.registry import register


def register_builtin_envs() -> None:
    register(
        "lbf",
        "envs.lbf:LevelBasedForaging",
        description="Level-Based Foraging; defaults are SemDiv's 6x6, 2 agents, 4 corner foods, 9 steps",
    )
    register(
        "predator_prey",
        "envs.predator_prey:PredatorPrey",
        description="MPE-style predator-prey with small (1 predator) and large (2 predators) prey (SemDiv PP)",
    )
    register(
        "cut",
        "envs.cut:CooperativeUnknownTarget",
        description="Cooperative Unknown Target game: movement and communication agents (CUT paper)",
    )
