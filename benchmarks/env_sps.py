"""Environment throughput: env-steps/s under jit(vmap) + lax.scan with random actions.

    python -m benchmarks.env_sps --env lbf --num-envs 4096
    python -m benchmarks.env_sps --env predator_prey --num-envs 65536 --steps 200

Our environment and its peer run the same configuration in the same process,
both with auto-reset and uniformly random actions, and the ratio is printed:

* ``lbf``: Jumanji ``LevelBasedForaging-v0`` (8x8, 2 agents, 2 foods, time limit
  100, full view, forced cooperation) vs ``make("lbf")`` with those settings.
* ``predator_prey``: JaxMARL ``MPE_simple_tag_v3`` (3 predators, 1 prey, 2
  obstacles, discrete actions) vs our one-prey ``predator_prey`` with the prey
  acting as an agent.
* ``cut``, SSL scenarios: no peer; for MJX fields the physics steps/s
  (env steps x sub-steps) are printed too. ``--set robot_shape=capsule``
  etc. measures the alternative models.

One env-step is one transition of one environment (all agents acting).
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from dataclasses import dataclass
from typing import Callable

import jax
import jax.numpy as jnp
import yaml

import jaxmarl_sem


@dataclass
class Bench:
    """A batched environment reduced to ``init(key) -> carry`` and ``step(carry, key) -> carry``."""

    name: str
    init: Callable
    step: Callable


def random_actions(env, key, num_envs: int) -> dict:
    """Uniform actions for every agent, one batched draw per agent (the same way for every impl)."""
    actions = {}
    for agent, k in zip(env.agents, jax.random.split(key, env.num_agents)):
        space = env.action_space(agent)
        if hasattr(space, "n"):
            actions[agent] = jax.random.randint(k, (num_envs,), 0, space.n)
        else:
            low, high = jnp.asarray(space.low), jnp.asarray(space.high)
            actions[agent] = jax.random.uniform(k, (num_envs,) + tuple(space.shape), minval=low, maxval=high)
    return actions


def jaxmarl_style(env, label: str, num_envs: int) -> Bench:
    """Any env with JaxMARL's API: ``jit(vmap(reset))`` and ``jit(vmap(step))`` (auto-reset)."""

    def init(key):
        return jax.vmap(env.reset)(jax.random.split(key, num_envs))

    def step(carry, key):
        obs, state = carry
        k_act, k_step = jax.random.split(key)
        actions = random_actions(env, k_act, num_envs)
        obs, state, _, _, _ = jax.vmap(env.step)(jax.random.split(k_step, num_envs), state, actions)
        return obs, state

    return Bench(label, init, step)


def ours(env_name: str, num_envs: int, **kwargs) -> Bench:
    return jaxmarl_style(jaxmarl_sem.make(env_name, **kwargs), f"jaxmarl-sem {env_name}", num_envs)


def jumanji_lbf(num_envs: int) -> Bench:
    import jumanji
    from jumanji.wrappers import VmapAutoResetWrapper

    env = VmapAutoResetWrapper(jumanji.make("LevelBasedForaging-v0"))
    num_agents = env.unwrapped.num_agents

    def init(key):
        return env.reset(jax.random.split(key, num_envs))

    def step(carry, key):
        state, _ = carry
        actions = jax.random.randint(key, (num_envs, num_agents), 0, 6)
        return env.step(state, actions)

    return Bench("Jumanji LevelBasedForaging-v0", init, step)


def jaxmarl_simple_tag(num_envs: int) -> Bench:
    import jaxmarl

    return jaxmarl_style(jaxmarl.make("MPE_simple_tag_v3"), "JaxMARL MPE_simple_tag_v3", num_envs)


# Our configuration matching each peer, and the peer.
CONFIGS: dict[str, tuple[dict, Callable[[int], Bench] | None]] = {
    "lbf": (
        dict(
            grid_size=8, num_agents=2, num_food=2, sight=8, time_limit=100, force_coop=True,
            max_agent_level=2, min_food_level=1, max_food_level=None, food_positions=None,
            agent_spawn_cells=None, end_on_first_food=False, collect_reward=None,
        ),
        jumanji_lbf,
    ),
    "predator_prey": (
        dict(
            num_predators=3, num_small_prey=1, num_large_prey=0, num_obstacles=2, prey_policy="external",
            reward_mode="tag", end_on_capture=False, time_limit=25,
        ),
        jaxmarl_simple_tag,
    ),
    "cut": ({}, None),
}
for _ssl in ("ssl_1v1", "ssl_2v2", "ssl_3v3", "football_3v1_keeper"):
    CONFIGS[_ssl] = ({"obs_noise": True}, None)


