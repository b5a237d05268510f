"""Physics throughput of the SSL field under ``jit(vmap)`` + ``lax.scan``.

``physics_benchmark(num_envs, num_steps, **env_kwargs)`` builds an
``SSLEnv(**env_kwargs)`` (or a scenario: ``scenario="ssl_1v1"``), resets
``num_envs`` fields and runs ``num_steps`` auto-resetting control steps with
uniform random actions in one compiled ``lax.scan``. It reports compile and
run times, env steps/s (control steps summed over fields) and physics steps/s
(env steps/s times ``substeps``). The benchmark scripts in ``benchmarks/``
call it; numbers belong in ``benchmarks/RESULTS.md``.
"""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp

from envs.ssl import scenarios
from envs.ssl.env import SSLEnv


def _runner(num_envs: int, num_steps: int, seed: int = 0, **env_kwargs):
    """(env, compiled run, initial batched state, key, compile seconds)."""
    scenario = env_kwargs.pop("scenario", None)
    env = getattr(scenarios, scenario)(**env_kwargs) if scenario else SSLEnv(**env_kwargs)
    agents = env.agents

    def body(state, key):
        k_act, k_step = jax.random.split(key)
        ka = jax.random.split(k_act, len(agents))
        actions = {a: jax.random.uniform(k, (num_envs, 4), minval=-1.0, maxval=1.0) for a, k in zip(agents, ka)}
        _, state, _, dones, _ = jax.vmap(env.step)(jax.random.split(k_step, num_envs), state, actions)
        return state, dones["__all__"].sum()

    def run(state, key):
        state, episodes = jax.lax.scan(body, state, jax.random.split(key, num_steps))
        return state, episodes.sum()

    k_reset, k_run = jax.random.split(jax.random.PRNGKey(seed))
    _, state = jax.jit(jax.vmap(env.reset))(jax.random.split(k_reset, num_envs))
    jax.block_until_ready(state)
    t0 = time.perf_counter()
    compiled = jax.jit(run).lower(state, k_run).compile()
    return env, compiled, state, k_run, time.perf_counter() - t0


def _timed(compiled, state, key) -> tuple[float, object, int]:
    t0 = time.perf_counter()
    out_state, episodes = compiled(state, key)
    jax.block_until_ready(out_state)
    return time.perf_counter() - t0, out_state, int(episodes)


def _result(env, num_envs, num_steps, compile_s, run_s, episodes, out_state) -> dict:
    env_steps = num_envs * num_steps
    return {
        "env": env.name,
        "num_envs": num_envs,
        "num_steps": num_steps,
        "substeps": env.substeps,
        "physics_dt": env.physics_dt,
        "robot_shape": env.robot_shape,
        "impl": env.impl,
        "jacobian": env.jacobian,
        "iterations": int(env.mj_model.opt.iterations),
        "ls_iterations": int(env.mj_model.opt.ls_iterations),
        "backend": jax.default_backend(),
        "device": str(jax.devices()[0]),
        "compile_s": compile_s,
        "run_s": run_s,
        "env_steps_per_s": env_steps / run_s,
        "physics_steps_per_s": env_steps * env.substeps / run_s,
        "episodes_finished": episodes,
        "finite": bool(jnp.all(jnp.isfinite(out_state.qpos))),
    }


def physics_benchmark(num_envs: int, num_steps: int, repeats: int = 2, seed: int = 0, **env_kwargs) -> dict:
    """Throughput of ``num_envs`` fields for ``num_steps`` control steps (best of ``repeats`` runs)."""
    env, compiled, state, key, compile_s = _runner(num_envs, num_steps, seed, **env_kwargs)
    best, out, episodes = float("inf"), None, 0
    for r in range(repeats):
        t, out, episodes = _timed(compiled, state, jax.random.fold_in(key, r))
        best = min(best, t)
    return _result(env, num_envs, num_steps, compile_s, best, episodes, out)


def compare_configs(configs: dict[str, dict], num_envs: int, num_steps: int, rounds: int = 3) -> dict[str, dict]:
    """``physics_benchmark`` for several env configurations, timed round-robin (best of ``rounds``).

    Interleaving the runs makes the comparison fair on a shared machine whose load drifts.
    """
    runners = {name: _runner(num_envs, num_steps, **dict(kw)) for name, kw in configs.items()}
    best = {name: (float("inf"), None, 0) for name in configs}
    for r in range(rounds):
        for name, (env, compiled, state, key, _) in runners.items():
            t, out, ep = _timed(compiled, state, jax.random.fold_in(key, r))
            if t < best[name][0]:
                best[name] = (t, out, ep)
    return {
        name: _result(env, num_envs, num_steps, c_s, best[name][0], best[name][2], best[name][1])
        for name, (env, _, _, _, c_s) in runners.items()
    }


if __name__ == "__main__":
    import argparse
    import json

    p = argparse.ArgumentParser(description="SSL physics throughput")
    p.add_argument("--num-envs", type=int, default=256)
    p.add_argument("--num-steps", type=int, default=50)
    p.add_argument("--scenario", default="ssl_3v3")
    p.add_argument("--robot-shape", default="sphere")
    p.add_argument("--substeps", type=int, default=5)
    p.add_argument("--physics-dt", type=float, default=0.01)
    p.add_argument("--iterations", type=int, default=2)
    p.add_argument("--ls-iterations", type=int, default=4)
    p.add_argument("--jacobian", default="auto")
    a = p.parse_args()
    res = physics_benchmark(
        a.num_envs, a.num_steps, scenario=a.scenario, robot_shape=a.robot_shape, substeps=a.substeps,
        physics_dt=a.physics_dt, solver_iterations=a.iterations, ls_iterations=a.ls_iterations, jacobian=a.jacobian,
    )
    print(json.dumps(res))
