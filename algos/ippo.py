"""IPPO: PPO with a parameter-shared actor and a decentralised critic (each agent's own observation).

    python -m algos.ippo env=lbf

IPPO is MAPPO with ``critic=local``; the algorithm lives in :mod:`algos.mappo`.
"""

from algos.mappo import (  # noqa: F401
    CONFIG_DIR,
    SCHEMA,
    PPOConfig,
    build,
    evaluation_opponent,
    make_policy,
    make_trainer,
    policy_params,
)


def main(argv=None):
    from algos.mappo import main as ppo_main

    return ppo_main(argv, config_name="ippo")


if __name__ == "__main__":
    main()
