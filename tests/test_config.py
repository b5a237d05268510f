"""Command-line configuration: env configs match the registry, bad overrides fail with the valid choices."""

import subprocess
import sys
from pathlib import Path

import pytest
import yaml

import jaxmarl_sem
from algos.mappo import CONFIG_DIR, PPOConfig
from jaxmarl_sem.config import ConfigError, _tuples, load_config

ENV_CONFIGS = sorted((CONFIG_DIR / "env").glob("*.yaml"))


@pytest.mark.parametrize("path", ENV_CONFIGS, ids=lambda p: p.stem)
def test_env_config_lists_every_keyword_with_its_default(path):
    cfg = yaml.safe_load(path.read_text())
    name = cfg.pop("name")
    assert name == path.stem
    defaults = jaxmarl_sem.valid_kwargs(name)
    # Keywords whose defaults are objects (e.g. the SSL field geometry) are not configurable from YAML.
    defaults = {k: v for k, v in defaults.items() if v is None or isinstance(v, (bool, int, float, str, tuple, dict))}
    assert set(cfg) == set(defaults), f"{path.name} keys differ from make({name!r}) keywords"
    for key, value in cfg.items():
        assert _tuples(value) == defaults[key], f"{path.name}: {key}={value!r} but the env default is {defaults[key]!r}"


def test_every_registered_env_has_a_config():
    names = {p.stem for p in ENV_CONFIGS}
    for name in jaxmarl_sem.registered_envs():
        assert name in names, f"algos/conf/env/{name}.yaml is missing"


def load(*overrides):
    return load_config(CONFIG_DIR, "mappo", list(overrides), PPOConfig)


def test_overrides_apply():
    cfg = load("env=cut", "env.vocab_size=9", "algo.lr=0.001", "algo.actor_hidden=[32,32]", "num_seeds=3")
    assert cfg.env_name == "cut" and cfg.env_kwargs["vocab_size"] == 9
    assert cfg.algo.lr == 0.001 and cfg.algo.actor_hidden == (32, 32) and cfg.num_seeds == 3


@pytest.mark.parametrize(
    "override, expected",
    [
        ("env=lbff", ["lbff", "lbf", "cut", "predator_prey"]),
        ("algo.lrr=1", ["algo.lrr", "lr", "num_envs"]),
        ("algo.lr=fast", ["fast", "Float"]),
        ("env.grid_sise=3", ["env.grid_sise", "grid_size"]),
        ("env.grid_size=big", ["env.grid_size", "int"]),
        ("algo.critic=oracle", ["oracle", "global", "local"]),
        ("bogus=1", ["bogus", "num_seeds"]),
        ("num_seeds=0", ["num_seeds"]),
    ],
)
def test_bad_overrides_name_the_value_and_the_choices(override, expected):
    with pytest.raises((ConfigError, ValueError)) as err:
        load(override)
    for text in expected:
        assert text in str(err.value)


def test_cli_exits_with_a_clear_message():
    result = subprocess.run(
        [sys.executable, "-m", "algos.ippo", "env=lbff"], capture_output=True, text=True,
        cwd=Path(__file__).parents[1], timeout=120,
    )
    assert result.returncode == 2
    assert "lbff" in result.stderr and "Available options" in result.stderr and "Traceback" not in result.stderr
