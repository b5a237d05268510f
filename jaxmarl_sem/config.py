"""Hydra-style command-line configuration: ``python -m algos.ippo env=lbf algo.lr=1e-3``.

Each entry point has a primary config (e.g. ``algos/conf/ippo.yaml``) whose
defaults list picks one option from each config group (``env``, ``algo``,
``logging``). Overrides are Hydra's syntax. Composition goes through Hydra's
compose API (no working-directory change, no ``outputs/`` folder), then is
validated before anything is built:

* a group option that does not exist (``env=lbff``) lists the options;
* a key that does not exist (``algo.lrr=1``) lists the valid keys;
* a value of the wrong type (``algo.lr=fast``) names the expected type.
  ``algo`` and ``logging`` are checked against dataclass schemas, ``env``
  against the keyword arguments ``jaxmarl_sem.make`` accepts for that env.
"""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from jaxmarl_sem.registry import valid_kwargs


class ConfigError(ValueError):
    """A bad command-line override or config value; the message says what is valid."""


@dataclasses.dataclass(frozen=True)
class LoggingConfig:
    updates_per_chunk: int = 10  # jitted updates between host-side logging and checkpoints
    progress: bool = True  # tqdm progress bar
    tensorboard: bool = True
    checkpoint: bool = True
    keep_checkpoints: int = 2
    plot: bool = True  # learning-curve PNG at the end of the run
    runs_root: str = "runs"


def _compose(config_dir: Path, config_name: str, overrides: list[str]) -> DictConfig:
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from hydra.errors import HydraException

    GlobalHydra.instance().clear()
    with initialize_config_dir(version_base=None, config_dir=str(config_dir.resolve())):
        try:
            return compose(config_name=config_name, overrides=list(overrides))
        except HydraException as err:
            raise ConfigError(_explain(err, config_dir, config_name, overrides)) from None
        finally:
            GlobalHydra.instance().clear()


def _explain(err: Exception, config_dir: Path, config_name: str, overrides: list[str]) -> str:
    message = str(err)
    match = re.search(r"Could not override '([\w.]+)'", message)
    if match:
        path = match.group(1)
        parent, _, key = path.rpartition(".")
        groups = {d.name for d in config_dir.iterdir() if d.is_dir()}
        group_choices = [o for o in overrides if o.split("=")[0].lstrip("+~") in groups]
        try:
            base = _compose(config_dir, config_name, group_choices)
            node = OmegaConf.select(base, parent) if parent else base
            valid = ", ".join(sorted(str(k) for k in node.keys())) if isinstance(node, DictConfig) else "?"
        except ConfigError:
            valid = "?"
        where = f"'{parent}'" if parent else "the top level"
        return f"unknown config key '{path}': {where} has no key {key!r}. Valid keys: {valid}"
    message = message.split("Config search path")[0]
    return message.replace("\n\n", "\n").replace("\t", "  ").strip()


def _writable(node: DictConfig) -> DictConfig:
    """Frozen dataclasses give read-only nodes (nested ones too); only the final object is frozen."""
    OmegaConf.set_readonly(node, False)
    for key in node.keys():
        child = node._get_node(key)
        if isinstance(child, DictConfig):
            _writable(child)
    return node


def _check_dataclass(node: DictConfig, schema: type, where: str) -> Any:
    try:
        base = _writable(OmegaConf.structured(schema))
        merged = OmegaConf.merge(base, node)
        obj = OmegaConf.to_object(merged)
        # Lists become tuples so that configs stay hashable (usable as static jit arguments).
        lists = {f.name: _tuples(getattr(obj, f.name)) for f in dataclasses.fields(obj) if isinstance(getattr(obj, f.name), list)}
        return dataclasses.replace(obj, **lists) if lists else obj
    except OmegaConfBaseException as err:
        valid = ", ".join(f.name for f in dataclasses.fields(schema))
        detail = str(err).splitlines()[0]
        raise ConfigError(f"bad value in '{where}': {detail}. Valid keys of '{where}': {valid}") from None


