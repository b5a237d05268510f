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
    # SSL scenarios: SSLEnv with these settings (envs/ssl/scenarios.py documents them).
    register(
        "ssl_3v3",
        "envs.ssl.env:SSLEnv",
        description="RoboCup SSL Division B 3v3 in MuJoCo MJX (TRAPS); all six robots are agents",
        num_blue=3, num_yellow=3, max_robots_per_team=3,
    )
    register(
        "ssl_2v2", "envs.ssl.env:SSLEnv", description="SSL Division B 2v2, observations padded to 3 per team",
        num_blue=2, num_yellow=2, max_robots_per_team=3,
    )
    register(
        "ssl_1v1", "envs.ssl.env:SSLEnv", description="SSL Division B 1v1, observations padded to 3 per team",
        num_blue=1, num_yellow=1, max_robots_per_team=3,
    )
    register(
        "football_3v1_keeper",
        "envs.ssl.env:SSLEnv",
        description="GRF academy_3_vs_1_with_keeper on the SSL field: 3 blue attackers vs scripted defender and keeper",
        num_blue=3, num_yellow=2, max_robots_per_team=3, opponent_policy="scripted_keeper",
        spawn="academy_3v1_keeper", end_on_possession_loss=True, time_limit=400,
    )