def measure(bench: Bench, num_envs: int, num_steps: int, repeats: int, seed: int = 0) -> dict:
    @jax.jit
    def run(carry, key):
        carry, _ = jax.lax.scan(lambda c, k: (bench.step(c, k), None), carry, jax.random.split(key, num_steps))
        return carry

    key = jax.random.PRNGKey(seed)
    carry = jax.jit(bench.init)(key)
    t0 = time.perf_counter()
    carry = jax.block_until_ready(run(carry, key))
    compile_s = time.perf_counter() - t0
    times = []
    for i in range(repeats):
        t0 = time.perf_counter()
        carry = jax.block_until_ready(run(carry, jax.random.fold_in(key, i)))
        times.append(time.perf_counter() - t0)
    best = min(times)
    return {
        "impl": bench.name,
        "num_envs": num_envs,
        "num_steps": num_steps,
        "steps_per_s": num_envs * num_steps / best,
        "first_call_s": compile_s,
        "best_s": best,
    }


def device_name() -> str:
    device = jax.devices()[0]
    if device.platform == "cpu":
        return f"CPU ({platform.processor() or platform.machine()}, {jax.local_device_count()} device(s))"
    return device.device_kind


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--env", default="lbf", help=f"one of {', '.join(CONFIGS)} or any registered env")
    parser.add_argument("--num-envs", type=int, nargs="+", default=[4096])
    parser.add_argument("--steps", type=int, default=1000, help="steps per timed scan")
    parser.add_argument("--repeats", type=int, default=3, help="timed scans; the best is reported")
    parser.add_argument("--no-peer", action="store_true", help="skip the peer implementation")
    parser.add_argument("--json", help="append one JSON line per measurement to this file")
    parser.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE",
                        help="env keyword overrides, e.g. robot_shape=capsule solver_iterations=1")
    args = parser.parse_args(argv)

    if args.env in CONFIGS:
        kwargs, peer = CONFIGS[args.env]
    elif args.env in jaxmarl_sem.registered_envs():
        kwargs, peer = {}, None
    else:
        parser.error(f"unknown --env {args.env!r}; choose one of {', '.join(sorted(set(CONFIGS) | set(jaxmarl_sem.registered_envs())))}")
    overrides = {k: yaml.safe_load(v) for k, v in (item.split("=", 1) for item in args.set)}
    kwargs = {**kwargs, **overrides}
    substeps = getattr(jaxmarl_sem.make(args.env, **kwargs), "substeps", None)
    print(f"# {args.env} {overrides or ''} on {device_name()}, jax {jax.__version__}, "
          f"{args.steps} steps x best of {args.repeats}")
    for n in args.num_envs:
        rows = [measure(ours(args.env, n, **kwargs), n, args.steps, args.repeats)]
        if substeps:  # MJX envs: physics steps per env step
            rows[0]["physics_steps_per_s"] = rows[0]["steps_per_s"] * substeps
            rows[0]["env_kwargs"] = overrides
        if peer is not None and not args.no_peer:
            rows.append(measure(peer(n), n, args.steps, args.repeats))
        for row in rows:
            row.update(env=args.env, device=device_name(), jax=jax.__version__, date=time.strftime("%Y-%m-%d"))
            physics = f"  {row['physics_steps_per_s']:>14,.0f} physics-steps/s" if "physics_steps_per_s" in row else ""
            print(
                f"{row['impl']:<34} envs={n:<7} {row['steps_per_s']:>14,.0f} env-steps/s{physics}"
                f"   (first call {row['first_call_s']:.1f} s)"
            )
            if args.json:
                with open(args.json, "a") as f:
                    f.write(json.dumps(row) + "\n")
        if len(rows) == 2:
            print(f"{'ratio ours / peer':<34} envs={n:<7} {rows[0]['steps_per_s'] / rows[1]['steps_per_s']:>14.2f}x")


if __name__ == "__main__":
    main()
