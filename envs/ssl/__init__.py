"""RoboCup SSL Division B in MuJoCo MJX: field model, env, scripted bot, rendering, benchmark.

Modules: ``model`` (MJCF builder), ``env`` (``SSLEnv``), ``scenarios``
(``ssl_3v3``, ``ssl_2v2``, ``ssl_1v1``, ``football_3v1_keeper``), ``bot``
(scripted bot), ``render`` (match videos), ``bench`` (physics throughput).
Importing this package does not import MuJoCo; import the modules.
"""
