"""Shared command-line glue of the training entry points (``python -m algos.<name> key=value ...``)."""

from __future__ import annotations

import dataclasses
import os
import sys
from pathlib import Path
from typing import Callable

from jaxmarl_sem.config import ConfigError, RunConfig, load_config
from jaxmarl_sem.registry import InvalidEnvironmentArgument


def run_cli(config_dir: Path, config_name: str, schema: type, build: Callable[[RunConfig], object], argv=None,
            module: str = ""):
    """Parse overrides, build the trainer with ``build(cfg)`` and train; bad overrides exit with status 2.

    ``module`` (e.g. ``"algos.mappo"``) is recorded in the run folder so that
    :func:`jaxmarl_sem.run.load_run` can rebuild the policy later.
    """
    from jaxmarl_sem.run import train

    argv = sys.argv[1:] if argv is None else argv
    if os.environ.get("JAX_COORDINATOR_ADDRESS"):
        # Multi-host: every host runs the same command; JAX_NUM_PROCESSES / JAX_PROCESS_ID say who is who.
        import jax

        jax.distributed.initialize()
    if any(a in ("-h", "--help") for a in argv):
        print(f"usage: python -m algos.{config_name} [key=value ...]   (Hydra override syntax)")
        print(f"config: {Path(config_dir) / (config_name + '.yaml')}; groups: env, algo, logging")
        return None
    try:
        cfg = dataclasses.replace(load_config(config_dir, config_name, argv, schema), module=module)
        trainer = build(cfg)
    except (ConfigError, InvalidEnvironmentArgument, ValueError) as err:  # validation errors, not bugs
        print(f"error: {err}", file=sys.stderr)
        raise SystemExit(2) from None
    _, run_dir = train(cfg, trainer)
    print(f"run folder: {run_dir}")
    return run_dir