def _type_ok(value: Any, default: Any) -> bool:
    if default is None or value is None:
        return True
    if isinstance(default, bool):
        return isinstance(value, bool)
    if isinstance(default, int):
        return isinstance(value, int) and not isinstance(value, bool)
    if isinstance(default, float):
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if isinstance(default, str):
        return isinstance(value, str)
    if isinstance(default, (tuple, list)):
        return isinstance(value, (tuple, list))
    if isinstance(default, dict):
        return isinstance(value, dict)
    return True


def env_kwargs(env_node: DictConfig | dict) -> tuple[str, dict]:
    """``(name, kwargs)`` for ``jaxmarl_sem.make`` from an ``env`` config node, validated."""
    env = OmegaConf.to_container(env_node, resolve=True) if isinstance(env_node, DictConfig) else dict(env_node)
    name = env.pop("name", None)
    if name is None:
        raise ConfigError("the env config has no 'name'")
    try:
        defaults = valid_kwargs(name)
    except ValueError as err:
        raise ConfigError(str(err)) from None
    for key, value in env.items():
        if key not in defaults:
            raise ConfigError(
                f"unknown config key 'env.{key}' for env {name!r}. Valid keys: {', '.join(sorted(defaults))}"
            )
        if not _type_ok(value, defaults[key]):
            raise ConfigError(
                f"env.{key}={value!r} has the wrong type: expected {type(defaults[key]).__name__} "
                f"(default {defaults[key]!r})"
            )
    # Hydra gives lists; envs take tuples (hashable, as jit's static arguments need).
    return name, {k: _tuples(v) for k, v in env.items()}


def _tuples(value):
    if isinstance(value, list):
        return tuple(_tuples(v) for v in value)
    if isinstance(value, dict):
        return {k: _tuples(v) for k, v in value.items()}
    return value


@dataclasses.dataclass(frozen=True)
class RunConfig:
    """Everything an entry point needs, validated."""

    algo_name: str
    env_name: str
    env_kwargs: dict
    algo: Any  # the algorithm's dataclass
    logging: LoggingConfig
    seed: int
    num_seeds: int
    run_dir: str | None
    resume: bool
    raw: dict  # the composed config, for saving in the run folder
    module: str = ""  # the entry point's module (e.g. "algos.mappo"), recorded in the run folder


TOP_LEVEL_KEYS = {"env", "algo", "logging", "seed", "num_seeds", "run_dir", "resume"}


def load_config(config_dir: Path, config_name: str, overrides: list[str], algo_schema: type) -> RunConfig:
    """Compose ``config_name`` with command-line ``overrides`` and validate it."""
    return validate(_compose(Path(config_dir), config_name, overrides), config_name, algo_schema)


def load_saved_config(raw: dict, config_name: str, algo_schema: type) -> RunConfig:
    """Validate a config saved in a run folder (``config.yaml``)."""
    return validate(OmegaConf.create(raw), config_name, algo_schema)


def validate(cfg: DictConfig, config_name: str, algo_schema: type) -> RunConfig:
    unknown = set(cfg.keys()) - TOP_LEVEL_KEYS
    if unknown:
        raise ConfigError(f"unknown top-level config keys {sorted(unknown)}; valid: {sorted(TOP_LEVEL_KEYS)}")
    env_name, kwargs = env_kwargs(cfg.env)
    algo = _check_dataclass(cfg.algo, algo_schema, "algo")
    logging = _check_dataclass(cfg.logging, LoggingConfig, "logging")
    for key, kind in (("seed", int), ("num_seeds", int), ("resume", bool)):
        if not isinstance(cfg[key], kind) or (kind is int and isinstance(cfg[key], bool)):
            raise ConfigError(f"{key}={cfg[key]!r} has the wrong type: expected {kind.__name__}")
    if cfg.num_seeds < 1:
        raise ConfigError(f"num_seeds must be >= 1, got {cfg.num_seeds}")
    return RunConfig(
        algo_name=config_name,
        env_name=env_name,
        env_kwargs=kwargs,
        algo=algo,
        logging=logging,
        seed=int(cfg.seed),
        num_seeds=int(cfg.num_seeds),
        run_dir=cfg.run_dir,
        resume=bool(cfg.resume),
        raw=OmegaConf.to_container(cfg, resolve=True),
    )
