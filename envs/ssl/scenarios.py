"""Scenario factories for the SSL field (registered in ``envs/__init__.py``).

* ``ssl_3v3``: the TRAPS main task, 3 blue vs 3 yellow, all six robots agents.
* ``ssl_2v2``, ``ssl_1v1``: smaller matches with the same observation shapes
  (``max_robots_per_team=3``), so one policy serves all three.
* ``football_3v1_keeper``: Google Research Football's
  ``academy_3_vs_1_with_keeper`` on the SSL field: three blue attackers start
  near the yellow box with the ball at blue_0's dribbler; a yellow defender
  (chases the ball) and a yellow keeper are played by the scripted bot inside
  the env (``opponent_policy="scripted_keeper"``), so only the three
  attackers are agents. Ends on a goal, the ball leaving the field, a yellow
  robot touching the ball (change of possession) or 400 steps.

The scenarios are registered in ``envs/__init__.py`` as ``SSLEnv`` with these\nsettings; every factory passes further keyword arguments on (``make`` checks them).
"""

from __future__ import annotations

import jaxmarl_sem
from envs.ssl.env import SSLEnv


def ssl_3v3(**kwargs) -> SSLEnv:
    return jaxmarl_sem.make("ssl_3v3", **kwargs)


def ssl_2v2(**kwargs) -> SSLEnv:
    return jaxmarl_sem.make("ssl_2v2", **kwargs)


def ssl_1v1(**kwargs) -> SSLEnv:
    return jaxmarl_sem.make("ssl_1v1", **kwargs)


def football_3v1_keeper(**kwargs) -> SSLEnv:
    return jaxmarl_sem.make("football_3v1_keeper", **kwargs)
