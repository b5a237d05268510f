"""End-to-end training throughput beside env-only throughput of the same configuration.

    python -m benchmarks.train_sps --algo ippo --env lbf --num-envs 4096
    python -m benchmarks.train_sps --algo mappo --env ssl_3v3 --num-envs 4096 --set algo.num_steps=32

Training env-steps/s counts environment transitions per second of a jitted
training chunk (rollout, learning and everything else); env-only is the same
environment, batch and rollout under ``jit(vmap)`` + ``lax.scan`` with random
actions (``benchmarks.env_sps``). Their ratio shows the share of time spent
outside the simulator. ``--set`` passes further Hydra overrides.
"""

from __future__ import annotations

import argparse
import importlib
import json
import time

import jax

import jaxmarl_sem
from benchmarks.env_sps import device_name, measure, ours
from jaxmarl_sem.config import load_config


def training_sps(algo: str, env_name: str, num_envs: int, updates: int, overrides: list[str]) -> dict:
    module = importlib.import_module(f"algos.{algo}")
    cfg = load_config(module.CONFIG_DIR, algo, [f"env={env_name}", f"algo.num_envs={num_envs}", *overrides],
                      module.SCHEMA)
    env = jaxmarl_sem.make(cfg.env_name, **cfg.env_kwargs)
    trainer = module.make_trainer(cfg.algo, env, updates_per_chunk=updates)
    init = jax.jit(jax.vmap(trainer.init))
    chunk = jax.jit(jax.vmap(trainer.chunk))
    state = init(jax.random.split(jax.random.PRNGKey(0), 1))
    t0 = time.perf_counter()
    state, _ = jax.block_until_ready(chunk(state))
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    state, _ = jax.block_until_ready(chunk(state))
    elapsed = time.perf_counter() - t0
    steps = updates * trainer.env_steps_per_update
    return {
        "impl": f"{algo} training",
        "steps_per_s": steps / elapsed,
        "first_call_s": first,
        "steps_per_update": trainer.env_steps_per_update,
        "rollout_len": trainer.env_steps_per_update // num_envs,
        "env_kwargs": cfg.env_kwargs,
    }


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--algo", default="ippo", help="ippo, mappo, vdn, maddpg")
    parser.add_argument("--env", default="lbf")
    parser.add_argument("--num-envs", type=int, default=4096)
    parser.add_argument("--updates", type=int, default=5, help="updates per timed chunk")
    parser.add_argument("--set", nargs="*", default=[], help="extra Hydra overrides, e.g. algo.num_steps=32")
    parser.add_argument("--json", help="append the results as JSON lines to this file")
    args = parser.parse_args(argv)

    print(f"# {args.algo} on {args.env}, {args.num_envs} envs, {device_name()}, jax {jax.__version__}")
    train = training_sps(args.algo, args.env, args.num_envs, args.updates, args.set)
    bench = ours(args.env, args.num_envs, **train.pop("env_kwargs"))
    env_only = measure(bench, args.num_envs, train["rollout_len"], repeats=3)
    env_only["impl"] = "env only (random actions)"
    for row in (train, env_only):
        print(f"{row['impl']:<28} {row['steps_per_s']:>14,.0f} env-steps/s   (first call {row['first_call_s']:.1f} s)")
    share = 1 - train["steps_per_s"] / env_only["steps_per_s"]
    print(f"time outside the simulator: {100 * share:.0f}% of training")
    if args.json:
        with open(args.json, "a") as f:
            for row in (train, env_only):
                f.write(json.dumps({**row, "algo": args.algo, "env": args.env, "num_envs": args.num_envs,
                                    "device": device_name(), "date": time.strftime("%Y-%m-%d")}) + "\n")


if __name__ == "__main__":
    main()
